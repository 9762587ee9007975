"""3D keypoints carried with the 2D ones: the type, users' files, ONNX models with a 3D output."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smplify.detectors.blazepose_roi import Roi, crop_to_image, world_to_camera_axes
from smplify.detectors.keypoints3d_file import attach_points3d, read_keypoints3d
from smplify.errors import InputFileError, KeypointFormatError, ShapeError
from smplify.keypoints import Keypoints2D, Keypoints3D, get_layout


def _person(layout="coco17", dx=0.0, box=None):
    k = len(get_layout(layout))
    xy = np.stack([np.linspace(10, 50, k) + dx, np.linspace(20, 90, k)], 1)
    return Keypoints2D(layout, xy, np.ones(k), bbox=box)


def test_keypoints3d_cleans_and_checks():
    xyz = np.zeros((17, 3))
    xyz[3] = np.nan
    p = Keypoints3D("coco17", xyz, np.full(17, 2.0), frame="camera")
    assert p.conf[3] == 0 and p.conf[0] == 1 and np.isfinite(p.xyz).all()
    with pytest.raises(ShapeError):
        Keypoints3D("coco17", np.zeros((16, 3)), np.ones(16))
    with pytest.raises(ShapeError, match="frame"):
        Keypoints3D("coco17", xyz, np.ones(17), frame="world")
    assert Keypoints3D.from_dict(p.to_dict()).frame == "camera"


def test_points3d_follow_the_2d_layout_by_joint_name():
    xyz = np.arange(17 * 3, dtype=float).reshape(17, 3) / 10
    p3 = Keypoints3D("coco17", xyz, np.ones(17), frame="camera_axes")
    kp = _person("body25").with_points3d(p3)
    assert kp.points3d.layout == "body25"
    lay = get_layout("body25")
    np.testing.assert_allclose(kp.points3d.xyz[lay.index("left_wrist")], xyz[9], rtol=1e-6)
    neck = 0.5 * (xyz[5] + xyz[6])  # body25's neck: the shoulders' midpoint
    np.testing.assert_allclose(kp.points3d.xyz[lay.index("neck")], neck, rtol=1e-6)
    back = kp.to_layout("coco17")
    np.testing.assert_allclose(back.points3d.xyz, xyz, rtol=1e-6)
    vec, conf = p3.bone_vectors([("left_shoulder", "left_elbow"), ("left_shoulder", "mid_hip")])
    np.testing.assert_allclose(vec[0], xyz[7] - xyz[5], rtol=1e-6)
    assert conf.tolist() == [1.0, 0.0]


def test_world_landmarks_turn_like_pixels():
    """A world vector in the crop's axes turns to the image exactly as a crop pixel offset does."""
    roi = Roi(100.0, 80.0, 64.0, 0.7)
    d = np.array([3.0, -2.0])
    px = crop_to_image(np.array([32 + d[0], 32 + d[1]]), roi, 64) - crop_to_image(np.array([32.0, 32.0]), roi, 64)
    w = world_to_camera_axes(np.array([[d[0], d[1], 0.5]]), roi.rotation)[0]
    np.testing.assert_allclose(w[:2] / np.linalg.norm(w[:2]), px / np.linalg.norm(px), atol=1e-6)
    assert w[2] == pytest.approx(0.5)


def _doc(**over):
    doc = {"format": "smplify-keypoints3d", "version": 1, "layout": "coco17", "frame": "camera_axes",
           "units": "mm", "images": {"a.jpg": [{"xyz": [[i, 0, 0] for i in range(17)]},
                                               {"xyz": [[0, i, 0] for i in range(16)] + [None],
                                                "bbox": [100, 0, 160, 100]}]}}
    doc.update(over)
    return doc


def test_json_file_reads_and_attaches_by_box_then_order(tmp_path):
    path = tmp_path / "k3d.json"
    path.write_text(json.dumps(_doc()))
    f = read_keypoints3d(path)
    entries = f.for_image("/x/a.jpg")
    assert len(entries) == 2 and f.for_image("b.jpg") == []
    assert entries[0].points.xyz[5, 0] == pytest.approx(0.005)  # mm -> m
    assert entries[1].points.conf[16] == 0  # null point
    left = _person(box=[0, 0, 60, 100])
    right = _person(dx=100, box=[100, 0, 160, 100])
    people = attach_points3d([left, right], entries)
    assert people[1].points3d.xyz[3, 1] == pytest.approx(0.003)  # the boxed entry went to its box
    assert people[0].points3d.xyz[3, 0] == pytest.approx(0.003)  # the other one, in order
    assert people[0].points3d.source == "file" and people[0].points3d.frame == "camera_axes"


def test_npy_file_shapes(tmp_path):
    arr = np.zeros((2, 1, 17, 4))
    arr[1, 0, :, 0] = 1.0
    arr[..., 3] = 0.5
    np.save(tmp_path / "k.npy", arr)
    f = read_keypoints3d(tmp_path / "k.npy", layout="coco17", units="cm")
    assert f.for_image(None, index=1)[0].points.xyz[0, 0] == pytest.approx(0.01)
    assert f.for_image(None, index=1)[0].points.conf[0] == pytest.approx(0.5)
    np.save(tmp_path / "one.npy", np.zeros((17, 3)))
    assert len(read_keypoints3d(tmp_path / "one.npy", layout="coco17").for_image(None, index=0)) == 1


