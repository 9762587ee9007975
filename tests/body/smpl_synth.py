"""Generate SMPL-family model files for the tests: official keys and layouts, synthetic content.

No real SMPL file is used or shipped. The generated body is a tube-per-bone stick figure in
SMPL's native frame (+y up, facing +z, +x = the body's left), with the official kinematic trees
written out here independently of the library, smooth skinning weights, a joint regressor whose
rows average a ring of vertices around each joint, random shape and pose blend shapes, and (for
the official vertex counts) the well-known landmark vertices placed on the face, feet and tips.

Writers: ``.npz`` (plain arrays) and a Python-2-style ``.pkl`` whose arrays are chumpy-like
``Ch`` objects and whose ``J_regressor`` is a SciPy ``csc_matrix``, with the module names of the
Python 2 era (``numpy.core.multiarray``, ``scipy.sparse.csc``, ``copy_reg``, ``__builtin__``).
"""

from __future__ import annotations

import contextlib
import io
import pickle
import sys
import types

import numpy as np
import scipy.sparse as sp

SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
# Left-side joint rest positions (x > 0 is the body's left), SMPL native frame, metres.
_BODY = {
    0: (0.0, -0.22, 0.02), 1: (0.06, -0.31, 0.01), 3: (0.0, -0.11, -0.01), 4: (0.10, -0.69, 0.01),
    6: (0.0, 0.02, 0.01), 7: (0.09, -1.09, -0.03), 9: (0.0, 0.07, 0.03), 10: (0.11, -1.15, 0.09),
    12: (0.0, 0.29, 0.0), 13: (0.08, 0.20, 0.0), 15: (0.0, 0.38, 0.05), 16: (0.18, 0.23, -0.01),
    18: (0.44, 0.21, -0.03), 20: (0.70, 0.22, -0.03), 22: (0.78, 0.21, -0.04),
}
_MIRROR = {2: 1, 5: 4, 8: 7, 11: 10, 14: 13, 17: 16, 19: 18, 21: 20, 23: 22}
_FINGERS = ("index", "middle", "pinky", "ring", "thumb")  # the files' finger order
LANDMARKS = {
    6890: {"nose": 332, "right_eye": 6260, "left_eye": 2800, "right_ear": 4071, "left_ear": 583,
           "left_big_toe": 3216, "left_small_toe": 3226, "left_heel": 3387, "right_big_toe": 6617,
           "right_small_toe": 6624, "right_heel": 6787, "left_thumb4": 2746, "left_index4": 2319,
           "left_middle4": 2445, "left_ring4": 2556, "left_pinky4": 2673, "right_thumb4": 6191,
           "right_index4": 5782, "right_middle4": 5905, "right_ring4": 6016, "right_pinky4": 6133},
    10475: {"nose": 9120, "right_eye": 9929, "left_eye": 9448, "right_ear": 616, "left_ear": 6,
            "left_big_toe": 5770, "left_small_toe": 5780, "left_heel": 8846, "right_big_toe": 8463,
            "right_small_toe": 8474, "right_heel": 8635, "left_thumb4": 5361, "left_index4": 4933,
            "left_middle4": 5058, "left_ring4": 5169, "left_pinky4": 5286, "right_thumb4": 8079,
            "right_index4": 7669, "right_middle4": 7794, "right_ring4": 7905, "right_pinky4": 8022},
}


def parents_for(kind: str) -> list[int]:
    parents = SMPL_PARENTS[:22]
    if kind == "smpl":
        return parents + [20, 21]
    if kind == "smplx":
        parents = parents + [15, 15, 15]
    for wrist in (20, 21):
        for _ in range(5):  # index, middle, pinky, ring, thumb; 3 joints each
            base = len(parents)
            parents += [wrist, base, base + 1]
    return parents


def joint_positions(kind: str) -> np.ndarray:
    pos = {j: np.array(p) for j, p in _BODY.items()}
    for r, l in _MIRROR.items():
        pos[r] = pos[l] * np.array([-1.0, 1.0, 1.0])
    out = [pos[j] for j in range(22)]
    if kind == "smpl":
        return np.array(out + [pos[22], pos[23]])
    if kind == "smplx":
        out += [np.array([0.0, 0.35, 0.08]), np.array([0.03, 0.45, 0.10]), np.array([-0.03, 0.45, 0.10])]
    for sign, wrist in ((1.0, 20), (-1.0, 21)):
        for f, z in enumerate((0.03, 0.01, -0.03, -0.01, 0.05)):  # index middle pinky ring thumb
            for i in range(3):
                out.append(pos[wrist] + np.array([sign * (0.05 + 0.025 * i), -0.005 * f, z]))
    return np.array(out)


