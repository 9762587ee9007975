"""A tiny synthetic SMPL-like body model for the prior tests (no model files needed).

24 SMPL joint names in a T-pose (model frame: +y up, +z front, +x the body's left), forward
kinematics with ``G_j = G_parent @ F_j rotmat(pose_j) F_j^T``: ``F_j = I`` is SMPL's convention
(pose axes are model axes at rest); random ``F_j`` emulate a rig whose pose parameters live in
bone-aligned frames. The "mesh" is a ring tube of known radius around each bone, rigidly skinned
to it, one body part per joint (SMPL's usual segmentation names).
"""

from __future__ import annotations

import numpy as np
import roma
import torch

from smplify.body.base import BodyModel, BodyOutput

NAMES = ("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
         "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
         "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow",
         "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand")
PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
                    20, 21])
PARTS = ("hips", "leftUpLeg", "rightUpLeg", "spine", "leftLeg", "rightLeg", "spine1", "leftFoot",
         "rightFoot", "spine2", "leftToeBase", "rightToeBase", "neck", "leftShoulder",
         "rightShoulder", "head", "leftArm", "rightArm", "leftForeArm", "rightForeArm",
         "leftHand", "rightHand", "leftHandIndex1", "rightHandIndex1")
_LEFT = {
    "left_hip": (0.07, -0.09, 0.0), "left_knee": (0.10, -0.47, 0.0),
    "left_ankle": (0.09, -0.87, -0.04), "left_foot": (0.12, -0.93, 0.08),
    "left_collar": (0.08, 0.42, 0.0), "left_shoulder": (0.18, 0.45, -0.01),
    "left_elbow": (0.44, 0.43, -0.03), "left_wrist": (0.70, 0.43, -0.03),
    "left_hand": (0.78, 0.42, -0.04),
}
_MID = {"pelvis": (0, 0, 0), "spine1": (0, 0.11, -0.01), "spine2": (0, 0.245, 0.0),
        "spine3": (0, 0.30, 0.02), "neck": (0, 0.51, -0.01), "head": (0, 0.6, 0.05)}
#: Tube radius of each joint's bone, metres (the capsule fit must recover these).
RADIUS = {"pelvis": 0.12, "spine1": 0.12, "spine2": 0.12, "spine3": 0.11, "neck": 0.05,
          "head": 0.09, "hip": 0.07, "knee": 0.05, "ankle": 0.03, "foot": 0.03, "collar": 0.04,
          "shoulder": 0.045, "elbow": 0.035, "wrist": 0.03, "hand": 0.02}


def rest_joints() -> np.ndarray:
    pos = {**_MID, **_LEFT}
    pos.update({k.replace("left_", "right_"): (-x, y, z) for k, (x, y, z) in _LEFT.items()})
    return np.array([pos[n] for n in NAMES], dtype=np.float64)


def _main_child(j: int) -> int | None:
    kids = [int(c) for c in np.nonzero(PARENTS == j)[0]]
    if not kids:
        return None

    def size(c):
        return 1 + sum(size(int(g)) for g in np.nonzero(PARENTS == c)[0])

    return max(kids, key=size)


