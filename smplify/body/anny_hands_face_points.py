"""Keypoints of the hands-face anny (:mod:`smplify.body.anny_hands_face`): definitions and tables.

A keypoint is a weighted sum of *terms*: ``v:<name>`` a vertex regressor (a fixed mix of rest
mesh vertices, skinned), ``joint:<Bone>`` a bone's head, ``tail:<Bone>`` a bone's tail (both
rigid with their bone).

- **Body points**: :mod:`smplify.body.anny_keypoints`' definitions and vertex regressors (anny's
  COCO regressor, our head top, eye and mouth corners, the H36M / MPII joint centres), so a body
  keypoint of this model is ``AnnyBody``'s, up to the skinning of head vertices by the jaw.
- **Hand points** (:data:`HAND_BONE_POINTS`, the OpenPose / COCO-WholeBody hand: wrist, then
  per finger 1 = base joint, 2, 3, 4 = tip): joint centres are bone heads, which MakeHuman
  places at its joint cubes: wrist ``LeftHand``; thumb CMC ``LThumb``, MCP ``finger1-2``, IP
  ``finger1-3``; index MCP ``LeftHandFinger1``, PIP ``finger2-2``, DIP ``finger2-3``; middle,
  ring, little ``finger{3,4,5}-{1,2,3}``; each tip the distal bone's tail (the ``finger-F-4``
  cube, just inside the fingertip). BlazePose's knuckles are the index / little MCP and the
  thumb's MCP.
- **Face points**: ``face0`` .. ``face67`` (COCO-WholeBody / 300-W) and ``mp_face0`` ..
  ``mp_face467`` (mediapipe's face mesh), vertex regressors of the shipped table
  (:mod:`smplify.body.anny_face_table`); the pupils of ``body25_hands_face`` are the eyeball
  bones' tails (the cornea's front).

A table (:func:`compile_points`) holds, per non-zero ``(keypoint, bone)`` pair, the skinning
weight sum ``a``, the rest point ``p0`` and its shape blendshapes ``pb`` as
:func:`smplify.body.anny_keypoints.compile_layout` does, plus ``rf (E, N * 3)``: how the face
units move the pair's rest point.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["HAND_BONE_POINTS", "hand_joint_names", "vertex_rows", "layout_specs", "compile_points",
           "mesh_rows", "MEDIAPIPE_FACE468"]

FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def _hand_bone_points() -> dict[str, str]:
    out = {}
    for side, s, B, b in (("left", "L", "Left", "L"), ("right", "R", "Right", "R")):
        chains = {"thumb": [f"{b}Thumb", f"finger1-2.{s}", f"finger1-3.{s}"],
                  "index": [f"{B}HandFinger1", f"finger2-2.{s}", f"finger2-3.{s}"]}
        for f, k in (("middle", 3), ("ring", 4), ("pinky", 5)):
            chains[f] = [f"finger{k}-{i}.{s}" for i in (1, 2, 3)]
        for finger, bones in chains.items():
            for i, bone in enumerate(bones, start=1):
                out[f"{side}_{finger}{i}"] = f"joint:{bone}"
            out[f"{side}_{finger}4"] = f"tail:{bones[-1]}"
    return out


#: hand point name -> its bone term.
HAND_BONE_POINTS: dict[str, str] = _hand_bone_points()

#: Joint names of mediapipe's 468-point face mesh, in its index order.
MEDIAPIPE_FACE468 = tuple(f"mp_face{i}" for i in range(468))


def hand_joint_names(joint_names: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """Per side, the 16 bones that pose a hand: the thumb's, index's and palm's ``cmu_mb`` bones
    then the 13 added finger bones (the wrist, ``LeftHand``, belongs to the body)."""
    out = {}
    for side, s, B, b in (("left", "L", "Left", "L"), ("right", "R", "Right", "R")):
        out[side] = (f"{b}Thumb", f"{B}FingerBase", f"{B}HandFinger1") + tuple(
            n for n in joint_names if n.startswith("finger") and n.endswith(f".{s}"))
    return out


def vertex_rows(base: dict, joint_names: tuple[str, ...]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Vertex regressors by name -> ``(vertex indices, weights)``: the ``cmu_mb`` cache's (its
    hand-point mixes left out: the bones give those points here) and the face table's."""
    from smplify.body.anny_face_table import face_rows

    out = {}
    rows = base["bank_rows"].double().numpy()
    for name, row in zip(base["bank_vreg"], rows):
        if name in HAND_BONE_POINTS:
            continue
        nz = np.nonzero(row)[0]
        out[name] = (nz, row[nz])
    out.update(face_rows(rows.shape[1]))
    return out


def _translate(expr, vrows) -> tuple[tuple[str, float], ...] | None:
    """An ``anny_keypoints`` expression in this model's terms (``None`` if a term is missing)."""
    out = []
    for n, w in expr:
        if n in HAND_BONE_POINTS:
            out.append((HAND_BONE_POINTS[n], w))
        elif n.startswith(("joint:", "tail:")):
            out.append((n, w))
        elif n in vrows:
            out.append((f"v:{n}", w))
        else:
            return None
    return tuple(out)


