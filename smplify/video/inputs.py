"""Frame sources of a video run: a video file, a folder of frames, a glob, or a text file of paths.

:class:`FrameSource` lists the selected frame numbers (``--start``, ``--end``, ``--every``) and
decodes them with OpenCV; a frame that cannot be decoded comes out as a :class:`Frame` with
``error`` set (the run records it and goes on). :class:`Prefetcher` decodes and detects in a
background thread, ahead of the fitting (OpenCV and onnxruntime release the GIL, so decoding,
detection and fitting overlap on a multi-core CPU).

Frame numbers are 0-based positions in the source (video frame number, or position in the sorted
list of images), before ``--every`` is applied.
"""

from __future__ import annotations

import dataclasses
import glob as _glob
import os
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from smplify.errors import ConfigError, InputFileError
from smplify.util.ahead import Ahead

__all__ = ["Frame", "FrameSource", "Prefetcher", "VIDEO_EXTENSIONS", "is_video_input"]

VIDEO_EXTENSIONS = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".flv")
_IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff", ".jp2", ".pgm", ".ppm")
#: consecutive unreadable frames after which a video is taken to have ended early
_MAX_CONSECUTIVE_FAILURES = 25


def is_video_input(spec: str | os.PathLike) -> bool:
    """True when ``spec`` is something :class:`FrameSource` reads as one sequence: a video file,
    a folder, a glob pattern (``*``, ``?``, ``[``) or a ``.txt`` list of image paths."""
    s = str(spec)
    p = Path(s)
    if p.suffix.lower() in VIDEO_EXTENSIONS or p.suffix.lower() == ".txt":
        return True
    if p.is_dir():
        return True
    return any(c in s for c in "*?[") and not p.exists()


def _natural_key(p: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p)]


@dataclasses.dataclass
class Frame:
    """One selected frame.

    Attributes:
        index: frame number in the source (0-based, before ``--every``).
        image: ``(H, W, 3)`` uint8 BGR, or ``None`` when it failed to decode.
        path: the image file (frame folders, globs, lists), else ``None``.
        error: why the frame could not be decoded (or detected), else ``None``.
        people: the detector's people, when a :class:`Prefetcher` ran the detector.
    """

    index: int
    image: np.ndarray | None
    path: str | None = None
    error: str | None = None
    people: list | None = None


