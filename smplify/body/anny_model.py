"""The anny body model (the embedded default), rig ``cmu_mb``, as a :class:`BodyModel`.

Why the ``cmu_mb`` rig: its 31 bones are the closest of anny's rigs to SMPL's 24 joints (one
pelvis, 3 spine bones, 2 neck bones, a head, clavicles, upper arms, forearms, hands, hip joints,
thighs, shins, feet, toes, plus 3 coarse hand bones per side), and it is the skeleton of the CMU
mocap BVH conversion (``../shared/data/mocap/cmu/bvh``) that the pose priors are trained on: the
same 31-joint tree bone for bone (only the names differ, :data:`CMU_BVH_TO_ANNY`), so mocap
retargets joint-to-joint without any skeleton fitting. anny's other rigs are either far bigger (the
163-bone MakeHuman ``default`` with face and finger bones, which a 2D-keypoint fit cannot
constrain) or game rigs with no mocap corpus behind them.

Conventions (all in the model frame of :mod:`smplify.body.base`: +y up, +z front, +x the body's
left, metres):

- ``joint_names`` are anny's bone names (``Hips`` is the root), ``parents`` its tree. A joint's
  position (:attr:`BodyOutput.joints`) is its bone's *head*.
- ``pose[:, j - 1]`` (axis-angle, radians) is joint ``j``'s rotation relative to its rest pose,
  expressed in its parent's posed frame whose axes, at rest, are the model axes (the SMPL/BVH
  convention; anny's ``"local-ref"`` parameterization, turned into model axes). So, from the rest
  pose, ``pose[:, j - 1] = a`` rotates bone ``j`` and its descendants about bone ``j``'s head by
  ``|a|`` around the model-frame axis ``a / |a|``; a parent's rotation carries these axes along.
  The skinning rotation of bone ``j`` is ``G_j = G_parent @ rotmat(pose_j)``, ``G_root =
  rotmat(global_orient)``.
- Bone-local axes: :meth:`AnnyBody.rest_bone_frames` gives, per bone, the rotation whose columns
  are that bone's Blender axes in the model frame at rest (``y`` runs head -> tail, ``x`` and
  ``z`` follow anny's bone roll). A pose vector in bone-local axes is
  ``frames[j].T @ pose[j - 1]`` (:meth:`AnnyBody.pose_to_bone_axes`, and back with
  :meth:`AnnyBody.pose_from_bone_axes`). Knees (``LeftLeg``/``RightLeg``) and elbows
  (``LeftForeArm``/``RightForeArm``) flex by a *positive* rotation about their local ``+x``
  (tested).
- Rest pose: anny's A-pose (arms about 45 degrees down, forearms slightly forward, legs
  straight). :meth:`AnnyBody.rest_joints` / :meth:`AnnyBody.rest_bone_tails` give the rest bone
  heads / tails for a shape; :data:`CMU_BVH_TO_ANNY` maps the CMU BVH joint names to these bones.
- Keypoint layouts (:attr:`AnnyBody.layouts`): ``coco17``, ``coco17_feet``, ``body25``,
  ``openpose_coco18``, ``blazepose33``, ``h36m17``, ``mpii16``, ``body25_hands``,
  ``wholebody133`` (its 68 face points invalid), ``hand21_left``/``hand21_right``; how each
  point is made is documented in :mod:`smplify.body.anny_keypoints`. The fast path computes them
  without the mesh; ``vertices=True`` adds the mesh.
- Parts (``part_names`` / ``vertex_part``): pelvis, abdomen, chest, neck, head, and per side
  shoulder (clavicle), upper_arm, forearm, hand, thigh, shin, foot.
- ``shape`` ``(B, 15)`` is anny's 6 phenotypes ``(gender, age, muscle, weight, height,
  proportions)``, each in ``[0, 1]`` (0.5 default), then 9 local changes of the skeleton
  (:data:`LOCAL_NAMES`: torso, waist-to-hip, thigh, shin, upper-arm and forearm lengths, shoulder
  and hip width, neck length), each in ``[-1, 1]`` (0 default), MakeHuman "local change" targets
  (see :data:`smplify.body.anny_cache.LOCAL_CHANGES` for what +-1 does, in cm). gender 0 male ..
  1 female; age 0 baby, 1/3 child, 2/3 young adult, 1 old (anny also reaches a newborn at -1/3;
  we advertise ``[0, 1]``); values outside anny's anchors are clamped, with zero gradient there.
"""