def make_model(kind: str = "smpl", num_verts: int = 300, num_betas: int = 10, seed: int = 0,
               posedir_scale: float = 2e-3) -> dict[str, np.ndarray]:
    """Arrays with the official keys and shapes: v_template, shapedirs, posedirs, J_regressor
    (dense), weights, kintree_table (root parent 2**32-1, like the pickles), f."""
    rng = np.random.default_rng(seed)
    parents = parents_for(kind)
    joints = joint_positions(kind)
    nj = len(parents)
    children = {j: [c for c in range(nj) if parents[c] == j] for j in range(nj)}
    ends = []
    for j in range(nj):
        if children[j]:
            ends.append(joints[children[j]].mean(axis=0) if j == 0 else joints[children[j][0]])
        else:
            direction = {15: (0, 0.2, 0), 10: (0, 0, 0.08), 11: (0, 0, 0.08)}.get(j)
            if direction is None:
                side = np.sign(joints[j, 0]) or 1.0
                direction = (0.02 * side, 0, 0) if j >= 22 else (0.01, 0.01, 0.01)
            ends.append(joints[j] + np.array(direction))
    lengths = np.array([np.linalg.norm(e - p) + 0.02 for e, p in zip(ends, joints)])
    n_around = 8 if num_verts >= 2000 else 4 if num_verts >= 250 else 3
    density = num_verts / (n_around * lengths.sum() * 1.3)
    verts, wts, rings0, faces = [], [], {}, []
    for j in range(nj):
        n_rings = max(2, int(lengths[j] * density))
        radius = 0.06 if j in (0, 3, 6, 9) else 0.012 if j >= 22 else 0.04
        axis = ends[j] - joints[j]
        axis = axis / (np.linalg.norm(axis) + 1e-12)
        u = np.cross(axis, [0.3, 0.5, 0.8])
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        for r, t in enumerate(np.linspace(0.0, 1.0, n_rings)):
            centre = joints[j] + t * (ends[j] - joints[j])
            start = len(verts)
            if r == 0:
                rings0[j] = list(range(start, start + n_around))
            for a in range(n_around):
                ang = 2 * np.pi * a / n_around
                verts.append(centre + radius * (np.cos(ang) * u + np.sin(ang) * v))
                w = np.zeros(nj)
                if parents[j] >= 0 and t < 0.3:
                    w[parents[j]] = 0.5 * (1 - t / 0.3)
                w[j] += 1 - w[parents[j]] if parents[j] >= 0 else 1.0
                wts.append(w)
            if r:
                for a in range(n_around):
                    p0, p1 = start - n_around + a, start - n_around + (a + 1) % n_around
                    q0, q1 = start + a, start + (a + 1) % n_around
                    faces += [(p0, p1, q1), (p0, q1, q0)]
    if len(verts) > num_verts:
        raise ValueError(f"{num_verts} vertices are too few for {nj} joints")
    while len(verts) < num_verts:  # pad with jittered copies of random vertices
        k = int(rng.integers(len(wts)))
        verts.append(verts[k] + rng.normal(0, 0.003, 3))
        wts.append(wts[k])
    vt = np.array(verts)
    weights = np.array(wts)
    _place_landmarks(kind, vt, weights, joints, num_verts)
    jreg = np.zeros((nj, num_verts))
    moved = set(LANDMARKS.get(num_verts, {}).values())  # landmarks were moved: keep them out
    for j in range(nj):
        ring = [k for k in rings0[j] if k not in moved]
        jreg[j, ring] = 1.0 / len(ring)
    shapedirs = np.einsum("vk,skc->vcs", vt, rng.normal(0, 0.03, (num_betas, 3, 3)))
    shapedirs += rng.normal(0, 0.002, shapedirs.shape)
    posedirs = rng.normal(0, posedir_scale, (num_verts, 3, 9 * (nj - 1)))
    kintree = np.array([[2**32 - 1] + parents[1:], list(range(nj))], dtype=np.int64)
    return {"v_template": vt, "shapedirs": shapedirs, "posedirs": posedirs, "J_regressor": jreg,
            "weights": weights, "kintree_table": kintree, "f": np.array(faces, dtype=np.uint32)}


