"""End to end: a synthetic anny scan registered through the API and the CLI; bad input gives one
clear error, never NaN parameters."""

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from smplify.register import RegisterConfig, register_scan  # noqa: E402
from smplify.register.config import default_stages  # noqa: E402
from smplify.register.errors import NotAPersonError, ScanError  # noqa: E402
from smplify.register.result import SCHEMA_VERSION, read_registration  # noqa: E402


def _quick() -> RegisterConfig:
    st = default_stages()
    return RegisterConfig(landmarks="off", fit_points=1200, dense_points=5000, model_points=1000,
                          stages=tuple(dataclasses.replace(s, iters=max(8, s.iters // 2)) for s in st))


@pytest.fixture(scope="module")
def body():
    from smplify.body import load_body_model

    return load_body_model("anny")


@pytest.fixture(scope="module")
def truth(body):
    """A mean-pose body turned 120 degrees, 1.2 m to the side, as a 3 mm-noise cloud in mm."""
    from smplify.fitting.terms import mean_pose

    p = body.zero_params(1)
    p["pose"] = mean_pose(body)[None].clone()
    p["shape"][0, 4] = 0.7
    p["global_orient"][0] = torch.tensor([0.0, math.radians(120), 0.0])
    p["transl"][0] = torch.tensor([1.2, 0.1, -0.4])
    with torch.no_grad():
        v = body(**p, vertices=True).vertices[0].double().numpy()
    import trimesh

    m = trimesh.Trimesh(v, body.faces.numpy(), process=False)
    pts, _ = trimesh.sample.sample_surface(m, 12000, seed=3)
    pts += np.random.default_rng(0).normal(0, 0.003, pts.shape)
    return v, pts


def test_register_synthetic_cloud_api(body, truth, tmp_path):
    v, pts = truth
    np.save(tmp_path / "scan.npy", pts * 1000.0)                  # millimetres, detected
    r = register_scan(tmp_path / "scan.npy", out=tmp_path / "out", config=_quick(), up="+y")
    assert r.frame["units"].startswith("mm")
    v2v = np.linalg.norm(r.vertices - v, axis=1).mean() * 1000
    assert v2v < 30.0, v2v
    assert r.metrics["scan_to_fit"]["mean"] < 10.0
    assert all(np.isfinite(np.asarray(x)).all() for x in r.params.values())
    f = np.asarray(r.facing)
    assert f @ np.array([math.sin(math.radians(120)), 0, math.cos(math.radians(120))]) > 0.9
    back = read_registration(tmp_path / "out" / "result.json")
    assert back.to_dict()["schema_version"] == SCHEMA_VERSION
    assert np.allclose(back.params["shape"], r.params["shape"], atol=1e-5)
    import trimesh

    fit = trimesh.load(tmp_path / "out" / "fit.ply", process=False)
    assert np.abs(np.asarray(fit.vertices) / 1000.0 - r.vertices).max() < 1e-4   # in the input's mm
    for name in ("report.png", "residuals.npz"):
        assert (tmp_path / "out" / name).is_file()


def test_detail_offsets_reduce_scan_to_fit(body, truth, tmp_path):
    v, pts = truth
    n = body.faces.numpy()
    from smplify.render.scene import vertex_normals

    dressed = v + 0.015 * vertex_normals(v.astype(np.float32), n)     # 1.5 cm "clothing"
    import trimesh

    cloud, _ = trimesh.sample.sample_surface(trimesh.Trimesh(dressed, n, process=False), 12000, seed=1)
    np.save(tmp_path / "dressed.npy", cloud)
    r = register_scan(tmp_path / "dressed.npy", out=tmp_path / "o", config=_quick(), detail="offsets",
                      units="m", up="+y")
    m = r.metrics
    assert m["scan_to_fit_detail"]["mean"] < 0.6 * m["scan_to_fit"]["mean"]
    d = np.load(tmp_path / "o" / "offsets.npz")
    assert d["offsets"].shape == (body.num_vertices, 3) and np.isfinite(d["offsets"]).all()
    assert (tmp_path / "o" / "fit_detail.ply").is_file()


def test_non_human_object_is_refused(tmp_path):
    import trimesh

    box = trimesh.creation.box((0.6, 1.7, 0.6))
    pts, _ = trimesh.sample.sample_surface(box, 8000, seed=0)
    np.save(tmp_path / "box.npy", pts)
    with pytest.raises(NotAPersonError, match="is it a person"):
        register_scan(tmp_path / "box.npy", out=tmp_path / "o", config=_quick(), units="m", up="+y")
    assert not (tmp_path / "o" / "result.json").exists()


def test_cli_register_and_bad_input(truth, tmp_path, capsys):
    from smplify.cli.main import main

    v, pts = truth
    np.savetxt(tmp_path / "scan.xyz", pts, fmt="%.5f")
    rc = main(["register", str(tmp_path / "scan.xyz"), "--out", str(tmp_path / "cli"), "--landmarks", "off",
               "--up", "+y", "--no-report"])
    assert rc == 0
    res = json.loads((tmp_path / "cli" / "result.json").read_text())
    assert res["schema"] == "smplify.registration" and "report" not in res["outputs"]
    np.save(tmp_path / "km.npy", pts * 1e6)                       # a 1700 km person in "m"
    rc = main(["register", str(tmp_path / "km.npy"), "--out", str(tmp_path / "bad"), "--units", "m"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "km.npy" in err[0] and "--units" in err[0]
    assert not (tmp_path / "bad").exists()


def test_scan_error_is_a_smplify_error():
    from smplify.errors import SmplifyError

    assert issubclass(ScanError, SmplifyError) and issubclass(NotAPersonError, SmplifyError)


def test_default_schedule_is_longest_at_the_5cm_scale_on_every_point():
    # bench_register.py: the arms and hands reach the scan at 5 cm (60 iterations, all samples);
    # 20 or 40 iterations there, or 60 on a 1500-point subset, left full-scan v2v 1-2 mm worse
    st = {s.name: s for s in default_stages()}
    coarse = st["coarse"]
    assert coarse.sigma_cm == 5.0 and coarse.points == 0 and coarse.model_points == 0
    assert coarse.iters >= 60 and coarse.iters == max(s.iters for s in st.values())
