# Parameters of the deploy room: hardware drivers, health, fault scenarios, launcher.
# Loaded and validated by forkpilot.deploy.config (errors name the key and its allowed range).
camera:
  period_s: 0.1                 # 10 Hz, the rate of sensors/camera in the registry
  max_consecutive_failures: 5   # read failures in a row before the driver reports "fault"
  timestamps: capture           # capture: a frame's capture time (file media time, device monotonic time) mapped
                                #   to the bus clock; bus: the time the driver stepped
  max_clock_lag_s: 0.25         # a frame stamped older than this (or in the future) re-fixes the clock offset
canopen:
  master_node_id: 1             # the CANopen master (this node) produces heartbeats with this id
  traction_node_id: 2           # CiA 402 drive of the front drive wheel (profile velocity mode)
  steering_node_id: 3           # CiA 402 drive of the steering (cyclic synchronous position mode)
  sync_period_s: 0.01           # SYNC every 10 ms: the paper's dead-reckoning period
  heartbeat_period_s: 0.1       # master heartbeat producer time
  heartbeat_timeout_s: 0.35     # a drive silent this long is lost (3.5 x its 100 ms producer time)
  tpdo_timeout_s: 0.05          # actual values older than this make wheel_state invalid (5 SYNC periods)
  command_timeout_s: 0.05       # a drive_command older than this brakes the truck (5 of its 10 ms periods)
  nmt_retry_s: 0.5              # resend NMT start to a drive not yet operational
  steer_rate_tolerance: 0.1     # relative slack on steering.max_rate_radps before a step is refused
  configure_drives: true        # write the PDO mapping and heartbeats by SDO (and read the identity) before NMT start
  sdo_timeout_s: 0.1            # an SDO answer later than this aborts the transfer (0x05040000): the drive is not started
  drive_heartbeat_period_s: 0.1 # written to the drive's 0x1017 (producer heartbeat time)
  drive_master_timeout_s: 0.35  # written to the drive's 0x1016:1: it quick-stops when the master is silent this long
health:
  stale_periods: 3              # a node silent for this many of its periods is stale (issue 9)
  liveliness_prefix: "forkpilot/alive"
launch:
  restart: on-failure           # default restart policy of a node: on-failure | never
  restart_nodes:                # per-node policies where restarting would be unsafe
    simulator: never            # the world's state dies with it (and it is the clock)
    dead_reckoning: never       # a restarted dead reckoning has lost the pose: the truck stays stopped
    safety: never               # a restarted safety node has lost its latched emergency stop
  max_restarts: 3               # per node, then the node is left down and the run is marked degraded
  restart_backoff_s: 1.0        # simulated s before restarting a crashed node: longer than the truck takes to stop
                                #   after the 0.2 s command timeout (0.4 s from 1 m/s), so a restarted node never
                                #   takes over a truck that is still braking
  startup_timeout_s: 20.0       # every node must declare its liveliness token within this time
