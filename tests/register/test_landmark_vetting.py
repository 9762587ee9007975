"""The triangulated landmarks against the scan: far ones dropped, the face's put on the skin."""

import numpy as np
import pytest


def test_face_points_put_on_the_scan_body_points_kept_far_ones_dropped():
    from smplify.register.landmarks_auto import vet_on_scan

    g = np.linspace(-0.5, 0.5, 101)
    pts = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    pts = np.hstack([pts, np.zeros((len(pts), 1))])          # the plane z = 0, 1 cm grid
    X = np.zeros((33, 3))
    X[:, :2] = np.random.default_rng(3).uniform(-0.3, 0.3, (33, 2)).round(2)
    X[:, 2] = 0.02                                            # everything 2 cm off the skin
    X[0, 2], X[20, 2], X[25] = 0.08, 0.2, np.nan              # a face point too far to snap, a dropped joint
    Y, ok = vet_on_scan(X, pts, 0.12, 0.05)
    assert np.allclose(Y[1:11, 2], 0.0) and np.allclose(Y[1:5, :2], X[1:5, :2])   # the face on the skin
    assert Y[0, 2] == pytest.approx(0.08) and np.allclose(Y[11:17, 2], 0.02)      # the rest as they were
    assert not ok[20] and np.isnan(Y[20]).all() and not ok[25] and ok[:20].all()


def test_knuckles_put_on_the_skin_of_all_round_scans_only():
    from smplify.register.landmarks_auto import vet_on_scan

    pts = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 101), np.linspace(-0.5, 0.5, 101), [0.0]), -1).reshape(-1, 3)
    X = np.zeros((33, 3))
    X[:, 2] = 0.02
    assert np.allclose(vet_on_scan(X, pts, 0.12, 0.05)[0][17:23, 2], 0.0)
    assert np.allclose(vet_on_scan(X, pts, 0.12, 0.05, knuckles=False)[0][17:23, 2], 0.02)
