# Parameters of the infrared module (paper §6). Every tunable of the room lives here; the model in
# forkpilot.infrared.config validates it and names the key and its allowed range on a bad value.
stripe:
  orientation: horizontal       # horizontal: one point per column (the paper); vertical: one per row
  method: steger                # sub-pixel centre: steger (best in forkpilot ir evaluate), gauss, cog
  line_sigma_px: 1.5            # expected stripe half-width (Gaussian sigma) across the line [px]
  along_sigma_px: 1.5           # smoothing along the line, stresses (near-)horizontal lines [px]
  min_intensity: 8.0            # a laser point stands at least this far above its local background [grey]
  noise_factor: 6.0             # ... and at least this many times the image's noise (robust MAD estimate)
  min_response: 4.0             # ridge (kernel) response threshold, absolute [grey/px^2 scale]
  relative_response: 0.10       # ... and at least this fraction of the upper-quartile column response
  max_width_px: 12              # a run wider than this above half the peak is a blob, not a narrow beam
  min_segment_px: 6             # stripe pieces shorter than this (along the line) are specks, dropped
  window_px: 5                  # half-window of samples used by the centre-of-gravity estimator [px]
calibration:
  corner_window_px: 11          # cornerSubPix half-window (OpenCV's customary 11; shrunk near a neighbour corner)
  ransac_threshold_m: 0.002     # inlier distance to the laser plane in RANSAC [m]
  ransac_iterations: 500
  ransac_seed: 0                # the fit is deterministic: the RANSAC generator is seeded from here
  min_points_per_pose: 10       # a laser pose with fewer stripe points on the board is refused
  board_margin_squares: 0.5     # stripe points are kept up to this far outside the outer inner corners
  max_plane_rms_m: 0.01         # a fitted plane worse than this is refused as inconsistent
  min_spread_ratio: 0.01        # 2nd/1st singular value of the point cloud below this = collinear set
virtual_space:
  obstacle_height_m: 0.05       # a stripe point this far above the ground plane is an obstacle
  drop_depth_m: 0.10            # a point this far below the ground plane is a drop-off (also an obstacle)
  median_window: 5              # adjacent points unified by a running median of range along the stripe
  max_gap_m: 0.15               # adjacent obstacle points further apart than this start a new obstacle
  min_obstacle_points: 3        # clusters with fewer points are noise
  merge_gap_m: 1.1              # obstacles closer than this (the truck cannot pass) merge into one hull
  max_range_m: 6.0              # points further than this from P are ignored [m]
  safety_distance_m: 2.5        # look-ahead of the virtual space, from the truck's front edge [m]
  sector_deg: 5.0               # angular width of a sector of the first sectorisation [deg]
  footprint_pad_m: 0.10         # footprint padded by this (square, exact Minkowski) before growing [m]
  max_hull_vertices: 16         # hulls are simplified to at most this many vertices (conservatively)
  arc_count: 15                 # candidate arcs, curvatures evenly spaced in [-max, +max]
  max_curvature_1pm: 0.8        # the sharpest candidate arc [1/m]
  arc_step_m: 0.1               # poses sampled along each arc every this many metres
  clearance_cap_m: 0.6          # clearances beyond this are all equally safe
  curvature_weight_m2: 0.2      # clearance traded for one unit of curvature change [m / (1/m)]
  min_clearance_m: 0.05         # an arc is free when its clearance stays above this [m]
node:
  laser_mode: queue             # sensors/laser delivery: queue (every image) or latest
  period_s: 0.1
  cruise_speed_mps: 1.0         # speed proposed on a free arc far from obstacles
  slow_speed_mps: 0.3           # speed proposed while an obstacle is inside the safety distance
  expiry_s: 0.3                 # a proposal is valid for this long
  memory_s: 2.0                 # obstacle points are kept (moved by odometry) this long [s]
