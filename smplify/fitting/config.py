"""Typed settings of the fitter: one frozen dataclass per part, nested in :class:`FitConfig`.

Every weight here multiplies a registered term (:mod:`smplify.fitting.objective`). The data term
is measured in *percent of the person's 2D extent* (so a weight means the same for a 300 px and
a 3000 px person): a keypoint off by 1 % of the height costs 1 before robustification.

Each default names the benchmark that chose it; what was tried, with its figures, is in
``docs/tuning.md``, section "Fitting".
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from dataclasses import dataclass, field

from smplify.errors import ConfigError
from smplify.fitting import terms as _builtin_terms  # noqa: F401 - registers the built-in terms
from smplify.fitting.objective import Weights, check_weights, term_names

__all__ = [
    "StageConfig", "DataConfig", "CameraStageConfig", "HypothesesConfig", "OptimizerConfig",
    "PriorConfig", "FitConfig", "DEFAULT_STAGES", "DEFAULT_WEIGHTS", "POSE_PRIORS", "HANDS_FACE_STAGES",
    "apply_overrides",
]

#: Pose priors the fitter knows: a learned GMM or VAE from :mod:`smplify.priors`, a plain L2
#: penalty on the axis-angles (always available), or none.
POSE_PRIORS = ("auto", "gmm", "vae", "l2", "none")


#: The weights every stage starts from (``StageConfig.weights`` replaces the ones it names): the
#: data term and the pose, shape and bending priors at 1; the people's own 3D cue (which sits out
#: fits without one) at 30 (bench_e2e.py --jitter 3); the height prior at 1 (bench_height.py);
#: every other term off.
DEFAULT_WEIGHTS = {"reprojection": 1.0, "pose_prior": 1.0, "shape_prior": 1.0, "bending": 1.0,
                   "bone_directions": 30.0, "height": 1.0}


@dataclass(frozen=True)
class StageConfig:
    """One annealing stage: the weights of its terms, what is optimised, when to stop.

    Attributes:
        name: stage name (timings and logs).
        weights: term name -> weight (the registered terms of :mod:`smplify.fitting.objective`;
            0 or absent switches a term off). Given names replace those of
            :data:`DEFAULT_WEIGHTS`; an unregistered name fails here. Built in: ``reprojection``
            (the data term), ``depth`` (pull of the root's depth towards its similar-triangles
            estimate, per ``(dz / z0)**2``), ``pose_prior``, ``shape_prior``, ``bending``,
            ``capsules``, ``gravity``, ``smoothness`` (video windows).
        hands, face: the data term's weight of the hand / face keypoints relative to the body
            keypoints (SMPLify-X mode; 0 = not fitted in this stage).
        torso_only: the data term on the torso keypoints only (the camera stage).
        optimize: parameter blocks this stage frees (others stay fixed):
            any of ``"pose"``, ``"shape"``, ``"global_orient"``, ``"transl"``, ``"face_units"``
            (bodies with face units), ``"hand_pose"`` (bodies with fingers: the hand bones'
            and the wrists' rows of ``pose``, freed alone when ``"pose"`` is not) and
            ``"head_pose"`` (bodies with face units: the head's and neck's rows, likewise).
        max_iters: L-BFGS iterations at most (the stage ends earlier when it converges).
        ftol: this stage's ``OptimizerConfig.ftol`` (``None``: that one). A stage that frees a
            few small blocks (the fingers and the face) sees their decrease against the whole
            energy, the held body's included, so the shared ``ftol`` stops it early.
    """

    name: str
    weights: Mapping[str, float] = field(default_factory=dict)
    hands: float = 0.0
    face: float = 0.0
    torso_only: bool = False
    optimize: tuple[str, ...] = ("pose", "shape", "global_orient", "transl", "face_units")
    max_iters: int = 40
    ftol: float | None = None

    def __post_init__(self) -> None:
        weights = {**DEFAULT_WEIGHTS, **dict(self.weights)}
        check_weights(weights, f"stage {self.name!r}")
        object.__setattr__(self, "weights", Weights(weights))
        bad = set(self.optimize) - {"pose", "shape", "global_orient", "transl", "face_units", "hand_pose", "head_pose"}
        if bad:
            raise ConfigError(f"stage {self.name!r}: unknown parameter blocks {sorted(bad)}; "
                              "use pose, shape, global_orient, transl, face_units, hand_pose, head_pose")
        for f in ("hands", "face"):
            if getattr(self, f) < 0:
                raise ConfigError(f"stage {self.name!r}: weight {f}={getattr(self, f)} must be >= 0")
        if self.max_iters < 1:
            raise ConfigError(f"stage {self.name!r}: max_iters={self.max_iters} must be >= 1")
        if self.ftol is not None and not self.ftol > 0:
            raise ConfigError(f"stage {self.name!r}: ftol={self.ftol} must be > 0")

    def with_weights(self, **weights: float) -> "StageConfig":
        """A copy with these terms' weights set (the others kept)."""
        return dataclasses.replace(self, weights={**self.weights, **weights})


#: The annealing schedule: weights by bench_fit_h36m.py --jitter 5 (over EM seeds), iteration caps
#: by bench_fit_synthetic.py.
DEFAULT_STAGES: tuple[StageConfig, ...] = (
    StageConfig("stage1", weights={"pose_prior": 40.0, "shape_prior": 10.0, "bending": 40.0, "gravity": 1.0},
                max_iters=15),
    StageConfig("stage2", weights={"pose_prior": 10.0, "shape_prior": 5.0, "bending": 10.0, "capsules": 0.1,
                                   "gravity": 1.0}, max_iters=15),
    StageConfig("stage3", weights={"pose_prior": 3.0, "shape_prior": 2.0, "bending": 3.0, "capsules": 0.1,
                                   "gravity": 1.0}, hands=0.5, face=0.5, max_iters=15),
    StageConfig("stage4", weights={"pose_prior": 1.0, "shape_prior": 1.0, "bending": 1.0, "capsules": 0.1,
                                   "gravity": 1.0}, hands=1.0, face=1.0, max_iters=30),
)


#: SMPLify-X mode's stages on the hands-face body, after the body's search
#: (:mod:`smplify.fitting.hands_face`): the hands (wrists and fingers) and the face units alone,
#: the body held where its search left it; then everything together, the hand and face points
#: with their own weights, robust scales and priors. bench_fit_hands_face.py.
HANDS_FACE_STAGES: tuple[StageConfig, ...] = (
    StageConfig("hands_face", weights={"pose_prior": 0.0, "shape_prior": 0.0, "bending": 0.0, "hand_prior": 10.0,
                                       "face_prior": 1.0},
                hands=1.0, face=1.0, optimize=("hand_pose", "head_pose", "face_units"), max_iters=40, ftol=1e-5),
    StageConfig("whole_body", weights={"capsules": 0.1, "gravity": 1.0, "hand_prior": 10.0, "face_prior": 1.0},
                hands=1.0, face=1.0, max_iters=26),  # 26: what curled fingers add (docs/tuning.md)
)


@dataclass(frozen=True)
class DataConfig:
    """The reprojection (data) term.

    Attributes:
        sigma: Geman-McClure scale in percent of the person's 2D height (SMPLify's 100 px on a
            ~600 px person is ~16 %); errors well below it cost quadratically, far above it
            saturate at ``sigma**2``.
        hand_sigma, face_sigma: the same scale for the hand and the face keypoints (SMPLify-X
            mode), in the same unit: a hand is a tenth of a person, so its points saturate
            sooner and a wrong hand point cannot drag the arm.
        face_points: the face keypoints count together as at most this many points (a
            468-point face mesh weighs like the 68 points of COCO-WholeBody, not seven times more).
        min_conf: keypoints with confidence below this are ignored.
        min_keypoints: fewer usable keypoints than this: the person is not fitted.
        joint_weights: ``(name, weight)`` pairs multiplying the confidence of named keypoints.
            Points that datasets define differently (H36M's spine, thorax, neck and head top,
            mid-torso points) get less weight than the limb joints, since a body model's
            version of them sits elsewhere and would otherwise bend the torso to match.
    """

    sigma: float = 15.0  # bench_fit_h36m.py --jitter 5
    hand_sigma: float = 3.0
    face_sigma: float = 3.0
    face_points: int = 68
    min_conf: float = 0.05
    min_keypoints: int = 4
    # bench_fit_h36m.py --jitter 5
    joint_weights: tuple[tuple[str, float], ...] = (
        ("spine", 0.0), ("thorax", 0.3), ("neck_nose", 0.3), ("head_top", 0.3), ("pelvis", 0.3),
        ("neck", 0.3), ("mid_hip", 0.3), ("upper_neck", 0.3),
    )

    def __post_init__(self) -> None:
        for f in ("sigma", "hand_sigma", "face_sigma"):
            if not getattr(self, f) > 0:
                raise ConfigError(f"data {f}={getattr(self, f)} must be > 0 (percent of person height)")
        if self.face_points < 1:
            raise ConfigError(f"face_points={self.face_points} must be >= 1")
        if self.min_keypoints < 4:
            raise ConfigError(f"min_keypoints={self.min_keypoints} must be >= 4")


@dataclass(frozen=True)
class CameraStageConfig:
    """Stage 0: translation and global orientation on the torso keypoints, body pose fixed.

    Attributes:
        enabled: run it (else the fit starts from the similar-triangles initialisation).
        max_iters: iterations at most.
        depth_weight: pull of the depth towards its similar-triangles estimate
            (per ``(dz / z0)**2``, in data-term units).
    """

    enabled: bool = True
    max_iters: int = 10  # bench_fit_synthetic.py
    depth_weight: float = 100.0  # bench_fit_h36m.py --jitter 5

    def as_stage(self) -> StageConfig:
        """The stage it runs: the torso's reprojection and the depth anchor (``depth_weight``), no priors."""
        return StageConfig("camera", weights={"depth": self.depth_weight, "pose_prior": 0.0, "shape_prior": 0.0,
                                              "bending": 0.0}, torso_only=True,
                           optimize=("global_orient", "transl"), max_iters=self.max_iters)


@dataclass(frozen=True)
class HypothesesConfig:
    """Orientation hypotheses: the body starts turned by each yaw, all fitted in one batch.

    After the camera stage (torso only, cheap) the ``keep_yaws`` best yaws of each person go on,
    each started from ``pose_inits`` poses (the corpus mean pose and k-means centres of the pose
    corpus), so that limbs start in different depth basins; the lowest final energy wins.

    Attributes:
        yaws_deg: yaw angles (degrees, about the body's up axis; 0 = facing the camera).
        keep_yaws: yaws kept after the camera stage (0 = all).
        pose_inits: starting poses per kept yaw (1 = the mean pose only).
        limb_flips: after ``flip_after`` annealing stages, refit each person's best hypothesis
            once per mirrored limb bone (see :mod:`smplify.fitting.flips`) and keep the lowest
            energy.
        flip_after: annealing stages before the flips or the depth search (0 or >= the number
            of stages: neither).
        depth_search: after ``flip_after`` stages, enumerate every combination of limb depth
            flips (4 per limb, 256 per hypothesis, see
            :func:`smplify.fitting.flips.flip_combinations`) of each person's
            ``depth_search_hyps`` best hypotheses, score them at the next stage's weights without
            refitting (one batched evaluation), and refit only this many lowest-energy ones that
            differ by more than 5 cm at some joint (0 = off, the default: the final flips below
            find more). Takes precedence over ``limb_flips``.
        depth_search_hyps: the combinations of only this many lowest-energy hypotheses per
            person are enumerated (0 = all).
        retrieved: also start from this many corpus poses whose orthographic projection best
            matches the 2D keypoints, each at its own yaw (:mod:`smplify.fitting.retrieval`);
            then every yaw x mean-pose and retrieved start is fitted to the end (no pruning).
            0 = off.
        stage_keep: per annealing stage, how many of each person's hypotheses enter it (0 or
            missing = all): the ones of lowest energy at that stage's weights, scored once at
            the end of the previous stage without refitting. The depth search's refitted
            candidates count as the hypotheses of the stages after it.
        final_flips: after the last stage, every limb flip combination of each person's winner
            (256, :func:`smplify.fitting.flips.flip_combinations`) is scored at that stage's
            weights without refitting, and this many lowest ones that differ by more than 5 cm
            at some joint are refitted by the last stage again, in one batch with the winner
            continuing for as long; the lowest energy wins (0 = off). Flipping the winner, which
            has settled its torso and its other limbs, finds the depth basins that flipping an
            unfinished fit after stage 2 (``depth_search``) misses.
        final_flip_iters: that refit's iteration cap (0 = the last stage's).
    """

    yaws_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)  # bench_fit_synthetic.py (facing errors)
    keep_yaws: int = 2  # bench_fit_synthetic.py
    pose_inits: int = 4  # bench_fit_synthetic.py
    limb_flips: bool = False  # bench_fit_synthetic.py
    flip_after: int = 2
    retrieved: int = 4  # bench_fit_synthetic.py, bench_fit_h36m.py --jitter 5
    depth_search: int = 0  # bench_fit_h36m.py --jitter 5 over EM seeds (bench_prior_seeds.py)
    depth_search_hyps: int = 4
    stage_keep: tuple[int, ...] = (0, 0, 0, 2)  # bench_fit_h36m.py --jitter 5, the skier's 2D error
    final_flips: int = 4  # bench_fit_h36m.py --jitter 5 over EM seeds (bench_prior_seeds.py)
    final_flip_iters: int = 20  # bench_fit_h36m.py --jitter 5 over EM seeds (bench_prior_seeds.py)

    def __post_init__(self) -> None:
        if len(self.yaws_deg) < 1:
            raise ConfigError("at least one orientation hypothesis (yaw) is needed")
        if any(k < 0 for k in self.stage_keep):
            raise ConfigError(f"stage_keep={self.stage_keep}: every entry must be >= 0 (0 = all)")
        if self.depth_search < 0:
            raise ConfigError(f"depth_search={self.depth_search} must be >= 0")
        if self.final_flips < 0 or self.final_flip_iters < 0:
            raise ConfigError(f"final_flips={self.final_flips} and final_flip_iters="
                              f"{self.final_flip_iters} must be >= 0")
        if self.keep_yaws < 0 or self.pose_inits < 1:
            raise ConfigError(f"keep_yaws={self.keep_yaws} must be >= 0 and pose_inits={self.pose_inits} >= 1")


