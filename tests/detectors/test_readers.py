"""Annotation readers: OpenPose, COCO(-WholeBody), MPII, MMPose JSON and CSV/NPY arrays."""

import json
from pathlib import Path

import numpy as np
import pytest

from smplify.detectors.array_keypoints import ArrayKeypointsReader
from smplify.util.images import read_image
from smplify.detectors.coco_json import CocoJsonReader
from smplify.detectors.mmpose_json import MMPoseJsonReader
from smplify.detectors.openpose_json import OpenPoseJsonReader, read_openpose_json
from smplify.io.openpose_writer import write_openpose_json
from smplify.detectors.registry import create_detector
from smplify.errors import ConfigError, InputFileError, KeypointFormatError
from smplify.keypoints import Keypoints2D, get_layout

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "images"


def _flat(k, x0=10.0, conf=0.8):
    return [v for i in range(k) for v in (x0 + i, 2.0 * i, conf)]


def _write(path, obj):
    path.write_text(json.dumps(obj))
    return path


def test_openpose_body25_hands_face_and_auto_layout(tmp_path):
    doc = {"people": [
        {"person_id": [-1], "pose_keypoints_2d": _flat(25), "hand_left_keypoints_2d": _flat(21, 100),
         "hand_right_keypoints_2d": [], "face_keypoints_2d": _flat(70, 200)},
        {"pose_keypoints_2d": _flat(25, 500, conf=0.5)[:-3] + [float("nan"), 1.0, 0.9]},
    ]}
    f = _write(tmp_path / "a_keypoints.json", doc)
    people = read_openpose_json(f)
    assert [p.layout for p in people] == ["body25_hands_face"] * 2
    p0 = next(p for p in people if p.xy[0, 0] == 10)
    assert p0.conf[:25].min() == pytest.approx(0.8)
    np.testing.assert_allclose(p0.xy[25], [100, 0])           # left hand root
    assert (p0.conf[46:67] == 0).all()                         # empty right hand -> missing
    np.testing.assert_allclose(p0.xy[67 + 3], [203, 6])        # face point 3
    p1 = next(p for p in people if p is not p0)
    assert p1.conf[24] == 0 and (p1.conf[25:] == 0).all()      # NaN point -> conf 0, no crash
    # hands only -> body25_hands; body only -> body25
    doc["people"][0].pop("face_keypoints_2d")
    assert read_openpose_json(_write(tmp_path / "b.json", doc))[0].layout == "body25_hands"
    assert read_openpose_json(_write(tmp_path / "c.json", {"people": [doc["people"][1]]}))[0].layout == "body25"


def test_openpose_coco18_and_folder_matching(tmp_path):
    _write(tmp_path / "img1_keypoints.json", {"people": [{"pose_keypoints_2d": _flat(18)}]})
    _write(tmp_path / "img2_keypoints.json", {"people": []})
    det = create_detector(f"openpose:{tmp_path}")
    (p,) = det.detect(None, image_path="/some/where/img1.jpg")
    assert p.layout == "openpose_coco18"
    assert det.detect(None, image_path="img2.png") == []          # people: [] -> empty
    assert det.detect(None, image_path="img3.png") == []          # no file -> empty (documented)
    # COCO-18 body with hands is placed into body25_hands by joint name
    _write(tmp_path / "h_keypoints.json", {"people": [{"pose_keypoints_2d": _flat(18),
                                                       "hand_right_keypoints_2d": _flat(21)}]})
    (q,) = det.detect(None, image_path="h.jpg")
    assert q.layout == "body25_hands"
    np.testing.assert_allclose(q.xy[8], 0.5 * (q.xy[9] + q.xy[12]))  # mid_hip derived from the hips
    assert q.conf[19:25].max() == 0                                   # no feet in COCO-18


def test_openpose_bad_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"people": [\n  {"pose_keypoints_2d": [1, 2,]}\n]}')
    with pytest.raises(KeypointFormatError, match=r"bad.json is not valid JSON: line 2"):
        read_openpose_json(bad)
    short = _write(tmp_path / "short.json", {"people": [{"pose_keypoints_2d": [1.0] * 74}]})
    with pytest.raises(KeypointFormatError, match=r"short.json.*74 values, expected 75"):
        read_openpose_json(short)
    hand = _write(tmp_path / "hand.json", {"people": [{"pose_keypoints_2d": _flat(25),
                                                       "hand_left_keypoints_2d": [0.0] * 60}]})
    with pytest.raises(KeypointFormatError, match=r"hand_left_keypoints_2d has 60 values, expected 63"):
        read_openpose_json(hand)
    with pytest.raises(KeypointFormatError, match="not an OpenPose"):
        read_openpose_json(_write(tmp_path / "x.json", {"foo": 1}))
    with pytest.raises(InputFileError):
        OpenPoseJsonReader(tmp_path / "missing.json")


