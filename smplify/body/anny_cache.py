"""Build and load our compact float32 cache of the anny body model (cmu_mb rig).

anny (PyPI ``anny``) builds its model data on first use: about two minutes on a laptop and
~780 MB written to its cache folder (:func:`anny_cache_dir`). We run that once (a progress bar
follows the bytes anny writes), keep only what the adapter needs (about 40 MB) in one file,
:func:`cache_path` (``anny_cmu_mb_v2.pt`` in :func:`cache_dir`), and afterwards load that file
without importing anny. Then anny's data is deleted again, unless it was there before (another
program's) or ``keep_anny_data`` / ``$SMPLIFY_KEEP_ANNY_DATA=1`` asks to keep it. Two first
runs at once do not collide: a file lock beside the cache lets one build while the other waits.

The folders follow the platform's convention through platformdirs (Linux:
``$XDG_CACHE_HOME/smplify`` and ``.../anny``, by default under ``~/.cache``), unless
``$SMPLIFY_CACHE_DIR`` / ``$ANNY_CACHE_DIR`` name them.

Everything in the cache is in the *model frame* of :mod:`smplify.body.base` (+y up, +z the
direction the body faces, +x the body's own left, metres). anny's native frame is Blender's:
+z up, the body facing -y, its left +x; the conversion is ``(x, y, z)_model = (x, z, -y)_anny``
(a rotation, see :data:`ANNY_TO_MODEL`).

Keys (``J = 31`` bones, ``V = 13718`` vertices, ``S = 153`` shape blendshapes: anny's 135 compact
phenotype ones, then a positive and a negative target for each of the 9 :data:`LOCAL_CHANGES`):
``bone_names``, ``parents (J,)``, ``template (V, 3)``, ``blendshapes (S, V, 3)``, ``heads (J, 3)``,
``heads_bs (S, J, 3)``, ``tails``, ``tails_bs``, ``rolls (J, 3, 3)`` (anny's Blender bone-roll
matrices, bone-local), ``skin_weights (V, J)`` dense, ``faces (F, 3)`` int64, ``vertex_part (V,)``,
``part_names``, ``bank_*`` (the keypoint point bank, see :mod:`smplify.body.anny_keypoints`),
``bank_rows (Pv, V)`` (vertex regressors, for the full-mesh path and tests), ``pheno_*`` (the
phenotype -> blendshape-coefficient map), ``local_names``, ``local_pos`` / ``local_neg`` (the
blendshape rows of each local change's two sides), ``meta`` (versions).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from smplify.errors import ModelFileError
from smplify.util.atomic import atomic_torch_save

__all__ = [
    "CACHE_VERSION",
    "ANNY_TO_MODEL",
    "PART_OF_BONE",
    "LOCAL_CHANGES",
    "cache_dir",
    "cache_path",
    "anny_cache_dir",
    "build_cache",
    "load_cache",
    "ensure_cache",
    "build_locked",
    "prune_anny_cache",
    "remove_stale_caches",
]

CACHE_VERSION = 2
RIG = "cmu_mb"
TOPOLOGY = "anny"

# The MakeHuman "local change" targets we add to the 6 phenotypes as shape parameters: our
# name -> anny's label of the target's positive side (its negative side comes with it). Each moves
# one length of the skeleton and nothing else (measured on the rest bone heads, cm at +1 / -1):
# nape-to-waist and waist-to-hip the shoulders over the hips (+7.8/-4.6, +7.6/-3.6), thigh and
# shin the leg (+10.6/-7.4, +8.1/-5.8), upper arm and forearm the arm (+6.9/-4.8, +6.5/-4.5),
# shoulder and hip width (+-6.8, +-4.4), neck the head over the shoulders (+-3.0). Without them
# no phenotype brings anny's shoulder-hip distance below 0.58 of its leg length (Human3.6M's
# subjects: 0.53), and a fit makes up the difference by leaning or crouching.
LOCAL_CHANGES: dict[str, str] = {
    "torso_length": "measure-napetowaist-dist-incr",
    "waist_to_hip": "measure-waisttohip-dist-incr",
    "thigh_length": "upperlegs-height-incr",
    "shin_length": "lowerlegs-height-incr",
    "upper_arm_length": "measure-upperarm-length-incr",
    "forearm_length": "measure-lowerarm-length-incr",
    "shoulder_width": "torso-scale-horiz-incr",
    "hip_width": "hip-scale-horiz-incr",
    "neck_length": "measure-neck-height-incr",
}

# anny (Blender: z up, facing -y) -> model frame (y up, facing +z); rows are the model axes.
ANNY_TO_MODEL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

# Part of the body each cmu_mb bone belongs to (vertex_part = part of the vertex's heaviest bone,
# the torso split by height: see _vertex_parts).
PART_OF_BONE: dict[str, str] = {
    "Hips": "pelvis", "LHipJoint": "pelvis", "RHipJoint": "pelvis",
    "LowerBack": "abdomen", "Spine": "abdomen", "Spine1": "chest",
    "Neck": "neck", "Neck1": "neck", "Head": "head",
}
for _B, _s in (("Left", "left"), ("Right", "right")):
    _L = _B[0]
    PART_OF_BONE.update({
        f"{_B}Shoulder": f"{_s}_shoulder", f"{_B}Arm": f"{_s}_upper_arm",
        f"{_B}ForeArm": f"{_s}_forearm", f"{_B}Hand": f"{_s}_hand", f"{_L}Thumb": f"{_s}_hand",
        f"{_B}FingerBase": f"{_s}_hand", f"{_B}HandFinger1": f"{_s}_hand",
        f"{_B}UpLeg": f"{_s}_thigh", f"{_B}Leg": f"{_s}_shin", f"{_B}Foot": f"{_s}_foot",
        f"{_B}ToeBase": f"{_s}_foot",
    })
PART_NAMES = (
    "pelvis", "abdomen", "chest", "neck", "head",
    "left_shoulder", "left_upper_arm", "left_forearm", "left_hand",
    "right_shoulder", "right_upper_arm", "right_forearm", "right_hand",
    "left_thigh", "left_shin", "left_foot", "right_thigh", "right_shin", "right_foot",
)


def cache_dir() -> Path:
    """``$SMPLIFY_CACHE_DIR``, else the user cache folder (platformdirs; Linux:
    ``$XDG_CACHE_HOME/smplify``, default ``~/.cache/smplify``)."""
    if os.environ.get("SMPLIFY_CACHE_DIR"):
        return Path(os.environ["SMPLIFY_CACHE_DIR"])
    import platformdirs

    return Path(platformdirs.user_cache_dir("smplify", appauthor=False))


def cache_path() -> Path:
    """Our compact anny cache file."""
    return cache_dir() / f"anny_{RIG}_v{CACHE_VERSION}.pt"


def anny_cache_dir() -> Path:
    """Where anny keeps its own (large) model data: ``$ANNY_CACHE_DIR``, else the user cache
    folder (platformdirs; Linux: ``$XDG_CACHE_HOME/anny``, default ``~/.cache/anny``, anny's own
    default)."""
    if os.environ.get("ANNY_CACHE_DIR"):
        return Path(os.environ["ANNY_CACHE_DIR"])
    import platformdirs

    return Path(platformdirs.user_cache_dir("anny", appauthor=False))


def _anny_files() -> set[Path]:
    return set(anny_cache_dir().glob("*/*.safetensors"))


_ANNY_BUILD_BYTES = 780e6  # what one build of our rig writes (measured: 786-824 MB)
_ANNY_BUILD_CPU_S = 85.0  # and the CPU time it takes (measured: 85-88 CPU-s on a laptop-class core)


def _watch_build(verbose: bool):
    """A tqdm bar while anny builds; returns its ``stop()``. anny writes its files at the end, so
    the bar follows the larger of the bytes written and the CPU time spent (which, unlike the wall
    time, does not stretch on a busy machine), each over what a build takes."""
    import threading

    if not verbose:
        return lambda: None
    from tqdm import tqdm

    before = sum(f.stat().st_size for f in _anny_files())
    cpu0 = time.process_time()
    bar = tqdm(total=100, desc="building anny's model data", file=sys.stderr, dynamic_ncols=True,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]")
    stop = threading.Event()

    def poll():
        while not stop.wait(0.5):
            try:
                written = sum(f.stat().st_size for f in anny_cache_dir().rglob("*") if f.is_file()) - before
            except OSError:  # a file renamed under us
                continue
            frac = max(written / _ANNY_BUILD_BYTES, (time.process_time() - cpu0) / _ANNY_BUILD_CPU_S)
            bar.update(max(0, min(99, round(100 * frac)) - bar.n))

    t = threading.Thread(target=poll, name="smplify-anny-build", daemon=True)
    t.start()

    def done():
        stop.set()
        t.join()
        bar.update(bar.total - bar.n)
        bar.close()

    return done


def _say(msg: str, verbose: bool) -> None:
    if verbose:
        print(f"smplify: {msg}", file=sys.stderr, flush=True)


def _load_anny(verbose: bool):
    try:
        import anny
    except ImportError as e:  # pragma: no cover - anny is a dependency
        raise ModelFileError(f"the anny package is needed to build {cache_path()}: pip install anny ({e})") from e
    import anny.paths

    anny.paths.set_anny_cache_path(anny_cache_dir())
    t = time.perf_counter()
    stop = lambda: None  # noqa: E731
    if not any(anny_cache_dir().glob("*/build_compact_model_data_*.safetensors")):
        _say(f"building anny body model data in {anny_cache_dir()} (about two minutes, once)", verbose)
        stop = _watch_build(verbose)
    try:
        model = anny.Anny(rig=RIG, topology=TOPOLOGY, skinning_method="lbs",
                          local_changes=list(LOCAL_CHANGES.values()))
    except Exception as e:
        raise ModelFileError(
            f"anny could not build its model data in {anny_cache_dir()}: {e}; delete that folder "
            "and run `smplify cache build` again") from e
    finally:
        stop()
    _say(f"anny model ready ({time.perf_counter() - t:.1f} s)", verbose)
    return anny, model


def _base_mesh_cubes(anny_mod, model, R: np.ndarray) -> dict[str, np.ndarray] | None:
    """MakeHuman joint-cube centres (model frame) from anny's full base mesh, if still on disk."""
    import json

    files = sorted(anny_cache_dir().glob("*/load_data_*.safetensors"))
    groups_file = Path(anny_mod.__file__).parent / "data/mpfb2/mesh_metadata/basemesh_vertex_groups.json"
    if not files or not groups_file.exists():
        return None
    from safetensors import safe_open

    try:
        with safe_open(str(files[-1]), "pt") as f:
            base = f.get_tensor("template_vertices").double().numpy()
    except Exception:
        return None
    ours = model.template_vertices.double().numpy()
    bi = model.base_mesh_vertex_indices.numpy()
    if base.shape[0] <= bi.max() or np.abs(base[bi] - ours).max() > 1e-6:
        return None
    groups = json.loads(groups_file.read_text())
    out = {}
    for name, spans in groups.items():
        if name.startswith("joint-"):
            idx = [i for a, b in spans for i in range(a, b + 1)]
            out[name] = base[idx].mean(0) @ R.T
    return out


