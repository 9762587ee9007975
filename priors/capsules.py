"""Capsule interpenetration penalty (SMPLify's body-part capsules), pure torch, CPU and GPU.

The body is approximated by 15 capsules (2 torso halves, head, and per side upper arm, forearm,
hand, thigh, shin, foot). Each capsule's segment runs along bones: its two endpoints are fixed
linear combinations of joint (bone head) positions (:data:`CAPSULE_SPECS`, one table per rig
family, anny ``cmu_mb`` and SMPL/SMPL+H/SMPL-X), so they follow the posed skeleton from
``BodyModel.forward(...).joints`` alone. Leaf parts (head, hands, feet) extend their last bone by
a fixed fraction. Radii are fitted to the body's own mesh per shape by :func:`fit_capsules`.

Pairs that may touch are not penalised: capsules of one limb, a torso half and the upper arm of
its side, the torsos and the thighs, the torsos and the head, the two torso halves
(:func:`penalised_pairs`; 84 of the 105 pairs remain, e.g. forearm vs torso, hand vs thigh, left
vs right leg, arm vs head). The penalty is a squared hinge of the capsules' overlap,

    E = sum_pairs (relu(r_a + r_b - dist(seg_a, seg_b) - slack_ab) / scale)^2,

with ``dist`` the exact segment-segment distance (C1 almost everywhere) and ``slack_ab`` the overlap
the pair already has in the rest pose of that shape (so the rest pose costs 0 for every shape,
e.g. heavy bodies whose thighs touch).
"""

from __future__ import annotations

import dataclasses

import torch

from smplify.errors import ConfigError, check_shape

__all__ = [
    "CAPSULE_SPECS",
    "CapsuleSet",
    "CapsulePenalty",
    "fit_capsules",
    "penalised_pairs",
    "part_capsule_index",
    "vertex_owner",
    "point_segment_distance",
    "segment_segment_distance",
]

def _mirror(spec: dict, pairs: tuple[tuple[str, str], ...]) -> dict:
    """Add the right-side capsules by renaming the left-side joint names."""
    out = dict(spec)
    for name, (a, b) in spec.items():
        if name.endswith("_L"):
            def swap(ends):
                res = {}
                for k, w in ends.items():
                    for left, right in pairs:
                        k = k.replace(left, right)
                    res[k] = w
                return res
            out[name[:-2] + "_R"] = (swap(a), swap(b))
    return out


# Each capsule: (endpoint A, endpoint B), each {joint name: weight} (weights sum to 1). A joint
# name "a|b" takes the first of the alternatives present in the rig.
_ANNY_LEFT = {
    "torso_L": ({"Hips": 0.5, "LeftUpLeg": 0.5}, {"Spine1": 0.5, "LeftArm": 0.5}),
    "head": ({"Head": 1.0}, {"Head": 2.0, "Neck": -1.0}),
    "upperarm_L": ({"LeftArm": 1.0}, {"LeftForeArm": 1.0}),
    "forearm_L": ({"LeftForeArm": 1.0}, {"LeftHand": 1.0}),
    "hand_L": ({"LeftHand": 1.0}, {"LeftHand": -0.6, "LeftHandFinger1": 1.6}),
    "thigh_L": ({"LeftUpLeg": 1.0}, {"LeftLeg": 1.0}),
    "shin_L": ({"LeftLeg": 1.0}, {"LeftFoot": 1.0}),
    "foot_L": ({"LeftFoot": 1.0}, {"LeftFoot": -0.4, "LeftToeBase": 1.4}),
}
_SMPL_LEFT = {
    "torso_L": ({"pelvis": 0.5, "left_hip": 0.5}, {"spine3": 0.5, "left_shoulder": 0.5}),
    "head": ({"head": 1.0}, {"head": 2.0, "neck": -1.0}),
    "upperarm_L": ({"left_shoulder": 1.0}, {"left_elbow": 1.0}),
    "forearm_L": ({"left_elbow": 1.0}, {"left_wrist": 1.0}),
    "hand_L": ({"left_wrist": 1.0}, {"left_wrist": -0.5, "left_hand|left_middle1": 1.5}),
    "thigh_L": ({"left_hip": 1.0}, {"left_knee": 1.0}),
    "shin_L": ({"left_knee": 1.0}, {"left_ankle": 1.0}),
    "foot_L": ({"left_ankle": 1.0}, {"left_ankle": -0.3, "left_foot": 1.3}),
}