def test_openpose_writer_round_trip(tmp_path):
    xy = np.arange(66, dtype=np.float32).reshape(33, 2)
    conf = np.linspace(0, 1, 33).astype(np.float32)
    person = Keypoints2D("blazepose33", xy, conf, score=0.7)
    out = write_openpose_json(tmp_path / "o" / "x_keypoints.json", [person], extra={"image": "x.jpg"})
    doc = json.loads(out.read_text())
    assert doc["image"] == "x.jpg" and doc["people"][0]["native_layout"] == "blazepose33"
    assert len(doc["people"][0]["pose_keypoints_2d"]) == 75 and doc["people"][0]["face_keypoints_2d"] == []
    assert not list((tmp_path / "o").glob("*.tmp"))
    (native,) = read_openpose_json(out)  # smplify's own files give back the native layout
    assert native.layout == "blazepose33" and native.score == pytest.approx(0.7)
    np.testing.assert_allclose(native.xy[conf > 0], xy[conf > 0], atol=1e-3)
    (back,) = read_openpose_json(out, native=False)
    expect = person.to_layout("body25")
    np.testing.assert_allclose(back.conf, expect.conf, atol=1e-3)
    vis = expect.conf > 0
    np.testing.assert_allclose(back.xy[vis], expect.xy[vis], atol=1e-3)
    assert read_openpose_json(write_openpose_json(tmp_path / "e.json", [])) == []


def _coco(tmp_path, keypoints, extra=None):
    ann = {"id": 7, "image_id": 1, "iscrowd": 0, "bbox": [10, 20, 30, 40], "keypoints": keypoints, **(extra or {})}
    return _write(tmp_path / "ann.json", {"images": [{"id": 1, "file_name": "sub/p.jpg"}],
                                          "annotations": [ann, {**ann, "id": 8, "iscrowd": 1}]})


def test_coco_visibility_and_matching(tmp_path):
    kp = [v for i in range(17) for v in (float(i), 1.0, (0, 1, 2)[i % 3])]
    det = CocoJsonReader(_coco(tmp_path, kp))
    (p,) = det.detect(None, image_path="/x/p.jpg")   # crowd annotation skipped
    np.testing.assert_array_equal(p.conf, [(0, 1, 1)[i % 3] for i in range(17)])
    np.testing.assert_allclose(p.bbox, [10, 20, 40, 60])
    assert det.detect(None) == det.detect(None, image_path="p.jpg")  # the only image
    assert det.detect(None, image_path="other.jpg") == []
    with pytest.raises(KeypointFormatError, match=r"annotation 7 keypoints has 50 values, expected 51"):
        CocoJsonReader(_coco(tmp_path, kp[:-1])).detect(None, image_path="p.jpg")


def test_coco_folders_in_file_names_and_renamed_keypoints(tmp_path):
    names = ["nose", "head_bottom", "head_top"] + list(get_layout("coco17").joints[3:])
    kp = [v for i in range(17) for v in (float(i), 0.0, 2)]
    imgs = [{"id": i, "file_name": f"images/seq{i}/000000.jpg"} for i in (1, 2)]
    anns = [{"id": i, "image_id": i, "keypoints": kp, "track_id": 5} for i in (1, 2)]
    f = _write(tmp_path / "pt.json", {"images": imgs, "annotations": anns[:1],
                                      "categories": [{"name": "person", "keypoints": names}]})
    det = CocoJsonReader(f)
    (p,) = det.detect(None, image_path="/data/pt/images/seq1/000000.jpg")
    assert p.track_id == 5 and p.conf[1] == 0 and p.conf[2] == 0 and p.conf[0] == 1  # no eyes in PoseTrack
    np.testing.assert_allclose(p.xy[5], [5, 0])
    assert det.detect(None, image_path="seq2/000000.jpg") == []
    with pytest.raises(ConfigError, match="2 images named '000000.jpg'"):
        det.detect(None, image_path="000000.jpg")


def test_coco_wholebody_parts(tmp_path):
    body = [v for i in range(17) for v in (float(i), 1.0, 2)]
    parts = {"foot_kpts": [1.0, 2.0, 2] * 6, "face_kpts": [3.0, 4.0, 1.0] * 68, "lefthand_kpts": [5.0, 6.0, 1] * 21,
             "righthand_kpts": [0.0] * 63, "lefthand_valid": False}
    det = create_detector(f"coco:{_coco(tmp_path, body, parts)}")
    assert det.layout == "wholebody133"
    (p,) = det.detect(None, image_path="p.jpg")
    assert p.conf[:23].min() == 1 and p.conf[23:91].min() == 1 and p.conf[91:].max() == 0  # invalid hand -> 0
    assert CocoJsonReader(tmp_path / "ann.json", layout="coco17").detect(None)[0].layout == "coco17"


