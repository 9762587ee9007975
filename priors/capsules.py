"""Capsule interpenetration penalty (SMPLify's body-part capsules), pure torch, CPU and GPU.

The body is approximated by 23 capsules: the torso (4: lower and upper half of each side), the
head, and per side the upper arm, the forearm (2), the hand, the thigh (2), the shin (2) and the
foot; tapering parts (forearm, thigh, shin) and the torso are split in two along their length so
that each piece gets its own radius. Each capsule's segment runs along bones: its endpoints are
fixed linear combinations of joint (bone head) positions (:data:`CAPSULE_SPECS`, one table per rig
family: anny ``cmu_mb`` and SMPL/SMPL+H/SMPL-X), so they follow the posed skeleton from
``BodyModel.forward(...).joints`` alone. Leaf parts (head, hands, feet) extend their last bone by
a fixed fraction. Radii are fitted to the body's own mesh per shape by :func:`fit_capsules`.

Pairs that may touch are not penalised (:func:`penalised_pairs`): capsules of one limb (upper
arm, forearm, hand of a side; thigh, shin, foot of a side), any two torso capsules, a torso
capsule and the upper arm of its side, the torso and the thighs, the torso and the head, the
two upper thighs. The
rest is penalised, e.g. forearm vs torso, hand vs thigh, left vs right leg, arm vs head, hand vs
hand. The penalty is a squared hinge of the capsules' overlap,

    E = sum_pairs (relu(r_a + r_b - dist(seg_a, seg_b) - slack_ab) / scale)^2,

with ``dist`` the exact segment-segment distance (C1 almost everywhere) and ``slack_ab`` the overlap
the pair already has in the rest pose of that shape (so the rest pose costs 0 for every shape).
"""

from __future__ import annotations

import dataclasses

import torch

from smplify.errors import ConfigError, check_shape

__all__ = [
    "CAPSULE_NAMES",
    "CAPSULE_KINDS",
    "CAPSULE_SPECS",
    "CapsuleSet",
    "CapsulePenalty",
    "fit_capsules",
    "penalised_pairs",
    "vertex_owner",
    "point_segment_distance",
    "segment_segment_distance",
]

# Per side (the left one; the right is mirrored) and kind: the segment (endpoint A, endpoint B),
# each endpoint a {joint name: weight} combination. "a|b" takes the first name the rig has.
_ANNY_LEFT = {
    "torso": ({"Hips": 0.5, "LeftUpLeg": 0.5}, {"Spine1": 0.5, "LeftArm": 0.5}),
    "head": ({"Head": 1.0}, {"Head": 2.0, "Neck": -1.0}),
    "upperarm": ({"LeftArm": 1.0}, {"LeftForeArm": 1.0}),
    "forearm": ({"LeftForeArm": 1.0}, {"LeftHand": 1.0}),
    "hand": ({"LeftHand": 1.0}, {"LeftHand": -0.6, "LeftHandFinger1": 1.6}),
    "thigh": ({"LeftUpLeg": 1.0}, {"LeftLeg": 1.0}),
    "shin": ({"LeftLeg": 1.0}, {"LeftFoot": 1.0}),
    "foot": ({"LeftFoot": 1.0}, {"LeftFoot": -0.4, "LeftToeBase": 1.4}),
}
_SMPL_LEFT = {
    "torso": ({"pelvis": 0.5, "left_hip": 0.5}, {"spine3": 0.5, "left_shoulder": 0.5}),
    "head": ({"head": 1.0}, {"head": 2.0, "neck": -1.0}),
    "upperarm": ({"left_shoulder": 1.0}, {"left_elbow": 1.0}),
    "forearm": ({"left_elbow": 1.0}, {"left_wrist": 1.0}),
    "hand": ({"left_wrist": 1.0}, {"left_wrist": -0.5, "left_hand|left_middle1": 1.5}),
    "thigh": ({"left_hip": 1.0}, {"left_knee": 1.0}),
    "shin": ({"left_knee": 1.0}, {"left_ankle": 1.0}),
    "foot": ({"left_ankle": 1.0}, {"left_ankle": -0.3, "left_foot": 1.3}),
}
#: Capsule endpoint tables per rig family, keyed by a joint name that identifies the family,
#: with the left/right spelling used to mirror the left side.
CAPSULE_SPECS: dict[str, tuple[dict, tuple[str, str]]] = {
    "LeftForeArm": (_ANNY_LEFT, ("Left", "Right")),
    "left_elbow": (_SMPL_LEFT, ("left_", "right_")),
}
_PIECES = {"torso": 2, "forearm": 2, "thigh": 2, "shin": 2}
_LIMB = {"upperarm": "arm", "forearm": "arm", "hand": "arm",
         "thigh": "leg", "shin": "leg", "foot": "leg"}


