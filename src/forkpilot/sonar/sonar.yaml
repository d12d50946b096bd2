# Parameters of the ultrasonic module (paper §5). Geometry of the transducers (spacing d, beam
# half-angle α, range limits, sensor mounts) comes from the vehicle spec (sensors.sonar).
signal:
  fs_hz: 500000.0             # ADC rate (paper: 500 kHz)
  carrier_hz: 50000.0         # BPSK carrier (paper: 50 kHz)
  cycles_per_bit: 2           # carrier cycles per code chip
  # 13-chip codes, one per emitter slot. Code 0 is the paper's Barker-13; 1..3 are 13-chip codes of
  # peak autocorrelation sidelobe 2 whose cross-correlation with every other code is <= 5 (of 13),
  # so the two emitters of a sensor and the neighbouring sensors can fire in the same sweep.
  codes: ["+++++--++-+-+", "+-+--++------", "---+---++-+--", "-+---+--++++-"]
  bandpass_q: 2.0             # resonance quality factor per pass (broadband electrostatic transducer, ~25 kHz -3 dB)
  bandpass_passes: 2          # TX transducer + RX transducer
  ringing_amplitude: 30.0     # emitter's own drive feed-through and ringing, relative to a unit echo
  ringing_decay_s: 0.00015    # exponential decay of the ringing after the drive stops
  ringing_coupling: 0.05      # fraction of the ringing that reaches the other transducers of a sensor
  clip_level: null            # ADC saturation level (null: no clipping)
  noise_rms: 0.02             # default additive white noise (same units as echo amplitude)
  emitter_slots: [0, 3]       # R1 and R4 of every sensor emit, all four transducers receive
  emitter_delays_s: [0.0, 0.0008]   # R4 fires 0.8 ms after R1: a reflector's two echoes never overlap
processing:
  max_echoes: 4               # first echoes kept per transducer (paper: four)
  cfar_window_s: 0.0008       # half-width of the CFAR reference window on each side of the cell
  cfar_guard_s: 0.0003        # guard cells each side (excludes the echo's own main lobe)
  cfar_factor: 4.0            # threshold = factor² × the local mean power (SO-CFAR, ~1e-6 false alarms per cell)
  min_snr_db: 16.0            # absolute floor on the post-filter SNR (~1e-9 false alarms per cell)
  min_separation_s: 0.0003    # two echoes closer than this are one echo (code main lobe ~ 2 chips)
  blind_margin_s: 0.0002      # extra dead time after the ringing has decayed below the threshold
  leakage_margin: 1.1         # a peak within margin × the sidelobe / cross-code leakage of a nearby echo
  leakage_noise_sigmas: 3.0   # ... plus this many noise sigmas is that echo's, not a new one
  compression_margin: 0.35    # envelope ±2 chips off the peak may exceed the code's autocorrelation by this (of the peak)
sensor:
  grouping_margin: 1.5        # echoes grouped when |Δtof| <= margin × d / c · sin α (+ 2 samples)
  max_angle_rad: 0.2618       # listening angles beyond ±α are discarded as mis-paired
ham:
  resolution_m: 0.05          # world-grid cell size
  width_m: 40.0               # grid extent (x)
  height_m: 40.0              # grid extent (y)
  origin_x_m: -20.0           # world x of the grid's corner (initially)
  origin_y_m: -20.0
  follow_truck: true          # scroll the grid by whole cells to keep the truck's beams inside it
  m_full: 0.4                 # CV(k) = m·f + (1 − m)·CV(k−1) in the full zone
  m_vacant: 0.2               # ... and in the vacant zone
  sigma_full_deg: 5.0         # angular spread of the full zone (not a wall)
  sigma_wall_deg: 30.0        # ... when the reflector is a wall
  sigma_vacant_deg: 10.0      # vacant zone
  full_thickness_m: 0.05      # radial half-thickness of the full arc around the measured range
  angles_deg: [-12, -9, -6, -3, 0, 3, 6, 9, 12]   # listening angles of the templates (paper)
  heading_step_deg: 1.0       # beam headings of the templates within one octant (0..45°), reused by symmetry
  unconfirmed_certainty: 0.5  # weight of f when the listening angle was not obtained (no double confirmation)
  occupied_threshold: 0.1     # CV above this is drawn / counted as occupied, below -this as free
node:
  period_s: 0.1
  grid_period_s: 0.5          # publish the grid every this many seconds
  sector_edges_deg: [-90, -45, -15, 15, 45, 90]   # sectors (truck frame) for the nearest obstacles
  stop_distance_m: 0.6        # nearer than this ahead: stop
  avoid_distance_m: 2.0       # nearer than this ahead: steer away and slow
  avoid_speed_mps: 0.5
  max_curvature_1pm: 0.8
  proposal_ttl_s: 0.3
  odometry_timeout_s: 0.5
