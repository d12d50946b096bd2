"""Nodes of the bus demo: a scripted driver and a truck plant with encoders.

With the vehicle room's motor control and dead reckoning (``forkpilot.vehicle.nodes``) they make the
demo graph (``graphs/demo.yaml``): driver -> actuator command -> motor control -> drive command ->
truck -> encoder ticks -> dead reckoning -> odometry.

Interpretation (plant): the front wheel's steering follows its command through a first-order lag
(``steering.lag_s``) capped at ``steering.max_rate_radps``; the wheel speed follows through
``drive.time_constant_s``. Within one 10 ms step the steering angle and the wheel speed are held, so
the pose moves along an exact arc of the tricycle model (paper §3):
dx/dt = ωR cosφ cosθ, dy/dt = ωR cosφ sinθ, dθ/dt = (ωR/L) sinφ.
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.errors import ConfigError
from forkpilot.vehicle.odometry import arc_step
from forkpilot.vehicle.spec import VehicleSpec, default_spec, load_spec


def _spec(spec: VehicleSpec | str | None) -> VehicleSpec:
    if spec is None:
        return default_spec()
    if isinstance(spec, VehicleSpec):
        return spec
    return load_spec(spec)


class ScriptedDriver(NodeCore):
    """Publishes a fixed script of (duration, speed, steering) segments as actuator commands.

    ``segments``: list of ``[duration_s, speed_mps, steer_rad]``; speed is the speed of P, so the
    wheel speed is ω = v / (R cosφ). After the script, the driver commands a stop."""

    name = "driver"
    inputs: dict = {}
    outputs = ("vehicle/actuator_command",)

    def __init__(self, segments: list[list[float]] | None = None, period_s: float = 0.02, spec: str | None = None):
        self.spec = _spec(spec)
        self.period_s = period_s
        segs = segments if segments is not None else [[2.0, 1.0, 0.0], [4.0, 1.0, 0.3], [2.0, 1.0, 0.0], [3.0, 0.8, -0.4], [1.0, 0.0, 0.0]]
        self.segments: list[tuple[int, float, float]] = []
        self._t0: int | None = None
        t_end = 0
        for k, seg in enumerate(segs):
            if len(seg) != 3:
                raise ConfigError(f"segments[{k}]: expected [duration_s, speed_mps, steer_rad], got {seg!r}")
            d, v, phi = (float(x) for x in seg)
            if not (d > 0 and math.isfinite(d)):
                raise ConfigError(f"segments[{k}].duration_s must be > 0, got {d}")
            if abs(v) > self.spec.drive.max_speed_mps:
                raise ConfigError(f"segments[{k}].speed_mps must be within ±{self.spec.drive.max_speed_mps}, got {v}")
            if abs(phi) >= min(self.spec.steering.max_angle_rad, 1.5):
                raise ConfigError(f"segments[{k}].steer_rad must be within ±{min(self.spec.steering.max_angle_rad, 1.5)}, got {phi}")
            t_end += int(round(d * 1e9))
            self.segments.append((t_end, v, phi))

    def command_at(self, t_ns: int) -> tuple[float, float]:
        """The scripted (speed, steering) at ``t_ns``; the script starts at the driver's first step,
        so it plays the same on simulated time (from 0) and on the wall clock (from launch)."""
        if self._t0 is None:
            self._t0 = t_ns
        rel = t_ns - self._t0
        for t_end, v, phi in self.segments:
            if rel < t_end:
                return v, phi
        return 0.0, 0.0

    def update(self, t_ns, inputs):
        v, phi = self.command_at(t_ns)
        wheel = v / (self.spec.geometry.wheel_radius_m * math.cos(phi))
        return {"vehicle/actuator_command": s.ActuatorCommand(t_ns=t_ns, steer_rad=phi, wheel_radps=wheel, source="script")}


class TruckPlant(NodeCore):
    """The truck: drive command in, encoder ticks, measured wheel state and ground truth out.

    ``slip_std``: standard deviation of the relative wheel slip per step (0 = none), drawn from a
    Generator seeded with ``seed``, so dead reckoning drifts from the truth reproducibly."""

    name = "truck"
    outputs = ("sensors/encoders", "vehicle/wheel_state", "sim/truth")

    def __init__(self, command_topic: str = "vehicle/drive_command", period_s: float = 0.01, x_m: float = 0.0, y_m: float = 0.0, theta_rad: float = 0.0, spec: str | None = None, command_timeout_s: float = 0.2, slip_std: float = 0.0, seed: int = 0):
        if command_topic not in ("vehicle/drive_command", "vehicle/actuator_command"):
            raise ConfigError(f"command_topic must be vehicle/drive_command or vehicle/actuator_command, got {command_topic!r}")
        if not (0.0 <= slip_std <= 0.5):
            raise ConfigError(f"slip_std must be in [0, 0.5], got {slip_std}")
        self.spec = _spec(spec)
        self.slip_std = float(slip_std)
        self.rng = np.random.default_rng(seed)
        self.inputs = {command_topic: "latest"}
        self.command_topic = command_topic
        self.period_s = period_s
        self.timeout_ns = int(round(command_timeout_s * 1e9))
        self.x, self.y, self.theta = float(x_m), float(y_m), float(theta_rad)
        self.steer = 0.0
        self.wheel_radps = 0.0
        self.wheel_angle = 0.0
        self.distance = 0.0
        self.seq = 0
        self._last_ns: int | None = None

    def update(self, t_ns, inputs):
        sp = self.spec
        dt = 0.0 if self._last_ns is None else (t_ns - self._last_ns) * 1e-9
        self._last_ns = t_ns
        cmd = inputs.get(self.command_topic)
        usable = cmd is not None and cmd.valid and t_ns - cmd.t_ns <= self.timeout_ns and math.isfinite(cmd.steer_rad) and math.isfinite(cmd.wheel_radps)
        steer_cmd = cmd.steer_rad if usable else self.steer
        wheel_cmd = cmd.wheel_radps if usable else 0.0
        steer_cmd = max(-sp.steering.max_angle_rad, min(sp.steering.max_angle_rad, steer_cmd))
        if dt > 0:
            lag = sp.steering.lag_s
            a = 1.0 if lag <= 0 else 1.0 - math.exp(-dt / lag)
            dsteer = a * (steer_cmd - self.steer)
            cap = sp.steering.max_rate_radps * dt
            self.steer += max(-cap, min(cap, dsteer))
            tau = sp.drive.time_constant_s
            b = 1.0 if tau <= 0 else 1.0 - math.exp(-dt / tau)
            self.wheel_radps += b * (wheel_cmd - self.wheel_radps)
            dwheel = self.wheel_radps * dt
            # wheel slip: the encoder counts the wheel's turn, the ground sees a little less or more
            slip = float(self.rng.normal(0.0, self.slip_std)) if self.slip_std > 0 else 0.0
            ds_front = dwheel * sp.geometry.wheel_radius_m * (1.0 - slip)
            self.x, self.y, self.theta = arc_step(self.x, self.y, self.theta, ds_front * math.cos(self.steer), ds_front * math.sin(self.steer) / sp.geometry.wheelbase_m)
            self.wheel_angle += dwheel
            self.distance += abs(ds_front * math.cos(self.steer))
        drive_count = math.floor(self.wheel_angle / sp.drive_rad_per_count)
        steer_count = int(round(self.steer / sp.steer_rad_per_count))
        self.seq += 1
        speed = self.wheel_radps * sp.geometry.wheel_radius_m * math.cos(self.steer)
        pose = s.Pose2D(self.x, self.y, self.theta)
        return {
            "sensors/encoders": s.EncoderTicks(t_ns=t_ns, drive_count=drive_count, steer_count=steer_count, seq=self.seq),
            "vehicle/wheel_state": s.WheelState(t_ns=t_ns, steer_rad=self.steer, wheel_radps=self.wheel_radps),
            "sim/truth": s.GroundTruth(t_ns=t_ns, pose=pose, speed_mps=speed, cross_track_m=0.0, route_s_m=self.distance),
        }
