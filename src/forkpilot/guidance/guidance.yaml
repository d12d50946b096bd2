# Parameters of the guidance room: central unit, safety, path generation and path tracking.
# Every tunable lives here; forkpilot.guidance.config validates it and names the key of a bad value.
central:
  period_s: 0.02                # 50 Hz, the rate of vehicle/actuator_command
  proposal_topics: [guidance/proposal, ir/proposal, sonar/proposal, vision/proposal]  # ties: a stop wins, then the first listed
  advisory_reasons: [clear]     # a proposal whose reason starts with one of these asks nothing (not a candidate)
  safety_timeout_s: 0.1         # safety/demand older than this is stale -> stop
  odometry_timeout_s: 0.1       # odometry older than this is stale -> stop
  proposal_max_age_s: 0.5       # a proposal older than this is ignored even before its expiry
  stop_decel_mps2: 1.5          # deceleration of a controlled stop (service braking)
  estop_decel_mps2: 2.5         # deceleration of an emergency stop
  steer_align_rad: 0.5236       # drive speed reduced while the wheel is this far from its command (π/6)
  # An input older than n of its periods P (registry rate) slows the truck: the cap ramps down at the
  # vehicle's service deceleration; the timeouts above stop it. Checked every period_s T, the slow-down
  # starts at most n·P + T after the last message: n = 3 − T/P (or less) keeps that within 3 periods.
  slow_after_periods:
    vehicle/odometry: 1         # P 10 ms: slowing by 30 ms
    safety/demand: 2            # P 20 ms: by 60 ms
    guidance/proposal: 2.5      # P 50 ms (watched once arrived; the stop is expiry / proposal_max_age_s)
    ir/proposal: 2.5            # P 100 ms; normal age up to 150 ms (laser frame time)
    sonar/proposal: 2.5
    vision/proposal: 2.5
safety:
  period_s: 0.02
  required_inputs: [vehicle/odometry, sonar/echoes, ir/obstacles]
  watchdog_timeout_s:           # an input older than this (or invalid) stops the truck
    vehicle/odometry: 0.1
    sonar/echoes: 0.35
    ir/obstacles: 0.35
  corridor_margin_m: 0.15       # added to each side of the footprint for the protective field
  slow_speed_mps: 0.3           # the speed cap inside the slow zone never drops below this
  estop_margin_m: 0.05          # emergency field = emergency braking distance + reaction + this
  estop_corroborate_m: 0.15     # an echo latches an emergency stop only if another transducer of its sensor heard one this close in range (the array's span)
  clear_hold_s: 0.5             # a controlled stop resumes only after the field has been clear this long
  min_field_m: 0.2              # the stop field never shrinks below this, even at rest
  sonar_arc_samples: 7          # points along an echo's beam arc tested against the field
  slow_after_periods:           # a required input older than n of its periods: "slow", ramping down at the
    vehicle/odometry: 1         #   service deceleration (by n·P + period_s: within 3 periods, as central);
    sonar/echoes: 2.5           #   watchdog_timeout_s above then stops
    ir/obstacles: 2.5
