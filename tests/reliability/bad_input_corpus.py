"""The bad-input corpus: files made by code, each case with the outcome it must have.

A :class:`Case` builds its files in a folder and returns the command line (``--out`` is added by
the test). ``expect`` is an error class of :mod:`smplify.errors` (the CLI prints one line naming
``names`` and exits with the class's ``exit_code``), or ``None``: success, with finite numbers.
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import struct
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from smplify import errors as E

FAST = ["--hypotheses", "1", "--retrieved", "0", "--max-iters", "3", "--pose-prior", "l2", "--no-render"]

# A standing person in a 640x480 image, COCO-17 order (x, y pixels).
COCO17 = np.array([[320, 80], [330, 70], [310, 70], [340, 75], [300, 75], [360, 120], [280, 120], [380, 180],
                   [260, 180], [390, 240], [250, 240], [345, 250], [295, 250], [350, 330], [290, 330],
                   [355, 410], [285, 410]], float)
# BODY_25 joint -> COCO-17 joint (-1: the mean of two, see _body25).
_B25_FROM_COCO = [0, None, 6, 8, 10, 5, 7, 9, None, 12, 14, 16, 11, 13, 15, 2, 1, 4, 3]


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    build: Callable[[Path], list[str]]  # makes the files under the folder, returns argv without --out
    expect: type | None  # an error class, or None for success
    names: str = ""  # a text the error line must contain (the file's name)
    has_person: bool | None = True  # on success: the result lists a person (None: either)
    says: str = ""  # a text the error line must also contain


def _img(d: Path, name: str = "good.jpg", size=(480, 640)) -> Path:
    img = np.full((*size, 3), 128, np.uint8)
    cv2.circle(img, (size[1] // 2, size[0] // 2), max(1, min(size) // 8), (40, 90, 200), -1)
    p = d / name
    ok, buf = cv2.imencode(Path(name).suffix if Path(name).suffix in (".png", ".bmp", ".tiff", ".webp") else ".jpg",
                           img)
    p.write_bytes(buf.tobytes())
    return p


def _body25(xy=COCO17, conf=1.0) -> list[float]:
    out = []
    for j in range(25):
        src = _B25_FROM_COCO[j] if j < len(_B25_FROM_COCO) else None
        if j == 1:
            p = (xy[5] + xy[6]) / 2
        elif j == 8:
            p = (xy[11] + xy[12]) / 2
        elif src is not None:
            p = xy[src]
        else:
            out += [0.0, 0.0, 0.0]  # feet: not given
            continue
        c = conf if np.isfinite(p).all() else 0.0
        out += [float(p[0]), float(p[1]), c]
    return out


def _write(d: Path, name: str, data) -> Path:
    p = d / name
    if isinstance(data, bytes):
        p.write_bytes(data)
    elif isinstance(data, str):
        p.write_text(data)
    elif isinstance(data, np.ndarray):
        np.save(p, data, allow_pickle=data.dtype == object)
    else:
        p.write_text(json.dumps(data))
    return p


def _kp(name: str, data, layout: str | None = None, image: str = "good.jpg"):
    """A fit of one good image with ``--keypoints NAME`` holding ``data``."""
    def build(d: Path) -> list[str]:
        _img(d, image)
        return [str(d / image), "--keypoints", str(_write(d, name, data)),
                *(["--layout", layout] if layout else []), *FAST]
    return build


def _image(name: str, data=None, size=None):
    """A fit of the image ``name`` (bytes ``data``, or a drawn image of ``size``) with the detector."""
    def build(d: Path) -> list[str]:
        if data is not None:
            _write(d, name, data)
        elif size is not None:
            _img(d, name, size)
        return [str(d / name), *FAST]
    return build


def _coco(vis=2, file_name="good.jpg", n=17) -> dict:
    kps = [v for (x, y) in COCO17[:n] for v in (float(x), float(y), vis)]
    return {"images": [{"id": 1, "file_name": file_name, "width": 640, "height": 480}],
            "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "keypoints": kps, "num_keypoints": n}],
            "categories": [{"id": 1, "name": "person"}]}


def _coco_with(**fields) -> dict:
    doc = _coco()
    doc["annotations"][0].update(fields)
    return doc


def _sparse_pickle_without_indices(bad_index: int | None = None) -> bytes:
    """A model pickle whose J_regressor is a SciPy sparse record missing its 'indices' (or, with
    ``bad_index``, holding that out-of-range row index: SciPy's toarray() segfaults on it)."""
    import scipy.sparse as sp

    reg = sp.csc_matrix(np.eye(3, 6))
    if bad_index is None:
        del reg.indices
    else:
        reg.indices[:] = bad_index
    return pickle.dumps({"J_regressor": reg, "v_template": np.zeros((6, 3))}, protocol=2)


def _mpii(vis=1, joints=None) -> list:
    j = joints if joints is not None else [[float(x), float(y)] for x, y in COCO17[[16, 14, 12, 11, 13, 15, 0, 0, 1,
                                                                                    2, 10, 8, 6, 5, 7, 9]]]
    return [{"image": "good.jpg", "joints": j, "joints_vis": [vis] * 16, "center": [320, 240], "scale": 2.0}]


def _mmpose(score=0.9):
    return [{"keypoints": COCO17.tolist(), "keypoint_scores": [score] * 17, "bbox": [[240, 60, 400, 420]],
             "bbox_score": 0.9}]


def _rows(conf=1.0, xy=COCO17) -> np.ndarray:
    return np.c_[xy, np.full(len(xy), conf)]


def _csv(a: np.ndarray) -> str:
    return "\n".join(",".join("nan" if not np.isfinite(v) else f"{v:.3f}" for v in r) for r in a) + "\n"


def _model(name: str, data):
    def build(d: Path) -> list[str]:
        _img(d)
        p = _write(d, name, data) if data is not None else d / name
        return [str(d / "good.jpg"), "--keypoints", str(_write(d, "k.csv", _csv(_rows()))), "--layout", "coco17",
                "--model", f"smpl:{p}", *FAST]
    return build


class _Boom:
    """A pickle that runs code when loaded: the restricted unpickler must refuse it."""

    def __reduce__(self):
        return (eval, ("open(__import__('os').environ.get('SMPLIFY_PWNED', '/tmp/smplify_pwned'), 'w')",))


def _npz_bytes(**arrays) -> bytes:
    import io
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _mask(data=None, size=(480, 640)):
    def build(d: Path) -> list[str]:
        _img(d)
        if data is not None:
            _write(d, "m.png", data)
        elif size is not None:
            m = np.zeros(size, np.uint8)
            m[60:420, 240:400] = 255
            cv2.imwrite(str(d / "m.png"), m)
        return [str(d / "good.jpg"), "--keypoints", str(_write(d, "k.csv", _csv(_rows()))), "--layout", "coco17",
                "--mask", str(d / "m.png"), *FAST]
    return build


def _video_bytes(n=6, size=(64, 64)) -> bytes:
    import tempfile
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "v.mp4"
        w = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"mp4v"), 10, size[::-1])
        for i in range(n):
            w.write(np.full((*size, 3), 40 + 10 * i, np.uint8))
        w.release()
        return p.read_bytes()


