"""Re-export of :mod:`smplify.io.openpose_writer` (writers live in the io layer)."""

from smplify.io.openpose_writer import atomic_write_bytes, openpose_dict, write_openpose_json  # noqa: F401

__all__ = ["openpose_dict", "write_openpose_json", "atomic_write_bytes"]
