"""Gravity prior: people stand in gravity, and photos are taken with the camera roughly level.

A single view cannot tell a torso or a thigh tilted towards the camera from one tilted away: both
project alike (the depth ambiguity of every bone). The pose prior cannot settle it either, since
it scores joint rotations relative to the pelvis, blind to which way is up. Left to the data and
the pose prior, fits lean back 35 degrees where the person stands straight, or crouch with both
thighs towards the camera where the legs are straight (Human3.6M S1 and S8 in
``tests/benchmarks/bench_fit_h36m.py``). This prior narrows that down, it does not remove it: it
takes that benchmark from 78 to 68 mm, and S1 still leans (the README's figures).

This prior scores the world direction of the five segments that carry the body, against the
world's up ``u``: the torso (mid-hip to the base of the neck), both thighs (knee to hip) and both
shins (ankle to knee). Each unit direction ``d_s`` has a von Mises-Fisher density about ``u``,
``p(d_s | u) ~ exp(kappa_s d_s . u)``, whose concentrations ``kappa_s`` are fitted by maximum
likelihood to the CMU motion-capture corpus (train split, world ``+y`` up; left and right
pooled), then multiplied by ``sharpness``.

The up direction in camera coordinates depends on the camera's pitch ``p`` (> 0: looking down)
and roll ``r``, which a photo does not give: ``u(p, r) = (sin r cos p, -cos r cos p, -sin p)`` in
OpenCV axes (``y`` down, ``z`` forward). The prior marginalises them over a grid with a Gaussian
prior (standard deviations ``pitch_sd_deg`` and ``roll_sd_deg``):

    E(d) = -log sum_g pi_g exp( sum_s kappa_s (d_s . u_g - 1) ) - E_0,   sum_g pi_g = 1,

with ``E_0`` the first term's value for an upright body under a level camera, so that body costs
0, the minimum (up to the grid's ripple, below 0.01 at the default 2.5 degree step). A whole body
pitched together (a camera looking down at someone standing) costs only the pitch prior, while
segments tilted against each other (a lean compensated by the thighs) cost their concentrations.
A tilt towards the camera is cheaper than the same tilt sideways when the pitch is allowed more
freedom than the roll. Under a level camera (both deviations 0) ``E`` is invariant to the body's
heading.

This is our own term (SMPLify and SMPLify-X have none); ``python -m smplify.priors train gravity``
rebuilds :data:`GRAVITY_FILE` from the corpus.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from smplify.errors import ConfigError, ModelFileError, check_shape

__all__ = ["GravityPrior", "SEGMENTS", "GRAVITY_SEGMENTS", "GRAVITY_FILE", "segment_matrix",
           "segment_directions", "fit_kappa", "corpus_cosines", "train_gravity"]

GRAVITY_FILE = "gravity_cmu_mb_v1.npz"

#: Segment names, in order, and per rig family the joints they run between (lower -> upper end).
#: The torso's lower end is the midpoint of the two hips.
SEGMENTS = ("torso", "left_thigh", "right_thigh", "left_shin", "right_shin")
GRAVITY_SEGMENTS = {
    "cmu_mb": {"hips": ("LeftUpLeg", "RightUpLeg"), "torso": "Neck",
               "left_thigh": ("LeftLeg", "LeftUpLeg"), "right_thigh": ("RightLeg", "RightUpLeg"),
               "left_shin": ("LeftFoot", "LeftLeg"), "right_shin": ("RightFoot", "RightLeg")},
    "smpl": {"hips": ("left_hip", "right_hip"), "torso": "neck",
             "left_thigh": ("left_knee", "left_hip"), "right_thigh": ("right_knee", "right_hip"),
             "left_shin": ("left_ankle", "left_knee"), "right_shin": ("right_ankle", "right_knee")},
}


def segment_matrix(joint_names) -> torch.Tensor:
    """``(5, J)`` matrix ``C`` such that ``C @ joints`` are the 5 segment vectors (lower end to
    upper end, :data:`SEGMENTS` order) of a rig with these joints.

    Raises:
        ConfigError: the rig is neither anny's ``cmu_mb`` nor SMPL-family.
    """
    names = list(joint_names)
    for spec in GRAVITY_SEGMENTS.values():
        need = [spec["torso"], *spec["hips"]] + [n for s in SEGMENTS[1:] for n in spec[s]]
        if not all(n in names for n in need):
            continue
        C = torch.zeros(len(SEGMENTS), len(names))
        C[0, names.index(spec["torso"])] = 1.0
        for h in spec["hips"]:
            C[0, names.index(h)] -= 0.5
        for i, s in enumerate(SEGMENTS[1:], start=1):
            lo, up = spec[s]
            C[i, names.index(up)] += 1.0
            C[i, names.index(lo)] -= 1.0
        return C
    raise ConfigError("the gravity prior knows anny's cmu_mb and SMPL-family rigs; this body's joints "
                      f"({names[:4]}...) are neither: switch it off with PriorConfig(gravity=False)")


def segment_directions(C: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """``(B, S, 3)`` unit directions of the segments ``C (S, J)`` of the joints ``(B, J, 3)``."""
    return torch.nn.functional.normalize(torch.matmul(C.to(joints.dtype), joints), dim=-1)


def fit_kappa(mean_cos: float) -> float:
    """Maximum-likelihood von Mises-Fisher concentration on the sphere for a mean cosine
    ``R`` to the mean direction: the root of ``coth(k) - 1/k = R``."""
    from scipy.optimize import brentq

    if not 0.0 < mean_cos < 1.0:
        raise ValueError(f"mean cosine {mean_cos} must lie in (0, 1)")
    return float(brentq(lambda k: 1.0 / math.tanh(k) - 1.0 / k - mean_cos, 1e-6, 1e4))


class _GravityEnergy(torch.autograd.Function):
    """:meth:`GravityPrior.forward` as one autograd node (the fit evaluates it about a hundred
    times). With ``v_s = C_s X`` the segment vectors and ``d_s = v_s / |v_s|``, the grid's
    log-terms are ``a_g = m . u_g + log pi_g - sum_s kappa_s`` with ``m = sum_s kappa_s d_s``; with
    ``w = softmax(a)``: ``dE/dd_s = -kappa_s sum_g w_g u_g``, ``dE/dv_s = (I - d_s d_s^T) dE/dd_s /
    |v_s|`` and ``dE/dX = C^T dE/dv`` (matmuls, no einsum: it costs 3x more per call at this size)."""

    @staticmethod
    def forward(ctx, joints, C, kappa, up_t, logpi_k, e0):
        # up_t: (3, G) the grid's up directions; logpi_k: log pi_g - sum_s kappa_s
        v = torch.matmul(C, joints)                                                    # (B, S, 3)
        n = v.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        d = v / n
        a = torch.addmm(logpi_k, (d * kappa[:, None]).sum(1), up_t)                    # (B, G)
        top = a.amax(-1, keepdim=True)   # log-sum-exp by hand: torch's costs 3x more at this size
        ea = (a - top).exp_()
        z = ea.sum(-1, keepdim=True)
        e = (top + z.log()).squeeze(-1).neg_().sub_(e0)
        ctx.save_for_backward(C, kappa, up_t, d, n, ea.div_(z))
        return e

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gE):
        C, kappa, up_t, d, n, w = ctx.saved_tensors
        gd = (w @ up_t.T * -gE[:, None])[:, None, :] * kappa[:, None]                    # (B, S, 3)
        gv = (gd - d * (d * gd).sum(-1, keepdim=True)) / n
        return torch.matmul(C.T, gv), None, None, None, None, None


class GravityPrior(torch.nn.Module):
    """The gravity prior of the module docstring.

    Args:
        joint_names: the body's joint names (picks the segments' joints).
        kappa: ``(5,)`` concentrations per segment (:data:`SEGMENTS` order), dimensionless.
        sharpness: multiplies ``kappa``.
        pitch_sd_deg, roll_sd_deg: standard deviations of the camera's pitch and roll (degrees;
            0 fixes that angle at 0).
        pitch_max_deg, roll_max_deg, step_deg: the grid (``-max..max`` every ``step``).

    Call it with the posed joints ``(B, J, 3)`` in camera coordinates (metres, OpenCV axes) for
    the ``(B,)`` energy.
    """

    def __init__(self, joint_names, kappa, *, sharpness: float = 1.0, pitch_sd_deg: float = 15.0,
                 roll_sd_deg: float = 5.0, pitch_max_deg: float = 45.0, roll_max_deg: float = 10.0,
                 step_deg: float = 2.5) -> None:
        super().__init__()
        kappa = torch.as_tensor(np.asarray(kappa, dtype=np.float32))
        if kappa.shape != (len(SEGMENTS),) or not bool((kappa > 0).all()):
            raise ConfigError(f"gravity kappa must be {len(SEGMENTS)} positive numbers, got {kappa.tolist()}")
        if sharpness <= 0 or pitch_sd_deg < 0 or roll_sd_deg < 0 or step_deg <= 0:
            raise ConfigError("gravity prior: sharpness and step must be > 0 and the standard deviations >= 0")
        self.register_buffer("C", segment_matrix(joint_names))
        self.register_buffer("kappa", kappa * float(sharpness))

        def axis(sd, top):
            if sd == 0:
                return torch.zeros(1, dtype=torch.float64), torch.zeros(1, dtype=torch.float64)
            a = torch.arange(-top, top + 1e-6, step_deg, dtype=torch.float64)
            return torch.deg2rad(a), -0.5 * (a / sd) ** 2

        p, lp = axis(pitch_sd_deg, pitch_max_deg)
        r, lr = axis(roll_sd_deg, roll_max_deg)
        P, R = torch.meshgrid(p, r, indexing="ij")
        up = torch.stack([torch.sin(R) * torch.cos(P), -torch.cos(R) * torch.cos(P), -torch.sin(P)], -1)
        logpi = torch.log_softmax((lp[:, None] + lr[None, :]).reshape(-1), 0)
        # every segment straight up under a level camera: the energy's zero
        level = (up.reshape(-1, 3) @ torch.tensor([0.0, -1.0, 0.0], dtype=up.dtype) - 1.0) * self.kappa.double().sum()
        self.register_buffer("up", up.reshape(-1, 3).float())                           # (G, 3)
        self.register_buffer("up_t", self.up.T.contiguous())                            # (3, G)
        self.register_buffer("logpi", logpi.float())                                    # (G,)
        self.register_buffer("logpi_k", self.logpi - self.kappa.sum())
        self.register_buffer("e0", -torch.logsumexp(level + logpi, 0).float())
        self.num_joints = len(list(joint_names))

    def forward(self, joints: torch.Tensor) -> torch.Tensor:
        """``(B, J, 3)`` camera-frame joints -> ``(B,)`` energy (0 upright under a level camera)."""
        check_shape("joints", tuple(joints.shape), (None, self.num_joints, 3))
        dt = joints.dtype
        return _GravityEnergy.apply(joints, self.C.to(dt), self.kappa.to(dt), self.up_t.to(dt),
                                    self.logpi_k.to(dt), self.e0.to(dt))

    def camera_pitch_roll(self, joints: torch.Tensor) -> torch.Tensor:
        """``(B, 2)`` the grid's most probable camera pitch and roll (degrees) for these joints: a
        diagnostic of the prior, not a camera estimate (a fit's own lean moves it; on Human3.6M's
        fits it reads -10 to 45 degrees where the cameras look down 11-13)."""
        with torch.no_grad():
            m = (segment_directions(self.C, joints) * self.kappa.to(joints.dtype)[:, None]).sum(1)
            u = self.up[(m @ self.up_t.to(m.dtype) + self.logpi.to(m.dtype)).argmax(-1)]
            return torch.rad2deg(torch.stack([torch.asin(-u[:, 2]), torch.atan2(u[:, 0], -u[:, 1])], -1))

    @classmethod
    def load(cls, joint_names, path: str | Path | None = None, **kw) -> "GravityPrior":
        """The shipped concentrations (:data:`GRAVITY_FILE`), or ``path``'s."""
        from smplify.priors.corpus import DATA_DIR

        path = Path(path) if path is not None else DATA_DIR / GRAVITY_FILE
        try:
            with np.load(path) as z:
                kappa = z["kappa"]
                names = tuple(str(s) for s in z["segments"])
        except (OSError, KeyError, ValueError) as exc:
            raise ModelFileError(f"{path}: not a gravity prior file ({exc}); rebuild it with "
                                 "`python -m smplify.priors train gravity`") from exc
        if names != SEGMENTS:
            raise ModelFileError(f"{path}: segments {names}, expected {SEGMENTS}")
        return cls(joint_names, kappa, **kw)