#: Capsule endpoint tables per rig family, keyed by a joint name that identifies the family.
CAPSULE_SPECS: dict[str, dict] = {
    "LeftForeArm": _mirror(_ANNY_LEFT, (("Left", "Right"),)),
    "left_elbow": _mirror(_SMPL_LEFT, (("left_", "right_"),)),
}
CAPSULE_NAMES = ("torso_L", "torso_R", "head", "upperarm_L", "forearm_L", "hand_L", "upperarm_R",
                 "forearm_R", "hand_R", "thigh_L", "shin_L", "foot_L", "thigh_R", "shin_R",
                 "foot_R")


def penalised_pairs(names=CAPSULE_NAMES) -> tuple[tuple[int, int], ...]:
    """The capsule pairs that may not overlap (index pairs into ``names``).

    Excluded (allowed to touch): two capsules of the same limb (upper arm, forearm, hand of one
    side; thigh, shin, foot of one side), a torso half and the upper arm of its side, any torso
    half and any thigh, the torso halves and the head, the two torso halves.
    """
    def group(n):
        base, _, side = n.partition("_")
        limb = {"upperarm": "arm", "forearm": "arm", "hand": "arm",
                "thigh": "leg", "shin": "leg", "foot": "leg"}.get(base, base)
        return base, limb, side

    pairs = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            (bi, li, si), (bj, lj, sj) = group(names[i]), group(names[j])
            kinds = {bi, bj}
            if li == lj and si == sj:  # same limb, or the two torso halves / head
                continue
            if li == lj == "torso":
                continue
            if "torso" in kinds and ("head" in kinds or "thigh" in kinds):
                continue
            if kinds == {"torso", "upperarm"} and si == sj:
                continue
            pairs.append((i, j))
    return tuple(pairs)


def _endpoint_matrix(joint_names, dtype=torch.float32) -> torch.Tensor:
    """``(C, 2, J)`` weights so that ``endpoints = W @ joints`` for this rig."""
    names = list(joint_names)
    spec = next((s for key, s in CAPSULE_SPECS.items() if key in names), None)
    if spec is None:
        raise ConfigError(
            f"no capsule table for a rig with joints {names[:6]}...; add one to "
            "smplify.priors.capsules.CAPSULE_SPECS")
    w = torch.zeros(len(CAPSULE_NAMES), 2, len(names), dtype=dtype)
    for c, cname in enumerate(CAPSULE_NAMES):
        for e, ends in enumerate(spec[cname]):
            for key, weight in ends.items():
                hit = next((k for k in key.split("|") if k in names), None)
                if hit is None:
                    raise ConfigError(f"capsule {cname}: the rig has no joint named {key!r}")
                w[c, e, names.index(hit)] += weight
    return w


