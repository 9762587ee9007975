"""Build the skeleton-agnostic pose corpus from the CMU motion files, and load it.

Pipeline (:func:`build_corpus`): read every ASF/AMC and BVH file; resample to 30 fps (nearest
frame: CMU captures at 120 fps, so every 4th frame); express each bone's global rotation relative
to the canonical T-pose (:data:`smplify.priors.mocap.T_POSE_DIRECTIONS`): ``G_T = G A^T`` with
``A`` the smallest rotation taking the file's rest bone direction onto the T-pose direction
(``A = I`` for :data:`~smplify.priors.mocap.REST_RELATIVE_BONES`, the clavicles, which are kept
relative to the file's own rest);
drop near-duplicate frames (every body bone within :data:`DEDUP_DEG` of the last kept frame, in
root-relative terms); split train / val / test by motion file (:data:`TEST_FILES`,
:data:`VAL_FILES`, the rest train).

The stored corpus (``priors/data/corpus_cmu_v1.npz``, float16) holds, for ``N`` frames:
``rot (N, 31, 3)`` axis-angle of ``G_T`` per cmu_mb bone (radians, model frame: ``+y`` up,
``+z`` forward, ``+x`` the body's left), ``root_position (N, 3)`` metres, ``clip (N,)`` index
into ``clip_names``, ``frame (N,)`` frame number at 30 fps, ``clip_split`` per clip.
:func:`load_corpus` returns it retargeted to a body model (see :mod:`smplify.priors.retarget`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import roma
import torch

from smplify.errors import ConfigError, InputFileError
from smplify.util.atomic import atomic_save_npz
from smplify.priors.asf_amc import read_amc, read_asf
from smplify.priors.bvh import bvh_to_clip, read_bvh
from smplify.priors.mocap import (CMU_MB_BONES, CMU_MB_PARENTS, REST_RELATIVE_BONES, T_POSE_DIRECTIONS,
                                  MocapClip)

__all__ = [
    "TARGET_FPS", "DEDUP_DEG", "TEST_FILES", "VAL_FILES", "DATA_DIR", "default_mocap_dir",
    "find_motion_files", "clip_to_tpose", "build_corpus", "save_npz", "load_raw_corpus",
    "load_corpus", "split_of",
]

TARGET_FPS = 30.0
#: a frame is a near-duplicate when every body bone is within this angle of the last kept frame
DEDUP_DEG = 3.0
#: held-out motion files (file stems): a walk, a run, a playground clip, uneven terrain, dance, BVH
TEST_FILES = ("01_03", "01_11", "02_02", "02_03", "02_08", "03_02", "charleston2", "131_03")
VAL_FILES = ("01_07", "02_06", "03_04", "131_02")
DATA_DIR = Path(__file__).resolve().parent / "data"
#: bones whose rotation decides near-duplicates (fingers and rigid hip bones excluded)
_DEDUP_BONES = tuple(b for b in CMU_MB_BONES if b not in (
    "Hips", "LHipJoint", "RHipJoint", "LThumb", "RThumb", "LeftFingerBase", "RightFingerBase",
    "LeftHandFinger1", "RightHandFinger1"))


def default_mocap_dir() -> Path:
    """``../shared/data/mocap/cmu`` beside the repository (the shared data folder)."""
    return Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "mocap" / "cmu"


def split_of(name: str) -> str:
    """``"train"``, ``"val"`` or ``"test"`` for a motion file stem."""
    return "test" if name in TEST_FILES else "val" if name in VAL_FILES else "train"


def find_motion_files(root: str | Path) -> list[tuple[Path, Path | None]]:
    """``(motion, asf or None)`` pairs under ``root``: ``*.amc[.gz]`` with the ``.asf`` of the
    same subject (``02/02.asf``) or the same stem (``misc/backflip.asf``), and ``*.bvh[.gz]``."""
    root = Path(root)
    out = []
    for amc in sorted(root.rglob("*.amc*")):
        stem = amc.name.split(".")[0]
        cands = [amc.parent / f"{stem}.asf", amc.parent / f"{stem.split('_')[0]}.asf",
                 amc.parent / f"{stem.rstrip('0123456789')}.asf"]
        asf = next((c for c in cands if c.exists()), None)
        if asf is None:
            raise InputFileError(f"{amc}: no ASF skeleton beside it (tried {[c.name for c in cands]})")
        out.append((amc, asf))
    out += [(b, None) for b in sorted(root.rglob("*.bvh*"))]
    return out


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(..., 3)`` unit vectors -> ``(..., 3, 3)`` smallest rotations with ``R a = b``."""
    a, b = np.broadcast_arrays(a, b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis, axis=-1), np.sum(a * b, -1)
    ang = np.arctan2(s, c)
    safe = np.where(s[..., None] > 1e-9, axis / np.maximum(s, 1e-12)[..., None], 0.0)
    # antiparallel: any axis perpendicular to a
    perp = np.cross(a, np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
    perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
    axis = np.where((s[..., None] <= 1e-9) & (c[..., None] < 0), perp, safe)
    return roma.rotvec_to_rotmat(torch.as_tensor(axis * ang[..., None])).numpy()


def clip_to_tpose(clip: MocapClip) -> np.ndarray:
    """``(F, 31, 3, 3)`` each cmu_mb bone's global rotation relative to the canonical T-pose.

    A bone the clip lacks moves rigidly with its parent. The root and
    :data:`~smplify.priors.mocap.REST_RELATIVE_BONES` keep the clip's rest-relative rotation.
    """
    nf = clip.num_frames
    out = np.zeros((nf, len(CMU_MB_BONES), 3, 3))
    for i, bone in enumerate(CMU_MB_BONES):
        if bone in clip.bones:
            k = clip.bones.index(bone)
            if i == 0 or bone in REST_RELATIVE_BONES:
                out[:, i] = clip.global_rotmat[:, k]
            else:
                A = _min_rotation(clip.rest_directions[k], T_POSE_DIRECTIONS[bone])
                out[:, i] = clip.global_rotmat[:, k] @ A.T
        else:
            out[:, i] = out[:, CMU_MB_PARENTS[i]]
    return out


def _resample_index(nframes: int, fps: float, target: float = TARGET_FPS) -> np.ndarray:
    t = np.arange(0.0, (nframes - 1) / fps + 1e-9, 1.0 / target)
    return np.clip(np.rint(t * fps).astype(np.int64), 0, nframes - 1)


def _dedup(rot: np.ndarray, deg: float) -> np.ndarray:
    """Indices of frames kept by the sequential near-duplicate filter on ``(F, 31, 3, 3)``."""
    idx = [CMU_MB_BONES.index(b) for b in _DEDUP_BONES]
    rel = np.einsum("fji,fbjk->fbik", rot[:, 0], rot[:, idx])  # root-relative
    keep, last = [0], rel[0]
    cos_thr = np.cos(np.deg2rad(deg))
    for f in range(1, rel.shape[0]):
        # cos of the relative angle: (trace(A^T B) - 1) / 2
        c = (np.einsum("bij,bij->b", last, rel[f]) - 1.0) / 2.0
        if np.min(c) < cos_thr:
            keep.append(f)
            last = rel[f]
    return np.asarray(keep)


def build_corpus(mocap_dir: str | Path | None = None, *, dedup_deg: float = DEDUP_DEG,
                 verbose: bool = True) -> dict[str, np.ndarray]:
    """Read, resample, T-pose-relate, de-duplicate and split every motion under ``mocap_dir``.

    Returns the arrays of ``corpus_cmu_v1.npz`` (see the module docstring), float64 rotations
    (``rot`` as axis-angle) before the float16 cast of :func:`save_npz`.
    """
    root = Path(mocap_dir) if mocap_dir is not None else default_mocap_dir()
    files = find_motion_files(root)
    if not files:
        raise InputFileError(f"{root}: no .amc or .bvh motion files; pass the CMU mocap folder")
    rots, pos, clip_ids, frames, names, raw = [], [], [], [], [], 0
    skeletons = {}
    for motion, asf in files:
        if asf is not None:
            sk = skeletons.setdefault(asf, read_asf(asf))
            clip = read_amc(motion, sk)
        else:
            clip = bvh_to_clip(read_bvh(motion))
        raw += clip.num_frames
        sel = _resample_index(clip.num_frames, clip.fps)
        sub = MocapClip(clip.name, clip.bones, clip.rest_directions, clip.global_rotmat[sel],
                        clip.root_position[sel], TARGET_FPS, clip.source)
        rot = clip_to_tpose(sub)
        keep = _dedup(rot, dedup_deg)
        rots.append(rot[keep])
        pos.append(sub.root_position[keep])
        clip_ids.append(np.full(len(keep), len(names), dtype=np.int16))
        frames.append(keep.astype(np.int32))
        names.append(clip.name)
        if verbose:
            print(f"  {clip.name:>12s} [{split_of(clip.name):5s}] {clip.num_frames:6d} frames "
                  f"@{clip.fps:.0f} -> {len(sel):5d} @30 -> {len(keep):5d} kept")
    rot = np.concatenate(rots)
    aa = roma.rotmat_to_rotvec(torch.as_tensor(rot)).numpy()
    out = {
        "rot": aa, "root_position": np.concatenate(pos), "clip": np.concatenate(clip_ids),
        "frame": np.concatenate(frames), "clip_names": np.asarray(names),
        "clip_split": np.asarray([split_of(n) for n in names]),
        "bones": np.asarray(CMU_MB_BONES), "fps": np.asarray(TARGET_FPS),
        "dedup_deg": np.asarray(dedup_deg),
    }
    if verbose:
        n = {s: int(np.isin(out["clip"], np.flatnonzero(out["clip_split"] == s)).sum())
             for s in ("train", "val", "test")}
        print(f"corpus: {raw} raw frames in {len(names)} files -> {len(aa)} frames {n}")
    return out


def save_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write ``arrays`` to ``path`` atomically, float arrays as float16 (compressed npz)."""
    cast = {k: (v.astype(np.float16) if v.dtype.kind == "f" and v.ndim > 0 else v)
            for k, v in arrays.items()}
    return atomic_save_npz(path, cast, parents=True)


def _read_npz(path: str | Path | None, default: Path, what: str) -> dict[str, np.ndarray]:
    """Every array of the corpus file ``path`` (``default`` when ``None``)."""
    path = Path(path) if path is not None else default
    if not path.exists():
        raise InputFileError(f"{path}: {what} is missing; rebuild it with "
                             "`python -m smplify.priors train corpus`")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _select(data, split: str) -> np.ndarray:
    if split == "all":
        return np.ones(len(data["clip"]), dtype=bool)
    if split not in ("train", "val", "test"):
        raise ConfigError(f"corpus split {split!r} is unknown; use 'train', 'val', 'test' or 'all'")
    return np.isin(data["clip"], np.flatnonzero(data["clip_split"] == split))


def load_raw_corpus(split: str = "all", path: str | Path | None = None) -> dict[str, np.ndarray]:
    """The skeleton-agnostic corpus rows of ``split``: ``rot (N, 31, 3)`` float32 T-pose-relative
    global axis-angle per cmu_mb bone, ``root_position``, ``clip``, ``frame`` and the clip tables."""
    data = _read_npz(path, DATA_DIR / "corpus_cmu_v1.npz", "the pose corpus")
    m = _select(data, split)
    for k in ("rot", "root_position", "clip", "frame"):
        data[k] = data[k][m].astype(np.float32) if data[k].dtype.kind == "f" else data[k][m]
    return data


def load_corpus(split: str = "test", body_model_name: str = "anny", *, with_global: bool = False,
                path: str | Path | None = None):
    """Retargeted corpus poses for a body model.

    Args:
        split: ``"train"``, ``"val"``, ``"test"`` or ``"all"`` (split by motion file).
        body_model_name: ``"anny"`` (the shipped ``corpus_anny_v1.npz``, cmu_mb rig).
        with_global: also return the root orientation.

    Returns:
        ``pose (N, 30, 3)`` float32 axis-angle per non-root cmu_mb bone (radians, each in its
        parent's frame relative to anny's rest pose, model-frame axes), or ``(pose,
        global_orient (N, 3))`` with ``with_global``; ``global_orient`` maps the model frame to
        the mocap world (``+y`` up, the subject walks about the floor plane ``y = 0``).
    """
    if body_model_name != "anny":
        raise ConfigError(f"no shipped corpus for body model {body_model_name!r}; retarget with "
                          "smplify.priors.retarget.retarget_corpus(body_model) instead")
    data = _read_npz(path, DATA_DIR / "corpus_anny_v1.npz", "the retargeted corpus")
    m = _select(data, split)
    pose = data["pose"][m].astype(np.float32)
    if with_global:
        return pose, data["global_orient"][m].astype(np.float32)
    return pose
