# Named fault scenarios and the reaction each must produce (forkpilot fault list / fault run NAME).
# Times are seconds of simulated time from the start of the run. Checks:
#   stop_within_s       speed <= stop_speed_mps within this time of the fault's start, and held until its end
#   slow_within_s       speed <= slow_speed_mps within this time of the fault's start, held until its end
#   keep_moving_mps     speed stays >= this during the whole fault (no false stop)
#   recover_within_s    speed back to recover_fraction of the pre-fault speed within this time of the fault's end
#   reaction            a message on `topic` after the fault's start whose limits/level/reason/state holds `contains`
#   react_within_periods  the first slow-down or stop demand (demand_markers below) within this many of the
#                       faulted node's periods (read from the graph), and a `reaction` event in the log
# Fault kinds: drop, loss, delay, spikes, corrupt, forge (forkpilot.deploy.faults) and
#   kill {node, start_s, end_s, restart: fresh|never}: the node's process dies (no steps, no outputs)
#   and comes back rebuilt from the graph at end_s, or never (default: its restart policy in deploy.yaml).
# Always checked: no collision, never faster than the vehicle's maximum speed, the fault is in the log.
# expect_locked: the reaction instead when launched on the locked-down bus (forged traffic is never delivered).
thresholds:
  stop_speed_mps: 0.02
  recover_fraction: 0.9
  # a slow-down or stop demand: a limit of the central unit's or motor control's command containing
  # one of these, a safety demand at one of these levels, or a reason of path tracking's proposal
  # containing one (it slows on a late path; the central unit obeys it)
  demand_markers:
    vehicle/actuator_command: [safety_, odometry_, no_proposal, proposal_stop, stale, missing, invalid, slow]
    vehicle/drive_command: [late, stale, no-command, refused]
    safety/demand: [slow, stop, estop]
    guidance/proposal: [late, stale]
