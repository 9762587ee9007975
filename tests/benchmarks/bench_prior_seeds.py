"""How much of the Human3.6M figure is the pose GMM's EM start: retrain the GMM with each seed and
rerun the Human3.6M benchmark on it (issue 5).

The 4 Human3.6M frames flip between depth basins with small changes to the prior, so a prior
change has to be judged over several EM seeds, not on the shipped one (seed 0) alone:

    python tests/benchmarks/bench_prior_seeds.py --seeds 0-4 [--components 16] [--jobs 2] [--set PATH=VALUE ...]

For each seed: ``python -m smplify.priors train gmm --seed N --out-dir TMP/seedN`` (the shipped
corpus' train split and its mirror; 1-2 min), then ``bench_fit_h36m.py --detector none --jitter 5
--priors-dir TMP/seedN`` (24 fits, about 1 min). Prints, per seed, the GMM's mean
log-likelihood on the corpus' validation and test splits (plus their mirror; the same constant
for every seed, so comparable across seeds) and the H36M mean and per-frame PA-MPJPE (mm); then
the mean, spread and range over the seeds. ``--set`` overrides go to every H36M run. ``--keep
DIR`` keeps the trained files (``DIR/seedN/gmm_cmu_mb_v1.npz``), and ``--keep DIR --reuse`` fits
with those instead of retraining, to compare fitter settings over the same seeds' GMMs.
``--synthetic N`` also fits N synthetic scenes made from the corpus' *validation* poses with each
seed's GMM (``bench_fit_synthetic.py --split val --noise 2 --settings default``, about 1 s a fit)
and prints their PA-MPJPE and its rank correlation with the H36M error: whether a figure that never
sees Human3.6M could choose among seeds.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
H36M = HERE.parents[1] / ".." / "shared" / "data" / "h36m"


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` / ``"0,3,7"`` / ``"0-2,9"`` -> seed list."""
    seeds: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        seeds += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return seeds


def heldout_loglik(gmm_file: Path) -> dict[str, float]:
    """Mean log-likelihood (nats per pose) of the GMM in ``gmm_file`` on the shipped corpus'
    validation and test splits, each with its left/right mirror."""
    import torch

    from smplify.priors.corpus import load_corpus
    from smplify.priors.gmm import GMMPosePrior
    from smplify.priors.mocap import CMU_MB_BONES
    from smplify.priors.pose_prior import mirror_pose

    gmm = GMMPosePrior.load(gmm_file, CMU_MB_BONES[1:]).double()
    out = {}
    for split in ("val", "test"):
        pose = load_corpus(split)
        pose = torch.as_tensor(np.concatenate([pose, mirror_pose(pose, CMU_MB_BONES[1:])]), dtype=torch.float64)
        out[split] = float(gmm.log_likelihood(pose).mean())
    return out