class FrameSource:
    """The frames of one video / frame folder / glob / list file.

    Args:
        source: a video file (anything OpenCV's FFmpeg backend decodes), a folder of images
            (sorted by name, numbers compared as numbers), a glob pattern, or a ``.txt`` file
            with one image path per line (relative paths are relative to the list file; blank
            lines and lines starting with ``#`` are skipped).
        every: keep every ``every``-th frame (>= 1).
        start: first frame number (inclusive).
        end: last frame number (exclusive), or ``None`` for the end of the source.
        fps: frame rate for image sequences (videos use their own rate).

    Attributes:
        kind: ``"video"`` or ``"images"``.
        fps: frames per second of the source (before ``every``).
        width, height: frame size in pixels (of the first readable frame).
        indices: the selected frame numbers (for videos from the container's frame count,
            which can be approximate; decoding stops at the real end).
    """

    def __init__(self, source: str | os.PathLike, *, every: int = 1, start: int = 0, end: int | None = None,
                 fps: float = 30.0) -> None:
        if every < 1:
            raise ConfigError(f"--every {every} must be >= 1")
        if start < 0:
            raise ConfigError(f"--start {start} must be >= 0")
        if end is not None and end <= start:
            raise ConfigError(f"--end {end} must be greater than --start {start}")
        self.source = str(source)
        self.every, self.start, self.end = int(every), int(start), end
        p = Path(self.source)
        self._paths: list[str] | None = None
        if p.is_dir():
            self._paths = sorted((str(q) for q in p.iterdir() if q.is_file() and q.suffix.lower() in _IMAGE_EXTENSIONS),
                                 key=_natural_key)
            if not self._paths:
                raise InputFileError(f"folder {self.source!r} holds no image files ({', '.join(_IMAGE_EXTENSIONS)})")
        elif p.suffix.lower() == ".txt":
            if not p.is_file():
                raise InputFileError(f"frame list {self.source!r} does not exist; check the path")
            lines = [ln.strip() for ln in p.read_text(encoding="utf-8").splitlines()]
            self._paths = [str((p.parent / ln) if not os.path.isabs(ln) else Path(ln))
                           for ln in lines if ln and not ln.startswith("#")]
            if not self._paths:
                raise InputFileError(f"frame list {self.source!r} lists no image paths (one path per line)")
        elif not p.exists() and any(c in self.source for c in "*?["):
            self._paths = sorted(_glob.glob(self.source), key=_natural_key)
            if not self._paths:
                raise InputFileError(f"glob {self.source!r} matches no files; quote it so the shell "
                                     "does not expand it, and check the pattern")
        elif not p.is_file():
            raise InputFileError(f"video {self.source!r} does not exist; check the path")
        if self._paths is not None:
            self.kind = "images"
            self.fps = float(fps)
            n = len(self._paths)
            self.width, self.height = self._probe_images()
        else:
            import cv2

            self.kind = "video"
            from smplify.io.video_writer import _quiet_stderr

            with _quiet_stderr():  # FFmpeg prints its own line ("moov atom not found") for broken files
                cap = cv2.VideoCapture(self.source)
            if not cap.isOpened():
                raise InputFileError(f"cannot open video {self.source!r}: it is corrupt, truncated or not a video "
                                     f"OpenCV reads ({', '.join(VIDEO_EXTENSIONS)}); check the file or re-encode "
                                     "it (e.g. ffmpeg -i IN -c:v libx264 OUT.mp4)")
            self.fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) or float(fps)
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            self.width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH) or 0)
            self.height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT) or 0)
            if self.width <= 0 or self.height <= 0:  # a damaged stream header: size from a decoded frame
                with _quiet_stderr():
                    ok, img = cap.read()
                if not ok or img is None or img.size == 0:
                    cap.release()
                    raise InputFileError(f"video {self.source!r} cannot be decoded (OpenCV reads a "
                                         f"{self.width}x{self.height} frame size and no frame); check the file "
                                         "or re-encode it (e.g. ffmpeg -i IN -c:v libx264 OUT.mp4)")
                self.height, self.width = int(img.shape[0]), int(img.shape[1])
            cap.release()
            if n <= 0:
                raise InputFileError(f"video {self.source!r} reports no frames; re-encode it "
                                     "(e.g. ffmpeg -i IN -c:v libx264 OUT.mp4)")
        stop = n if end is None else min(int(end), n)
        self.indices: list[int] = list(range(self.start, stop, self.every))
        if not self.indices:
            sel = f"--start {start}" + (f" / --end {end}" if end is not None else "")
            raise ConfigError(f"{sel} select no frames of {self.source!r} "
                              f"({n} frames)")

    def _probe_images(self) -> tuple[int, int]:
        import cv2

        for path in self._paths[:50]:
            img = cv2.imread(path, cv2.IMREAD_COLOR)
            if img is not None:
                return int(img.shape[1]), int(img.shape[0])
        raise InputFileError(f"none of the first images of {self.source!r} can be read "
                             f"(first: {self._paths[0]!r})")

    @property
    def name(self) -> str:
        """A short name of the source (file stem or folder name)."""
        p = Path(self.source)
        return p.stem if p.suffix else (p.name or "frames")

    def __len__(self) -> int:
        return len(self.indices)

    def frames(self, skip_before: int | None = None) -> Iterator[Frame]:
        """Decode the selected frames in order, from frame number ``skip_before`` on (resume).

        Yields:
            :class:`Frame` per selected index (``image=None, error=...`` when it fails to decode).
        """
        wanted = [i for i in self.indices if skip_before is None or i >= skip_before]
        if self.kind == "images":
            yield from self._image_frames(wanted)
        else:
            yield from self._video_frames(wanted)

    def _image_frames(self, wanted: list[int]) -> Iterator[Frame]:
        import cv2

        for i in wanted:
            path = self._paths[i]
            img = None
            err = None
            try:
                if not os.path.isfile(path):
                    err = f"image file {path!r} does not exist; check the frame list or folder"
                else:
                    img = cv2.imread(path, cv2.IMREAD_COLOR)
                    if img is None:
                        err = f"cannot decode image {path!r}: the file is empty, corrupt or not an image; replace or drop it"
            except cv2.error as e:  # pragma: no cover - OpenCV raises for some broken files
                err = f"OpenCV cannot decode image {path!r}: {e}"
            if img is not None and (img.shape[1], img.shape[0]) != (self.width, self.height):
                err = (f"image {path!r} is {img.shape[1]}x{img.shape[0]}, the sequence is "
                       f"{self.width}x{self.height}; frames of one sequence must share a size")
                img = None
            yield Frame(i, img, path, err)

    def _video_frames(self, wanted: list[int]) -> Iterator[Frame]:
        import cv2

        if not wanted:
            return
        cap = cv2.VideoCapture(self.source)
        try:
            want = set(wanted)
            last = wanted[-1]
            pos = 0
            fails = 0
            while pos <= last:
                if pos not in want:
                    ok = cap.grab()
                    img = None
                else:
                    ok, img = cap.read()
                if ok:
                    fails = 0
                    if pos in want:
                        if img is None or img.ndim != 3 or (img.shape[1], img.shape[0]) != (self.width, self.height):
                            yield Frame(pos, None, None, f"frame {pos} of {self.source!r} decoded to a bad image")
                        else:
                            yield Frame(pos, img)
                else:
                    fails += 1
                    if pos in want:
                        yield Frame(pos, None, None, f"frame {pos} of {self.source!r} failed to decode")
                    if fails >= _MAX_CONSECUTIVE_FAILURES:
                        for j in wanted:
                            if j > pos:
                                yield Frame(j, None, None, f"frame {j} of {self.source!r} failed to decode "
                                                            f"(the video ended early after frame {pos - fails})")
                        return
                pos += 1
        finally:
            cap.release()


