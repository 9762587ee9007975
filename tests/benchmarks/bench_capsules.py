"""Capsule interpenetration benchmark on anny: penetration before/after a few capsule-only steps,
and the penalty's speed.

    python tests/benchmarks/bench_capsules.py [--n 200] [--steps 30] [--device cpu]

Poses: ``--n`` samples from the GMM pose prior (``smplify.priors.load_pose_prior("gmm")``) when
its weights exist, else random frames of the CMU corpus test split
(``smplify.priors.corpus.load_corpus("test")``), else random poses within +-60 degrees per axis
(the script says which). Default shape, ``global_orient = 0``.

Penetration metric (capsule-based point-in-part test): a mesh vertex of body part A (anny's part
segmentation, mapped to capsule A by :func:`smplify.priors.capsules.vertex_owner`; neck and
clavicle vertices are not counted as anyone's) is *inside another body part* when it lies inside
the capsule of a part B that A may not touch (a penalised pair, 190 of 253). Printed: the fraction
of all 13,718 vertices inside another part, averaged over the samples, and the fraction of
samples with at least 20 such vertices; before and after ``--steps`` Adam steps on
``capsule penalty + pull * ||theta - theta0||^2`` (nothing else).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from smplify.body.registry import load_body_model
from smplify.priors.capsules import CapsulePenalty, point_segment_distance, vertex_owner


def sample_poses(n: int, seed: int = 0) -> tuple[torch.Tensor, str]:
    g = torch.Generator().manual_seed(seed)
    try:
        from smplify.priors import load_pose_prior
        prior = load_pose_prior("gmm")
        torch.manual_seed(seed)
        return prior.sample(n).float(), "GMM pose prior samples"
    except Exception as exc:  # noqa: BLE001 - report and fall back
        why = f"GMM unavailable ({type(exc).__name__}: {str(exc)[:80]})"
    try:
        from smplify.priors.corpus import load_corpus
        pose = torch.as_tensor(load_corpus("test"))
        idx = torch.randperm(pose.shape[0], generator=g)[:n]
        return pose[idx].float(), f"CMU corpus test-split frames; {why}"
    except Exception as exc:  # noqa: BLE001
        why += f"; corpus unavailable ({type(exc).__name__})"
    return (torch.rand(n, 30, 3, generator=g) * 2 - 1) * np.radians(60), f"random poses; {why}"


def inside_fraction(pen, caps, owner, joints, verts, min_count: int = 20):
    """Per sample: fraction of vertices inside a capsule their part may not touch ``(B,)``, and
    whether at least ``min_count`` are."""
    ends = pen.endpoints(joints)                                       # (B, C, 2, 3)
    d = point_segment_distance(verts[:, :, None], ends[:, None, :, 0], ends[:, None, :, 1])
    inside = d < caps.radii[:, None, :]                                # (B, V, C)
    C = len(pen.names)
    forbid = torch.zeros(C, C, dtype=torch.bool)
    forbid[pen.pair_a, pen.pair_b] = True
    forbid = forbid | forbid.T
    allowed_owner = owner.clamp_min(0)
    bad = inside & forbid[allowed_owner][None] & (owner >= 0)[None, :, None]
    count = bad.any(-1).sum(-1)
    return count.float() / verts.shape[1], count >= min_count


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--lr", type=float, default=0.02)
    ap.add_argument("--pull", type=float, default=10.0, help="weight of ||theta - theta0||^2")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--timing-only", action="store_true", help="skip the optimisation part")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    dev = torch.device(args.device)

    body = load_body_model("anny").to(dev)
    pen = CapsulePenalty(body).to(dev)
    shape = body.shape_default[None].to(dev)
    t0 = time.perf_counter()
    caps = pen.fit(shape, cache=False)
    t_fit = time.perf_counter() - t0
    pose0, source = sample_poses(args.n)
    pose0 = pose0.to(dev)
    print(f"poses: {args.n} {source}")
    print(f"capsule fit (1 shape, rest mesh): {1e3 * t_fit:.0f} ms; radii (m): " + ", ".join(
        f"{n}={r:.3f}" for n, r in zip(pen.names, caps.radii[0].tolist()) if not n.endswith("_R")))

    p = body.zero_params(args.n, device=dev)
    with torch.no_grad():
        rest = body(p["pose"][:1], shape, p["global_orient"][:1], p["transl"][:1], vertices=True)
        owner = vertex_owner(body, rest.vertices, rest.joints, pen)[0]

    def evaluate(pose):
        fr, flag = [], []
        with torch.no_grad():
            for s in range(0, pose.shape[0], 25):
                q = pose[s:s + 25]
                out = body(q, shape.expand(q.shape[0], -1), p["global_orient"][:q.shape[0]],
                           p["transl"][:q.shape[0]], vertices=True)
                f, b = inside_fraction(pen, caps, owner, out.joints, out.vertices)
                fr.append(f)
                flag.append(b)
        return torch.cat(fr), torch.cat(flag)

    if args.timing_only:
        time_penalty(body, pen, caps, pose0, shape, p, dev, args)
        return 0
    before, bad_before = evaluate(pose0)
    with torch.no_grad():
        j0 = body(pose0, shape.expand(args.n, -1), p["global_orient"], p["transl"]).joints
        e0 = pen(j0, caps)
    print(f"penalty on the samples: zero for {int((e0 == 0).sum())}/{args.n}, median "
          f"{e0.median():.2f}, 90th percentile {e0.quantile(0.9):.2f}, max {e0.max():.1f}")
    try:  # for scale: real motion (no self-penetration but contacts)
        from smplify.priors.corpus import load_corpus
        real = torch.as_tensor(load_corpus("test"))[::10].to(dev)
        with torch.no_grad():
            pr = body.zero_params(real.shape[0], device=dev)
            er = pen(body(real, shape.expand(real.shape[0], -1), pr["global_orient"],
                          pr["transl"]).joints, caps)
        print(f"penalty on {real.shape[0]} CMU test-split frames (real motion): zero for "
              f"{int((er == 0).sum())}, median {er.median():.2f}, 90th percentile "
              f"{er.quantile(0.9):.2f}, max {er.max():.1f}")
    except Exception as exc:  # noqa: BLE001
        print(f"(no corpus for the real-motion line: {type(exc).__name__})")

    theta = pose0.clone().requires_grad_(True)
    opt = torch.optim.Adam([theta], lr=args.lr)
    sh = shape.expand(args.n, -1)
    t0 = time.perf_counter()
    for _ in range(args.steps):
        opt.zero_grad()
        joints = body(theta, sh, p["global_orient"], p["transl"]).joints
        loss = pen(joints, caps) + args.pull * (theta - pose0).square().sum((1, 2))
        loss.sum().backward()
        opt.step()
    t_opt = time.perf_counter() - t0
    after, bad_after = evaluate(theta.detach())
    moved = np.degrees((theta.detach() - pose0).norm(dim=-1).mean().item())

    print(f"vertices inside another body part: before {100 * before.mean():.3f} %  "
          f"after {100 * after.mean():.3f} %  ({args.steps} Adam steps, lr {args.lr}, "
          f"pull {args.pull}; {t_opt:.1f} s; mean joint change {moved:.2f} deg)")
    print(f"samples with >= 20 such vertices: before {int(bad_before.sum())}/{args.n}  "
          f"after {int(bad_after.sum())}/{args.n}")
    if after.mean() >= before.mean() and before.mean() > 0:
        print("WARNING: the fraction did not drop")

    time_penalty(body, pen, caps, pose0, shape, p, dev, args)
    return 0


def time_penalty(body, pen, caps, pose0, shape, p, dev, args) -> None:
    """Timing of the penalty alone (joints given), forward and forward+backward."""
    for b in (1, 64):
        q = pose0[torch.arange(b) % args.n]
        j = body(q, shape.expand(b, -1), p["global_orient"][:1].expand(b, -1),
                 p["transl"][:1].expand(b, -1)).joints
        j = j.detach().requires_grad_(True)
        for mode in ("forward", "forward+backward"):
            reps = 200
            for k in range(reps + 10):
                if k == 10:
                    if dev.type == "cuda":
                        torch.cuda.synchronize()
                    t0, c0 = time.perf_counter(), time.process_time()
                e = pen(j, caps)
                if mode != "forward":
                    e.sum().backward()
            if dev.type == "cuda":
                torch.cuda.synchronize()
            ms = 1e3 * (time.perf_counter() - t0) / reps
            cpu = 1e3 * (time.process_time() - c0) / reps
            print(f"penalty {mode:17s} batch {b:3d}: {ms:.3f} ms wall, {cpu:.3f} ms process CPU "
                  f"({args.device}, {torch.get_num_threads()} threads)")


if __name__ == "__main__":
    raise SystemExit(main())
