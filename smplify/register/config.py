"""Settings of a scan registration: the search, the stages and their term weights by name.

Term names (the weights of :class:`ScanStage`): the registered terms ``scan_to_model``,
``model_to_scan``, ``scan_landmarks`` (3D landmarks), ``scan_bone_directions`` (a single-view
scan's limbs as the detector guesses them), ``pose_prior``, ``bending``, ``shape_prior``
and ``smoothness`` (sequences) of :mod:`smplify.fitting.terms`, and
``coupling``, ``laplacian`` (:mod:`smplify.fitting.offset_terms`, the detail stage). A term a
stage does not name has weight 0 there.
"""

from __future__ import annotations

import dataclasses

from smplify.errors import ConfigError
from smplify.fitting.config import OptimizerConfig, PriorConfig

__all__ = ["ScanStage", "RegisterConfig", "TERM_NAMES", "DETAIL_MODES", "LANDMARK_MODES"]

TERM_NAMES = ("scan_to_model", "model_to_scan", "scan_landmarks", "pose_prior", "bending", "shape_prior",
              "coupling", "laplacian", "smoothness", "scan_bone_directions")
DETAIL_MODES = ("off", "offsets")
LANDMARK_MODES = ("auto", "off")


@dataclasses.dataclass(frozen=True)
class ScanStage:
    """One stage: blocks it frees, its Geman-McClure scale, its rounds and its term weights.

    Attributes:
        name: for timings and reports.
        optimize: blocks freed (``pose``, ``shape``, ``global_orient``, ``transl``, ``offsets``).
        sigma_cm: Geman-McClure scale of the scan terms, cm.
        rounds: correspondence rounds (candidate triangles, pairs and visibility found at each).
        iters: L-BFGS iterations per round.
        live: the correspondences are found again at every evaluation (large motions), not
            only at the start of each round.
        points, model_points: scan points and model points a round uses (the first that many
            of the samples, which are in random order; 0 = all): coarse rounds need fewer.
        outside_weight: weight of scan points outside the body (clothing, hair) against those
            inside it, in the scan-to-model term; inside_weight: of model points inside the scan
            against those outside it, in the model-to-scan term. Below 1 the body is fitted under
            the clothes (once it is close: far from the scan every point is "outside"); 1 and 1
            give a symmetric fit, which puts the body at the clothes' surface.
        face_landmarks: weight of the face landmarks (BlazePose's 11 head points) against the
            body's. Below 1 once the facing is settled: the triangulated face points sit 4-7 cm
            (median) from the body's own, the body's 2.5-3.5 (docs/tuning.md), and at full weight
            they turn the head away from the scan's.
        keep: hypotheses kept after the stage (lowest energy), 0 = all.
        weights: term name -> weight.
    """

    name: str
    optimize: tuple[str, ...]
    sigma_cm: float
    rounds: int
    iters: int
    keep: int = 0
    weights: tuple[tuple[str, float], ...] = ()
    live: bool = False
    points: int = 0
    model_points: int = 0
    outside_weight: float = 1.0
    inside_weight: float = 1.0
    face_landmarks: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.weights, dict):
            object.__setattr__(self, "weights", tuple(self.weights.items()))
        if not 0 <= self.face_landmarks <= 1:
            raise ConfigError(f"stage {self.name!r}: face_landmarks must be in [0, 1], got {self.face_landmarks}")
        for n in ("outside_weight", "inside_weight"):
            if not 0 < getattr(self, n) <= 1:
                raise ConfigError(f"stage {self.name!r}: {n} must be in (0, 1], got {getattr(self, n)}")
        unknown = sorted({n for n, _ in self.weights} - set(TERM_NAMES))
        if unknown:
            raise ConfigError(f"stage {self.name!r}: unknown term(s) {', '.join(unknown)}; "
                              f"terms are {', '.join(TERM_NAMES)}")

    def weight(self, name: str) -> float:
        return dict(self.weights).get(name, 0.0)


_BODY = ("pose", "shape", "global_orient", "transl")


def _w(landmarks: float, pose: float, shape: float) -> dict:
    # scan_bone_directions: the detector's guess for a single-view scan's limbs (only depth
    # scans carry it; 0.3 / 1 / 3 measured, docs/tuning.md)
    return {"scan_to_model": 1.0, "model_to_scan": 1.0, "scan_landmarks": landmarks, "pose_prior": pose,
            "bending": 1.0, "shape_prior": shape, "scan_bone_directions": 1.0}


def default_landmark_stages() -> tuple[ScanStage, ...]:
    """The landmark starts fitted to the landmarks alone (no mesh: cheap), the best two going on."""
    return (ScanStage("landmarks", _BODY, sigma_cm=10.0, rounds=1, iters=40, keep=2,
                      weights={"scan_landmarks": 1.0, "pose_prior": 1.0, "bending": 1.0, "shape_prior": 1.0}),)


