"""Synthetic seated poses: the corpus' upper bodies on legs drawn from seated ranges.

The shipped CMU corpus has no sitting (subjects 01-03 and six clips walk, run, jump, play and
dance). Until motion capture of sitting whose terms allow training and shipping weights is in
the corpus, these variants cover the two seated classes the fit meets most: on a chair (hips and
knees flexed near a right angle) and on the floor with the legs forward (hips flexed, knees
nearly straight). Each variant keeps one corpus frame's spine, arms, neck and head, and draws the
hips and knees from ranges of healthy adults' seated joint angles (sitting on a chair: hip
flexion 75-105 degrees, knee flexion 70-110; long sitting on the floor: hip 70-100, knee 0-30;
hip abduction -5..15 degrees, as seen in everyday sitting), in anny's ``cmu_mb`` rig (model axes,
+y up, +z the body's front: hip flexion is a negative turn about x, knee flexion a positive one).

They are not in the shipped priors: a GMM trained with them (:func:`step_seated` before ``train
gmm``) fitted Human3.6M worse over two EM seeds (docs/tuning.md, "3D cue, height, floor"), so
the step is not in ``python -m smplify.priors train``'s pipeline; ``bench_seated.py`` uses the
variants as held-out seated truths. To repeat the experiment::

    python -c "from smplify.priors import seated, train; train.register_step('seated', seated.step_seated); \
        train.main(['seated', '--out-dir', 'DIR'])"
    python -m smplify.priors train gmm --out-dir DIR --seed N
"""

from __future__ import annotations

import numpy as np

__all__ = ["SEATED_RANGES_DEG", "seated_variants", "LEG_JOINTS"]

#: kind -> (hip flexion, knee flexion) ranges in degrees
SEATED_RANGES_DEG = {"chair": ((75.0, 105.0), (70.0, 110.0)), "floor": ((70.0, 100.0), (0.0, 30.0))}
#: the bones whose rotations a variant replaces
LEG_JOINTS = ("LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg")


def seated_variants(pose: np.ndarray, joint_names, kind: str, rng: np.random.Generator,
                    n: int | None = None) -> np.ndarray:
    """``(n, J-1, 3)`` seated variants of corpus poses ``pose (N, J-1, 3)`` (``joint_names``:
    the ``J-1`` non-root bones): each a random frame's upper body and feet (every frame in order
    when ``n`` is ``None``) with the hips and knees of ``kind`` (:data:`SEATED_RANGES_DEG`), the
    two sides drawn apart."""
    (h0, h1), (k0, k1) = SEATED_RANGES_DEG[kind]
    idx = {j: list(joint_names).index(j) for j in LEG_JOINTS}
    out = (pose if n is None else pose[rng.integers(0, len(pose), n)]).astype(np.float32).copy()
    n = len(out)
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        hip = np.radians(rng.uniform(h0, h1, n))
        knee = np.radians(rng.uniform(k0, k1, n))
        abd = np.radians(rng.uniform(-5.0, 15.0, n))
        # one rotation vector: flexion about x and abduction about z (+z outwards for the left leg)
        out[:, idx[f"{side}UpLeg"]] = np.stack([-hip, np.zeros(n), sign * abd], 1)
        out[:, idx[f"{side}Leg"]] = np.stack([knee, np.zeros(n), np.zeros(n)], 1)
    return out


#: variants per kind added to the corpus' train split (the test and val splits get a tenth each)
SEATED_PER_KIND = 1000


def add_seated(corpus: dict, rng: np.random.Generator, per_kind: int = SEATED_PER_KIND) -> dict:
    """The retargeted corpus arrays ``corpus`` (``corpus_anny_v1.npz``'s) with seated clips
    appended: per kind of :data:`SEATED_RANGES_DEG`, ``seated_<kind>`` (train, ``per_kind``
    frames from train-split upper bodies) and ``seated_<kind>_val`` / ``_test`` (a tenth each,
    from those splits' upper bodies). Each variant keeps its source frame's ``global_orient``."""
    out = {k: np.asarray(v) for k, v in corpus.items()}
    names = list(out["joint_names"])
    split_of = out["clip_split"][out["clip"]]
    clip_names, clip_split = list(out["clip_names"]), list(out["clip_split"])
    rows = {k: [out[k]] for k in ("pose", "global_orient", "clip", "frame")}
    for kind in SEATED_RANGES_DEG:
        for split, n, suffix in (("train", per_kind, ""), ("val", per_kind // 10, "_val"),
                                 ("test", per_kind // 10, "_test")):
            src = np.flatnonzero(split_of == split)
            pick = src[rng.integers(0, len(src), n)]
            pose = seated_variants(out["pose"][pick], names, kind, rng)
            clip_names.append(f"seated_{kind}{suffix}")
            clip_split.append(split)
            rows["pose"].append(pose)
            rows["global_orient"].append(out["global_orient"][pick])
            rows["clip"].append(np.full(n, len(clip_names) - 1, out["clip"].dtype))
            rows["frame"].append(np.arange(n, dtype=out["frame"].dtype))
    out.update({k: np.concatenate(v) for k, v in rows.items()})
    out["clip_names"], out["clip_split"] = np.asarray(clip_names), np.asarray(clip_split)
    return out


def step_seated(ctx) -> dict:
    """``python -m smplify.priors train seated``: ``corpus_anny_v1.npz`` in ``ctx.out_dir`` with the
    seated clips (:func:`add_seated`) appended to the one ``ctx`` reads (run it before ``gmm``)."""
    from smplify.priors.corpus import _read_npz, save_npz

    src = ctx.data_file("corpus_anny_v1.npz")
    data = _read_npz(src, src, "the retargeted corpus")
    if any(str(c).startswith("seated_") for c in data["clip_names"]):
        return {"frames": int(len(data["pose"])), "note": "already has the seated clips"}
    out = add_seated(data, np.random.default_rng(ctx.seed + 12345))
    save_npz(ctx.out_dir / "corpus_anny_v1.npz", out)
    return {"frames": int(len(out["pose"])), "added": int(len(out["pose"]) - len(data["pose"]))}

