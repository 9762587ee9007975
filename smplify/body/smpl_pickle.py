"""Read the official SMPL-family ``.pkl`` model files safely, without chumpy.

The official SMPL and SMPL+H pickles were written in Python 2 by code that used chumpy: their
arrays are chumpy ``Ch`` objects, ``J_regressor`` is a SciPy sparse matrix, and chumpy itself no
longer imports on current NumPy. A pickle can also run any code while it loads, so this module
reads them with a *restricted* unpickler whose ``find_class`` lets through only

- NumPy's array, dtype and scalar reconstruction (``numpy.core.multiarray._reconstruct`` /
  ``numpy._core.multiarray._reconstruct``, ``numpy.ndarray``, ``numpy.dtype``, ``...scalar``,
  and ``numpy._core.numeric._frombuffer`` for protocol-5 pickles),
- SciPy sparse matrices (``csc_matrix``, ``csr_matrix``, ``coo_matrix`` under their old and new
  module paths), read into an inert record and rebuilt by us, never by SciPy's unpickling,
- anything under ``chumpy.*``, read into an inert stub (:class:`ChumpyStub`) that keeps the pickled
  state as data and exposes the array as ``.x`` / ``.r``,
- the harmless helpers such files need (``copy_reg._reconstructor`` restricted to those stubs,
  ``set``, ``frozenset``, ``_codecs.encode`` of text to latin-1 bytes).

Anything else (``os.system``, ``builtins.eval``, ``subprocess.Popen``, ...) is refused with a
:class:`~smplify.errors.ModelFileError` naming the file and the global, before it can run.
"""

from __future__ import annotations

import codecs
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from smplify.errors import ModelFileError

__all__ = ["ChumpyStub", "SparseStub", "load_restricted_pickle", "to_array"]


class ChumpyStub:
    """Inert stand-in for any chumpy class; the pickled state is kept as plain data.

    Attributes:
        chumpy_class: ``"module.Name"`` of the chumpy class the pickle named.
        state: the pickled state (for ``chumpy.ch.Ch``, a dict whose ``"x"`` is the array).
    """

    chumpy_class = "chumpy.ch.Ch"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.state: Any = {"args": args, **kwargs}

    def __setstate__(self, state: Any) -> None:
        self.state = state

    @property
    def x(self) -> Any:
        """The stored value of a plain ``Ch`` (its ``x`` term), or ``None``."""
        return self.state.get("x") if isinstance(self.state, dict) else None

    @property
    def r(self) -> np.ndarray:
        """The value as a NumPy array; only plain ``Ch`` nodes (with an ``x``) have one here."""
        value = self.x
        if value is None:
            raise ValueError(f"chumpy {self.chumpy_class} expression has no stored value 'x'")
        return to_array(value)


# The largest dense matrix a sparse record may expand to: SMPL-X's J_regressor is 55 x 10475 (~0.6 M);
# a corrupt shape must not allocate gigabytes.
_MAX_DENSE = 50_000_000


class SparseStub:
    """Inert record of a pickled SciPy sparse matrix; :meth:`toarray` rebuilds it densely."""

    fmt = "csc"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.state: Any = {}

    def __setstate__(self, state: Any) -> None:
        self.state = state

    def toarray(self) -> np.ndarray:
        import scipy.sparse as sp

        st = self.state if isinstance(self.state, dict) else {}
        shape = st.get("_shape", st.get("shape"))
        if shape is None:
            raise ValueError("sparse matrix without a shape")
        try:
            shape = tuple(int(s) for s in shape)
            if len(shape) != 2 or min(shape) < 0 or shape[0] * shape[1] > _MAX_DENSE:
                raise ValueError(f"sparse matrix of shape {shape}")
            data = np.asarray(st["data"], dtype=np.float64)
            if self.fmt in ("csc", "csr"):
                cls = sp.csc_matrix if self.fmt == "csc" else sp.csr_matrix
                mat = cls((data, np.asarray(st["indices"]), np.asarray(st["indptr"])), shape=shape)
                # SciPy trusts indices/indptr given this way: out-of-range ones segfault toarray().
                mat.check_format(full_check=True)
            else:  # coo_matrix checks its row and column indices against the shape itself
                coords = st.get("coords") or (st["row"], st["col"])
                mat = sp.coo_matrix((data, (np.asarray(coords[0]), np.asarray(coords[1]))), shape=shape)
            return np.asarray(mat.toarray())
        except (KeyError, TypeError, IndexError, OverflowError) as e:  # a corrupt record: say so as ValueError
            raise ValueError(f"corrupt sparse matrix ({type(e).__name__}: {e})") from None


def _sparse_class(fmt: str) -> type:
    return type(f"{fmt}_matrix_stub", (SparseStub,), {"fmt": fmt})


_SPARSE = {fmt: _sparse_class(fmt) for fmt in ("csc", "csr", "coo")}
_CHUMPY: dict[str, type] = {}
_OBJECT = object()  # stands for builtins.object inside copy_reg._reconstructor calls only


def _chumpy_class(module: str, name: str) -> type:
    key = f"{module}.{name}"
    if key not in _CHUMPY:
        _CHUMPY[key] = type(f"{name}_stub", (ChumpyStub,), {"chumpy_class": key})
    return _CHUMPY[key]