def layout_specs(vrows: dict) -> dict[str, list]:
    """Layout name -> per-joint term expressions (``None``: not regressed): every layout of
    ``AnnyBody`` (its definitions), with face points where it has none, and the layouts with
    hands or face it lacks (``body25_hands_face``, ``mediapipe_face468`` and BlazePose's with
    hands and / or the face mesh, what ``BlazePoseDetector(hands=..., face=...)`` gives)."""
    from smplify.body.anny_keypoints import all_layout_specs, layout_spec
    from smplify.keypoints.layouts import get_layout

    specs = dict(all_layout_specs())
    for name in ("body25_hands_face", "mediapipe_face468", "blazepose33_hands", "blazepose33_face468",
                 "blazepose33_hands_face468"):
        specs[name] = layout_spec(get_layout(name).joints, True)
    return {name: [_translate(e, vrows) if e is not None else _point(jn, vrows)
                   for jn, e in zip(get_layout(name).joints, spec)]
            for name, spec in specs.items()}


def _point(name: str, vrows: dict) -> tuple[tuple[str, float], ...] | None:
    """A point no ``anny_keypoints`` layout defines: a face point or a pupil."""
    if name in vrows:
        return ((f"v:{name}", 1.0),)
    if name in ("face_left_pupil", "face_right_pupil"):
        return ((f"tail:eye.{'L' if 'left' in name else 'R'}", 1.0),)
    return None


def compile_points(spec: list, vrows: dict, model) -> dict[str, torch.Tensor]:
    """A layout's table (see the module doc): ``bone, kp (N,)``, ``a (N,)``, ``p0 (N, 3)``,
    ``pb (S, N * 3)``, ``rf (E, N * 3)``, ``valid (K,)``; float32 on the model's device.

    Every vertex term's ``(keypoint, vertex, weight)`` is spread over the vertex's bones, the
    ``(keypoint, bone)`` pairs summed by one sparse matrix over the vertices (rest points, shape
    and face-unit blendshapes alike); bone terms add their bone's rest head or tail.
    """
    from scipy.sparse import csr_matrix

    W = model.skin_weights.double().cpu().numpy()
    V, J = W.shape
    X0 = model.template.double().cpu().numpy()
    BS = model.blendshapes.double().cpu().numpy().reshape(-1, V * 3)
    FU = model.face_units_bs.double().cpu().numpy().reshape(-1, V * 3)
    S, E = BS.shape[0], FU.shape[0]
    jidx = {n: i for i, n in enumerate(model.joint_names)}
    kv, bone_terms = [], []
    valid = np.array([e is not None for e in spec])
    for k, expr in enumerate(spec):
        for term, w in expr or ():
            kind, _, n = term.partition(":")
            if kind == "v":
                idx, rw = vrows[n]
                kv.append(np.stack([np.full(len(idx), k), idx, w * rw], 1))
            else:
                bone_terms.append((k, jidx[n], kind, w))
    kvr = np.concatenate(kv) if kv else np.zeros((0, 3))
    kk, vv, rr = kvr[:, 0].astype(np.int64), kvr[:, 1].astype(np.int64), kvr[:, 2]
    nzv, nzj = np.nonzero(W[vv] > 0)                       # each term's vertex's bones
    k_all, j_all, v_all, c_all = kk[nzv], nzj, vv[nzv], rr[nzv] * W[vv[nzv], nzj]
    keys = np.unique(np.concatenate([k_all * J + j_all, [k * J + j for k, j, _, _ in bone_terms]]).astype(np.int64))
    inv = np.searchsorted(keys, k_all * J + j_all)
    n = len(keys)
    M = csr_matrix((c_all, (inv, v_all)), shape=(n, V))
    a = np.asarray(M.sum(1)).ravel()
    p0 = M @ X0
    by_vertex = lambda B: B.reshape(-1, V, 3).transpose(1, 0, 2).reshape(V, -1)  # noqa: E731  (V, S*3)
    pb = (M @ by_vertex(BS)).reshape(n, S, 3).transpose(1, 0, 2).copy()
    rf = (M @ by_vertex(FU)).reshape(n, E, 3).transpose(1, 0, 2).copy()
    ends = {"joint": (model.heads, model.heads_bs), "tail": (model.tails, model.tails_bs)}
    for k, j, kind, w in bone_terms:
        i = np.searchsorted(keys, k * J + j)
        rest, rest_bs = ends[kind]
        a[i] += w
        p0[i] += w * rest[j].double().cpu().numpy()
        pb[:, i] += w * rest_bs.double().cpu().numpy().reshape(S, J, 3)[:, j]
    dev, dt = model.template.device, model.template.dtype
    t = lambda x: torch.as_tensor(np.ascontiguousarray(x), dtype=dt, device=dev)  # noqa: E731
    return {
        "kp": torch.as_tensor(keys // J, dtype=torch.long, device=dev),
        "bone": torch.as_tensor(keys % J, dtype=torch.long, device=dev),
        "a": t(a), "p0": t(p0), "pb": t(pb.reshape(S, n * 3)), "rf": t(rf.reshape(E, n * 3)),
        "valid": torch.as_tensor(valid, device=dev),
    }


def mesh_rows(spec: list, vrows: dict, joint_names, V: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(K, V)`` vertex weights and ``(K, J)`` bone-head weights of a layout (the slow path;
    tail terms are left out)."""
    rows = torch.zeros(len(spec), V, dtype=torch.float64)
    mj = torch.zeros(len(spec), len(joint_names), dtype=torch.float64)
    jidx = {n: i for i, n in enumerate(joint_names)}
    for k, expr in enumerate(spec):
        for term, w in expr or ():
            kind, _, n = term.partition(":")
            if kind == "v":
                idx, rw = vrows[n]
                rows[k].index_put_((torch.from_numpy(idx),), w * torch.from_numpy(rw), accumulate=True)
            elif kind == "joint":
                mj[k, jidx[n]] += w
    return rows, mj
