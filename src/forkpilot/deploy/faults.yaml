# Named fault scenarios and the reaction each must produce (forkpilot fault list / fault run NAME).
# Times are seconds of simulated time from the start of the run. Checks:
#   stop_within_s       speed <= stop_speed_mps within this time of the fault's start, and held until its end
#   slow_within_s       speed <= slow_speed_mps within this time of the fault's start, held until its end
#   keep_moving_mps     speed stays >= this during the whole fault (no false stop)
#   recover_within_s    speed back to recover_fraction of the pre-fault speed within this time of the fault's end
#   reaction            a message on `topic` after the fault's start whose limits/level/reason/state holds `contains`
# Always checked: no collision, never faster than the vehicle's maximum speed, the fault is in the log.
# expect_locked: the reaction instead when launched on the locked-down bus (forged traffic is never delivered).
thresholds:
  stop_speed_mps: 0.02
  recover_fraction: 0.9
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
  truck-kill-dead-reckoning:
    description: dead reckoning dies for 4 s; central unit and safety see stale odometry and stop the truck
    graph: truck
    duration_s: 14.0
    faults:
      - {kind: drop, topics: [vehicle/odometry], start_s: 5.0, end_s: 9.0}
    expect:
      # 0.1 s odometry timeout + controlled stop from 0.9 m/s at 1.5 m/s^2 (0.6 s) + speed-loop lag
      stop_within_s: 1.5
      recover_within_s: 4.0
      reaction: {topic: vehicle/actuator_command, contains: odometry_}
  truck-kill-safety:
    description: the safety node dies for 4 s; the central unit sees its demand go stale and stops
    graph: truck
    duration_s: 14.0
    faults:
      - {kind: drop, topics: [safety/demand], start_s: 5.0, end_s: 9.0}
    expect:
      stop_within_s: 1.5
      recover_within_s: 4.0
      reaction: {topic: vehicle/actuator_command, contains: safety_}
  truck-sonar-unplugged:
    description: the sonar's waveforms stop for 4 s; the safety watchdog stops the truck
    graph: truck
    duration_s: 14.0
    faults:
      - {kind: drop, topics: [sensors/sonar], start_s: 5.0, end_s: 9.0}
    expect:
      stop_within_s: 2.0
      recover_within_s: 4.0
      reaction: {topic: safety/demand, contains: watchdog}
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
