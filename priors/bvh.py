"""Reader for BVH motion files (Biovision hierarchy), as in the CMU BVH conversions.

BVH semantics: each joint has an ``OFFSET`` from its parent's head in the parent's rest frame
(rest frames are all aligned with the world frame) and rotation channels applied in the listed
order as intrinsic rotations (``Zrotation Yrotation Xrotation``: ``R = Rz Ry Rx``), degrees. A
joint's rotation turns the segment from its head to its child's head, so its global rotation
relative to rest is ``G = G_parent R``.

Two CMU namings are recognised and mapped to anny's ``cmu_mb`` bone names: the MotionBuilder-
friendly one (already ``Hips, LHipJoint, LeftUpLeg, ...``) and the older one (``LeftHip,
LeftKnee, LeftCollar, Chest, ...``). The CMU BVH world frame is ``+y`` up, ``+z`` forward,
``+x`` the subject's left: the canonical model frame. Rotations are converted with roma.
"""

from __future__ import annotations

import dataclasses
import gzip
from pathlib import Path

import numpy as np
import roma
import torch

from smplify.body.anny_model import CMU_BVH_TO_ANNY
from smplify.errors import InputFileError
from smplify.priors.mocap import CMU_MB_BONES, CMU_MB_PARENTS, CMU_UNIT_M, MocapClip

__all__ = ["BvhJoint", "BvhMotion", "read_bvh", "bvh_to_clip", "CMU_BVH_TO_CMU_MB"]

#: The older CMU BVH naming (``LeftHip``, ``LeftCollar``, ...) -> anny ``cmu_mb`` bone names
#: (defined with the anny body model, whose rig this is).
CMU_BVH_TO_CMU_MB: dict[str, str] = CMU_BVH_TO_ANNY
_MAIN_CHILD = {"Hips": "LowerBack", "Spine1": "Neck", "LeftHand": "LeftFingerBase",
               "RightHand": "RightFingerBase"}


@dataclasses.dataclass(frozen=True)
class BvhJoint:
    """A BVH joint: ``offset`` (3,) from the parent's head; ``channels`` names; ``end_offset``
    (3,) of its End Site, or ``None``."""

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    end_offset: np.ndarray | None


@dataclasses.dataclass(frozen=True)
class BvhMotion:
    """A parsed BVH file: ``joints`` (parents first), ``frames`` ``(F, C)`` channel values in
    file order, ``frame_time`` seconds."""

    joints: tuple[BvhJoint, ...]
    frames: np.ndarray
    frame_time: float
    source: str


def _tokens(path: Path) -> list[str]:
    try:
        opener = gzip.open if path.suffix == ".gz" else open
        with opener(path, "rt", encoding="latin-1") as f:
            return f.read().split()
    except OSError as exc:
        raise InputFileError(f"{path}: cannot open ({exc}); check the path") from exc


def read_bvh(path: str | Path) -> BvhMotion:
    """Parse a (optionally gzipped) BVH file. Raises :class:`InputFileError` if malformed."""
    path = Path(path)
    tok = _tokens(path)
    joints: list[dict] = []
    stack: list[int] = []
    i, pending_end = 0, False
    try:
        if tok[0] != "HIERARCHY":
            raise ValueError("no HIERARCHY header")
        i = 1
        while tok[i] != "MOTION":
            t = tok[i]
            if t in ("ROOT", "JOINT"):
                joints.append({"name": tok[i + 1], "parent": stack[-1] if stack else -1,
                               "offset": None, "channels": (), "end": None})
                i += 2
            elif t == "End":
                pending_end = True
                i += 2
            elif t == "{":
                stack.append(-2 if pending_end else len(joints) - 1)
                i += 1
            elif t == "}":
                stack.pop()
                pending_end = False
                i += 1
            elif t == "OFFSET":
                off = np.array([float(x) for x in tok[i + 1:i + 4]])
                if stack[-1] == -2:
                    joints[stack[-2]]["end"] = off
                else:
                    joints[stack[-1]]["offset"] = off
                i += 4
            elif t == "CHANNELS":
                n = int(tok[i + 1])
                joints[stack[-1]]["channels"] = tuple(tok[i + 2:i + 2 + n])
                i += 2 + n
            else:
                raise ValueError(f"unexpected token {t!r}")
        nframes = int(tok[i + 2])
        frame_time = float(tok[i + 5])
        nch = sum(len(j["channels"]) for j in joints)
        data = np.asarray(tok[i + 6:i + 6 + nframes * nch], dtype=np.float64)
        if data.size != nframes * nch:
            raise ValueError(f"{data.size} values for {nframes} frames x {nch} channels")
    except (ValueError, IndexError) as exc:
        raise InputFileError(f"{path}: malformed BVH ({exc}); is this a BVH file?") from exc
    return BvhMotion(
        tuple(BvhJoint(j["name"], j["parent"], j["offset"], j["channels"], j["end"]) for j in joints),
        data.reshape(nframes, nch), frame_time, str(path))


