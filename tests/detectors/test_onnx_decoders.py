"""ONNX plug-in decoders, proven on tiny graphs built here with known outputs (no real weights)."""

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from smplify.detectors.onnx_bottomup import decode_yolo_pose, letterbox  # noqa: E402
from smplify.detectors.onnx_factory import create_onnx_detector  # noqa: E402
from smplify.detectors.onnx_model import OnnxModel, resolve_config  # noqa: E402
from smplify.detectors.onnx_topdown import box_to_affine, decode_heatmaps, decode_simcc  # noqa: E402
from smplify.detectors.registry import create_detector  # noqa: E402
from smplify.errors import ConfigError, ModelFileError  # noqa: E402


def _save(graph, path, metadata=None):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if metadata:
        helper.set_model_props(model, metadata)
    onnx.save(model, str(path))
    return path


def const_model(path, outputs: dict, input_shape=(1, 3, 256, 192), metadata=None):
    """A graph whose outputs are the given constants, broadcast over the input's batch."""
    nodes = [helper.make_node("ReduceMean", ["input"], ["m"], axes=[1, 2, 3], keepdims=0),
             helper.make_node("Mul", ["m", "zero"], ["z"])]
    inits = [numpy_helper.from_array(np.zeros((), np.float32), "zero")]
    outs = []
    for name, arr in outputs.items():
        arr = np.asarray(arr, np.float32)
        inits += [numpy_helper.from_array(arr, f"{name}_c"),
                  numpy_helper.from_array(np.array([-1] + [1] * (arr.ndim - 1), np.int64), f"{name}_s")]
        nodes += [helper.make_node("Reshape", ["z", f"{name}_s"], [f"{name}_z"]),
                  helper.make_node("Add", [f"{name}_z", f"{name}_c"], [name])]
        outs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, [input_shape[0]] + list(arr.shape[1:])))
    graph = helper.make_graph(nodes, "const", [helper.make_tensor_value_info("input", TensorProto.FLOAT,
                                                                             list(input_shape))], outs, inits)
    return _save(graph, path, metadata)