def _capsule_list():
    caps = []
    for kind in ("torso", "head", "upperarm", "forearm", "hand", "thigh", "shin", "foot"):
        for side in (("",) if kind == "head" else ("L", "R")):
            for k in range(_PIECES.get(kind, 1)):
                num = str(k + 1) if _PIECES.get(kind, 1) > 1 else ""
                caps.append((kind + num + ("_" + side if side else ""), kind, side, k))
    return caps


_CAPSULES = _capsule_list()
#: The 23 capsule names (``torso1_L`` is the lower and ``torso2_L`` the upper left torso; ``1``
#: is the piece nearer the body for split limbs).
CAPSULE_NAMES: tuple[str, ...] = tuple(c[0] for c in _CAPSULES)
#: Kind (``torso``, ``head``, ``upperarm``, ...) of each capsule.
CAPSULE_KINDS: tuple[str, ...] = tuple(c[1] for c in _CAPSULES)
_SIDES = tuple(c[2] for c in _CAPSULES)


def penalised_pairs(names=CAPSULE_NAMES) -> tuple[tuple[int, int], ...]:
    """The capsule pairs that may not overlap (index pairs into :data:`CAPSULE_NAMES`).

    Excluded (allowed to touch): two capsules of one limb of one side, two torso capsules, a
    torso capsule and the upper arm of its side, a torso capsule and a thigh or the head, the
    two upper thighs (``thigh1_L``, ``thigh1_R``: their soft inner sides touch in most standing
    poses; the lower thighs, knees and shins may not cross).
    """
    info = {n: (k, s, piece) for n, k, s, piece in _CAPSULES}
    pairs = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            (ki, si, pi), (kj, sj, pj) = info[names[i]], info[names[j]]
            kinds = {ki, kj}
            if ki == kj == "torso":
                continue
            if si == sj and (ki == kj or (_LIMB.get(ki) and _LIMB.get(ki) == _LIMB.get(kj))):
                continue
            if "torso" in kinds and ("head" in kinds or "thigh" in kinds):
                continue
            if kinds == {"torso", "upperarm"} and si == sj:
                continue
            if ki == kj == "thigh" and pi == pj == 0:  # inner upper thighs: soft, they touch
                continue
            pairs.append((i, j))
    return tuple(pairs)


def _endpoint_matrix(joint_names, dtype=torch.float32) -> torch.Tensor:
    """``(C, 2, J)`` weights so that ``endpoints = W @ joints`` for this rig."""
    names = list(joint_names)
    hit = next((v for key, v in CAPSULE_SPECS.items() if key in names), None)
    if hit is None:
        raise ConfigError(
            f"no capsule table for a rig with joints {names[:6]}...; add one to "
            "smplify.priors.capsules.CAPSULE_SPECS")
    spec, (left, right) = hit
    w = torch.zeros(len(CAPSULE_NAMES), 2, len(names), dtype=dtype)
    for c, (cname, kind, side, piece) in enumerate(_CAPSULES):
        ends = torch.zeros(2, len(names), dtype=torch.float64)
        for e, combo in enumerate(spec[kind]):
            for key, weight in combo.items():
                if side == "R":  # mirror: swap the left and right spellings
                    key = key.replace(left, "\0").replace(right, left).replace("\0", right)
                found = next((k for k in key.split("|") if k in names), None)
                if found is None:
                    raise ConfigError(f"capsule {cname}: the rig has no joint named {key!r}")
                ends[e, names.index(found)] += weight
        n = _PIECES.get(kind, 1)
        step = (ends[1] - ends[0]) / n
        w[c, 0], w[c, 1] = (ends[0] + step * piece).to(dtype), (ends[0] + step * (piece + 1)).to(dtype)
    return w


