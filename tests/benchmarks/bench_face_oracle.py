"""What the points allow: face units and fingers fitted by plain least squares on a known body.

    python tests/benchmarks/bench_face_oracle.py [--n 24] [--dist 2,3] [--noise 1.5]
        [--units all|shown] [--range 1e4] [--fitted] [--fingers] [--hinge W]

The scenes of ``bench_fit_hands_face.py`` (same seed). Not the fitter: the face units (``E``
of them, ``--units``) are fitted to the face points alone by ``torch.optim.LBFGS`` (300
iterations, strong Wolfe), the energy the squared pixel error plus ``--range`` x the squared
excess outside ``[0, 1]``, on

- the true body (pose, shape, orientation, translation): the bound the noise leaves;
- with ``--fitted``, the fitter's body (``fit_people``, default settings) with the head held
  and with the head and neck (``smplify.fitting.blocks.HEAD_BONES``) fitted too: what the body's
  search costs the face.

``--fingers``: the finger bones instead, to the hand points, on the true body, the hand
prior's limits and coupling weighted 100 and its hinge term ``--hinge``.

Prints the mean face-unit Pearson r over ``bench_hands_face.VISIBLE_UNITS`` (and per unit), or
the median finger joint angle error in degrees.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_fit_hands_face import make_scenes  # noqa: E402
from bench_hands_face import VISIBLE_UNITS, face_r, finger_error_deg  # noqa: E402


def _lbfgs(params, energy, iters: int = 300) -> None:
    opt = torch.optim.LBFGS(params, max_iter=100, history_size=50, line_search_fn="strong_wolfe",
                            tolerance_grad=1e-12, tolerance_change=1e-14)

    def closure():
        opt.zero_grad()
        e = energy()
        e.backward()
        return e

    for _ in range(iters // 100):
        opt.step(closure)


def fit_units(hf, sc, body, xy, K, mask, args, free_rows=()) -> torch.Tensor:
    """``(n, 52)`` face units (``mask`` the fitted ones) of ``body`` = (pose, shape, orient,
    transl), the pose rows ``free_rows`` fitted with them."""
    from smplify.camera import project_points

    pose0, shape, go, tr = body
    fu = torch.zeros(args.n, len(hf.face_unit_names), requires_grad=True)
    dr = torch.zeros(args.n, len(free_rows), 3, requires_grad=True)
    face = sc["face"]

    def energy():
        pose = pose0.clone()
        if free_rows:
            pose[:, list(free_rows)] = pose0[:, list(free_rows)] + dr
        u = fu * mask
        px = project_points(hf(pose, shape, go, tr, layout=sc["layout"], face_units=u).keypoints, K)
        wall = (torch.relu(-u) ** 2 + torch.relu(u - 1) ** 2).sum()
        return (((px - xy)[:, face] ** 2).sum() + args.range * wall) / args.n

    _lbfgs([fu, dr], energy)
    return (fu * mask).detach()


def fit_fingers(hf, prior, sc, xy, K, args) -> float:
    from smplify.camera import project_points

    hand = sc["hand"]
    x = torch.zeros(args.n, len(prior.rows), 3, requires_grad=True)

    def energy():
        pose = sc["pose"].clone()
        pose[:, prior.rows] = x
        px = project_points(hf(pose, sc["shape"], sc["orient"], sc["transl"], layout=sc["layout"]).keypoints, K)
        return (((px - xy)[:, hand] ** 2).sum() + 100.0 * prior(pose, 1.0, 1.0, args.hinge).sum()) / args.n

    _lbfgs([x], energy)
    pose = sc["pose"].clone()
    pose[:, prior.rows] = x.detach()
    return finger_error_deg(prior, pose, sc["pose"])


def _fitted_bodies(hf, sc, xy, args):
    from smplify.fitting.config import FitConfig
    from smplify.fitting.fitter import fit_people
    from smplify.keypoints import Keypoints2D

    keys = ("pose", "shape", "global_orient", "transl")
    got = {k: [] for k in keys}
    for i in range(args.n):
        kp = Keypoints2D(sc["layout"], xy[i].numpy(), sc["valid"].astype(np.float32))
        p = fit_people(hf, [kp], sc["cams"][i], FitConfig()).people[0]
        for k in keys:
            got[k].append(torch.as_tensor(getattr(p, k)))
    return tuple(torch.stack(got[k]).float() for k in keys)


def _report(label: str, rs: dict) -> None:
    print(f"{label}: face-unit r, mean of {len(rs)}: {np.mean(list(rs.values())):.3f}; "
          + ", ".join(f"{u} {v:.2f}" for u, v in rs.items()), flush=True)


def run(args) -> None:
    from smplify.body import load_body_model
    from smplify.fitting.blocks import head_rows
    from smplify.fitting.init import part_classes
    from smplify.keypoints import get_layout
    from smplify.priors.hand_prior import HandPrior

    torch.set_num_threads(1)
    hf = load_body_model("anny-hands-face")
    prior = HandPrior(hf)
    sc = make_scenes(hf, prior, args.n, args.seed, args.dist, args.layout)
    cls = torch.as_tensor(part_classes(get_layout(args.layout).joints))
    sc["face"] = (cls == 2) & torch.as_tensor(sc["valid"])
    sc["hand"] = (cls == 1) & torch.as_tensor(sc["valid"])
    K = torch.stack([c.K_tensor() for c in sc["cams"]])
    noise = torch.randn(*sc["xy"].shape, generator=torch.Generator().manual_seed(args.seed + 1))
    xy = torch.as_tensor(sc["xy"]) + args.noise * noise
    print(f"{args.n} scenes, {args.dist[0]}-{args.dist[1]} m, noise {args.noise} px")
    if args.fingers:
        print(f"fingers on the true body, hinge {args.hinge:g}: median error {fit_fingers(hf, prior, sc, xy, K, args):.1f} deg")
        return
    mask = torch.ones(len(hf.face_unit_names))
    if args.units == "shown":
        mask = torch.tensor([float(n in VISIBLE_UNITS) for n in hf.face_unit_names])
    truth = (sc["pose"], sc["shape"], sc["orient"], sc["transl"])
    _report(f"true body, {args.units} units", face_r(hf, fit_units(hf, sc, truth, xy, K, mask, args), sc["face_units"]))
    if args.fitted:
        body = _fitted_bodies(hf, sc, xy, args)
        _report("fitted body, head held", face_r(hf, fit_units(hf, sc, body, xy, K, mask, args), sc["face_units"]))
        _report("fitted body, head and neck free",
                face_r(hf, fit_units(hf, sc, body, xy, K, mask, args, head_rows(hf)), sc["face_units"]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=24)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", type=float, default=1.5)
    ap.add_argument("--dist", type=lambda s: tuple(float(v) for v in s.split(",")), default=(2.0, 3.0))
    ap.add_argument("--layout", default="blazepose33_hands_face468")
    ap.add_argument("--units", choices=("all", "shown"), default="all")
    ap.add_argument("--range", type=float, default=1e4, help="weight of the [0, 1] wall (0: none)")
    ap.add_argument("--fitted", action="store_true")
    ap.add_argument("--fingers", action="store_true")
    ap.add_argument("--hinge", type=float, default=1.0)
    run(ap.parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
