"""`OverlayWriter`: ``overlay.mp4`` drawn and encoded in a thread while the video is still fitting.

Each finished window hands its frames (the decoded images it already holds) and their fitted
people to :meth:`OverlayWriter.add`; a background thread poses the meshes, draws them over the
frame (coloured by track id, labelled), scales it and encodes it. The software renderer and the
encoder are numpy / FFmpeg work that releases the GIL, so the overlay costs the fitting little
and is finished moments after the last window. The file appears under its name only when
:meth:`OverlayWriter.close` succeeds.
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path

import numpy as np
import torch

__all__ = ["OverlayWriter", "draw_overlay_frame"]

_END = object()


def draw_overlay_frame(image: np.ndarray | None, index: int, people: list[tuple[int, dict]], body,
                       camera, opts, renderer, size: tuple[int, int]) -> np.ndarray:
    """One ``overlay.mp4`` frame, ``size`` = ``(W, H)``.

    Args:
        image: the frame, ``(H0, W0, 3)`` uint8 BGR, or ``None`` (unreadable: a black frame says so).
        index: its frame index (printed in the corner).
        people: ``[(track_id, {"pose", "shape", "global_orient", "transl"}), ...]``.
        body, camera: the body model and the video's intrinsics.
        opts, renderer: :class:`~smplify.io.options.OutputOptions` (its ``scale``) and a renderer.
    """
    import cv2

    from smplify.render.colors import person_color, to_bgr255
    from smplify.render.scene import SceneMesh
    from smplify.render.views import render_overlay

    W, H = size
    if image is None:
        img = np.zeros((H, W, 3), np.uint8)
        cv2.putText(img, f"frame {index}: unreadable", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 255), 2,
                    cv2.LINE_AA)
        return img
    meshes, labels = [], []
    if people:
        tp = {k: torch.as_tensor(np.stack([p[k] for _, p in people])) for k in
              ("pose", "shape", "global_orient", "transl")}
        with torch.no_grad():
            verts = body(**tp, vertices=True).vertices.numpy()
        faces = body.faces.cpu().numpy()
        for (tid, _), v in zip(people, verts):
            meshes.append(SceneMesh(v, faces, person_color(tid)))
            labels.append((tid, v))
    img = render_overlay(image, meshes, camera, opts, renderer=renderer)
    cam_s = camera.scaled(opts.scale)
    for tid, v in labels:
        top = v[np.argmin(v[:, 1])]
        org = (int(cam_s.fx * top[0] / top[2] + cam_s.cx) - 20, max(int(cam_s.fy * top[1] / top[2] + cam_s.cy) - 12, 24))
        cv2.putText(img, f"id {tid}", org, cv2.FONT_HERSHEY_SIMPLEX, 0.9, (0, 0, 0), 5, cv2.LINE_AA)
        cv2.putText(img, f"id {tid}", org, cv2.FONT_HERSHEY_SIMPLEX, 0.9, to_bgr255(person_color(tid)), 2, cv2.LINE_AA)
    cv2.putText(img, f"{index}", (8, H - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
    if img.shape[:2] != (H, W):
        img = cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)
    return img


class OverlayWriter:
    """Write ``overlay.mp4`` frame by frame from a background thread.

    Args:
        path: the video file.
        fps: its frame rate.
        body, camera: the body model and the video's intrinsics.
        scale: output size relative to the video.
        alpha, renderer, codec: see :class:`~smplify.io.options.OutputOptions` and
            :class:`~smplify.io.video_writer.VideoWriter`.
        progress: ``progress(n)`` after each encoded frame, or ``None`` (may be set later).
        depth: frames waiting at most (each holds a decoded image).
    """

    def __init__(self, path: Path, fps: float, body, camera, *, scale: float = 0.5, alpha: float = 0.7,
                 renderer: str = "software", codec: str = "auto", progress=None, depth: int = 48) -> None:
        from smplify.io.options import OutputOptions

        self.path, self.frames, self.progress = Path(path), 0, progress
        W, H = int(round(camera.width * scale)), int(round(camera.height * scale))
        self._size, self._scale = (W - W % 2, H - H % 2), float(scale)
        # frames come in at the overlay's scale, drawn with the camera scaled alike (and cut to even
        # sizes for the encoder at the end)
        cam = camera.scaled(self._scale) if self._scale != 1.0 else camera
        self._args = (fps, body, cam, OutputOptions(alpha=alpha, scale=1.0, renderer=renderer, max_side=0), codec)
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._aborted = False
        self._thread = threading.Thread(target=self._work, name="smplify-overlay", daemon=True)
        self._thread.start()

    def add(self, index: int, image: np.ndarray | None, people: list[tuple[int, dict]]) -> None:
        """Queue one frame (in order), scaled to the overlay's size at once (a queued 1080p frame
        would hold 6 MB); raises what stopped the thread, if anything did."""
        import cv2

        if self._error is not None:
            raise self._error
        if image is not None and self._scale != 1.0:
            cam = self._args[2]
            image = cv2.resize(image, (cam.width, cam.height), interpolation=cv2.INTER_AREA)
        self._q.put((index, image, people))

    def _work(self) -> None:
        from smplify.io.video_writer import VideoWriter
        from smplify.render.renderer import get_renderer

        fps, body, camera, opts, codec = self._args
        size = self._size
        ended = False  # _END taken: an error from here on (the file's close, e.g. a full disk) must not wait for another
        try:
            r = get_renderer(opts.renderer)
            with VideoWriter(self.path, fps, size, codec=codec) as writer:
                while (item := self._q.get()) is not _END:
                    writer.write(draw_overlay_frame(item[1], item[0], item[2], body, camera, opts, r, size))
                    self.frames += 1
                    if self.progress is not None:
                        self.progress(1)
                ended = True
                if self._aborted:
                    raise KeyboardInterrupt  # leaves the writer without a file
        except BaseException as e:  # noqa: BLE001 - raised in the run's thread by add() / close()
            if not self._aborted:
                self._error = e
                while not ended and self._q.get() is not _END:  # let the run's add() calls finish
                    pass

    def close(self) -> Path:
        """Finish the file (waits for the queued frames); raises what went wrong."""
        self._q.put(_END)
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self.path

    def abort(self) -> None:
        """Stop without a file (the temporary one is removed); frames still queued are dropped."""
        self._aborted = True
        while True:
            try:
                self._q.get_nowait()
            except queue.Empty:
                break
        self._q.put(_END)
        self._thread.join(timeout=10.0)
