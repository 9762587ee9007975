"""Build and load the finger / face additions to the anny ``cmu_mb`` cache (the hands-face rig).

The hands-face rig (:mod:`smplify.body.anny_hands_face`) is the 31 bones of ``cmu_mb`` (the
skeleton the shipped pose priors are for, unchanged and in the same order) plus 29 bones taken
from anny's 163-bone MakeHuman ``default`` rig, whose joints sit on the same MakeHuman joint
cubes (``rig.default.json`` / ``rig.cmu_mb.json`` in anny's data):

- per hand, 13 finger bones, so that every finger has three phalanges. ``cmu_mb`` already has
  the thumb's metacarpal (``LThumb`` = ``finger1-1.L``), the index metacarpal
  (``LeftFingerBase`` = ``metacarpal1.L``, which here carries the whole palm) and the index's
  proximal phalanx (``LeftHandFinger1`` = ``finger2-1.L``); added are the thumb's proximal and
  distal phalanges (``finger1-2``, ``finger1-3``), the index's middle and distal ones
  (``finger2-2``, ``finger2-3``), and the three phalanges of the middle, ring and little fingers
  (``finger3-1`` .. ``finger5-3``, children of ``LeftFingerBase``: the metacarpals of the
  default rig are merged into the palm, they barely move in a real hand);
- the ``jaw`` and the two eyeballs (``eye.L``, ``eye.R``), children of ``Head``.

**Skinning.** A vertex keeps ``cmu_mb``'s weights, except that the weight ``cmu_mb`` gives its
three coarse hand bones (or its ``Head``) is shared out among the finger bones (or head, jaw and
eyes) in the proportions of the ``default`` rig's own weights (``weights.default.json``; the
default rig's face bones under the jaw go to ``jaw``, the other face bones to ``Head``). So
with the fingers, jaw and eyes at rest the mesh is ``cmu_mb``'s wherever the body is posed.

**Joint positions.** A new bone's head or tail is its MakeHuman joint cube's centre, written as a
fixed non-negative mix of the nearest mesh vertices (fitted on the template), so it follows the
shape through the mesh; where ``cmu_mb`` already has the point (``LThumb``'s tail is
``finger1-2``'s head, ...) its exact position is used.

**Face units.** anny's 52 ARKit-style ``faceunits01`` targets (``browDownLeft`` .. ``tongueOut``,
:data:`FACE_UNIT_NAMES`), vertex offsets at full strength in metres, model frame, as anny loads
them (MakeHuman decimetres; MakeHuman's frame is already ours: +y up, +z front, +x left).

Keys of the file (``J = 60`` bones, ``V`` the ``cmu_mb`` cache's vertices, ``S`` its shape
blendshapes, ``E = 52``): ``bone_names``, ``parents (J,)``, ``heads (J, 3)``, ``heads_bs
(S, J, 3)``, ``tails``, ``tails_bs``, ``rolls (J, 3, 3)``, ``skin_weights (V, J)``,
``face_unit_names``, ``face_units (E, V, 3)``, ``meta`` (versions; the ``cmu_mb`` cache's
version it extends).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from smplify.errors import ModelFileError
from smplify.util.atomic import atomic_torch_save

__all__ = ["HF_CACHE_VERSION", "FACE_UNIT_NAMES", "NEW_BONES", "hf_cache_path", "build_hf_cache",
           "load_hf_cache", "ensure_hf_cache"]

HF_CACHE_VERSION = 1

#: anny's face units (``anny.models.facial_actions.FACIAL_ACTION_LABELS``), in its order.
FACE_UNIT_NAMES = (
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "eyeBlinkLeft", "eyeBlinkRight",
    "eyeLookDownLeft", "eyeLookDownRight", "eyeLookInLeft", "eyeLookInRight", "eyeLookOutLeft",
    "eyeLookOutRight", "eyeLookUpLeft", "eyeLookUpRight", "eyeSquintLeft", "eyeSquintRight",
    "eyeWideLeft", "eyeWideRight", "jawForward", "jawLeft", "jawOpen", "jawRight", "mouthClose",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthFrownLeft", "mouthFrownRight", "mouthFunnel",
    "mouthLeft", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthPressLeft", "mouthPressRight",
    "mouthPucker", "mouthRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower",
    "mouthShrugUpper", "mouthSmileLeft", "mouthSmileRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthUpperUpLeft", "mouthUpperUpRight", "noseSneerLeft", "noseSneerRight", "tongueOut",
)


def _new_bones() -> list[tuple[str, str]]:
    """``(name, parent)`` of the bones added to ``cmu_mb``, parents first."""
    out = []
    for s, B, b in (("L", "Left", "L"), ("R", "Right", "R")):
        out += [(f"finger1-2.{s}", f"{b}Thumb"), (f"finger1-3.{s}", f"finger1-2.{s}"),
                (f"finger2-2.{s}", f"{B}HandFinger1"), (f"finger2-3.{s}", f"finger2-2.{s}")]
        for f in (3, 4, 5):
            out += [(f"finger{f}-1.{s}", f"{B}FingerBase"), (f"finger{f}-2.{s}", f"finger{f}-1.{s}"),
                    (f"finger{f}-3.{s}", f"finger{f}-2.{s}")]
    return out + [("jaw", "Head"), ("eye.L", "Head"), ("eye.R", "Head")]


#: ``(name, parent)`` of the 29 bones the hands-face rig adds to ``cmu_mb``'s 31.
NEW_BONES: tuple[tuple[str, str], ...] = tuple(_new_bones())


def _default_to_ours(default_rig: dict) -> dict[str, str]:
    """The ``default`` rig's hand and head bones -> the hands-face bone whose weight they get."""
    m: dict[str, str] = {}
    for s, B, b in (("L", "Left", "L"), ("R", "Right", "R")):
        for k in range(1, 5):
            m[f"metacarpal{k}.{s}"] = f"{B}FingerBase"
        m[f"finger1-1.{s}"] = f"{b}Thumb"
        m[f"finger2-1.{s}"] = f"{B}HandFinger1"
        for name, _ in NEW_BONES:
            if name.endswith(f".{s}") and name.startswith("finger"):
                m[name] = name
    children: dict[str, list[str]] = {}
    for n, bone in default_rig.items():
        children.setdefault(bone["parent"], []).append(n)

    def subtree(n: str) -> list[str]:
        return [n] + [d for c in children.get(n, []) for d in subtree(c)]

    for n in subtree("head"):
        m[n] = "Head"
    for n in subtree("jaw"):
        m[n] = "jaw"
    m["eye.L"], m["eye.R"] = "eye.L", "eye.R"
    return m


