"""The parameter blocks of bodies with fingers and a face, beyond the body's four.

- **Sub-blocks**: ``hand_pose``, the rows of ``pose`` of the hand bones
  (:attr:`~smplify.body.anny_hands_face.AnnyHandsFace.hand_joint_names`) and of the wrists
  they hang from. A stage that frees ``hand_pose`` but not ``pose`` moves the hands alone
  (``StageConfig.optimize``).
- **Scales** (a diagonal preconditioner): the batched L-BFGS starts every problem with one scalar
  curvature for all its variables. A finger bone moves its keypoints a few centimetres per
  radian where a shoulder moves them half a metre, and a face unit moves its points a few
  millimetres: their curvatures are 100-1000x smaller than the body's (measured on a synthetic
  fit: pose rows median 6,100, finger rows 14, face units 3.4), and L-BFGS with a short memory
  barely moves them in a stage's iterations (a synthetic hand, 30 iterations: 25 degrees of
  finger error left, 17 after 200). The optimiser therefore sees ``raw = value / scale`` for
  them, with ``OptimizerConfig.finger_scale`` and ``face_unit_scale``; the body's variables
  keep scale 1 (body-only fits are unchanged).
"""

from __future__ import annotations

import torch

__all__ = ["block_scales", "sub_blocks", "hand_rows"]


def hand_rows(body, wrists: bool = False) -> list[int]:
    """Rows of ``pose`` (``(J-1, 3)``) of ``body``'s hand bones (and, with ``wrists``, of the bones
    they hang from: the wrists); ``[]`` for a body without them."""
    hands = getattr(body, "hand_joint_names", None)
    if not hands:
        return []
    names = list(body.joint_names[1:])
    bones = [n for side in hands.values() for n in side if n in names]
    rows = [names.index(n) for n in bones]
    if wrists:
        parents = {int(body.parents[r + 1]) - 1 for r in rows}
        rows = sorted(set(rows) | {p for p in parents if p >= 0 and names[p] not in bones})
    return rows


def sub_blocks(body) -> dict[str, tuple[str, torch.Tensor]]:
    """Block -> ``(sub-block name, rows)`` of the sub-blocks ``body`` has (``pose`` ->
    ``hand_pose``: the hand bones and the wrists)."""
    rows = hand_rows(body, wrists=True)
    return {"pose": ("hand_pose", torch.tensor(rows, dtype=torch.long))} if rows else {}


def block_scales(body, cfg) -> dict[str, torch.Tensor]:
    """Block name -> scale broadcasting against one problem's block (``pose``: ``(J-1, 1)``;
    ``face_units``: ``(E,)``), only for blocks with a scale other than 1."""
    oc = cfg.optimizer
    out = {}
    rows = hand_rows(body)
    if rows and oc.finger_scale != 1.0:
        s = torch.ones(len(body.joint_names) - 1, 1)
        s[rows] = oc.finger_scale
        out["pose"] = s
    if getattr(body, "face_unit_names", None) and oc.face_unit_scale != 1.0:
        out["face_units"] = torch.full((len(body.face_unit_names),), float(oc.face_unit_scale))
    return out