class ChainBody(BodyModel):
    """Synthetic SMPL-like :class:`BodyModel`.

    Args:
        frames: ``"model"`` (pose axes = model axes at rest) or ``"random"`` (bone frames).
        bounded_shape: True: 2 shape values in ``[0, 1]`` (default 0.5); False: 2 SMPL-like betas.
    """

    name = "chain"

    def __init__(self, frames: str = "model", bounded_shape: bool = False, seed: int = 0):
        super().__init__()
        self.joint_names = NAMES
        self.parents = PARENTS
        self.shape_names = ("girth", "size")
        lo, hi, d = (0.0, 1.0, 0.5) if bounded_shape else (-np.inf, np.inf, 0.0)
        self.register_buffer("shape_low", torch.full((2,), lo))
        self.register_buffer("shape_high", torch.full((2,), hi))
        self.register_buffer("shape_default", torch.full((2,), d))
        self.layouts = ()
        self.part_names = PARTS
        self.register_buffer("rest", torch.tensor(rest_joints(), dtype=torch.float32))
        g = torch.Generator().manual_seed(seed)
        F = roma.rotvec_to_rotmat(torch.randn(24, 3, generator=g)) if frames == "random" \
            else torch.eye(3).expand(24, 3, 3)
        self.register_buffer("F", F.contiguous())
        verts, part, rad = [], [], []
        x = rest_joints()
        for j, n in enumerate(NAMES):
            c = _main_child(j)
            tip = x[j] + 0.1 * _unit(x[j] - x[PARENTS[j]])  # leaves: 10 cm past their joint
            a, b = (x[j], x[c]) if c is not None else (x[j], tip)
            r = RADIUS.get(n, RADIUS.get(n.split("_")[-1]))
            axis = _unit(b - a)
            e1 = _unit(np.cross(axis, [0.3, 0.5, 0.8]))
            e2 = np.cross(axis, e1)
            for t in np.linspace(0.1, 0.9, 6):
                for ang in np.linspace(0, 2 * np.pi, 16, endpoint=False):
                    verts.append(a + t * (b - a) + r * (np.cos(ang) * e1 + np.sin(ang) * e2)
                                 - x[j])
                    part.append(j)
                    rad.append(r)
        self.register_buffer("v_offset", torch.tensor(np.array(verts), dtype=torch.float32))
        self.register_buffer("vertex_part", torch.tensor(part))
        self.register_buffer("v_radius", torch.tensor(rad, dtype=torch.float32))
        child = [(_main_child(j) if _main_child(j) is not None else j) for j in range(24)]
        self.register_buffer("v_child", torch.tensor(child)[self.vertex_part])
        self.faces = torch.zeros(0, 3, dtype=torch.long)

    def forward(self, pose, shape, global_orient, transl, *, layout=None, vertices=False):
        dt = pose.dtype
        size = 1.0 + 0.1 * (shape[:, 1] - self.shape_default[1])            # (B,)
        girth = 1.0 + 0.5 * (shape[:, 0] - self.shape_default[0])
        rest = self.rest.to(dt)[None] * size[:, None, None]
        F = self.F.to(dt)
        R = F[1:] @ roma.rotvec_to_rotmat(pose) @ F[1:].transpose(-1, -2)   # (B, 23, 3, 3)
        G = [roma.rotvec_to_rotmat(global_orient)]
        X = [rest[:, 0]]
        for j in range(1, 24):
            p = int(PARENTS[j])
            G.append(G[p] @ R[:, j - 1])
            X.append(X[p] + (G[p] @ (rest[:, j] - rest[:, p])[..., None])[..., 0])
        G, X = torch.stack(G, 1), torch.stack(X, 1)
        joints = X + transl[:, None]  # G_root rotates about the rest root joint
        verts = None
        if vertices:
            # offsets = along the bone + radial; girth scales the radial part
            local = self.v_offset.to(dt)[None] * size[:, None, None]
            jp = self.vertex_part
            ax = rest[:, self.v_child] - rest[:, jp]
            ax_len2 = (ax * ax).sum(-1, keepdim=True)
            t = (local * ax).sum(-1, keepdim=True) / ax_len2.clamp_min(1e-12)
            along = torch.where(ax_len2 > 0, t, torch.zeros_like(t)) * ax
            local = along + (local - along) * girth[:, None, None]
            verts = X[:, jp] + (G[:, jp] @ local[..., None])[..., 0] + transl[:, None]
        return BodyOutput(joints=joints, vertices=verts)


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def smpl_family_body(kind: str, folder):
    """An SMPL-family adapter on a synthetic model file (``tests/body/smpl_synth.py``) in ``folder``.

    ``kind`` is ``"smpl"`` (300 vertices) or ``"smplx"`` (1200).
    """
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "body"))
    import smpl_synth as synth
    from smplify.body.smpl_model import load_smpl_family

    nv = 300 if kind == "smpl" else 1200
    path = Path(folder) / "m.npz"
    synth.write_npz(path, synth.make_model(kind, nv, seed=1))
    return load_smpl_family(path, kind)