@dataclass(frozen=True)
class OptimizerConfig:
    """The batched L-BFGS (per-problem line search and convergence, see ``optimizer.py``).

    Attributes:
        history: L-BFGS memory (pairs kept).
        ftol: a problem converges when its energy falls by less than ``ftol * max(1, |E|)``
            in an iteration.
        gtol: ... or its largest gradient entry is below this.
        max_linesearch: trial steps per iteration before a problem is declared stuck.
        max_step: largest change of any parameter (rad, m, shape unit) in the first step.
        min_iters: iterations before ``ftol`` can stop a problem (the first steps, steepest
            descent and then one curvature pair, are often tiny and badly scaled).
        ftol_iters: ``ftol`` stops a problem only after this many small decreases in a row (one
            tiny, badly scaled step is not convergence: a video window far from its minimum,
            gradient 6e3, stopped at 80 px after 3 iterations on one).
        polish_iters: a person's winning hypothesis whose last stage stopped at its
            ``max_iters`` continues that stage for up to this many more iterations (0 = off, the
            default; ``smplify --converge`` sets 100), so that the returned fit has converged;
            the hypotheses are still compared at the cap. Off by default: 1.00-1.12x the time
            (the speed target) for a lower 2D error, the same Human3.6M mean.
        finger_scale, face_unit_scale: the optimiser moves the finger bones' rotations and the
            face units in these units (a diagonal preconditioner,
            :mod:`smplify.fitting.blocks`): their keypoints move far less per unit
            than the body's do.
        shape_scale: the same for the shape (1: image fits; scan registration sets its own,
            :class:`smplify.register.config.RegisterConfig`).
    """

    history: int = 10
    ftol: float = 1e-3  # bench_fit_synthetic.py (half the time of 1e-5)
    gtol: float = 1e-5
    max_linesearch: int = 8
    max_step: float = 0.2
    min_iters: int = 3  # bench_fit_h36m.py --jitter 5, the skier's stage 4
    ftol_iters: int = 2  # bench_video.py --clips two
    polish_iters: int = 0  # bench_fit_speed.py (the 1 s target); smplify --converge: 100
    finger_scale: float = 10.0
    face_unit_scale: float = 10.0
    shape_scale: float = 1.0

    def __post_init__(self) -> None:
        if not (self.finger_scale > 0 and self.face_unit_scale > 0 and self.shape_scale > 0):
            raise ConfigError(f"finger_scale={self.finger_scale}, face_unit_scale={self.face_unit_scale} and "
                              f"shape_scale={self.shape_scale} must be > 0")