def _mouth_corners(model, X0: np.ndarray) -> np.ndarray | None:
    """Left and right ends of the mouth opening (model frame): the lateral-most of the front
    vertices of anny's ``mouth_cavity`` texture segment."""
    try:
        from anny.face_segmentation import get_face_segmentation_mask

        mask = get_face_segmentation_mask(model, ["mouth_cavity"]).cpu().numpy()
    except Exception:
        return None
    vs = np.unique(model.faces.cpu().numpy()[mask])
    if len(vs) < 10:
        return None
    front = vs[X0[vs, 2] > X0[vs, 2].max() - 0.012]
    return np.stack([X0[front[np.argmax(X0[front, 0])]], X0[front[np.argmin(X0[front, 0])]]])


def _phenotype_tables(model) -> dict[str, torch.Tensor]:
    """The phenotype -> coefficient map as gathers: see AnnyBody.shape_to_coeffs."""
    from anny.models.model_data import PHENOTYPE_VARIATIONS

    labels = list(model.phenotype_labels)
    mask = model.stacked_phenotype_blend_shapes_mask.double().numpy() > 0.5  # (K, 26)
    cols, start = {}, 0
    for feat, vals in PHENOTYPE_VARIATIONS.items():
        cols[feat] = list(range(start, start + len(vals)))
        start += len(vals)
    # Fixed features at anny's defaults: race 1/3 each; cupsize, firmness 0.5 = their middle anchor.
    fixed = {"race": np.full(3, 1 / 3), "cupsize": np.array([0.0, 1.0, 0.0]),
             "firmness": np.array([0.0, 1.0, 0.0])}
    K = mask.shape[0]
    const = np.ones(K)
    gather = np.full((K, len(labels)), len(labels) * 5, dtype=np.int64)  # default: the ones column
    for feat, c in cols.items():
        sub = mask[:, c]
        if (sub.sum(1) > 1).any():
            raise ModelFileError(f"unexpected anny phenotype mask for {feat}")
        has = sub.any(1)
        which = sub.argmax(1)
        if feat in fixed:
            const[has] *= fixed[feat][which[has]]
        else:
            f = labels.index(feat)
            gather[has, f] = f * 5 + which[has]
    proj = model.phenotype_blendshape_projection.double().numpy()
    anchors = [model.anchors[lab].double().numpy() for lab in labels]
    return {
        "pheno_gather": torch.from_numpy(gather),
        "pheno_proj": torch.from_numpy((const[:, None] * proj).astype(np.float32)),
        "pheno_lo": torch.tensor([a[0] for a in anchors], dtype=torch.float32),
        "pheno_step": torch.tensor([a[1] - a[0] for a in anchors], dtype=torch.float32),
        "pheno_n": torch.tensor([len(a) for a in anchors], dtype=torch.int64),
    }


