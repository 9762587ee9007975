"""SMPL, SMPL+H and SMPL-X body models from the user's own official model files.

Getting the files
-----------------
The SMPL-family models cannot be shipped with smplify or downloaded by it: each is licensed by
its authors (Max Planck Society / Meshcapade) to people who register and accept the licence.
Register and download them yourself, under their licence terms:

- SMPL: https://smpl.is.tue.mpg.de (``SMPL_NEUTRAL.pkl``, ``SMPL_MALE.pkl``, ``SMPL_FEMALE.pkl``,
  or ``basicmodel_*_lbs_10_207_0_v1.1.0.pkl``; the SMPLify site's neutral model works too);
- SMPL+H: https://mano.is.tue.mpg.de (``SMPLH_*.pkl``) or the AMASS-style ``.npz`` files;
- SMPL-X: https://smpl-x.is.tue.mpg.de (``SMPLX_NEUTRAL.npz`` / ``.pkl``).

Then select one on the command line as ``--model KIND:PATH``, for example
``--model smpl:/path/SMPL_NEUTRAL.pkl``, ``--model smplh:/path/SMPLH_male.pkl`` or
``--model smplx:/path/SMPLX_NEUTRAL.npz``; from Python, ``load_smpl_family(path, kind)``.
The ``.pkl`` files are read without chumpy by a restricted unpickler
(:mod:`smplify.body.smpl_pickle`) that refuses to run code; ``.npz`` files load with
``allow_pickle=False``.

Conventions
-----------
SMPL's native frame is already smplify's model frame: ``+y`` up, the body faces ``+z``, ``+x``
is the body's own left (the official ``left_hip`` joint has ``x > 0``); the loader checks this on
the rest joints. The one change: everything is shifted by ``native_offset`` (the rest pelvis of
the zero shape, about 0.2-0.4 m below SMPL's origin) so that the pelvis sits at the origin as
:mod:`smplify.body.base` requires. An official SMPL ``transl`` is ``transl - native_offset``.
``global_orient`` rotates about the rest pelvis of the current shape, as in SMPL itself.
Shape is the first ``num_betas`` betas (SMPL-X: the identity part, expression kept neutral);
pose is axis-angle for joints ``1..J-1`` relative to the template (SMPL-X/SMPL+H: flat hands,
no hand mean pose added).

Keypoints
---------
Layouts: ``coco17``, ``coco17_feet``, ``body25``, ``openpose_coco18``, ``h36m17``; SMPL+H and
SMPL-X add ``body25_hands``, ``wholebody133`` (its 68 face points invalid) and ``hand21_*``.
Limb points are joint centres (COCO ``left_hip`` = the ``left_hip`` joint, ...); OpenPose
``neck``/``mid_hip`` are midpoints of the shoulder / hip joints; the face, feet and fingertips
are the well-known landmark vertices of the official topologies (:mod:`smplify.body.smpl_topology`),
used only when ``V`` is the official count and each lies on the expected part and side of the
loaded mesh (else invalid, with a warning); H36M's torso and head points are the nearest SMPL
joints and the highest head vertex (a few cm of bias: not H36M's own regressor). Points the
model cannot place are zeros with ``keypoint_valid`` False. Hand points need finger joints
(SMPL+H / SMPL-X). Part segmentation: each vertex's heaviest joint, mapped to anny's part names.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from smplify.body.base import BodyModel, BodyOutput
from smplify.body.lbs import (axis_angle_to_rotmat, forward_kinematics, kinematic_levels,
                              pose_blend, pose_features, shape_blend, skin_points)
from smplify.body.smpl_file import read_smpl_arrays
from smplify.body.smpl_topology import (KEYPOINT_JOINTS, KEYPOINT_MIDPOINTS, LANDMARK_VERTICES,
                                        OFFICIAL_VERTEX_COUNT, PART_NAMES, joint_names_for,
                                        joint_part, landmark_part, official_parents)
from smplify.errors import ConfigError, LayoutError, check_shape
from smplify.keypoints.layouts import get_layout

__all__ = ["SmplFamilyBody", "load_smpl_family", "SHAPE_LIMIT"]

SHAPE_LIMIT = 5.0
"""Betas are in units of the training population's standard deviation; beyond +-5 the PCA
space gives implausible bodies, so that is the documented valid range."""

_BODY_LAYOUTS = ("coco17", "coco17_feet", "body25", "openpose_coco18", "h36m17")
_HAND_LAYOUTS = ("body25_hands", "wholebody133", "hand21_left", "hand21_right")


class SmplFamilyBody(BodyModel):
    """SMPL / SMPL+H / SMPL-X as a :class:`~smplify.body.base.BodyModel` (float32 buffers).

    Build it with :func:`load_smpl_family`; the constructor takes arrays already checked there.

    Args:
        kind: ``"smpl"``, ``"smplh"`` or ``"smplx"``.
        v_template: ``(V, 3)`` rest template, metres, SMPL native frame.
        shapedirs: ``(V, 3, S)`` shape blend shapes (official layout).
        posedirs: ``(V, 3, 9 (J - 1))`` pose blend shapes (official layout).
        j_regressor: ``(J, V)`` dense joint regressor.
        weights: ``(V, J)`` skinning weights.
        parents: ``(J,)`` kinematic tree, ``parents[0] == -1``.
        faces: ``(F, 3)`` triangles.
        keypoint_vertices: landmark name -> vertex index, overriding the official tables (for
            meshes with another topology); ``None`` uses the table of ``kind`` when ``V`` is the
            official vertex count.
        source: the file the model came from (for messages).

    Attributes (beyond :class:`BodyModel`'s):
        native_offset: ``(3,)`` the zero-shape rest pelvis in SMPL's native frame, metres.
        j_regressor: ``(J, V)``; ``v_template``, ``weights``: as given; ``shapedirs``:
            ``(S, V, 3)`` and ``posedirs``: ``(P, V, 3)``, basis first.
    """

    def __init__(self, *, kind: str, v_template: np.ndarray, shapedirs: np.ndarray,
                 posedirs: np.ndarray, j_regressor: np.ndarray, weights: np.ndarray,
                 parents: np.ndarray, faces: np.ndarray,
                 keypoint_vertices: dict[str, int] | None = None, source: str = "") -> None:
        super().__init__()
        self.name = kind
        self.source = source
        self.joint_names = joint_names_for(kind)
        self.parents = np.asarray(parents, dtype=np.int64)
        self._plan = kinematic_levels(self.parents)
        self._plans: dict[torch.device, Any] = {}  # the plan's indices as tensors, per device
        num_shape = shapedirs.shape[2]
        self.shape_names = tuple(f"beta{i}" for i in range(num_shape))
        self.layouts = _BODY_LAYOUTS + (_HAND_LAYOUTS if kind != "smpl" else ())
        self.part_names = PART_NAMES

        f64 = np.float64
        vt = np.asarray(v_template, f64)
        sd, pd = (_basis_first(np.asarray(a, f64)) for a in (shapedirs, posedirs))
        jr = np.asarray(j_regressor, f64)
        w = np.asarray(weights, f64)
        j_template = jr @ vt
        j_shapedirs = np.einsum("jv,vcs->sjc", jr, np.asarray(shapedirs, f64))
        dominant = w.argmax(axis=1)
        parts = np.array([PART_NAMES.index(joint_part(n)) for n in self.joint_names])

        def buf(name: str, value: Any, dtype=torch.float32, persistent: bool = True) -> None:
            value = value if torch.is_tensor(value) else np.asarray(value)
            self.register_buffer(name, torch.as_tensor(value, dtype=dtype), persistent)

        buf("v_template", vt)
        buf("shapedirs", sd)
        buf("posedirs", pd)
        buf("j_regressor", jr)
        buf("weights", w)
        buf("j_template", j_template)
        buf("j_shapedirs", j_shapedirs)
        buf("native_offset", j_template[0])
        buf("shape_low", np.full(num_shape, -SHAPE_LIMIT))
        buf("shape_high", np.full(num_shape, SHAPE_LIMIT))
        buf("shape_default", np.zeros(num_shape))
        buf("faces", np.asarray(faces), torch.int64)
        buf("vertex_part", parts[dominant], torch.int64)

        self.keypoint_vertices = self._landmarks(kind, vt, dominant, keypoint_vertices)
        self._layout_keys: dict[str, str] = {}
        for i, name in enumerate(self.layouts):
            ids, combo, valid = self._compile_layout(name)
            self._layout_keys[name] = f"_kp{i}"
            # the landmark vertices' rows of the model arrays, gathered once (the fast path)
            ids_t = torch.as_tensor(ids, dtype=torch.long)
            buf(f"_kp{i}_vt", vt[ids], persistent=False)
            buf(f"_kp{i}_sd", sd[:, ids_t], persistent=False)
            buf(f"_kp{i}_pd", pd[:, ids_t], persistent=False)
            buf(f"_kp{i}_w", w[ids], persistent=False)
            buf(f"_kp{i}_combo", combo, torch.float32, False)
            buf(f"_kp{i}_valid", valid, torch.bool, False)

    # ------------------------------------------------------------------ keypoints
    def _landmarks(self, kind: str, vt: np.ndarray, dominant: np.ndarray,
                   override: dict[str, int] | None) -> dict[str, int]:
        num_v = vt.shape[0]
        if override is not None:
            table = dict(override)
        elif num_v == OFFICIAL_VERTEX_COUNT[kind]:
            table = dict(LANDMARK_VERTICES[kind])
        else:
            table = {}
        head = np.nonzero(dominant == self.joint_names.index("head"))[0]
        if "head_top" not in table and head.size:
            table["head_top"] = int(head[np.argmax(vt[head, 1])])  # highest head vertex at rest
        wanted = {n for lay in self.layouts for n in get_layout(lay).joints} | {"head_top"}
        table = {k: int(v) for k, v in table.items() if 0 <= int(v) < num_v and k in wanted}
        # Check each landmark on the loaded mesh: on the right part, on the right side.
        part_of_joint = [joint_part(n) for n in self.joint_names]
        bad = []
        for name, v in table.items():
            want = landmark_part(name)
            side_ok = not ((name.startswith("left_") and vt[v, 0] <= 0)
                           or (name.startswith("right_") and vt[v, 0] >= 0))
            if (want is not None and part_of_joint[dominant[v]] != want) or not side_ok:
                bad.append(f"{name} (vertex {v}: {part_of_joint[dominant[v]]}, x={vt[v, 0]:+.3f} m)")
        if bad:
            warnings.warn(f"{self.source or 'model'}: landmark vertices not where expected, marked "
                          f"invalid: {', '.join(bad)}", stacklevel=3)
            table = {k: v for k, v in table.items() if not any(b.startswith(k + " ") for b in bad)}
        return table

    def _compile_layout(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(vertex ids (U,), combo (K, J + U), valid (K,))``: keypoints = combo @ [joints; verts]."""
        joints = get_layout(name).joints
        jidx = {n: i for i, n in enumerate(self.joint_names)}
        used = sorted({self.keypoint_vertices[k] for k in joints if k in self.keypoint_vertices
                       and KEYPOINT_JOINTS.get(k) not in jidx})
        vpos = {v: self.num_joints + i for i, v in enumerate(used)}
        combo = np.zeros((len(joints), self.num_joints + len(used)))
        for k, kp in enumerate(joints):
            if KEYPOINT_JOINTS.get(kp) in jidx:
                combo[k, jidx[KEYPOINT_JOINTS[kp]]] = 1.0
            elif kp in self.keypoint_vertices:
                combo[k, vpos[self.keypoint_vertices[kp]]] = 1.0
            elif kp in KEYPOINT_MIDPOINTS:
                a, b = KEYPOINT_MIDPOINTS[kp]
                combo[k, jidx[a]] += 0.5
                combo[k, jidx[b]] += 0.5
        return np.asarray(used, np.int64), combo, combo.any(axis=1)

    def keypoint_valid(self, layout: str) -> torch.Tensor:
        """``(K,)`` bool: which keypoints of ``layout`` this model really regresses."""
        return getattr(self, self._layout_key(layout) + "_valid")

    def _layout_key(self, layout: str) -> str:
        name = get_layout(layout).name
        if name not in self._layout_keys:
            raise LayoutError(f"the {self.name} model cannot regress layout {layout!r}; "
                              f"choose one of: {', '.join(self.layouts)}")
        return self._layout_keys[name]

    # ------------------------------------------------------------------ forward
    def forward(self, pose: torch.Tensor, shape: torch.Tensor, global_orient: torch.Tensor,
                transl: torch.Tensor, *, layout: str | None = None,
                vertices: bool = False, rest_offsets: torch.Tensor | None = None) -> BodyOutput:
        """Pose the bodies (see :meth:`BodyModel.forward` for the argument shapes).

        Joints are always computed (regressed from the shaped template in closed form, then
        forward kinematics). With a ``layout``, only the few landmark vertices it needs are
        shaped, pose-corrected and skinned; the full ``(B, V, 3)`` mesh only when ``vertices``.
        ``rest_offsets`` ``(B or 1, V, 3)`` (metres, SMPL+D detail) displace the shaped,
        pose-corrected rest mesh before skinning; they move ``vertices`` only.
        """
        check_shape("pose", tuple(pose.shape), (None, self.num_pose_joints, 3))
        b = pose.shape[0]
        check_shape("shape", tuple(shape.shape), (b, self.num_shape))
        check_shape("global_orient", tuple(global_orient.shape), (b, 3))
        check_shape("transl", tuple(transl.shape), (b, 3))
        rot = axis_angle_to_rotmat(torch.cat([global_orient[:, None], pose], dim=1))
        j_rest = self.j_template + (shape @ self.j_shapedirs.flatten(1)).view(b, -1, 3)
        dev = j_rest.device
        if dev not in self._plans:
            self._plans[dev] = self._plan.to(dev)
        joints, skin_rot, skin_transl = forward_kinematics(rot, j_rest, self._plans[dev])
        shift = (transl - self.native_offset)[:, None]
        feats = pose_features(rot) if (vertices or layout is not None) else None

        keypoints = valid = None
        if layout is not None:
            key = self._layout_key(layout)
            combo = getattr(self, key + "_combo")
            valid = getattr(self, key + "_valid").clone()  # callers may edit theirs
            points = joints
            sub = tuple(getattr(self, key + s) for s in ("_vt", "_sd", "_pd", "_w"))
            if sub[0].shape[0]:
                points = torch.cat([joints, self._skin(sub, shape, feats, skin_rot, skin_transl)], dim=1)
            keypoints = combo @ points + shift * valid[:, None].to(points.dtype)
            layout = get_layout(layout).name

        verts = None
        if vertices:
            verts = self._skin(None, shape, feats, skin_rot, skin_transl, rest_offsets) + shift
        return BodyOutput(joints=joints + shift, keypoints=keypoints, vertices=verts,
                          layout=layout, keypoint_valid=valid)

    def _skin(self, subset: tuple[torch.Tensor, ...] | None, shape: torch.Tensor, feats: torch.Tensor,
              skin_rot: torch.Tensor, skin_transl: torch.Tensor,
              rest_offsets: torch.Tensor | None = None) -> torch.Tensor:
        """Shape, pose-correct and skin all vertices (``subset=None``) or a gathered subset
        ``(v_template, shapedirs, posedirs, weights)`` of ``N`` vertices: ``(B, N, 3)``."""
        if subset is None:
            vt, sd, pd, w = self.v_template, self.shapedirs, self.posedirs, self.weights
        else:
            vt, sd, pd, w = subset
        rest = shape_blend(vt, sd, shape) + pose_blend(pd, feats)
        if rest_offsets is not None:
            rest = rest + rest_offsets
        return skin_points(rest, w, skin_rot, skin_transl)


def _basis_first(dirs: np.ndarray) -> torch.Tensor:
    """Official ``(V, 3, K)`` blend shapes as a contiguous float32 ``(K, V, 3)`` tensor (torch's
    transpose copy is several times faster than NumPy's on the 60 MB SMPL-X posedirs)."""
    v, _, k = dirs.shape
    flat = torch.from_numpy(np.ascontiguousarray(dirs)).to(torch.float32).reshape(v * 3, k)
    return flat.t().contiguous().view(k, v, 3)


_KIND_ALIASES = {"smpl": "smpl", "smplh": "smplh", "smpl+h": "smplh", "smpl_h": "smplh",
                 "smpl-h": "smplh", "smplx": "smplx", "smpl-x": "smplx", "smpl_x": "smplx"}


def load_smpl_family(path: str | Path, kind: str, *, num_betas: int = 10,
                     keypoint_vertices: dict[str, int] | None = None) -> SmplFamilyBody:
    """Load an official SMPL (``kind="smpl"``), SMPL+H (``"smplh"``) or SMPL-X (``"smplx"``) file.

    Args:
        path: the user's ``.pkl`` or ``.npz`` model file.
        kind: which model the file must hold (``"smpl+h"``/``"smpl-x"`` spellings accepted).
        num_betas: how many shape coefficients to use (at most what the file has).
        keypoint_vertices: landmark vertex overrides, see :class:`SmplFamilyBody`.

    Raises:
        ModelFileError: missing, unreadable, corrupt or unsafe file, missing or malformed keys,
            or a file of another kind (the message says which ``--model`` to use instead).
        ConfigError: an unknown ``kind`` or a bad ``num_betas``.
    """
    canon = _KIND_ALIASES.get(str(kind).lower())
    if canon is None:
        raise ConfigError(f"unknown body model kind {kind!r} for {path}; use smpl, smplh or smplx")
    if num_betas < 1:
        raise ConfigError(f"num_betas must be at least 1, got {num_betas}")
    arrays = read_smpl_arrays(path, canon)
    total = arrays["shapedirs"].shape[2]
    if canon == "smplx":  # identity betas first, expression after (v1.1: 300 + 100, v1.0: 10 + 10)
        total = 300 if total >= 300 else min(total, 10)
    if num_betas > total:
        raise ConfigError(f"{path} has {total} shape coefficients; num_betas={num_betas} is too many")
    if not np.array_equal(arrays["parents"], official_parents(canon)):
        warnings.warn(f"{path}: kinematic tree differs from the official {canon} tree; "
                      "joint names may not match their joints", stacklevel=2)
    return SmplFamilyBody(kind=canon, v_template=arrays["v_template"],
                          shapedirs=arrays["shapedirs"][:, :, :num_betas],
                          posedirs=arrays["posedirs"], j_regressor=arrays["J_regressor"],
                          weights=arrays["weights"], parents=arrays["parents"], faces=arrays["f"],
                          keypoint_vertices=keypoint_vertices, source=str(path))
