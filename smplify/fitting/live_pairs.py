"""Correspondences of a ``scan_live`` round, found again for a body only once it has moved.

In a live round (:mod:`~smplify.fitting.scan_data`) the scan terms pair the bodies being
evaluated at every evaluation: a KD-tree of the posed vertices for the scan points' candidate
triangles, a KD-tree query of the model points for their nearest scan samples. Most of a line
search's trials and late iterations move a body by well under a millimetre, where those pairs
do not change or barely do, so each row keeps the pairs of the vertices it was last paired at
until one of its points has moved more than ``tol`` metres from them. The energy stays an exact
function of the parameters between refreshes (the closest of the candidate triangles, the plane
of the paired sample), as in a round that is not live. The registration's default tolerance
is 0 (:data:`LIVE_TOL`): every evaluation pairs again, because the refreshes cost accuracy.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["LIVE_TOL", "LivePairs"]

# metres a point may move before its row is paired again: 0, pairs found at every evaluation.
# 5 mm saved about 0.3 s CPU a scan but cost 1.4 mm of v2v on the full scans and 1.5 on the
# sparse clouds over 8 bodies (the pairs that jump at a refresh upset L-BFGS's curvature pairs;
# docs/tuning.md, "Time of a `smplify register` process")
LIVE_TOL = 0.0


class LivePairs:
    """Per-row pairs of the points they were found for, refreshed once a point moved ``tol``.

    Args:
        tol: metres; 0 pairs again at every evaluation.
    """

    def __init__(self, tol: float):
        self.tol = float(tol)
        self.reset()

    def reset(self) -> None:
        """Forget every row's pairs (a new round: other rows, points or counts)."""
        self._key, self._ref, self._val = None, None, None

    def get(self, points: np.ndarray, key, pair: Callable[[np.ndarray], tuple[np.ndarray, ...]]) -> tuple:
        """The pairs of ``points`` ``(A, P, 3)`` (metres): ``pair(rows)`` (arrays of leading
        dimension ``len(rows)``) for the rows that moved more than ``tol`` since they were last
        paired, the kept pairs for the others. ``key``: what must equal the last call's for its
        rows to be the same bodies (e.g. the batch's frames); anything else pairs every row."""
        A = len(points)
        if self._ref is None or self._key != key or self._ref.shape != points.shape or self.tol <= 0:
            rows = np.arange(A)
        else:
            moved = np.sqrt(((points - self._ref) ** 2).sum(-1)).max(-1)     # (A,)
            rows = np.flatnonzero(moved > self.tol)
            if not len(rows):
                return self._val
        new = pair(rows)
        if len(rows) == A:
            self._key, self._ref, self._val = key, points.copy(), tuple(np.array(v) for v in new)
        else:
            # new arrays: the returned ones may still be held by an evaluation's graph
            self._ref[rows] = points[rows]
            val = tuple(np.array(o) for o in self._val)
            for o, v in zip(val, new):
                o[rows] = v
            self._val = val
        return self._val
