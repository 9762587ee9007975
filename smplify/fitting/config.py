"""Typed settings of the fitter: one frozen dataclass per part, nested in :class:`FitConfig`.

Every weight here multiplies a term of :mod:`smplify.fitting.terms`. The data term is measured in
*percent of the person's 2D extent* (so a weight means the same for a 300 px and a 3000 px
person): a keypoint off by 1 % of the height costs 1 before robustification.

Tuning record (``tests/benchmarks/bench_fit_synthetic.py``, seed 0, 2 px noise, 10 % dropped,
one thread; numbers are mean PA-MPJPE in mm on 12-30 fits, so +-3 mm is noise):

- pose start: rest pose 80 (L2 prior) -> corpus mean pose 59 (L2) / 46 (GMM);
- learned prior: GMM 46-48, VAE 48-50, L2 59-61, none 53; GMM is the default;
- prior weight scale x0.1 / x1 / x3 (all stages): 49 / 46 / similar; x1 kept;
- iterations per stage 10/15/15/15/30 (camera, stage 1-4) with ``ftol=1e-3`` against 25/30/30/30/40
  with ``ftol=1e-5``: 48.4 vs 47.1 at half the time; the shorter schedule is the default;
- hypotheses: 4 yaws (22 % facing errors with one) -> camera stage -> best 2 yaws x 4 k-means pose
  starts: 47.7 -> 44.8; + 4 retrieved corpus starts (:mod:`smplify.fitting.retrieval`): 47.0 -> 41.9
  on the same 30 fits (8 retrieved: 43.2, slower);
- limb depth flips after stage 1 / 2 / 3: 55.7 / 49.8 / 48.2 against 47.0 without: off by default
  (with retrieval, 50 fits: 37.3 with flips against 38.2 without: noise, still off);
- stage 4 at most 20 iterations instead of 30: same accuracy on 16 fits (59.2 vs 59.3), 12 % faster,
  but a close-up person with the feet cut off (``tests/fitting/test_fit.py``) stopped at the cap
  with 3.8 px instead of 3.0 px: 30 kept (the stage still ends earlier when it converges);
- capsule weight 1 -> 0.1 (stages 2-4): synthetic 2 px, 50 fits: 38.2 -> 34.9 (off: 37.4); H36M GT 2D
  (``bench_fit_h36m.py`` over 3 yaw offsets, 12 fits): 96.7 -> 81.2 mm (off: 78.8). At full weight
  the capsules pushed arms held across the chest (S7 Greeting) out towards the camera (153 -> 86).
- limb depth search (``HypothesesConfig.depth_search``; after stage 2 the 4 best hypotheses x 256
  limb flip combinations are scored without refitting, the 8 lowest distinct ones refitted): H36M
  GT 2D over ``--yaw-offsets 0,15,30,45,60,75`` (24 fits) 88.1 -> 78.6 mm (all 8 hypotheses'
  combinations: 77.5; 24 refitted: 79.4; 2 hypotheses: 79.9); synthetic 2 px, 50 fits: 36.4 -> 36.7
  (p90 57.6 -> 52.9, noise); 1.03-1.15x the time (``bench_fit_speed.py --compare-depth-search``).
  On by default for images; the video reference fit turns it off (see ``smplify.video.sequence_fit``).
- hypotheses rolled in the image plane along the 2D hips -> shoulders direction
  (:func:`smplify.fitting.init.torso_roll`) and retrieved starts keeping the in-plane rotation of
  their 2D alignment: H36M (24 fits) 78.6 -> 70.9 mm (S5, lying, 48 -> 43 mm and 2.6 -> 1.8 px);
  synthetic 2 px 36.7 -> 36.2; bodies upside down in the image (``tests/fitting/test_fit.py``) end
  the right way up (cosine of the up axes 0.46-0.76 -> 1.0).
- shape prior x0.1 in every stage: H36M 70.9 -> 70.5 (noise): not kept.
- capsules again, with the depth search and the roll starts: H36M (24 fits) off 77.2 / 0.1 70.9 /
  0.3 86.1; synthetic 2 px off 36.8 / 0.1 36.2: 0.1 kept.
- GMM with 4 or 16 components instead of 8 (same corpus and EM, trained for the test only):
  H36M 70.9 -> 82.4 / 88.1: 8 kept.
- H36M shoulders 25 % of the way from the arm-bone heads to the clavicle heads (H36M's shoulder
  width): 88.1 -> 86.6 without the depth search, 77.5 -> 89.7 with it: not kept.
- anny's 9 local changes (skeleton lengths and widths) fitted (``fixed_shape=()``) against held
  at 0: H36M (24 fits) 75.0 vs 69.6-71.0 mm, though the truth's basins (``--truth-start``) drop from
  31-44 to 18-41 mm; their prior x0.2 / x5: 75.1 / 80.0. Synthetic 2 px with true local changes
  of sd 0.3 (``--local-changes-sd 0.3``): 41.7 fitted vs 43.1 held; with none: 35.3 vs 36.2 (noise).
  Video (``bench_video.py --clips two``): the sequence's 2D error over the first 60 frames 3.76 px
  fitted vs 3.26 held (x1.23 / x1.03 the per-frame fits'); fitted only in the windows (the
  single-frame reference fit holding them) 3.53 px (x1.11), and the single person 4.81 vs 4.65 px.
  Held by default then (anny's ``default_fixed_shape``); fitted in single images since the
  20-seed comparison below.
- a flat-bottomed pose prior, ``0.1 E + 0.9 softplus(E - tau)`` (the fits' GMM energies are 14-22
  where the corpus' median pose costs 47): H36M (24 fits) tau 20 / 35: 96.3 / 86.7 against 69.6.
- the GMM refitted with each motion file's frames weighted by ``1/sqrt(n)`` / ``1/n`` (fewer
  playground and locomotion frames): H36M 82.8 / 86.4: not kept.
- only each person's best hypothesis (scored at stage 4's weights) goes through stage 4
  (``HypothesesConfig.stage_keep=(0, 0, 0, 1)``), and ``ftol`` stops a problem only after 3
  iterations (``OptimizerConfig.min_iters``; before, a lone problem could stop after a tiny
  steepest-descent step and one badly scaled quasi-Newton step: the skier's stage 4 ended after 2
  iterations at 3.3 px instead of 2.4). Against the previous default: H36M (24 fits) 70.2 -> 66.9
  mm (4 frames 69.9 -> 68.0; BlazePose 2D 110.1 -> 116.1, S5 109 -> 138); synthetic 2 px, 50 fits
  36.1 -> 36.5 mm, 2D 2.43 -> 2.48 px; video two people x1.03 -> x1.05; 0.90-0.95x the time
  (``bench_fit_speed.py --against optimizer.min_iters=0 --against hypotheses.stage_keep=0``): one
  problem's evaluation costs 70-80 % of eight's, as the cost is per operation, not per problem.
  Keeping 2 in stage 4: H36M 69.3. Keeping 4 of 8 in stage 2: 0.94-0.97x the time.
  Stage 4 at 20 iterations on top: H36M 66.2, synthetic 37.5 mm but 2.61 px, and the per-frame
  video fits' 2D error 3.30 -> 3.65 px, for 0.83-0.85x the time: 30 kept.
- stage caps (cold L-BFGS, stage 4 kept to 1): stages 1-3 at 10 / 12 / 15 / 20 iterations: H36M
  88.7 / 96.9 / 66-68 / 82.7 mm (synthetic at 12: 38.0, at 20: 41.7 on 30 fits); stage 1 alone at 10: 79.5; stage 3 alone at 10: 76.1; ``ftol`` 3e-3: 80.7 (and
  synthetic 44.1): H36M swings by +-10 mm between such neighbours (4 frames whose winners jump
  between basins), so these are chosen on the synthetic benchmark and H36M is reported.
- each stage warm-started with the previous stage's L-BFGS curvature history: no fewer
  evaluations at equal iterations (stages 2-3: 24 and 21 evaluations against 22 and 23), not kept.
- hand-written backward passes for the inner loop (same values and gradients, 0.76-0.85x the time
  per evaluation) moved rounding, and with it H36M's S5 from its 42.7 mm basin to 72.4 (4 frames
  68.0 -> 75.4): *any* one of those changes alone does it, even the GMM's (gradients equal to
  1e-13). ``bench_fit_h36m.py --jitter 5`` (the ground-truth 2D moved by 0.3 px of noise, 5 more
  runs) shows the 68.0 was a lucky run: the old code scores 81.6 mm over those 24 fits (runs 68.0 -
  88.7), the new 80.1 (75.4 - 91.6). H36M figures are compared on ``--jitter 5`` from here on.
- stage 4 keeps each person's best 2 (``stage_keep=(0, 0, 0, 2)``), not 1: with one, the skier's
  winner after stage 3 ended stage 4 at energy 84.2 and 3.2 px; with 2, 76.7 and 2.7 px (all 8:
  74.8 and 2.6 px). Synthetic 2 px, 50 fits: 35.9 mm / 2.48 px against 35.6 / 2.50; H36M
  (``--jitter 5``) 80.9 against 80.1; 1.06x the time.
- ``ftol`` stops a problem only after 2 small decreases in a row (``OptimizerConfig.ftol_iters``):
  with one, a video window far from its minimum (energy 79k, gradient 6e3) stopped after 3
  iterations at 80 px, and the two-person clip scored 1.46x the per-frame 2D error (1.04x with
  2). Synthetic 34.4 mm / 2.44 px, H36M (``--jitter 5``) 78.2 mm; 1.02-1.03x the time.
- gravity prior (:mod:`smplify.priors.gravity`, ``StageConfig.gravity=1`` in stages 1-4 and the
  video windows, camera stage without it): H36M (``--jitter 5``) 78.2 -> 68.5 mm (S5 74 -> 44,
  S1 84 -> 74); ``--truth-start`` turns S5, S7 and S8 into search problems (the truth's basin now
  has the lower energy; S1 stays an objective one). Concentration scale
  (``priors.gravity_sharpness``) 3 / 4 / 6: 71.7 / 69.1 / 75.5 (5 degree grid); pitch sd 10 / 15:
  71.7 / 69.1; roll sd 0 / 5 / 10: 69.6 / 69.1 / 71.7; grid step 5 -> 2.5 degrees (less ripple):
  69.1 -> 71.4 (noise), then 68.5 with the one-node gradient. Prototypes before it (as extra
  terms): known gravity with ``30 (1 - cos)`` per segment 63.9 (the bound for a known camera),
  the camera held level 71.0, a learned 5-D GMM of the segments' cosines 71-79, the torso alone
  84. Synthetic 2 px, 50 fits: 35.6 mm / 2.49 px against 34.4 / 2.44 without (its bodies stand
  with an upright pelvis whatever the pose); video two people 2D x0.98, single person per-frame
  jitter 140 -> 68; 1.04-1.10x the time. Also measured and not kept: the bending prior as a
  hyper-extension hinge only (``exp(relu(-phi)) - 1`` or ``2 relu(-phi)^2``, no reward for
  bending): H36M 84.5 / 84.4 without gravity, 77.1 with it; stage 1 bending 10: 78.8; stage 1
  pose prior 10 / 20 with gravity: 75.4 / 80.3; a factorised pose prior (one GMM per limb and
  the torso, or per half body): 77.2 / 83.1. A heavy-tailed gravity prior (each segment's von
  Mises-Fisher mixed with a uniform density, both fitted by EM: kappa 25.4 / 14.6 / 7.2, uniform
  weight 0.12 / 0.23 / 0.01 for torso / thighs / shins) at sharpness 1 / 2 / 3 / 4: 78.7 / 84.1 /
  82.7 / 88.2 (S5 back at 78-88): not kept; the pure density's unbounded cost is what settles S5.
  More segments (Spine1 -> Neck, and Neck -> Head): 74.1 / 75.1 (S8 85).
- the gravity prior fades out per person as the 2D body axis turns from 60 to 90 degrees off the
  image's up (``PriorConfig.gravity_fade_deg``): synthetic bodies turned 90 degrees in the image
  (``bench_fit_synthetic.py --roll 90 --n 30``) 61.1 mm (median 63.2) with the prior everywhere,
  55.6 (44.6) with the fade, 58.0 (42.8) without the prior; at ``--roll 45`` 43.6 against 42.7.
  A whole-body uniform floor instead (``p = 0.95 p_upright + 0.05 (4 pi)^-5``): H36M 76.0 (S5
  back at 80; its 2D torso is at 60 degrees, so the fade starts there). H36M with the fade: 68.5.
- ``bench_fit_h36m.py`` now undistorts the 2D with the camera's lens coefficients (up to 2.4 px):
  68.5 -> 68.4 mm, 78.2 -> 81.0 without the gravity prior (``--keep-distortion``: as before).
- the gravity prior weaker in the last stage (a basin selector only): stage 4 at 0 / 0.25 / 0.5:
  H36M 75.2 / 73.5 / 72.1 (S1 87 / 83 / 80), stages 3-4 at 0.5: 71.3; kept at 1. It costs some 2D
  fit on seated people (a COCO photo of two: 2.6 / 2.5 px against 1.9 / 2.0 without, the same 3D
  posture); over the 21 people of the shared COCO and MPII photos the median 2D error is 2.75
  against 2.48 px and the mean 2.93 against 2.99. Stage 1 pose prior 20 / 30: 76.7 / 76.1; all 8
  hypotheses through stage 4: 70.1; stage 4 at 60 iterations: 75.0.
- the hypotheses' start roll and the gravity fade share one 2D body axis
  (:func:`smplify.fitting.init.torso_roll` now falls back on one hip or shoulder, then knees,
  ankles, ears or the nose, where it used to start upright): ``--roll 90`` 55.6 / 58.0 -> 53.5 /
  54.9 mm with / without the gravity prior; synthetic 2 px 35.6 -> 35.5 mm; H36M unchanged (68.4).
- ``bench_fit_h36m.py --truth-start`` compared the truth's basin, refined for 200 iterations,
  with the winner as fitted, and stage 4 stops at 30: refined alike, S7's winner falls from 39.7
  to 30.9 (the truth's basin: 34.9), so S1 and S7 are objective problems and S5 and S8 search
  ones (S8 by 0.3). Measured there and not kept (H36M ``--jitter 5``, 68.4 mm): the GMM refitted
  with a covariance floor of 0.01 / 0.03 rad^2 instead of 0.001: 90.1 / 85.8; data weight of
  the thorax 1: 74.7; of the thorax, neck_nose and head_top 1 / 0.1: 85.4 / 70.0; head_top 0:
  71.1; 8 retrieved starts: 69.4; the depth search refitting 16: 68.0, or enumerating every
  hypothesis: 69.6; the depth search after stage 3: 76.1; stage 4 pose prior 0.5 / 2: 70.3 /
  77.6; stage 4 pose prior and bending 0.5: 70.2; the VAE prior: 83.6.
- each person's winner continues its last stage when it stopped at the cap
  (``OptimizerConfig.polish_iters=100``, ``smplify --converge``; off by default, since it puts
  the skier at 1.05 s against 0.94 in the same run, over the 1.0 s target): H36M 68.4 -> 68.4
  mm (S7 84.3 -> 75.9 and 3.6 -> 2.8 px; S1 74.2 -> 79.7 and S8 72.9 -> 75.0 with lower
  energies: the objective's own minima); synthetic 2 px 35.5 -> 35.3 mm, 2.47 -> 2.43 px; the
  skier (``smplify samples/skier.jpg``) 2.78 -> 2.65 px; 1.00-1.12x the time. With stage 4 at
  20 iterations before it: H36M 71.7, synthetic 35.7 mm / 2.47 px. Video (``bench_video.py``,
  the sequence windows do not polish): the per-frame fits' 2D error 3.38 -> 3.07 px (two people)
  and 5.03 -> 4.85 px (single person), so the sequences score x1.075 and x0.96 against them
  (3.30 and 4.65 px).
- the clavicles retargeted rest-to-rest instead of by direction (see
  :mod:`smplify.priors.retarget`: matching the direction of CMU's clavicle, 8-26 degrees above
  horizontal at rest, turns anny's, 10 degrees below, up by ~30 degrees, so the corpus' mean pose
  has its shoulders 7 cm higher than anny's rest: mid-hip to mid-shoulder 49 cm, where anny's
  rest and Human3.6M's subjects S1 / S5 / S7 have 40-43), corpus, GMM, retrieval and starts
  rebuilt from it: H36M (``--jitter 5``) 68.4 -> 86.4 mm (S1 74 -> 47, S8 73 -> 63, but S5 42 ->
  86 and S7 84 -> 150: its torso pitched 20 degrees back and the left elbow in front), though
  the truth's basins (``--truth-start``) improve from 36 to 32 mm on average; BlazePose 2D 112.3
  -> 105.0; synthetic 2 px 35.5 -> 37.1 mm; the shared COCO and MPII photos' median 2D error
  2.75 -> 2.44 px (mean 2.93 -> 2.95). With 15 degrees of elevation kept at rest (the mean
  pose's shoulders at H36M's height below the thorax): H36M 88.1. With the new corpus, also
  H36M's shoulders moved 25 % towards the clavicle heads / 27 % towards the neck base (its 0.26 m
  shoulder width): 82.9 / 83.6; the thorax at the clavicle heads, or half way: 83.1 / 84.3; no
  thorax, neck or head points: 91.6; 8 retrieved starts, 4 hypotheses in stage 4, 16 refitted
  depth candidates, the polish: 85.1 / 85.4 / 79.8 / 87.7; stage 4 pose prior 0.5: 87.4; capsules
  0.3 / 0: 82.7 / 94.2; the GMM's arm deviations x1.5: 86.7; torso length fitted: 85.4; gravity
  sharpness 3 / 6: 85.3 / 82.3; pitch sd 10 / 25: 86.1 / 84.3; no gravity prior: 84.6; stage 1
  pose prior 20 / 80: 79.2 / 83.4; the depth search after stage 3: 76.9; data sigma 20: 75.0,
  with H36M's shoulders 25 % towards the clavicle heads 73.4. With sigma 20, S1, S5 and S8 come to
  46.8, 41.2 and 61.4 mm (49.8 on average, 63.1 with the default), but S7 stays at 128-161 in
  every setting tried: its truth's basin costs 57 against the winner's 41 (the GMM: 45 against
  21, most of it the left upper arm held back), where the default's costs 35 against 31. Not
  kept; on the default, sigma 17.5 / 20 gives 76.1 / 77.9.
- the same rest-to-rest corpus with a 16-component GMM: kept (``train_gmm(k=16)``,
  :data:`smplify.priors.mocap.REST_RELATIVE_BONES`). The GMM's EM start (``--seed``, 0 for the
  shipped files) moves H36M by +-10 mm, so each variant was trained with 5 seeds (H36M ``--jitter
  5``, mm, seeds 0 / 1 / 2 / 3 / 4): the previous corpus with 8 components 68.4 / 80.7 / 70.5 /
  89.3 / 88.9 (mean 79.6: its shipped 68.4 was its luckiest seed); rest-to-rest with 8: 86.4 /
  74.3 / 84.8 (mean 81.8); rest-to-rest with 16: 63.6 / 61.9 / 84.4 / 80.9 / 71.3 (mean 72.4).
  Seed 0 only: 12 components 71.7 (with sigma 20), 24: 81.3; the previous corpus with 16: 79.6.
  The shipped seed 0 against the previous default: H36M 68.4 -> 63.6 mm (S1 74.2 -> 46.3, S5
  42.1 -> 30.2, S7 84.3 -> 85.6, S8 72.9 -> 92.2; one run 67.6 -> 63.6), the truth's basins 36
  -> 32; BlazePose 2D 112.3 -> 105.9; synthetic 2 px 35.5 -> 37.9 mm, 2.47 -> 2.62 px (its test
  poses changed with the clavicles); the shared COCO and MPII photos' median / mean 2D error
  2.75 / 2.93 -> 2.61 / 3.01 px; the skier 0.925 -> 0.962-0.988 s in the same session (the GMM's
  16 components). Then, on the current priors (H36M 63.6): 16 refitted depth candidates / 8
  retrieved starts / 4 hypotheses through stage 4 / data sigma 20: 63.5 / 66.0 / 62.7 / 65.0
  (S8, whose truth's basin ties with the winner, at 91.6-95.2 in all): not kept.
- also measured on the default (H36M ``--jitter 5``, 68.4 mm) and not kept: data sigma 10 / 25:
  97.3 / 75.8; the camera stage's depth weight 30 / 300: 76.5 / 72.3, its 20 iterations: 71.2;
  8 yaws: 68.6; pelvis weight 1: 73.1; no thorax, neck or head points: 69.7; a depth pull in
  stages 1-4 (``StageConfig.depth``) 1 / 10: 72.4 / 73.4; H36M shoulders 25 % towards the
  clavicle heads: 77.8, 27 % towards the neck base: 80.7; the thorax at the clavicle heads: 73.2;
  the GMM's arm deviations x1.5: 94.1; torso length fitted: 72.3; the posterior mean over all 8
  hypotheses run through stage 4 (3D keypoints weighted by ``exp(-(E - E_min) / T)``) T = 0 / 0.5
  / 1 / 2 / 4: 70.1 / 68.2 / 68.4 / 69.6 / 72.7; the best of those 8 hypotheses by PA-MPJPE
  (an oracle, one run): 65.3 (S1 66, S5 44, S7 87, S8 64): no hypothesis of S7 comes near its
  truth's basin (30-46 mm), from the first stage on.
- one camera shared by the people of an image (a prototype, not kept): after the fits, every
  person's final hypotheses ran stage 4 again with, as the gravity prior's distribution over the
  camera's pitch and roll, the pitch / roll prior times the other people's likelihoods on its
  grid (people with 3 or more knees and ankles seen). On the shared COCO, MPII and PoseTrack
  photos the people's implied pitches stay as spread as before (one crowd: 15, 43, 30, 5, -7
  degrees; 15, 40, 30, 5, -2 shared). On synthetic images of 3 people under a camera looking down
  45 degrees (12 images, 2 px): PA-MPJPE 46.1 -> 43.0 mm and the bodies' up axes 9.0 -> 7.4
  degrees off, but the same refit with each person's own prior gives 43.2 mm and 7.7: the gain
  is the extra iterations (at 30 degrees: 34.0 -> 33.8 mm), for +0.25-0.4 s per image. Each
  person's own segments outweigh the others' evidence about the camera.
- the GMM's EM seed (``tests/benchmarks/bench_prior_seeds.py --seeds 0-9``: the GMM retrained with
  each seed, H36M ``--jitter 5`` on each): 63.6 / 61.9 / 84.4 / 81.0 / 71.2 / 84.3 / 82.9 / 82.3 /
  78.0 / 76.4 mm, mean 76.6 (sd 8.4); per frame S1 46-50 in every seed, S5 28-80, S7 86-170, S8
  74-92. The shipped seed 0 is the second best of the ten. Choosing the seed by the GMM's held-out
  (validation split) log-likelihood is no better (rank correlation with the H36M error -0.49; the
  likeliest seed, 1, scores 61.9, the third, 7, 82.3). The component count over seeds 0-4
  (``--components``): 8: 78.3 (sd 9.8), 12: 71.8 (sd 4.0), 16: 72.4 (sd 9.7), 24: 80.1 (sd 4.1);
  16 kept. Also over EM seeds 0-3, against 72.7 for the shipped recipe: a covariance floor of 0.01
  rad^2 76.1; the train and validation splits together 84.8 (S7 128-140 in every seed). Fitter
  settings over the same GMMs of seeds 0-4 (``--keep DIR --reuse``, against 72.4): 4 hypotheses
  through stage 4 71.5, 8 retrieved starts 71.9, stage 4 pose prior 0.5 / 2: 71.5 / 73.2, data
  sigma 20: 72.0, stage 1 pose prior 10 / 20 / 30: 70.3 / 69.8 / 71.4. Stage 1 at 20 over all ten
  seeds: 74.1 against 76.6 (67.1 / 66.4 / 72.0 / 74.4 / 68.9 / 82.0 / 79.5 / 78.2 / 76.7 / 75.9: 8
  of the 10 seeds better, but the two best, 0 and 1, worse by 3.5 and 4.5 mm; synthetic 2 px 37.8
  against 37.9 mm). Not taken: the shipped GMM (seed 0) scores 63.6 with 40 and 67.1 with 20, and
  8 of 10 is weak evidence (a sign test's p is 0.11); the lead to try with the next change of the
  corpus. Seeds 10-19 (decided beforehand: take it if 7 of these 10 improve and the mean over all
  20 by 2 mm): 85.9 / 67.7 / 70.3 / 82.2 / 73.5 / 81.2 / 78.8 / 51.0 / 80.6 / 82.9 (mean 75.4)
  with 40, 88.8 / 71.1 / 68.4 / 77.2 / 83.9 / 72.1 / 75.8 / 53.4 / 72.5 / 77.1 (74.0) with 20: 6 of
  10 better, over all 20 seeds 76.0 (sd 9.2) against 74.1 (sd 7.5), 14 better: not taken. The
  shipped seed 0 is the third best of the 20. Stage 1 at 20 also puts the shared COCO and MPII
  photos' median / mean 2D error at 2.68 / 3.06 px against 2.61 / 3.01, the skier at 2.42
  against 2.52 px. The components of 5 seeds' GMMs pooled (80 components, weights / 5): seeds 0-4 61.8,
  seeds 5-9 82.8; their 5 energies averaged: seeds 0-4 75.6. The GMM energy as the mixture's
  negative log-likelihood (a soft minimum over components at temperature 1 / 3, instead of the
  best component's): 64.1 / 75.1 against 63.6. Gravity sharpness 5 / 6: 63.6 / 67.2. Stage 1 pose
  prior 10 / 20: 67.9 / 67.1, though from the body fitted to the ground truth the default stage 1
  (40) takes S7 from 27 to 81 mm and S8 from 28 to 120 (10 / 3: S7 28 / 28, S8 46 / 37 at the
  end).
- how far the truth lies from the corpus (``bench_fit_h36m.py --corpus-nearest``: the closest of
  all 41,508 corpus poses, every split and its mirror, in anny's rest shape): S1 45.5, S5
  114.8, S7 86.9, S8 74.1 mm (mean 80.3; the fits: 46.3, 30.2, 85.6, 92.2). S7's left upper arm
  (held back, the hand on the belly) is 44 degrees from that joint's rotation in every pose of
  the corpus' train split and its mirror (33 over every split); no other joint of S7 or S8 is more than 9 degrees from the corpus. S8 from the truth's
  body through all four stages ends at 95 mm with energy 59.8, below its truth's basin (62.5)
  and the fit's winner (62.6): the same data term (13.7 against 13.8), a GMM term 4.4 lower.
- more prior and keypoint variants judged over EM seeds (``bench_prior_seeds.py``; against the
  shipped recipe's 76.6 over seeds 0-9 and 76.0 over 0-19), none kept: the GMM trained on a
  pose-space thinning of its training set (a frame kept only when some joint is more than 15
  degrees from every kept frame's: 28,846 -> 9,465 frames, so fewer near-identical walking
  poses), seeds 0-9: 77.7 (S7 133 on average, as before); one broad component added to each
  seed's GMM (the training poses' mean and 4x / 16x their covariance, weight 0.05: an outlier
  density for poses the corpus lacks), seeds 0-9: 74.3 / 76.4, 7 of 10 better at 4x but S7 and
  S8 unchanged (the gain is S5 changing basin); H36M's shoulders 25 % of the way from the arm-bone
  heads to the clavicle heads (H36M's 0.26 m shoulder width), seeds 0-19: 81.7 (S1 46 -> 58, S7
  120 in every seed); the VAE prior on the shipped corpus: 87.3 (seed 0 only).
  A seed chosen by a figure that never sees Human3.6M: synthetic fits of 40 validation-split
  poses per seed (``bench_prior_seeds.py --synthetic 40``; PA-MPJPE 37.4-46.4 mm over seeds
  0-19) rank the seeds no better than chance (rank correlation with the H36M error -0.19; the
  best of them, seed 4, scores 71.2).
- single images fit anny's 9 local changes (``default_fixed_shape = ()``; video windows still hold
  them, ``sequence_fixed_shape``), judged over the same 20 seeds' GMMs (``bench_prior_seeds.py
  --seeds 0-19 --keep DIR --reuse --set fixed_shape=``; decided beforehand: at least 3 mm lower
  over the 20 seeds and 14 of them better): 72.0 mm (sd 8.4) against 76.0, 18 of 20 seeds better
  (a sign test's p 0.0004; S1 43 against 48 in every seed, S8 70 against 77), but the shipped
  seed 0 at 65.1 against 63.6 (S1 41.4, S5 36.1, S7 92.5, S8 90.3). The torso length alone
  (the other 8 held): 75.7. Synthetic 2 px 37.9 -> 37.2 mm, 2.62 -> 2.50 px (0 px 35.3, 5 px
  52.4); with true local changes of sd 0.3 42.9 -> 41.0 mm. The shared COCO and MPII photos'
  median / mean 2D error 2.61 / 3.01 -> 2.44 / 3.00 px, their fitted local changes within
  +-0.18. BlazePose 2D on H36M 105.9 -> 102.0. Speed x0.97 (skier) / x1.06 (synthetic)
  (``bench_fit_speed.py --against fixed_shape=``). Video: the sequences are unchanged (they hold
  them), the per-frame fits they are compared with improve (two people 3.12 -> 3.01 px), so two
  people x1.03 -> x1.07 (target <= x1.10), single person x0.91 -> x0.92. Kept. (Earlier, on the
  previous priors and one GMM, fitting them scored 75.0 against 69.6-71.0 and was not kept.)
  On this default, stage 1 pose prior 20 over the same 20 seeds (decided beforehand: at least 2
  mm lower and 14 seeds better): 70.5 against 72.0, 14 better, the shipped seed 69.3 against
  65.1: not taken.
- the upper arms' twist left out of the GMM (``python -m smplify.priors train gmm
  --gmm-untwisted LeftArm,RightArm``: the mixture models their swing, the twist about the bone
  gets its own Gaussian of the data's circular mean and sd times ``--gmm-twist-sd-scale``).
  Why: S7's truth holds its left upper arm at a twist of +117 degrees, where the corpus' 1st-99th
  percentiles are -77..+74; its swing (where the bone points) is within half a degree of corpus
  poses' (``bench_fit_h36m.py --corpus-nearest``, on the body fitted to the truth's 3D; the
  whole rotation is 33 degrees from every corpus pose's). On the shipped seed (H36M ``--jitter
  5``, 65.1) twist
  sd x0 / x1 / x2: 64.9 / 68.0 / 63.9 mm (S7 81 / 83 / 73, S8 69 / 76 / 70, but S5 70 / 73 /
  73 against 36). Over EM seeds 0-19 at x2 (``bench_prior_seeds.py --seeds 0-19 --train-arg=
  --gmm-untwisted=LeftArm,RightArm --train-arg=--gmm-twist-sd-scale=2``; decided beforehand: at
  least 3 mm below 72.0 and 14 of 20 seeds better): 69.9 (sd 4.6 against 8.4), 13 of 20 better;
  per frame S1 42.9, S5 65.9, S7 109.6, S8 61.3 against 43.1, 55.8, 119.4, 69.6: not taken. With
  it S7's truth basin costs 44.0 against the winner's 40.6 (GMM 34.1 against 14.6; it was 65.3
  against 26.3), so S7 stays an objective problem, closer. A prototype using the plain GMM in
  stage 1 and the untwisted one in stages 2-4 (to keep the twist's correlations for the search):
  71.0 over the same 20 seeds, 11 better; stages 3-4 only, seed 0: 64.5. The untwisted GMM with
  stage 4's pose prior 0.5, seed 0: 67.9. Under it S1's truth basin costs less than its winner
  (24.8 against 29.7; 58.3 against 29.2 with the plain GMM), so S1 too becomes a search problem:
  the untwisted GMM with 4 hypotheses through stage 4 (``--set hypotheses.stage_keep=0,0,0,4``;
  seed 0 at 2 px: 62.0, depth_search 16: 62.8, 8 retrieved: 64.3) over the 20 seeds (the same
  rule): 68.9 (sd 6.1), 13 of 20 better (per frame 42.7, 66.3, 104.1, 62.6; the paired
  differences' mean -3.1 mm with a standard error of 2.4): not taken. 4 through stage 4 with the
  plain GMM: 72.0 over the 20 seeds, as without.
- the limb depth search moved from after stage 2 to after the last stage (``final_flips=4``,
  ``final_flip_iters=20``, ``depth_search=0``): every flip combination of the winner, scored at
  stage 4's weights, the 4 lowest distinct ones refitted by stage 4 for 20 iterations in one
  batch with the winner continuing as long. Why: from the winner's flips refitted, S5 reached
  24 mm at an energy below the winner's (220.0 against 227.3), S8 48 mm at the same energy
  (one run's winners, each flip combination closest to the truth refitted by stage 4 for 200
  iterations), where the stage-2 search had not found them. On the
  shipped seed (H36M ``--jitter 5``, 65.1): with the stage-2 search kept, 4 refitted at 30
  iterations 60.2; without it 52.7 at 30 / 54.0 at 20 iterations; 15 iterations after stage 4
  cut to 15, 60.9; stage 4 at 20 then 20, 57.4; stage 4 keeping 1, 68.6. Over EM seeds 0-19
  (``bench_prior_seeds.py --seeds 0-19 --keep DIR --reuse --set hypotheses.final_flips=4 --set
  hypotheses.depth_search=0 --set hypotheses.final_flip_iters=20``; decided beforehand: at least
  3 mm below 72.0 and 14 of 20 seeds better; and, decided before its run, stage 4 at 20
  iterations preferred if it passes too, for the time): stage 4 at 30, 66.9 mm (sd 7.3,
  51.2-80.9), 16 of 20 better, per frame S1 39.7, S5 39.3, S7 118.4, S8 70.1 against 43.1,
  55.8, 119.4, 69.6, 1.15x the time (skier); stage 4 at 20 (``--set stages.3.max_iters=20``),
  68.3 mm (sd 6.7, 57.1-81.3), 17 of 20 better, per frame 41.5, 40.6, 119.2, 71.7, 1.07x the
  time, but its image fits lose 2D accuracy (the single-person video's per-frame fits 5.57 ->
  5.97 px, synthetic 2 px 2.67 px; shipped seed 57.4 mm, BlazePose 100.3), so against the rule
  set beforehand stage 4 stays at 30: kept, ``final_flips=4``, ``final_flip_iters=20``,
  ``depth_search=0``. On the shipped seed: 54.0 (S1 38.4, S5 22.7, S7 90.4, S8 64.3; runs 51.8-55.6), BlazePose 2D
  102.0 -> 98.2, synthetic 2 px 37.2 -> 37.9 mm (noise), 2.50 -> 2.54 px, 0 % facing errors,
  the shared COCO and MPII photos' median / mean 2D error 2.44 / 3.00 -> 2.40 / 2.86 px (the
  skier 2.54 -> 2.40), the video per-frame fits 3.01 -> 2.92 px (two people) and 5.57 -> 5.43
  (single person; the sequences' reference fits skip both searches).
- speed work with the fits equal to rounding (fourth session; the schedule unchanged): the
  optimizer's line searches out of step, lazy gradients, pointer-doubling kinematics, anny's
  keypoints about the posed heads, the shape prior as one node; ``bench_fit_ab.py --base
  7c9878d``: x0.85 the time. Rounding still moves winners: H36M ``--jitter 5`` 54.0 -> 54.6
  (runs 52.3-57.4), BlazePose 98.2 -> 99.3, synthetic 2 px 37.9 -> 37.5 mm (2.53 px), COCO/MPII
  median / mean 2D 2.40 / 2.86 -> 2.38 / 2.90 px, video two people x1.06 -> x1.06, single person
  x0.91 -> x0.90; over EM seeds 0-19 66.9 -> 66.7 (sd 6.4; 10 of 20 lower; 66.3 with an
  intermediate version of the code). Tried for speed and
  not kept: every stage after the first (and the pruned hypotheses' and the final flips'
  stages) starting L-BFGS from the history its problems ended the previous stage with, instead
  of a steepest-descent step that took 3-3.6 line-search trials (136 -> 128 energy calls per
  fit; decided beforehand: keep if the 20-seed mean stays within 1 mm of 66.3, the same code
  without it): 67.8 (sd 8.7),
  8 of 20 seeds lower, seed 0 58.3; and a first step of at most 0.05 instead of 0.2 in stages
  2-4: 136 -> 132 calls, not worth a schedule change.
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
    "PriorConfig", "FitConfig", "DEFAULT_STAGES", "DEFAULT_WEIGHTS", "POSE_PRIORS", "apply_overrides",
]

#: Pose priors the fitter knows: a learned GMM or VAE from :mod:`smplify.priors`, a plain L2
#: penalty on the axis-angles (always available), or none.
POSE_PRIORS = ("auto", "gmm", "vae", "l2", "none")


#: The weights every stage starts from (``StageConfig.weights`` replaces the ones it names): the
#: data term and the pose, shape and bending priors at 1; every other term off.
DEFAULT_WEIGHTS = {"reprojection": 1.0, "pose_prior": 1.0, "shape_prior": 1.0, "bending": 1.0}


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
            any of ``"pose"``, ``"shape"``, ``"global_orient"``, ``"transl"``.
        max_iters: L-BFGS iterations at most (the stage ends earlier when it converges).
    """

    name: str
    weights: Mapping[str, float] = field(default_factory=dict)
    hands: float = 0.0
    face: float = 0.0
    torso_only: bool = False
    optimize: tuple[str, ...] = ("pose", "shape", "global_orient", "transl")
    max_iters: int = 40

    def __post_init__(self) -> None:
        weights = {**DEFAULT_WEIGHTS, **dict(self.weights)}
        check_weights(weights, f"stage {self.name!r}")
        object.__setattr__(self, "weights", Weights(weights))
        bad = set(self.optimize) - {"pose", "shape", "global_orient", "transl"}
        if bad:
            raise ConfigError(f"stage {self.name!r}: unknown parameter blocks {sorted(bad)}; "
                              "use pose, shape, global_orient, transl")
        for f in ("hands", "face"):
            if getattr(self, f) < 0:
                raise ConfigError(f"stage {self.name!r}: weight {f}={getattr(self, f)} must be >= 0")
        if self.max_iters < 1:
            raise ConfigError(f"stage {self.name!r}: max_iters={self.max_iters} must be >= 1")

    def with_weights(self, **weights: float) -> "StageConfig":
        """A copy with these terms' weights set (the others kept)."""
        return dataclasses.replace(self, weights={**self.weights, **weights})


