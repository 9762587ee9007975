"""`PersonFit` and `FitResult`: what the fitter returns and what ``result.json`` holds.

``result.json`` schema (version :data:`SCHEMA_VERSION`), all coordinates in OpenCV camera space
(x right, y down, z forward, metres) and pixels (x right, y down, origin top-left corner)::

    {
      "schema": "smplify.result", "schema_version": 2,
      "image": "path/or/null", "image_size": [W, H], "frame_index": null | int,
      "body_model": "anny" | "anny-hands-face" | "smpl:/path/..." ,  "layout": "<input keypoint layout>",
      "camera": {"fx", "fy", "cx", "cy", "width", "height"},
      "camera_source": "user" | "exif" | "default" | null,   # where the intrinsics came from
      "people": [ {
          "ok": true,                       # false: not fitted (see "warnings"); params are null
          "track_id": null | int,
          "pose": [[3] * (J-1)],            # axis-angle per non-root joint, radians
          "joint_names": [J names],         # the body model's joints; pose[i] is joint_names[i+1]
          "shape": [S], "shape_names": [S],
          "global_orient": [3],             # axis-angle, model frame -> camera
          "transl": [3],                    # metres
          "keypoints3d": {"layout", "joints": [K names], "xyz": [[3]*K], "valid": [K bools]},
          "keypoints3d_coco17": {"layout": "coco17", "joints", "xyz", "valid"},
          "keypoints2d_fit": {"layout", "joints", "xy": [[2]*K], "valid"},
          "keypoints2d_input": {"layout", "joints", "xy", "conf", "bbox", ...},
          # since version 2; null unless the body / the layout has them (SMPLify-X mode):
          "hand_pose": {"left"|"right": {"joints": [16 bone names], "pose": [[3]*16]}},  # rows of pose
          "face_units": {"names": [E], "values": [E]},   # face blend-shape weights, 0 neutral .. 1 full
          "hands_face_keypoints2d": {"left_hand"|"right_hand"|"face": {"joints", "input_xy",
                                     "input_conf", "fit_xy", "valid"}},  # slices of the two above
          "quality": {"energy", "reproj_median_px", "reproj_median_frac", "num_keypoints",
                      "keypoints_used": [names], "warnings": [str],
                      "depth_sd_m": null | float}   # the depth's uncertainty from the size prior
      } ]
    }
"""

from __future__ import annotations

import dataclasses

import numpy as np

from smplify.camera import Camera
from smplify.keypoints import Keypoints2D, get_layout

__all__ = ["SCHEMA_VERSION", "FitQuality", "PersonFit", "FitResult"]

#: 2: ``hand_pose``, ``face_units``, ``hands_face_keypoints2d`` per person (SMPLify-X mode); a
#: version-1 document reads as one without them.
SCHEMA_VERSION = 2


@dataclasses.dataclass(frozen=True)
class FitQuality:
    """Per-person quality flags.

    Attributes:
        energy: final total objective value (unitless, as the fitter weights it).
        reproj_median_px: median 2D distance between the input and reprojected keypoints used, px.
        reproj_median_frac: the same as a fraction of the person's 2D height (bbox height).
        num_keypoints: number of input keypoints used in the fit.
        keypoints_used: their names.
        warnings: human-readable warnings ("only upper body visible", "depth poorly constrained", ...).
        depth_sd_m: the standard deviation of the person's depth (metres) that the uncertainty of
            their size leaves (2D fixes size / distance, not either alone): the depth times the
            height prior's relative spread, adults' by sex or the user's given height
            (:mod:`smplify.fitting.terms.height`); NaN where the body cannot be measured.
    """

    energy: float
    reproj_median_px: float
    reproj_median_frac: float
    num_keypoints: int
    keypoints_used: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    depth_sd_m: float = float("nan")

    def to_dict(self) -> dict:
        return {"energy": _f(self.energy), "reproj_median_px": _f(self.reproj_median_px),
                "reproj_median_frac": _f(self.reproj_median_frac), "num_keypoints": self.num_keypoints,
                "keypoints_used": list(self.keypoints_used), "warnings": list(self.warnings),
                "depth_sd_m": _f(self.depth_sd_m)}

    @classmethod
    def from_dict(cls, d: dict) -> "FitQuality":
        return cls(_nan(d["energy"]), _nan(d["reproj_median_px"]), _nan(d["reproj_median_frac"]),
                   int(d["num_keypoints"]), tuple(d.get("keypoints_used", ())), tuple(d.get("warnings", ())),
                   _nan(d.get("depth_sd_m")))