def point_segment_distance(x: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance of points ``x (..., 3)`` to segments ``[a, b]`` (``(..., 3)``, broadcast), metres.

    Returns ``(...)``.
    """
    ab = b - a
    t = (((x - a) * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
    diff = x - (a + t[..., None] * ab)
    return ((diff * diff).sum(-1) + 1e-12).sqrt()


def segment_segment_distance(p1, q1, p2, q2) -> torch.Tensor:
    """Closest distance between segments ``[p1, q1]`` and ``[p2, q2]``, each ``(..., 3)``, m.

    Clamped closest-point parameters (s on the first, t on the second, in ``[0, 1]``); parallel
    segments take ``s = 0``. Continuous, and differentiable wherever the closest pair is unique.
    """
    x = torch.stack(torch.broadcast_tensors(q1 - p1, q2 - p2, p1 - p2))   # (3, ..., 3)
    return _segment_distance(x.movedim(-1, 1))


def _segment_distance(x: torch.Tensor) -> torch.Tensor:
    """:func:`segment_segment_distance` from ``x`` ``(3, 3, ...)``: the directions
    ``d1 = q1 - p1``, ``d2 = q2 - p2`` and the offset ``r = p1 - p2``, coordinates second.

    Coordinates lead and the batch trails, so each operation runs over long contiguous rows:
    the fitter calls this every evaluation, where the number and the shape of the operations
    are what cost (about 3x faster than ``(..., 3)`` vectors with five dot products).
    """
    s, t = _closest_params(x)
    diff = x[2] + s * x[0] - t * x[1]                                   # (3, ...)
    return ((diff * diff).sum(0) + 1e-12).sqrt()


def _closest_params(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Clamped closest-point parameters ``(s, t)`` (each ``(...)``, in ``[0, 1]``) of the
    segments in ``x`` (as :func:`_segment_distance`)."""
    G = (x.unsqueeze(1) * x.unsqueeze(0)).sum(2)                        # (3, 3, ...) Gram
    a, b, c = G[0, 0].clamp_min(1e-12), G[0, 1], G[0, 2]
    e, f = G[1, 1].clamp_min(1e-12), G[1, 2]
    denom = a * e - b * b
    parallel = denom <= 1e-9 * a * e
    s = torch.where(parallel, torch.zeros_like(a),
                    (b * f - c * e) / torch.where(parallel, torch.ones_like(denom), denom))
    s = s.clamp(0.0, 1.0)
    t = ((b * s + f) / e).clamp(0.0, 1.0)
    s = ((b * t - c) / a).clamp(0.0, 1.0)
    return s, t


class _PairPenalty(torch.autograd.Function):
    """:meth:`CapsulePenalty.forward` for fixed radii as one autograd node (the fitter evaluates it
    about a hundred times; autograd through :func:`_segment_distance` is about 40 nodes).

    The closest-point parameters ``(s, t)`` minimise ``|r + s d1 - t d2|`` over ``[0, 1]^2``
    (the clamped solution is the exact minimiser), so by Danskin's theorem the distance's gradient
    is that of ``|r + s d1 - t d2|`` at fixed ``(s, t)``: ``u = diff / dist`` on ``r``, ``s u`` on
    ``d1`` and ``-t u`` on ``d2``, where the minimiser is unique; the same as autograd's."""

    @staticmethod
    def forward(ctx, joints, pair_weights, limit, scale):
        x = torch.einsum("pvj,bjk->vkbp", pair_weights, joints)          # (3, 3, B, P)
        s, t = _closest_params(x)
        diff = x[2] + s * x[0] - t * x[1]                                 # (3, B, P)
        dist = ((diff * diff).sum(0) + 1e-12).sqrt()
        over = torch.relu(limit - dist) / scale
        ctx.save_for_backward(pair_weights, s, t, diff * ((-2.0 / scale) * over / dist))
        return (over * over).sum(-1)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, gE):
        pw, s, t, gdiff = ctx.saved_tensors                               # gdiff: dE/d diff, (3, B, P)
        gd = gdiff * gE[:, None]
        gx = torch.stack([s * gd, -t * gd, gd])                           # (3, 3, B, P)
        return torch.einsum("pvj,vkbp->bjk", pw, gx), None, None, None


