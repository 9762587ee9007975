"""write_fit_outputs: files, order, round trip through load_result, meshes, and failures."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from fake_fit import BlobBody, blob_result
from smplify.errors import InputFileError, OutputError, RenderError
from smplify.io import OutputOptions, load_result, result_vertices, write_fit_outputs
from smplify.io.mesh_files import camera_to_world

SOFT = OutputOptions(renderer="software", mesh_formats=("obj", "ply", "glb"))


@pytest.fixture(scope="module")
def body():
    return BlobBody()


@pytest.fixture(scope="module")
def written(body, tmp_path_factory):
    res = blob_result(body, n_people=2, unfitted=1)
    img = np.full((240, 320, 3), 128, np.uint8)
    out = tmp_path_factory.mktemp("fit")
    paths = write_fit_outputs(res, img, out, body=body, options=SOFT)
    return res, out, paths


def test_all_files_written(written):
    res, out, paths = written
    expected = {"result.json", "result.npz", "overlay.png", "side.png", "keypoints.png", "report.png"}
    expected |= {f"person_{i}.{f}" for i in (0, 1) for f in ("obj", "ply", "glb")}
    assert set(paths) == expected
    assert all((out / n).is_file() and (out / n).stat().st_size > 0 for n in expected)
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left
    assert json.loads((out / "result.json").read_text()) == json.loads(json.dumps(res.to_dict()))


def test_round_trip_vertices(written, body):
    res, out, _ = written
    want = result_vertices(res, body)
    for src in (out, out / "result.json", out / "result.npz"):
        back, verts = load_result(src, body=body)
        assert [p.ok for p in back.people] == [True, True, False]
        assert len(verts) == 2
        for a, b in zip(verts, want):
            assert np.abs(a - b).max() < 1e-5
    with np.load(out / "result.npz") as z:
        assert z["vertices"].shape == (2, len(want[0]), 3)
        assert np.abs(z["vertices"] - np.stack(want)).max() < 1e-6
        assert z["person_index"].tolist() == [0, 1]
        assert z["faces"].shape == tuple(body.faces.shape)


def test_round_trip_json_only(written, body, tmp_path):
    res, out, _ = written
    (tmp_path / "result.json").write_text((out / "result.json").read_text())
    _, verts = load_result(tmp_path / "result.json", body=body)
    for a, b in zip(verts, result_vertices(res, body)):
        assert np.abs(a - b).max() < 1e-5  # json rounds to 1e-6


def test_meshes_in_camera_space(written, body):
    res, out, _ = written
    want = result_vertices(res, body)
    for i, v in enumerate(want):
        obj = trimesh.load(out / f"person_{i}.obj", process=False, force="mesh")
        assert obj.vertices.shape == v.shape
        assert np.abs(obj.vertices - v).max() < 1e-6
        assert obj.faces.shape == tuple(body.faces.shape)
        glb = trimesh.load(out / f"person_{i}.glb", force="mesh")
        assert len(glb.vertices) == len(v)
        ply = trimesh.load(out / f"person_{i}.ply", process=False)
        assert np.abs(ply.vertices - v).max() < 1e-5
    # Translation applied: the two people are where the fit put them (transl 1.2 m apart in x).
    assert 0.8 < want[1][:, 0].mean() - want[0][:, 0].mean() < 1.6
    assert 2.5 < want[0][:, 2].mean() < 3.5


def test_world_axes(body, tmp_path):
    res = blob_result(body, n_people=1)
    write_fit_outputs(res, None, tmp_path, body=body,
                      options=OutputOptions(renderer="software", views=(), mesh_formats=("obj",), world=True))
    v = result_vertices(res, body)[0]
    obj = trimesh.load(tmp_path / "person_0.obj", process=False, force="mesh")
    assert np.abs(obj.vertices - camera_to_world(v)).max() < 1e-6
    assert obj.vertices[:, 2].mean() < 0  # in front of the camera is -z in y-up axes


def test_unwritable_folder(body, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    res = blob_result(body, n_people=1)
    with pytest.raises(OutputError, match="file.txt"):
        write_fit_outputs(res, None, blocker / "out", body=body, options=SOFT)
    with pytest.raises(OutputError, match="existing file"):
        write_fit_outputs(res, None, blocker, body=body, options=SOFT)


def test_render_failure_keeps_result(body, tmp_path, monkeypatch):
    import smplify.render.views as views

    def boom(*a, **k):
        raise RuntimeError("GL exploded")

    monkeypatch.setattr(views, "render_overlay", boom)
    monkeypatch.setattr(views, "render_side", boom)
    res = blob_result(body, n_people=1)
    with pytest.raises(RenderError) as ei:
        write_fit_outputs(res, None, tmp_path, body=body, options=SOFT)
    msg = str(ei.value)
    assert "overlay" in msg and "GL exploded" in msg and "result.json" in msg and str(tmp_path) in msg
    assert (tmp_path / "result.json").is_file() and (tmp_path / "person_0.obj").is_file()
    assert (tmp_path / "keypoints.png").is_file()  # views that don't need the renderer still come
    assert "result.json" in ei.value.paths


def test_nobody_fitted(body, tmp_path):
    res = blob_result(body, n_people=0, unfitted=1)
    paths = write_fit_outputs(res, np.zeros((240, 320, 3), np.uint8), tmp_path, body=body, options=SOFT)
    assert "result.json" in paths and "overlay.png" in paths and not any(n.startswith("person_") for n in paths)
    back, verts = load_result(tmp_path, body=body)
    assert verts == [] and not back.people[0].ok


def test_load_result_errors(tmp_path):
    with pytest.raises(InputFileError, match="does not exist"):
        load_result(tmp_path / "missing.json", vertices=False)
    bad = tmp_path / "result.json"
    bad.write_text('{"schema": "something else"}')
    with pytest.raises(InputFileError, match="not a smplify result|cannot read"):
        load_result(bad, vertices=False)
    bad.write_text("{not json")
    with pytest.raises(InputFileError, match="result.json"):
        load_result(bad, vertices=False)


def test_anny_round_trip(tmp_path):
    """The acceptance case on the real default model: 1e-5 m through result.json (and .npz)."""
    try:
        from smplify.body.registry import load_body_model

        anny = load_body_model("anny")
    except Exception as e:  # noqa: BLE001 - no anny cache on this machine
        pytest.skip(f"anny body model not available: {e}")
    import dataclasses

    res = dataclasses.replace(blob_result(anny, n_people=2, seed=3), body_model="anny")
    paths = write_fit_outputs(res, None, tmp_path, body=anny,
                              options=OutputOptions(views=(), mesh_formats=("obj", "glb")))
    want = result_vertices(res, anny)
    assert len(want[0]) == 13718
    _, back = load_result(tmp_path / "result.json")  # body model rebuilt from the spec "anny"
    assert max(np.abs(a - b).max() for a, b in zip(back, want)) < 1e-5
    (tmp_path / "result.npz").unlink()
    _, back = load_result(tmp_path / "result.json", body=anny)  # json alone (rounded to 1e-6)
    assert max(np.abs(a - b).max() for a, b in zip(back, want)) < 1e-5
    obj = trimesh.load(paths["person_1.obj"], process=False, force="mesh")
    assert np.abs(obj.vertices - want[1]).max() < 1e-6
    assert len(trimesh.load(paths["person_1.glb"], force="mesh").vertices) == 13718


def test_overlay_video_per_frame(body, tmp_path):
    """The video path: one renderer, render_result_overlay per frame, VideoWriter."""
    import cv2

    from smplify.io.video_writer import VideoWriter
    from smplify.render import get_renderer, render_result_overlay

    r = get_renderer("software")
    faces = body.faces.numpy()
    with VideoWriter(tmp_path / "overlay.mp4", fps=10, quiet=True) as w:
        for k in range(3):
            res = blob_result(body, n_people=2, seed=k, track_ids=True)
            frame = np.full((240, 320, 3), 60 + 40 * k, np.uint8)
            out = render_result_overlay(frame, res, result_vertices(res, body), faces, SOFT, renderer=r)
            assert out.shape == frame.shape and (out != frame).any()
            w.write(out)
    cap = cv2.VideoCapture(str(tmp_path / "overlay.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