def image_heatmap_model(path, k=17, size=(192, 256), stride=4):
    """Heatmaps = the input's channel mean, average-pooled by ``stride`` and copied to K channels."""
    w, h = size
    nodes = [helper.make_node("ReduceMean", ["input"], ["g"], axes=[1], keepdims=1),
             helper.make_node("AveragePool", ["g"], ["p"], kernel_shape=[stride, stride], strides=[stride, stride]),
             helper.make_node("Expand", ["p", "shape"], ["heatmaps"])]
    inits = [numpy_helper.from_array(np.array([1, k, h // stride, w // stride], np.int64), "shape")]
    graph = helper.make_graph(nodes, "img", [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 3, h, w])],
                              [helper.make_tensor_value_info("heatmaps", TensorProto.FLOAT,
                                                             [1, k, h // stride, w // stride])], inits)
    return _save(graph, path)


def test_decode_simcc_peaks_and_confidence():
    sx = np.zeros((1, 2, 384), np.float32)
    sy = np.zeros((1, 2, 512), np.float32)
    sx[0, 0, 100], sy[0, 0, 301] = 0.9, 0.6
    sx[0, 1, 7], sy[0, 1, 500] = 0.4, 0.8
    xy, conf = decode_simcc(sx, sy, 2.0)
    np.testing.assert_allclose(xy[0], [[50.0, 150.5], [3.5, 250.0]])
    np.testing.assert_allclose(conf[0], [0.6, 0.4])
    _, conf_mean = decode_simcc(sx, sy, 2.0, reduce="mean")
    np.testing.assert_allclose(conf_mean[0], [0.75, 0.6])


def _gauss(h, w, cx, cy, sigma=2.0):
    yy, xx = np.mgrid[0:h, 0:w]
    return np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * sigma ** 2)).astype(np.float32)


def test_decode_heatmaps_refinements():
    hm = np.stack([_gauss(64, 48, 10.3, 20.7), _gauss(64, 48, 30.0, 40.0)])[None]
    xy, conf = decode_heatmaps(hm, (192, 256), refine=None)
    np.testing.assert_allclose(xy[0], [[40, 84], [120, 160]])
    xy, _ = decode_heatmaps(hm, (192, 256), refine="quarter")
    np.testing.assert_allclose(xy[0], [[41, 83], [120, 160]])  # +-0.25 cell x stride 4
    xy, conf = decode_heatmaps(hm, (192, 256), refine="dark")
    np.testing.assert_allclose(xy[0], [[41.2, 82.8], [120, 160]], atol=1e-3)  # exact for a Gaussian
    assert conf[0, 1] == pytest.approx(1.0) and 0.9 < conf[0, 0] < 1.0
    xy, _ = decode_heatmaps(hm, (192, 256), refine=None, udp=True)
    np.testing.assert_allclose(xy[0, 1], [30 * 192 / 47, 40 * 256 / 63], rtol=1e-6)
    with pytest.raises(ConfigError):
        decode_heatmaps(hm, (192, 256), refine="bogus")


def test_box_to_affine_keeps_aspect_and_centre():
    m = box_to_affine(np.array([100, 50, 200, 450.0]), (192, 256))
    assert m[0, 0] == m[1, 1] == pytest.approx(256 / (400 * 1.25))
    centre = m @ np.array([150, 250, 1.0])
    np.testing.assert_allclose(centre, [96, 128])


def test_simcc_model_end_to_end_maps_back_through_each_box(tmp_path):
    sx = np.zeros((1, 17, 384), np.float32)
    sy = np.zeros((1, 17, 512), np.float32)
    sx[0, :, 192] = 1.0  # crop centre x = 96
    sy[0, :, 256] = 1.0  # crop centre y = 128
    sx[0, 0, 0], sy[0, 0, 0] = 2.0, 2.0  # keypoint 0 at the crop's top-left corner
    path = const_model(tmp_path / "rtm.onnx", {"simcc_x": sx, "simcc_y": sy})
    boxes = np.array([[10, 20, 110, 220, 0.9], [300, 100, 350, 200, 0.8]], np.float32)
    det = create_detector(f"onnx:{path}", box_provider=lambda img: boxes)
    assert det.layout == "coco17" and det.config.format == "simcc"
    people = det.detect(np.zeros((400, 500, 3), np.uint8))
    assert len(people) == 2
    big, small = people
    np.testing.assert_allclose(big.xy[5], [60, 120], atol=1e-4)    # box centres
    np.testing.assert_allclose(small.xy[5], [325, 150], atol=1e-4)
    s = 256 / (200 * 1.25)  # big box: height-limited; top-left of its padded, widened crop
    np.testing.assert_allclose(big.xy[0], [60 - 96 / s, 120 - 128 / s], atol=1e-3)
    assert big.conf[5] == pytest.approx(1.0) and big.score == pytest.approx(0.9)
    np.testing.assert_allclose(big.bbox, boxes[0, :4])


def test_heatmap_model_finds_a_bright_spot_in_the_image(tmp_path):
    import cv2

    det = create_onnx_detector(image_heatmap_model(tmp_path / "hm.onnx"), box_provider="image")
    img = np.zeros((400, 300, 3), np.uint8)
    cv2.circle(img, (80, 300), 8, (255, 255, 255), -1)
    (p,) = det.detect(img)
    (grey,) = det.detect(img[:, :, 0])  # grey images are accepted
    np.testing.assert_allclose(grey.xy, p.xy)
    assert det.config.format == "heatmap" and det.config.input_size == (192, 256)
    np.testing.assert_allclose(p.xy[3], [80.5, 300.5], atol=5.0)  # within one heatmap cell in the image


def test_metadata_and_flags_override_graph(tmp_path):
    hm = np.zeros((1, 25, 64, 48), np.float32)
    path = const_model(tmp_path / "m.onnx", {"heatmaps": hm}, input_shape=("N", 3, "H", "W"),
                       metadata={"input_size": "192x256", "mean": "1,2,3", "std": "[4, 5, 6]", "color": "bgr"})
    model = OnnxModel(path)
    cfg = resolve_config(model)
    assert cfg.input_size == (192, 256) and cfg.mean == (1, 2, 3) and cfg.std == (4, 5, 6) and not cfg.rgb
    assert cfg.layout == "body25" and cfg.format == "heatmap"
    cfg = resolve_config(model, input_size=(96, 128), mean=(0, 0, 0), rgb=True)
    assert cfg.input_size == (96, 128) and cfg.mean == (0, 0, 0) and cfg.rgb
    assert resolve_config(model, format="vitpose").format == "heatmap_udp"
    with pytest.raises(ConfigError, match="unknown format"):
        resolve_config(model, format="bogus")
    with pytest.raises(ConfigError, match="25 keypoints"):
        resolve_config(model, layout="coco17")
    # dynamic batch: both crops run in one batch
    people = create_onnx_detector(path, box_provider=lambda im: [[0, 0, 10, 10], [0, 0, 50, 50]]).detect(
        np.zeros((60, 60, 3), np.uint8))
    assert len(people) == 2 and people[0].layout == "body25"


def test_unknown_point_count_needs_a_layout(tmp_path):
    path = const_model(tmp_path / "k.onnx", {"hm": np.zeros((1, 5, 64, 48))})
    with pytest.raises(Exception, match="--detector-layout"):
        create_detector(f"onnx:{path}")


def _yolo_pred(transposed=False):
    k = 17
    pred = np.zeros((56, 4), np.float32)

    def put(a, box, score, kx, ky):
        pred[:4, a], pred[4, a] = box, score
        pred[5::3, a], pred[6::3, a], pred[7::3, a] = kx, ky, 0.9

    put(0, (320, 320, 100, 200), 0.9, 300 + np.arange(k), 250.0)
    put(1, (322, 318, 100, 200), 0.8, 0.0, 0.0)     # overlaps anchor 0: suppressed
    put(2, (100, 200, 40, 80), 0.7, 100.0, 200.0)
    put(3, (500, 500, 50, 50), 0.1, 0.0, 0.0)       # below the score threshold
    return pred.T[None] if transposed else pred[None]


@pytest.mark.parametrize("transposed", [False, True])
def test_yolo_pose_model_nms_and_letterbox(tmp_path, transposed):
    path = const_model(tmp_path / "yolo.onnx", {"output0": _yolo_pred(transposed)}, input_shape=(1, 3, 640, 640))
    det = create_detector(str(path))  # bare path: kind from the extension, format from the shape
    assert det.config.format == "yolo_pose" and det.layout == "coco17" and det.config.std == (255.0,) * 3
    img = np.zeros((320, 480, 3), np.uint8)  # letterboxed: scale 4/3, 107 px padding on top and bottom
    _, r, pad = letterbox(img, (640, 640))
    assert r == pytest.approx(4 / 3) and pad == (0.0, 106.0)
    people = det.detect(img)
    assert [round(p.score, 2) for p in people] == [0.9, 0.7]
    np.testing.assert_allclose(people[0].xy[:, 0], (300 + np.arange(17)) * 0.75, atol=1e-3)
    np.testing.assert_allclose(people[0].xy[:, 1], (250 - 106) * 0.75, atol=1e-3)
    np.testing.assert_allclose(people[0].bbox, np.array([270, 220 - 106, 370, 420 - 106]) * 0.75, atol=1e-3)
    np.testing.assert_allclose(people[0].conf, 0.9, atol=1e-6)


def test_decode_yolo_pose_with_nms_built_in():
    pred = np.zeros((2, 57), np.float32)
    pred[0, :6] = (10, 20, 50, 80, 0.95, 0)
    pred[0, 6::3], pred[0, 7::3], pred[0, 8::3] = 30, 40, 1.0
    pred[1, 4] = 0.05
    boxes, scores, kp = decode_yolo_pose(pred, 17)
    assert len(boxes) == 1 and scores[0] == pytest.approx(0.95)
    np.testing.assert_allclose(boxes[0], [10, 20, 50, 80])
    assert kp.shape == (1, 17, 3)
    with pytest.raises(ModelFileError, match="must be 56"):
        decode_yolo_pose(np.zeros((10, 40)), 17)


def test_bad_model_files(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelFileError, match="cannot load ONNX model"):
        create_detector(f"onnx:{bad}")
    with pytest.raises(Exception, match="does not exist"):
        create_detector(f"onnx:{tmp_path / 'missing.onnx'}")