@pytest.mark.skipif(not (SHARED / "coco" / "test_coco_wholebody.json").exists(), reason="needs ../shared")
def test_real_coco_and_mpii_files():
    plain = CocoJsonReader(SHARED / "coco" / "test_coco.json")
    whole = CocoJsonReader(SHARED / "coco" / "test_coco_wholebody.json")
    assert plain.layout == "coco17" and whole.layout == "wholebody133"
    n = sum(len(plain.detect(None, image_path=name)) for name in plain.image_names())
    assert n == 12  # 14 annotated people, two of them without any labelled keypoint
    (skier,) = whole.detect(None, image_path="000000000785.jpg")
    assert skier.num_visible > 80
    mpii = create_detector(str(SHARED / "mpii" / "test_mpii.json"))
    assert mpii.layout == "mpii16" and len(mpii.detect(None, image_path="005808361.jpg")) == 1


def test_mmpose_formats(tmp_path):
    inst = {"keypoints": [[float(i), 2.0 * i] for i in range(17)], "keypoint_scores": [0.9] * 16 + [0.05],
            "bbox": [[0, 0, 20, 40]], "bbox_score": 0.8}
    small = {**inst, "bbox": [[0, 0, 5, 5]]}
    f = _write(tmp_path / "img.json", [small, inst])
    people = MMPoseJsonReader(f, min_conf=0.1).detect(None, image_path="img.jpg")
    assert len(people) == 2 and people[0].score == pytest.approx(0.8) and people[0].conf[16] == 0
    demo = _write(tmp_path / "demo.json", {"meta_info": {"dataset_name": "coco"},
                                           "instance_info": [{"frame_id": 1, "instances": [inst]},
                                                             {"frame_id": 2, "instances": []}]})
    det = create_detector(f"mmpose:{demo}")
    assert len(det.detect(None, image_path="frame_000001.jpg")) == 1
    assert det.detect(None, image_path="frame_000002.jpg") == [] and det.detect_frame(9) == []
    with pytest.raises(ConfigError, match="video frames"):
        det.detect(None, image_path="still.jpg")
    bad = _write(tmp_path / "bad.json", [{"keypoints": [[0.0, 0.0]] * 17, "keypoint_scores": [1.0] * 17}])
    with pytest.raises(KeypointFormatError, match="17 keypoints and 17 scores, layout wholebody133 expects 133"):
        MMPoseJsonReader(bad, layout="wholebody133").detect(None, image_path="bad.jpg")
    assert MMPoseJsonReader(tmp_path).detect(None, image_path="none.jpg") == []  # folder, no file


def test_csv_and_npy(tmp_path):
    rows = [[float(i), float(i) + 1, 0.9] for i in range(17)]
    rows[3] = [float("nan"), 5.0, 0.9]
    csv = tmp_path / "p.csv"
    csv.write_text("x,y,conf\n" + "\n".join(",".join("nan" if np.isnan(v) else str(v) for v in r) for r in rows * 2))
    det = create_detector(f"csv:{csv}", layout="coco17")
    people = det.detect(None, image_path="anything.jpg")
    assert len(people) == 2 and people[0].conf[3] == 0 and people[0].conf[4] == pytest.approx(0.9)
    npy = tmp_path / "q.npy"
    np.save(npy, np.array(rows, np.float32))
    assert len(create_detector(f"npy:{npy}", layout="coco17").detect(None)) == 1
    np.save(tmp_path / "f.npy", np.zeros((2, 17, 3), np.float32))  # all conf 0 -> nobody
    assert ArrayKeypointsReader(tmp_path, layout="coco17", kind="npy").detect(None, image_path="f.png") == []


def test_csv_npy_wrong_counts_name_file_count_and_layout(tmp_path):
    csv = tmp_path / "bad.csv"
    csv.write_text("\n".join("1,2,0.5" for _ in range(16)))
    with pytest.raises(KeypointFormatError, match=r"bad.csv: 16 rows .* layout coco17 expects 17 rows"):
        create_detector(f"csv:{csv}", layout="coco17").detect(None)
    csv.write_text("1,2\n3,4\n")
    with pytest.raises(KeypointFormatError, match=r"bad.csv: row 1 has 2 values, layout coco17 expects 3"):
        create_detector(f"csv:{csv}", layout="coco17").detect(None)
    npy = tmp_path / "bad.npy"
    np.save(npy, np.zeros((2, 16, 3)))
    with pytest.raises(KeypointFormatError, match=r"bad.npy: array has shape \(2, 16, 3\), layout coco17 expects"):
        create_detector(f"npy:{npy}", layout="coco17").detect(None)
    with pytest.raises(ConfigError, match="need a layout"):
        create_detector(f"csv:{csv}")


def test_read_image_errors(tmp_path):
    with pytest.raises(InputFileError, match="does not exist"):
        read_image(tmp_path / "nope.jpg")
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"\xff\xd8 not really a jpeg")
    with pytest.raises(InputFileError, match="cannot decode image .*broken.jpg"):
        read_image(bad)
    with pytest.raises(InputFileError, match="not a file"):
        read_image(tmp_path)


def test_read_image_applies_exif_orientation(tmp_path):
    from PIL import Image

    im = Image.fromarray(np.zeros((40, 100, 3), np.uint8))
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 degrees clockwise to display"
    im.save(tmp_path / "phone.jpg", exif=exif.tobytes())
    assert read_image(tmp_path / "phone.jpg").shape == (100, 40, 3)
