"""Files: result.json / result.npz (write, load, rebuild meshes), meshes, videos, atomic writes.

Everything is in OpenCV camera coordinates (x right, y down, z forward, metres) unless a
function says otherwise (``--world`` meshes are y-up). Heavy parts load on first use, so
``import smplify.io`` (and ``smplify.io.options``) stay free of torch and OpenCV.
"""

from __future__ import annotations

from smplify._lazy import lazy_exports

from smplify.io.options import OutputOptions, add_output_arguments
from smplify.util.atomic import (atomic_path, atomic_save_npz, atomic_torch_save, atomic_write_bytes,
                                 atomic_write_text, ensure_output_dir)

__all__ = ["OutputOptions", "add_output_arguments", "load_result", "result_vertices", "write_result_json",
           "write_result_npz", "write_fit_outputs", "write_mesh", "VideoWriter", "atomic_path",
           "atomic_write_bytes", "atomic_write_text", "atomic_save_npz", "atomic_torch_save",
           "ensure_output_dir"]

# name -> module, imported on first use: result_files pulls in torch (through smplify.fitting),
# outputs OpenCV and the renderers, mesh_files trimesh.
_LAZY = {
    "load_result": "smplify.io.result_files",
    "result_vertices": "smplify.io.result_files",
    "write_result_json": "smplify.io.result_files",
    "write_result_npz": "smplify.io.result_files",
    "write_fit_outputs": "smplify.io.outputs",
    "write_mesh": "smplify.io.mesh_files",
    "VideoWriter": "smplify.io.video_writer",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