@dataclass(frozen=True)
class PriorConfig:
    """Which priors to use.

    Attributes:
        pose_prior: one of :data:`POSE_PRIORS`. ``"auto"`` (default): the shipped GMM where one
            exists for the body's rig (anny), else the L2 prior (SMPL-family files).
            ``"gmm"``/``"vae"`` raise when that prior cannot be loaded (never silently replaced).
        pose_space: ``"axis_angle"`` (optimise the joint rotations) or ``"vae_latent"``
            (optimise the VAE's 32-D latent code; needs ``pose_prior="vae"``).
        bending: use the bending prior (elbows/knees bending the wrong way), if available.
        shape: use the learned shape prior if available, else an L2 pull to the mean shape.
        capsules: use the capsule interpenetration penalty, if available.
        gravity: use the gravity prior (:mod:`smplify.priors.gravity`: torso, thighs and shins
            against the world's up, the camera's pitch and roll marginalised), if available.
        gravity_sharpness: multiplies the prior's concentrations fitted to the mocap corpus.
        gravity_pitch_sd_deg, gravity_roll_sd_deg: the camera's pitch and roll prior (degrees;
            0 holds the camera level on that axis).
        gravity_fade_deg: ``(a, b)``: a person's gravity prior fades out as their 2D torso turns
            from ``a`` to ``b`` degrees off the image's up (a person lying across the image);
            Human3.6M's S5, sitting and leaning back, is at 60 and gains from the prior.
        hand_prior: use the finger prior (joint limits and DIP-PIP coupling,
            :mod:`smplify.fitting.terms.hand_prior`) on bodies with fingers; it replaces the
            pose prior's pull to rest on the hand bones.
        hand_coupling: the coupling's weight relative to the limits within that prior.
        hand_hinge: the weight of its pull of the fingers' twist and the hinge joints'
            ab/adduction to 0 (:meth:`smplify.priors.hand_prior.HandPrior.hinge`), relative to the
            limits.
        face_prior: use the weak face-unit prior (:mod:`smplify.fitting.terms.face_prior`) on
            bodies with face units.
    """

    pose_prior: str = "auto"  # bench_fit_synthetic.py; the shipped priors' rig
    pose_space: str = "axis_angle"
    bending: bool = True
    shape: bool = True
    capsules: bool = True  # bench_fit_synthetic.py, bench_fit_h36m.py --jitter 5
    gravity: bool = True  # bench_fit_h36m.py --jitter 5
    gravity_sharpness: float = 4.0  # bench_fit_h36m.py --jitter 5
    gravity_pitch_sd_deg: float = 15.0  # bench_fit_h36m.py --jitter 5
    gravity_roll_sd_deg: float = 5.0  # bench_fit_h36m.py --jitter 5
    gravity_fade_deg: tuple[float, float] = (60.0, 90.0)  # bench_fit_synthetic.py --roll 90
    hand_prior: bool = True
    hand_coupling: float = 1.0
    hand_hinge: float = 1.0
    face_prior: bool = True

    def __post_init__(self) -> None:
        if self.pose_prior not in POSE_PRIORS:
            raise ConfigError(f"unknown pose prior {self.pose_prior!r}; use one of {', '.join(POSE_PRIORS)}")
        if self.pose_space not in ("axis_angle", "vae_latent"):
            raise ConfigError(f"unknown pose space {self.pose_space!r}; use axis_angle or vae_latent")
        if self.pose_space == "vae_latent" and self.pose_prior != "vae":
            raise ConfigError("pose_space='vae_latent' needs pose_prior='vae'")
        a, b = self.gravity_fade_deg
        if not 0 <= a <= b <= 180:
            raise ConfigError(f"gravity_fade_deg {self.gravity_fade_deg}: need 0 <= a <= b <= 180 degrees")
        if not (self.hand_coupling >= 0 and self.hand_hinge >= 0):
            raise ConfigError(f"hand_coupling={self.hand_coupling} and hand_hinge={self.hand_hinge} must be >= 0")
        if self.gravity_sharpness <= 0 or self.gravity_pitch_sd_deg < 0 or self.gravity_roll_sd_deg < 0:
            raise ConfigError(f"gravity prior: sharpness {self.gravity_sharpness} must be > 0 and the pitch / "
                              f"roll deviations ({self.gravity_pitch_sd_deg}, {self.gravity_roll_sd_deg}) >= 0")