def build_cache(path: Path | None = None, *, verbose: bool = True) -> Path:
    """Build our compact cache from anny's model data (building that first if needed).

    Writes atomically; returns the file's path. Takes ~50 s plus a few seconds when anny's own
    data is not built yet, a few seconds otherwise.
    """
    from smplify.body import anny_keypoints as ak

    path = Path(path) if path is not None else cache_path()
    t0 = time.perf_counter()
    anny_mod, model = _load_anny(verbose)
    _say(f"extracting the compact anny cache -> {path}", verbose)
    R = ANNY_TO_MODEL
    d = lambda x: x.detach().double().cpu().numpy()  # noqa: E731
    rot = lambda x: d(x) @ R.T  # noqa: E731  points / offsets (..., 3) into the model frame
    X0 = rot(model.template_vertices)
    BS = rot(model.blendshapes)
    heads0, heads_bs = rot(model.template_bone_heads), rot(model.bone_heads_blendshapes)
    tails0, tails_bs = rot(model.template_bone_tails), rot(model.bone_tails_blendshapes)
    # anny's blendshapes end with a (positive, negative) pair per local change in its label order;
    # reorder those pairs into ours (LOCAL_CHANGES), so row n_compact + 2i (+1) is our i-th.
    labels = list(model.local_change_labels)
    local_names = list(LOCAL_CHANGES)
    try:
        local_index = [labels.index(LOCAL_CHANGES[n]) for n in local_names]
    except ValueError as e:
        raise ModelFileError(f"this anny lacks a local change we use: {e}") from e
    n_compact = BS.shape[0] - 2 * len(labels)
    order = list(range(n_compact)) + [n_compact + 2 * i + k for i in local_index for k in (0, 1)]
    BS, heads_bs, tails_bs = BS[order], heads_bs[order], tails_bs[order]
    rolls = d(model.bone_rolls_rotmat)[0]  # bone-local: stays as is; see rest_bone_frames
    W = d(model.dense_vertex_bone_weights)
    bones = list(model.bone_labels)
    parents = np.asarray(model.bone_parents, dtype=np.int64)
    parents[0] = -1
    faces = model.faces.detach().cpu().long()
    if faces.shape[1] != 3:
        faces = model.get_triangular_faces().cpu()

    # keypoint regressors: anny's COCO (+ feet), then ours
    kp = torch.load(Path(anny_mod.__file__).parent / "data/keypoints/coco.pth", weights_only=True)
    bi = model.base_mesh_vertex_indices.cpu()
    coco = {name: kp[name][bi].double().numpy() for name in ak._COCO23}
    for name, row in coco.items():
        if abs(row.sum() - 1) > 1e-3:
            raise ModelFileError(f"anny's COCO regressor for {name} does not sum to 1")
    skin = _skin_vertices(anny_mod, model)
    cubes = _base_mesh_cubes(anny_mod, model, R)
    if cubes is None:
        _say("anny's full base mesh is gone: hand keypoints will be unavailable", verbose)
    extra = ak.extra_vertex_points(X0, skin, coco, cubes, _mouth_corners(model, X0))
    names = list(coco) + list(extra)
    rows = np.stack([coco.get(n, extra.get(n)) for n in names])
    bank = ak.bank_from_arrays(names, rows, W, X0, BS, bones, heads0, heads_bs, tails0, tails_bs)

    vertex_part = _vertex_parts(W, X0, heads0, bones)
    f32 = lambda x: torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))  # noqa: E731
    data = {
        "meta": {"cache_version": CACHE_VERSION,
                 "anny_version": _installed_anny_version() or str(getattr(anny_mod, "__version__", "?")),
                 "rig": RIG, "topology": TOPOLOGY},
        "bone_names": bones,
        "parents": torch.from_numpy(parents),
        "template": f32(X0), "blendshapes": f32(BS),
        "heads": f32(heads0), "heads_bs": f32(heads_bs), "tails": f32(tails0), "tails_bs": f32(tails_bs),
        "rolls": f32(rolls), "skin_weights": f32(W), "faces": faces,
        "vertex_part": torch.from_numpy(vertex_part),
        "part_names": list(PART_NAMES),
        "bank_names": bank["names"], "bank_a": bank["a"], "bank_p0": bank["p0"], "bank_pb": bank["pb"],
        "bank_rows": f32(rows), "bank_vreg": names,
        "local_names": local_names,
        "local_pos": n_compact + 2 * torch.arange(len(local_names)),
        "local_neg": n_compact + 2 * torch.arange(len(local_names)) + 1,
        **_phenotype_tables(model),
    }
    atomic_torch_save(path, data, parents=True)
    size = path.stat().st_size / 1e6
    _say(f"wrote {path} ({size:.0f} MB) in {time.perf_counter() - t0:.1f} s", verbose)
    remove_stale_caches(path, verbose=verbose)
    return path


