"""One smplify run at a time per output folder: a lock file inside ``--out``.

Two runs on one ``--out`` would fit the same images twice, race on a video's checkpoints (each
believing a window is still to do) and overwrite each other's summaries. The second run stops at
once with an error naming the folder instead of waiting: a user who started it by mistake learns so
now, and a script can wait on the first run itself. The lock is an OS file lock (``filelock``), so
a run killed with SIGKILL releases it. On POSIX the lock file is removed when the run ends (an
empty folder stays empty when every input failed); a run killed with SIGKILL leaves it, and the
next run takes it over.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator

from smplify.errors import OutputError

__all__ = ["LOCK_NAME", "out_lock"]

LOCK_NAME = ".smplify.lock"


def _busy(folder: Path) -> OutputError:
    return OutputError(f"another smplify run is writing to {str(folder)!r}; wait for it to finish, "
                       f"or give another --out")


@contextlib.contextmanager
def out_lock(out: str | os.PathLike) -> Iterator[Path]:
    """Hold the lock of the output folder ``out`` (created if needed) for the ``with`` block.

    Raises:
        OutputError: another process holds it ("another smplify run is writing to DIR").
    """
    from smplify.util.atomic import ensure_output_dir

    folder = ensure_output_dir(out)
    path = folder / LOCK_NAME
    try:
        import fcntl
    except ImportError:  # Windows: filelock's lock; its empty file stays in the folder
        yield from _filelock(folder, path)
        return
    fd = _flock(fcntl, folder, path)
    try:
        yield folder
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)  # before unlocking, so a waiting run sees the path gone (see _flock)
        os.close(fd)


def _flock(fcntl, folder: Path, path: Path) -> int:
    """A descriptor of ``path`` holding an exclusive flock. A run that locked a file another run
    had already unlinked on release (the inode differs from the path's) tries again."""
    for _ in range(5):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise _busy(folder) from None
        try:
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)
    raise _busy(folder)


def _filelock(folder: Path, path: Path) -> Iterator[Path]:
    from filelock import FileLock, Timeout

    lock = FileLock(str(path))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise _busy(folder) from None
    try:
        yield folder
    finally:
        lock.release()