@dataclasses.dataclass(frozen=True)
class CapsuleSet:
    """Capsule radii of a batch of shapes.

    Attributes:
        radii: ``(B, C)`` radius of each capsule, metres (``C = 23``, order :data:`CAPSULE_NAMES`).
        slack: ``(B, P)`` overlap each penalised pair already has in the rest pose, metres.
        names: the ``C`` capsule names.
    """

    radii: torch.Tensor
    slack: torch.Tensor
    names: tuple[str, ...] = CAPSULE_NAMES


_INTERNAL_PARTS = ("eye", "mouth", "tongue", "teeth", "cavity")

#: Body-part names (lower case, letters and digits only) -> the capsule kind fitted to their
#: vertices: anny's adapter segmentation and SMPL's usual one. A part's vertices are shared out
#: among the capsules of that kind (and side) by nearest segment.
PART_KIND = {
    **{n: "torso" for n in ("pelvis", "abdomen", "chest", "hips", "spine", "spine1", "spine2")},
    "head": "head",
    **{f"{s}{n}": f"{kind}_{s[0].upper()}" for s in ("left", "right") for kind, names in (
        ("upperarm", ("upperarm", "arm")), ("forearm", ("forearm",)),
        ("hand", ("hand", "handindex1")), ("thigh", ("thigh", "upleg")),
        ("shin", ("shin", "leg")), ("foot", ("foot", "toebase"))) for n in names},
}

#: Radius quantile per capsule kind (default: ``quantile`` of :func:`fit_capsules`). The hand is
#: flat, so the median distance of its vertices overstates its thickness.
KIND_QUANTILE = {"hand": 0.3}


def _part_groups(part_names) -> torch.Tensor:
    """``(P, C)`` bool: the capsules that may own each body part's vertices."""
    allowed = torch.zeros(len(part_names), len(CAPSULE_NAMES), dtype=torch.bool)
    for p, name in enumerate(part_names):
        key = PART_KIND.get("".join(ch for ch in name.lower() if ch.isalnum()))
        if key is None or any(s in name.lower() for s in _INTERNAL_PARTS):
            continue
        kind, _, side = key.partition("_")
        for c, (_n, k, s, _piece) in enumerate(_CAPSULES):
            allowed[p, c] = k == kind and (not side or s == side)
    return allowed


def vertex_owner(body, rest_vertices: torch.Tensor, rest_joints: torch.Tensor,
                 penalty: "CapsulePenalty | None" = None) -> torch.Tensor:
    """The capsule each vertex belongs to.

    By the body's part segmentation when its part names are known (a part's vertices go to the
    nearest capsule of the matching kind and side: torso parts to one of the 4 torso capsules,
    the thigh's to the upper or lower thigh, ...); vertices of other parts (neck, clavicles)
    belong to none. For a model with no known segmentation, every vertex goes to the nearest
    capsule.

    Args:
        body: the body model (``part_names``, ``vertex_part``).
        rest_vertices: ``(B, V, 3)`` rest-pose vertices, metres, model frame.
        rest_joints: ``(B, J, 3)`` rest-pose joints.
        penalty: the body's :class:`CapsulePenalty` (built if not given).

    Returns:
        ``(B, V)`` capsule index per vertex, ``-1`` for none.
    """
    pen = penalty if penalty is not None else CapsulePenalty(body)
    ends = pen.endpoints(rest_joints)
    dist = point_segment_distance(rest_vertices[:, :, None], ends[:, None, :, 0],
                                  ends[:, None, :, 1])
    return _owner(body, dist)


