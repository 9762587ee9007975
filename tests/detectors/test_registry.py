"""Detector registry: built-ins, file schemes, bare paths and third-party entry points."""

import importlib.metadata
import importlib.util
import json
import textwrap

import numpy as np
import pytest

from smplify.detectors import registry
from smplify.detectors.base import Detector, sort_people
from smplify.detectors.registry import available_detectors, create_detector
from smplify.errors import ConfigError, InputFileError
from smplify.keypoints import Keypoints2D

PLUGIN = textwrap.dedent('''
    import numpy as np
    from smplify.detectors.base import Detector
    from smplify.keypoints import Keypoints2D, get_layout

    class FakeDetector(Detector):
        """A fake plug-in that puts every point at ``offset``."""
        name = "fake"

        def __init__(self, *, layout="coco17", offset=0.0):
            self.layout, self.offset = layout, offset

        def detect(self, image, *, image_path=None):
            k = len(get_layout(self.layout))
            return [Keypoints2D(self.layout, np.full((k, 2), self.offset), np.ones(k))]

    def fixed_layout():
        return FakeDetector()
''')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    (tmp_path / "smplify_fake_plugin.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    eps = [importlib.metadata.EntryPoint("fake", "smplify_fake_plugin:FakeDetector", registry.ENTRY_POINT_GROUP),
           importlib.metadata.EntryPoint("fixed", "smplify_fake_plugin:fixed_layout", registry.ENTRY_POINT_GROUP),
           importlib.metadata.EntryPoint("broken", "smplify_no_such_module:X", registry.ENTRY_POINT_GROUP),
           importlib.metadata.EntryPoint("blazepose", "smplify_fake_plugin:FakeDetector", registry.ENTRY_POINT_GROUP)]

    def fake_entry_points(**kw):
        assert kw == {"group": registry.ENTRY_POINT_GROUP}
        return eps

    monkeypatch.setattr(registry.importlib.metadata, "entry_points", fake_entry_points)


def test_listing_has_builtins_schemes_and_plugins(plugin):
    dets = available_detectors()
    assert list(dets)[0] == "blazepose" and "bundled BlazePose" in dets["blazepose"]  # not shadowed
    for key in ("onnx:PATH", "openpose:PATH", "coco:PATH", "mmpose:PATH", "csv:PATH", "npy:PATH", "fake"):
        assert key in dets and dets[key]
    assert "smplify_fake_plugin:FakeDetector" in dets["fake"]


def test_entry_point_detectors_get_options_and_layout(plugin):
    det = create_detector("fake", layout="body25", offset=3.0)
    (p,) = det.detect(np.zeros((4, 4, 3), np.uint8))
    assert p.layout == "body25" and p.xy[0, 0] == 3.0
    with pytest.raises(ConfigError, match="offsett"):
        create_detector("fake", offsett=1)
    assert create_detector("fixed").layout == "coco17"
    assert create_detector("fixed", layout="coco").layout == "coco17"  # alias of its own layout: fine
    with pytest.raises(ConfigError, match="does not apply"):
        create_detector("fixed", layout="body25")
    with pytest.raises(ConfigError, match="broken.*failed to load"):
        create_detector("broken")


def test_unknown_specs_fail_with_the_choices():
    with pytest.raises(ConfigError, match="unknown detector 'nosuch'.*blazepose"):
        create_detector("nosuch")
    with pytest.raises(ConfigError, match="unknown detector scheme 'foo'"):
        create_detector("foo:/x")
    with pytest.raises(InputFileError, match="does not exist"):
        create_detector("coco:/no/such/file.json")
    with pytest.raises(ConfigError, match="needs a path"):
        create_detector("coco:")


def test_bare_paths_are_recognised(tmp_path):
    (tmp_path / "op.json").write_text(json.dumps({"people": []}))
    (tmp_path / "coco.json").write_text(json.dumps({"images": [], "annotations": []}))
    (tmp_path / "mm.json").write_text(json.dumps([{"keypoints": [[0, 0]] * 17, "keypoint_scores": [1] * 17}]))
    (tmp_path / "odd.json").write_text(json.dumps({"hello": 1}))
    assert create_detector(str(tmp_path / "op.json")).name == "openpose"
    assert create_detector(str(tmp_path / "coco.json")).name == "coco"
    assert create_detector(str(tmp_path / "mm.json")).name == "mmpose"
    with pytest.raises(ConfigError, match="cannot tell which keypoint format"):
        create_detector(str(tmp_path / "odd.json"))
    d = tmp_path / "ops"
    d.mkdir()
    (d / "a_keypoints.json").write_text(json.dumps({"people": []}))
    assert create_detector(str(d)).name == "openpose"


def test_blazepose_is_registered_lazily():
    import_path = registry.BUILTIN_DETECTORS["blazepose"][0]
    assert import_path == "smplify.detectors.blazepose:BlazePoseDetector"
    assert create_detector.__defaults__[0] == "blazepose"
    if importlib.util.find_spec("smplify.detectors.blazepose") is None:
        with pytest.raises(ConfigError, match="blazepose detector is not available"):
            create_detector("blazepose")


def test_sort_people_largest_first():
    def person(size):
        return Keypoints2D("coco17", np.zeros((17, 2)), np.ones(17), bbox=np.array([0, 0, size, size]))

    out = sort_people([person(2), person(5), person(3)])
    assert [float(p.bbox[2]) for p in out] == [5, 3, 2]
    assert Detector.detect.__isabstractmethod__


def test_package_exports_are_lazy():
    import subprocess
    import sys

    code = ("import sys, smplify.detectors as d; "
            "heavy = [m for m in ('numpy', 'cv2', 'onnxruntime') if m in sys.modules]; "
            "names = [n for n in d.__all__ if getattr(d, n, None) is None]; print(heavy, names)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[] []"