from __future__ import annotations

import numpy as np
import torch

from smplify.body import anny_keypoints as ak
from smplify.body.base import BodyModel, BodyOutput
from smplify.body.anny_shape import shape_coefficients
from smplify.body.tree_kinematics import TreePlan, tree_kinematics
from smplify.errors import LayoutError, ModelFileError, ShapeError, check_shape

__all__ = ["AnnyBody", "SHAPE_NAMES", "PHENOTYPE_NAMES", "LOCAL_NAMES", "CMU_BVH_TO_ANNY"]

PHENOTYPE_NAMES = ("gender", "age", "muscle", "weight", "height", "proportions")
# then the skeleton's local changes (MakeHuman targets, see anny_cache.LOCAL_CHANGES)
LOCAL_NAMES = ("torso_length", "waist_to_hip", "thigh_length", "shin_length", "upper_arm_length",
               "forearm_length", "shoulder_width", "hip_width", "neck_length")
SHAPE_NAMES = PHENOTYPE_NAMES + LOCAL_NAMES

# Joint names of the older CMU BVH naming (``LeftHip``, ``LeftCollar``, ``Chest``, ..., as in
# ``../shared/data/mocap/cmu/bvh``) -> cmu_mb bone names. Same tree, bone for bone (checked on
# 131_01.bvh); the MotionBuilder-friendly conversion already uses the cmu_mb names.
CMU_BVH_TO_ANNY: dict[str, str] = {"Hips": "Hips", "lowerback": "LowerBack", "Chest": "Spine",
                                   "Chest2": "Spine1", "lowerneck": "Neck", "Neck": "Neck1", "Head": "Head"}
for _bvh, _an in (("L", "Left"), ("R", "Right")):
    _side = "Left" if _bvh == "L" else "Right"
    CMU_BVH_TO_ANNY.update({
        f"{_bvh}HipJoint": f"{_bvh}HipJoint", f"{_side}Hip": f"{_an}UpLeg", f"{_side}Knee": f"{_an}Leg",
        f"{_side}Ankle": f"{_an}Foot", f"{_side}Toe": f"{_an}ToeBase", f"{_side}Collar": f"{_an}Shoulder",
        f"{_side}Shoulder": f"{_an}Arm", f"{_side}Elbow": f"{_an}ForeArm", f"{_side}Wrist": f"{_an}Hand",
        f"{_bvh.lower()}hand": f"{_an}FingerBase", f"{_bvh}Fingers": f"{_an}HandFinger1",
        f"{_bvh}Thumb": f"{_bvh}Thumb",
    })


def _rotmat(axis_angle: torch.Tensor) -> torch.Tensor:
    """``(..., 3)`` axis-angle -> ``(..., 3, 3)`` rotation matrices, by roma. Imported on first
    use: roma's import pulls in torch._dynamo (~0.9 s), which loading the model alone should not
    pay."""
    import roma

    return roma.rotvec_to_rotmat(axis_angle)