def _owner(body, dist: torch.Tensor) -> torch.Tensor:
    """:func:`vertex_owner` from ``(B, V, C)`` vertex-segment distances."""
    groups = _part_groups(body.part_names).to(dist.device)
    if not groups.any():
        groups = torch.ones(1, dist.shape[-1], dtype=torch.bool, device=dist.device)
        part = torch.zeros(dist.shape[1], dtype=torch.long, device=dist.device)
    else:
        part = body.vertex_part.to(dist.device)
    ok = groups[part]                                                   # (V, C)
    masked = torch.where(ok[None], dist, torch.full_like(dist, float("inf")))
    owner = masked.argmin(-1)
    return torch.where(ok.any(-1)[None], owner, torch.full_like(owner, -1))


class CapsulePenalty(torch.nn.Module):
    """Capsule interpenetration penalty for one rig.

    Args:
        body: a :class:`~smplify.body.base.BodyModel` (only ``joint_names`` is used here; the
            mesh is used by :meth:`fit`).
        scale: overlap that costs 1, metres.

    ``penalty(joints (B, J, 3), capsules)`` -> ``(B,)`` where ``capsules`` is a
    :class:`CapsuleSet` (from :meth:`fit` / :func:`fit_capsules`) or a ``(B, C)`` radius tensor
    (then slack = 0). Batches broadcast (a ``(1, C)`` set serves every row).
    """

    def __init__(self, body, *, scale: float = 0.01) -> None:
        super().__init__()
        # A plain reference, not a sub-module: moving / casting the penalty leaves the model be.
        self.__dict__["body"] = body
        self.names = CAPSULE_NAMES
        self.scale = float(scale)
        self.register_buffer("weights", _endpoint_matrix(body.joint_names))
        pairs = torch.tensor(penalised_pairs(self.names), dtype=torch.long)
        self.register_buffer("pair_a", pairs[:, 0])
        self.register_buffer("pair_b", pairs[:, 1])
        # per pair, the joint weights of d1 = q1 - p1, d2 = q2 - p2 and r = p1 - p2 (the first
        # capsule's segment [p1, q1], the second's [p2, q2]): one product with the joints
        wa, wb = self.weights[pairs[:, 0]], self.weights[pairs[:, 1]]         # (P, 2, J)
        pw = torch.stack([wa[:, 1] - wa[:, 0], wb[:, 1] - wb[:, 0], wa[:, 0] - wb[:, 0]], 1)
        self.register_buffer("pair_weights", pw)                             # (P, 3, J)
        self._cache: dict = {}
        self._limit: tuple | None = None

    @property
    def num_pairs(self) -> int:
        return int(self.pair_a.numel())

    def endpoints(self, joints: torch.Tensor) -> torch.Tensor:
        """Capsule segments from joints: ``(B, J, 3)`` -> ``(B, C, 2, 3)``, metres."""
        check_shape("joints", tuple(joints.shape), (None, self.weights.shape[-1], 3))
        return torch.einsum("cej,bjk->bcek", self.weights.to(joints.dtype), joints)

    def pair_distance(self, joints: torch.Tensor) -> torch.Tensor:
        """Closest distance between the two segments of each penalised pair, ``(B, P)``, metres."""
        check_shape("joints", tuple(joints.shape), (None, self.weights.shape[-1], 3))
        x = torch.einsum("pvj,bjk->vkbp", self.pair_weights.to(joints.dtype), joints)  # (3, 3, B, P)
        return _segment_distance(x)

    def pair_overlap(self, joints: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
        """``r_a + r_b - dist`` per penalised pair, ``(B, P)``, metres (> 0: overlapping)."""
        return radii[:, self.pair_a] + radii[:, self.pair_b] - self.pair_distance(joints)

    def forward(self, joints: torch.Tensor, capsules) -> torch.Tensor:
        """Penalty ``(B,)`` for posed joints ``(B, J, 3)`` (any frame, metres)."""
        lim = self._limit
        if lim is not None and lim[0] is capsules and lim[1] == joints.dtype and lim[2].device == joints.device:
            limit = lim[2]  # the same capsules as last call: their pair limits as they were
        else:
            if isinstance(capsules, CapsuleSet):
                radii, slack = capsules.radii, capsules.slack
            else:
                radii, slack = capsules, None
            radii = radii.to(joints.dtype)
            limit = radii[:, self.pair_a] + radii[:, self.pair_b]
            if slack is not None:
                limit = limit - slack.to(joints.dtype)
            if isinstance(capsules, CapsuleSet) and not limit.requires_grad:
                self._limit = (capsules, joints.dtype, limit)
        if not limit.requires_grad:
            return _PairPenalty.apply(joints, self.pair_weights.to(joints.dtype), limit, self.scale)
        over = limit - self.pair_distance(joints)
        return (torch.relu(over) / self.scale).square().sum(-1)

    def fit(self, shape: torch.Tensor, *, cache: bool = True, **kwargs) -> CapsuleSet:
        """:func:`fit_capsules` for this body, memoised per exact shape when ``cache``."""
        key = (tuple(shape.detach().cpu().flatten().tolist()), tuple(sorted(kwargs.items())))
        if cache and key in self._cache:
            return self._cache[key]
        caps = fit_capsules(self.body, shape, penalty=self, **kwargs)
        if cache:
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = caps
        return caps


def fit_capsules(body, shape: torch.Tensor, *, quantile: float = 0.4, chunk: int = 16,
                 penalty: CapsulePenalty | None = None) -> CapsuleSet:
    """Fit capsule radii to the body's rest mesh for each shape (no gradient).

    Each mesh vertex belongs to a capsule by the body's part segmentation
    (:func:`vertex_owner`; anny: upper arm, forearm, hand, thigh, shin, foot, head, and pelvis +
    abdomen + chest for the 4 torso capsules); for a model without a known segmentation, to the
    nearest capsule. A capsule's radius is the ``quantile`` of its vertices' distances to its
    segment (:data:`KIND_QUANTILE` overrides it per kind).

    Args:
        body: the :class:`~smplify.body.base.BodyModel`.
        shape: ``(B, S)`` shape parameters.
        quantile: which quantile of the distances is the radius (0.4: the capsule surface runs
            a little inside the skin, so surfaces in contact in natural poses, e.g. an arm
            resting on the belly, barely overlap; 0.5 would be the median).
        chunk: shapes per body forward pass (memory: chunk x V x 23 floats).

    Returns:
        :class:`CapsuleSet` with ``(B, 23)`` radii and ``(B, P)`` rest-pose pair slack.
    """
    pen = penalty if penalty is not None else CapsulePenalty(body)
    check_shape("shape", tuple(shape.shape), (None, body.num_shape))
    q = torch.tensor([KIND_QUANTILE.get(k, quantile) for k in CAPSULE_KINDS])
    radii, slack = [], []
    with torch.no_grad():
        for s in shape.split(chunk):
            params = body.zero_params(s.shape[0], device=s.device)
            out = body(params["pose"], s, params["global_orient"], params["transl"],
                       vertices=True)
            ends = pen.endpoints(out.joints)  # (b, C, 2, 3)
            dist = point_segment_distance(out.vertices[:, :, None], ends[:, None, :, 0],
                                          ends[:, None, :, 1])  # (b, V, C)
            r = _owner_quantile(dist, _owner(body, dist), q.to(dist))
            radii.append(r)
            slack.append(torch.relu(pen.pair_overlap(out.joints, r)))
    return CapsuleSet(radii=torch.cat(radii), slack=torch.cat(slack))


def _owner_quantile(dist: torch.Tensor, owner: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """``(b, C)`` quantile ``q (C,)`` of each capsule's own vertices' distances (2 cm if none)."""
    mine = owner[..., None] == torch.arange(dist.shape[-1], device=owner.device)
    vals = torch.where(mine, dist, torch.full_like(dist, float("nan"))).transpose(1, 2)
    r = torch.stack([torch.nanquantile(vals[:, c], float(q[c]), dim=-1)
                     for c in range(vals.shape[1])], -1)
    return torch.nan_to_num(r, nan=0.02)
