"""anny keypoints: the point bank, the layouts built on it, and the keypoints-only fast path.

**Point bank.** Every keypoint the anny adapter can regress is a linear combination of *bank
points*. A bank point is either

- a *vertex regressor*: a weighted mean of mesh vertices (anny's own COCO regressor
  ``anny/data/keypoints/coco.pth`` for the 17 COCO points and the 6 foot points; our own picks for
  the rest, see :func:`extra_vertex_points`), or
- a *bone point*: a bone's head or tail (``joint:<Bone>``, ``tail:<Bone>``), which moves rigidly
  with its bone.

**Fast path.** Skinning and regression are both linear. A vertex-regressed point is
``k = sum_v r_v sum_j w_vj (G_j x_v + t_j) = sum_j (G_j p_j + a_j t_j)`` with
``a_j = sum_v r_v w_vj`` and ``p_j = sum_v r_v w_vj x_v``, where ``(G_j, t_j)`` is bone ``j``'s
skinning transform and ``x_v`` the rest vertex. ``x_v`` is linear in the shape blendshape
coefficients, so ``p_j = p0_j + sum_s c_s pb_sj``. A bone point has ``a = e_j`` and ``p_j`` its rest
head or tail. The cache stores ``a, p0, pb`` per bank point (``(P, J)``, ``(P, J, 3)``,
``(S, P, J, 3)``); a layout keeps only its non-zero ``(keypoint, bone)`` pairs, so a forward pass
costs the forward kinematics plus a few small products (:func:`posed_keypoints`, about the
posed bone heads: :func:`head_relative`).
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = [
    "LAYOUT_SPECS",
    "HAND_POINTS",
    "layout_spec",
    "all_layout_specs",
    "compile_layout",
    "head_relative",
    "posed_keypoints",
    "bank_from_arrays",
    "extra_vertex_points",
]

_COCO23 = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_big_toe", "left_small_toe", "left_heel", "right_big_toe", "right_small_toe", "right_heel",
)

# OpenPose hand point -> the MakeHuman joint cube at its centre ("finger-F-I": F=1 thumb .. 5 pinky,
# I=1..4 from the base joint to the tip; the thumb's 1 is its CMC joint, the others' 1 the MCP).
HAND_POINTS: dict[str, str] = {}
for _side, _s in (("left", "l"), ("right", "r")):
    for _f, _finger in enumerate(("thumb", "index", "middle", "ring", "pinky"), start=1):
        for _i in range(1, 5):
            HAND_POINTS[f"{_side}_{_finger}{_i}"] = f"joint-{_s}-finger-{_f}-{_i}"


def _side(name: str) -> tuple[str, str]:
    return ("Left", "L") if name == "left" else ("Right", "R")


def _joint_exprs() -> dict[str, tuple[tuple[str, float], ...]]:
    """Names that are bone heads (and a few mixes) rather than vertex regressors."""
    e: dict[str, tuple[tuple[str, float], ...]] = {}
    for side in ("left", "right"):
        B, _ = _side(side)
        e[f"{side}_hip_joint"] = ((f"joint:{B}UpLeg", 1.0),)
        e[f"{side}_knee_joint"] = ((f"joint:{B}Leg", 1.0),)
        e[f"{side}_ankle_joint"] = ((f"joint:{B}Foot", 1.0),)
        e[f"{side}_shoulder_joint"] = ((f"joint:{B}Arm", 1.0),)
        e[f"{side}_elbow_joint"] = ((f"joint:{B}ForeArm", 1.0),)
        e[f"{side}_wrist_joint"] = ((f"joint:{B}Hand", 1.0),)
        e[f"{side}_hand_root"] = ((f"joint:{B}Hand", 1.0),)
    return e


def _mid(a: str, b: str) -> tuple[tuple[str, float], ...]:
    return ((a, 0.5), (b, 0.5))


def layout_spec(layout_joints: tuple[str, ...], hands: bool) -> list[tuple[tuple[str, float], ...] | None]:
    """For each joint name of a layout: its bank-point expression, or ``None`` (not regressed)."""
    joints = _joint_exprs()
    direct = set(_COCO23) | {"head_top", "mouth_left", "mouth_right"} | {
        f"{s}_eye_{io}" for s in ("left", "right") for io in ("inner", "outer")}
    if hands:
        direct |= set(HAND_POINTS)
    out: list[tuple[tuple[str, float], ...] | None] = []
    for name in layout_joints:
        if name in direct:
            out.append(((name, 1.0),))
        elif name == "left_hand_root" or name == "right_hand_root":
            out.append(joints[name] if hands else None)
        elif name in ("neck",):
            out.append(_mid("left_shoulder", "right_shoulder"))
        elif name == "mid_hip":
            out.append(_mid("left_hip", "right_hip"))
        elif name.endswith(("_pinky_knuckle", "_index_knuckle", "_thumb_knuckle")):
            side, finger = name.split("_")[:2]
            out.append(((f"{side}_{finger}{2 if finger == 'thumb' else 1}", 1.0),))
        elif name.endswith("_foot_index"):
            out.append(((name.replace("foot_index", "big_toe"), 1.0),))
        else:
            out.append(None)
    return out


#: H36M's hip joints sit higher and wider than the anatomical hip centres (the UpLeg heads). Its
#: skeleton (mean bone lengths over the subjects, also the 4 benchmark frames): pelvis-hip
#: ~0.13 m, thigh ~ shank (~0.44 m), pelvis-thorax ~1.05-1.17 shank. On the anny template the
#: UpLeg heads give pelvis-hip 0.10 m, thigh 0.98 shank and pelvis-thorax 1.30 shank: a torso
#: too long for the legs, which the 2D fit absorbed by leaning or crouching. The H36M hip is the
#: UpLeg head moved up the pelvis (every term a bone head, so the mesh path works too) by
#: ``_H36M_HIP_UP`` of the template femur length (0.39 m) and away from the pelvis centre by
#: ``_H36M_HIP_OUT`` of the pelvis-hip offset (template: pelvis-hip 0.13 m, thigh 1.03 shank,
#: pelvis-thorax 1.25 shank). 0.12 up (thigh 1.08 shank) made the thighs too long for the shanks.
#: On the 4-frame H36M benchmark the variants differ by less than its basin-selection noise.
_H36M_HIP_UP = 0.05
_H36M_HIP_OUT = 0.3


def _h36m_hip(B: str, H: str) -> tuple[tuple[str, float], ...]:
    # "up" is the pelvis' own axis (Hips head -> LowerBack head, 7.6 cm on the template; both points
    # are fixed in the pelvis), so the hip is a joint centre rigid with the pelvis, as H36M's are
    # (its pelvis-hip distances are constant); the step scales with the shape.
    up = _H36M_HIP_UP * 0.39 / 0.0756
    return ((f"joint:{B}UpLeg", 1.0 + _H36M_HIP_OUT), (f"joint:{H}HipJoint", -_H36M_HIP_OUT),
            ("joint:LowerBack", up), ("joint:Hips", -up))


def _h36m_spec() -> list[tuple[tuple[str, float], ...] | None]:
    """H36M-17 joint centres from the cmu_mb bone heads (see LAYOUT_SPECS' doc)."""
    j = _joint_exprs()
    rhip, lhip = _h36m_hip("Right", "R"), _h36m_hip("Left", "L")
    return [
        tuple((n, 0.5 * w) for n, w in rhip + lhip),  # pelvis: the midpoint of the hips
        rhip, j["right_knee_joint"], j["right_ankle_joint"],
        lhip, j["left_knee_joint"], j["left_ankle_joint"],
        (("joint:Spine", 0.5), ("joint:Spine1", 0.5)),  # spine: ~half way from pelvis to thorax
        (("joint:Neck", 1.0),),  # thorax: the base of the neck
        (("joint:Head", 0.5), ("nose", 0.5)),  # neck_nose: between the skull base and the nose
        (("head_top", 1.0),),
        j["left_shoulder_joint"], j["left_elbow_joint"], j["left_wrist_joint"],
        j["right_shoulder_joint"], j["right_elbow_joint"], j["right_wrist_joint"],
    ]


def _layout_specs() -> dict[str, list]:
    from smplify.keypoints.layouts import get_layout

    specs = {}
    for name, hands in (("coco17", False), ("coco17_feet", False), ("body25", False),
                        ("blazepose33", True), ("openpose_coco18", False),
                        ("body25_hands", True), ("wholebody133", True),
                        ("hand21_left", True), ("hand21_right", True)):
        specs[name] = layout_spec(get_layout(name).joints, hands)
    # MPII's own joints (joint centres, like H36M's).
    mp = get_layout("mpii16").joints
    h36 = dict(zip(get_layout("h36m17").joints, _h36m_spec()))
    j = _joint_exprs()  # MPII keeps the UpLeg heads for its hips and their midpoint for the pelvis
    h36.update(right_hip=j["right_hip_joint"], left_hip=j["left_hip_joint"],
               pelvis=(("joint:LeftUpLeg", 0.5), ("joint:RightUpLeg", 0.5)))
    specs["mpii16"] = [h36.get(n) if n in h36 else
                       ((("joint:Neck1", 1.0),) if n == "upper_neck" else None) for n in mp]
    specs["h36m17"] = _h36m_spec()
    return specs


# Layout name -> per-joint bank expression (None: not regressed, keypoint_valid False).
#
# coco17 / coco17_feet: anny's own COCO regressor (its feet: big toe, small toe, heel).
# body25: COCO + feet, ``neck`` and ``mid_hip`` the midpoints of the shoulder / hip keypoints (the
#   OpenPose definition). blazepose33: COCO points; eye inner/outer corners and mouth corners are
#   single mesh vertices we picked (:func:`extra_vertex_points`); the knuckles are the index / pinky
#   MCP and the thumb MCP joint centres; ``foot_index`` is the big-toe point. No BlazePose point is
#   missing. h36m17 / mpii16: joint centres from bone heads (hips: H36M's hips, the LeftUpLeg/
#   RightUpLeg heads moved up the femur and outwards, see _h36m_hip; knees
#   LeftLeg/RightLeg, ankles LeftFoot/RightFoot, shoulders LeftArm/RightArm, elbows
#   LeftForeArm/RightForeArm, wrists LeftHand/RightHand; pelvis the mean of the hips; spine
#   the mean of the Spine and Spine1 heads; thorax the Neck head; neck_nose halfway from the Head head to the nose;
#   head_top the mean of the top ~1 cm of the scalp; mpii upper_neck the Neck1 head).
# Hands (body25_hands, wholebody133, hand21_*): the 21 points are the MakeHuman finger joint-cube
#   centres, each as a fixed mix of nearby mesh vertices; they follow the shape, but cmu_mb skins a
#   hand with only 4 bones (LeftHand, LThumb, LeftFingerBase, LeftHandFinger1), so the fingers do not
#   bend at their own joints. Faces (wholebody133's 68, body25_hands_face) are not regressed.
LAYOUT_SPECS: dict[str, list] = {}


def all_layout_specs() -> dict[str, list]:
    """:data:`LAYOUT_SPECS`, filled on first use."""
    if not LAYOUT_SPECS:
        LAYOUT_SPECS.update(_layout_specs())
    return LAYOUT_SPECS


def compile_layout(spec: list, bank_names: list[str], a: torch.Tensor, p0: torch.Tensor,
                   pb: torch.Tensor, available: set[str]) -> dict[str, torch.Tensor]:
    """Collapse a layout onto its non-zero ``(keypoint, bone)`` pairs.

    Args:
        spec: per-keypoint bank expressions (see :data:`LAYOUT_SPECS`).
        bank_names: the ``P`` bank point names; ``a (P, J)``, ``p0 (P, J, 3)``, ``pb (S, P, J, 3)``.
        available: bank points that really exist (hand points may be missing).
    Returns:
        dict with ``bone (N,)`` int64, ``kp (N,)`` int64 keypoint index of each pair,
        ``a (N,)``, ``p0 (N, 3)``, ``pb (S, N*3)`` and ``valid (K,)`` bool.
    """
    idx = {n: i for i, n in enumerate(bank_names)}
    K, J = len(spec), a.shape[1]
    mix = torch.zeros(K, len(bank_names), dtype=torch.float64, device=a.device)
    valid = torch.zeros(K, dtype=torch.bool)
    for k, expr in enumerate(spec):
        if expr is None or any(n not in available for n, _ in expr):
            continue
        for n, w in expr:
            mix[k, idx[n]] += w
        valid[k] = True
    A = mix @ a.double()                                        # (K, J)
    P0 = torch.einsum("kp,pjd->kjd", mix, p0.double())          # (K, J, 3)
    PB = torch.einsum("kp,spjd->skjd", mix, pb.double())        # (S, K, J, 3)
    used = (A.abs() > 0) | (P0.abs().sum(-1) > 0) | (PB.abs().sum((0, 3)) > 0)
    kp, bone = used.nonzero(as_tuple=True)
    n = kp.numel()
    dt, dev = a.dtype, a.device
    return {
        "bone": bone.to(dev), "kp": kp.to(dev), "a": A[kp, bone].to(dev, dt),
        "p0": P0[kp, bone].to(dev, dt), "pb": PB[:, kp, bone].reshape(PB.shape[0], n * 3).to(dev, dt),
        "valid": valid.to(dev),
    }


def head_relative(table: dict[str, torch.Tensor], heads0: torch.Tensor, heads_bs: torch.Tensor
                  ) -> dict[str, torch.Tensor]:
    """A :func:`compile_layout` table's pairs about their bones' posed heads instead of their
    skinning translations (the same keypoints, see :func:`posed_keypoints`).

    A pair ``G_j p + a t_j`` with ``t_j = w_j - G_j h_j`` (``w_j`` the posed head, ``h_j`` the rest
    one) is ``G_j r + a w_j`` with ``r = p - a h_j``, linear in the shape coefficients like ``p``:
    ``r = r0 + c @ rb``.

    Args:
        table: a :func:`compile_layout` result.
        heads0: ``(J, 3)`` rest heads at the template; heads_bs: ``(S, J * 3)`` their blendshapes.
    Returns:
        ``table`` plus ``r0 (N, 3)`` and ``rb (S, N * 3)``.
    """
    bone, a = table["bone"], table["a"].double()
    S, N = heads_bs.shape[0], bone.numel()
    hb = heads_bs.double().view(S, -1, 3)[:, bone]                            # (S, N, 3)
    r0 = table["p0"].double() - a[:, None] * heads0.double()[bone]
    rb = table["pb"].double().view(S, N, 3) - a[None, :, None] * hb
    dt = table["a"].dtype
    return {**table, "r0": r0.to(dt), "rb": rb.reshape(S, N * 3).to(dt)}


def posed_keypoints(G: torch.Tensor, w: torch.Tensor, r: torch.Tensor,
                    table: dict[str, torch.Tensor]) -> torch.Tensor:
    """Keypoints straight from the posed bones (no mesh).

    Args:
        G: ``(B, J, 3, 3)`` bone rotations; w: ``(B, J, 3)`` posed bone heads (metres).
        r: ``(B, N, 3)`` the pairs' rest points about their bone heads at this shape
            (``r0 + c @ rb`` of a :func:`head_relative` table).
        table: a :func:`head_relative` table.
    Returns:
        ``(B, K, 3)`` keypoints, metres, in the frame of ``G, w`` (zeros where not valid).
    """
    bone = table["bone"]
    q = (G[:, bone] * r.unsqueeze(-2)).sum(-1) + table["a"][:, None] * w[:, bone]   # (B, N, 3)
    return q.new_zeros(q.shape[0], table["valid"].numel(), 3).index_add(1, table["kp"], q)


def bank_from_arrays(
    vreg_names: list[str], vreg_rows: np.ndarray, W: np.ndarray, X0: np.ndarray, BS: np.ndarray,
    bone_names: list[str], heads0: np.ndarray, heads_bs: np.ndarray, tails0: np.ndarray,
    tails_bs: np.ndarray,
) -> dict:
    """The fast-path tensors of the whole point bank (build time, float64 numpy in, torch out).

    Args:
        vreg_names, vreg_rows: ``Pv`` vertex-regressor points and their ``(Pv, V)`` weights.
        W: ``(V, J)`` dense skinning weights. X0: ``(V, 3)`` template. BS: ``(S, V, 3)`` blendshapes.
        heads0, tails0: ``(J, 3)`` rest bone heads / tails at the template; heads_bs, tails_bs:
            ``(S, J, 3)`` their blendshapes.
    Returns:
        dict with ``names`` (P), ``a (P, J)``, ``p0 (P, J, 3)``, ``pb (S, P, J, 3)`` float32.
    """
    S, J = BS.shape[0], W.shape[1]
    names = list(vreg_names)
    P = len(vreg_names) + 2 * J
    a = np.zeros((P, J))
    p0 = np.zeros((P, J, 3))
    pb = np.zeros((S, P, J, 3))
    for i, row in enumerate(vreg_rows):
        nz = np.nonzero(row)[0]
        rw = row[nz, None] * W[nz]                      # (n, J)
        a[i] = rw.sum(0)
        p0[i] = rw.T @ X0[nz]
        pb[:, i] = np.einsum("nj,snd->sjd", rw, BS[:, nz])
    for j, bone in enumerate(bone_names):
        for off, kind, x0, xb in ((0, "joint", heads0, heads_bs), (J, "tail", tails0, tails_bs)):
            i = len(vreg_names) + off + j
            a[i, j] = 1.0
            p0[i, j] = x0[j]
            pb[:, i, j] = xb[:, j]
    names += [f"joint:{b}" for b in bone_names] + [f"tail:{b}" for b in bone_names]
    f = lambda x: torch.from_numpy(x.astype(np.float32))  # noqa: E731
    return {"names": names, "a": f(a), "p0": f(p0), "pb": f(pb)}


def _mix_of_vertices(target: np.ndarray, X: np.ndarray, cand: np.ndarray, k: int = 12) -> np.ndarray:
    """Non-negative weights (summing to 1) over the ``k`` candidate vertices nearest ``target``
    whose weighted mean is ``target`` (least squares), as a dense ``(V,)`` row."""
    from scipy.optimize import nnls

    d = np.linalg.norm(X[cand] - target, axis=1)
    near = cand[np.argsort(d)[:k]]
    M = np.vstack([X[near].T, 10.0 * np.ones((1, len(near)))])
    w, _ = nnls(M, np.concatenate([target, [10.0]]))
    w = w / w.sum()
    row = np.zeros(len(X))
    row[near] = w
    return row


def extra_vertex_points(X: np.ndarray, body: np.ndarray, coco_rows: dict[str, np.ndarray],
                        cubes: dict[str, np.ndarray] | None,
                        mouth_corners: np.ndarray | None) -> dict[str, np.ndarray]:
    """Vertex-regressor rows for the points anny's COCO regressor lacks (build time).

    Args:
        X: ``(V, 3)`` template vertices in the *model* frame (+y up, +z front, +x left), metres.
        body: indices of the skin vertices (eyeballs, teeth, tongue excluded).
        coco_rows: anny's COCO regressor rows ``(V,)`` by name.
        cubes: MakeHuman joint-cube centres ``(3,)`` by group name in the same frame (for the
            hand points), or ``None`` when anny's full base mesh is not available.
        mouth_corners: ``(2, 3)`` left and right ends of the mouth opening (the lateral front
            vertices of anny's ``mouth_cavity`` segment), or ``None``.
    Returns:
        name -> ``(V,)`` row: ``head_top`` (mean of the scalp vertices within 1 cm of the top),
        ``{left,right}_eye_{inner,outer}`` (the skin vertex nearest 14 mm medial / lateral of
        anny's eye point), ``mouth_{left,right}`` (the skin vertex nearest each mouth corner),
        and, with ``cubes``, the 2x20 finger points of :data:`HAND_POINTS`.
    """
    out: dict[str, np.ndarray] = {}
    Xb = X[body]
    top = body[Xb[:, 1] > Xb[:, 1].max() - 0.01]
    row = np.zeros(len(X))
    row[top] = 1.0 / len(top)
    out["head_top"] = row

    def nearest(p: np.ndarray, mask: np.ndarray) -> np.ndarray:
        c = body[mask]
        v = c[np.argmin(np.linalg.norm(X[c] - p, axis=1))]
        r = np.zeros(len(X))
        r[v] = 1.0
        return r

    for side, sx in (("left", 1.0), ("right", -1.0)):
        e = coco_rows[f"{side}_eye"] @ X
        front = Xb[:, 2] > e[2] - 0.01
        out[f"{side}_eye_inner"] = nearest(e + np.array([-0.014 * sx, 0, 0]), front)
        out[f"{side}_eye_outer"] = nearest(e + np.array([0.014 * sx, 0, 0]), front)
    if mouth_corners is not None:
        for side, corner in zip(("left", "right"), mouth_corners):
            out[f"mouth_{side}"] = nearest(corner, np.ones(len(body), bool))
    if cubes:
        for name, cube in HAND_POINTS.items():
            if cube in cubes:
                out[name] = _mix_of_vertices(cubes[cube], X, body)
    return out
