"""Finger priors from published anatomical ranges (no training data): joint limits and the
coupling of distal to proximal flexion, for the hands-face anny (``"anny-hands-face"``).

Each finger bone's pose (axis-angle, model axes, parent frame) is read in the bone's own rest
axes (:meth:`~smplify.body.anny_model.AnnyBody.rest_bone_frames`): ``x`` the flexion axis (a
positive rotation curls the finger towards the palm, as knees and elbows flex about ``+x`` in
anny's rig), ``z`` ab/adduction, ``y`` the twist about the bone. For the moderate angles of a
hand, the axis-angle components are these three angles.

**Limits** (degrees; a soft hinge outside them, :data:`LIMITS_DEG`):

- finger MCP flexion -30 .. 90, ab/adduction +-25; PIP flexion 0 .. 100; DIP flexion -10 .. 90;
  PIP and DIP ab/adduction +-8 (hinges); twist +-10 everywhere. American Academy of Orthopaedic
  Surgeons, *Joint Motion: Method of Measuring and Recording* (1965): MCP 0-90 flexion with up
  to 45 hyperextension, PIP 0-100, DIP 0-90 with 10 hyperextension; the MCP abduction range as
  in Hume et al., "Functional range of motion of the joints of the hand", J. Hand Surg. 15A
  (1990) 240-243.
- thumb CMC (``LThumb``) flexion -20 .. 50, ab/adduction +-40; MCP flexion -10 .. 60; IP
  flexion -20 .. 80 (AAOS: thumb MCP 0-50, IP 0-80 with 20 hyperextension; the CMC as
  palmar/radial abduction ranges of the same tables, widened by 10 for the rig's axes).
- the palm bone (``LeftFingerBase``) and the metacarpals it stands for move little: +-15 on
  every axis.

**Coupling**: DIP flexion = 2/3 of PIP flexion for the four fingers (Rijpkema and Girard,
"Computer animation of knowledge-based human grasping", SIGGRAPH 1991; Lin, Wu and Huang,
"Modeling the constraints of human hand motion", HUMO 2000), a quadratic penalty on the
difference.

**Hinges**: the PIP, DIP and thumb IP joints are hinges (flexion only; their ab/adduction is
passive laxity, AAOS 1965), and no finger joint turns about its own bone's axis actively. Hand
keypoints (joint centres and tips) do not see a phalanx's twist at all, and a hinge's
ab/adduction only as a sideways shift of a few pixels, so without a pull these axes take up the
points' noise: :meth:`HandPrior.hinge`, the squared twist of every bone and the squared
ab/adduction of the hinges, pulls them to 0 (within the limits; the limits stay the walls).
Synthetic hands at 2-3 m with 1.5 px noise, the body at the truth, fingers fitted by least
squares: 15.0 degrees of finger error with limits + coupling, 12.1 with the twist pull, 9.5
with twist and hinge ab/adduction (docs/tuning.md).

All energies are ``(B,)``, in radians squared, summed over both hands.
"""

from __future__ import annotations

import math

import torch

__all__ = ["LIMITS_DEG", "HandPrior", "DIP_PIP_RATIO"]

DIP_PIP_RATIO = 2.0 / 3.0
_FINGER_MCP = ((-30, 90), (-10, 10), (-25, 25))     # (flexion x, twist y, ab/adduction z)
_HINGE_PIP = ((0, 100), (-10, 10), (-8, 8))
_HINGE_DIP = ((-10, 90), (-10, 10), (-8, 8))
_THUMB_CMC = ((-20, 50), (-10, 10), (-40, 40))
_THUMB_MCP = ((-10, 60), (-10, 10), (-15, 15))
_THUMB_IP = ((-20, 80), (-10, 10), (-8, 8))
_PALM = ((-15, 15), (-15, 15), (-15, 15))


def _limits() -> dict[str, tuple]:
    out = {}
    for s, B, b in (("L", "Left", "L"), ("R", "Right", "R")):
        out[f"{b}Thumb"], out[f"finger1-2.{s}"], out[f"finger1-3.{s}"] = _THUMB_CMC, _THUMB_MCP, _THUMB_IP
        out[f"{B}FingerBase"] = _PALM
        out[f"{B}HandFinger1"], out[f"finger2-2.{s}"], out[f"finger2-3.{s}"] = _FINGER_MCP, _HINGE_PIP, _HINGE_DIP
        for f in (3, 4, 5):
            out[f"finger{f}-1.{s}"], out[f"finger{f}-2.{s}"], out[f"finger{f}-3.{s}"] = \
                _FINGER_MCP, _HINGE_PIP, _HINGE_DIP
    return out


#: bone -> ((flex lo, hi), (twist lo, hi), (abduction lo, hi)), degrees, in bone-local x, y, z.
LIMITS_DEG: dict[str, tuple] = _limits()


