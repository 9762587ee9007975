"""A weak prior on anny's face units (no training data).

ARKit-style face units are weights in ``[0, 1]`` (0 neutral, 1 the full expression), each
moving its own part of the face. Without data on how people combine them, the prior only says
that an expression is more likely small than large and never outside the units' range:
``E(u) = sum_i u_i^2 + range_weight * sum_i (relu(-u_i)^2 + relu(u_i - 1)^2)``, ``(B,)``.
The fitter weighs it low (its stage weight), so that face keypoints decide the units they see
and the prior only holds the units they do not see (the tongue, the cheeks' puff) at neutral.
Left / right pairs of a unit the keypoints see equally well are tied by ``symmetry`` x the
squared difference, off unless asked.
"""

from __future__ import annotations

import torch

__all__ = ["FacePrior"]


class FacePrior(torch.nn.Module):
    """``E(face_units (B, E)) -> (B,)``; ``names`` the units' names (for the left/right pairs)."""

    def __init__(self, names: tuple[str, ...], range_weight: float = 100.0) -> None:
        super().__init__()
        self.names = tuple(names)
        self.range_weight = range_weight
        pairs = [(i, self.names.index(n.replace("Left", "Right"))) for i, n in enumerate(self.names)
                 if n.endswith("Left") and n.replace("Left", "Right") in self.names]
        self.register_buffer("left", torch.tensor([a for a, _ in pairs], dtype=torch.long), persistent=False)
        self.register_buffer("right", torch.tensor([b for _, b in pairs], dtype=torch.long), persistent=False)

    def forward(self, u: torch.Tensor, symmetry: float = 0.0) -> torch.Tensor:
        e = (u * u).sum(-1) + self.range_weight * (torch.relu(-u) ** 2 + torch.relu(u - 1.0) ** 2).sum(-1)
        if symmetry:
            e = e + symmetry * ((u[:, self.left] - u[:, self.right]) ** 2).sum(-1)
        return e
