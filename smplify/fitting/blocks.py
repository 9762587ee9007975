"""The parameter blocks of bodies with fingers and a face, beyond the body's four.

- **Sub-blocks**: ``hand_pose``, the rows of ``pose`` of the hand bones
  (:attr:`~smplify.body.anny_hands_face.AnnyHandsFace.hand_joint_names`) and of the wrists
  they hang from; ``head_pose``, the rows of the head and the neck bones it hangs from
  (:data:`HEAD_BONES`, bodies with face units). A stage that frees a sub-block but not ``pose``
  moves those bones alone (``StageConfig.optimize``). The face stage frees ``head_pose`` with the
  face units: the head the body's search leaves is a few degrees and millimetres off, and with
  it held the face units take up the difference (synthetic faces at 1-1.5 m, face units fitted
  by least squares on the fitted body: Pearson r 0.66 with the head held, 0.76 with these rows
  free, 0.85 on the true body; bench_face_oracle.py).
- **Scales** (a diagonal preconditioner): the batched L-BFGS starts every problem with one scalar
  curvature for all its variables. A finger bone moves its keypoints a few centimetres per
  radian where a shoulder moves them half a metre, and a face unit moves its points a few
  millimetres: their curvatures are 100-1000x smaller than the body's (measured on a synthetic
  fit: pose rows median 6,100, finger rows 14, face units 3.4), and L-BFGS with a short memory
  barely moves them in a stage's iterations (a synthetic hand, 30 iterations: 25 degrees of
  finger error left, 17 after 200). The optimiser therefore sees ``raw = value / scale`` for
  them, with ``OptimizerConfig.finger_scale`` and ``face_unit_scale``; the body's variables
  keep scale 1 (body-only fits are unchanged). ``OptimizerConfig.shape_scale`` does the same for the
  shape (1 for images; a scan registration raises it: a shape unit moves the surface a few
  centimetres where a shoulder's radian moves it half a metre, and at scale 1 anny's local
  proportions stayed within 0.1 of 0 on the scan benchmark's subjects, whose truth spans +-0.7). One scale serves all face units: the face
  prior's curvature (weight 1) outweighs their data's, so they differ little among themselves
  (a scale per unit from its largest vertex displacement, ``jawOpen`` 39 mm against
  ``browInnerUp`` 5 mm, fitted worse: synthetic faces at 1-1.5 m, r 0.60 against 0.66).
"""

from __future__ import annotations

import torch

__all__ = ["HEAD_BONES", "block_scales", "sub_blocks", "hand_rows", "head_rows"]

#: The bones of ``head_pose``: the head and the neck it hangs from (``cmu_mb`` names).
HEAD_BONES = ("Neck", "Neck1", "Head")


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


def head_rows(body) -> list[int]:
    """Rows of ``pose`` of :data:`HEAD_BONES` for a body with face units; ``[]`` otherwise."""
    if not getattr(body, "face_unit_names", None):
        return []
    names = list(body.joint_names[1:])
    return [names.index(n) for n in HEAD_BONES if n in names]


def sub_blocks(body) -> dict[str, tuple[tuple[str, torch.Tensor], ...]]:
    """Block -> its sub-blocks ``((name, rows), ...)`` that ``body`` has (``pose`` ->
    ``hand_pose``: the hand bones and the wrists; ``head_pose``: the head and neck)."""
    subs = tuple((name, torch.tensor(rows, dtype=torch.long))
                 for name, rows in (("hand_pose", hand_rows(body, wrists=True)), ("head_pose", head_rows(body)))
                 if rows)
    return {"pose": subs} if subs else {}


def block_scales(body, cfg) -> dict[str, torch.Tensor]:
    """Block name -> scale broadcasting against one problem's block (``pose``: ``(J-1, 1)``;
    ``shape``: ``(S,)``; ``face_units``: ``(E,)``), only for blocks with a scale other than 1."""
    oc = cfg.optimizer
    out = {}
    rows = hand_rows(body)
    if rows and oc.finger_scale != 1.0:
        s = torch.ones(len(body.joint_names) - 1, 1)
        s[rows] = oc.finger_scale
        out["pose"] = s
    if oc.shape_scale != 1.0:
        out["shape"] = torch.full((len(body.shape_names),), float(oc.shape_scale))
    if getattr(body, "face_unit_names", None) and oc.face_unit_scale != 1.0:
        out["face_units"] = torch.full((len(body.face_unit_names),), float(oc.face_unit_scale))
    return out
