"""Files: result.json / result.npz (write, load, rebuild meshes), meshes, videos, atomic writes.

Everything is in OpenCV camera coordinates (x right, y down, z forward, metres) unless a
function says otherwise (``--world`` meshes are y-up). Heavy parts load on first use.
"""

from smplify.io.atomic import atomic_path, atomic_save_npz, atomic_write_bytes, atomic_write_text, ensure_output_dir
from smplify.io.options import OutputOptions, add_output_arguments
from smplify.io.result_files import load_result, result_vertices, write_result_json, write_result_npz

__all__ = ["OutputOptions", "add_output_arguments", "load_result", "result_vertices", "write_result_json",
           "write_result_npz", "write_fit_outputs", "write_mesh", "VideoWriter", "atomic_path",
           "atomic_write_bytes", "atomic_write_text", "atomic_save_npz", "ensure_output_dir"]


def __getattr__(name):  # lazy: outputs pulls in OpenCV and the renderers, mesh_files trimesh
    if name == "write_fit_outputs":
        from smplify.io.outputs import write_fit_outputs

        return write_fit_outputs
    if name == "write_mesh":
        from smplify.io.mesh_files import write_mesh

        return write_mesh
    if name == "VideoWriter":
        from smplify.io.video_writer import VideoWriter

        return VideoWriter
    raise AttributeError(f"module 'smplify.io' has no attribute {name!r}")