def _pip_dip_pairs() -> list[tuple[str, str]]:
    return [(f"finger{f}-2.{s}", f"finger{f}-3.{s}") for s in ("L", "R") for f in (2, 3, 4, 5)]


class HandPrior(torch.nn.Module):
    """Finger joint limits and DIP-PIP coupling for a body with :attr:`hand_joint_names`.

    Args:
        body: the hands-face model (its joint names and rest bone frames at its default shape).
    """

    def __init__(self, body) -> None:
        super().__init__()
        names = [n for n in LIMITS_DEG if n in body.joint_names]
        rows = [body.joint_index(n) - 1 for n in names]
        with torch.no_grad():
            frames = body.rest_bone_frames(body.shape_default[None].float())[0, 1:]
        lim = torch.tensor([LIMITS_DEG[n] for n in names], dtype=torch.float32) * (math.pi / 180)
        self.register_buffer("rows", torch.tensor(rows), persistent=False)
        self.register_buffer("frames_t", frames[rows].transpose(-1, -2).contiguous(), persistent=False)
        self.register_buffer("lo", lim[..., 0], persistent=False)
        self.register_buffer("hi", lim[..., 1], persistent=False)
        pos = {n: i for i, n in enumerate(names)}
        pairs = [(pos[p], pos[d]) for p, d in _pip_dip_pairs() if p in pos and d in pos]
        self.register_buffer("pip", torch.tensor([p for p, _ in pairs]), persistent=False)
        self.register_buffer("dip", torch.tensor([d for _, d in pairs]), persistent=False)
        hinge = torch.zeros(len(names), 3)
        hinge[:, 1] = 1.0  # twist, every bone
        hinge[:, 2] = torch.tensor([LIMITS_DEG[n] in (_HINGE_PIP, _HINGE_DIP, _THUMB_IP) for n in names], dtype=torch.float32)
        self.register_buffer("hinge_mask", hinge, persistent=False)
        self.joint_names = tuple(names)

    def curled(self, pose: torch.Tensor, flex_deg: float) -> torch.Tensor:
        """``pose`` ``(B, J-1, 3)`` with ``flex_deg`` of flexion at every finger MCP and PIP and the
        thumb's MCP and IP, the DIPs at :data:`DIP_PIP_RATIO` of it; the other axes of those bones,
        and the palm and the thumb's CMC, as ``pose`` has them."""
        kinds = [LIMITS_DEG[n] for n in self.joint_names]
        f = torch.tensor([1.0 if k in (_FINGER_MCP, _HINGE_PIP, _THUMB_MCP, _THUMB_IP) else
                          DIP_PIP_RATIO if k == _HINGE_DIP else 0.0 for k in kinds], dtype=pose.dtype)
        local = self.local(pose)
        local[..., 0] = torch.where(f > 0, f * math.radians(flex_deg), local[..., 0])
        out = pose.clone()
        out[:, self.rows] = (self.frames_t.transpose(-1, -2).to(pose.dtype) @ local.unsqueeze(-1)).squeeze(-1)
        return out

    def local(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B, N, 3)`` the finger bones' rotations in their own axes (flexion, twist, abduction)."""
        p = pose.index_select(1, self.rows)
        return (self.frames_t.to(p.dtype) @ p.unsqueeze(-1)).squeeze(-1)

    def limits(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B,)`` soft joint limits: squared excess over :data:`LIMITS_DEG` (radians^2)."""
        q = self.local(pose)
        lo, hi = self.lo.to(q.dtype), self.hi.to(q.dtype)
        return (torch.relu(lo - q) ** 2 + torch.relu(q - hi) ** 2).sum((1, 2))

    def coupling(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B,)`` squared difference of DIP flexion from :data:`DIP_PIP_RATIO` x PIP flexion."""
        q = self.local(pose)[..., 0]
        return ((q[:, self.dip] - DIP_PIP_RATIO * q[:, self.pip]) ** 2).sum(1)

    def hinge(self, pose: torch.Tensor) -> torch.Tensor:
        """``(B,)`` squared twist of every finger bone plus squared ab/adduction of the hinge
        joints (PIP, DIP, thumb IP), radians^2."""
        q = self.local(pose)
        return (q * q * self.hinge_mask.to(q.dtype)).sum((1, 2))

    def forward(self, pose: torch.Tensor, limits: float = 1.0, coupling: float = 1.0,
                hinge: float = 0.0) -> torch.Tensor:
        """``(B,)`` ``limits * limits(pose) + coupling * coupling(pose) + hinge * hinge(pose)``;
        ``pose (B, J-1, 3)``."""
        e = limits * self.limits(pose) + coupling * self.coupling(pose)
        return e + hinge * self.hinge(pose) if hinge else e