def _zeroed_video() -> bytes:
    b = bytearray(_video_bytes())
    i = b.find(b"mdat")
    size = struct.unpack(">I", b[i - 4:i])[0]
    b[i + 4:i - 4 + size] = bytes(size - 8)  # the frames' data zeroed, the container intact
    return bytes(b)


def _video(name: str, data: bytes | None):
    def build(d: Path) -> list[str]:
        if data is not None:
            _write(d, name, data)
        return [str(d / name), *FAST]
    return build


def _frames(files: dict):
    def build(d: Path) -> list[str]:
        (d / "frames").mkdir()
        for k, v in files.items():
            _write(d / "frames", k, v)
        return [str(d / "frames"), *FAST]
    return build


def _scan(name: str, data, *flags):
    def build(d: Path) -> list[str]:
        if data is not None:
            _write(d, name, data)
        return ["register", str(d / name), *flags]
    return build


def _nan_rows() -> np.ndarray:
    return np.full((17, 3), np.nan)


def cases() -> list[Case]:
    rows, good_json = _rows(), {"people": [{"pose_keypoints_2d": _body25()}]}
    far = _rows(xy=COCO17 * 1e7)
    same = _rows(xy=np.tile(COCO17[:1], (17, 1)))
    line = _rows(xy=np.c_[np.linspace(100, 500, 17), np.full(17, 240.0)])
    jpg = cv2.imencode(".jpg", np.full((480, 640, 3), 128, np.uint8))[1].tobytes()
    png16 = cv2.imencode(".png", np.full((120, 160, 3), 30000, np.uint16))[1].tobytes()
    rgba = cv2.imencode(".png", np.full((120, 160, 4), 200, np.uint8))[1].tobytes()
    depth = cv2.imencode(".png", np.full((120, 160), 1500, np.uint16))[1].tobytes()
    gray = cv2.imencode(".png", np.full((120, 160), 90, np.uint8))[1].tobytes()
    obj_arr = np.empty(1, object)
    obj_arr[0] = {"a": 1}
    C, K, I, M, L, O = E.ConfigError, E.KeypointFormatError, E.InputFileError, E.ModelFileError, E.LayoutError, None
    U = E.NoUsableKeypointsError
    return [
        # images, through the detector
        Case("image_missing", _image("missing.jpg"), I, "missing.jpg"),
        Case("image_text", _image("text.jpg", "not an image\n"), I, "text.jpg"),
        Case("image_empty", _image("empty.jpg", b""), I, "empty.jpg"),
        Case("image_random_bytes", _image("noise.png", bytes(range(256)) * 8), I, "noise.png"),
        Case("image_header_only", _image("head.jpg", jpg[:200]), I, "head.jpg"),
        Case("image_png_named_jpg", _image("png.jpg", gray), O, has_person=False),
        Case("image_1x1", _image("one.png", size=(1, 1)), O, has_person=False),
        Case("image_16bit_png", _image("deep.png", png16), O, has_person=False),
        Case("image_rgba_png", _image("rgba.png", rgba), O, has_person=False),
        Case("image_gray_png", _image("gray.png", gray), O, has_person=False),
        Case("image_bmp", _image("a.bmp", size=(60, 80)), O, has_person=False),
        Case("image_tiff", _image("a.tiff", size=(60, 80)), O, has_person=False),
        Case("image_webp", _image("a.webp", size=(60, 80)), O, has_person=False),
        Case("image_empty_folder", lambda d: [str((d / "none").mkdir() or d / "none"), *FAST], I, "none"),
        # OpenPose JSON
        Case("openpose_good", _kp("k.json", good_json), O),
        Case("openpose_invalid_json", _kp("k.json", "{not json"), K, "k.json"),
        Case("openpose_empty_file", _kp("k.json", ""), K, "k.json"),
        Case("openpose_wrong_length", _kp("k.json", {"people": [{"pose_keypoints_2d": [1.0] * 20}]}), K, "k.json"),
        Case("openpose_strings", _kp("k.json", {"people": [{"pose_keypoints_2d": ["a"] * 75}]}), U, "k.json"),
        Case("openpose_people_not_list", _kp("k.json", {"people": 5}), K, "k.json"),
        Case("openpose_top_level_list", _kp("k.json", [1, 2, 3]), K, "k.json"),
        Case("openpose_all_nan", _kp("k.json", {"people": [{"pose_keypoints_2d": [float("nan")] * 75}]}), U, "k.json"),
        Case("openpose_all_conf0", _kp("k.json", {"people": [{"pose_keypoints_2d": _body25(conf=0.0)}]}), U, "k.json"),
        Case("openpose_no_people", _kp("k.json", {"people": []}), O, has_person=False),
        # found by tests/benchmarks/bench_fuzz.py: wrong types inside files that parse, corrupt headers
        Case("openpose_pose_is_bool", _kp("k.json", {"people": [{"pose_keypoints_2d": True}]}), K, "k.json"),
        Case("openpose_huge_integer", _kp("k.json", '{"people": [' + "9" * 5000 + "]}"), K, "k.json"),
        Case("openpose_nested_too_deep", _kp("k.json", "[" * 100000 + "]" * 100000), K, "k.json"),
        Case("coco_categories_number", _kp("c.json", {**_coco(), "categories": 1.5}), K, "c.json"),
        Case("coco_keypoints_dict", _kp("c.json", _coco_with(keypoints={"a": 1})), K, "c.json"),
        Case("mmpose_score_string", _kp("m.json", [{**_mmpose()[0], "bbox_score": "high"}]), K, "m.json"),
        Case("mmpose_score_empty", _kp("m.json", [{**_mmpose()[0], "bbox_score": []}]), K, "m.json"),
        Case("mmpose_frame_id_null", _kp("m.json", {"instance_info": [{"frame_id": None, "instances": []}]}),
             K, "m.json"),
        Case("npy_header_unterminated", _kp("k.npy", b"\x93NUMPY\x01\x00\x10\x00{'descr': (\n  ", "coco17"),
             K, "k.npy"),
        Case("npy_header_eof", _kp("k.npy", b"\x93NUMPY\x01\x00\x46\x00", "coco17"), K, "k.npy"),
        Case("model_sparse_without_indices", _model("m.pkl", _sparse_pickle_without_indices()), M, "m.pkl"),
        Case("model_sparse_indices_out_of_range", _model("m.pkl", _sparse_pickle_without_indices(10 ** 6)), M, "m.pkl"),
        # COCO JSON
        Case("coco_good", _kp("c.json", _coco()), O),
        Case("coco_wrong_length", _kp("c.json", _coco(n=10)), K, "c.json"),
        Case("coco_all_invisible", _kp("c.json", _coco(vis=0)), U, "c.json"),
        Case("coco_file_name_escapes", _kp("c.json", _coco(file_name="../../../etc/passwd")), O, has_person=False),
        Case("coco_file_name_absolute", _kp("c.json", _coco(file_name="/abs/path/good.jpg")), O),
        # MMPose JSON
        Case("mmpose_good", _kp("m.json", _mmpose()), O),
        Case("mmpose_scores_zero", _kp("m.json", _mmpose(score=0.0)), U, "m.json"),
        Case("mmpose_instances_not_list", _kp("m.json", {"instances": 3}), K, "m.json"),
        # MPII JSON
        Case("mpii_good", _kp("p.json", _mpii()), O),
        Case("mpii_all_unlabelled", _kp("p.json", _mpii(vis=0)), U, "p.json"),
        Case("mpii_non_numeric", _kp("p.json", _mpii(joints=[["x", "y"]] * 16)), K, "p.json"),
        # CSV
        Case("csv_good", _kp("k.csv", _csv(rows), "coco17"), O),
        Case("csv_all_nan", _kp("k.csv", _csv(_nan_rows()), "coco17"), U, "k.csv"),
        Case("csv_all_conf0", _kp("k.csv", _csv(_rows(0.0)), "coco17"), U, "k.csv", says="usable keypoint"),
        Case("csv_wrong_columns", _kp("k.csv", _csv(COCO17), "coco17"), K, "k.csv"),
        Case("csv_no_layout", _kp("k.csv", _csv(rows)), C, "k.csv"),
        Case("csv_unknown_layout", _kp("k.csv", _csv(rows), "nosuch"), L, "nosuch"),
        Case("csv_coordinates_1e7", _kp("k.csv", _csv(far), "coco17"), O, has_person=None),
        Case("csv_identical_points", _kp("k.csv", _csv(same), "coco17"), O, has_person=None),
        Case("csv_collinear_points", _kp("k.csv", _csv(line), "coco17"), O, has_person=None),
        Case("csv_binary_junk", _kp("k.csv", bytes(range(256)), "coco17"), I, "k.csv"),
        # NPY
        Case("npy_good", _kp("k.npy", rows[None].astype(np.float32), "coco17"), O),
        Case("npy_wrong_shape", _kp("k.npy", COCO17.astype(np.float32), "coco17"), K, "k.npy"),
        Case("npy_object_pickle", _kp("k.npy", obj_arr, "coco17"), K, "k.npy"),
        Case("npy_truncated", _kp("k.npy", b"\x93NUMPY\x01\x00v\x00{'descr': '<f4'", "coco17"), K, "k.npy"),
        Case("npy_all_nan", _kp("k.npy", _nan_rows()[None], "coco17"), U, "k.npy"),
        # model files
        Case("model_missing", _model("none.pkl", None), M, "none.pkl"),
        Case("model_text", _model("m.pkl", "not a model\n"), M, "m.pkl"),
        Case("model_malicious_pickle", _model("m.pkl", pickle.dumps(_Boom())), M, "m.pkl"),
        Case("model_npz_missing_keys", _model("m.npz", _npz_bytes(foo=np.zeros(3))), M, "m.npz"),
        Case("model_npz_empty", _model("m.npz", b""), M, "m.npz"),
        # masks
        Case("mask_missing", lambda d: _mask(size=None)(d), C, "m.png"),
        # An undecodable mask is a note ("fitting without a mask"), not an error.
        Case("mask_text", _mask(data="not a png\n"), O),
        Case("mask_good", _mask(), O),
        # videos and frame folders
        Case("video_missing", _video("none.mp4", None), I, "none.mp4"),
        Case("video_text", _video("t.mp4", "not a video\n"), I, "t.mp4"),
        Case("video_empty", _video("e.mp4", b""), I, "e.mp4"),
        Case("video_undecodable_0x0", _video("z.mp4", _zeroed_video()), I, "z.mp4", says="cannot be decoded"),
        Case("video_truncated", _video("tr.mp4", _video_bytes()[:300]), I, "tr.mp4"),
        Case("frames_folder_of_junk", _frames({"0001.jpg": "x"}), I, "0001.jpg"),
        # scans and point clouds
        Case("scan_missing", _scan("none.ply", None, "--units", "m"), I, "none.ply"),
        Case("scan_ply_text", _scan("s.ply", "not a ply\n"), I, "s.ply"),
        Case("scan_obj_empty", _scan("s.obj", ""), I, "s.obj"),
        Case("scan_xyz_two_columns", _scan("s.xyz", "1 2\n3 4\n5 6\n"), I, "s.xyz"),
        Case("scan_npy_nan", _scan("s.npy", np.full((100, 3), np.nan)), I, "s.npy"),
        Case("scan_npy_too_few", _scan("s.npy", np.zeros((2, 3))), I, "s.npy"),
        Case("scan_stl_junk", _scan("s.stl", b"\x00" * 10), I, "s.stl"),
        Case("depth_png_three_channels", _scan("d.png", png16), I, "d.png"),
        Case("depth_png_no_intrinsics", _scan("d.png", depth), I, "d.png"),
    ]


