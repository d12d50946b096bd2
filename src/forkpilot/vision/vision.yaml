# Parameters of the vision room (paper §4). Every value is validated by forkpilot.vision.config.
# Geometry of the pipeline (fixed by the paper): 320x240 working image, active zone = rows 120..239,
# 10x10 windows -> a 12x32 segmented image.
methods:
  paper:                      # the paper's choices; shares the prior seeding, consensus, loss and coasting with enhanced
    features: [r, p]          # window means of R and of the pre-processed blue band P
    classifier: linear        # paper: linear when covariances are equal (equiprobable classes)
    self_train_iters: 0       # no within-frame re-estimation beyond the per-frame adaptation
    refine_subwindow: false   # verge points at window boundaries (10 px grid)
    fill_holes: false
    edge_snap_px: 0           # off
    edge_snap_rel: 1.0
    prior_weight: 0.0         # the classifier is only the one adapted from the previous verge (paper)
    adapt_gate: 0.0           # every road window of the estimate adapts the classifier (paper)
    straight_weight: 0.0      # no straightness prior beyond P0 (paper)
    rival_prior: false        # only the classifier adapted from the previous verge (paper)
    min_lean: 0.0             # no plausibility screen of the verge's direction (paper)
    beyond_border: false      # true: rows whose road reaches the verge-side border give no point and the prediction is held while the verge is beyond the border (tracker.beyond_border_*);
                              # off for detect / eval (camvid-dev 32.1 px); the node switches it on (node.beyond_border, docs/vision.md)
    adapt_clear_px: 10.0      # windows whose centre is nearer than this to the fitted verge do not adapt the classifier (mixed windows; 0 = off)
  enhanced:                   # beyond the paper (measured in docs/vision.md)
    features: [r, p, rn, grad]   # the paper's R and P, red chromaticity R/(R+G+B), texture energy mean |dI/dx| + |dI/dy|
    classifier: linear        # the quadratic form over-fits the tight road seed (docs/vision.md)
    self_train_iters: 0       # classify -> re-estimate -> classify again, inside the frame
    refine_subwindow: true    # place each verge point inside its window from a 10-row band profile
    fill_holes: true          # lane paint and small blobs enclosed by road are road
    edge_snap_px: 30          # snap each point to a colour step up to this far on the non-road side (bottom row; 0 = off)
    edge_snap_rel: 0.5        # the outermost step at least this fraction of the strongest in the span
    prior_weight: 0.25        # blend of this frame's road-prior statistics into the adapted classifier
    adapt_gate: 9.0           # road windows farther than gate x D (squared Mahalanobis) from the road model do not adapt it (0 = off)
    straight_weight: 1.0      # weight of the per-frame pseudo-measurement "no bend" (a = 0) in the RLS block, like one point (0 = off)
    rival_prior: true         # this frame's road-prior classifier competes with the tracked one around the same prediction (more points wins)
    min_lean: 0.295           # the verge passes beside the truck: at the bottom row it leans at least this much towards the road [px/px] (0 = off);
                              # = image slope of a ground line parallel to the truck axis at half the truck width (0.55 m) through the camera mount (1.8 m, 15°)
    beyond_border: false      # off: on camvid-dev it costs 0.1 px and 0.4 % more lost frames here (docs/vision.md)
    adapt_clear_px: 0.0       # off: 14.1 -> 14.6 px on camvid-dev alone (docs/vision.md)
    paint_open_px: 7          # lane paint out of the features: row-wise grey opening this wide [px] (0 = off; forkpilot.vision.paint)
    paint_min_contrast: 60.0  # ... where a pixel stands at least this far above its opening [levels, summed over R, G, B]
    forgetting: 0.35          # λ of this method's RLS per frame (tracker.forgetting when absent); leave-one-sequence-out fit on camvid-dev, frames 1 s apart (docs/vision.md)
classifier:
  regularisation: 1.0e-4      # added to covariance diagonals (feature units, ~0.01 std)
  adapt_rate: 0.7             # weight of the current frame when re-estimating class statistics
  min_samples: 4              # fewer windows in a class -> keep the previous statistics
prior:
  rows: 3                     # bottom window rows of the active zone taken as road at initialisation
  centre_fraction: 0.4        # central fraction of the columns taken as road at initialisation
  agree_chi2: 3.0             # the per-frame prior is blended in only if its road mean is this close (squared Mahalanobis) to the tracked road
  nonroad_fraction: 0.25      # this fraction of the other windows, farthest (Mahalanobis) from the road seed, seeds non-road
