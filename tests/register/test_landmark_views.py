"""The landmark renders: drawn by the software renderer unless one is given, so a registration
process never imports pyrender or probes OpenGL for them."""

import subprocess
import sys

_SCRIPT = """
import sys, numpy as np
from smplify.register.inputs import scan_from_arrays
from smplify.register.landmarks_auto import render_views
rng = np.random.default_rng(0)
a, h = rng.uniform(0, 2 * np.pi, 4000), rng.uniform(0, 1.7, 4000)
pts = np.stack([0.15 * np.cos(a), h, 0.1 * np.sin(a)], 1)
views = render_views(scan_from_arrays(pts, units="m", up="+y"), 3)
img = views[0][0]
assert len(views) == 3 and img.shape == (400, 300, 3)
assert (np.abs(img.astype(int) - img[0, 0].astype(int)).sum(-1) > 30).mean() > 0.05, "nothing drawn"
print("pyrender" in sys.modules, "OpenGL" in sys.modules)
"""


def test_views_drawn_without_pyrender():
    out = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=300,
                         env={"SMPLIFY_RENDERER": "", "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-2:] == ["False", "False"]


def test_splats_kept_for_the_next_picture_until_the_scan_is_turned():
    import numpy as np

    from smplify.register.inputs import scan_from_arrays
    from smplify.register.pipeline import flip_upside_down
    from smplify.register.render_mesh import scan_render_mesh

    rng = np.random.default_rng(1)
    a, h = rng.uniform(0, 2 * np.pi, 3000), rng.uniform(0, 1.7, 3000)
    scan = scan_from_arrays(np.stack([0.15 * np.cos(a), h, 0.1 * np.sin(a)], 1), units="m", up="+y")
    first = scan_render_mesh(scan)
    assert scan_render_mesh(scan) is first                       # the report reuses the landmark views' splats
    flip_upside_down(scan)                                       # new points: new splats, on the turned scan
    turned = scan_render_mesh(scan)
    assert turned is not first
    assert np.median(turned[0][:, 1]) < 0 < np.median(first[0][:, 1])
