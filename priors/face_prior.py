"""A weak prior on anny's face units (no training data).

ARKit-style face units are weights in ``[0, 1]`` (0 neutral, 1 the full expression), each
moving its own part of the face. Without data on how people combine them, the prior only says
that an expression is more likely small than large and never outside the units' range:
``E(u) = l2 * sum_i u_i^2 + held_weight * sum_{i held} u_i^2 + range_weight * sum_i (relu(-u_i)^2
+ relu(u_i - 1)^2)``, ``(B,)``.
The fitter weighs it low (its stage weight), so that face keypoints decide the units they see
and the prior only holds the units they do not see (the tongue, the cheeks' puff) at neutral.
The range wall does more than the L2 pull: synthetic faces at 2-3 m, 1.5 px noise, face units
fitted by least squares on the true body: Pearson r 0.52 without the wall, 0.71 with it.

**Held units** (:data:`SHOWN_UNITS` are the others): 2D face points cannot tell them, so they are
held at neutral (``held_weight``) rather than left to take up noise and the head's error. Per
unit, the least-squares standard error of a unit from 468 points with 1.5 px of noise on a
~70 px face (2-3 m, all 52 free; a unit drawn from 0..0.8 has a spread of 0.26): the eyes' gaze
(``eyeLook*``, 0.9-2.6: the mesh has no iris), ``tongueOut`` (no point on it),
``jawForward/Left/Right`` (0.7-1.0), ``mouthClose`` (0.16, but it undoes ``jawOpen``: with both
free they trade, jawOpen's r 0.66 in the fitter against 0.98 with the true body),
``mouthDimple*`` (1.1), ``mouthPress*`` (0.6-0.7), ``mouthShrugLower`` (0.8), ``mouthUpperUp*``
(0.5), ``eyeSquint*`` (0.5), the cheeks and the nose (``cheek*``, ``noseSneer*``, outside the
jaw / eyes / brows / mouth a 2D face is judged on), ``mouthLeft/Right`` and ``mouthRollUpper``,
``mouthLowerDown*`` (moved by ``jawOpen``'s lips as well).

Left / right pairs of a unit the keypoints see equally well are tied by ``symmetry`` x the
squared difference, off unless asked.
"""

from __future__ import annotations

import torch

__all__ = ["FacePrior", "SHOWN_UNITS"]

#: The units a 2D face shows, fitted from face keypoints: the jaw, eyes, brows and mouth (the
#: others are held at neutral, see the module doc).
SHOWN_UNITS = ("jawOpen", "eyeBlinkLeft", "eyeBlinkRight", "eyeWideLeft", "eyeWideRight",
               "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
               "mouthSmileLeft", "mouthSmileRight", "mouthFunnel", "mouthPucker", "mouthStretchLeft",
               "mouthStretchRight", "mouthFrownLeft", "mouthFrownRight", "mouthRollLower", "mouthShrugUpper")


class FacePrior(torch.nn.Module):
    """``E(face_units (B, E)) -> (B,)``; ``names`` the units' names (for the left/right pairs);
    ``shown``: the fitted units (the others held; ``None``: none held)."""

    def __init__(self, names: tuple[str, ...], range_weight: float = 100.0, l2: float = 1.0,
                 shown: tuple[str, ...] | None = SHOWN_UNITS, held_weight: float = 100.0) -> None:
        super().__init__()
        self.names = tuple(names)
        self.range_weight = range_weight
        w = torch.full((len(self.names),), float(l2))
        if shown is not None:
            w = torch.tensor([float(l2) if n in shown else float(held_weight) for n in self.names])
        self.register_buffer("l2_weights", w, persistent=False)
        pairs = [(i, self.names.index(n.replace("Left", "Right"))) for i, n in enumerate(self.names)
                 if n.endswith("Left") and n.replace("Left", "Right") in self.names]
        self.register_buffer("left", torch.tensor([a for a, _ in pairs], dtype=torch.long), persistent=False)
        self.register_buffer("right", torch.tensor([b for _, b in pairs], dtype=torch.long), persistent=False)

    def forward(self, u: torch.Tensor, symmetry: float = 0.0) -> torch.Tensor:
        e = (self.l2_weights * u * u).sum(-1) + self.range_weight * (torch.relu(-u) ** 2 + torch.relu(u - 1.0) ** 2).sum(-1)
        if symmetry:
            e = e + symmetry * ((u[:, self.left] - u[:, self.right]) ** 2).sum(-1)
        return e