def default_stages() -> tuple[ScanStage, ...]:
    """The schedule tuned on the synthetic benchmark (docs/tuning.md, "Scan registration"):
    every start briefly at a 10 cm Geman-McClure scale with correspondences found at every
    evaluation (on half the samples: the choice of start needs no more), the best one down to 1 cm, fitted under the clothes at the end.
    The 5 cm stage is the long one: it is where the arms and hands reach the scan (at 2 cm and
    under, a limb a few centimetres off no longer feels it), and it was still descending after 20
    and 40 iterations. After the orient stage the face landmarks weigh 0.2: the facing is
    settled, and the triangulated face points are too far from the body's to place the head."""
    return (
        ScanStage("orient", _BODY, sigma_cm=10.0, rounds=1, iters=15, keep=1, weights=_w(0.5, 0.1, 1.0), live=True,
                  points=1500, model_points=1200),
        ScanStage("coarse", _BODY, sigma_cm=5.0, rounds=1, iters=60, weights=_w(0.3, 0.1, 1.0), live=True,
                  face_landmarks=0.2),
        ScanStage("body", _BODY, sigma_cm=2.0, rounds=1, iters=25, weights=_w(0.1, 0.05, 0.5), live=True,
                  face_landmarks=0.2),
        ScanStage("fine", _BODY, sigma_cm=1.0, rounds=1, iters=30, weights=_w(0.02, 0.03, 0.3), live=True,
                  outside_weight=0.2, inside_weight=0.2, face_landmarks=0.2),
    )


def default_detail_stages() -> tuple[ScanStage, ...]:
    return (ScanStage("detail", ("offsets",), sigma_cm=1.0, rounds=1, iters=60,
                      weights={"scan_to_model": 1.0, "model_to_scan": 1.0, "coupling": 0.02, "laplacian": 20.0}),)


@dataclasses.dataclass(frozen=True)
class RegisterConfig:
    """How to register a scan.

    Attributes:
        body: body model spec (``"anny"``, ``"smpl:PATH"``, ...).
        landmarks: ``"auto"`` (render the scan, detect, triangulate), ``"off"``, or a landmark
            file's path (:mod:`smplify.register.landmarks`).
        detail: ``"off"`` or ``"offsets"`` (SMPL+D).
        yaw_starts: orientations about the up axis tried at once (without trusted landmarks).
        start_poses, start_keep: the yaw starts are made from this many corpus poses (the mean,
            then k-means centres: arms raised, reaching, ...), each placed by upright ICP at every
            yaw; the ``start_keep`` of lowest ICP residual are fitted.
        retrieved: corpus poses retrieved by the landmarks as starts (besides the mean pose).
        trust_landmarks, trust_cm: landmarks are trusted (the yaw starts skipped) when at least
            ``trust_landmarks`` of them are fitted within ``trust_cm`` (weighted mean) by the
            landmark stages; untrusted ones weigh ``untrusted_landmarks`` times less.
        perturb_after, perturb_deg: after the stage of that name the best body's joints are
            turned by each of these angles in turn (:mod:`smplify.register.perturb`), the
            better variants kept; ``()`` turns the search off.
        fit_points, dense_points: scan samples of the scan-to-model and model-to-scan terms.
        model_points: model vertices of the model-to-scan term.
        optimizer: the L-BFGS settings of the body stages; the shape moves in units of
            ``shape_scale`` (:mod:`smplify.fitting.blocks`): at 1 the local proportions barely left 0.
        landmark_stages, stages, detail_stages: the schedule (:mod:`smplify.register.search`).
        priors: which priors (the gravity and capsule priors are for images and stay off).
        not_a_person_frac: a fit leaving more than this fraction of the scan over
            ``not_a_person_cm`` from the body raises :class:`~smplify.register.errors.NotAPersonError`.
        seed: sampling seed.
        threads: ``torch.set_num_threads`` during the registration (0 = leave torch's setting);
            1 by default, as for images: on a busy 2-core machine two threads were measured
            16x slower than one on this batch size (docs/tuning.md).
    """

    body: str = "anny"
    landmarks: str = "auto"
    detail: str = "off"
    yaw_starts: int = 4
    start_poses: int = 6
    start_keep: int = 8
    retrieved: int = 4
    trust_landmarks: int = 12
    trust_cm: float = 6.0
    untrusted_landmarks: float = 0.2
    perturb_after: str = "body"
    perturb_deg: tuple[float, ...] = ()
    fit_points: int = 3000
    dense_points: int = 12000
    model_points: int = 2500
    optimizer: OptimizerConfig = dataclasses.field(
        default_factory=lambda: OptimizerConfig(ftol=1e-5, max_step=0.05, min_iters=3, ftol_iters=2, shape_scale=4.0))
    landmark_stages: tuple[ScanStage, ...] = dataclasses.field(default_factory=default_landmark_stages)
    stages: tuple[ScanStage, ...] = dataclasses.field(default_factory=default_stages)
    detail_stages: tuple[ScanStage, ...] = dataclasses.field(default_factory=default_detail_stages)
    priors: PriorConfig = dataclasses.field(default_factory=lambda: PriorConfig(capsules=False, gravity=False))
    not_a_person_frac: float = 0.25
    not_a_person_cm: float = 5.0
    seed: int = 0
    threads: int = 1

    def __post_init__(self) -> None:
        if self.detail not in DETAIL_MODES:
            raise ConfigError(f"unknown detail mode {self.detail!r}; use one of {', '.join(DETAIL_MODES)}")
        if self.yaw_starts < 1:
            raise ConfigError(f"yaw_starts must be at least 1, got {self.yaw_starts}")
        for n in ("fit_points", "dense_points", "model_points"):
            if getattr(self, n) < 1:
                raise ConfigError(f"{n} must be positive, got {getattr(self, n)}")
