"""The fitting flags of ``smplify fit`` and the typed settings they map onto.

Photos and videos share them: :func:`add_fit_arguments` adds the flags, :func:`config_from_args`
turns them into a :class:`~smplify.fitting.config.FitConfig` (an unset flag keeps the config's
default, so the library's defaults are the CLI's), :func:`ranking_from_args` into the
:class:`~smplify.keypoints.ranking.RankingConfig` that orders and filters detected people.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

from smplify.errors import ConfigError

__all__ = ["add_fit_arguments", "add_people_arguments", "config_from_args", "ranking_from_args"]


def add_fit_arguments(parser: argparse.ArgumentParser) -> None:
    """The "fitting" and "people" argument groups."""
    g = parser.add_argument_group("fitting")
    g.add_argument("--pose-prior", choices=("auto", "gmm", "vae", "l2", "none"), default=None,
                   help="pose prior (default auto: the shipped GMM for anny's rig, L2 for SMPL-family models)")
    g.add_argument("--pose-space", choices=("axis_angle", "vae_latent"), default=None,
                   help="optimise joint rotations (default) or the VAE latent code (needs --pose-prior vae)")
    g.add_argument("--no-capsules", action="store_true", help="switch off the interpenetration penalty")
    g.add_argument("--no-bending", action="store_true", help="switch off the elbow/knee bending prior")
    g.add_argument("--no-gravity", action="store_true",
                   help="switch off the gravity prior (upright torso and legs, camera roughly level); "
                        "for people upside down or lying, or a camera looking straight down")
    g.add_argument("--no-hands", action="store_true", help="ignore hand keypoints (no SMPLify-X hand fitting)")
    fc = g.add_mutually_exclusive_group()
    fc.add_argument("--face", action="store_true",
                    help="fit face keypoints in every stage (when the body has them; default: in the hands and "
                         "face stages of --model anny-hands-face only)")
    fc.add_argument("--no-face", action="store_true", help="ignore face keypoints (also with anny-hands-face)")
    g.add_argument("--hypotheses", type=int, default=None, metavar="N",
                   help="orientation hypotheses: N yaws evenly spaced (default 4; 1 = facing the camera only)")
    g.add_argument("--retrieved", type=int, default=None, metavar="N",
                   help="also start from the N corpus poses whose projection matches the keypoints best "
                        "(default 4; 0 = off)")
    g.add_argument("--sigma", type=float, default=None, metavar="PCT",
                   help="robust reprojection scale, percent of the person's height (default 15)")
    g.add_argument("--max-iters", type=int, default=None, metavar="N",
                   help="iterations per annealing stage at most (default per stage: 30-40)")
    g.add_argument("--converge", action="store_true",
                   help="run each person's winning fit on until it converges (up to 100 more iterations of the "
                        "last stage) instead of stopping at the stage's cap: a lower 2D error, 1.0-1.1x the time")
    lc = g.add_mutually_exclusive_group()
    lc.add_argument("--fit-local-changes", action="store_true",
                    help="anny: fit the 9 skeleton lengths and widths (torso_length ... neck_length) in videos "
                         "too (images fit them by default; video windows hold them at 0)")
    lc.add_argument("--hold-local-changes", action="store_true",
                    help="anny: hold the 9 skeleton lengths and widths at 0 in images too")
    g.add_argument("--fix-shape", default=None, metavar="NAMES",
                   help="comma-separated shape parameters held at the model's default instead of fitted "
                        "(replaces the model's default list), "
                        "e.g. torso_length,thigh_length (result.json lists a model's names as shape_names; "
                        "anny: gender, age, muscle, weight, height, proportions, torso_length, waist_to_hip, "
                        "thigh_length, shin_length, upper_arm_length, forearm_length, shoulder_width, "
                        "hip_width, neck_length)")
    g.add_argument("--threads", type=int, default=None, metavar="N",
                   help="torch CPU threads of the fitting (default 1, FitConfig.threads: one thread was never "
                        "slower, and two on a busy 2-core machine were up to 3x slower; 0 = torch's own setting)")
    g.add_argument("--height", type=_heights_arg, default=None, metavar="M[,M...]",
                   help="the people's standing heights in metres, in the people's order (the subject first; "
                        "the body is sized to it, which fixes its depth)")
    g.add_argument("--floor", action="store_true",
                   help="refit everyone with their lowest points on one floor per image (people on one floor)")
    g.add_argument("--silhouette", action="store_true",
                   help="also fit people with a mask (--mask) to their silhouette, in a stage after the "
                        "keypoints' search: the fitted silhouettes match better (docs/tuning.md, \"Silhouette\")")
    g.add_argument("--clothing", action="store_true",
                   help="also fit a clothing layer to each person's mask (--mask), the body held: writes "
                        "person_<i>_clothed.<--mesh-format>, person_<i>_clothing.npz and "
                        "overlay_clothed.png / side_clothed.png "
                        "(the body result stays the undressed body; docs/tuning.md, \"Silhouette\")")
    add_people_arguments(parser)


def _heights_arg(text: str) -> list[float]:
    """``--height 1.82`` / ``1.82,1.65``: metres, each between 0.4 and 2.7."""
    try:
        hs = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give heights in metres, e.g. --height 1.82 or 1.82,1.65") from None
    if not hs or not all(0.4 <= h <= 2.7 for h in hs):
        raise argparse.ArgumentTypeError(f"{text!r}: heights are in metres, between 0.4 and 2.7 (e.g. 1.82)")
    return hs


def add_people_arguments(parser: argparse.ArgumentParser) -> None:
    """``--max-people`` (a "people" group), shared by ``smplify fit`` and ``smplify detect``."""
    p = parser.add_argument_group("people")
    p.add_argument("--max-people", type=int, default=None, metavar="N",
                   help="keep the best N detected people per image (ranked by keypoint confidence x the "
                        "fraction of the body inside the image x its size; see result.json's schema)")


def _priors(cfg, args: argparse.Namespace):
    changes = {}
    if getattr(args, "pose_prior", None):
        changes["pose_prior"] = args.pose_prior
    if getattr(args, "pose_space", None):
        changes["pose_space"] = args.pose_space
        if args.pose_space == "vae_latent" and not getattr(args, "pose_prior", None):
            changes["pose_prior"] = "vae"
    for flag, key in (("no_capsules", "capsules"), ("no_bending", "bending"), ("no_gravity", "gravity")):
        if getattr(args, flag, False):
            changes[key] = False
    return dataclasses.replace(cfg.priors, **changes)


def _shape_and_parts(args: argparse.Namespace) -> dict:
    top = {}
    if getattr(args, "fit_local_changes", False):
        top["fixed_shape"] = ()
    if getattr(args, "hold_local_changes", False):
        from smplify.body.anny_model import LOCAL_NAMES

        top["fixed_shape"] = LOCAL_NAMES
    if getattr(args, "fix_shape", None):
        top["fixed_shape"] = tuple(n.strip() for n in args.fix_shape.split(",") if n.strip())
    if getattr(args, "no_hands", False):
        top["hands"] = False
    if getattr(args, "face", False):
        top["face"] = True
    if getattr(args, "no_face", False):
        top["face"] = False
    return top


def _search(cfg, args: argparse.Namespace) -> dict:
    top = {}
    n = getattr(args, "hypotheses", None)
    if n is not None:
        if n < 1:
            raise ConfigError(f"--hypotheses {n} must be >= 1")
        top["hypotheses"] = dataclasses.replace(cfg.hypotheses, yaws_deg=tuple(360.0 * i / n for i in range(n)),
                                                keep_yaws=min(cfg.hypotheses.keep_yaws, n))
    r = getattr(args, "retrieved", None)
    if r is not None:
        if r < 0:
            raise ConfigError(f"--retrieved {r} must be >= 0")
        top["hypotheses"] = dataclasses.replace(top.get("hypotheses", cfg.hypotheses), retrieved=int(r))
    if getattr(args, "sigma", None) is not None:
        if not (math.isfinite(args.sigma) and args.sigma > 0):
            raise ConfigError(f"--sigma {args.sigma} must be a positive percentage of the person's height, e.g. 15")
        top["data"] = dataclasses.replace(cfg.data, sigma=float(args.sigma))
    if getattr(args, "max_iters", None) is not None:
        if args.max_iters < 1:
            raise ConfigError(f"--max-iters {args.max_iters} must be >= 1")
        top["stages"] = tuple(dataclasses.replace(s, max_iters=int(args.max_iters)) for s in cfg.stages)
    if getattr(args, "converge", False):
        top["optimizer"] = dataclasses.replace(cfg.optimizer, polish_iters=100)
    return top


def config_from_args(args: argparse.Namespace):
    """The :class:`FitConfig` the fitting flags describe (unset flags keep the config's defaults)."""
    from smplify.fitting.config import FitConfig

    cfg = FitConfig()
    top = {"priors": _priors(cfg, args), **_shape_and_parts(args), **_search(cfg, args)}
    threads = getattr(args, "threads", None)
    if threads is not None:
        if threads < 0:
            raise ConfigError(f"--threads {threads} must be >= 0 (0 = torch's own setting)")
        top["threads"] = int(threads)
    cfg = cfg.replace(**top)
    if getattr(args, "floor", False):
        from smplify.fitting.floor import with_floor

        cfg = with_floor(cfg, 4.0)  # docs/tuning.md, "3D cue, height, floor"
    if getattr(args, "silhouette", False):
        from smplify.fitting.silhouette_rows import with_silhouette

        cfg = with_silhouette(cfg)
    return cfg


def ranking_from_args(args: argparse.Namespace):
    """The :class:`RankingConfig` of ``--max-people``."""
    from smplify.keypoints.ranking import RankingConfig

    n = getattr(args, "max_people", None)
    if n is not None and n < 1:
        raise ConfigError(f"--max-people {n} must be >= 1")
    return RankingConfig(max_people=n)
