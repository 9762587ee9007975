"""``--model anny-hands-face`` asks BlazePose for the hands and the face mesh; ``--no-face`` /
``--no-hands`` leave them out; other models and detectors keep their options."""

from __future__ import annotations

from smplify.api import detector_options_for
from smplify.cli.fit_flags import config_from_args
from smplify.cli.main import parse


def test_a_hands_face_model_runs_blazepose_with_hands_and_face():
    assert detector_options_for("anny-hands-face", "blazepose", None) == {"hands": True, "face": True}
    assert detector_options_for("anny", "blazepose", None) == {}  # the default fit: as before
    assert detector_options_for("anny-hands-face", "coco:ann.json", {"layout": "x"}) == {"layout": "x"}
    assert detector_options_for("anny-hands-face", "blazepose", {"hands": False}) == {"hands": False, "face": True}
    assert detector_options_for("anny-hands-face", "blazepose", None, face=False) == {"hands": True, "face": False}


def test_face_flags_map_onto_the_fit_config():
    assert config_from_args(parse(["a.jpg"])).face is None  # SMPLify-X mode's stages only
    assert config_from_args(parse(["a.jpg", "--face"])).face is True
    assert config_from_args(parse(["a.jpg", "--no-face"])).face is False