def hf_cache_path() -> Path:
    """``$SMPLIFY_CACHE_DIR/anny_hands_face_v<N>.pt`` (beside the ``cmu_mb`` cache)."""
    from smplify.body.anny_cache import cache_dir

    return cache_dir() / f"anny_hands_face_v{HF_CACHE_VERSION}.pt"


def _rig_files(anny_mod) -> tuple[dict, dict]:
    d = Path(anny_mod.__file__).parent / "data/mpfb2/rigs/standard"
    try:
        rig = json.loads((d / "rig.default.json").read_text())
        weights = json.loads((d / "weights.default.json").read_text())["weights"]
    except (OSError, KeyError, ValueError) as e:
        raise ModelFileError(f"anny's default rig files in {d} are unreadable ({e}); reinstall anny") from e
    return rig, weights


def _skin_weights(W: np.ndarray, bones: list[str], rig: dict, wdef: dict, base_to_ours: np.ndarray
                  ) -> np.ndarray:
    """``(V, J)`` hands-face weights: ``cmu_mb``'s, with the coarse hand / head mass shared out
    in the default rig's proportions (see the module doc)."""
    V = W.shape[0]
    ours = {n: i for i, n in enumerate(bones)}
    to = _default_to_ours(rig)
    fine = np.zeros((V, len(bones)))
    for dn, pairs in wdef.items():
        if dn not in to:
            continue
        idx = np.array([p[0] for p in pairs], dtype=np.int64)
        w = np.array([p[1] for p in pairs])
        keep = (idx < len(base_to_ours)) & (base_to_ours[np.minimum(idx, len(base_to_ours) - 1)] >= 0)
        np.add.at(fine[:, ours[to[dn]]], base_to_ours[idx[keep]], w[keep])
    out = np.zeros((V, len(bones)))
    out[:, :W.shape[1]] = W
    groups = [["LThumb", "LeftFingerBase", "LeftHandFinger1"], ["RThumb", "RightFingerBase", "RightHandFinger1"],
              ["Head"]]
    for coarse in groups:
        cj = [ours[n] for n in coarse]
        targets = sorted({ours[v] for v in to.values() if _group_of(v, coarse)})
        mass = W[:, cj].sum(1)
        f = fine[:, targets]
        tot = f.sum(1)
        move = (mass > 0) & (tot > 0)
        out[np.ix_(move, cj)] = 0.0
        out[np.ix_(move, targets)] += mass[move, None] * f[move] / tot[move, None]
    return out


def _group_of(bone: str, coarse: list[str]) -> bool:
    """Whether a hands-face bone takes part of the weight of the ``coarse`` bones."""
    if coarse == ["Head"]:
        return bone in ("Head", "jaw", "eye.L", "eye.R")
    s = "L" if coarse[0].startswith("L") else "R"
    return bone in coarse or (bone.startswith("finger") and bone.endswith(f".{s}"))


