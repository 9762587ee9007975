"""Sequence fitting: one track's window of frames as one tensor problem.

A window of ``M`` consecutive processed frames of one track is a single unit of the batched fit
(``group_size=M``, ``share_shape=True``, :func:`smplify.fitting.search.fit_stages`): one body
shape for all its frames, a per-frame pose, orientation and translation, and the ``smoothness``
term (:mod:`smplify.fitting.terms.smoothness`: accelerations of the 3D keypoints, joint and root
rotation matrices and translation, in the same objective as the data term).

Windows chain: the previous window's last two fitted frames enter the acceleration term as
constants (so there is no kink at the boundary), the next window starts from the last fitted
frame (warm start), and once the track has ``shape_frames`` detected frames its shape is frozen
(one shape per track from then on; before, each window refines it, shared by its frames).
A track's windows start from a single-image fit (every orientation hypothesis) of their best
frame until its shape is frozen. The camera (intrinsics) is the video's, shared by every frame.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from types import SimpleNamespace

import numpy as np
import torch

from smplify.camera import Camera
from smplify.fitting.config import FitConfig, StageConfig
from smplify.fitting.fitter import fit_people
from smplify.fitting.objective import Evaluation, get_term
from smplify.fitting.problem import choose_fit_layout, prepare_problem
from smplify.fitting.search import Hypotheses, Search, fit_stages
from smplify.fitting.terms.smoothness import smoothness_data
from smplify.keypoints import Keypoints2D, convert_layout

__all__ = ["SequenceConfig", "TrackState", "WindowFit", "fit_track_window", "smoothness_term",
           "keypoints_in_layout"]


@dataclasses.dataclass(frozen=True)
class SequenceConfig:
    """Settings of sequence fitting.

    Attributes:
        window: frames per window (processed frames, after ``--every``).
        keypoints: weight of the 3D keypoint acceleration (cm / frame^2, squared, summed).
        pose: weight of the joint rotation-matrix acceleration (x100, squared, summed).
        orient: weight of the root rotation-matrix acceleration (x100, squared, summed).
        transl: weight of the translation acceleration (cm / frame^2, squared, summed).
        max_gap: a track missed for at most this many frames is in-filled across the gap (and
            its motion stays smooth through it); after a longer gap it restarts from its shape.
        shape_frames: the shape is re-estimated (from the previous one, shared within the
            window) until the track has this many detected frames, then frozen: a person
            entering the image is not stuck with the shape of a half-visible first window.
        min_track_frames: a new track is fitted once a window holds this many of its
            detections (shorter ones are mostly false detections; their people say why in
            ``result.json``).
        first_stages: stages of a track's first window (shape free).
        frame_stages: stages of the following windows with every frame a problem of its own
            (no smoothness; empty: skip), from the warm start.
        stages: then the stages of the window as one problem with the smoothness term (shape frozen).
    """

    # the smoothness weights and stages were chosen on bench_video.py (docs/tuning.md, "Video sequences")
    window: int = 20
    keypoints: float = 0.000375
    pose: float = 0.000375
    orient: float = 0.00125
    transl: float = 0.015
    max_gap: int = 10
    shape_frames: int = 20
    min_track_frames: int = 3
    first_stages: tuple[StageConfig, ...] = (
        StageConfig("seq_first", weights={"pose_prior": 3.0, "shape_prior": 2.0, "bending": 3.0, "gravity": 1.0,
                                          "smoothness": 1.0}, hands=0.5, max_iters=30),
        StageConfig("seq_first_refine", weights={"gravity": 1.0, "smoothness": 1.0}, hands=1.0,
                    optimize=("pose", "global_orient", "transl"), max_iters=120),
    )
    frame_stages: tuple[StageConfig, ...] = ()
    stages: tuple[StageConfig, ...] = (
        StageConfig("seq", weights={"gravity": 1.0, "smoothness": 1.0}, hands=1.0,
                    optimize=("pose", "global_orient", "transl"), max_iters=120),
    )

    def __post_init__(self) -> None:
        from smplify.errors import ConfigError

        if self.window < 2:
            raise ConfigError(f"--window {self.window} must be >= 2 frames")
        for f in ("keypoints", "pose", "orient", "transl"):
            if getattr(self, f) < 0:
                raise ConfigError(f"smoothness weight {f}={getattr(self, f)} must be >= 0")


@dataclasses.dataclass
class TrackState:
    """What a track's next window needs from the previous one (numpy, float32).

    Attributes:
        shape: ``(S,)`` the track's shape.
        pose, global_orient, transl: the last (up to) two fitted frames, ``(P, J-1, 3)``,
            ``(P, 3)``, ``(P, 3)``, oldest first.
        keypoints3d: ``(P, K, 3)`` their 3D keypoints in ``layout`` (camera frame, metres).
        layout: the fit layout.
        last_step: processed-frame number of the last fitted frame.
        n_detected: detected frames of the track fitted so far.
    """

    shape: np.ndarray
    pose: np.ndarray
    global_orient: np.ndarray
    transl: np.ndarray
    keypoints3d: np.ndarray
    layout: str
    last_step: int
    n_detected: int = 0

    def to_arrays(self, prefix: str) -> dict:
        return {f"{prefix}{k}": np.asarray(getattr(self, k)) for k in
                ("shape", "pose", "global_orient", "transl", "keypoints3d")} | {
            f"{prefix}layout": np.asarray(self.layout), f"{prefix}last_step": np.asarray(self.last_step),
            f"{prefix}n_detected": np.asarray(self.n_detected)}

    @classmethod
    def from_arrays(cls, d, prefix: str) -> "TrackState":
        return cls(*(np.asarray(d[f"{prefix}{k}"]) for k in ("shape", "pose", "global_orient", "transl",
                                                              "keypoints3d")),
                   str(d[f"{prefix}layout"]), int(d[f"{prefix}last_step"]), int(d[f"{prefix}n_detected"]))


@dataclasses.dataclass
class WindowFit:
    """One track's fitted window.

    Attributes:
        steps: ``(M,)`` processed-frame numbers of the window's frames.
        detected: ``(M,)`` bool, frames where the track had a detection (others are in-filled
            by the smoothness term).
        params: ``pose (M, J-1, 3)``, ``shape (M, S)``, ``global_orient (M, 3)``, ``transl (M, 3)``.
        layout: the fit layout; ``target`` ``(M, K, 2)`` / ``conf`` ``(M, K)`` the keypoints in it.
        energy: the window's final objective.
        state: the :class:`TrackState` for the next window.
    """

    steps: np.ndarray
    detected: np.ndarray
    params: dict
    layout: str
    target: np.ndarray
    conf: np.ndarray
    energy: float
    state: TrackState


def smoothness_term(seq: SequenceConfig, M: int, prefix: dict | None, kp_valid: torch.Tensor):
    """The smoothness energy of one window of ``M`` frames (one unit), as a callable.

    Args:
        seq: the weights.
        M: frames in the window.
        prefix: ``pose (P, J-1, 3)``, ``global_orient (P, 3)``, ``transl (P, 3)``,
            ``keypoints3d (P, K, 3)`` tensors of the previous window's last ``P`` frames, or ``None``.
        kp_valid: ``(K,)`` bool, keypoints the body regresses in the fit layout.
    Returns:
        ``term(params, out) -> (M,)``: the registered ``smoothness`` term on this window's data
        rows (:func:`~smplify.fitting.terms.smoothness.smoothness_data`), spread over its frames.
    """
    rows = smoothness_data(M, _smoothness_weights(seq), prefix)
    term = get_term("smoothness")

    def energy(params, out):
        if params["transl"].shape[0] != M:
            raise RuntimeError(f"smoothness term built for {M} frames got {params['transl'].shape[0]}")
        posed = SimpleNamespace(keypoints=out.keypoints, keypoint_valid=kp_valid)
        return term.energy(Evaluation(params, posed, rows, None, None, None, M), 1.0)

    return energy


def _smoothness_weights(seq: SequenceConfig) -> tuple[float, float, float, float]:
    return seq.keypoints, seq.pose, seq.orient, seq.transl


def _nearest(detected: np.ndarray) -> np.ndarray:
    idx = np.flatnonzero(detected)
    pos = np.arange(len(detected))
    return idx[np.abs(pos[:, None] - idx[None, :]).argmin(1)]


def _centre(xy: np.ndarray, conf: np.ndarray) -> np.ndarray:
    vis = conf > 0.05
    return xy[vis].mean(0) if vis.any() else xy.mean(0)


def fit_track_window(body, people: Sequence[Keypoints2D | None], steps: Sequence[int], camera: Camera,
                     config: FitConfig, seq: SequenceConfig, state: TrackState | None, *,
                     priors=None) -> WindowFit | None:
    """Fit one track over one window.

    Args:
        body: the body model.
        people: per frame of the window the track's detection, or ``None`` (missed frame); at
            least one must be given. All given ones share a layout.
        steps: ``(M,)`` processed-frame numbers of those frames (consecutive).
        camera: the video's intrinsics.
        config: the fitter settings (priors, data term, optimiser, hypotheses of the first fit);
            ``fixed_shape=None`` holds the body's ``sequence_fixed_shape`` (anny: its 9 local
            changes), not the single-image default.
        seq: :class:`SequenceConfig`.
        state: the track's state after its previous window, or ``None`` for a new track.
        priors: a built :class:`~smplify.fitting.terms.PriorSet` to reuse.
    Returns:
        :class:`WindowFit`, or ``None`` when a new track has no frame with enough keypoints.
    """
    M = len(people)
    det = np.array([p is not None for p in people])
    if not det.any():
        raise ValueError("fit_track_window needs at least one detection in the window")
    if config.fixed_shape is None:  # the body's sequence default (anny: its local changes held)
        config = config.replace(fixed_shape=tuple(getattr(body, "sequence_fixed_shape", ())))
    layout = next(p.layout for p in people if p is not None)
    fl = state.layout if state is not None else choose_fit_layout(body, layout)
    near = _nearest(det)
    filled = [people[i] if det[i] else people[int(near[i])] for i in range(M)]
    prob = prepare_problem(body, filled, [camera] * M, config, fl, (0.0,))
    conf = torch.where(torch.as_tensor(~det)[:, None], 0.0, prob.data["conf"])  # in-filled frames: no data
    prob = prob.with_data(conf=conf)
    frozen = state is not None and state.n_detected >= seq.shape_frames
    start = _window_start(body, people, det, prob, config, camera, seq, state, frozen)
    if start is None:
        return None
    ref_params, c_ref, stages = start
    prefix = None
    if state is not None and state.last_step == int(steps[0]) - 1:  # adjacent: no kink at the boundary
        prefix = {k: torch.as_tensor(np.asarray(getattr(state, k), np.float32))
                  for k in ("pose", "global_orient", "transl", "keypoints3d")}
    init = _warm_start(ref_params, c_ref, prob, det, near, camera)
    prob = prob.with_init(init).with_data(**smoothness_data(M, _smoothness_weights(seq), prefix))
    search = Search(body, config, priors)  # no camera stage: the window starts from fitted frames
    h = Hypotheses(prob, 1)
    if frozen and seq.frame_stages:
        # every frame alone first (M small problems converge in far fewer iterations than one
        # big one), then the window jointly with the smoothness term from there
        h = fit_stages(search, h, seq.frame_stages)
    h = fit_stages(search, dataclasses.replace(h, problem=h.problem.grouped(M, share_shape=True)), stages)
    params = {k: v.numpy().astype(np.float32) for k, v in h.params.items()}
    if frozen:  # keep the track's shape bit for bit (not its sigmoid round trip)
        params["shape"] = np.repeat(np.asarray(state.shape, np.float32)[None], M, 0)
    with torch.no_grad():
        out = body(**{k: torch.as_tensor(v) for k, v in params.items()}, layout=fl)
    kp3d = out.keypoints.numpy().astype(np.float32)
    P = min(2, M)
    new_state = TrackState(params["shape"][0], params["pose"][-P:], params["global_orient"][-P:],
                           params["transl"][-P:], kp3d[-P:], fl, int(steps[-1]),
                           (state.n_detected if state is not None else 0) + int(det.sum()))
    return WindowFit(np.asarray(steps), det, params, fl, prob.data["target"].numpy(), conf.numpy(),
                     float(h.energy.view(-1)[0]), new_state)


def _window_start(body, people, det, prob, config: FitConfig, camera: Camera, seq: SequenceConfig,
                  state: TrackState | None, frozen: bool):
    """``(params, 2D centre (2,), stages)`` the window starts from: a new or young track a
    single-image fit of its best frame (so that a wrong start, a person entering the image half
    visible, is not carried on), else the track's last fitted frame projected; ``None`` for a
    new track without a frame that fits."""
    target, conf = prob.data["target"].numpy(), prob.data["conf"].numpy()
    ref = None if frozen else _reference_fit(body, people, det, prob, config, camera)
    if ref is not None:
        ref_i, ref_params = ref
        return ref_params, _centre(target[ref_i], conf[ref_i]), seq.first_stages
    if state is None:
        return None
    ref_params = {"pose": state.pose[-1], "shape": state.shape, "global_orient": state.global_orient[-1],
                  "transl": state.transl[-1]}
    # project the last fitted frame's 3D centre: the start follows the person from there
    layout = prob.layout
    X = state.keypoints3d[-1][np.asarray(_rest_valid(body, layout))].mean(0)
    c_ref = np.array([camera.fx * X[0] / X[2] + camera.cx, camera.fy * X[1] / X[2] + camera.cy])
    return ref_params, c_ref, seq.stages if frozen else seq.first_stages


def _warm_start(ref_params: dict, c_ref: np.ndarray, prob, det: np.ndarray, near: np.ndarray,
                camera: Camera) -> dict:
    """The reference body in every frame of the window, moved with the 2D centre (in-filled
    frames with their nearest detection's): starting ``pose, shape, global_orient, transl`` ``(M, ...)``."""
    target, conf = prob.data["target"].numpy(), prob.data["conf"].numpy()
    M, f = len(det), 0.5 * (camera.fx + camera.fy)
    z = float(ref_params["transl"][2])
    init_t = []
    for i in range(M):
        c = _centre(target[i], conf[i]) if det[i] else _centre(target[int(near[i])], np.ones(len(target[i])))
        d = (c - c_ref) * z / f
        init_t.append(np.asarray(ref_params["transl"], np.float32) + np.array([d[0], d[1], 0.0], np.float32))

    def each(k):
        return torch.as_tensor(np.repeat(np.asarray(ref_params[k], np.float32)[None], M, 0))

    out = {"pose": each("pose"), "shape": each("shape"), "global_orient": each("global_orient"),
           "transl": torch.as_tensor(np.stack(init_t))}
    if ref_params.get("face_units") is not None:  # a hands-face body's reference fit (SMPLify-X mode)
        out["face_units"] = each("face_units")
    return out


def _rest_valid(body, layout: str) -> np.ndarray:
    """``(K,)`` bool validity of the layout's keypoints for this body model."""
    return body.keypoint_valid(layout).cpu().numpy().astype(bool)


def _reference_fit(body, people, det, prob, config: FitConfig, camera: Camera):
    """Single-image fit (all orientation hypotheses) of the window's frames with the most
    keypoints, best first; ``(frame index, params)`` of the first that fits, or ``None``."""
    n_vis = (prob.data["conf"].numpy() > 0).sum(1)
    order = [int(i) for i in np.argsort(-n_vis, kind="stable") if det[i] and n_vis[i] >= config.data.min_keypoints]
    # without the single-image limb depth searches (after stage 2 or after the last stage): from
    # the stage-2 search's starts the window fits of the two-person benchmark clip ended at 1.18x
    # the per-frame 2D error instead of 1.00x (bench_video.py --clips two), and the last-stage
    # one leaves the clip's 2D error as it is (3.52 against 3.51 px over its 230 frames); the
    # temporal terms settle the limbs' depth instead
    config = config.replace(hypotheses=dataclasses.replace(config.hypotheses, depth_search=0, final_flips=0))
    for i in order[:3]:
        res = fit_people(body, [people[i]], camera, config)
        p = res.people[0]
        if p.ok:
            return i, p.params()
    return None


def keypoints_in_layout(body, params: dict, fit_layout: str, layout: str) -> tuple[np.ndarray, np.ndarray]:
    """``(M, K, 3)`` 3D keypoints of ``layout`` (camera frame, metres) and ``(K,)`` validity, from
    the body when it regresses ``layout``, else converted from ``fit_layout`` by joint name."""
    from smplify.keypoints import get_layout

    name = get_layout(layout).name
    tp = {k: torch.as_tensor(v) for k, v in params.items()}
    with torch.no_grad():
        if name in body.layouts:
            out = body(**tp, layout=name)
            v = out.keypoint_valid
            K = out.keypoints.shape[1]
            return out.keypoints.numpy(), (np.ones(K, bool) if v is None else v.numpy().astype(bool))
        out = body(**tp, layout=fit_layout)
    v = out.keypoint_valid
    vf = (np.ones(out.keypoints.shape[1]) if v is None else v.numpy()).astype(np.float32)
    xyz, c = convert_layout(out.keypoints.numpy(), np.broadcast_to(vf, out.keypoints.shape[:2]), fit_layout, name)
    return xyz, c[0] > 0