# 3D keypoint files (read through the API's ``points3d=``; no CLI flag reads them): each is
# ``(name, file name, bytes, expected error class)``. Found by tests/benchmarks/bench_fuzz.py.
def _kp3d(**fields) -> bytes:
    doc = {"format": "smplify-keypoints3d", "layout": "h36m17", "frame": "camera", "units": "m",
           "images": {"good.jpg": [{"xyz": [[0.0, 0.1 * j, 3.0] for j in range(17)]}]}}
    doc.update(fields)
    return json.dumps(doc).encode()


def _structured_npy() -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.zeros((1, 17, 4), dtype=[("f0", "<f4")]))
    return buf.getvalue()


def points3d_cases() -> list[tuple[str, str, bytes, type]]:
    K, I = E.KeypointFormatError, E.InputFileError
    return [
        ("kp3d_layout_number", "p.json", _kp3d(layout=17), K),
        ("kp3d_frame_list", "p.json", _kp3d(frame=["camera"]), K),
        ("kp3d_xyz_strings", "p.json", _kp3d(images={"good.jpg": [{"xyz": [["a", "b", "c"]] * 17}]}), K),
        ("kp3d_conf_strings", "p.json", _kp3d(images={"good.jpg": [{"xyz": [[0, 0, 1]] * 17, "conf": ["x"] * 17}]}), K),
        ("kp3d_npy_structured_dtype", "p.npy", _structured_npy(), K),
        ("kp3d_npy_header_eof", "p.npy", b"\x93NUMPY\x01\x00\x46\x00", I),
    ]