def _mix_rows(targets: dict[str, np.ndarray], X0: np.ndarray, cand: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    from smplify.body.anny_keypoints import _mix_of_vertices

    return {n: _mix_of_vertices(p, X0, cand[n]) for n, p in targets.items()}


def _joint_points(rig: dict, cubes: dict, X0: np.ndarray, base0: np.ndarray, base_to_ours: np.ndarray,
                  skin: np.ndarray, W: np.ndarray, bones: list[str]) -> dict[str, tuple[np.ndarray, str]]:
    """For each new bone's head and tail: its template position (model frame) and the vertices
    its mix may use."""
    eye_v = {s: np.nonzero(W[:, bones.index(f"eye.{s}")] > 0.5)[0] for s in ("L", "R")}
    out = {}
    for name, _ in NEW_BONES:
        for end in ("head", "tail"):
            spec = rig[name][end]
            if spec.get("strategy") == "CUBE":
                if spec["cube_name"] not in cubes:
                    raise ModelFileError(f"anny's base mesh lacks the joint cube {spec['cube_name']}")
                p = cubes[spec["cube_name"]]
            elif spec.get("strategy") == "VERTEX":
                p = base0[spec["vertex_index"]]
            else:
                raise ModelFileError(f"unexpected joint strategy for {name} {end}: {spec}")
            cand = eye_v[name[-1]] if name.startswith("eye") else (np.arange(len(X0)) if name == "jaw" else skin)
            out[f"{end}:{name}"] = (p, cand)
    return out


def _face_units(anny_mod, bi: np.ndarray, V: int) -> np.ndarray:
    """``(52, V, 3)`` face-unit offsets, metres, model frame."""
    d = Path(anny_mod.__file__).parent / "data/faceunits01/targets/faceunits"
    base_to_ours = np.full(int(bi.max()) + 1, -1, dtype=np.int64)
    base_to_ours[bi] = np.arange(len(bi))
    out = np.zeros((len(FACE_UNIT_NAMES), V, 3))
    for e, label in enumerate(FACE_UNIT_NAMES):
        try:
            rows = np.loadtxt(d / f"{label}.target", comments="#", ndmin=2)
        except (OSError, ValueError) as exc:
            raise ModelFileError(f"anny's face unit {d / label}.target is unreadable ({exc}); reinstall anny") from exc
        idx = rows[:, 0].astype(np.int64)
        ok = idx < len(base_to_ours)
        idx, off = idx[ok], rows[ok, 1:]
        ok = base_to_ours[idx] >= 0
        out[e, base_to_ours[idx[ok]]] = 0.1 * off[ok]   # MakeHuman decimetres, frame already ours
    return out


def build_hf_cache(path: Path | None = None, *, verbose: bool = True) -> Path:
    """Build the hands-face additions from anny's data and the ``cmu_mb`` cache; returns the path."""
    from smplify.body import anny_cache as ac

    path = Path(path) if path is not None else hf_cache_path()
    t0 = time.perf_counter()
    base = ac.ensure_cache(verbose=verbose)
    anny_mod, model = ac._load_anny(verbose)
    ac._say(f"extracting the hands-face rig -> {path}", verbose)
    R = ac.ANNY_TO_MODEL
    cubes = ac._base_mesh_cubes(anny_mod, model, R)
    if cubes is None:
        raise ModelFileError(f"anny's full base mesh is not in {ac.anny_cache_dir()} (pruned?): delete "
                             f"{ac.cache_path()} and run `smplify cache build`, then build again")
    rig, wdef = _rig_files(anny_mod)
    bi = model.base_mesh_vertex_indices.cpu().numpy()
    base_to_ours = np.full(int(bi.max()) + 1, -1, dtype=np.int64)
    base_to_ours[bi] = np.arange(len(bi))
    X0 = base["template"].double().numpy()
    BS = base["blendshapes"].double().numpy()
    bones = list(base["bone_names"]) + [n for n, _ in NEW_BONES]
    parents = np.concatenate([base["parents"].numpy(), [bones.index(p) for _, p in NEW_BONES]])
    W = _skin_weights(base["skin_weights"].double().numpy(), bones, rig, wdef, base_to_ours)
    # base-mesh positions (vertex strategy) in the model frame: anny's template is ours at bi
    base0 = np.zeros((len(base_to_ours), 3))
    base0[bi] = X0
    pts = _joint_points(rig, cubes, X0, base0, base_to_ours, ac._skin_vertices(anny_mod, model), W, bones)
    rows = _mix_rows({k: p for k, (p, _) in pts.items()}, X0, {k: c for k, (_, c) in pts.items()})
    J0 = len(base["bone_names"])
    heads = np.concatenate([base["heads"].double().numpy(), np.zeros((len(NEW_BONES), 3))])
    tails = np.concatenate([base["tails"].double().numpy(), np.zeros((len(NEW_BONES), 3))])
    hbs = np.concatenate([base["heads_bs"].double().numpy(), np.zeros((BS.shape[0], len(NEW_BONES), 3))], 1)
    tbs = np.concatenate([base["tails_bs"].double().numpy(), np.zeros((BS.shape[0], len(NEW_BONES), 3))], 1)
    exact = _exact_points(base)
    for j, (name, _) in enumerate(NEW_BONES, start=J0):
        for end, arr, arr_bs in (("head", heads, hbs), ("tail", tails, tbs)):
            key = f"{end}:{name}"
            if key in exact:
                arr[j], arr_bs[:, j] = exact[key]
            else:
                arr[j], arr_bs[:, j] = rows[key] @ X0, np.einsum("v,svd->sd", rows[key], BS)
    rolls = np.concatenate([base["rolls"].double().numpy(),
                            np.stack([_roll_matrix(rig[n]["roll"]) for n, _ in NEW_BONES])])
    f32 = lambda x: torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))  # noqa: E731
    data = {
        "meta": {"hf_cache_version": HF_CACHE_VERSION, "base_cache": base["meta"]},
        "bone_names": bones, "parents": torch.from_numpy(parents.astype(np.int64)),
        "heads": f32(heads), "heads_bs": f32(hbs), "tails": f32(tails), "tails_bs": f32(tbs),
        "rolls": f32(rolls), "skin_weights": f32(W),
        "face_unit_names": list(FACE_UNIT_NAMES), "face_units": f32(_face_units(anny_mod, bi, len(X0))),
    }
    atomic_torch_save(path, data, parents=True)
    ac._say(f"wrote {path} ({path.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t0:.1f} s", verbose)
    return path


