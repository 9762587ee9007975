"""Overlay videos: an OpenCV ``VideoWriter`` that picks a browser-playable codec when it can.

``codec="auto"`` tries, in order: H.264 (``avc1``; plays everywhere and encodes fast, but the pip
OpenCV wheels usually ship without an H.264 encoder), then MPEG-4 Part 2 (``mp4v``; fast, plays in
VLC/QuickTime/ffmpeg but not in browsers). VP9 (``vp09``; plays in Chrome, Firefox, Edge and
Safari 14+) is there on request only: OpenCV's VP9 encoder cannot be told to hurry and takes
0.26 CPU-s per 540x960 frame, as long as a video's detection and fitting together (mp4v: 0.003 s). :attr:`VideoWriter.codec`
says which one was used. The file appears under its name only when :meth:`VideoWriter.close`
succeeds (written to a temporary file beside it, then ``os.replace``).

>>> with VideoWriter("overlay.mp4", fps=30) as w:          # doctest: +SKIP
...     for frame in frames:
...         w.write(frame)                                  # (H, W, 3) uint8 BGR
>>> w.codec                                                 # doctest: +SKIP
'mp4v'
"""

from __future__ import annotations

import contextlib
import errno
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from smplify.errors import ConfigError, OutputError, ShapeError
from smplify.util.atomic import sweep_stale_temps, temp_prefix, write_error

__all__ = ["VideoWriter", "BROWSER_CODECS", "AUTO_CODECS"]

AUTO_CODECS = ("avc1", "mp4v")
BROWSER_CODECS = frozenset({"avc1", "vp09"})


@contextlib.contextmanager
def _quiet_stderr():
    """Silence FFmpeg's own messages (written to fd 2) while encoders are probed."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


class VideoWriter:
    """Write BGR frames to a video file.

    Args:
        path: output file (``.mp4`` recommended).
        fps: frames per second.
        size: ``(width, height)``; default: the first frame's size.
        codec: ``"auto"`` or a FourCC (``"avc1"``, ``"vp09"``, ``"mp4v"``, ...).
        quiet: don't print the one-line note when the codec is not browser-playable.

    Raises:
        OutputError: no codec can be opened for ``path`` (its folder must exist and be writable).
        ShapeError: a frame of another size or not ``(H, W, 3)`` uint8.
    """

    def __init__(self, path: str | os.PathLike, fps: float, size: tuple[int, int] | None = None,
                 codec: str = "auto", quiet: bool = False) -> None:
        if not fps or fps <= 0:
            raise ConfigError(f"video fps must be positive, got {fps}")
        self.path = Path(path)
        self.fps = float(fps)
        self.size = None if size is None else (int(size[0]), int(size[1]))
        self.codec: str | None = None
        self.frames = 0
        self._want = AUTO_CODECS if codec == "auto" else (codec,)
        self._quiet = quiet
        self._writer = None
        self._tmp: Path | None = None
        if self.size is not None:
            self._open(self.size)

    @property
    def browser_playable(self) -> bool:
        return self.codec in BROWSER_CODECS

    def _open(self, size: tuple[int, int]) -> None:
        import cv2

        suffix = self.path.suffix or ".mp4"
        try:
            fd, tmp = tempfile.mkstemp(prefix=temp_prefix(self.path), suffix=".tmp" + suffix, dir=self.path.parent)
            os.close(fd)
        except OSError as e:
            raise OutputError(f"cannot write video {str(self.path)!r} ({e.strerror or e}); check that its "
                              f"folder exists and is writable") from None
        tried = []
        with _quiet_stderr():
            log = getattr(getattr(cv2, "utils", None), "logging", None)
            old = log.getLogLevel() if log is not None else None
            if old is not None:
                log.setLogLevel(log.LOG_LEVEL_SILENT)
            try:
                for cc in self._want:
                    w = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*cc), self.fps, size)
                    if w.isOpened():
                        self._writer, self.codec = w, cc
                        break
                    w.release()
                    tried.append(cc)
            finally:
                if old is not None:
                    log.setLogLevel(old)
        if self._writer is None:
            Path(tmp).unlink(missing_ok=True)
            raise OutputError(f"cannot encode video {str(self.path)!r}: this OpenCV has no encoder for "
                              f"{', '.join(tried)}; try --video-codec mp4v or a .avi file name")
        self._tmp = Path(tmp)
        self.size = size
        if not self._quiet and not self.browser_playable:
            print(f"smplify: note: {self.path.name} uses the {self.codec!r} codec (this OpenCV has no H.264 "
                  f"encoder), which browsers do not play; --video-codec vp09 plays in browsers (slower), or "
                  f"convert with ffmpeg -i {self.path.name} -c:v libx264 -pix_fmt yuv420p out.mp4", file=sys.stderr)

    def write(self, frame_bgr: np.ndarray) -> None:
        """Append one ``(H, W, 3)`` uint8 BGR frame."""
        f = np.asarray(frame_bgr)
        if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ShapeError(f"video frame has shape {f.shape} and dtype {f.dtype}, expected (H, W, 3) uint8")
        if self._writer is None:
            if self._tmp is not None:
                raise OutputError(f"video {str(self.path)!r} is already closed")
            self._open((f.shape[1], f.shape[0]))
        if (f.shape[1], f.shape[0]) != self.size:
            raise ShapeError(f"video frame is {f.shape[1]}x{f.shape[0]}, expected {self.size[0]}x{self.size[1]} "
                             f"(every frame of {self.path.name} must have the first frame's size)")
        self._writer.write(np.ascontiguousarray(f))
        self.frames += 1

    def close(self) -> Path | None:
        """Finish the file and move it into place; returns its path (``None`` if no frame came)."""
        if self._writer is None:
            return None
        self._writer.release()
        self._writer = None
        if self.frames:
            self._check_readable()
        try:
            os.chmod(self._tmp, 0o644)  # mkstemp makes 0600; a video is as readable as the other outputs
            os.replace(self._tmp, self.path)
            sweep_stale_temps(self.path)
        except OSError as e:
            raise write_error(self.path, e) from None
        return self.path

    def _check_readable(self) -> None:
        """OpenCV's encoder drops frames it cannot write (a full disk) with only a warning and then
        leaves a file without its index: open it again before it replaces ``path``."""
        import cv2

        cap = cv2.VideoCapture(str(self._tmp))
        ok = cap.isOpened() and cap.read()[0]
        cap.release()
        if ok:
            return
        self._tmp.unlink(missing_ok=True)
        st = os.statvfs(self.path.parent)
        if st.f_bavail * st.f_frsize < 1 << 20:
            raise write_error(self.path, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
        raise OutputError(f"cannot write video {str(self.path)!r}: the encoder left an unreadable file "
                          f"({self.frames} frames written); check the output folder's disk")

    def abort(self) -> None:
        """Drop the partial file (the target is left as it was)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
