"""Each elbow's and knee's bending (hinge) axis and natural-flexion sign, derived from the rig.

Nothing here is a per-model magic axis. For each hinge joint (elbow, knee) we take from the
body model's rest pose (default shape, ``global_orient = 0``, model frame: ``+y`` up, ``+z`` the
direction the body faces, ``+x`` its left):

- ``u``: the upper limb direction (parent joint -> hinge joint) and ``d``: the lower limb direction
  (hinge joint -> its child), from the rest joint positions;
- ``f``: the anatomical direction natural flexion moves the lower limb towards: elbows flex
  forward (the hand comes up in front of the body, ``+z``), knees flex backward (the heel goes
  toward the buttock, ``-z``);
- the axis ``n = normalize(d x f)`` (positive rotation about ``n`` swings ``d`` toward ``f``), or,
  when the rest limb is already bent by more than ``plane_min_deg`` roughly *in the natural
  direction* (its plane normal within about 37 degrees of ``d x f``), the normal of the rig's own
  bending plane ``normalize(u x d)``;
- the rest flexion angle, the signed angle from ``u`` to ``d`` about ``n`` (anny's rest A-pose has
  the elbows bent by about 40 degrees, SMPL's T-pose has straight limbs).

The axis is then expressed in the frame in which the joint's pose parameter is written (each
adapter has its own: SMPL's joint frames are world-aligned at rest, anny's may be bone-aligned),
without knowing the adapter's internals: rotating the pose parameter about a unit vector ``a`` by a
small angle moves the child joint by ``(R a) x d`` for the joint's unknown rest frame ``R``; we
measure that linear map (the Jacobian of the child position w.r.t. the pose parameter at rest) and
solve for the ``a`` that moves the child like a rotation about ``n`` (least squares; the twist
about ``d`` is unobservable and, since ``n`` is perpendicular to ``d``, not needed).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from smplify.errors import ConfigError

__all__ = [
    "HINGE_JOINT_NAMES",
    "HingeAxis",
    "find_hinge_joints",
    "hinge_axes_from_rest",
    "derive_hinge_axes",
]

#: Candidate joint names of each hinge, first match wins: anny ``cmu_mb`` rig, SMPL family.
HINGE_JOINT_NAMES: dict[str, tuple[str, ...]] = {
    "left_elbow": ("LeftForeArm", "left_elbow"),
    "right_elbow": ("RightForeArm", "right_elbow"),
    "left_knee": ("LeftLeg", "left_knee"),
    "right_knee": ("RightLeg", "right_knee"),
}

#: Model-frame direction natural flexion swings the lower limb towards (``+z`` = facing).
FLEXION_DIRECTION: dict[str, tuple[float, float, float]] = {
    "elbow": (0.0, 0.0, 1.0),
    "knee": (0.0, 0.0, -1.0),
}


@dataclasses.dataclass(frozen=True)
class HingeAxis:
    """One hinge joint's bending axis.

    Attributes:
        hinge: ``"left_elbow"``, ``"right_elbow"``, ``"left_knee"`` or ``"right_knee"``.
        joint_name: the rig's name of the joint (e.g. ``"LeftForeArm"``).
        joint_index: its index in ``joint_names``; its pose row is ``joint_index - 1``.
        child_index: the joint at the far end of the lower limb (wrist / ankle).
        axis_model: ``(3,)`` unit bending axis in the model frame; a positive rotation about it
            is natural flexion.
        axis_param: ``(3,)`` the same axis in the joint's pose-parameter frame.
        rest_flexion: flexion of the rest pose, radians (0 = straight limb, > 0 = naturally bent).
        from_plane: True when the axis is the rig's own rest bending plane, False when it is
            ``d x f`` (straight or oddly bent rest limb).
    """

    hinge: str
    joint_name: str
    joint_index: int
    child_index: int
    axis_model: np.ndarray
    axis_param: np.ndarray
    rest_flexion: float
    from_plane: bool


def _main_child(parents: np.ndarray, j: int) -> int:
    """The child of ``j`` with the largest subtree (the limb continues through it)."""
    parents = np.asarray(parents)
    children = [int(c) for c in np.nonzero(parents == j)[0]]
    if not children:
        raise ConfigError(f"hinge joint {j} has no child joint; cannot derive its lower limb")

    def size(c: int) -> int:
        return 1 + sum(size(int(g)) for g in np.nonzero(parents == c)[0])

    return max(children, key=size)


def find_hinge_joints(joint_names, parents) -> dict[str, tuple[int, int, int]]:
    """Locate the four hinges by name.

    Args:
        joint_names: the rig's ``J`` joint names.
        parents: ``(J,)`` parent indices.

    Returns:
        ``{hinge: (parent_index, joint_index, child_index)}`` for the four hinges.

    Raises:
        ConfigError: a hinge is not found under any known name.
    """
    names = list(joint_names)
    found = {}
    for hinge, candidates in HINGE_JOINT_NAMES.items():
        hit = next((c for c in candidates if c in names), None)
        if hit is None:
            raise ConfigError(
                f"no joint named any of {candidates} for the {hinge} in this rig "
                f"(joints: {names[:8]}...); add the rig's name to "
                "smplify.priors.rig_axes.HINGE_JOINT_NAMES"
            )
        j = names.index(hit)
        found[hinge] = (int(parents[j]), j, _main_child(parents, j))
    return found


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def hinge_axes_from_rest(rest_joints, joint_names, parents, *, plane_min_deg: float = 10.0,
                         plane_agree: float = 0.8):
    """Model-frame hinge axes from rest joint positions (no pose-parameter frame).

    Args:
        rest_joints: ``(J, 3)`` rest joint positions, metres, model frame.
        joint_names, parents: the rig.
        plane_min_deg: rest bends larger than this (in the natural direction) define the axis...
        plane_agree: ...if the plane normal is within ``acos(plane_agree)`` of ``d x f``.

    Returns:
        ``{hinge: (axis_model (3,), rest_flexion rad, from_plane, parent, joint, child)}``.
    """
    x = np.asarray(rest_joints, dtype=np.float64)
    out = {}
    for hinge, (p, j, c) in find_hinge_joints(joint_names, parents).items():
        u, d = _unit(x[j] - x[p]), _unit(x[c] - x[j])
        f = np.asarray(FLEXION_DIRECTION[hinge.split("_")[1]])
        n_face = _unit(np.cross(d, f))
        plane = np.cross(u, d)
        bend = math.degrees(math.atan2(np.linalg.norm(plane), float(u @ d)))
        from_plane = bend > plane_min_deg and float(_unit(plane) @ n_face) > plane_agree
        n = _unit(plane) if from_plane else n_face
        rest_flexion = math.atan2(float(np.cross(u, d) @ n), float(u @ d))
        out[hinge] = (n, rest_flexion, from_plane, p, j, c)
    return out


def derive_hinge_axes(body, *, plane_min_deg: float = 10.0) -> tuple[HingeAxis, ...]:
    """Derive the four hinge axes of ``body`` (a :class:`smplify.body.base.BodyModel`).

    Runs the model once at rest (default shape) and takes the Jacobian of each hinge's child joint
    position w.r.t. the hinge's pose parameter to express the axis in the pose-parameter frame.

    Returns:
        ``(left_elbow, right_elbow, left_knee, right_knee)`` :class:`HingeAxis` records.
    """
    params = body.zero_params(1)
    with torch.no_grad():
        rest = body(**params).joints[0].double().cpu().numpy()
    model_axes = hinge_axes_from_rest(rest, body.joint_names, body.parents,
                                      plane_min_deg=plane_min_deg)
    axes = []
    for hinge, (n, rest_flexion, from_plane, _p, j, c) in model_axes.items():
        pose0 = params["pose"]

        def child_pos(r, j=j, c=c):
            pose = pose0.clone()
            pose[0, j - 1] = r
            out = body(pose, params["shape"], params["global_orient"], params["transl"])
            return out.joints[0, c]

        r0 = torch.zeros(3, dtype=pose0.dtype, device=pose0.device)
        jac = torch.autograd.functional.jacobian(child_pos, r0).double().cpu().numpy()  # (3, 3)
        d = rest[c] - rest[j]
        # The twist about d is unobservable: cut that (numerically ~0) singular value.
        a, *_ = np.linalg.lstsq(jac, np.cross(n, d), rcond=1e-3)
        if not np.isfinite(a).all() or abs(np.linalg.norm(a) - 1.0) > 0.2:
            raise ConfigError(
                f"{body.name}: the pose parameter of {body.joint_names[j]} does not rotate its "
                "child joint like a rotation about the joint; cannot derive its bending axis"
            )
        axes.append(HingeAxis(hinge=hinge, joint_name=body.joint_names[j], joint_index=j,
                              child_index=c, axis_model=n, axis_param=_unit(a),
                              rest_flexion=rest_flexion, from_plane=from_plane))
    return tuple(axes)
