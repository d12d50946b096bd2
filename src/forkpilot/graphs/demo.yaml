# The bus demo: a scripted driver, the vehicle room's motor control, the truck (plant + encoders)
# and the vehicle room's dead reckoning, on the local bus. Order = stepping order at equal times.
graph: demo
vehicle: demo
nodes:
  - name: driver
    class: forkpilot.bus.demo:ScriptedDriver
    params:
      period_s: 0.02
      # [duration_s, speed_mps, steer_rad]: straight, left arc, straight, right arc, stop
      segments: [[2.0, 1.0, 0.0], [4.0, 1.0, 0.3], [2.0, 1.0, 0.0], [3.0, 0.8, -0.4], [1.0, 0.0, 0.0]]
    outputs: [vehicle/actuator_command]
  - name: motor_control
    class: forkpilot.vehicle.nodes:MotorControlNode
    params: {period_s: 0.01}
    inputs: {vehicle/actuator_command: latest, vehicle/wheel_state: latest}
    outputs: [vehicle/drive_command]
  - name: truck
    class: forkpilot.bus.demo:TruckPlant
    # wheel slip of 2 % (σ per 10 ms step), seeded: dead reckoning drifts, reproducibly
    params: {command_topic: vehicle/drive_command, period_s: 0.01, slip_std: 0.02, seed: 1}
    inputs: {vehicle/drive_command: latest}
    outputs: [sensors/encoders, vehicle/wheel_state, sim/truth]
  - name: dead_reckoning
    class: forkpilot.vehicle.nodes:DeadReckoningNode
    inputs: {sensors/encoders: {mode: queue, min_rate_hz: 100}}
    outputs: [vehicle/odometry]
