"""anny with fingers and a face (``"anny-hands-face"``): the ``cmu_mb`` body, three-phalanx
fingers, jaw, eyes and 52 face units, as a :class:`BodyModel`.

The rig is :mod:`smplify.body.anny_hands_face_cache`'s: ``cmu_mb``'s 31 bones first, in the same
order and with the same names (so the pose priors trained for ``cmu_mb`` apply to
``pose[:, :30]`` unchanged), then 29 bones (:data:`~smplify.body.anny_hands_face_cache.NEW_BONES`):
13 finger bones per hand, ``jaw``, ``eye.L``, ``eye.R``. All conventions are
:class:`~smplify.body.anny_model.AnnyBody`'s (model frame, pose in the parent's frame with model
axes, the same 15 shape parameters).

``forward`` takes, besides ``AnnyBody``'s arguments, ``face_units (B, 52)``: the weights of anny's
ARKit-style face blend shapes (:attr:`face_unit_names`, 0 = neutral, 1 = the full expression; a
face unit moves the rest mesh, the skinning then carries it with the head and jaw). ``None``
keeps the face neutral at no cost. A body pose ``(B, 30, 3)`` is accepted too: the fingers, jaw
and eyes then stay at rest.

Keypoints (:mod:`smplify.body.anny_hands_face_points`): the body points are ``AnnyBody``'s (the
same vertex regressors); the 21 points per hand are the finger joint centres (bone heads) and
the fingertips (distal bone tails), so the fingers bend at their own joints; the 68
COCO-WholeBody face points (``face0`` .. ``face67``) and mediapipe's 468 face-mesh points
(``mediapipe_face468``) are fixed points of the face surface from the shipped correspondence
table (:mod:`smplify.body.anny_face_table`), moved by the face units.

Body-only fits use the 31-bone ``AnnyBody``: this model costs more per evaluation (60 bones,
more keypoints) and is meant for keypoints with hands or face (:func:`hands_face_for`).
"""

from __future__ import annotations

import torch

from smplify.body import anny_keypoints as ak
from smplify.body.anny_model import AnnyBody
from smplify.body.base import BodyOutput
from smplify.body.tree_kinematics import tree_kinematics
from smplify.errors import ShapeError, check_shape

__all__ = ["AnnyHandsFace", "BODY_POSE_JOINTS"]

#: Pose rows of the ``cmu_mb`` body (``pose[:, :30]``), the part the body priors see.
BODY_POSE_JOINTS = 30


