"""Live-round pairs: a row is paired again only once one of its points moved more than the tolerance."""

import numpy as np

from smplify.fitting.live_pairs import LivePairs


def _pairer(calls):
    def pair(rows):
        calls.append(list(rows))
        return (np.full((len(rows), 4), float(len(calls))),)
    return pair


def test_rows_are_paired_again_only_once_they_moved():
    lp, calls = LivePairs(0.005), []
    pts = np.zeros((3, 10, 3))
    first = lp.get(pts, (0, 0, 0), _pairer(calls))[0]
    assert calls == [[0, 1, 2]]
    moved = pts.copy()
    moved[:, :, 0] += 0.004                      # every row 4 mm: kept
    assert lp.get(moved, (0, 0, 0), _pairer(calls))[0] is first and len(calls) == 1
    moved[1, 3, 1] += 0.004                      # one point of row 1 now 5.7 mm from where it was paired
    out = lp.get(moved, (0, 0, 0), _pairer(calls))[0]
    assert calls[-1] == [1] and (out[1] == 2).all() and (out[[0, 2]] == 1).all()
    assert (first == 1).all()                    # the array handed out before is not changed
    moved[0] += 0.0015                           # row 0: 5.5 mm from its pairing (drift adds up)
    lp.get(moved, (0, 0, 0), _pairer(calls))
    assert calls[-1] == [0]


def test_other_rows_or_no_tolerance_pair_every_row():
    calls = []
    lp = LivePairs(0.005)
    pts = np.zeros((2, 5, 3))
    lp.get(pts, (0, 1), _pairer(calls))
    lp.get(pts[:1], (0,), _pairer(calls))        # fewer rows (a problem converged): all again
    lp.get(pts[:1], (1,), _pairer(calls))        # other frames
    assert calls == [[0, 1], [0], [0]]
    lp.reset()
    lp.get(pts[:1], (1,), _pairer(calls))
    assert len(calls) == 4
    lp0 = LivePairs(0.0)
    lp0.get(pts, (0, 1), _pairer(calls))
    lp0.get(pts, (0, 1), _pairer(calls))
    assert calls[-2:] == [[0, 1], [0, 1]]