@dataclasses.dataclass(frozen=True, eq=False)
class PersonFit:
    """One fitted person (numpy arrays, float32).

    Attributes:
        ok: False when the person could not be fitted (then every array field is ``None`` and
            ``quality.warnings`` says why, e.g. "not enough keypoints").
        pose: ``(J-1, 3)`` axis-angle per non-root joint, radians.
        shape: ``(S,)`` shape parameters.
        global_orient: ``(3,)`` axis-angle, model frame -> camera, radians.
        transl: ``(3,)`` metres.
        keypoints3d: ``(K, 3)`` camera-space keypoints in the input layout, metres.
        keypoints3d_valid: ``(K,)`` bool, which of those the body model regresses.
        keypoints3d_coco17: ``(17, 3)`` camera-space COCO-17 keypoints, metres.
        keypoints2d_fit: ``(K, 2)`` reprojection of ``keypoints3d``, pixels.
        keypoints2d: the input keypoints.
        quality: :class:`FitQuality`.
        track_id: identity across frames, or ``None``.
        face_units: ``(E,)`` the face-unit weights of a body with face units (the hands-face
            anny, SMPLify-X mode), else ``None``.
        clothing: the person's :class:`~smplify.fitting.clothing.ClothingLayer` (``clothing=True``
            / ``--clothing``, a usable mask), else ``None``; not part of ``result.json``.
    """

    ok: bool
    keypoints2d: Keypoints2D
    quality: FitQuality
    pose: np.ndarray | None = None
    shape: np.ndarray | None = None
    global_orient: np.ndarray | None = None
    transl: np.ndarray | None = None
    keypoints3d: np.ndarray | None = None
    keypoints3d_valid: np.ndarray | None = None
    keypoints3d_coco17: np.ndarray | None = None
    keypoints2d_fit: np.ndarray | None = None
    track_id: int | None = None
    face_units: np.ndarray | None = None
    clothing: object | None = None

    def params(self) -> dict[str, np.ndarray]:
        """``{"pose", "shape", "global_orient", "transl"}`` arrays, and ``"face_units"`` for a
        body with face units (raises if not ``ok``)."""
        if not self.ok:
            raise ValueError("person was not fitted: " + "; ".join(self.quality.warnings))
        out = {"pose": self.pose, "shape": self.shape, "global_orient": self.global_orient,
               "transl": self.transl}
        if self.face_units is not None:
            out["face_units"] = self.face_units
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class FitResult:
    """All people fitted in one image (or one video frame).

    Attributes:
        camera: the intrinsics used.
        body_model: the model spec (``"anny"``, ``"smpl:/path/SMPL_NEUTRAL.pkl"``, ...).
        joint_names: the body model's joint names (``pose[i]`` belongs to ``joint_names[i + 1]``).
        shape_names: the body model's shape parameter names.
        layout: the input keypoint layout.
        people: fitted people, in the detector's order (largest first).
        image_path: source image, or ``None``.
        frame_index: frame number within a video, or ``None``.
        timings: seconds per stage (diagnostics).
        camera_source: where the intrinsics came from (``"user"``, ``"exif"``, ``"default"``) or ``None``.
        face_unit_names: the body model's face units (``PersonFit.face_units`` order), ``()`` for
            a body without them.
    """

    camera: Camera
    body_model: str
    joint_names: tuple[str, ...]
    shape_names: tuple[str, ...]
    layout: str
    people: tuple[PersonFit, ...]
    image_path: str | None = None
    frame_index: int | None = None
    timings: dict = dataclasses.field(default_factory=dict)
    camera_source: str | None = None
    face_unit_names: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """The ``result.json`` document (see the module docstring)."""
        lay = get_layout(self.layout)
        people = []
        for p in self.people:
            d = {"ok": p.ok, "track_id": p.track_id, "quality": p.quality.to_dict(),
                 "keypoints2d_input": p.keypoints2d.to_dict()}
            if p.ok:
                valid = np.asarray(p.keypoints3d_valid, bool)
                d.update({
                    "pose": _l(p.pose), "joint_names": list(self.joint_names),
                    "shape": _l(p.shape), "shape_names": list(self.shape_names),
                    "global_orient": _l(p.global_orient), "transl": _l(p.transl),
                    "keypoints3d": {"layout": lay.name, "joints": list(lay.joints),
                                    "xyz": _l(p.keypoints3d), "valid": valid.tolist()},
                    "keypoints3d_coco17": {"layout": "coco17", "joints": list(get_layout("coco17").joints),
                                           "xyz": _l(p.keypoints3d_coco17), "valid": [True] * 17},
                    "keypoints2d_fit": {"layout": lay.name, "joints": list(lay.joints),
                                        "xy": _l(p.keypoints2d_fit), "valid": valid.tolist()},
                    "hand_pose": _hand_pose(self.joint_names, p.pose),
                    "face_units": None if p.face_units is None else {
                        "names": list(self.face_unit_names), "values": _l(p.face_units)},
                    "hands_face_keypoints2d": _part_keypoints(lay, p, valid),
                })
            else:
                d.update({k: None for k in ("pose", "shape", "global_orient", "transl",
                                            "keypoints3d", "keypoints3d_coco17", "keypoints2d_fit",
                                            "hand_pose", "face_units", "hands_face_keypoints2d")})
            people.append(d)
        return {
            "schema": "smplify.result", "schema_version": SCHEMA_VERSION,
            "image": self.image_path, "image_size": [self.camera.width, self.camera.height],
            "frame_index": self.frame_index, "body_model": self.body_model, "layout": lay.name,
            "camera": self.camera.to_dict(), "camera_source": self.camera_source, "people": people,
            "timings": {k: round(float(v), 4) for k, v in self.timings.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> "FitResult":
        """Inverse of :meth:`to_dict` (raises ``KeyError``/``ValueError`` on malformed input)."""
        if d.get("schema") != "smplify.result":
            raise ValueError("not a smplify result document (missing 'schema': 'smplify.result')")
        if int(d.get("schema_version", 0)) > SCHEMA_VERSION:
            raise ValueError(f"result schema_version {d['schema_version']} is newer than this smplify "
                             f"({SCHEMA_VERSION}); upgrade smplify")
        people = []
        joint_names, shape_names, face_unit_names = (), (), ()
        for p in d["people"]:
            k = p["keypoints2d_input"]
            kp = Keypoints2D(k["layout"], np.array(k["xy"], np.float32), np.array(k["conf"], np.float32),
                             None if k.get("bbox") is None else np.array(k["bbox"], np.float32),
                             k.get("track_id"), k.get("score"))
            q = FitQuality.from_dict(p["quality"])
            if not p["ok"]:
                people.append(PersonFit(False, kp, q, track_id=p.get("track_id")))
                continue
            joint_names = tuple(p["joint_names"])
            shape_names = tuple(p["shape_names"])
            a = lambda v: np.array(v, np.float32)  # noqa: E731
            fu = p.get("face_units")
            if fu is not None:
                face_unit_names = tuple(fu["names"])
            people.append(PersonFit(
                True, kp, q, pose=a(p["pose"]), shape=a(p["shape"]), global_orient=a(p["global_orient"]),
                transl=a(p["transl"]), keypoints3d=a(p["keypoints3d"]["xyz"]),
                keypoints3d_valid=np.array(p["keypoints3d"]["valid"], bool),
                keypoints3d_coco17=a(p["keypoints3d_coco17"]["xyz"]),
                keypoints2d_fit=a(p["keypoints2d_fit"]["xy"]), track_id=p.get("track_id"),
                face_units=None if fu is None else a(fu["values"])))
        return cls(Camera.from_dict(d["camera"]), d["body_model"], joint_names, shape_names,
                   d["layout"], tuple(people), d.get("image"), d.get("frame_index"), dict(d.get("timings", {})),
                   d.get("camera_source"), face_unit_names)


def _hand_pose(joint_names: tuple[str, ...], pose) -> dict | None:
    """``{"left"|"right": {"joints": [16], "pose": [[3] * 16]}}``: the hand bones' rows of ``pose``
    for a body with three-phalanx fingers (anny-hands-face), else ``None``."""
    from smplify.body.anny_hands_face_points import hand_joint_names

    if "finger2-2.L" not in joint_names:
        return None
    rows = {n: i - 1 for i, n in enumerate(joint_names)}
    return {side: {"joints": list(names), "pose": _l(np.asarray(pose)[[rows[n] for n in names]])}
            for side, names in hand_joint_names(tuple(joint_names)).items()}


def _part_keypoints(lay, p: "PersonFit", valid: np.ndarray) -> dict | None:
    """The input layout's hand and face points, input and fit side by side:
    ``{"left_hand"|"right_hand"|"face": {"joints", "input_xy", "input_conf", "fit_xy", "valid"}}``
    (the parts the layout has), or ``None`` for a layout with neither."""
    from smplify.fitting.init import part_classes

    cls = part_classes(lay.joints)
    parts = {"left_hand": (cls == 1) & np.char.startswith(np.array(lay.joints), "left"),
             "right_hand": (cls == 1) & np.char.startswith(np.array(lay.joints), "right"), "face": cls == 2}
    out = {}
    for name, m in parts.items():
        if m.any():
            idx = np.flatnonzero(m)
            out[name] = {"joints": [lay.joints[i] for i in idx], "input_xy": _l(p.keypoints2d.xy[idx]),
                         "input_conf": _l(p.keypoints2d.conf[idx]), "fit_xy": _l(p.keypoints2d_fit[idx]),
                         "valid": valid[idx].tolist()}
    return out or None


def _l(a) -> list:
    return np.asarray(a, np.float64).round(6).tolist()


def _f(x: float) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def _nan(x) -> float:
    return float("nan") if x is None else float(x)
