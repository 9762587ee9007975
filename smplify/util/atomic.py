"""Atomic file writes: write to a temporary file in the target's folder, then ``os.replace``.

A reader never sees a half-written file, and an interrupted run leaves either the old file or the
new one. Every output writer of smplify goes through these helpers.

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = atomic_write_text(d / "a.txt", "hello")
>>> (d / "a.txt").read_text()
'hello'
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import tempfile
from glob import escape as glob_escape
from pathlib import Path
from typing import Iterator

from smplify.errors import OutputError

__all__ = ["write_error", "atomic_path", "atomic_write_bytes", "atomic_write_text", "atomic_save_npz",
           "atomic_torch_save", "ensure_output_dir", "temp_prefix", "sweep_stale_temps"]


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_FILE_MODE = _file_mode()


def temp_prefix(path: Path) -> str:
    """The name start of ``path``'s temporary files: ``.<stem>.<pid>.``, so that a later run can
    tell the leftovers of a killed process (:func:`sweep_stale_temps`) from a live writer's file."""
    return f".{path.stem}.{os.getpid()}."


_FULL = (errno.ENOSPC, errno.EDQUOT)


def write_error(path: Path, e: OSError, hint: str = "check the output folder exists and is writable") -> OutputError:
    """The one-line :class:`OutputError` for a failed write of ``path``. A full disk (or quota) names
    the folder, since freeing space there (or another ``--out``) is the fix, not anything about the file."""
    path = Path(path)
    if e.errno in _FULL:
        return OutputError(f"no space left in output folder {str(path.parent)!r} (writing {path.name!r}: "
                           f"{e.strerror or e}); free space there or choose another --out")
    return OutputError(f"cannot write {str(path)!r} ({e.strerror or e}); {hint}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: a process of another user holds the number
        return True
    return True


def sweep_stale_temps(path: Path) -> None:
    """Remove temporary files of ``path`` left by processes no longer running (a SIGKILL mid-write:
    the ``os.replace`` never came). Files of live processes are left alone."""
    for tmp in path.parent.glob(f".{glob_escape(path.stem)}.*.tmp*"):
        pid = tmp.name[len(path.stem) + 2:].split(".", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            with contextlib.suppress(OSError):
                tmp.unlink()


def ensure_output_dir(path: str | os.PathLike) -> Path:
    """Create ``path`` (and parents) if needed and check it is a writable folder.

    Raises:
        OutputError: naming the folder, when it is a file, cannot be created or is not writable.
    """
    p = Path(path)
    try:
        if p.exists() and not p.is_dir():
            raise OutputError(f"output folder {str(p)!r} is an existing file; give a folder path "
                              f"(e.g. --out {p.with_suffix('')}_out)")
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".smplify-write-test-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OutputError:
        raise
    except OSError as e:
        blocker = next((a for a in p.parents if a.exists() and not a.is_dir()), None)
        if blocker is not None:
            raise OutputError(f"cannot create output folder {str(p)!r}: {str(blocker)!r} is an existing file; "
                              f"give a folder path with --out") from None
        raise OutputError(f"cannot write to output folder {str(p)!r} ({e.strerror or e}); "
                          f"choose a folder you can write to with --out") from None
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, parents: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix); on success it replaces ``path``.

    For libraries that write by file name (``cv2.imwrite``, ``trimesh.export``, ``torch.save``):
    they see the real suffix, so they pick the right format. On an exception the temporary file is
    removed and ``path`` is left untouched. ``parents=True`` first creates the missing folders
    of ``path``.

    Raises:
        OutputError: when the folder cannot be created or written.
    """
    path = Path(path)
    try:
        if parents:
            path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path), suffix=path.suffix + ".tmp" + path.suffix,
                                   dir=path.parent)
        os.close(fd)
    except OSError as e:
        raise write_error(path, e) from None
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with contextlib.suppress(OSError):  # mkstemp makes 0600 files; give the usual permissions
            os.chmod(tmp_path, _FILE_MODE)
        os.replace(tmp_path, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        if isinstance(e, OSError) and (e.errno in _FULL or e.filename == str(tmp_path)):
            raise write_error(path, e) from None  # a full disk in the caller's writer, or the replace
        raise
    sweep_stale_temps(path)


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, parents: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (``parents``: create its folders); returns ``Path(path)``."""
    path = Path(path)
    with atomic_path(path, parents=parents) as tmp:
        try:
            with open(tmp, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        except OSError as e:
            raise write_error(path, e) from None
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8", *,
                      parents: bool = False) -> Path:
    """Write ``text`` to ``path`` atomically (``parents``: create its folders); returns ``Path(path)``."""
    return atomic_write_bytes(path, text.encode(encoding), parents=parents)


def atomic_save_npz(path: str | os.PathLike, arrays: dict, compressed: bool = True, *,
                    parents: bool = False) -> Path:
    """``np.savez(_compressed)`` of ``arrays`` to ``path`` atomically; returns ``Path(path)``.

    Compressed files use zlib level 1, not numpy's 6: 2.5x faster for a fit's ``result.npz``
    (12 against 30 ms a person, float32 vertices that level 6 packs no smaller). The file is
    the same zip of ``.npy`` members that ``np.load`` reads. ``parents=True`` creates the
    missing folders of ``path`` first.
    """
    import zipfile

    import numpy as np

    buf = io.BytesIO()
    if not compressed:
        np.savez(buf, **arrays)
        return atomic_write_bytes(path, buf.getvalue(), parents=parents)
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, a in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=True)
    return atomic_write_bytes(path, buf.getvalue(), parents=parents)


def atomic_torch_save(path: str | os.PathLike, obj, *, parents: bool = False) -> Path:
    """``torch.save(obj, path)`` atomically; returns ``Path(path)`` (torch is imported here, on use).

    ``parents=True`` creates the missing folders of ``path`` first. Errors of ``torch.save``
    itself propagate unchanged; ``path`` is then left as it was.
    """
    import torch

    path = Path(path)
    with atomic_path(path, parents=parents) as tmp:
        torch.save(obj, tmp)
    return path
