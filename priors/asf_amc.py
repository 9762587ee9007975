"""Reader for Acclaim ASF skeletons and AMC motions (the CMU motion-capture database format).

ASF semantics (Acclaim spec, as used by CMU): each bone has a rest ``direction`` (unit vector in
the world frame, pointing from the bone's start, at its parent's end, to its own end), a
``length``, an ``axis`` (three Euler angles in degrees with an order such as ``XYZ``, giving the
bone's local frame ``C``) and ``dof`` names (``rx ry rz`` subset). An AMC frame gives the dof
values (degrees). The bone's local motion is the Euler rotation ``M`` of its dof angles about its
local axes, in the axis order (``XYZ``: x applied first, ``M = Rz Ry Rx``), so its global rotation
relative to rest is ``G = G_parent C M C^-1``; the root's is ``C0 M0 C0^-1``.

CMU's world frame is ``+y`` up, ``+z`` forward (the toes point to ``+z`` at rest) and ``+x`` the
subject's left, i.e. already the canonical model frame of :mod:`smplify.body.base`.
Rotations are converted with roma.
"""

from __future__ import annotations

import dataclasses
import gzip
from pathlib import Path

import numpy as np
import roma
import torch

from smplify.errors import InputFileError
from smplify.priors.mocap import CMU_MB_BONES, CMU_UNIT_M, MocapClip

__all__ = ["AsfSkeleton", "AsfBone", "read_asf", "read_amc", "ASF_TO_CMU_MB"]

#: ASF bone name -> anny ``cmu_mb`` bone name.
ASF_TO_CMU_MB: dict[str, str] = {
    "root": "Hips", "lowerback": "LowerBack", "upperback": "Spine", "thorax": "Spine1",
    "lowerneck": "Neck", "upperneck": "Neck1", "head": "Head",
}
for _s, _S in (("l", "Left"), ("r", "Right")):
    ASF_TO_CMU_MB.update({
        f"{_s}hipjoint": f"{_s.upper()}HipJoint", f"{_s}femur": f"{_S}UpLeg",
        f"{_s}tibia": f"{_S}Leg", f"{_s}foot": f"{_S}Foot", f"{_s}toes": f"{_S}ToeBase",
        f"{_s}clavicle": f"{_S}Shoulder", f"{_s}humerus": f"{_S}Arm",
        f"{_s}radius": f"{_S}ForeArm", f"{_s}wrist": f"{_S}Hand", f"{_s}hand": f"{_S}FingerBase",
        f"{_s}fingers": f"{_S}HandFinger1", f"{_s}thumb": f"{_s.upper()}Thumb",
    })


@dataclasses.dataclass(frozen=True)
class AsfBone:
    """One ASF bone: ``direction`` (3,) unit, world frame; ``length`` in ASF units; ``axis``
    (3,) degrees with ``axis_order`` (e.g. ``"XYZ"``); ``dofs`` e.g. ``("rx", "rz")``."""

    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dofs: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class AsfSkeleton:
    """A parsed ASF file: ``bones`` (root first, parents before children), ``parents`` (-1 for
    the root), ``root_order`` (AMC root channel names), ``root_axis_order``, ``root_orientation``
    (degrees) and ``length_unit_m`` (metres per ASF length unit)."""

    bones: tuple[AsfBone, ...]
    parents: np.ndarray
    root_order: tuple[str, ...]
    root_axis_order: str
    root_orientation: np.ndarray
    length_unit_m: float
    source: str

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bones)


def _open_text(path: Path):
    try:
        if path.suffix == ".gz":
            return gzip.open(path, "rt", encoding="latin-1")
        return open(path, encoding="latin-1")
    except OSError as exc:
        raise InputFileError(f"{path}: cannot open ({exc}); check the path") from exc


def _euler_rotmat(order: str, angles_deg: np.ndarray) -> torch.Tensor:
    """``(..., 3)`` angles (degrees) about x, y, z -> ``(..., 3, 3)`` rotation, applied in
    ``order`` (``"XYZ"``: x first, ``R = Rz Ry Rx``), float64."""
    idx = ["xyz".index(c) for c in order.lower()]
    a = torch.as_tensor(np.ascontiguousarray(angles_deg[..., idx]), dtype=torch.float64)
    return roma.euler_to_rotmat(order.lower(), a, degrees=True)