def corpus_cosines(body, pose: np.ndarray, global_orient: np.ndarray, chunk: int = 2000) -> np.ndarray:
    """``(N, 5)`` cosine of each segment with the world up (``+y``) for corpus frames posed on
    ``body`` at its default shape."""
    C = segment_matrix(body.joint_names)
    out = []
    with torch.no_grad():
        for a in range(0, len(pose), chunk):
            p = torch.as_tensor(pose[a:a + chunk])
            n = len(p)
            shape = body.zero_params(n)["shape"]
            j = body(p, shape, torch.as_tensor(global_orient[a:a + chunk]), torch.zeros(n, 3)).joints
            out.append(segment_directions(C, j)[..., 1].numpy())
    return np.concatenate(out)


def train_gravity(ctx) -> dict:
    """Fit the concentrations on the corpus' train split; write :data:`GRAVITY_FILE`; figures."""
    from smplify.body.registry import load_body_model
    from smplify.priors.corpus import load_corpus

    body = load_body_model("anny")
    corpus = ctx.data_file("corpus_anny_v1.npz")
    cos = corpus_cosines(body, *load_corpus("train", with_global=True, path=corpus))
    # left and right pooled: one concentration per kind of segment
    groups = {"torso": [0], "thigh": [1, 2], "shin": [3, 4]}
    kappa = np.zeros(len(SEGMENTS))
    figs = {"train_frames": int(len(cos))}
    for g, cols in groups.items():
        r = float(cos[:, cols].mean())
        kappa[cols] = fit_kappa(r)
        figs[f"kappa_{g}"] = round(float(kappa[cols[0]]), 2)
        figs[f"median_tilt_deg_{g}"] = round(float(np.degrees(np.arccos(np.median(cos[:, cols])))), 1)
    test = corpus_cosines(body, *load_corpus("test", with_global=True, path=corpus))
    # held-out mean log-density of a frame's 5 segments (vMF on the sphere, camera level), nats
    ll = np.log(kappa / (2 * np.pi * (1 - np.exp(-2 * kappa)))) + kappa * (test - 1)
    figs["test_mean_loglik"] = round(float(ll.sum(1).mean()), 3)
    figs["test_frames"] = int(len(test))
    from smplify.util.atomic import atomic_save_npz

    atomic_save_npz(ctx.out_dir / GRAVITY_FILE, {
        "kappa": kappa.astype(np.float32), "segments": np.asarray(SEGMENTS),
        "train_frames": np.asarray(len(cos)), "version": np.asarray(1)})
    return figs


TRAIN_STEPS = {"gravity": train_gravity}