@dataclass(frozen=True)
class FitConfig:
    """All fitter settings.

    Attributes:
        data, camera, hypotheses, optimizer, priors: see their classes.
        stages: the annealing schedule after the camera stage.
        hands: fit hand keypoints when the input and the body model have them (SMPLify-X mode).
        face: fit face keypoints likewise; ``None`` (the default): in SMPLify-X mode's stages only
            (:mod:`smplify.fitting.hands_face`), not in the body's stages.
        hands_face_model: ``"auto"``: a body model with fingers and a face over a body model
            (``anny-hands-face``) is fitted in SMPLify-X mode (:mod:`smplify.fitting.hands_face`),
            any other body alone; ``"on"``: also ``anny``, on ``anny-hands-face`` (the result
            names it); ``"off"``: the given body alone, whatever it is.
        hands_face_stages: in SMPLify-X mode, the stages run on the hands-face body after the
            body's search (:data:`HANDS_FACE_STAGES`).
        silhouette_stages: stages run on each person's winner after the search, for the
            silhouette term (:func:`smplify.fitting.silhouette_rows.with_silhouette`; none by
            default).
        hands_face_keep: each person's hypotheses (of lowest energy at the end of the body's
            search) that go on to those stages; of them, the one of lowest body energy wins.
        finger_start_deg: in SMPLify-X mode, the flexion the fingers of a hand with points start
            the hands stage from (:meth:`smplify.priors.hand_prior.HandPrior.curled`; 0: flat).
            Flat is where a finger bent towards the palm and one bent away project alike, and
            flexed fingers were fitted bent backwards (n=24, seeds 0-2, 2-3 / 1-1.5 m: finger
            error 8.8-9.4 / 7.6-8.5 deg against 11.2-13.4 / 9.9-15.5 flat).
        face_solve_iters: after each of those stages, Gauss-Newton steps on the face units, the
            head's rows and the shape, the rest of the body held (:mod:`smplify.fitting.face_solve`;
            0: none).
        face_solve_shape: whether the solves that a stage follows (not the last) free the shape
            (n=24, 1-1.5 m: face r 0.80 against 0.77 held; 2-3 m: body PA-MPJPE 33.2 / 33.3 mm
            held, 33.3 body-only).
        face_identity_ridge: in the last solve, the face's own shape offset (a nuisance the
            units are solved with, not applied to the body: the body's shape cannot give every
            face its proportions), its ridge per shape value^2 and px^2 per face point; ``None``:
            none (n=24, seeds 0 and 1, 1-1.5 m: face r 0.857 / 0.870 against 0.800 / 0.814; 2-3 m:
            0.70 against 0.62; docs/tuning.md).
        face_identity_min_px: that offset only for faces spanning this many pixels or more; on
            smaller ones no unit moves a point by more than a detector's noise, and the points'
            fit is what is left to have (COCO-WholeBody faces of 21-29 px: face error 6.9 %
            of the box with the offset, 4.7 % without); ``inf``: never.
        init_pose: ``"mean"`` (start from the pose corpus' mean pose) or ``"rest"``.
        fixed_shape: names of shape parameters (the body model's ``shape_names``) held at their
            starting value (the model's default, or a video track's shape) instead of fitted;
            ``None`` (default): the model's ``default_fixed_shape`` for single images (anny and
            SMPL: none) and its ``sequence_fixed_shape`` in video windows (anny: its 9 local
            changes, :data:`smplify.body.anny_model.LOCAL_NAMES`); ``()`` fits every one.
        threads: ``torch.set_num_threads`` during a fit (0 = leave torch's setting). 1 by default:
            a single image's batch (people x hypotheses) is small, and several threads on a busy
            2-core laptop were measured up to 20x slower than one.
    """

    data: DataConfig = field(default_factory=DataConfig)
    camera: CameraStageConfig = field(default_factory=CameraStageConfig)
    stages: tuple[StageConfig, ...] = DEFAULT_STAGES
    hypotheses: HypothesesConfig = field(default_factory=HypothesesConfig)
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    priors: PriorConfig = field(default_factory=PriorConfig)
    hands: bool = True
    face: bool | None = None
    hands_face_model: str = "auto"
    hands_face_stages: tuple[StageConfig, ...] = HANDS_FACE_STAGES
    hands_face_keep: int = 1
    finger_start_deg: float = 25.0  # bench_fit_hands_face.py; docs/tuning.md, hands and face
    face_solve_iters: int = 4  # bench_fit_hands_face.py; smplify.fitting.face_solve
    face_solve_shape: bool = True  # docs/tuning.md, hands and face
    face_identity_ridge: float | None = 1.0  # smplify.fitting.face_solve
    face_identity_min_px: float = 40.0  # docs/tuning.md, hands and face
    silhouette_stages: tuple[StageConfig, ...] = ()
    init_pose: str = "mean"  # bench_fit_synthetic.py
    threads: int = 1  # bench_fit_speed.py on a busy 2-core host
    fixed_shape: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.stages) < 1:
            raise ConfigError("the schedule needs at least one stage")
        if not isinstance(self.fixed_shape, (tuple, type(None))):
            raise ConfigError(f"fixed_shape={self.fixed_shape!r}: give a tuple of shape parameter names")
        if self.hands_face_keep < 1:
            raise ConfigError(f"hands_face_keep={self.hands_face_keep} must be >= 1")
        if self.hands_face_model not in ("auto", "on", "off"):
            raise ConfigError(f"hands_face_model={self.hands_face_model!r}: use 'auto', 'on' or 'off'")
        if self.init_pose not in ("mean", "rest"):
            raise ConfigError(f"init_pose={self.init_pose!r}: use 'mean' or 'rest'")

    def replace(self, **changes) -> "FitConfig":
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def without_camera(self) -> "FitConfig":
        """A copy with the camera stage off (fits that start from fitted cameras)."""
        return self.replace(camera=dataclasses.replace(self.camera, enabled=False))


