"""result.json against its JSON Schema (smplify/io/result.schema.json): every writer's output."""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest

from smplify.io.result_files import result_schema, write_result_json

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "video"))
from fake_fit import BlobBody, blob_result  # noqa: E402

FAST = ["--hypotheses", "1", "--retrieved", "0", "--max-iters", "3", "--pose-prior", "l2", "--no-capsules",
        "--no-render", "--mesh-format", "none", "--no-npz"]


@pytest.fixture(scope="module")
def validator():
    schema = result_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _ok(validator, doc: dict) -> None:
    errors = sorted(validator.iter_errors(doc), key=str)
    assert not errors, "\n".join(f"{list(e.absolute_path)}: {e.message}" for e in errors[:5])


def test_write_result_json_follows_the_schema(validator, tmp_path):
    res = blob_result(BlobBody(), n_people=2, unfitted=1)
    doc = json.loads(write_result_json(res, tmp_path / "result.json").read_text())
    assert [p["ok"] for p in doc["people"]].count(False) == 1
    _ok(validator, doc)


def test_the_schema_rejects_what_it_should(validator, tmp_path):
    doc = json.loads(write_result_json(blob_result(BlobBody(), n_people=1), tmp_path / "r.json").read_text())
    for broken in ({"schema_version": 2}, {"camera_source": "guessed"}, {"extra": 1}):
        assert not validator.is_valid(doc | broken), broken
    fitted_without_pose = copy.deepcopy(doc)
    fitted_without_pose["people"][0]["pose"] = None
    assert not validator.is_valid(fitted_without_pose)
    assert not validator.is_valid(doc | {"timings": {"total": -1.0}})


def test_the_photo_cli_writes_valid_results(validator, tmp_path):
    from smplify.cli.main import main

    xy = np.array([[320, 80], [330, 70], [310, 70], [340, 75], [300, 75], [360, 120], [280, 120], [380, 180],
                   [260, 180], [390, 240], [250, 240], [345, 250], [295, 250], [350, 330], [290, 330],
                   [355, 410], [285, 410]], float)
    np.savetxt(tmp_path / "p.csv", np.c_[xy, np.ones(17)], delimiter=",", fmt="%.2f")
    for name in ("a.jpg", "b.jpg"):
        cv2.imwrite(str(tmp_path / name), np.full((480, 640, 3), 128, np.uint8))
    assert main([str(tmp_path / "a.jpg"), str(tmp_path / "b.jpg"), "--keypoints", str(tmp_path / "p.csv"),
                 "--layout", "coco17", "--out", str(tmp_path / "o"), *FAST]) == 0
    for stem in ("a", "b"):
        doc = json.loads((tmp_path / "o" / stem / "result.json").read_text())
        assert doc["timings"]["images_in_batch"] == 2.0
        _ok(validator, doc)


def test_the_video_frames_are_valid_results(validator, tmp_path):
    import synth

    from smplify.video.run import fit_video

    synth.write_frames(tmp_path / "f", 4)
    cfg, seq = synth.fast_configs()
    fit_video(tmp_path / "f", tmp_path / "o", detector=synth.SyntheticDetector(synth.people_keypoints(4, 2)),
              window=4, config=cfg, sequence=seq, overlay=False, progress=False)
    docs = [json.loads(f.read_text()) for f in sorted((tmp_path / "o" / "frames").glob("*/result.json"))]
    assert len(docs) == 4 and all(len(d["people"]) == 2 for d in docs)
    for d in docs:
        _ok(validator, d)
