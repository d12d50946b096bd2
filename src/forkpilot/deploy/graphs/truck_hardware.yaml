# The truck on hardware: an OpenCV camera and CANopen traction/steering drives replace the
# simulator; vision-only guidance (no sonar or laser-stripe driver exists yet, so the safety node
# watches odometry only: a real deployment must add near-range sensors before driving near people).
# Edit the driver params (camera device or video file; CAN interface and channel) for your truck.
graph: truck-hardware
vehicle: forkpilot
# the safety node also reads these; a near-range sonar / laser-stripe driver outside this graph may
# publish them (until one does, the safety node runs on odometry alone: required_inputs below)
external: [sonar/echoes, ir/obstacles]
nodes:
  - name: camera_driver
    class: forkpilot.deploy.camera:CameraDriverNode
    params: {device: 0}
    outputs: [sensors/camera]
  - name: can_drive
    class: forkpilot.deploy.canopen:CanDriveNode
    params: {interface: socketcan, channel: can0}
    inputs: {vehicle/drive_command: latest}
    outputs: [vehicle/wheel_state, sensors/encoders]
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
  - name: safety
    class: forkpilot.guidance.safety:SafetyNode
    params: {required_inputs: [vehicle/odometry]}
    inputs: {vehicle/odometry: latest, sonar/echoes: latest, ir/obstacles: latest}
    outputs: [safety/demand]
  - name: central_unit
    class: forkpilot.guidance.central:CentralUnitNode
    params: {proposal_topics: [vision/proposal]}
    inputs: {vision/proposal: latest, safety/demand: latest, vehicle/odometry: latest}
    outputs: [vehicle/actuator_command]
  - name: motor_control
    class: forkpilot.vehicle.nodes:MotorControlNode
    inputs: {vehicle/actuator_command: latest, vehicle/wheel_state: latest}
    outputs: [vehicle/drive_command]
