"""The atomic writers of :mod:`smplify.util.atomic` under :mod:`smplify.io`'s name.

They live in the bottom layer, so the body cache and the priors write atomically without
importing upwards; :mod:`smplify.io` re-exports them as part of its public API of file writing.
"""

from smplify.util.atomic import (atomic_path, atomic_save_npz, atomic_torch_save, atomic_write_bytes,
                                 atomic_write_text, ensure_output_dir)

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "atomic_save_npz", "atomic_torch_save",
           "ensure_output_dir"]