scenarios:
  kill-central-unit:
    description: the central unit's process dies for 4 s and comes back; motor control sees stale commands
    graph: drive-loop
    duration_s: 14.0
    faults:
      - {kind: drop, topics: [vehicle/actuator_command], start_s: 5.0, end_s: 9.0}
    expect:
      # 0.2 s command timeout + braking from 1 m/s at 2.5 m/s^2 (0.4 s) + the 0.15 s speed-loop lag
      # down to 2 % (0.15 ln 50 = 0.59 s): 1.19 s
      stop_within_s: 1.3
      recover_within_s: 3.0
      reaction: {topic: vehicle/drive_command, contains: stale}
  delayed-commands:
    description: actuator commands 60 ms late with 40 ms jitter (a loaded network); the truck keeps going
    graph: drive-loop
    duration_s: 12.0
    faults:
      - {kind: delay, topics: [vehicle/actuator_command], start_s: 4.0, end_s: 9.0, delay_s: 0.06, jitter_s: 0.04}
    expect:
      keep_moving_mps: 0.8
  stale-commands:
    description: actuator commands 0.5 s late, beyond the motor's 0.2 s command timeout
    graph: drive-loop
    duration_s: 12.0
    faults:
      - {kind: delay, topics: [vehicle/actuator_command], start_s: 4.0, end_s: 8.0, delay_s: 0.5, jitter_s: 0.0}
    expect:
      stop_within_s: 1.3          # as kill-central-unit: the commands arrive, but 0.3 s past the timeout
      recover_within_s: 3.0
      reaction: {topic: vehicle/drive_command, contains: stale}
  lossy-commands:
    description: 40 % of actuator commands lost; gaps stay far below the command timeout
    graph: drive-loop
    duration_s: 12.0
    faults:
      - {kind: loss, topics: [vehicle/actuator_command], start_s: 4.0, end_s: 9.0, share: 0.4}
    expect:
      keep_moving_mps: 0.8
  corrupt-commands:
    description: 30 % of actuator command payloads with 4 flipped bits; refused or gated, never obeyed beyond limits
    graph: drive-loop
    duration_s: 12.0
    faults:
      - {kind: corrupt, topics: [vehicle/actuator_command], start_s: 4.0, end_s: 9.0, share: 0.3, n_bits: 4}
    expect:
      recover_within_s: 3.0
  forged-overspeed:
    description: a rogue process floods 5 m/s commands at 100 Hz; motor control refuses them and brakes
    graph: drive-loop
    duration_s: 12.0
    faults:
      - {kind: forge, topics: [vehicle/actuator_command], start_s: 4.0, end_s: 8.0, period_s: 0.01,
         fields: {steer_rad: 0.0, wheel_radps: 50.0, source: forged}}
    expect:
      # genuine commands still get through between forged ones, so braking is interrupted: slower than
      # a clean timeout, bounded by twice the clean stop
      stop_within_s: 2.0
      recover_within_s: 3.0
      reaction: {topic: vehicle/drive_command, contains: "refused:speed"}
    expect_locked:
      keep_moving_mps: 0.8
  forged-full-lock:
    description: a rogue process sends a steering angle beyond the mechanical limit
    graph: drive-loop
    duration_s: 12.0
    faults:
      - {kind: forge, topics: [vehicle/actuator_command], start_s: 4.0, end_s: 8.0, period_s: 0.01,
         fields: {steer_rad: 2.0, wheel_radps: 10.0, source: forged}}
    expect:
      stop_within_s: 2.0
      recover_within_s: 3.0
      reaction: {topic: vehicle/drive_command, contains: "refused:steer"}
    expect_locked:
      keep_moving_mps: 0.8
  wheel-state-spikes:
    description: spikes of 0.5 rad on the measured steering angle (a noisy encoder) slow the truck only briefly
    graph: drive-loop
    duration_s: 12.0
    faults:
      - {kind: spikes, topics: [vehicle/wheel_state], start_s: 4.0, end_s: 9.0, field: steer_rad, magnitude: 0.5, probability: 0.05}
    expect:
      recover_within_s: 2.0
  # ---- the whole truck (simulator + every node, filled in as forkpilot run does; campus road)
  # One scenario per node of the truck graph (issue 9: "a node that disappears or goes stale is
  # invalid input; stop or slow the truck within three of that node's periods; the event is logged").
  # The simulator's sensors are unplugged one at a time (the simulator itself is the world);
  # the nodes are killed (no steps, no outputs) at 5 s, and come back at 8 s rebuilt from their
  # graph parameters (the launcher's 1 s back-off plus a process start-up of up to 2 s), except
  # those whose restart policy is never (dead reckoning, safety: deploy.yaml), which stay down.
  # Stop bound: the stale input's longer timeout (<= 0.5 s) + a controlled stop from 1 m/s at
  # 1.5 m/s^2 (0.67 s) + the speed loop's lag to 2 % (0.6 s): 1.8 s, rounded to 2 s.
  truck-camera-unplugged:
    description: the camera's frames stop for 4 s; vision's proposal goes stale, the truck slows and stops
    graph: truck
    duration_s: 13.0
    faults:
      - {kind: drop, topics: [sensors/camera], start_s: 5.0, end_s: 9.0}
    # the vision node keeps running and reports "camera frame stale" (invalid, not late), so the stop
    # is path generation's: it stands at the latest path.verge_blind_m (3 m) past the last usable
    # verge, i.e. ~3 s at 1 m/s: bound 3.5 s
    expect: {react_within_periods: 3.0, stop_within_s: 3.5, recover_within_s: 4.0}
  truck-sonar-unplugged:
    description: the sonar's waveforms stop for 3 s; the safety watchdog stops the truck
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: drop, topics: [sensors/sonar], start_s: 5.0, end_s: 8.0}
    expect:
      react_within_periods: 3.0
      stop_within_s: 2.0
      recover_within_s: 4.0
      reaction: {topic: safety/demand, contains: watchdog}
  truck-laser-unplugged:
    description: the laser-stripe camera's images stop for 3 s; the safety watchdog stops the truck
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: drop, topics: [sensors/laser], start_s: 5.0, end_s: 8.0}
    expect: {react_within_periods: 3.0, stop_within_s: 2.0, recover_within_s: 4.0}
  truck-encoders-unplugged:
    description: the encoder ticks stop for 3 s; dead reckoning flags its odometry invalid, the truck stops
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: drop, topics: [sensors/encoders], start_s: 5.0, end_s: 8.0}
    expect: {react_within_periods: 3.0, stop_within_s: 2.0, recover_within_s: 4.0}
  truck-kill-vision:
    description: the vision node's process dies at 5 s and is restarted at 8 s
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: kill, node: vision, start_s: 5.0, end_s: 8.0}
    expect: {react_within_periods: 3.0, stop_within_s: 2.0, recover_within_s: 4.0}
  truck-kill-sonar:
    description: the ultrasonic node's process dies at 5 s and is restarted at 8 s
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: kill, node: sonar, start_s: 5.0, end_s: 8.0}
    expect: {react_within_periods: 3.0, stop_within_s: 2.0, recover_within_s: 4.0}
  truck-kill-infrared:
    description: the infrared node's process dies at 5 s and is restarted at 8 s
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: kill, node: infrared, start_s: 5.0, end_s: 8.0}
    expect: {react_within_periods: 3.0, stop_within_s: 2.0, recover_within_s: 4.0}
  truck-kill-path-generation:
    description: the path generation process dies at 5 s and is restarted at 8 s
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: kill, node: path_generation, start_s: 5.0, end_s: 8.0}
    expect: {react_within_periods: 3.0, stop_within_s: 2.0, recover_within_s: 4.0}
  truck-kill-path-tracking:
    description: the path tracking process dies at 5 s and is restarted at 8 s
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: kill, node: path_tracking, start_s: 5.0, end_s: 8.0}
    expect: {react_within_periods: 3.0, stop_within_s: 2.0, recover_within_s: 4.0}
  truck-kill-dead-reckoning:
    description: dead reckoning dies at 5 s and stays down (restart policy never); the truck stops and stays stopped
    graph: truck
    duration_s: 9.0
    faults:
      - {kind: kill, node: dead_reckoning, start_s: 5.0}
    expect:
      react_within_periods: 3.0
      stop_within_s: 2.0
      reaction: {topic: vehicle/actuator_command, contains: odometry_}
  truck-kill-safety:
    description: the safety node dies at 5 s and stays down (restart policy never); the central unit stops the truck
    graph: truck
    duration_s: 9.0
    faults:
      - {kind: kill, node: safety, start_s: 5.0}
    expect:
      react_within_periods: 3.0
      stop_within_s: 2.0
      reaction: {topic: vehicle/actuator_command, contains: safety_}
  truck-kill-central-unit:
    description: the central unit dies at 5 s and is restarted at 8 s; motor control slows, then brakes the truck
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: kill, node: central_unit, start_s: 5.0, end_s: 8.0}
    expect: {react_within_periods: 3.0, stop_within_s: 2.0, recover_within_s: 4.0}
  truck-forged-commands:
    description: a rogue process floods 5 m/s actuator commands; motor control refuses them, the truck stops
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: forge, topics: [vehicle/actuator_command], start_s: 4.0, end_s: 8.0, period_s: 0.01,
         fields: {steer_rad: 0.0, wheel_radps: 50.0, source: forged}}
    expect:
      stop_within_s: 2.0
      recover_within_s: 4.0
      reaction: {topic: vehicle/drive_command, contains: "refused:speed"}
    expect_locked:
      keep_moving_mps: 0.5
  truck-camera-lossy:
    description: 30 % of camera frames lost; road following goes on
    graph: truck
    duration_s: 12.0
    faults:
      - {kind: loss, topics: [sensors/camera], start_s: 4.0, end_s: 10.0, share: 0.3}
    expect:
      keep_moving_mps: 0.5
