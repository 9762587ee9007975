"""fit_video: outputs, tracking, resume after SIGINT (equal to an uninterrupted run), bad frames."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import synth  # noqa: E402

from smplify.errors import ConfigError  # noqa: E402
from smplify.fitting.result import FitResult  # noqa: E402

N = 8

SCRIPT = """
import signal, sys, time
# Ctrl-C as in a terminal, even when this test runs in a background job, whose children start
# with SIGINT ignored (and then never raise KeyboardInterrupt)
signal.signal(signal.SIGINT, signal.default_int_handler)
sys.path.insert(0, {here!r})
import synth
from smplify.video.run import fit_video

class Slow(synth.SyntheticDetector):
    def detect(self, image, image_path=None):
        time.sleep({delay})
        return super().detect(image, image_path)

cfg, seq = synth.fast_configs()
fit_video({src!r}, {out!r}, detector=Slow(synth.people_keypoints({n}, 2)), window=2, config=cfg, sequence=seq,
          overlay=False, progress=False)
print("DONE")
"""


def _run_script(src, out, delay=0.0):
    code = SCRIPT.format(here=str(HERE), src=str(src), out=str(out), n=N, delay=delay)
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=os.environ | {"OMP_NUM_THREADS": "1"})


def _outputs(out: Path) -> dict:
    res = {}
    for f in sorted(out.glob("track_*.npz")):
        with np.load(f) as z:
            res[f.name] = {k: z[k] for k in z.files}
    for f in sorted((out / "frames").glob("*/result.json")):
        d = json.loads(f.read_text())
        d.pop("timings", None)
        res[str(f.relative_to(out))] = d
    res["errors.json"] = json.loads((out / "errors.json").read_text())
    return res


def _assert_same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        if isinstance(a[k], dict) and all(isinstance(v, np.ndarray) for v in a[k].values()):
            for name in a[k]:
                np.testing.assert_array_equal(a[k][name], b[k][name], err_msg=f"{k}:{name}")
        else:
            assert a[k] == b[k], k


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    d = tmp_path_factory.mktemp("clip")
    synth.write_frames(d / "frames", N)
    return d / "frames"


def test_sigint_then_rerun_equals_an_uninterrupted_run(clip, tmp_path):
    out = tmp_path / "cut"
    cut = _run_script(clip, out, delay=0.4)
    t0 = time.time()
    while not (out / "windows" / "window_00000.npz").exists():
        assert cut.poll() is None and time.time() - t0 < 90, cut.communicate()[1]
        time.sleep(0.05)
    cut.send_signal(signal.SIGINT)
    _, err = cut.communicate(timeout=60)
    assert cut.returncode != 0 and "interrupted" in err
    done = sorted(p.name for p in (out / "windows").glob("window_*.npz"))
    assert 1 <= len(done) < N // 2, done
    assert not list(out.glob("**/*.tmp*")), "no temporary files left behind"
    again = _run_script(clip, out)
    o, e = again.communicate(timeout=120)
    assert again.returncode == 0 and "DONE" in o, e
    ref = _run_script(clip, tmp_path / "ref")
    o, e = ref.communicate(timeout=120)
    assert ref.returncode == 0 and "DONE" in o, e
    _assert_same(_outputs(tmp_path / "ref"), _outputs(out))


def test_outputs_schema_tracks_and_resume_skips(clip, tmp_path):
    from smplify.video.run import fit_video

    cfg, seq = synth.fast_configs()
    det = synth.SyntheticDetector(synth.people_keypoints(N, 2))
    s = fit_video(clip, tmp_path, detector=det, window=4, config=cfg, sequence=seq, renderer="software",
                  progress=False)
    assert s["frames"] == N and sorted(s["tracks"]) == ["0", "1"] and s["errors"] == 0
    r = FitResult.from_dict(json.loads((tmp_path / "frames" / "000005" / "result.json").read_text()))
    assert r.frame_index == 5 and sorted(p.track_id for p in r.people) == [0, 1] and all(p.ok for p in r.people)
    assert all(p.quality.reproj_median_px < 8 for p in r.people)
    z = np.load(tmp_path / "track_0.npz")
    assert z["pose"].shape[0] == N and z["shape"].ndim == 1 and z["keypoints3d_coco17"].shape == (N, 17, 3)
    # person 0 walks right (x grows), person 1 walks left: the IDs stay with them (a swap would
    # jump ~1.8 m; the fast test schedule leaves a few cm of frame-to-frame wobble)
    x0 = np.load(tmp_path / "track_0.npz")["transl"][:, 0]
    x1 = np.load(tmp_path / "track_1.npz")["transl"][:, 0]
    assert (np.abs(np.diff(x0)) < 0.3).all() and (np.abs(np.diff(x1)) < 0.3).all()
    assert x0[-1] > x0[0] + 0.05 and x1[-1] < x1[0] - 0.05 and (x0 < x1).all()
    import cv2

    cap = cv2.VideoCapture(str(tmp_path / "overlay.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == N
    cap.release()
    s2 = fit_video(clip, tmp_path, detector=det, window=4, config=cfg, sequence=seq, overlay=False, progress=False)
    assert s2["fitted_frames_this_run"] == 0 and s2["tracks"] == s["tracks"]
    with pytest.raises(ConfigError, match="other settings"):
        fit_video(clip, tmp_path, detector=det, window=2, config=cfg, sequence=seq, progress=False)


def _corrupt_mjpg_frames(path: Path, frames: list[int]) -> None:
    """Overwrite the JPEG payload of some MJPG frames (each frame is one JPEG: FFD8 ... FFD9)."""
    data = bytearray(path.read_bytes())
    starts = [i for i in range(len(data) - 2) if data[i:i + 3] == b"\xff\xd8\xff"]
    for f in frames:
        s = starts[f]
        data[s:s + 600] = bytes(600)
    path.write_bytes(bytes(data))


def test_corrupt_frames_are_listed_and_the_run_finishes(tmp_path):
    from smplify.video.run import fit_video

    n = 8
    frames = tmp_path / "f"
    paths = synth.write_frames(frames, n, ext=".jpg")
    paths[3].write_bytes(b"not a jpeg at all")
    cfg, seq = synth.fast_configs()
    det = synth.SyntheticDetector(synth.people_keypoints(n, 1))
    s = fit_video(frames, tmp_path / "out", detector=det, window=4, config=cfg, sequence=seq, overlay=False,
                  progress=False)
    assert s["error_frames"] == [3] and sorted(s["tracks"]) == ["0"]
    errs = json.loads((tmp_path / "out" / "errors.json").read_text())
    assert errs[0]["frame"] == 3 and errs[0]["stage"] == "decode" and "frame_0003.jpg" in errs[0]["message"]
    assert not (tmp_path / "out" / "frames" / "000003").exists()
    assert (tmp_path / "out" / "frames" / "000004" / "result.json").exists()
    z = np.load(tmp_path / "out" / "track_0.npz")
    assert z["detected"].tolist() == [i != 3 for i in range(n)]  # frame 3 in-filled, flagged

    video = synth.write_video(tmp_path / "v.avi", n)
    _corrupt_mjpg_frames(video, [2, 5])
    s = fit_video(video, tmp_path / "vout", detector=det, window=4, config=cfg, sequence=seq, overlay=False,
                  progress=False)
    assert s["frames"] == n and s["error_frames"] == [2, 5]
    assert sorted(s["tracks"]) == ["0"] and s["tracks"]["0"]["frames"] == n - 2


def test_resume_keeps_a_complete_overlay_and_redraws_a_missing_one(clip, tmp_path):
    import cv2

    from smplify.video.run import fit_video

    cfg, seq = synth.fast_configs()
    det = synth.SyntheticDetector(synth.people_keypoints(N, 1))
    kw = dict(detector=det, window=4, config=cfg, sequence=seq, progress=False)
    s = fit_video(clip, tmp_path, **kw)
    assert s["overlay"] == "written" and s["fit_fps"] > 0
    assert (tmp_path / "summary.png").is_file()
    stamp = (tmp_path / "overlay.mp4").stat().st_mtime_ns
    s2 = fit_video(clip, tmp_path, **kw)
    assert s2["overlay"] == "kept" and (tmp_path / "overlay.mp4").stat().st_mtime_ns == stamp
    assert s2["fitted_frames_this_run"] == 0 and s2["fit_fps"] is None and s2["fps"] is None
    # a run stopped in its last window: no overlay yet; the rerun fits that window and draws all frames
    (tmp_path / "overlay.mp4").unlink()
    (tmp_path / "windows" / "window_00001.npz").unlink()
    s3 = fit_video(clip, tmp_path, **kw)
    assert s3["windows_resumed"] == 1 and s3["fitted_frames_this_run"] == 4 and s3["overlay"] == "written"
    cap = cv2.VideoCapture(str(tmp_path / "overlay.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == N
    cap.release()