def read_asf(path: str | Path) -> AsfSkeleton:
    """Parse an ASF skeleton file. Raises :class:`InputFileError` on a malformed file."""
    path = Path(path)
    with _open_text(path) as f:
        lines = [ln.split("#", 1)[0].strip() for ln in f]
    section, bones, cur, hier = None, [], None, []
    root_order: tuple[str, ...] = ("TX", "TY", "TZ", "RX", "RY", "RZ")
    root_axis, root_orient, unit_len = "XYZ", np.zeros(3), 1.0
    for ln in lines:
        if not ln:
            continue
        tok = ln.split()
        if tok[0].startswith(":"):
            section = tok[0][1:]
            continue
        if section == "units" and tok[0] == "length":
            unit_len = float(tok[1])
        elif section == "root":
            if tok[0] == "order":
                root_order = tuple(t.upper() for t in tok[1:])
            elif tok[0] == "axis":
                root_axis = tok[1].upper()
            elif tok[0] == "orientation":
                root_orient = np.array([float(t) for t in tok[1:4]])
        elif section == "bonedata":
            if tok[0] == "begin":
                cur = {"dofs": (), "axis": np.zeros(3), "order": "XYZ"}
            elif tok[0] == "end":
                bones.append(cur)
                cur = None
            elif cur is not None and tok[0] == "name":
                cur["name"] = tok[1]
            elif cur is not None and tok[0] == "direction":
                cur["direction"] = np.array([float(t) for t in tok[1:4]])
            elif cur is not None and tok[0] == "length":
                cur["length"] = float(tok[1])
            elif cur is not None and tok[0] == "axis":
                cur["axis"] = np.array([float(t) for t in tok[1:4]])
                cur["order"] = tok[4].upper() if len(tok) > 4 else "XYZ"
            elif cur is not None and tok[0] == "dof":
                cur["dofs"] = tuple(t.lower() for t in tok[1:])
        elif section == "hierarchy" and tok[0] not in ("begin", "end"):
            hier.append(tok)
    try:
        asf_bones = [AsfBone(b["name"], b["direction"] / max(np.linalg.norm(b["direction"]), 1e-12),
                             b["length"], b["axis"], b["order"], b["dofs"]) for b in bones]
    except KeyError as exc:
        raise InputFileError(f"{path}: a bone lacks the field {exc}; is this an ASF file?") from exc
    by_name = {b.name: b for b in asf_bones}
    parent_of: dict[str, str] = {}
    for tok in hier:
        for child in tok[1:]:
            parent_of[child] = tok[0]
    order, frontier = ["root"], ["root"]
    while frontier:
        p = frontier.pop(0)
        kids = [c for tok in hier if tok[0] == p for c in tok[1:]]
        order += kids
        frontier += kids
    missing = [n for n in order[1:] if n not in by_name]
    if missing or len(order) != len(asf_bones) + 1:
        raise InputFileError(f"{path}: hierarchy and bonedata disagree (bones {missing}); "
                             "the ASF file is corrupt")
    root = AsfBone("root", np.zeros(3), 0.0, root_orient, root_axis, ())
    all_bones = (root,) + tuple(by_name[n] for n in order[1:])
    parents = np.array([-1] + [order.index(parent_of[n]) for n in order[1:]], dtype=np.int64)
    return AsfSkeleton(all_bones, parents, root_order, root_axis, root_orient,
                       0.0254 / unit_len if unit_len > 0 else CMU_UNIT_M, str(path))


def _read_amc_values(path: Path) -> dict[str, np.ndarray]:
    """``{bone: (F, ndof) values}`` of an AMC file (one string join + parse per bone: fast)."""
    rows: dict[str, list[str]] = {}
    nframes = 0
    with _open_text(path) as f:
        for ln in f:
            ln = ln.strip()
            if not ln or ln[0] in "#:":
                continue
            if ln.isdigit():
                nframes += 1
                continue
            name, _, rest = ln.partition(" ")
            rows.setdefault(name, []).append(rest)
    if nframes == 0:
        raise InputFileError(f"{path}: no frames found; is this an AMC motion file?")
    values = {}
    for name, v in rows.items():
        if len(v) != nframes:
            raise InputFileError(f"{path}: bone {name} has {len(v)} values for {nframes} frames; "
                                 "the AMC file is truncated or corrupt")
        try:
            arr = np.array(" ".join(v).split(), dtype=np.float64)
            values[name] = arr.reshape(nframes, -1)
        except ValueError as exc:
            raise InputFileError(f"{path}: bone {name}: unreadable values ({exc})") from exc
    return values


def read_amc(path: str | Path, skeleton: AsfSkeleton, fps: float = 120.0) -> MocapClip:
    """Read an AMC motion of ``skeleton`` into a :class:`MocapClip` (cmu_mb bone names).

    Bones without a cmu_mb counterpart are dropped; their children keep their own global
    rotations. ``fps`` is the capture rate (CMU: 120).
    """
    path = Path(path)
    vals = _read_amc_values(path)
    if "root" not in vals:
        raise InputFileError(f"{path}: no root channel; is this an AMC motion file?")
    nframes = len(vals["root"])
    nb = len(skeleton.bones)
    glob = torch.zeros(nframes, nb, 3, 3, dtype=torch.float64)
    root = vals["root"]
    chan = {c: root[:, i] for i, c in enumerate(skeleton.root_order)}
    ang = np.stack([chan.get(c, np.zeros(nframes)) for c in ("RX", "RY", "RZ")], -1)
    pos = np.stack([chan.get(c, np.zeros(nframes)) for c in ("TX", "TY", "TZ")], -1)
    c0 = _euler_rotmat(skeleton.root_axis_order, skeleton.root_orientation)
    glob[:, 0] = c0 @ _euler_rotmat(skeleton.root_axis_order, ang) @ c0.T
    for i in range(1, nb):
        bone = skeleton.bones[i]
        c = _euler_rotmat(bone.axis_order, bone.axis)
        ang = np.zeros((nframes, 3))
        if bone.dofs and bone.name in vals:
            v = vals[bone.name]
            for j, dof in enumerate(d for d in bone.dofs if d in ("rx", "ry", "rz")):
                ang[:, "xyz".index(dof[1])] = v[:, j]
        local = c @ _euler_rotmat(bone.axis_order, ang) @ c.T
        glob[:, i] = glob[:, skeleton.parents[i]] @ local
    keep = [i for i, b in enumerate(skeleton.bones) if ASF_TO_CMU_MB.get(b.name) in CMU_MB_BONES]
    keep.sort(key=lambda i: CMU_MB_BONES.index(ASF_TO_CMU_MB[skeleton.bones[i].name]))
    dirs = np.stack([skeleton.bones[i].direction for i in keep])
    # zero-length or root bones: take the parent's direction (the root points up)
    dirs[0] = (0.0, 1.0, 0.0)
    name = path.name.split(".")[0]
    return MocapClip(
        name=name,
        bones=tuple(ASF_TO_CMU_MB[skeleton.bones[i].name] for i in keep),
        rest_directions=dirs,
        global_rotmat=glob[:, keep].numpy(),
        root_position=pos * skeleton.length_unit_m,
        fps=float(fps),
        source=str(path),
    )