def _safe_reconstructor(cls: Any, base: Any, state: Any) -> Any:
    """``copy_reg._reconstructor`` for our stubs only (protocol-0/1 pickles of plain objects)."""
    if not (isinstance(cls, type) and issubclass(cls, (ChumpyStub, SparseStub)) and base is _OBJECT):
        raise pickle.UnpicklingError(f"copy_reg._reconstructor on {cls!r}, {base!r} is not allowed")
    return cls.__new__(cls)


def _safe_codecs_encode(text: Any, encoding: str = "utf-8") -> bytes:
    """``_codecs.encode`` as Python 3 pickles use it for ``bytes`` (text to latin-1 only)."""
    if not isinstance(text, str) or encoding.replace("-", "").lower() != "latin1":
        raise pickle.UnpicklingError("_codecs.encode is allowed only for str -> latin-1 bytes")
    return codecs.encode(text, "latin-1")


def _numpy_globals() -> dict[tuple[str, str], Any]:
    reconstruct = np.ndarray.__reduce__(np.zeros(1))[0]
    scalar = np.float64(0).__reduce__()[0]
    allowed: dict[tuple[str, str], Any] = {("numpy", "ndarray"): np.ndarray, ("numpy", "dtype"): np.dtype}
    for mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
        allowed[(mod, "_reconstruct")] = reconstruct
        allowed[(mod, "scalar")] = scalar
    frombuffer = np.zeros(1).__reduce_ex__(5)[0]  # protocol-5 arrays: frombuffer(buf, dtype, ...)
    for mod in ("numpy.core.numeric", "numpy._core.numeric"):
        allowed[(mod, "_frombuffer")] = frombuffer
    return allowed


def _scipy_globals() -> dict[tuple[str, str], Any]:
    allowed = {}
    for fmt, stub in _SPARSE.items():
        for mod in ("scipy.sparse", f"scipy.sparse.{fmt}", f"scipy.sparse._{fmt}"):
            allowed[(mod, f"{fmt}_matrix")] = stub
            allowed[(mod, f"{fmt}_array")] = stub
    return allowed


_ALLOWED: dict[tuple[str, str], Any] = {
    **_numpy_globals(),
    **_scipy_globals(),
    ("copy_reg", "_reconstructor"): _safe_reconstructor,
    ("copyreg", "_reconstructor"): _safe_reconstructor,
    ("__builtin__", "object"): _OBJECT,
    ("builtins", "object"): _OBJECT,
    ("__builtin__", "set"): set,
    ("builtins", "set"): set,
    ("__builtin__", "frozenset"): frozenset,
    ("builtins", "frozenset"): frozenset,
    ("_codecs", "encode"): _safe_codecs_encode,
}


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: Any, path: Path) -> None:
        super().__init__(file, encoding="latin1")
        self._path = path

    def find_class(self, module: str, name: str) -> Any:
        found = _ALLOWED.get((module, name))
        if found is not None:
            return found
        if (module == "chumpy" or module.startswith("chumpy.")) and name.isidentifier():
            return _chumpy_class(module, name)
        raise ModelFileError(
            f"{self._path}: refused to load the Python global '{module}.{name}' from this pickle "
            "(a model pickle may only build NumPy arrays, SciPy sparse matrices and chumpy "
            "arrays; this file is not an official SMPL/SMPL+H/SMPL-X model or has been altered). "
            "Use the file as downloaded from the official site, or its .npz version."
        )

    def persistent_load(self, pid: Any) -> Any:
        raise ModelFileError(f"{self._path}: pickle uses persistent ids, which a model file never does")


def load_restricted_pickle(path: str | Path) -> Any:
    """Unpickle ``path`` with the restricted unpickler (``encoding="latin1"`` for Python 2 files).

    Raises:
        ModelFileError: the file is missing or unreadable, is not a pickle, is truncated, or names
            a global outside the allow-list (which is then never imported or called).
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return _RestrictedUnpickler(fh, path).load()
    except ModelFileError:
        raise
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read the model file ({exc.strerror or exc}); "
                             "check the path and its permissions") from None
    except Exception as exc:  # corrupt data raises many types (UnpicklingError, EOFError, ...)
        raise ModelFileError(
            f"{path}: not a readable model pickle ({type(exc).__name__}: {exc}); the file is "
            "corrupt or truncated: download it again from the official site"
        ) from None


def to_array(value: Any) -> np.ndarray:
    """A loaded value (array, chumpy stub, sparse record, list) as a plain NumPy array.

    Raises:
        ValueError: the value is none of these, or a chumpy expression without a stored value.
    """
    if isinstance(value, ChumpyStub):
        return value.r
    if isinstance(value, SparseStub):
        return value.toarray()
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            raise ValueError("object array where numbers were expected")
        return value
    if isinstance(value, (list, tuple, int, float, np.generic)):
        arr = np.asarray(value)
        if arr.dtype == object:
            raise ValueError("ragged or non-numeric sequence")
        return arr
    raise ValueError(f"unexpected {type(value).__name__} where an array was expected")