class Prefetcher(Ahead):
    """Iterate frames decoded and detected in a background thread, ``depth`` frames ahead.

    Args:
        frames: an iterator of :class:`Frame` (e.g. :meth:`FrameSource.frames`).
        detector: an object with ``detect(image_bgr, image_path=...) -> list[Keypoints2D]``, or
            ``None`` (frames come out without ``people``).
        depth: queue length (frames decoded ahead).
        reset_at: frame indices before which the detector's ``reset()`` runs, if it has one (a
            video's window starts: each window detected alike whether the run resumed or not).

    A detection failure (any exception from the detector) marks the frame with ``error``.
    Use as a context manager, or call :meth:`close`, so the thread stops when the consumer does.
    """

    def __init__(self, frames: Iterator[Frame], detector=None, depth: int = 8,
                 reset_at: frozenset[int] = frozenset()) -> None:
        self._frames = frames
        self._detector = detector
        self._reset_at = reset_at  # frame indices where a tracking detector forgets its people
        super().__init__(self._detected, depth=depth, name="smplify-prefetch")

    def _detected(self) -> Iterator[Frame]:
        reset = getattr(self._detector, "reset", None)
        for fr in self._frames:
            if fr.index in self._reset_at and reset is not None:
                reset()
            if fr.image is not None and self._detector is not None:
                try:
                    fr.people = list(self._detector.detect(fr.image, image_path=fr.path))
                except Exception as e:  # noqa: BLE001 - a bad frame must not stop the run
                    fr.error = f"detection failed on frame {fr.index}: {type(e).__name__}: {e}"
                    fr.people = None
            yield fr

    def close(self) -> None:
        """Stop the background thread (frames not yet consumed are dropped)."""
        super().close()
        close = getattr(self._frames, "close", None)
        if close is not None and not self._thread.is_alive():
            close()