class AnnyHandsFace(AnnyBody):
    """anny's ``cmu_mb`` body + fingers, jaw, eyes and face units (60 bones, 13,718 vertices).

    Build it with :func:`smplify.body.load_body_model` (``"anny-hands-face"``). ``base`` and
    ``extra`` are the loaded ``cmu_mb`` cache and hands-face file (loaded, or built, when not given).
    """

    name = "anny-hands-face"

    def __init__(self, base: dict | None = None, extra: dict | None = None, *, verbose: bool = True) -> None:
        from smplify.body.anny_cache import ensure_cache
        from smplify.body.anny_hands_face_cache import ensure_hf_cache

        base = ensure_cache(verbose=verbose) if base is None else base
        extra = ensure_hf_cache(base, verbose=verbose) if extra is None else extra
        merged = dict(base)
        for k in ("bone_names", "parents", "heads", "heads_bs", "tails", "tails_bs", "rolls", "skin_weights"):
            merged[k] = extra[k]
        super().__init__(merged, verbose=verbose)
        from smplify.body import anny_hands_face_points as hp

        self.face_unit_names = tuple(extra["face_unit_names"])
        E, V = len(self.face_unit_names), self.template.shape[0]
        self.register_buffer("face_units_bs", extra["face_units"].reshape(E, V * 3), persistent=False)
        self._vrows = hp.vertex_rows(base, self.joint_names)
        self._specs = hp.layout_specs(self._vrows)
        self.layouts = tuple(self._specs)
        self.hand_joint_names = hp.hand_joint_names(self.joint_names)

    # ------------------------------------------------------------------ forward
    def forward(self, pose: torch.Tensor, shape: torch.Tensor, global_orient: torch.Tensor,
                transl: torch.Tensor, *, layout: str | None = None, vertices: bool = False,
                face_units: torch.Tensor | None = None) -> BodyOutput:
        """Pose the bodies (see :meth:`AnnyBody.forward`).

        Args:
            pose: ``(B, 59, 3)`` axis-angle per non-root bone (or ``(B, 30, 3)``, the body only).
            shape, global_orient, transl, layout, vertices: as :meth:`AnnyBody.forward`.
            face_units: ``(B, 52)`` face-unit weights (or ``(1, 52)`` shared), ``None`` neutral.
        Returns:
            :class:`BodyOutput`, ``joints (B, 60, 3)``.
        """
        B = pose.shape[0]
        if pose.dim() == 3 and pose.shape[1] == BODY_POSE_JOINTS:
            pose = torch.cat([pose, pose.new_zeros(B, self.num_pose_joints - BODY_POSE_JOINTS, 3)], 1)
        check_shape("pose", tuple(pose.shape), (None, self.num_pose_joints, 3))
        check_shape("global_orient", tuple(global_orient.shape), (B, 3))
        check_shape("transl", tuple(transl.shape), (B, 3))
        shape = self._check_shape_arg(shape)
        if shape.shape[0] not in (1, B):
            raise ShapeError(f"shape has batch {shape.shape[0]}, expected {B} (or 1) like pose")
        if face_units is not None:
            check_shape("face_units", tuple(face_units.shape), (None, len(self.face_unit_names)))
            if face_units.shape[0] not in (1, B):
                raise ShapeError(f"face_units has batch {face_units.shape[0]}, expected {B} (or 1)")
            face_units = face_units.expand(B, -1)
        c = self.shape_to_coeffs(shape)
        if c.shape[0] != B:
            c = c.expand(B, -1)
        J3 = self.offsets0.numel()
        kp = valid = name = None
        if layout is not None:
            name, table = self._table(layout)
            lin = torch.addmm(table["lin0"], c, table["lin_bs"])
        else:
            lin = torch.addmm(self.offsets0.view(1, -1), c, self.offsets_bs)
        off = lin[:, :J3].view(B, -1, 3) + self._root_row * transl.unsqueeze(1)
        rv = torch.cat([global_orient.unsqueeze(1), pose], 1)
        G, joints = tree_kinematics(rv, off, self._tree)
        if layout is not None:
            r = lin[:, J3:]
            if face_units is not None and table["face_touch"]:
                r = r + face_units @ table["rf"]
            kp = ak.posed_keypoints(G, joints, r.view(B, -1, 3), table)
            valid = table["valid"]
        verts = None
        if vertices:
            heads = self._rest_heads(c)
            verts = self.skin(G, joints - (G @ heads.unsqueeze(-1)).squeeze(-1), c, face_units)
        return BodyOutput(joints=joints, keypoints=kp, vertices=verts, layout=name, keypoint_valid=valid)

    def skin(self, G: torch.Tensor, t: torch.Tensor, coeffs: torch.Tensor,
             face_units: torch.Tensor | None = None) -> torch.Tensor:
        """:meth:`AnnyBody.skin` with the face units ``(B, 52)`` added to the rest mesh."""
        B = G.shape[0]
        rest = self.template + (coeffs @ self.blendshapes).view(B, -1, 3)
        if face_units is not None:
            rest = rest + (face_units @ self.face_units_bs).view(B, -1, 3)
        T = torch.cat([G, t.unsqueeze(-1)], -1).reshape(B, -1, 12)
        blend = torch.einsum("vj,bjk->bvk", self.skin_weights, T).view(B, -1, 3, 4)
        return (blend[..., :3] * rest.unsqueeze(-2)).sum(-1) + blend[..., 3]

    def zero_params(self, batch: int = 1, device=None) -> dict[str, torch.Tensor]:
        """:meth:`BodyModel.zero_params` plus ``face_units (B, 52)`` zeros."""
        p = super().zero_params(batch, device)
        p["face_units"] = torch.zeros(batch, len(self.face_unit_names), device=p["pose"].device)
        return p

    def keypoint_valid(self, layout: str) -> torch.Tensor:
        return self._table(layout)[1]["valid"]

    # ------------------------------------------------------------------ tables
    def _table(self, layout: str):
        from smplify.body import anny_hands_face_points as hp
        from smplify.errors import LayoutError
        from smplify.keypoints.layouts import get_layout

        key = layout if layout in self._specs else get_layout(layout).name
        if key not in self._specs:
            raise LayoutError(f"the {self.name} model cannot regress layout {layout!r}; "
                              f"choose one of: {', '.join(self.layouts)}")
        tk = (key, self.template.dtype, self.template.device)
        if tk not in self._tables:
            with torch.inference_mode(False), torch.no_grad():
                t = hp.compile_points(self._specs[key], self._vrows, self)
                t = ak.head_relative(t, self.heads, self.heads_bs)
                t["lin0"] = torch.cat([self.offsets0.reshape(-1), t["r0"].reshape(-1)])[None]
                t["lin_bs"] = torch.cat([self.offsets_bs, t["rb"]], 1)
                t["face_touch"] = bool(t["rf"].abs().sum() > 0)
                self._tables[tk] = t
        return key, self._tables[tk]

    def regress_from_mesh(self, vertices: torch.Tensor, joints: torch.Tensor, layout: str) -> torch.Tensor:
        """The reference (slow) path: ``(B, K, 3)`` keypoints from a full mesh ``(B, V, 3)`` and
        the posed bone heads ``(B, J, 3)``; points made of bone tails (fingertips, pupils) are
        zeros here."""
        from smplify.body import anny_hands_face_points as hp

        key, _ = self._table(layout)
        rows, mj = hp.mesh_rows(self._specs[key], self._vrows, self.joint_names, vertices.shape[1])
        rows, mj = rows.to(vertices), mj.to(joints)
        return torch.einsum("kv,bvd->bkd", rows, vertices) + torch.einsum("kj,bjd->bkd", mj, joints)

    def split_pose(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """Named parts of a ``(..., 59, 3)`` pose: ``body (..., 30, 3)``, ``left_hand`` /
        ``right_hand (..., 16, 3)`` (the joints of :attr:`hand_joint_names`), ``jaw (..., 3)``,
        ``eyes (..., 2, 3)`` (left, right)."""
        idx = {n: i - 1 for i, n in enumerate(self.joint_names)}
        pick = lambda names: pose[..., [idx[n] for n in names], :]  # noqa: E731
        return {"body": pose[..., :BODY_POSE_JOINTS, :],
                "left_hand": pick(self.hand_joint_names["left"]),
                "right_hand": pick(self.hand_joint_names["right"]),
                "jaw": pose[..., idx["jaw"], :], "eyes": pick(("eye.L", "eye.R"))}