tracker:
  forgetting: 0.6             # λ of the weighted RLS with exponential forgetting (per frame)
  initial_variance: [1.0e+4, 1.0e+4, 100.0]   # P0 diagonal for (c, b, a) in normalised rows: a gentle prior against bends
  margin_px: 40.0             # search margin around the predicted verge [px]
  min_points: 3               # fewer verge points -> lost
  max_rms_px: 15.0            # residual RMS of the points about the fit above this -> lost
  inlier_px: 8.0              # a point within this of the consensus quadratic is an inlier [px]
  max_abs_curvature: 0.02     # |a| [1/px] above this is implausible -> lost
  max_outside_px: 320.0       # verge farther than this outside the image at the bottom row -> lost
  coast_frames: 2             # frames without support that report the prediction before the track is lost
  beyond_border_rows: 3       # with methods.*.beyond_border: window rows where the verge is predicted beyond the image border and the road
                              # reaches that border; this many keep the prediction instead of losing the track (docs/vision.md)
  beyond_border_frames: 600   # at most this many consecutive frames (60 s at 10 Hz) on such border support alone
  min_contrast: 0.2           # class separation (Bhattacharyya) below this: no road in view -> lost (real frames >= 0.5)
node:
  side: right                 # the paper follows the right verge; left for left-hand traffic
  method: paper               # the node drives with the paper method: steadiest in the simulator (docs/vision.md)
  lookahead_m: [4.0, 6.0, 8.0]  # truck-frame x distances [m] for lateral offset and heading
  offset_m: 1.5               # lateral distance to keep from the verge [m], towards the road
  pursuit_lookahead_m: 5.0    # pure-pursuit goal distance [m]
  speed_mps: 1.0              # speed proposed when confident (paper: 1 m/s typical)
  min_speed_mps: 0.3          # speed proposed at zero confidence (still valid)
  expiry_s: 0.3               # proposal expiry after its frame
  stale_s: 0.5                # a camera frame older than this is not used
  max_curvature_1pm: 1.0      # clamp of the proposed curvature
  beyond_border: true         # the border rules on for the node (with road_check): 50 seeds x 120 s gave 0 runs off the road, 21 vision-loss stops, 4443 m (rules off: 25 stops, 3954 m; docs/vision.md)
road_check:                   # the node's check that the verge is the road's edge (forkpilot.vision.roadcheck); a failure ends the track
  enabled: true
  clearance_m: 0.55           # the verge passes at least this far beside the truck's axis [m] = half the truck's width (vehicle spec width_m 1.1 m)
  clearance_at_m: 4.0         # ... at this distance ahead of P [m] (the nearest look-ahead)
  min_road_width_m: 4.0       # a held verge whose implied road is narrower than this [m] on width_rows rows contradicts the frame (0 = off);
                              # the narrowest road of the site less 0.5 m (random roads 4.5-6.5 m, campus 5.5 m; the 3.6 m narrow lane needs 3.0)
  width_rows: 3
  memory_m: 20.0              # measured verges are remembered in the odometry's world frame for this much travel [m] (0 = off; needs vehicle/odometry): random:25, 30, 47 stay on the road, obstacles 362.5 m (docs/vision.md)
  memory_frames: 300          # ... at most this many frames (a standing truck)
  memory_tol_m: 0.5           # a measured verge whose covered points stray farther than this (median) from the memory is not remembered, nor the rest of its track; nor is the track of a re-initialisation whose covered points do (an obstacle's flank) [m]
  reacquire_tol_m: 1.0        # a re-initialised verge with a covered point farther than this outside the remembered verge (away from the road) is refused [m]
  reacquire_inward_m: 1.0     # ... or farther than this inside it [m]; 2.0 (the road-width bound) let random:10 leave the road by 21.9 m in the 120 s campaign (docs/vision.md)
  reacquire_points: 3         # ... judged only when at least this many of its points are covered by the memory
motion:                       # the held verge moved with vehicle/odometry between frames (forkpilot.vision.motion)
  enabled: false              # off: in the closed loop it turned random:7 out of its bend and random:16 / random:43 into theirs (docs/vision.md)
  max_step_m: 1.0             # an odometry step longer than this between two frames is not trusted (the prediction stays as it was)