def _exact_points(base: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """New-bone ends that are already ``cmu_mb`` bone ends (exact shape dependence from anny)."""
    names = list(base["bone_names"])
    t, tb = base["tails"].double().numpy(), base["tails_bs"].double().numpy()
    out = {}
    for s, B, b in (("L", "Left", "L"), ("R", "Right", "R")):
        for new, old in ((f"finger1-2.{s}", f"{b}Thumb"), (f"finger2-2.{s}", f"{B}HandFinger1")):
            j = names.index(old)
            out[f"head:{new}"] = (t[j], tb[:, j])
    return out


def _roll_matrix(roll: float) -> np.ndarray:
    """anny's bone-roll matrix: a rotation by ``roll`` about the bone's own ``y`` (head -> tail)."""
    c, s = np.cos(roll), np.sin(roll)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


_REQUIRED = ("bone_names", "parents", "heads", "heads_bs", "tails", "tails_bs", "rolls", "skin_weights",
             "face_unit_names", "face_units", "meta")


def load_hf_cache(path: Path | None = None) -> dict:
    """Load the hands-face file; :class:`ModelFileError` naming it when missing or corrupt."""
    path = Path(path) if path is not None else hf_cache_path()
    if not path.is_file():
        raise ModelFileError(f"hands-face cache {path} does not exist; run `smplify cache build`")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise ModelFileError(f"hands-face cache {path} is corrupt ({type(e).__name__}); delete it and "
                             "run `smplify cache build`") from e
    missing = [k for k in _REQUIRED if not isinstance(data, dict) or k not in data]
    if missing or data["meta"].get("hf_cache_version") != HF_CACHE_VERSION:
        raise ModelFileError(f"hands-face cache {path} is of another version or incomplete; delete it and "
                             "run `smplify cache build`")
    return data


def ensure_hf_cache(base: dict, path: Path | None = None, *, verbose: bool = True) -> dict:
    """Load the hands-face file, building it when missing, corrupt, or made from another
    ``cmu_mb`` cache than ``base`` (the loaded ``cmu_mb`` cache)."""
    from smplify.body.anny_cache import _say

    path = Path(path) if path is not None else hf_cache_path()
    try:
        data = load_hf_cache(path)
        if data["meta"].get("base_cache") == base["meta"] and \
                data["skin_weights"].shape[0] == base["template"].shape[0]:
            return data
        _say(f"{path} was built from another anny cache; rebuilding it", verbose)
    except ModelFileError as e:
        if path.is_file():
            _say(f"{e}; rebuilding it", verbose)
        else:
            _say(f"first use of the hands-face model: building {path} (a few seconds, once)", verbose)
    build_hf_cache(path, verbose=verbose)
    return load_hf_cache(path)