def _parse(cur, text: str, full: str, key: str = ""):
    """``text`` parsed like the current value ``cur`` (a bool, number, string or numeric tuple);
    ``fixed_shape`` takes comma-separated shape names, empty for none held, ``default`` for the
    body model's own."""
    try:
        if key == "fixed_shape":
            if text.lower() == "default":
                return None
            return tuple(v.strip() for v in text.split(",") if v.strip())
        if isinstance(cur, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError("expected true or false")
            return text.lower() in ("true", "1")
        if isinstance(cur, (int, float, str)):
            return type(cur)(text)
        if isinstance(cur, tuple) and cur and all(isinstance(v, int) for v in cur):
            return tuple(int(v) for v in text.split(",") if v)
        if isinstance(cur, tuple) and all(isinstance(v, (int, float)) for v in cur):
            return tuple(float(v) for v in text.split(",") if v)
        raise ValueError(f"cannot set a {type(cur).__name__} from text")
    except ValueError as e:
        raise ConfigError(f"--set {full}: {e}") from None


def _override(obj, path: list[str], text: str, full: str):
    """``obj`` with the field at ``path`` set from ``text`` (parsed like the field's current value)."""
    key, rest = path[0], path[1:]
    if isinstance(obj, Mapping):  # a stage's weights: any registered term's (checked by the stage)
        if rest:
            raise ConfigError(f"--set {full}: {key!r} is a term weight, not a group of settings")
        return {**obj, key: _parse(float(obj.get(key, 0.0)), text, full)}
    if isinstance(obj, tuple):
        if not key.isdigit() or int(key) >= len(obj):
            raise ConfigError(f"--set {full}: {key!r} is not an index below {len(obj)}")
        i = int(key)
        val = _override(obj[i], rest, text, full) if rest else _parse(obj[i], text, full)
        return obj[:i] + (val,) + obj[i + 1:]
    if not dataclasses.is_dataclass(obj) or key not in {f.name for f in dataclasses.fields(obj)}:
        fields = [f.name for f in dataclasses.fields(obj)] if dataclasses.is_dataclass(obj) else []
        hint = difflib.get_close_matches(key, fields, n=1)
        hint = f"; did you mean {hint[0]!r}?" if hint else ""
        if isinstance(obj, StageConfig) and key in term_names():
            hint = f"; term weights are under weights ({full.replace(key + '=', 'weights.' + key + '=', 1)})"
        raise ConfigError(f"--set {full}: no setting {key!r} here{hint} (fields: {', '.join(fields) or 'none'})")
    cur = getattr(obj, key)
    if rest:
        return dataclasses.replace(obj, **{key: _override(cur, rest, text, full)})
    return dataclasses.replace(obj, **{key: _parse(cur, text, full, key)})


def apply_overrides(cfg: FitConfig, items) -> FitConfig:
    """``cfg`` with ``"dotted.path=value"`` overrides applied in order, for experiments.

    Paths name dataclass fields, tuple entries by index (``stages.3.max_iters=20``) and a stage's
    term weights by name (``stages.3.weights.pose_prior=0.5``); values are
    parsed like the field's current value (numbers, ``true``/``false``, comma-separated
    numbers for tuples such as ``yaws_deg`` or ``stage_keep``, comma-separated names for
    ``fixed_shape``).

    >>> apply_overrides(FitConfig(), ["hypotheses.depth_search=4", "stages.0.max_iters=9"]).stages[0].max_iters
    9
    """
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: use PATH=VALUE, e.g. hypotheses.depth_search=4")
        path, text = item.split("=", 1)
        cfg = _override(cfg, path.strip().split("."), text.strip(), item)
    return cfg
