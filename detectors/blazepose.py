"""The bundled BlazePose detector: mediapipe's pose models on onnxruntime, several people per image.

Pipeline per image (numpy + OpenCV + onnxruntime; models from ``smplify.detectors/models``):

1. person detector (``pose_detection.onnx``) on the whole image letterboxed to 224x224;
   SSD anchors, box/keypoint decoding, weighted NMS (:mod:`smplify.detectors.blazepose_anchors`);
   with ``tiling``, also on square tiles of the image, so that smaller people are found;
2. per detection (mediapipe stops at the first; we keep every one above ``min_score``): the
   rotated body ROI from the mid-hip point and the full-body scale point, expanded 1.25x;
3. landmark model (``pose_landmark_full.onnx``) on the 256x256 affine crop; landmarks refined
   from its heatmap (7x7 window, as mediapipe) and mapped back to image pixels;
4. with ``tta`` (default ``"second"``) more landmark passes on the person: on the ROI the
   first pass's own alignment landmarks give (what mediapipe does on the next video frame)
   and/or on the mirrored crop, combined per point (:mod:`smplify.detectors.blazepose_tta`);
   ``refine=True`` instead replaces the first pass by the second;
5. duplicates (two detections of one person) removed, people sorted by box area, largest first;
6. optionally (``hands=True``) 21 points per hand from ``hand_landmark_full.onnx`` on crops
   around each wrist (:mod:`smplify.detectors.hands`);
7. the world landmarks (metric 3D, the camera's axes) of each person as ``points3d``; optionally
   (``masks=...``) a person mask from the landmark model's segmentation head
   (:mod:`smplify.detectors.person_masks`).

Confidence of a point = sigmoid(visibility logit) x sigmoid(presence logit) of the landmark
model; a person's ``score`` is the landmark model's pose-presence output (already a probability).
Hand points all get the hand model's hand-presence output, or 0 when it is below 0.5.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import cv2
import numpy as np

from smplify.detectors.blazepose_anchors import box_iou, decode_detections, ssd_anchors, weighted_nms
from smplify.detectors.base import Detector
from smplify.detectors.blazepose_roi import Roi, crop, crop_to_image, roi_from_alignment, world_to_camera_axes
from smplify.detectors.blazepose_tta import (SECOND_EXPAND, TTA_MODES, agreeing, combine_passes, mirror_back,
                                             second_pass_refutes)
from smplify.detectors.bundled_models import load_bundled_model
from smplify.errors import ConfigError, InputFileError, LayoutError, ModelFileError
from smplify.keypoints import Keypoints2D, Keypoints3D
from smplify.keypoints.layouts import BLAZEPOSE33, Layout, get_layout, hand21, register_layout

__all__ = ["BlazePoseDetector", "BLAZEPOSE_HANDS_LAYOUT", "MODEL_FILES", "LandmarkPass", "MASK_SOURCES"]

try:  # smplify.keypoints.layouts registers it too, so that files in it read back without us
    BLAZEPOSE_HANDS_LAYOUT = get_layout("blazepose33_hands")
except LayoutError:  # pragma: no cover - older layouts module
    BLAZEPOSE_HANDS_LAYOUT = register_layout(Layout(
        "blazepose33_hands", BLAZEPOSE33 + hand21("left") + hand21("right"),
        get_layout("blazepose33").edges + get_layout("hand21_left").edges
        + get_layout("hand21_right").edges))
if BLAZEPOSE_HANDS_LAYOUT.joints != BLAZEPOSE33 + hand21("left") + hand21("right"):  # pragma: no cover
    raise LayoutError("layout 'blazepose33_hands' is not BlazePose-33 + 2 x hand21; fix smplify.keypoints.layouts")

DETECTOR_FILE = "pose_detection.onnx"
MODEL_FILES = {"full": "pose_landmark_full.onnx"}
# mediapipe 0.10.21's wheel has only the full landmark model; lite/heavy are downloaded by
# mediapipe at run time, which smplify never does.
_NOT_BUNDLED = ("lite", "heavy")

# person masks: the landmark model's segmentation of each ROI, alone or averaged with the
# selfie segmentation of the same crop (see smplify.detectors.person_masks)
MASK_SOURCES = ("roi", "roi+selfie")
# where hands are looked for when the crop at the body's wrist finds none (smplify.detectors.hands)
HAND_SEARCH = ("wrist", "palm", "all")

_DET_N, _LM_N, _HM = 224, 256, 64
_I = {name: i for i, name in enumerate(BLAZEPOSE33)}


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -80, 80)))


def _refine_from_heatmap(uv: np.ndarray, heatmap: np.ndarray, kernel: int = 7,
                         min_conf: float = 0.5) -> np.ndarray:
    """Refine ``(K, 2)`` crop-normalised landmarks with the ``(64, 64, K)`` heatmap logits.

    mediapipe's RefineLandmarksFromHeatmapCalculator: the sigmoid-weighted mean of the heatmap
    cells in a ``kernel`` window around each point replaces it when the window's peak is
    ``>= min_conf``. (Like mediapipe, cell ``c`` is placed at ``c / 64``.)
    """
    out = uv.copy()
    h, w, _ = heatmap.shape
    off = (kernel - 1) // 2
    cols = (uv[:, 0] * w).astype(int)
    rows = (uv[:, 1] * h).astype(int)
    for k in range(len(uv)):
        c, r = cols[k], rows[k]
        if not (0 <= c < w and 0 <= r < h):
            continue
        r0, r1, c0, c1 = max(0, r - off), min(h, r + off + 1), max(0, c - off), min(w, c + off + 1)
        conf = _sigmoid(heatmap[r0:r1, c0:c1, k])
        s = conf.sum()
        if conf.max() >= min_conf and s > 0:
            rr, cc = np.mgrid[r0:r1, c0:c1]
            out[k, 0] = (cc * conf).sum() / s / w
            out[k, 1] = (rr * conf).sum() / s / h
    return out


def _as_bgr(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise InputFileError(f"BlazePoseDetector.detect needs a numpy image, got {type(image).__name__}; "
                             "read it with cv2.imread")
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    elif image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    elif image.ndim == 3 and image.shape[2] == 1:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim != 3 or image.shape[2] != 3:
        raise InputFileError(f"BlazePoseDetector.detect needs an (H, W, 3) BGR image, got shape "
                             f"{image.shape}")
    if image.dtype != np.uint8:
        if np.issubdtype(image.dtype, np.floating) and image.size and float(np.nanmax(image)) <= 1.0:
            image = image * 255.0
        image = np.clip(np.nan_to_num(image), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(image)


class BlazePoseDetector(Detector):
    """BlazePose-33 keypoints for every person in a BGR image (mediapipe's models, onnxruntime).

    Args:
        model: landmark model; only ``"full"`` is bundled (mediapipe 0.10.21's wheel ships no
            lite/heavy tflite, and nothing is downloaded at run time).
        max_people: at most this many people per image (largest kept).
        min_score: person-detector score threshold in [0, 1] (mediapipe: 0.2 before NMS, 0.5
            to keep tracking); candidates also need the landmark model's pose presence
            >= ``min_presence``, which rejects the detector's false alarms.
        hands: also run the hand landmark model; the layout becomes ``"blazepose33_hands"``
            (33 body + 21 left-hand + 21 right-hand points).
        hand_search: where the crop at the body's wrist finds no hand: ``"palm"`` (default)
            also runs the palm detector around the wrist, ``"all"`` also crops along the forearm
            first, ``"wrist"`` tries nothing more (fastest; see
            :meth:`smplify.detectors.hands.HandLandmarker.find` and ``bench_faces_hands.py``).
        face: also run the face mesh model (:mod:`smplify.detectors.faces`); the layout gets
            ``"_face468"`` appended (468 more points, :mod:`smplify.keypoints.face468`).
        num_threads: onnxruntime intra-op threads (0 = onnxruntime's default).
        refine: run the landmark model a second time on the ROI its first pass gives and keep
            only that pass (worse than ``tta="second"`` on COCO, see docs/tuning.md).
        tta: more landmark passes per detected person, combined with the first:
            ``"second"`` (default; the ROI from the first pass's alignment points, wider than
            the first: ``SECOND_EXPAND``), ``"flip"`` (the mirrored crop), ``"flip+second"``,
            ``"none"`` (one pass, mediapipe's single-image mode). Where the passes disagree a point's confidence drops
            (:func:`smplify.detectors.blazepose_tta.combine_passes`); a pass that reads another
            body (:func:`~smplify.detectors.blazepose_tta.agreeing`) is left out. Tracking
            (``rois``) runs one pass.
        min_presence: drop people whose landmark-model pose presence is below this.
        refute: with a second pass (``tta``), drop a person whose second, wider pass reads
            something else and doubts there is a person
            (:func:`~smplify.detectors.blazepose_tta.second_pass_refutes`): the person
            detector's false people on a limb of someone else or on objects.
        tiling: where the person detector looks. 0: the whole image letterboxed to 224x224 (as
            mediapipe; finds about one person). 1: also square tiles of the image's short side
            (landscape/portrait images). 2: also tiles of 0.6 x the short side (small people;
            ~6-8 more detector runs). Default: 2 when ``max_people > 1``, else 0.
        masks: also give each person a :class:`~smplify.keypoints.PersonMask`: ``"roi"`` (the
            landmark model's segmentation of the person's ROI) or ``"roi+selfie"`` (its mean with
            mediapipe's selfie segmentation of the same crop; better, and slower);
            ``None`` (default) computes none. See :mod:`smplify.detectors.person_masks`.

    Every person carries :attr:`Keypoints2D.points3d`: the landmark model's world landmarks
    (metres, origin at the mid-hip, the camera's axes: ``frame="camera_axes"``) with the 2D
    points' confidences; with ``hands`` the hand model's world landmarks are added at the wrists.
    """

    name = "blazepose"

    def __init__(self, model: str = "full", *, max_people: int = 10, min_score: float = 0.3,
                 hands: bool = False, num_threads: int = 0, refine: bool = False,
                 min_presence: float = 0.75, tiling: int | None = None, masks: str | None = None,
                 face: bool = False, hand_search: str = "palm", tta: str = "second",
                 refute: bool = True) -> None:
        if model in _NOT_BUNDLED:
            raise ModelFileError(
                f"BlazePose landmark model {model!r} is not bundled: mediapipe 0.10.21's wheel ships "
                f"only pose_landmark_full.tflite; use model='full'")
        if model not in MODEL_FILES:
            raise ConfigError(f"unknown BlazePose model {model!r}; choose 'full'")
        if not (0.0 <= min_score <= 1.0):
            raise ConfigError(f"BlazePose min_score must be in [0, 1], got {min_score}")
        if int(max_people) < 1:
            raise ConfigError(f"BlazePose max_people must be >= 1, got {max_people}")
        self.model = model
        self.max_people = int(max_people)
        self.min_score = float(min_score)
        self.min_presence = float(min_presence)
        self.hands = bool(hands)
        self.refine = bool(refine)
        if tta not in TTA_MODES:
            raise ConfigError(f"BlazePose tta must be one of {TTA_MODES}, got {tta!r}")
        self.tta = tta
        self.refute = bool(refute)
        self.tiling = (2 if self.max_people > 1 else 0) if tiling is None else int(tiling)
        if self.tiling not in (0, 1, 2):
            raise ConfigError(f"BlazePose tiling must be 0, 1 or 2, got {tiling}")
        self.face = bool(face)
        if hand_search not in HAND_SEARCH:
            raise ConfigError(f"BlazePose hand_search must be one of {HAND_SEARCH}, got {hand_search!r}")
        self.hand_search = hand_search
        self.layout = (BLAZEPOSE_HANDS_LAYOUT.name if hands else "blazepose33") + ("_face468" if face else "")
        self._det = load_bundled_model(DETECTOR_FILE, num_threads)
        self._lm = load_bundled_model(MODEL_FILES[model], num_threads)
        self.num_threads = int(num_threads)
        self._lm_feature_names = [o.name for o in self._lm.get_outputs()[4:]]
        self.enable_masks(masks)
        self._hands = None
        if hands:
            from smplify.detectors.hands import HandLandmarker

            self._hands = HandLandmarker(num_threads)
        self._faces = None
        if face:
            from smplify.detectors.faces import FaceLandmarker

            self._faces = FaceLandmarker(num_threads)
        self._anchors = ssd_anchors()
        self.last_timing: dict[str, float] = {}
        self.next_rois: list[Roi] = []

    def enable_masks(self, source: str | None) -> None:
        """Switch the person masks on (``"roi"``, ``"roi+selfie"``) or off (``None``)."""
        if source is not None and source not in MASK_SOURCES:
            raise ConfigError(f"BlazePose masks must be None or one of {MASK_SOURCES}, got {source!r}")
        self.masks = source
        # the segmentation head's inputs are fetched only for masks (no copies otherwise)
        self._lm_fetch = [o.name for o in self._lm.get_outputs()[: 4 if source is None else None]]

    def __repr__(self) -> str:
        return (f"BlazePoseDetector(model={self.model!r}, max_people={self.max_people}, "
                f"min_score={self.min_score}, hands={self.hands}, face={self.face}, refine={self.refine}, "
                f"tta={self.tta!r}, refute={self.refute}, tiling={self.tiling}, masks={self.masks!r})")

    # -- stages -----------------------------------------------------------------------------

    def search_regions(self, width: int, height: int) -> list[Roi]:
        """The square image regions the person detector runs on (see ``tiling``)."""
        regions = [Roi(width / 2.0, height / 2.0, float(max(width, height)), 0.0)]
        short = float(min(width, height))
        if self.tiling >= 1 and max(width, height) > 1.2 * short:
            regions += _tiles(width, height, short)
        if self.tiling >= 2:
            regions += _tiles(width, height, 0.6 * short)
        return regions

    def detect_people(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Person detector: ``(keypoints (M, 4, 2) image px, scores (M,))``, best first.

        Keypoints: mid-hip, full-body scale point, mid-shoulder, upper-body scale point. The
        detector runs on every region of :meth:`search_regions`; detections of one person from
        several regions (body ROIs overlapping by IoU > 0.5) are merged, the best score kept.
        """
        h, w = rgb.shape[:2]
        all_kp, all_sc = [], []
        for roi in self.search_regions(w, h):
            x = crop(rgb, roi, _DET_N, border="zero").astype(np.float32) * (2.0 / 255.0) - 1.0
            raw_boxes, raw_scores = self._det.run(None, {self._det.get_inputs()[0].name: x[None]})
            boxes, kps, scores = decode_detections(raw_boxes[0], raw_scores[0], self._anchors,
                                                   min_score=self.min_score)
            boxes, kps, scores = weighted_nms(boxes, kps, scores, iou_threshold=0.3)
            if len(scores):
                all_kp.append(crop_to_image(kps * _DET_N, roi, _DET_N))
                all_sc.append(scores)
        if not all_kp:
            return np.zeros((0, 4, 2), np.float32), np.zeros((0,), np.float32)
        kps, scores = np.concatenate(all_kp), np.concatenate(all_sc)
        order = np.argsort(-scores, kind="stable")
        kps, scores = kps[order], scores[order]
        boxes = np.stack([_roi_box(roi_from_alignment(k[0], k[1], expand=1.25)) for k in kps])
        keep = []
        for i in range(len(kps)):
            if keep and box_iou(boxes[i], boxes[keep]).max() > 0.5:
                continue
            keep.append(i)
        return kps[keep].astype(np.float32), scores[keep].astype(np.float32)

    def landmarks(self, rgb: np.ndarray, roi: Roi, *, mirrored: bool = False) -> LandmarkPass:
        """Landmark model on one ROI (see :class:`LandmarkPass`).

        ``mirrored``: on the horizontally mirrored crop, the outputs mirrored back (left and
        right swapped, :func:`~smplify.detectors.blazepose_tta.mirror_back`); its
        ``features`` are then ``{}`` (the segmentation head reads unmirrored ones).
        """
        x = crop(rgb, roi, _LM_N, border="replicate").astype(np.float32) * (1.0 / 255.0)
        fetch = self._lm_fetch[:4] if mirrored else self._lm_fetch
        if mirrored:
            x = np.ascontiguousarray(x[:, ::-1])
        lm, flag, heat, world, *features = self._lm.run(fetch, {self._lm.get_inputs()[0].name: x[None]})
        raw = lm.reshape(39, 5)
        uv = _refine_from_heatmap(raw[:, :2] / _LM_N, heat[0])
        conf = _sigmoid(raw[:, 3]) * _sigmoid(raw[:, 4])
        world = world.reshape(39, 3)
        if mirrored:
            uv, conf, world = mirror_back(uv, conf, world)
        xy = crop_to_image(uv * _LM_N, roi, _LM_N)
        return LandmarkPass(xy.astype(np.float32), conf.astype(np.float32), float(flag.reshape(-1)[0]),
                            world_to_camera_axes(world, roi.rotation), roi,
                            dict(zip(self._lm_feature_names, features)))

    def _person(self, rgb: np.ndarray, det_kp: np.ndarray) -> LandmarkPass | None:
        roi = roi_from_alignment(det_kp[0], det_kp[1], expand=1.25)
        if not (roi.size > 4.0 and math.isfinite(roi.size)):
            return None
        best = self.landmarks(rgb, roi)
        if self.tta != "none" and not self.refine and best.presence >= self.min_presence:
            return self._augmented(rgb, best)
        if self.refine and best.presence >= self.min_presence:
            roi2 = roi_from_alignment(best.xy[33], best.xy[34], expand=1.25)
            if roi2.size > 4.0 and math.isfinite(roi2.size):
                second = self.landmarks(rgb, roi2)
                if second.presence >= best.presence * 0.9:
                    best = second
        if best.presence < self.min_presence:
            return None
        return best

    def _augmented(self, rgb: np.ndarray, first: LandmarkPass) -> LandmarkPass | None:
        """``first`` combined with the passes ``tta`` names (presence: the first pass's);
        ``None`` when ``refute`` and the second pass refutes the person."""
        passes = [first]
        if "flip" in self.tta:
            passes.append(self.landmarks(rgb, first.roi, mirrored=True))
        if "second" in self.tta:
            base = combine_passes(passes)
            roi2 = roi_from_alignment(base.xy[33], base.xy[34], expand=SECOND_EXPAND)
            if roi2.size > 4.0 and math.isfinite(roi2.size):
                passes.append(self.landmarks(rgb, roi2))
                if self.refute and second_pass_refutes(first, passes[-1]):
                    return None
                if "flip" in self.tta:
                    passes.append(self.landmarks(rgb, roi2, mirrored=True))
        return combine_passes(agreeing(passes))

    def _tracked(self, rgb: np.ndarray, roi: Roi) -> LandmarkPass | None:
        if not (roi.size > 4.0 and math.isfinite(roi.size)):
            return None
        best = self.landmarks(rgb, roi)
        return best if best.presence >= self.min_presence else None

    # -- protocol ---------------------------------------------------------------------------

    def detect(self, image: np.ndarray, *, image_path: str | None = None,
               rois: list[Roi] | None = None, search: bool = False) -> list[Keypoints2D]:
        """Everyone's keypoints in one image.

        Args:
            image: ``(H, W, 3)`` uint8 BGR, as ``cv2.imread`` returns (grayscale and BGRA are
                converted; float images are read as 0-1 when their maximum is <= 1, else 0-255).
            image_path: unused (the protocol passes it for annotation readers).
            rois: tracking mode (mediapipe's, for video): the landmark model runs on these body
                ROIs (e.g. :attr:`next_rois` of the previous frame); a person whose presence falls
                below ``min_presence`` is dropped. The person detector does not run unless
                ``search``, which also looks for people the ROIs do not hold (a detection on a
                tracked person is skipped, so a tracked person keeps the ROI it is followed by).
        Returns:
            one :class:`Keypoints2D` per person (layout :attr:`layout`, pixels), sorted by box
            area, largest first; ``[]`` when nobody is found. :attr:`next_rois` then holds each
            returned person's body ROI for the next frame (from its alignment points 33, 34).
        """
        t0 = time.perf_counter()
        self.next_rois = []
        bgr = _as_bgr(image)
        if bgr.shape[0] < 8 or bgr.shape[1] < 8:
            return []
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        det_kps, det_scores = np.zeros((0, 4, 2), np.float32), np.zeros((0,), np.float32)
        if rois is None or search:
            det_kps, det_scores = self.detect_people(rgb)
        t1 = time.perf_counter()
        people = []
        for roi in rois or []:
            res = self._tracked(rgb, roi)
            if res is not None:
                people.append((res.xy[:33], res.conf[:33], res.presence, 1.0, res))
        for kp, score in zip(det_kps, det_scores):
            if _already_found(kp, people):
                continue
            res = self._person(rgb, kp)
            if res is not None:
                people.append((res.xy[:33], res.conf[:33], res.presence, float(score), res))
        t2 = time.perf_counter()
        people = self._dedupe(people)
        people.sort(key=lambda p: -_area(_box(p[0])))
        people = people[: self.max_people]
        self.next_rois = [roi_from_alignment(p[4].xy[33], p[4].xy[34], expand=1.25) for p in people]
        out = []
        t_hands = t_face = 0.0
        for xy, conf, presence, _score, lp in people:
            box = _box(xy)
            xyz, conf3 = lp.world[:33], conf
            body_xy, body_conf = xy, conf
            ta = time.perf_counter()
            if self._hands is not None:
                xy, conf, xyz, conf3 = self._add_hands(rgb, xy, conf, xyz)
            tb = time.perf_counter()
            if self._faces is not None:
                xy, conf, xyz, conf3 = self._add_face(rgb, body_xy, body_conf, lp.world[:33],
                                                      (xy, conf, xyz, conf3))
            t_hands, t_face = t_hands + tb - ta, t_face + time.perf_counter() - tb
            p3 = Keypoints3D(self.layout, xyz, conf3, frame="camera_axes", source="blazepose_world")
            out.append(Keypoints2D(self.layout, xy, conf, bbox=box, score=presence, points3d=p3))
        t3 = time.perf_counter()
        if self.masks is not None and out:
            from smplify.detectors.person_masks import person_masks

            passes = [p[4] for p in people]
            masks = person_masks(self, rgb, passes, self.masks)
            out = [kp.with_mask(m) for kp, m in zip(out, masks)]
        t4 = time.perf_counter()
        self.last_timing = {"detector_ms": 1e3 * (t1 - t0), "landmarks_ms": 1e3 * (t2 - t1),
                            "hands_ms": 1e3 * t_hands, "face_ms": 1e3 * t_face, "masks_ms": 1e3 * (t4 - t3),
                            "total_ms": 1e3 * (t4 - t0), "detections": float(len(det_kps))}
        return out

    def _dedupe(self, people: list) -> list:
        """Drop a person who is a better one seen again (from another detection or tile).

        Two results are one person when their faces (points 0-10) coincide, or when more than
        half of their 33 points do; "coincide" is a median / per-point distance under 0.1 x the
        better one's box diagonal (box IoU alone would merge people who cross); or when one lies
        mostly (60 %) inside the better one's box and shares its two shoulders or two hips. The better one
        has the higher presence x detector score x mean point confidence, so a full view beats
        a partial one from a tile.
        """
        people = sorted(people, key=lambda p: -(p[2] * p[3] * float(np.mean(p[1]))))
        kept = []
        for p in people:
            dup = False
            for k in kept:
                b = _box(k[0])
                tol = 0.1 * math.hypot(b[2] - b[0], b[3] - b[1])
                d = np.linalg.norm(p[0] - k[0], axis=1)
                if np.median(d[:11]) < tol or (d < tol).mean() > 0.5:
                    dup = True
                    break
                # a shrunken re-reading of part of the better one (the landmark model taking an
                # upper body for a whole one): inside its box, sharing its shoulders or its hips
                pb = _box(p[0])
                inside = _area(_intersection(pb, b)) > 0.6 * max(_area(pb), 1e-6)
                shared = (d[[11, 12]] < 1.5 * tol).all() or (d[[23, 24]] < 1.5 * tol).all()
                if inside and shared:
                    dup = True
                    break
            if not dup:
                kept.append(p)
        return kept

    def _add_face(self, rgb: np.ndarray, body_xy: np.ndarray, body_conf: np.ndarray,
                  body_world: np.ndarray, arrays: tuple):
        """``arrays`` (xy, conf, xyz, conf3 so far) with the 468 face points appended.

        A face's confidence is the face model's presence (0 below 0.5); its 3D points are
        :func:`face_points3d`, with the smaller of that and the body nose's confidence.
        """
        xy, conf, xyz, conf3 = arrays
        face = self._faces.from_pose(rgb, body_xy, body_conf)
        if face is None:
            fxy, fz, c = np.zeros((468, 2), np.float32), np.zeros(468, np.float32), 0.0
        else:
            fxy, fz, c = face.xy, face.z, (face.presence if face.presence >= 0.5 else 0.0)
        fxyz = face_points3d(body_xy, body_world, body_conf, fxy, fz)
        return (np.concatenate([xy, fxy]), np.concatenate([conf, np.full(468, c, np.float32)]),
                np.concatenate([xyz, fxyz]),
                np.concatenate([conf3, np.full(468, min(c, float(body_conf[0])), np.float32)]))

    def _add_hands(self, rgb: np.ndarray, xy: np.ndarray, conf: np.ndarray, xyz: np.ndarray):
        """Body points plus 21 per hand: 2D ``(75, 2)``, conf ``(75,)``, 3D ``(75, 3)``, 3D conf.

        A hand's 3D points are the hand model's world landmarks (metres, turned to the camera's
        axes like the body's), moved so that the hand's wrist sits at the body's 3D wrist.
        """
        hxy, hconf, hxyz, hconf3 = [xy], [conf], [xyz], [conf]
        for side in ("left", "right"):
            iw = _I[f"{side}_wrist"]
            pts = [xy[_I[f"{side}_{n}"]] for n in ("wrist", "elbow", "index_knuckle", "pinky_knuckle")]
            hand = self._hands.find(rgb, *pts, search=self.hand_search)
            c = hand.presence if hand.presence >= 0.5 else 0.0
            hxy.append(hand.xy)
            hconf.append(np.full(21, c, np.float32))
            hxyz.append(hand.world - hand.world[0] + xyz[iw])
            hconf3.append(np.full(21, min(c, float(conf[iw])), np.float32))
        return (np.concatenate(hxy), np.concatenate(hconf), np.concatenate(hxyz),
                np.concatenate(hconf3))


class LandmarkPass(NamedTuple):
    """One run of the landmark model on one ROI.

    Attributes:
        xy: ``(39, 2)`` image pixels; 0..32 are BlazePose-33, 33 and 34 the alignment points of
            the next ROI (mid-hip, full-body scale point).
        conf: ``(39,)`` sigmoid(visibility) x sigmoid(presence).
        presence: the pose-presence output, a probability.
        world: ``(39, 3)`` world landmarks in metres, origin at the mid-hip, turned from the crop's
            axes to the camera's (x right, y down, z away from the camera), see
            :func:`world_to_camera_axes`.
        roi: the ROI the model ran on.
        features: the intermediate tensors the segmentation head reads (name -> array).
    """

    xy: np.ndarray
    conf: np.ndarray
    presence: float
    world: np.ndarray
    roi: Roi
    features: dict


def face_points3d(body_xy: np.ndarray, body_world: np.ndarray, body_conf: np.ndarray,
                  face_xy: np.ndarray, face_z: np.ndarray) -> np.ndarray:
    """The face mesh ``(468, 3)`` in the body's world frame (metres, the camera's axes).

    The mesh is in image pixels with a depth in pixels too (weak perspective), so it is scaled by
    the body's metres per pixel near the face (median over pairs of the sure points among the
    face and shoulders of world-xy distance / image distance) and moved so that its nose tip
    (mesh point 1) sits at the body's world nose (point 0).
    """
    idx = [i for i in (0, 2, 5, 7, 8, 9, 10, 11, 12) if body_conf[i] >= 0.5]
    ratios = []
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            d_px = float(np.linalg.norm(body_xy[idx[a]] - body_xy[idx[b]]))
            if d_px > 2.0:
                ratios.append(float(np.linalg.norm(body_world[idx[a], :2] - body_world[idx[b], :2])) / d_px)
    s = float(np.median(ratios)) if ratios else 0.0
    pts = np.concatenate([face_xy, face_z[:, None]], axis=1).astype(np.float64) * s
    return (pts - pts[1] + body_world[0]).astype(np.float32)


def _box(xy: np.ndarray) -> np.ndarray:
    p = xy[:33]
    return np.array([p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()], np.float32)


def _already_found(det_kp: np.ndarray, people: list) -> bool:
    """Whether a detection's mid-hip and mid-shoulder points sit on a person already found.

    Saves the landmark run for the same person seen again in another tile.
    """
    for xy, *_ in people:
        b = _box(xy)
        tol = 0.1 * math.hypot(b[2] - b[0], b[3] - b[1])
        hip = 0.5 * (xy[_I["left_hip"]] + xy[_I["right_hip"]])
        shoulder = 0.5 * (xy[_I["left_shoulder"]] + xy[_I["right_shoulder"]])
        if np.linalg.norm(det_kp[0] - hip) < tol and np.linalg.norm(det_kp[2] - shoulder) < tol:
            return True
    return False


def _roi_box(roi: Roi) -> np.ndarray:
    h = roi.size / 2.0
    return np.array([roi.cx - h, roi.cy - h, roi.cx + h, roi.cy + h], np.float32)


def _tiles(width: int, height: int, side: float) -> list[Roi]:
    """Square regions of ``side`` pixels covering the image, overlapping by at least 25 %."""
    def centres(n_px: int) -> np.ndarray:
        if n_px <= side:
            return np.array([n_px / 2.0])
        n = int(math.ceil((n_px - side) / (0.75 * side))) + 1
        return np.linspace(side / 2.0, n_px - side / 2.0, n)

    return [Roi(float(x), float(y), float(side)) for y in centres(height) for x in centres(width)]


def _intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])], np.float32)


def _area(b: np.ndarray) -> float:
    return float(max(b[2] - b[0], 0) * max(b[3] - b[1], 0))

