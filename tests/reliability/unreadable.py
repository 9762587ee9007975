"""Which files of an output folder a user could not open: shared by the fault tests and benchmarks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def unreadable_files(out: Path, *, media: bool = False) -> list[Path]:
    """The JSON documents under ``out`` that do not parse, the ``.npz`` files that do not load
    and, with ``media``, the ``.mp4`` files whose first frame does not decode and the ``.png``
    files that do not read."""
    bad = []
    for p in sorted(out.rglob("*")):
        try:
            if p.suffix == ".json":
                json.loads(p.read_text())
            elif p.suffix == ".npz":
                with np.load(p, allow_pickle=False) as z:
                    [z[k] for k in z.files]
            elif media and p.suffix in (".mp4", ".png"):
                import cv2

                ok = cv2.VideoCapture(str(p)).read()[0] if p.suffix == ".mp4" else cv2.imread(str(p)) is not None
                if not ok:
                    raise ValueError(f"{p} does not decode")
        except (ValueError, OSError, EOFError):
            bad.append(p)
    return bad
