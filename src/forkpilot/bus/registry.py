"""Every topic once: its message type, nominal rate and whether the recorder logs it."""

from __future__ import annotations

from dataclasses import dataclass

from forkpilot.bus import schema as s


@dataclass(frozen=True)
class Topic:
    name: str
    type: type[s.Message]
    rate_hz: float
    logged: bool = True


TOPICS: dict[str, Topic] = {
    t.name: t
    for t in (
        # sensors (simulator or drivers)
        Topic("sensors/camera", s.CameraFrame, 10.0),
        Topic("sensors/laser", s.LaserImage, 10.0),
        Topic("sensors/sonar", s.SonarSweep, 10.0),
        Topic("sensors/encoders", s.EncoderTicks, 100.0),
        # vehicle
        Topic("vehicle/wheel_state", s.WheelState, 100.0),
        Topic("vehicle/odometry", s.Odometry, 100.0),
        Topic("vehicle/actuator_command", s.ActuatorCommand, 50.0),  # central unit -> motor control
        Topic("vehicle/drive_command", s.ActuatorCommand, 100.0),  # motor control -> drives (after limits)
        # perception
        Topic("vision/verge", s.VergeEstimate, 10.0),
        Topic("vision/proposal", s.CommandProposal, 10.0),
        Topic("sonar/echoes", s.Echoes, 10.0),
        Topic("sonar/reflectors", s.Reflectors, 10.0),
        Topic("sonar/grid", s.OccupancyGrid, 2.0),
        Topic("sonar/proposal", s.CommandProposal, 10.0),
        Topic("ir/points", s.Points3D, 10.0),
        Topic("ir/obstacles", s.VirtualObstacles, 10.0),
        Topic("ir/proposal", s.CommandProposal, 10.0),
        # guidance
        Topic("guidance/path", s.PathMsg, 10.0),
        Topic("guidance/proposal", s.CommandProposal, 20.0),
        Topic("safety/demand", s.SafetyDemand, 50.0),
        # system
        Topic("system/status", s.NodeStatus, 1.0),
        Topic("sim/clock", s.Clock, 100.0, logged=False),
        Topic("sim/truth", s.GroundTruth, 100.0),
        Topic("bus/ping", s.BusProbe, 1000.0, logged=False),  # bus measurements: request
        Topic("bus/pong", s.BusProbe, 1000.0, logged=False),  # bus measurements: echo
    )
}


def topic(name: str) -> Topic:
    try:
        return TOPICS[name]
    except KeyError:
        raise KeyError(f"unknown topic {name!r}; known topics: {', '.join(TOPICS)}") from None
