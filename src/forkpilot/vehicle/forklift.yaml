# The paper's fork-lift (Mazo et al. §3; Asti 1995 industrial truck) as forkpilot's default vehicle.
# Frames: truck frame has its origin at P, the midpoint of the rear axle; x forward, y left, z up.
name: mazo-forklift
geometry:
  wheelbase_m: 1.275          # front drive-steer wheel to P
  wheel_radius_m: 0.1         # all wheels
  width_m: 1.1                # the paper's "depth" D
  length_m: 1.7
  height_m: 2.0
  rear_overhang_m: 0.2        # P to the rear edge of the footprint (front edge at length - overhang)
  rear_track_m: 0.9           # distance between the two fixed rear wheels
steering:
  max_angle_rad: 1.5707963267948966   # ±90°: the front wheel can turn the truck on the spot
  max_rate_radps: 1.2
  lag_s: 0.05                 # first-order lag of the steering servo
  encoder_bits: 14            # absolute steering encoder, counts over one turn
drive:
  max_speed_mps: 2.0          # the paper's maximum guidance speed
  typical_speed_mps: 1.0      # the paper's average test speed
  max_reverse_mps: 1.0
  max_accel_mps2: 0.8
  max_decel_mps2: 1.5         # service braking
  emergency_decel_mps2: 2.5   # emergency braking
  max_jerk_mps3: 4.0
  encoder_counts_per_rev: 4096  # drive-wheel incremental encoder (quadrature counts per wheel turn)
  time_constant_s: 0.15       # speed loop response
odometry:
  period_s: 0.01              # dead reckoning every 10 ms (paper §2 c)
  speed_window: 5             # samples in the rolling speed estimate
  var_distance_m2_per_m: 1.0e-4   # variance of travelled distance per metre
  var_steer_rad2: 2.5e-5          # variance of the steering angle reading
sensors:
  camera:                     # colour camera of the vision node (paper §4); OpenCV camera frame
    width: 320
    height: 240
    fx: 277.0
    fy: 277.0
    cx: 160.0
    cy: 120.0
    x_m: 1.35
    y_m: 0.0
    z_m: 1.8
    pitch_rad: 0.2618         # 15° down
    yaw_rad: 0.0
  ir_camera:                  # CCD camera behind the band-pass filter (paper §6)
    width: 640
    height: 480
    fx: 600.0
    fy: 600.0
    cx: 320.0
    cy: 240.0
    x_m: 1.45
    y_m: 0.0
    z_m: 0.9
    pitch_rad: 0.45           # ~26° down
    yaw_rad: 0.0
  laser:                      # laser plane emitter, a fan in the emitter's x-y plane tilted down
    x_m: 1.5
    y_m: 0.0
    z_m: 0.35
    pitch_rad: 0.12           # plane meets flat ground ~2.9 m ahead of the emitter
    fan_half_angle_rad: 0.6
  sonar:                      # five sensors of four transducers round the front (paper Fig. 9)
    transducer_spacing_m: 0.05
    beam_half_angle_rad: 0.2618   # α, 15°
    max_range_m: 5.0
    min_range_m: 0.3
    mounts:
      - {x_m: 1.35, y_m: 0.50, yaw_rad: 1.0472}
      - {x_m: 1.48, y_m: 0.30, yaw_rad: 0.5236}
      - {x_m: 1.50, y_m: 0.00, yaw_rad: 0.0}
      - {x_m: 1.48, y_m: -0.30, yaw_rad: -0.5236}
      - {x_m: 1.35, y_m: -0.50, yaw_rad: -1.0472}
safety:
  response_time_s: 0.3        # sensing + decision + brake actuation
  margin_m: 0.3               # added to the stopping distance
  slow_zone_factor: 2.0       # slow-down zone = factor × stop zone