def run_seed(seed: int, root: Path, overrides: list[str], components: int = 16,
             reuse: bool = False, synthetic: int = 0, train_args: tuple[str, ...] = ()) -> dict:
    """Train seed ``seed``'s GMM (``components`` Gaussians, ``train_args`` passed on to the
    training) into ``root/seed<N>`` (``reuse``: keep one already there) and run the H36M
    benchmark on it (and ``synthetic`` validation-pose fits)."""
    out = root / f"seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    log = out / "log.txt"
    gmm = out / "gmm_cmu_mb_v1.npz"
    with open(log, "w") as f:
        if reuse and gmm.exists():
            with np.load(gmm) as z:
                if len(z["weights"]) != components:
                    raise RuntimeError(f"seed {seed}: {gmm} has {len(z['weights'])} components, "
                                       f"not {components}; drop --reuse or pass its --components")
        else:
            train = [sys.executable, "-m", "smplify.priors", "train", "gmm", "--seed", str(seed),
                     "--out-dir", str(out), "--threads", "1", "--gmm-components", str(components),
                     *train_args]
            if subprocess.run(train, stdout=f, stderr=subprocess.STDOUT).returncode:
                raise RuntimeError(f"seed {seed}: training failed, see {log}")
        bench = [sys.executable, str(HERE / "bench_fit_h36m.py"), "--detector", "none", "--jitter", "5",
                 "--priors-dir", str(out), "--json", str(out / "h36m.json")]
        for o in overrides:
            bench += ["--set", o]
        if subprocess.run(bench, stdout=f, stderr=subprocess.STDOUT).returncode:
            raise RuntimeError(f"seed {seed}: the H36M benchmark failed, see {log}")
        if synthetic:
            # the synthetic benchmark takes the overrides as one "set:" setting
            setting = "set:" + "+".join(overrides) if overrides else "default"
            syn = [sys.executable, str(HERE / "bench_fit_synthetic.py"), "--n", str(synthetic), "--noise", "2",
                   "--settings", setting, "--split", "val", "--priors-dir", str(out),
                   "--json", str(out / "synthetic_val.json")]
            if subprocess.run(syn, stdout=f, stderr=subprocess.STDOUT).returncode:
                raise RuntimeError(f"seed {seed}: the synthetic benchmark failed, see {log}")
    report = json.loads((out / "h36m.json").read_text())
    row = {"seed": seed, "mean": report["gt2d_mean_mm"], "per_frame": report["gt2d_per_frame_mm"],
           "frames": [name.split("/")[0] for name in report["frames"]], **heldout_loglik(gmm)}
    if synthetic:
        row["synthetic_pa"] = json.loads((out / "synthetic_val.json").read_text())["settings"][0]["pa"]
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0-4", help="EM seeds, e.g. 0-4 or 0,3,7 (0 is the shipped GMM)")
    ap.add_argument("--components", type=int, default=16, metavar="K", help="GMM components (16 ships)")
    ap.add_argument("--jobs", type=int, default=2, help="seeds run at once (one CPU thread each)")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="FitConfig override for every H36M run (repeatable)")
    ap.add_argument("--train-arg", action="append", default=[], metavar="ARG",
                    help="passed on to the GMM training, e.g. --train-arg=--gmm-untwisted=LeftArm,RightArm")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR", help="keep the trained GMMs here")
    ap.add_argument("--synthetic", type=int, default=0, metavar="N",
                    help="also fit N synthetic scenes of validation-split poses with each seed's GMM")
    ap.add_argument("--reuse", action="store_true", help="with --keep: fit with the GMMs already in DIR "
                    "instead of retraining them (to compare --set values over the same GMMs)")
    args = ap.parse_args(argv)
    if not (H36M / "test_h36m_body3d.npz").exists():
        print(f"skipped: {H36M} not found")
        return 0
    if args.reuse and args.keep is None:
        ap.error("--reuse needs --keep DIR")
    seeds = parse_seeds(args.seeds)
    with tempfile.TemporaryDirectory(prefix="smplify-seeds-") as tmp:
        root = args.keep or Path(tmp)
        print(f"GMM ({args.components} components) EM seeds {seeds}: train, then H36M --jitter 5 "
              f"(24 fits) on each; {args.jobs} at a time", flush=True)
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(lambda s: run_seed(s, root, args.set, args.components, args.reuse,
                                                      args.synthetic, args.train_arg), seeds))
    syn = "  synth. val" if args.synthetic else ""
    print(f"{'seed':>4}  {'val LL':>7}  {'test LL':>7}{syn}  {'H36M mm':>7}  per frame ({', '.join(rows[0]['frames'])})")
    for r in rows:
        cell = f"  {r['synthetic_pa']:10.1f}" if args.synthetic else ""
        print(f"{r['seed']:>4}  {r['val']:7.2f}  {r['test']:7.2f}{cell}  {r['mean']:7.1f}  "
              + ", ".join(f"{e:.1f}" for e in r["per_frame"]))
    m = np.array([r["mean"] for r in rows])
    pf = np.array([r["per_frame"] for r in rows])
    print(f"over {len(rows)} seeds: H36M mean {m.mean():.1f} mm (sd {m.std(ddof=1) if len(m) > 1 else 0:.1f}, "
          f"{m.min():.1f}-{m.max():.1f}); per frame " + ", ".join(f"{e:.1f}" for e in pf.mean(0)))
    if len(rows) > 2:
        from scipy.stats import spearmanr

        rank = spearmanr([r["val"] for r in rows], m).statistic
        print(f"rank correlation of the validation log-likelihood with the H36M error: {rank:+.2f} "
              "(negative: a likelier GMM fits H36M better)")
        if args.synthetic:
            rank = spearmanr([r["synthetic_pa"] for r in rows], m).statistic
            print(f"rank correlation of the synthetic validation fits' PA-MPJPE with the H36M error: "
                  f"{rank:+.2f} (positive: the seeds that fit validation poses better fit H36M better)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