def remove_stale_caches(path: Path, *, verbose: bool = True) -> list[Path]:
    """Delete our caches of older versions beside ``path`` (``anny_<rig>_v<N>.pt``, N below this
    version's): this smplify cannot read them, and each is ~40 MB. A newer smplify's cache (another
    environment sharing the folder) is left alone. Returns what was deleted."""
    path = Path(path)
    gone = []
    for f in sorted(path.parent.glob(f"anny_{RIG}_v*.pt")):
        n = f.stem.rsplit("_v", 1)[-1]
        if f != path and n.isdigit() and int(n) < CACHE_VERSION:
            f.unlink()
            gone.append(f)
            _say(f"deleted {f} (the cache of an older smplify)", verbose)
    return gone


def _vertex_parts(W: np.ndarray, X0: np.ndarray, heads0: np.ndarray, bones: list[str]) -> np.ndarray:
    """``(V,)`` part index: the part of each vertex's heaviest bone, except on the torso.

    cmu_mb's spine weights do not follow anatomy (``Spine`` dominates most of the chest), so the
    torso (vertices whose heaviest bone is Hips, a hip joint or a spine bone) is split by rest
    height instead: ``pelvis`` below a quarter of the way from the LowerBack head to the Spine
    head (about the iliac crest), ``chest`` above halfway from the Spine head to the Spine1 head
    (about the bottom of the rib cage), ``abdomen`` between.
    """
    part_idx = np.array([PART_NAMES.index(PART_OF_BONE[b]) for b in bones])
    dominant = W.argmax(1)
    out = part_idx[dominant].astype(np.int64)
    y = lambda b: heads0[bones.index(b), 1]  # noqa: E731
    torso = np.isin(out, [PART_NAMES.index(p) for p in ("pelvis", "abdomen", "chest")])
    low = y("LowerBack") + 0.25 * (y("Spine") - y("LowerBack"))
    high = y("Spine") + 0.5 * (y("Spine1") - y("Spine"))
    h = X0[:, 1]
    out[torso & (h < low)] = PART_NAMES.index("pelvis")
    out[torso & (h >= low) & (h < high)] = PART_NAMES.index("abdomen")
    out[torso & (h >= high)] = PART_NAMES.index("chest")
    return out