def _place_landmarks(kind, vt, weights, joints, num_verts):
    table = LANDMARKS.get(num_verts)
    if not table:
        return
    head, lfoot, lank = joints[15], joints[10], joints[7]
    spots = {"nose": (head + [0, 0.04, 0.11], 15), "left_eye": (head + [0.03, 0.07, 0.09], 15),
             "left_ear": (head + [0.075, 0.05, 0.0], 15),
             "left_big_toe": (lfoot + [0.0, -0.03, 0.08], 10),
             "left_small_toe": (lfoot + [0.04, -0.03, 0.06], 10),
             "left_heel": (lank + [0.0, -0.07, -0.05], 7)}
    first = 22 if kind == "smplh" else 25  # first left finger joint
    for side, sign, hand in (("left", 1.0, first), ("right", -1.0, first + 15)):
        for f, finger in enumerate(_FINGERS):
            last = hand + 3 * f + 2  # the finger's 3rd joint
            if kind == "smpl":  # SMPL has no finger joints: the tips follow the hand joint
                last = 22 if side == "left" else 23
            spots[f"{side}_{finger}4"] = (joints[last] + [sign * 0.02, 0, 0], last)
    for name, (p, j) in list(spots.items()):
        if name.startswith("left_") and not name.endswith("4"):
            mirror_j = {15: 15, 10: 11, 7: 8}[j]
            spots["right_" + name[5:]] = (p * np.array([-1.0, 1, 1]), mirror_j)
    for name, (p, j) in spots.items():
        k = table[name]
        vt[k] = p
        weights[k] = 0.0
        weights[k, j] = 1.0


def write_npz(path, arrays) -> None:
    out = dict(arrays)
    out["kintree_table"] = out["kintree_table"].astype(np.int64)
    out["kintree_table"][0, 0] = -1
    np.savez(path, **out)


class _Ch:
    """Stands for chumpy.ch.Ch while pickling; its state is what chumpy pickles."""

    def __init__(self, x):
        self.x = x

    def __getstate__(self):
        return {"x": self.x, "_dirty_vars": set(), "_itr": None, "_depends_on_deps": {},
                "_make_dense": False, "_make_sparse": False}


class _Py2Pickler(pickle.Pickler):
    """Arrays pickled the way Python 2 wrote them (raw data as text, decoded with latin-1)."""

    def reducer_override(self, obj):
        if type(obj) is np.ndarray:
            fn, args, state = np.ndarray.__reduce__(obj)
            return fn, (args[0], args[1], "b"), state[:4] + (state[4].decode("latin1"),)
        return NotImplemented


@contextlib.contextmanager
def fake_chumpy():
    """Register ``chumpy`` / ``chumpy.ch`` in ``sys.modules`` while pickling, then remove them."""
    saved = {m: sys.modules.get(m) for m in ("chumpy", "chumpy.ch")}
    pkg, mod = types.ModuleType("chumpy"), types.ModuleType("chumpy.ch")
    _Ch.__module__, _Ch.__qualname__, _Ch.__name__ = "chumpy.ch", "Ch", "Ch"
    mod.Ch = _Ch
    pkg.ch = mod
    sys.modules.update({"chumpy": pkg, "chumpy.ch": mod})
    try:
        yield _Ch
    finally:
        for m, old in saved.items():
            if old is None:
                sys.modules.pop(m, None)
            else:
                sys.modules[m] = old


def pickle_bytes(arrays, protocol: int = 2) -> bytes:
    """The model as an official-style pickle: Ch arrays, csc J_regressor, Python 2 names."""
    with fake_chumpy() as ch:
        data = {k: ch(v) for k, v in arrays.items() if k in ("v_template", "shapedirs", "posedirs", "weights")}
        data.update(J_regressor=sp.csc_matrix(arrays["J_regressor"]), kintree_table=arrays["kintree_table"],
                    f=arrays["f"], J=ch(arrays["J_regressor"] @ arrays["v_template"]),
                    bs_style="lbs", bs_type="lrotmin", vert_sym_idxs=np.arange(len(arrays["v_template"])))
        buf = io.BytesIO()
        # protocols 0-2: arrays as Python 2 wrote them; 4-5: as current NumPy does (_frombuffer)
        (_Py2Pickler if protocol <= 2 else pickle.Pickler)(buf, protocol=protocol).dump(data)
    raw = buf.getvalue()
    if protocol <= 2:  # GLOBAL opcodes are plain text lines: use the Python 2 era module names
        for new, old in ((b"numpy._core.multiarray\n", b"numpy.core.multiarray\n"),
                         (b"scipy.sparse._csc\n", b"scipy.sparse.csc\n")):
            raw = raw.replace(new, old)
    return raw


def write_pkl(path, arrays, protocol: int = 2) -> None:
    path.write_bytes(pickle_bytes(arrays, protocol))