def _local_rotmats(motion: BvhMotion) -> tuple[torch.Tensor, np.ndarray]:
    """``(F, J, 3, 3)`` local rotations and ``(F, 3)`` root position (file units)."""
    nframes = motion.frames.shape[0]
    out = torch.zeros(nframes, len(motion.joints), 3, 3, dtype=torch.float64)
    col, root_pos = 0, np.zeros((nframes, 3))
    for j, joint in enumerate(motion.joints):
        rot_axes, rot_cols = "", []
        for k, ch in enumerate(joint.channels):
            if ch.endswith("rotation"):
                rot_axes += ch[0].upper()
                rot_cols.append(col + k)
            elif ch.endswith("position") and j == 0:
                root_pos[:, "XYZ".index(ch[0].upper())] = motion.frames[:, col + k]
        col += len(joint.channels)
        if rot_axes:
            ang = torch.as_tensor(motion.frames[:, rot_cols])
            out[:, j] = roma.euler_to_rotmat(rot_axes, ang, degrees=True)
        else:
            out[:, j] = torch.eye(3, dtype=torch.float64)
    return out, root_pos


def bvh_to_clip(motion: BvhMotion, name: str | None = None, unit_m: float = CMU_UNIT_M) -> MocapClip:
    """Turn a parsed CMU BVH into a :class:`MocapClip` with cmu_mb bone names.

    Joints with no cmu_mb counterpart are dropped (their rotation still moves their children).
    ``unit_m`` is metres per file length unit (CMU: inches / 0.45).
    """
    names = [j.name for j in motion.joints]
    older = any(n in ("LeftCollar", "LeftHip") for n in names)
    mapping = CMU_BVH_TO_CMU_MB if older else {n: n for n in CMU_MB_BONES}
    local, root_pos = _local_rotmats(motion)
    glob = torch.zeros_like(local)
    for j, joint in enumerate(motion.joints):
        glob[:, j] = local[:, j] if joint.parent < 0 else glob[:, joint.parent] @ local[:, j]
    mapped = {mapping[n]: j for j, n in enumerate(names) if mapping.get(n) in CMU_MB_BONES}
    if "Hips" not in mapped or mapped["Hips"] != 0:
        raise InputFileError(f"{motion.source}: the root joint is not 'Hips'; only CMU-style BVH "
                             "skeletons can be mapped onto cmu_mb")
    children = {j: [c for c, jt in enumerate(motion.joints) if jt.parent == j]
                for j in range(len(names))}
    inv = {j: b for b, j in mapped.items()}

    def direction(j: int, depth: int = 0) -> np.ndarray | None:
        kids = children[j]
        want = _MAIN_CHILD.get(inv.get(j, ""))
        kids = sorted(kids, key=lambda c: inv.get(c) != want)
        for c in kids:
            off = motion.joints[c].offset
            if np.linalg.norm(off) > 1e-6:
                return off / np.linalg.norm(off)
            if depth < 4:
                d = direction(c, depth + 1)
                if d is not None:
                    return d
        end = motion.joints[j].end_offset
        if end is not None and np.linalg.norm(end) > 1e-6:
            return end / np.linalg.norm(end)
        return None

    bones = [b for b in CMU_MB_BONES if b in mapped]
    dirs = []
    for b in bones:
        d = direction(mapped[b]) if b != "Hips" else np.array([0.0, 1.0, 0.0])
        if d is None:  # fall back on the parent's direction
            parent = CMU_MB_BONES[CMU_MB_PARENTS[CMU_MB_BONES.index(b)]]
            d = dirs[bones.index(parent)]
        dirs.append(d)
    idx = [mapped[b] for b in bones]
    stem = Path(motion.source).name.split(".")[0]
    return MocapClip(
        name=name or stem, bones=tuple(bones), rest_directions=np.stack(dirs),
        global_rotmat=glob[:, idx].numpy(), root_position=root_pos * unit_m,
        fps=1.0 / motion.frame_time, source=motion.source)