#: The annealing schedule (``bench_fit_synthetic.py``, ``bench_fit_h36m.py --jitter 5``; see
#: docs/tuning.md, "Fitting").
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


@dataclass(frozen=True)
class DataConfig:
    """The reprojection (data) term.

    Attributes:
        sigma: Geman-McClure scale in percent of the person's 2D height (SMPLify's 100 px on a
            ~600 px person is ~16 %); errors well below it cost quadratically, far above it
            saturate at ``sigma**2``.
        min_conf: keypoints with confidence below this are ignored.
        min_keypoints: fewer usable keypoints than this: the person is not fitted.
        joint_weights: ``(name, weight)`` pairs multiplying the confidence of named keypoints.
            Points that datasets define differently (H36M's spine, thorax, neck and head top,
            mid-torso points) get less weight than the limb joints, since a body model's
            version of them sits elsewhere and would otherwise bend the torso to match.
    """

    sigma: float = 15.0
    min_conf: float = 0.05
    min_keypoints: int = 4
    joint_weights: tuple[tuple[str, float], ...] = (
        ("spine", 0.0), ("thorax", 0.3), ("neck_nose", 0.3), ("head_top", 0.3), ("pelvis", 0.3),
        ("neck", 0.3), ("mid_hip", 0.3), ("upper_neck", 0.3),
    )

    def __post_init__(self) -> None:
        if self.sigma <= 0:
            raise ConfigError(f"data sigma={self.sigma} must be > 0 (percent of person height)")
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
    max_iters: int = 10
    depth_weight: float = 100.0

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
            differ by more than 5 cm at some joint (0 = off, the default since the final flips
            below). Takes precedence over ``limb_flips``.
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

    yaws_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)
    keep_yaws: int = 2
    pose_inits: int = 4
    limb_flips: bool = False
    flip_after: int = 2
    retrieved: int = 4
    depth_search: int = 0
    depth_search_hyps: int = 4
    stage_keep: tuple[int, ...] = (0, 0, 0, 2)
    final_flips: int = 4
    final_flip_iters: int = 20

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
    """

    history: int = 10
    ftol: float = 1e-3
    gtol: float = 1e-5
    max_linesearch: int = 8
    max_step: float = 0.2
    min_iters: int = 3
    ftol_iters: int = 2
    polish_iters: int = 0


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
    """

    pose_prior: str = "auto"
    pose_space: str = "axis_angle"
    bending: bool = True
    shape: bool = True
    capsules: bool = True
    gravity: bool = True
    gravity_sharpness: float = 4.0
    gravity_pitch_sd_deg: float = 15.0
    gravity_roll_sd_deg: float = 5.0
    gravity_fade_deg: tuple[float, float] = (60.0, 90.0)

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
        face: fit face keypoints likewise.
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
    face: bool = False
    init_pose: str = "mean"
    threads: int = 1
    fixed_shape: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.stages) < 1:
            raise ConfigError("the schedule needs at least one stage")
        if not isinstance(self.fixed_shape, (tuple, type(None))):
            raise ConfigError(f"fixed_shape={self.fixed_shape!r}: give a tuple of shape parameter names")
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
