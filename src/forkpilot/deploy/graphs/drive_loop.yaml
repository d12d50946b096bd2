# The actuation chain alone: a scripted central unit, motor control (the last gate before the
# motors) and the truck. The smallest closed loop on which actuator-path faults are asserted.
graph: drive-loop
vehicle: drive-loop
nodes:
  - name: central_unit
    class: forkpilot.bus.demo:ScriptedDriver
    params:
      period_s: 0.02
      segments: [[60.0, 1.0, 0.05]]   # 1 m/s on a gentle left arc for a minute
    outputs: [vehicle/actuator_command]
  - name: motor_control
    class: forkpilot.vehicle.nodes:MotorControlNode
    params: {period_s: 0.01, command_timeout_s: 0.2}
    inputs: {vehicle/actuator_command: latest, vehicle/wheel_state: latest}
    outputs: [vehicle/drive_command]
  - name: truck
    class: forkpilot.bus.demo:TruckPlant
    params: {command_topic: vehicle/drive_command, period_s: 0.01}
    inputs: {vehicle/drive_command: latest}
    outputs: [sensors/encoders, vehicle/wheel_state, sim/truth]