def point_segment_distance(x: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance of points to segments: ``x (..., 3)``, ``a, b (..., 3)`` broadcast -> ``(...)``, m."""
    ab = b - a
    t = (((x - a) * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
    diff = x - (a + t[..., None] * ab)
    return ((diff * diff).sum(-1) + 1e-12).sqrt()


def segment_segment_distance(p1, q1, p2, q2) -> torch.Tensor:
    """Closest distance between segments ``[p1, q1]`` and ``[p2, q2]``, each ``(..., 3)``, m.

    Clamped closest-point parameters (s on the first, t on the second, in ``[0, 1]``); parallel
    segments take ``s = 0``. Continuous, and differentiable wherever the closest pair is unique.
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = (d1 * d1).sum(-1).clamp_min(1e-12)
    e = (d2 * d2).sum(-1).clamp_min(1e-12)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    denom = a * e - b * b
    parallel = denom <= 1e-9 * a * e
    s = torch.where(parallel, torch.zeros_like(a),
                    (b * f - c * e) / torch.where(parallel, torch.ones_like(denom), denom))
    s = s.clamp(0.0, 1.0)
    t = ((b * s + f) / e).clamp(0.0, 1.0)
    s = ((b * t - c) / a).clamp(0.0, 1.0)
    diff = (p1 + s[..., None] * d1) - (p2 + t[..., None] * d2)
    return ((diff * diff).sum(-1) + 1e-12).sqrt()


@dataclasses.dataclass(frozen=True)
class CapsuleSet:
    """Capsule radii of a batch of shapes.

    Attributes:
        radii: ``(B, C)`` radius of each capsule, metres (``C = 15``, order :data:`CAPSULE_NAMES`).
        slack: ``(B, P)`` overlap each penalised pair already has in the rest pose, metres.
        names: the ``C`` capsule names.
    """

    radii: torch.Tensor
    slack: torch.Tensor
    names: tuple[str, ...] = CAPSULE_NAMES


_INTERNAL_PARTS = ("eye", "mouth", "tongue", "teeth", "cavity")

#: Body-part names (lower case, letters and digits only) whose vertices a capsule is fitted to;
#: anny's adapter segmentation and SMPL's usual one. Torso vertices go to the half of their side.
PART_CAPSULE = {
    **{n: "torso" for n in ("pelvis", "abdomen", "chest", "hips", "spine", "spine1", "spine2")},
    "head": "head",
    **{f"{s}{n}": f"{c}_{s[0].upper()}" for s in ("left", "right") for c, names in (
        ("upperarm", ("upperarm", "arm")), ("forearm", ("forearm",)),
        ("hand", ("hand", "handindex1")), ("thigh", ("thigh", "upleg")),
        ("shin", ("shin", "leg")), ("foot", ("foot", "toebase"))) for n in names},
}


def part_capsule_index(part_names) -> torch.Tensor:
    """``(P,)`` capsule index of each body part (-1: none, -2: torso, split by side)."""
    idx = []
    for name in part_names:
        key = "".join(ch for ch in name.lower() if ch.isalnum())
        cap = PART_CAPSULE.get(key)
        idx.append(-1 if cap is None else (-2 if cap == "torso" else CAPSULE_NAMES.index(cap)))
    return torch.tensor(idx, dtype=torch.long)


def vertex_owner(body, rest_vertices: torch.Tensor) -> torch.Tensor | None:
    """Capsule owning each vertex by the body's part segmentation, or ``None`` if it has none
    we know.

    Args:
        body: the body model (``part_names``, ``vertex_part``).
        rest_vertices: ``(B, V, 3)`` rest-pose vertices, model frame (``+x`` = body's left).

    Returns:
        ``(B, V)`` capsule index per vertex, ``-1`` for parts no capsule stands for (neck,
        clavicles, eyes...).
    """
    table = part_capsule_index(body.part_names).to(rest_vertices.device)
    if not (table >= 0).any():
        return None
    owner = table[body.vertex_part.to(rest_vertices.device)].expand(rest_vertices.shape[:2])
    torso = torch.where(rest_vertices[..., 0] >= 0, CAPSULE_NAMES.index("torso_L"),
                        CAPSULE_NAMES.index("torso_R"))
    return torch.where(owner == -2, torso, owner)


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
        self._cache: dict = {}

    @property
    def num_pairs(self) -> int:
        return int(self.pair_a.numel())

    def endpoints(self, joints: torch.Tensor) -> torch.Tensor:
        """Capsule segments from joints: ``(B, J, 3)`` -> ``(B, C, 2, 3)``, metres."""
        check_shape("joints", tuple(joints.shape), (None, self.weights.shape[-1], 3))
        return torch.einsum("cej,bjk->bcek", self.weights.to(joints.dtype), joints)

    def pair_overlap(self, joints: torch.Tensor, radii: torch.Tensor) -> torch.Tensor:
        """``r_a + r_b - dist`` per penalised pair, ``(B, P)``, metres (> 0: overlapping)."""
        ends = self.endpoints(joints)
        ea, eb = ends[:, self.pair_a], ends[:, self.pair_b]
        dist = segment_segment_distance(ea[..., 0, :], ea[..., 1, :], eb[..., 0, :], eb[..., 1, :])
        return radii[:, self.pair_a] + radii[:, self.pair_b] - dist

    def forward(self, joints: torch.Tensor, capsules) -> torch.Tensor:
        """Penalty ``(B,)`` for posed joints ``(B, J, 3)`` (any frame, metres)."""
        if isinstance(capsules, CapsuleSet):
            radii, slack = capsules.radii, capsules.slack
        else:
            radii, slack = capsules, None
        radii = radii.to(joints.dtype)
        over = self.pair_overlap(joints, radii)
        if slack is not None:
            over = over - slack.to(joints.dtype)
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


def fit_capsules(body, shape: torch.Tensor, *, quantile: float = 0.5, chunk: int = 16,
                 penalty: CapsulePenalty | None = None) -> CapsuleSet:
    """Fit capsule radii to the body's rest mesh for each shape (no gradient).

    Each mesh vertex belongs to a capsule by the body's part segmentation
    (:func:`vertex_owner`; anny: upper arm, forearm, hand, thigh, shin, foot, head, and pelvis +
    abdomen + chest split left/right for the torso halves); for a model without a known
    segmentation, to the capsule whose surface is nearest (internal eye/mouth parts excluded).
    A capsule's radius is the ``quantile`` of its vertices' distances to its segment.

    Args:
        body: the :class:`~smplify.body.base.BodyModel`.
        shape: ``(B, S)`` shape parameters.
        quantile: which quantile of the distances is the radius (0.5: median, the capsule
            surface runs through the middle of the skin's bumps).
        chunk: shapes per body forward pass (memory: chunk x V x 15 floats).

    Returns:
        :class:`CapsuleSet` with ``(B, 15)`` radii and ``(B, 84)`` rest-pose pair slack.
    """
    pen = penalty if penalty is not None else CapsulePenalty(body)
    check_shape("shape", tuple(shape.shape), (None, body.num_shape))
    keep = torch.ones(body.num_vertices, dtype=torch.bool)
    for p, pname in enumerate(body.part_names):
        if any(s in pname.lower() for s in _INTERNAL_PARTS):
            keep &= body.vertex_part.cpu() != p
    radii, slack = [], []
    with torch.no_grad():
        for s in shape.split(chunk):
            params = body.zero_params(s.shape[0], device=s.device)
            out = body(params["pose"], s, params["global_orient"], params["transl"],
                       vertices=True)
            ends = pen.endpoints(out.joints)  # (b, C, 2, 3)
            dist = point_segment_distance(out.vertices[:, :, None], ends[:, None, :, 0],
                                          ends[:, None, :, 1])  # (b, V, C)
            owner = vertex_owner(body, out.vertices)
            if owner is None:  # no known segmentation: nearest capsule surface
                owner = dist.argmin(-1)
                for _ in range(2):
                    r = _owner_quantile(dist, owner, quantile)
                    owner = (dist - r[:, None]).argmin(-1)
            owner = torch.where(keep.to(owner.device), owner, torch.full_like(owner, -1))
            r = _owner_quantile(dist, owner, quantile)
            radii.append(r)
            slack.append(torch.relu(pen.pair_overlap(out.joints, r)))
    return CapsuleSet(radii=torch.cat(radii), slack=torch.cat(slack))


def _owner_quantile(dist: torch.Tensor, owner: torch.Tensor, q: float) -> torch.Tensor:
    """``(b, C)`` quantile of each capsule's own vertices' distances (2 cm if it has none)."""
    mine = owner[..., None] == torch.arange(dist.shape[-1], device=owner.device)
    vals = torch.where(mine, dist, torch.full_like(dist, float("nan")))
    r = torch.nanquantile(vals.transpose(1, 2), q, dim=-1)
    return torch.nan_to_num(r, nan=0.02)