def _skin_vertices(anny_mod, model) -> np.ndarray:
    """Indices of the skin vertices (MakeHuman's ``body`` group, not eyes / teeth / tongue)."""
    import json

    gfile = Path(anny_mod.__file__).parent / "data/mpfb2/mesh_metadata/basemesh_vertex_groups.json"
    bi = model.base_mesh_vertex_indices.cpu().numpy()
    try:
        spans = json.loads(gfile.read_text())["body"]
        body = np.zeros(bi.max() + 1, bool)
        for a, b in spans:
            body[a:min(b + 1, len(body))] = True
        return np.nonzero(body[bi])[0]
    except (OSError, KeyError, ValueError):
        return np.arange(len(bi))


_REQUIRED = ("bone_names", "parents", "template", "blendshapes", "heads", "heads_bs", "tails",
             "tails_bs", "rolls", "skin_weights", "faces", "vertex_part", "part_names", "bank_names",
             "bank_a", "bank_p0", "bank_pb", "bank_rows", "bank_vreg", "pheno_gather", "pheno_proj",
             "pheno_lo", "pheno_step", "pheno_n", "local_names", "local_pos", "local_neg", "meta")


def load_cache(path: Path | None = None) -> dict:
    """Load a cache file; raises :class:`ModelFileError` naming it when missing or corrupt."""
    path = Path(path) if path is not None else cache_path()
    if not path.is_file():
        raise ModelFileError(f"anny cache {path} does not exist; run `smplify cache build`")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise ModelFileError(f"anny cache {path} is corrupt ({type(e).__name__}); delete it and "
                             "run `smplify cache build`") from e
    missing = [k for k in _REQUIRED if not isinstance(data, dict) or k not in data]
    if missing:
        raise ModelFileError(f"anny cache {path} lacks {missing[:3]}; delete it and run `smplify cache build`")
    if data["meta"].get("cache_version") != CACHE_VERSION:
        raise ModelFileError(f"anny cache {path} has version {data['meta'].get('cache_version')}, "
                             f"expected {CACHE_VERSION}; run `smplify cache build`")
    return data