class AnnyBody(BodyModel):
    """anny (cmu_mb rig, 13,718 vertices, 31 bones) as a batched differentiable body model.

    Build it with :func:`smplify.body.load_body_model` (``"anny"``), which keeps one per process.
    ``AnnyBody()`` loads (or first builds) the compact cache of :mod:`smplify.body.anny_cache`.
    ``.double()`` gives a float64 copy (for gradient checks).
    """

    name = "anny"

    def __init__(self, data: dict | None = None, *, verbose: bool = True) -> None:
        super().__init__()
        if data is None:
            from smplify.body.anny_cache import ensure_cache

            data = ensure_cache(verbose=verbose)
        self.joint_names = tuple(data["bone_names"])
        self.parents = data["parents"].numpy().astype(np.int64)
        self.parents.setflags(write=False)
        self.shape_names = SHAPE_NAMES
        # images fit the local changes, video windows hold them (docs/tuning.md, "Fitting", Shape)
        self.default_fixed_shape = ()
        self.sequence_fixed_shape = LOCAL_NAMES
        self.part_names = tuple(data["part_names"])
        self.bank_names = list(data["bank_names"])
        self._vreg_names = list(data["bank_vreg"])
        self._available = set(self.bank_names)
        J = len(self.joint_names)
        buf = lambda n, t: self.register_buffer(n, t, persistent=False)  # noqa: E731
        S, V = data["blendshapes"].shape[:2]
        if tuple(data["local_names"]) != LOCAL_NAMES:
            raise ModelFileError(f"anny cache has local changes {data['local_names']}, expected "
                                 f"{LOCAL_NAMES}; run `smplify cache build`")
        P, L = len(PHENOTYPE_NAMES), len(LOCAL_NAMES)
        buf("shape_low", torch.cat([torch.zeros(P), -torch.ones(L)]))
        buf("shape_high", torch.ones(P + L))
        buf("shape_default", torch.cat([torch.full((P,), 0.5), torch.zeros(L)]))
        buf("faces", data["faces"].long())
        buf("vertex_part", data["vertex_part"].long())
        buf("template", data["template"])
        buf("blendshapes", data["blendshapes"].reshape(S, V * 3))
        buf("heads", data["heads"])
        buf("heads_bs", data["heads_bs"].reshape(S, J * 3))
        buf("tails", data["tails"])
        buf("tails_bs", data["tails_bs"].reshape(S, J * 3))
        buf("rolls", data["rolls"])
        buf("skin_weights", data["skin_weights"])
        buf("bank_a", data["bank_a"])
        buf("bank_p0", data["bank_p0"])
        buf("bank_pb", data["bank_pb"])
        buf("bank_rows", data["bank_rows"])
        buf("pheno_gather", data["pheno_gather"].long())
        buf("pheno_proj", data["pheno_proj"])
        buf("pheno_lo", data["pheno_lo"])
        buf("pheno_step", data["pheno_step"])
        buf("pheno_n", data["pheno_n"].long())
        # compact phenotype blendshapes first, then each local change's (+, -) pair in our order
        n_compact = data["pheno_proj"].shape[1]
        lp, ln = data["local_pos"].long(), data["local_neg"].long()
        if not (torch.equal(lp, n_compact + 2 * torch.arange(L)) and torch.equal(ln, lp + 1)) or S != n_compact + 2 * L:
            raise ModelFileError("anny cache: unexpected local-change blendshape rows; run `smplify cache build`")
        self._tree = TreePlan.from_parents(self.parents)
        # the forward kinematics' rest offsets o_c = h_c - h_p (the root's: its head), linear in
        # the shape coefficients like the heads: offsets0 + c @ offsets_bs
        h0, hb = data["heads"].double(), data["heads_bs"].double().reshape(S, J, 3)
        up = torch.tensor(self.parents[1:])
        buf("offsets0", torch.cat([h0[:1], h0[1:] - h0[up]]).float())
        buf("offsets_bs", torch.cat([hb[:, :1], hb[:, 1:] - hb[:, up]], 1).reshape(S, J * 3).float())
        buf("_root_row", (torch.arange(J) == 0).float()[:, None])  # (J, 1): the root takes transl
        specs = ak.all_layout_specs()
        self._specs = specs
        self.layouts = tuple(specs)
        self._tables: dict = {}

    # ------------------------------------------------------------------ shape
    def shape_to_coeffs(self, shape: torch.Tensor) -> torch.Tensor:
        """Shape ``(B, 15)`` -> blendshape coefficients ``(B, 153)``.

        The 6 phenotypes give anny's 135 compact coefficients by the same map as anny's
        ``phenotype_blendshape_weights`` + projection (piecewise-linear interpolation between each
        phenotype's anchors, products over the anchors a blendshape mixes, race fixed at 1/3 each,
        cup size and firmness at 0.5), written as a few batched gathers with a hand-written
        backward (:func:`~smplify.body.anny_shape.shape_coefficients`). Gradients at an anchor
        are one-sided from below, as in anny. Each of the 9 local changes ``v`` in ``[-1, 1]`` then
        weighs its positive target by ``max(v, 0)`` and its negative one by ``max(-v, 0)``, as
        anny does (at exactly 0 both sides pass a gradient).
        """
        return shape_coefficients(shape, self.pheno_lo, self.pheno_step, self.pheno_n, self.pheno_gather,
                                  self.pheno_proj, len(PHENOTYPE_NAMES))

    def rest_joints(self, shape: torch.Tensor) -> torch.Tensor:
        """``(B, J, 3)`` rest-pose bone heads (joint positions), metres, model frame."""
        return self._rest_heads(self.shape_to_coeffs(self._check_shape_arg(shape)))

    def _rest_heads(self, c: torch.Tensor) -> torch.Tensor:
        return self.heads + (c @ self.heads_bs).view(c.shape[0], -1, 3)

    def rest_bone_tails(self, shape: torch.Tensor) -> torch.Tensor:
        """``(B, J, 3)`` rest-pose bone tails, metres, model frame."""
        c = self.shape_to_coeffs(self._check_shape_arg(shape))
        return self.tails + (c @ self.tails_bs).view(c.shape[0], -1, 3)

    def rest_bone_frames(self, shape: torch.Tensor) -> torch.Tensor:
        """``(B, J, 3, 3)`` each bone's local (Blender) axes at rest as columns, in the model frame.

        Column 1 (``y``) points from the bone's head to its tail; ``x``, ``z`` follow anny's bone
        roll (anny's ``get_bone_poses``). The root's frame is anny's world frame (identity in
        anny, so ``x`` left, ``y`` back, ``z`` up in the model frame). A pose
        axis-angle ``a`` of joint ``j`` (model axes) is ``frames[:, j].T @ a`` in bone-local axes.
        """
        shape = self._check_shape_arg(shape)
        c = self.shape_to_coeffs(shape)
        heads = self._rest_heads(c)
        tails = self.tails + (c @ self.tails_bs).view(c.shape[0], -1, 3)
        y = torch.nn.functional.normalize(tails - heads, dim=-1)
        # anny's reference axis is its world +y, i.e. the model's -z.
        ref = torch.tensor([0.0, 0.0, -1.0], dtype=y.dtype, device=y.device).expand_as(y)
        axis = torch.linalg.cross(y, ref)
        angle = torch.atan2(axis.norm(dim=-1), (y * ref).sum(-1))
        axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        Rmin = _rotmat(-angle.unsqueeze(-1) * axis)   # model-frame rotation ref -> y
        C = torch.tensor([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=y.dtype, device=y.device)
        frames = Rmin @ C @ self.rolls
        root = C.expand(frames.shape[0], 1, 3, 3)  # anny's root frame: its world axes
        return torch.cat([root, frames[:, 1:]], 1)

    def pose_to_bone_axes(self, pose: torch.Tensor, shape: torch.Tensor) -> torch.Tensor:
        """``(B, J-1, 3)`` pose axis-angles (model axes) re-expressed in each bone's rest axes
        (:meth:`rest_bone_frames`): ``frames[:, j].T @ pose[:, j - 1]``. Same rotations."""
        frames = self.rest_bone_frames(shape)[:, 1:]
        return (frames.transpose(-1, -2) @ pose.unsqueeze(-1)).squeeze(-1)

    def pose_from_bone_axes(self, pose_local: torch.Tensor, shape: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`pose_to_bone_axes`."""
        frames = self.rest_bone_frames(shape)[:, 1:]
        return (frames @ pose_local.unsqueeze(-1)).squeeze(-1)

    # ------------------------------------------------------------------ forward
    def _check_shape_arg(self, shape: torch.Tensor) -> torch.Tensor:
        """``(B, 15)`` as is; ``(B, 6)`` phenotypes only (results of smplify before the local
        changes) get the 9 local changes at 0."""
        if shape.dim() == 2 and shape.shape[1] == len(PHENOTYPE_NAMES):
            return torch.cat([shape, shape.new_zeros(shape.shape[0], len(LOCAL_NAMES))], 1)
        check_shape("shape", tuple(shape.shape), (None, self.num_shape))
        return shape

    def forward(self, pose: torch.Tensor, shape: torch.Tensor, global_orient: torch.Tensor,
                transl: torch.Tensor, *, layout: str | None = None, vertices: bool = False,
                rest_offsets: torch.Tensor | None = None) -> BodyOutput:
        """Pose the bodies (see :meth:`BodyModel.forward` and the module doc for the conventions).

        Args:
            pose: ``(B, 30, 3)`` axis-angle per non-root bone, radians (parent frame, model axes).
            shape: ``(B, 15)`` (6 phenotypes in [0, 1], 9 local changes in [-1, 1];
                a ``(1, 15)`` shape is shared by the batch).
            global_orient: ``(B, 3)`` root axis-angle, model frame -> output frame, about the rest
                root joint.
            transl: ``(B, 3)`` metres; the output is ``R (X - root_rest) + root_rest + transl``.
            layout: one of :attr:`layouts` (aliases accepted), or ``None``.
            vertices: also skin the full mesh ``(B, 13718, 3)`` (about 8x slower at batch 64).
            rest_offsets: ``(B or 1, 13718, 3)`` displacements of the shaped rest (A-pose) mesh,
                metres, model frame, skinned with it (SMPL+D); ``vertices`` only.
        Returns:
            :class:`BodyOutput` with ``joints (B, 31, 3)`` (bone heads), ``keypoints (B, K, 3)``
            and ``keypoint_valid (K,)`` when ``layout`` is given (invalid points are zeros), and
            ``vertices`` when asked; metres, output frame.
        """
        B = pose.shape[0]
        check_shape("pose", tuple(pose.shape), (None, self.num_pose_joints, 3))
        check_shape("global_orient", tuple(global_orient.shape), (B, 3))
        check_shape("transl", tuple(transl.shape), (B, 3))
        shape = self._check_shape_arg(shape)
        if shape.shape[0] not in (1, B):
            raise ShapeError(f"shape has batch {shape.shape[0]}, expected {B} (or 1) like pose")
        c = self.shape_to_coeffs(shape)
        if c.shape[0] != B:
            c = c.expand(B, -1)
        J3 = self.offsets0.numel()
        kp = valid = name = None
        if layout is not None:
            # the kinematics' offsets and the keypoints' rest points in one product
            name, table = self._table(layout)
            lin = torch.addmm(table["lin0"], c, table["lin_bs"])
        else:
            lin = torch.addmm(self.offsets0.view(1, -1), c, self.offsets_bs)
        off = lin[:, :J3].view(B, -1, 3) + self._root_row * transl.unsqueeze(1)
        rv = torch.cat([global_orient.unsqueeze(1), pose], 1)             # (B, J, 3)
        G, joints = tree_kinematics(rv, off, self._tree)
        if layout is not None:
            kp = ak.posed_keypoints(G, joints, lin[:, J3:].view(B, -1, 3), table)
            valid = table["valid"]
        verts = None
        if vertices:
            heads = self._rest_heads(c)
            verts = self.skin(G, joints - (G @ heads.unsqueeze(-1)).squeeze(-1), c, rest_offsets)
        return BodyOutput(joints=joints, keypoints=kp, vertices=verts, layout=name, keypoint_valid=valid,
                          skinning=(G, c))

    def skin(self, G: torch.Tensor, t: torch.Tensor, coeffs: torch.Tensor,
             rest_offsets: torch.Tensor | None = None) -> torch.Tensor:
        """Linear blend skinning of the whole mesh ``(B, V, 3)``: bone ``j`` moves a rest point ``x``
        to ``G_j x + t_j`` (``G (B, J, 3, 3)``, ``t (B, J, 3)``); ``coeffs (B, S)`` shape the rest mesh,
        ``rest_offsets (B or 1, V, 3)`` (optional) displace it."""
        B = G.shape[0]
        rest = self.template + (coeffs @ self.blendshapes).view(B, -1, 3)
        if rest_offsets is not None:
            rest = rest + rest_offsets
        T = torch.cat([G, t.unsqueeze(-1)], -1).reshape(B, -1, 12)          # (B, J, 12)
        blend = torch.einsum("vj,bjk->bvk", self.skin_weights, T).view(B, -1, 3, 4)
        return (blend[..., :3] * rest.unsqueeze(-2)).sum(-1) + blend[..., 3]

    def _table(self, layout: str):
        from smplify.keypoints.layouts import get_layout

        key = (get_layout(layout).name if layout not in self._specs else layout)
        if key not in self._specs:
            raise LayoutError(f"the anny model cannot regress layout {layout!r}; "
                              f"choose one of: {', '.join(self.layouts)}")
        tk = (key, self.bank_a.dtype, self.bank_a.device)
        if tk not in self._tables:
            # normal tensors even when first asked under inference_mode, so later autograd works
            with torch.inference_mode(False), torch.no_grad():
                t = ak.compile_layout(self._specs[key], self.bank_names, self.bank_a, self.bank_p0,
                                      self.bank_pb, self._available)
                t = ak.head_relative(t, self.heads, self.heads_bs)
                # [kinematic offsets | keypoint rest points] = lin0 + c @ lin_bs
                t["lin0"] = torch.cat([self.offsets0.reshape(-1), t["r0"].reshape(-1)])[None]
                t["lin_bs"] = torch.cat([self.offsets_bs, t["rb"]], 1)
                self._tables[tk] = t
        return key, self._tables[tk]

    def keypoint_valid(self, layout: str) -> torch.Tensor:
        """``(K,)`` bool: which points of ``layout`` this model regresses (without a forward)."""
        return self._table(layout)[1]["valid"]

    def regress_from_mesh(self, vertices: torch.Tensor, joints: torch.Tensor, layout: str) -> torch.Tensor:
        """The reference (slow) path: keypoints of ``layout`` regressed from a full mesh.

        Args:
            vertices: ``(B, V, 3)``; joints: ``(B, J, 3)`` posed bone heads (for bone points).
        Returns:
            ``(B, K, 3)``, zeros where not valid; points made of bone tails are not supported
            here (zeros).
        """
        key, table = self._table(layout)
        mk = ("mesh", key, self.bank_rows.dtype, self.bank_rows.device)
        if mk not in self._tables:
            with torch.inference_mode(False), torch.no_grad():
                self._tables[mk] = self._mesh_table(key, table)
        rows, used, mj = self._tables[mk]
        return torch.einsum("kv,bvd->bkd", rows, vertices[:, used]) + torch.einsum("kj,bjd->bkd", mj, joints)

    def _mesh_table(self, key: str, table: dict):
        """Vertex-regressor rows ``(K, V_used)``, their vertex indices and ``(K, J)`` joint weights."""
        idx = {n: i for i, n in enumerate(self._vreg_names)}
        jidx = {f"joint:{n}": i for i, n in enumerate(self.joint_names)}
        spec = self._specs[key]
        mv = torch.zeros(len(spec), len(idx), dtype=torch.float64)
        mj = torch.zeros(len(spec), self.num_joints, dtype=torch.float64)
        for k, expr in enumerate(spec):
            if expr is None or not bool(table["valid"][k]):
                continue
            for n, w in expr:
                if n in idx:
                    mv[k, idx[n]] += w
                elif n in jidx:
                    mj[k, jidx[n]] += w
        rows = (mv.to(self.bank_rows) @ self.bank_rows)
        used = rows.abs().sum(0) > 0
        return rows[:, used], used.nonzero().squeeze(1), mj.to(self.bank_rows)
