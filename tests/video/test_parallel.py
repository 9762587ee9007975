"""Many videos: --workers N processes, and the optional Ray integration (local mode)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import synth  # noqa: E402

from smplify.errors import ConfigError  # noqa: E402
from smplify.video.parallel import fit_videos, fit_videos_ray, output_dirs  # noqa: E402


def test_output_dirs_unique_names(tmp_path):
    dirs = output_dirs(["a/clip.mp4", "b/clip.mp4", "c/other.mp4", "frames/"], tmp_path)
    assert [d.name for d in dirs] == ["clip", "clip-2", "other", "frames"]


def _clips(tmp_path, n=2):
    out = []
    for i in range(n):
        synth.write_frames(tmp_path / f"clip{i}", 4)
        out.append(tmp_path / f"clip{i}")
    return out


@pytest.mark.slow
def test_two_workers_fit_two_videos_and_report_a_bad_one(tmp_path):
    cfg, seq = synth.fast_configs()
    det = synth.SyntheticDetector(synth.people_keypoints(4, 1))
    srcs = _clips(tmp_path) + [tmp_path / "missing.mp4"]
    res = fit_videos(srcs, tmp_path / "out", workers=2, detector=det, window=4, config=cfg, sequence=seq,
                     overlay=False)
    assert [r.get("frames") for r in res[:2]] == [4, 4]
    assert "does not exist" in res[2]["error"]
    for r in res[:2]:
        assert Path(r["out_dir"]).parent == tmp_path / "out", r
        assert (Path(r["out_dir"]) / "track_0.npz").exists() and (Path(r["out_dir"]) / "summary.json").exists(), \
            sorted(p.name for p in Path(r["out_dir"]).iterdir())
    with pytest.raises(ConfigError, match="--workers"):
        fit_videos(srcs, tmp_path / "out", workers=0)


def test_ray_local_mode(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed here (pip install 'smplify[ray]'); "
                                            "its wheel is ~80 MB with its dependencies")
    cfg, seq = synth.fast_configs()
    det = synth.SyntheticDetector(synth.people_keypoints(4, 1))
    # Newer Ray has no in-process local mode: its workers are new processes, which must find the
    # tests' `synth` helper module (the detector object travels to them pickled).
    here = str(Path(__file__).resolve().parent)
    env = {"PYTHONPATH": os.pathsep.join([here] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env})
    except (RuntimeError, TypeError, ValueError):
        pass  # fit_videos_ray starts its own
    try:
        res = fit_videos_ray(_clips(tmp_path), tmp_path / "out", local_mode=True, detector=det, window=4,
                             config=cfg, sequence=seq, overlay=False)
    finally:
        ray.shutdown()
    assert [r["frames"] for r in res] == [4, 4]


def test_ray_missing_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match=r"smplify\[ray\]"):
        fit_videos_ray([tmp_path], tmp_path / "out")
