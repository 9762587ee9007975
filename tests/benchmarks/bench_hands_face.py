"""Hands and face on synthetic anny: finger angles, face units, body accuracy and cost.

    python tests/benchmarks/bench_hands_face.py [--people 32] [--noise 1.5] [--seeds 3]

People of random shape, body pose, finger poses (within :mod:`priors.hand_prior`'s ranges, DIP
near 2/3 PIP) and face units (a random half of the units a 2D face shows, each in 0 .. 0.8)
are posed with the ``anny-hands-face`` model and their ``wholebody133`` keypoints projected
(f = 1200 px, ``--dist`` 2.2 m away: the face about 80 px wide, a hand about 60 px long) with Gaussian
pixel noise. Two fits, both ``smplify.fitting.optimizer.lbfgs_batched`` on their own (not the
full fitter, which does not stage hands and face yet):

- **direct**: the body held at the truth, the 32 hand bones and 52 face units fitted to the hand
  and face points, with each prior term on or off: the finger joint angle error (median over
  the 30 finger joints, degrees) and the face-unit Pearson r (per unit over the people);
- **joint**: body pose and orientation from a perturbed start, with (a) ``anny`` and the 23 body
  points, (b) ``anny-hands-face`` and all 133 points (fingers and face free), (c) ``staged``:
  (b)'s model, the 23 body points first and then all 133 from there: body PA-MPJPE
  over the 31 ``cmu_mb`` joints (mm) and the time per evaluation (energy and gradient of the
  whole batch), as the ratio (b) / (a) in this run (the fits stop after different numbers of
  evaluations, so whole-fit times would not compare the models).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import torch

from smplify.body import load_body_model
from smplify.fitting.optimizer import lbfgs_batched
from smplify.priors.face_prior import FacePrior
from smplify.priors.hand_prior import HandPrior

VISIBLE_UNITS = ("jawOpen", "eyeBlinkLeft", "eyeBlinkRight", "eyeWideLeft", "eyeWideRight",
                 "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
                 "mouthSmileLeft", "mouthSmileRight", "mouthFunnel", "mouthPucker", "mouthStretchLeft",
                 "mouthStretchRight", "mouthFrownLeft", "mouthFrownRight", "mouthRollLower", "mouthShrugUpper")
F_PX, C_PX = 1200.0, 500.0
DIST = 2.2


def _project(X: torch.Tensor) -> torch.Tensor:
    return F_PX * X[..., :2] / X[..., 2:3] + C_PX


def random_fingers(prior: HandPrior, n: int, g: torch.Generator) -> torch.Tensor:
    """``(n, N, 3)`` poses of the prior's bones: flexion uniform from 0 (or the lower limit) to 0.8
    of the upper limit, the other axes within 0.4 of their ranges, DIP = 2/3 PIP + 5 degrees sd."""
    u = lambda *s: torch.rand(*s, generator=g)  # noqa: E731
    lo, hi = prior.lo, prior.hi
    flex = lo[:, 0].clamp_min(0) + (0.8 * hi[:, 0] - lo[:, 0].clamp_min(0)) * u(n, len(lo))
    side = (lo[:, 1:] + (hi[:, 1:] - lo[:, 1:]) * u(n, len(lo), 2)) * 0.4
    local = torch.cat([flex[..., None], side], -1)
    jitter = math.radians(5) * torch.randn(n, len(prior.dip), generator=g)
    local[:, prior.dip, 0] = 2 / 3 * local[:, prior.pip, 0] + jitter
    return (prior.frames_t.transpose(-1, -2) @ local.unsqueeze(-1)).squeeze(-1)


def random_face_units(m, n: int, g: torch.Generator) -> torch.Tensor:
    """``(n, 52)``: a random half of :data:`VISIBLE_UNITS` at uniform 0 .. 0.8, the rest neutral."""
    u = lambda *s: torch.rand(*s, generator=g)  # noqa: E731
    fu = torch.zeros(n, len(m.face_unit_names))
    vis = [m.face_unit_names.index(v) for v in VISIBLE_UNITS]
    fu[:, vis] = 0.8 * u(n, len(vis)) * (u(n, len(vis)) < 0.5)
    return fu


def synth(m, prior: HandPrior, n: int, noise: float, seed: int) -> dict:
    """Random people and their noisy ``wholebody133`` pixels (see the module doc)."""
    g = torch.Generator().manual_seed(seed)
    u = lambda *s: torch.rand(*s, generator=g)  # noqa: E731
    shape = m.shape_default.expand(n, -1).clone()
    shape[:, :6] = 0.3 + 0.4 * u(n, 6)
    pose = torch.zeros(n, m.num_pose_joints, 3)
    pose[:, :30] = 0.12 * torch.randn(n, 30, 3, generator=g)
    pose[:, prior.rows] = random_fingers(prior, n, g)
    fu = random_face_units(m, n, g)
    orient = torch.tensor([math.pi, 0.0, 0.0]).expand(n, 3).clone()
    transl = torch.tensor([0.0, 0.3, DIST]).expand(n, 3).clone()
    with torch.no_grad():
        out = m(pose, shape, orient, transl, layout="wholebody133", face_units=fu)
    px = _project(out.keypoints) + noise * torch.randn(n, 133, 2, generator=g)
    return {"pose": pose, "shape": shape, "orient": orient, "transl": transl, "face_units": fu, "px": px,
            "joints": out.joints[:, :31]}


def _reproj(kp: torch.Tensor, px: torch.Tensor, w: torch.Tensor, sigma: float) -> torch.Tensor:
    d2 = ((_project(kp) - px) ** 2).sum(-1) / sigma ** 2
    return torch.where(w > 0, w * d2, 0.0).sum(-1)   # unregressed points are zeros: 0/0 there


def direct_fit(m, prior, fprior, d, *, w_limits=1.0, w_coupling=1.0, w_face=1.0, iters=60, sigma=2.0):
    """Hand bones and face units from the hand and face points, the body held at the truth."""
    n = d["pose"].shape[0]
    rows = torch.tensor([m.joint_index(b) - 1 for side in ("left", "right") for b in m.hand_joint_names[side]])
    w = torch.zeros(133)
    w[23:] = 1.0
    E = len(m.face_unit_names)
    base = d["pose"].clone()
    base[:, rows] = 0.0

    def fn(x, idx):
        x = x.detach().requires_grad_(True)
        pose = base[idx].clone()
        pose[:, rows] = x[:, :-E].view(len(idx), -1, 3)
        fu = x[:, -E:]
        out = m(pose, d["shape"][idx], d["orient"][idx], d["transl"][idx], layout="wholebody133", face_units=fu)
        f = _reproj(out.keypoints, d["px"][idx], w, sigma) + 100.0 * prior(pose, w_limits, w_coupling) \
            + 10.0 * w_face * fprior(fu)
        g, = torch.autograd.grad(f.sum(), x)
        return f.detach(), g

    x0 = torch.zeros(n, len(rows) * 3 + E)
    x, _, _ = lbfgs_batched(fn, x0, max_iters=iters)
    pose = base.clone()
    pose[:, rows] = x[:, :-E].view(n, -1, 3)
    return pose, x[:, -E:]


def finger_error_deg(prior, pose, truth) -> float:
    import roma

    a = roma.rotvec_to_rotmat(pose[:, prior.rows])
    b = roma.rotvec_to_rotmat(truth[:, prior.rows])
    keep = [i for i, n in enumerate(prior.joint_names) if "FingerBase" not in n]
    ang = roma.rotmat_geodesic_distance(a[:, keep], b[:, keep])
    return float(torch.rad2deg(ang).median())


def face_r(m, fu, truth) -> dict[str, float]:
    out = {}
    for name in VISIBLE_UNITS:
        i = m.face_unit_names.index(name)
        out[name] = float(np.corrcoef(fu[:, i].numpy(), truth[:, i].numpy())[0, 1])
    return out


def joint_fit(m, d, layout_w, iters, start, x0=None, full=False):
    """Body pose + orientation + translation (and, on the hands-face model, fingers and face)
    from ``start`` (or the packed ``x0``); returns the ``cmu_mb`` joints, seconds per
    evaluation, and the packed result (``full``)."""
    n = d["pose"].shape[0]
    hf = hasattr(m, "face_unit_names")
    J1 = m.num_pose_joints
    E = len(m.face_unit_names) if hf else 0
    w = layout_w

    def unpack(x, idx):
        k = len(idx)
        pose = x[:, :J1 * 3].view(k, J1, 3)
        orient, transl = x[:, J1 * 3:J1 * 3 + 3], x[:, J1 * 3 + 3:J1 * 3 + 6]
        fu = x[:, J1 * 3 + 6:] if hf else None
        return pose, orient, transl, fu

    calls = [0]

    def fn(x, idx):
        calls[0] += 1
        x = x.detach().requires_grad_(True)
        pose, orient, transl, fu = unpack(x, idx)
        kw = {"face_units": fu} if hf else {}
        out = m(pose, d["shape"][idx], orient, transl, layout="wholebody133", **kw)
        f = _reproj(out.keypoints, d["px"][idx], w, 2.0) + 20.0 * (pose[:, :30] ** 2).sum((1, 2))
        if hf:
            f = f + 100.0 * HP(pose) + 10.0 * FP(fu)
        g, = torch.autograd.grad(f.sum(), x)
        return f.detach(), g

    if x0 is None:
        x0 = torch.cat([start[:, :J1].reshape(n, -1), d["orient"] + 0.05,
                        d["transl"] + torch.tensor([0.02, 0.02, 0.1]), torch.zeros(n, E)], 1)
    t = time.perf_counter()
    x, _, _ = lbfgs_batched(fn, x0, max_iters=iters)
    dt = time.perf_counter() - t
    pose, orient, transl, fu = unpack(x, torch.arange(n))
    with torch.no_grad():
        kw = {"face_units": fu} if hf else {}
        joints = m(pose, d["shape"], orient, transl, **kw).joints[:, :31]
    return (joints, dt / calls[0], x) if full else (joints, dt / calls[0])


def pa_mpjpe_mm(pred: torch.Tensor, gt: torch.Tensor) -> float:
    import roma

    out = []
    for p, q in zip(pred.double(), gt.double()):
        R, t, s = roma.rigid_points_registration(p[None], q[None], compute_scaling=True)
        out.append(((s * (p @ R[0].T) + t - q).norm(dim=-1)).mean())
    return float(torch.stack(out).mean() * 1000)


def main() -> None:
    global HP, FP
    ap = argparse.ArgumentParser()
    ap.add_argument("--people", type=int, default=32)
    ap.add_argument("--noise", type=float, default=1.5)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--iters", type=int, default=60)
    ap.add_argument("--dist", type=float, default=2.2, help="camera distance, m (2.2: face ~80 px)")
    a = ap.parse_args()
    global DIST
    DIST = a.dist
    torch.set_num_threads(1)
    m = load_body_model("anny-hands-face")
    body = load_body_model("anny")
    HP, FP = HandPrior(m), FacePrior(m.face_unit_names, shown=None)  # all 52 units free, as measured
    variants = {"all priors": {}, "no limits": {"w_limits": 0.0}, "no coupling": {"w_coupling": 0.0},
                "no face prior": {"w_face": 0.0}, "no priors": {"w_limits": 0.0, "w_coupling": 0.0, "w_face": 0.0}}
    res = {k: ([], []) for k in variants}
    pa = {"body-only": [], "body+hands+face": [], "staged": []}
    times = {"body-only": 0.0, "body+hands+face": 0.0, "staged": 0.0}
    for seed in range(a.seeds):
        d = synth(m, HP, a.people, a.noise, seed)
        for k, kw in variants.items():
            pose, fu = direct_fit(m, HP, FP, d, iters=a.iters, **kw)
            res[k][0].append(finger_error_deg(HP, pose, d["pose"]))
            res[k][1].append(face_r(m, fu, d["face_units"]))
        g = torch.Generator().manual_seed(100 + seed)
        start = d["pose"].clone()
        start[:, :30] += 0.15 * torch.randn(a.people, 30, 3, generator=g)
        start[:, 30:] = 0.0
        w_body = torch.zeros(133)
        w_body[:23] = 1.0
        w_all = torch.ones(133)
        jb, tb = joint_fit(body, d, w_body, a.iters, start[:, :30])
        jh, th = joint_fit(m, d, w_all, a.iters, start)
        _, ts1, xs = joint_fit(m, d, w_body, a.iters, start, full=True)    # body points first,
        js, ts2 = joint_fit(m, d, w_all, a.iters, start, x0=xs)           # then all of them
        pa["staged"].append(pa_mpjpe_mm(js, d["joints"]))
        times["staged"] += (ts1 + ts2) / 2
        pa["body-only"].append(pa_mpjpe_mm(jb, d["joints"]))
        pa["body+hands+face"].append(pa_mpjpe_mm(jh, d["joints"]))
        times["body-only"] += tb
        times["body+hands+face"] += th
    print(f"{a.people} people x {a.seeds} seeds, noise {a.noise} px, {a.iters} L-BFGS iterations, "
          f"{a.dist} m (face ~{0.15 * F_PX / a.dist:.0f} px wide)")
    for k, (fe, fr) in res.items():
        rs = {u: np.mean([r[u] for r in fr]) for u in VISIBLE_UNITS}
        print(f"direct fit, {k:14s}: finger angle error median {np.mean(fe):5.1f} deg "
              f"(seeds {', '.join(f'{x:.1f}' for x in fe)}); face-unit r mean {np.mean(list(rs.values())):.3f}, "
              f"min {min(rs.values()):.3f} ({min(rs, key=rs.get)})")
    rs = {u: np.mean([r[u] for r in res["all priors"][1]]) for u in VISIBLE_UNITS}
    print("face-unit r, all priors: " + ", ".join(f"{u} {v:.2f}" for u, v in rs.items()))
    for k, v in pa.items():
        print(f"joint fit, {k:16s}: body PA-MPJPE {np.mean(v):5.1f} mm (seeds {', '.join(f'{x:.1f}' for x in v)}), "
              f"{1000 * times[k] / a.seeds:.1f} ms per evaluation of the batch")
    print(f"joint fit cost per evaluation, body+hands+face / body-only: "
          f"x{times['body+hands+face'] / times['body-only']:.2f}")


if __name__ == "__main__":
    main()
