# The whole truck on one bus: the simulator (standing in for the drivers), the paper's nodes
# (a motor control, b safety, c dead reckoning, d central unit, e ultrasonic, f infrared,
# g vision) and path generation / tracking. `forkpilot run` fills in the scenario, seed, speed,
# start pose and lane parameters; node order is the delivery order at equal times.
graph: truck
vehicle: forkpilot
nodes:
  - name: simulator
    class: forkpilot.sim.nodes:SimulatorNode
    params: {scenario: campus, seed: 0}
    inputs: {vehicle/drive_command: latest}
    outputs: [sensors/encoders, vehicle/wheel_state, sensors/camera, sensors/laser, sensors/sonar, sim/truth, sim/clock]
  - name: dead_reckoning
    class: forkpilot.vehicle.nodes:DeadReckoningNode
    params: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
    inputs: {sensors/encoders: queue}
    outputs: [vehicle/odometry]
  - name: vision
    class: forkpilot.vision.node:VisionNode
    params: {side: right}
    inputs: {sensors/camera: latest, vehicle/odometry: latest}
    outputs: [vision/verge, vision/proposal]
  - name: sonar
    class: forkpilot.sonar.node:SonarNode
    inputs: {sensors/sonar: queue, vehicle/odometry: latest}
    outputs: [sonar/echoes, sonar/reflectors, sonar/grid, sonar/proposal]
  - name: infrared
    class: forkpilot.infrared.node:InfraredNode
    inputs: {sensors/laser: queue, vehicle/odometry: latest}
    outputs: [ir/points, ir/obstacles, ir/proposal]
  - name: path_generation
    class: forkpilot.guidance.path:PathGenerationNode
    params: {}
    inputs: {vision/verge: latest, vehicle/odometry: queue, ir/obstacles: latest, sonar/grid: latest, sonar/reflectors: queue, sonar/echoes: queue}
    outputs: [guidance/path]
  - name: path_tracking
    class: forkpilot.guidance.tracking:PathTrackingNode
    params: {}
    inputs: {guidance/path: latest, vehicle/odometry: latest}
    outputs: [guidance/proposal]
  - name: safety
    class: forkpilot.guidance.safety:SafetyNode
    params: {}
    inputs: {vehicle/odometry: latest, sonar/echoes: latest, ir/obstacles: latest}
    outputs: [safety/demand]
  - name: central_unit
    class: forkpilot.guidance.central:CentralUnitNode
    params: {}
    inputs: {ir/proposal: latest, sonar/proposal: latest, guidance/proposal: latest, vision/proposal: latest, safety/demand: latest, vehicle/odometry: latest}
    outputs: [vehicle/actuator_command]
  - name: motor_control
    class: forkpilot.vehicle.nodes:MotorControlNode
    inputs: {vehicle/actuator_command: latest, vehicle/wheel_state: latest}
    outputs: [vehicle/drive_command]