path:
  period_s: 0.1
  verge_side: right             # which verge the vision node tracks (right: road lies to its left)
  verge_offset_m: 1.5           # lateral distance from the verge to the truck's centre line
  min_confidence: 0.2           # verge estimates below this confidence are ignored
  memory_s: 6.0                 # world-frame verge points older than this are forgotten
  half_life_s: 1.5              # weight of a verge point halves every half_life_s (smoothing over time)
  fit_back_m: 3.0               # verge points up to this far behind P take part in the fit
  fit_ahead_m: 12.0
  fit_bandwidth_m: 2.0          # kernel of the local quadratic fit of the road path
  curvature_prior: 1.0e-3       # ridge on the local curvature term (sane fits on few points)
  horizon_m: 8.0                # length of the published path ahead of P
  spacing_m: 0.25
  min_path_m: 1.0               # shorter valid path than this -> stop
  gate_m: 0.35                  # a verge frame whose path points stray further from the remembered path is left out
  gate_curvature_1pm: 0.1       # ... the gate widening ½·κ·d² beyond the remembered stretch (roads bend no sharper than R 10 m)
  reacquire_s: 1.5              # frames rejected for this long: the memory is cleared and the vision trusted again
  extrapolate_m: 1.0            # the path may run this far beyond the farthest remembered verge point
  verge_stale_periods: 2        # no usable verge for more than this many vision/verge periods (checked every period_s: slowing by 0.3 s) ...
  verge_stop_s: 3.0             # ... linearly to a stop at this age of the last usable verge
  verge_blind_m: 3.0            # ... and stand at the latest this far past it (sqrt(2 a d) cap)
  verge_inside_max_m: 0.3       # a verge frame placing the verge this far inside the truck's footprint (P to the front edge) is not used: the truck is on the road
  skirt_blind_m: 12.0           # skirting (verge not used, may be out of view): drive on the remembered road and odometry this far past the last verge used
  skirt_verge_hidden_m: 0.5     # a skirt round something across the verge (cells this far inside it and others this far beyond ...
  skirt_verge_span_m: 2.0       # ... within this of each other: it hides the verge) ...
  skirt_curve_driven_m: 10.0    # ... is driven on the road carried on as the arc through the road path at P when the skirt began, of the curvature driven over this last distance on the road path
  skirt_gate_curvature_1pm: 0.01 # ... until a verge frame is used again, which must lie within gate_m + ½·this·d² of that arc (d from where it began)
  skirt_hidden_blind_m: 16.0    # ... and its blind distance (skirt_blind_m's): a van's 4.5 m + the ramp back 3 m + the 5 m it is seen ahead + the camera's 3.6 m
  tight_speed_mps: 0.35         # below this speed the tight ramp is offered too (0: never)
  tight_ramp_m: 1.0             # ramp length of a tight skirt (planned slow or standing)
  skirt_speed_mps: 0.5          # speed cap while the path is shifted round an obstacle (and ramping back)
  cruise_speed_mps: 1.0
  lateral_accel_mps2: 0.5       # speed cap sqrt(a / |curvature|)
  decel_mps2: 0.8               # speed cap sqrt(2 a d) to the end of the path
  clearance_m: 0.4              # wanted gap between the footprint's side and an obstacle
  max_shift_left_m: 2.0         # how far the path may move off the road path, left of travel
  max_shift_right_m: 0.8        #  ... and right (towards the verge for a right verge)
  shift_step_m: 0.1
  ramp_m: 3.0                   # length over which the path moves to a shifted line and back
  ir_forget_s: 1.0              # an infrared cell the stripe would see again but has not met for this long is forgotten
  sonar_clear_sweeps: 3         # a sonar cell inside a beam, short of its first echo, in this many sweeps is forgotten
  sonar_clear_margin_m: 0.3     # ... "short of" by at least this much (range spread of one reflector)
  sonar_clear_beam_frac: 0.8    # ... "inside the beam" within this fraction of the beam half-angle
  skirt_keep_ahead_m: 1.0       # while skirting, only cells this far past the front edge may be cleared
  reverse: true                 # standing for good before an obstacle: back along the truck's own track, then skirt (PathGenerationNode.reverse_check)
  reverse_after_s: 3.0          # ... once standing this long
  reverse_trigger_m: 0.8        # ... with a real obstacle this close to the footprint, ahead of the rear axle
  reverse_m: 1.5                # ... this far back along the truck's own track
  reverse_speed_mps: 0.3        # ... at most this fast (the sensors face forwards)
  reverse_margin_m: 0.15        # ... the footprint widened this much each side along that track keeps clear of remembered obstacles
  reverse_recent_s: 60.0        # ... the track driven within this long (nothing that moves is about: no mover tracked, heard or zoned)
  reverse_heading_max_rad: 0.2  # ... and the truck standing along it (its last 0.3 m within this of its heading: backing then retraces it)
  reverse_max: 2                # ... at most this many reverses ...
  reverse_reset_m: 6.0          # ... until the truck has driven this far forwards after the last one (meanwhile planned from its heading, without the grid: backed_off)
  reverse_verge_age_s: 5.0      # ... and only with a usable verge seen within this long: after a reverse the truck must rejoin a road it sees (random:25 reversed 15 s after losing the verge and followed wrong edges 2.9 m off the road)
  obstacle_forget_behind_m: 1.0 # and dropped once this far behind the truck's rear
  sonar_reflectors: true        # sonar reflectors with a listening angle are obstacle points too (earlier than the stripe)
  sonar_max_range_m: 5.0
  grid_occupied_cv: 0.8         # sonar grid cells above this certainty are obstacles (range-only cells smear sideways: see docs)
  grid_radius_m: 7.0            # only cells this close to P are considered
  grid_period_s: 2.0            # a new grid is taken this long after the last one (its time): the default log's sonar/grid@0.5
  track_gate_m: 0.7             # infrared outlines followed frame to frame: a centroid this close to a track's predicted place is that track
  track_alpha: 0.4              # smoothing of a track's velocity (share of the newest displacement)
  track_forget_s: 1.0           # a track unseen this long is dropped
  track_min_hits: 6             # a track counts as moving once seen this many times ...
  track_min_speed_mps: 0.3      # ... and faster than this over the last second (a walking person 0.6 m/s; seen by its near face ~0.35-0.4 m/s)
  track_predict_s: 3.0          # a moving track's outline is carried along its velocity this far ahead (every 0.25 s) as obstacles
  sonar_track_sensors: [0, 1, 3, 4]  # sonar sensors whose first echo is followed sweep to sweep for movers (the side-looking ones)
  sonar_track_window_s: 1.0     # ... its range change is measured over this long (at least half of it)
  sonar_track_min_sweeps: 4     # ... from at least this many sweeps
  sonar_track_jump_m: 0.3       # ... a range jump larger than this between sweeps is another reflector (history restarts)
  sonar_track_margin_mps: 0.2   # ... closing faster than any still reflector in the beam could, by this much: a mover approaching
  sonar_track_hold_s: 3.0       # an approaching mover is kept this long after it was last seen approaching (unless seen moving away)
  sonar_track_predict_s: 4.0    # ... and carried towards the truck's lane at its speed for this long, as obstacles ahead of the front edge
  sonar_track_max_speed_mps: 2.0 # ... speed estimate bound (range-only: the bearing is not known)
  mover_zone_hold_s: 15.0       # where a moving object (tracked outline, approaching echo) was seen stays an obstacle this long (a person walking to and fro comes back)
  mover_zone_min_speed_mps: 0.3  # ... a tracked outline counts as a mover for the zone above this speed over the last second
  mover_zone_extend_m: 0.3      # ... and the zone runs on this far both ways along its direction of motion (to and fro)
  escape_shift_m: 0.5           # escaping a mover heard too late to stop for: the path shifts this far away from its side
  from_truck_candidates: false  # no candidate free: also try the shifts as curves leaving along the truck's own heading (off: see docs/guidance.md, the box at s = 60 m)
  mover_yield: true             # a mover's way (tracked outline carried along its velocity, side-sonar mover) is answered by stopping short of it, not by skirting it
  yield_clearance_m: 0.6        # ... the path ends where the footprint would come this close to that way
  yield_hold_m: 4.0             # ... and after the wait the course it waited on is held (no new skirt) for this far: past the mover's line
  track_coast_s: 1.0            # a moving track is still carried along its velocity this long after it was last seen (out of the stripe's fan)
  track_trail_min_m: 1.0        # a moving track that has come this far from where it was first seen leaves no obstacle cells behind it (its earlier outlines)
  walker_echo_radius_m: 0.4     # sonar cells this close to where a walking person's outline was are their echoes: forgotten once they have walked on
  walker_reid_m: 1.0            # a new outline this close to where a walking person left the stripe's view ...
  walker_reid_s: 15.0           # ... within this long is that person (a mover from its first frame)
  gap_accept: true              # waiting for a walker out of view, cross their line when the gap allows (PathGenerationNode.gap_crossing)
  gap_return_fraction: 0.75     # ... they are predicted out of view for this share of the shortest absence seen ...
  gap_accel_mps2: 0.4           # ... the truck's crossing predicted at this acceleration ...
  gap_speed_mps: 0.8            # ... up to this speed ...
  gap_delay_s: 0.5              # ... starting this long after the decision
  gap_line_m: 6.0               # ... their way back: this far along the line they left on
  mover_overlap_max: 0.5        # ... and a track is a mover only if less than this share of its outline lies within a cell of its outline ~0.5 s before (a box revealed face by face stays put)
  slow_band_m: 1.0              # speed falls linearly as an obstacle comes within this of the footprint
  slow_factor_min: 0.4          # ... down to this fraction of the cruise speed
tracking:
  period_s: 0.05
  preeminence: vision           # path following from the verge is road following (see docs/guidance.md)
  method: stanley               # pure_pursuit | stanley: Stanley tracked better on the simulator (docs/guidance.md)
  lookahead_min_m: 2.0
  lookahead_gain_s: 0.6         # look-ahead = max(min, gain x speed)
  stanley_gain: 1.5
  stanley_soft_mps: 0.5
  proposal_lifetime_s: 0.25     # expiry of guidance/proposal
  path_timeout_s: 0.5           # a path older than this is stale -> stop proposal
  min_speed_mps: 0.15           # below this a proposed speed is rounded to a stop
  path_slow_after_periods: 2.5  # guidance/path (P 0.1 s) older than this many periods: slow, by 0.3 s (path_timeout_s: stop)
  reverse_steer_rad: 0.05       # reversing (path generation's manoeuvre) waits until the wheel is this close to its angle
  reverse_lookahead_m: 0.8      # ... pure pursuit on a target this far back along the track