@pytest.mark.parametrize("content, match", [
    ("{not json", "not valid JSON"),
    (json.dumps({"images": {}}), "format"),
    (json.dumps(_doc(layout="nope")), "unknown keypoint layout"),
    (json.dumps(_doc(frame="world")), "frame"),
    (json.dumps(_doc(units="inch")), "units"),
    (json.dumps(_doc(images={"a.jpg": [{"xyz": [[0, 0, 0]] * 3}]})), r"needs \[17, 3\]"),
    (json.dumps(_doc(images={"a.jpg": [{"xyz": [[0, 0, 0]] * 17, "conf": [1]}]})), "conf has 1"),
    (json.dumps(_doc(images={"a.jpg": [{"pts": []}]})), "xyz"),
])
def test_json_file_errors_name_the_file_and_the_fix(tmp_path, content, match):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(KeypointFormatError, match=match) as e:
        read_keypoints3d(path)
    assert "bad.json" in str(e.value) and "\n" not in str(e.value)


def test_file_errors(tmp_path):
    with pytest.raises(InputFileError, match="does not exist"):
        read_keypoints3d(tmp_path / "missing.json")
    np.save(tmp_path / "k.npy", np.zeros((17, 3)))
    with pytest.raises(KeypointFormatError, match="layout="):
        read_keypoints3d(tmp_path / "k.npy")
    with pytest.raises(KeypointFormatError, match="needs"):
        read_keypoints3d(tmp_path / "k.npy", layout="body25")
    (tmp_path / "k.txt").write_text("1 2 3")
    with pytest.raises(KeypointFormatError, match="neither"):
        read_keypoints3d(tmp_path / "k.txt")


def _heatmap_with_3d(path, metadata, out3d_name="keypoints3d", shape3d=(1, 17, 3)):
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    hm = np.zeros((1, 17, 64, 48), np.float32)
    hm[0, :, 10, 20] = 1.0
    pts = np.arange(np.prod(shape3d), dtype=np.float32).reshape(shape3d)
    nodes = [helper.make_node("ReduceMean", ["input"], ["m"], axes=[1, 2, 3], keepdims=0),
             helper.make_node("Mul", ["m", "zero"], ["z"]),
             helper.make_node("Add", ["z", "hm_c"], ["heatmaps"]),
             helper.make_node("Add", ["z", "p_c"], [out3d_name])]
    inits = [numpy_helper.from_array(np.zeros((), np.float32), "zero"), numpy_helper.from_array(hm, "hm_c"),
             numpy_helper.from_array(pts, "p_c")]
    graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 3, 256, 192])],
                              [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT, [1, 17, 64, 48]),
                               helper.make_tensor_value_info(out3d_name, TensorProto.FLOAT, list(shape3d))], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, metadata)
    onnx.save(model, str(path))
    return pts


def test_onnx_model_3d_output_is_carried(tmp_path):
    from smplify.detectors.onnx_factory import create_onnx_detector

    pts = _heatmap_with_3d(tmp_path / "m.onnx", {"points3d_frame": "camera_axes", "points3d_units": "mm"})
    det = create_onnx_detector(tmp_path / "m.onnx", box_provider="image")
    people = det.detect(np.zeros((256, 192, 3), np.uint8))
    p3 = people[0].points3d
    assert p3 is not None and p3.frame == "camera_axes" and p3.source == "onnx"
    np.testing.assert_allclose(p3.xyz, pts[0] / 1000.0, rtol=1e-6)
    np.testing.assert_allclose(p3.conf, people[0].conf)


def test_onnx_model_without_3d_output_carries_none(tmp_path):
    from smplify.detectors.onnx_factory import create_onnx_detector

    _heatmap_with_3d(tmp_path / "m.onnx", {}, out3d_name="extra")
    people = create_onnx_detector(tmp_path / "m.onnx", box_provider="image").detect(np.zeros((256, 192, 3), np.uint8))
    assert people[0].points3d is None


@pytest.mark.parametrize("metadata, match", [
    ({"points3d_output": "nope"}, "not one of its outputs"),
    ({"points3d_frame": "world"}, "points3d_frame"),
    ({"points3d_units": "ft"}, "points3d_units"),
])
def test_onnx_3d_metadata_errors(tmp_path, metadata, match):
    from smplify.detectors.onnx_factory import create_onnx_detector
    from smplify.errors import ConfigError

    _heatmap_with_3d(tmp_path / "m.onnx", metadata)
    with pytest.raises(ConfigError, match=match):
        create_onnx_detector(tmp_path / "m.onnx", box_provider="image")


def test_onnx_3d_output_of_the_wrong_shape(tmp_path):
    from smplify.detectors.onnx_factory import create_onnx_detector
    from smplify.errors import ConfigError

    _heatmap_with_3d(tmp_path / "m.onnx", {}, shape3d=(1, 16, 3))
    det = create_onnx_detector(tmp_path / "m.onnx", box_provider="image")
    with pytest.raises(ConfigError, match="3D output has shape"):
        det.detect(np.zeros((256, 192, 3), np.uint8))
