"""`smplify detect` and `smplify detectors`, invoked in-process."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from smplify.cli.main import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _image(path, w=200, h=300):
    img = np.full((h, w, 3), 90, np.uint8)
    cv2.imwrite(str(path), img)
    return path


def _coco(path, file_name="person.png"):
    kp = []
    for i in range(17):
        kp += [60.0 + 4 * i, 40.0 + 12 * i, 2]
    path.write_text(json.dumps({"images": [{"id": 1, "file_name": file_name}],
                                "annotations": [{"id": 1, "image_id": 1, "keypoints": kp, "bbox": [50, 30, 100, 240]}]}))
    return path


def _one_line_error(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("smplify: error: "), err
    assert "Traceback" not in err
    return lines[0]


def test_detect_writes_openpose_json_and_png(tmp_path, capsys):
    img = _image(tmp_path / "person.png")
    ann = _coco(tmp_path / "ann.json")
    out = tmp_path / "out"
    assert main(["detect", str(img), "--detector", f"coco:{ann}", "--out", str(out)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"{img}: 1 person (coco17") and "person_keypoints.json" in line
    doc = json.loads((out / "person_keypoints.json").read_text())
    (p,) = doc["people"]
    assert len(p["pose_keypoints_2d"]) == 75 and p["native_layout"] == "coco17"
    assert p["pose_keypoints_2d"][:3] == [60.0, 40.0, 1.0]                  # nose
    assert p["pose_keypoints_2d"][3:6] == [pytest.approx(82.0), 106.0, 1.0]  # neck = mid-shoulders
    assert doc["image_size"] == [200, 300] and doc["detector"] == "coco"
    png = cv2.imread(str(out / "person_keypoints.png"))
    assert png.shape == (300, 200, 3) and (png != 90).any()  # something was drawn


def test_detect_folder_no_person_and_bad_image(tmp_path, capsys):
    d = tmp_path / "imgs"
    d.mkdir()
    _image(d / "person.png")
    _image(d / "empty.png")
    (d / "broken.jpg").write_bytes(b"this is no jpeg")
    (d / "notes.txt").write_text("ignored")
    ann = _coco(tmp_path / "ann.json")
    out = tmp_path / "out"
    rc = main(["detect", str(d), "--detector", f"coco:{ann}", "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 1  # one image failed, the others were written
    assert f"no person found in {d / 'empty.png'}" in cap.out
    assert json.loads((out / "empty_keypoints.json").read_text())["people"] == []
    assert (out / "empty_keypoints.png").exists() and (out / "person_keypoints.json").exists()
    assert "broken.jpg" in cap.err and "Traceback" not in cap.err
    assert len(cap.out.strip().splitlines()) == 2


def test_detect_inputs_sharing_a_stem_keep_both_outputs(tmp_path, capsys):
    a, b = _image(tmp_path / "person.png"), _image(tmp_path / "person.jpg")
    ann = _coco(tmp_path / "ann.json")
    assert main(["detect", str(a), str(b), "--detector", f"coco:{ann}", "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "person_png_keypoints.json").exists()
    assert json.loads((tmp_path / "o" / "person_jpg_keypoints.json").read_text())["people"] == []
    assert len(capsys.readouterr().out.strip().splitlines()) == 2


@pytest.mark.parametrize("case", ["missing_image", "corrupt_image", "malformed_json", "wrong_count_json",
                                  "wrong_count_csv", "flag_for_non_onnx", "unknown_detector"])
def test_bad_input_gives_one_line_error(tmp_path, capsys, case):
    img = _image(tmp_path / "person.png")
    det = f"coco:{_coco(tmp_path / 'ann.json')}"
    extra = []
    if case == "missing_image":
        img = tmp_path / "nope.jpg"
    elif case == "corrupt_image":
        img = tmp_path / "bad.png"
        img.write_bytes(b"\x89PNG broken")
    elif case == "malformed_json":
        (tmp_path / "person_keypoints.json").write_text('{"people": [\n{"pose_keypoints_2d": [1, 2, }\n]}')
        det = f"openpose:{tmp_path / 'person_keypoints.json'}"
    elif case == "wrong_count_json":
        (tmp_path / "op.json").write_text(json.dumps({"people": [{"pose_keypoints_2d": [1.0] * 74}]}))
        det = f"openpose:{tmp_path / 'op.json'}"
    elif case == "wrong_count_csv":
        (tmp_path / "k.csv").write_text("\n".join(["1,2,1"] * 16))
        det, extra = f"csv:{tmp_path / 'k.csv'}", ["--detector-layout", "coco17"]
    elif case == "flag_for_non_onnx":
        extra = ["--detector-input-size", "192x256"]
    elif case == "unknown_detector":
        det = "nosuch"
    rc = main(["detect", str(img), "--detector", det, "--out", str(tmp_path / "out"), *extra])
    err = _one_line_error(capsys.readouterr().err)
    assert rc == 1
    expected = {"missing_image": "does not exist", "corrupt_image": "cannot decode image",
                "malformed_json": "line 2", "wrong_count_json": "74 values, expected 75",
                "wrong_count_csv": "16 rows", "flag_for_non_onnx": "onnx", "unknown_detector": "nosuch"}[case]
    assert expected in err


def test_detectors_command_lists_registry(capsys):
    assert main(["detectors"]) == 0
    out = capsys.readouterr().out
    for key in ("blazepose", "onnx:PATH", "openpose:PATH", "coco:PATH", "mmpose:PATH", "csv:PATH", "npy:PATH"):
        assert key in out
    assert "(default)" in out


@pytest.mark.slow
def test_detect_skier_with_bundled_blazepose(tmp_path, capsys):
    if importlib.util.find_spec("smplify.detectors.blazepose") is None:
        pytest.skip("smplify.detectors.blazepose has not landed")
    models = ROOT / "detectors" / "models"
    if not (models / "pose_detection.onnx").exists() or not (models / "pose_landmark_full.onnx").exists():
        pytest.skip("bundled BlazePose models are missing")
    out = tmp_path / "out"
    rc = main(["detect", str(ROOT / "samples" / "skier.jpg"), "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((out / "skier_keypoints.json").read_text())
    assert len(doc["people"]) >= 1 and doc["people"][0]["native_layout"] == "blazepose33"
    nose = doc["people"][0]["pose_keypoints_2d"][:3]
    assert 330 < nose[0] < 410 and 40 < nose[1] < 110 and nose[2] > 0.3  # the skier's head (COCO GT ~367, 81)
    blank = _image(tmp_path / "blank.png", 320, 240)
    assert main(["detect", str(blank), "--out", str(out)]) == 0
    assert f"no person found in {blank}" in capsys.readouterr().out
    assert json.loads((out / "blank_keypoints.json").read_text())["people"] == []