def _keep_anny_data(keep: bool | None) -> bool:
    return bool(keep) if keep is not None else os.environ.get("SMPLIFY_KEEP_ANNY_DATA") == "1"


def build_locked(path: Path | None = None, *, verbose: bool = True, keep_anny_data: bool | None = None,
                 force: bool = False) -> Path:
    """:func:`build_cache` under a file lock beside ``path`` (a second first run waits, then finds
    it built, unless ``force``); then deletes the anny data this build made, unless
    ``keep_anny_data`` (default: ``$SMPLIFY_KEEP_ANNY_DATA == "1"``). Returns the path."""
    path = Path(path) if path is not None else cache_path()
    from filelock import FileLock, Timeout

    path.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(path.with_suffix(".lock")))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        _say(f"another smplify is building {path}; waiting for it", verbose)
        lock.acquire()
    try:
        try:
            if not force and load_cache(path)["meta"].get("anny_version") == (_installed_anny_version() or "?"):
                return path  # built by the process we waited for
        except ModelFileError:
            pass
        before = _anny_files()
        build_cache(path, verbose=verbose)
        made = sorted(_anny_files() - before)
        if made and not _keep_anny_data(keep_anny_data):
            freed = sum(f.stat().st_size for f in made)
            for f in made:
                f.unlink()
            _say(f"deleted the {freed / 1e6:.0f} MB anny built in {anny_cache_dir()} (smplify needs only "
                 f"{path.name}; keep it with SMPLIFY_KEEP_ANNY_DATA=1 or `smplify cache build --keep-anny-data`)",
                 verbose)
    finally:
        lock.release()
    return path


def ensure_cache(path: Path | None = None, *, verbose: bool = True, keep_anny_data: bool | None = None) -> dict:
    """Load our cache, building it first when it is missing, and rebuilding it when corrupt or
    made by another anny version (see the module docstring for the lock and anny's data)."""
    path = Path(path) if path is not None else cache_path()
    if not path.is_file():
        _say(f"first use: building the anny body model cache {path} (about two minutes when anny's "
             "own data is not built yet, once)", verbose)
        build_locked(path, verbose=verbose, keep_anny_data=keep_anny_data)
    else:
        try:
            data = load_cache(path)
        except ModelFileError as e:
            _say(f"{e}; rebuilding it", verbose)
            build_locked(path, verbose=verbose, keep_anny_data=keep_anny_data)
        else:
            have, want = data["meta"].get("anny_version"), _installed_anny_version()
            if want is None or have == want:
                return data
            _say(f"anny cache {path} was built with anny {have}, anny {want} is installed; rebuilding it",
                 verbose)
            build_locked(path, verbose=verbose, keep_anny_data=keep_anny_data)
    return load_cache(path)


def _installed_anny_version() -> str | None:
    """The installed anny's version, without importing it (None if unknown)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("anny")
    except PackageNotFoundError:
        return None


def prune_anny_cache(*, verbose: bool = True) -> int:
    """Delete anny's large intermediate files once our cache exists; returns bytes freed.

    anny would rebuild them (about a minute) if it were used directly again; smplify does not need
    them once :func:`cache_path` exists.
    """
    if not cache_path().is_file():
        raise ModelFileError(f"refusing to prune {anny_cache_dir()}: {cache_path()} does not exist yet; "
                             "run `smplify cache build` first")
    load_cache()  # refuses to prune when ours is corrupt
    freed = 0
    for f in sorted(anny_cache_dir().glob("*/*.safetensors")):
        freed += f.stat().st_size
        f.unlink()
        _say(f"deleted {f}", verbose)
    return freed
