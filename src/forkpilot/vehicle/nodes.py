"""Vehicle-room nodes: dead reckoning (paper node c) and motor control (paper node a)."""

from __future__ import annotations

import math

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.errors import ConfigError
from forkpilot.vehicle.kinematics import TractionLimiter, steering_speed_factor
from forkpilot.vehicle.odometry import DeadReckoning
from forkpilot.vehicle.spec import VehicleSpec, default_spec


class DeadReckoningNode(NodeCore):
    """Encoder ticks (every 10 ms) -> odometry of P.

    Every reading is integrated in order (queue input). When no reading has arrived for more than
    ``stale_periods`` periods, the odometry is published with ``valid=False`` so that no consumer
    steers on a frozen pose.

    Interpretation: the issue asks the central unit to stop or slow within three periods of a stream
    that vanished. The central unit runs at 20 ms, so it may see the invalid pose up to two encoder
    periods after it is published; ``stale_periods = 2`` (one lost tick is ridden through, the second
    one flags the pose) keeps flag + central step within three encoder periods of the first missed
    tick."""

    name = "dead_reckoning"
    inputs = {"sensors/encoders": "queue"}
    outputs = ("vehicle/odometry",)

    def __init__(self, spec: VehicleSpec | None = None, x_m: float = 0.0, y_m: float = 0.0, theta_rad: float = 0.0, stale_periods: int = 2):
        self.spec = spec or default_spec()
        self.period_s = self.spec.odometry.period_s
        self.dr = DeadReckoning(self.spec, x_m, y_m, theta_rad)
        self.stale_ns = int(stale_periods * self.period_s * 1e9)
        self._last_reading_ns: int | None = None
        self.rejected = 0

    def update(self, t_ns, inputs):
        for tick in inputs.get("sensors/encoders") or []:
            if not tick.valid:
                self.rejected += 1
                continue
            self.dr.update_counts(tick.t_ns, tick.drive_count, tick.steer_count)
            self._last_reading_ns = tick.t_ns
        st = self.dr.state()
        fresh = self._last_reading_ns is not None and t_ns - self._last_reading_ns <= self.stale_ns
        return {
            "vehicle/odometry": s.Odometry(
                t_ns=t_ns,
                valid=fresh,
                pose=s.Pose2D(st.x_m, st.y_m, st.theta_rad),
                speed_mps=st.speed_mps,
                yaw_rate_radps=st.yaw_rate_radps,
                steer_rad=st.steer_rad,
                distance_m=st.distance_m,
                covariance=tuple(float(v) for v in st.covariance.ravel()),
            )
        }


class MotorControlNode(NodeCore):
    """Actuator command (φ, ω) -> drive command for the steering and traction drives.

    The last gate before the motors, whatever the command's source:

    - a command with NaN/inf, or outside the vehicle's limits (|φ| > max angle, speed beyond the
      forward/reverse maxima) is refused: the truck brakes to a stop and the refusal is counted;
    - no new command for ``late_periods`` of the central unit's period (``command_period_s``)
      starts the slow-down: the steering holds the last command and the wheel speed ramps down at the
      normal deceleration (``drive.max_decel_mps2``), so that a central unit that vanished is answered
      within three of its periods; a fresh command ends it;
    - a command older than ``command_timeout_s`` (the central unit went quiet) brakes to a stop at
      the emergency deceleration;
    - the steering set-point moves at most ``max_rate_radps``; the wheel speed is reduced while the
      wheel is still turning towards its command (:func:`steering_speed_factor`) and then limited in
      acceleration, deceleration and jerk (:class:`TractionLimiter`).

    ``limits`` of the output names what fired (``refused:<why>``, ``late``, ``stale``, ``steer_rate``,
    ``steer_factor``, ``jerk``, ``acceleration``, ``deceleration``, ``velocity``).

    Interpretation: the paper's motor node obeys the last command of the central unit; a command
    lost now and then (one period late) must not jerk the truck, so the slow-down begins after three
    missed periods and is gentle (normal deceleration), and only a silence of ``command_timeout_s``
    (10 periods) brakes hard. Between the two the truck loses at most
    ``max_decel_mps2 * (timeout - late)`` = 0.14 m/s of speed at the paper's parameters."""

    name = "motor_control"
    inputs = {"vehicle/actuator_command": "latest", "vehicle/wheel_state": "latest"}
    outputs = ("vehicle/drive_command",)

    def __init__(
        self,
        spec: VehicleSpec | None = None,
        period_s: float = 0.01,
        command_timeout_s: float = 0.2,
        command_period_s: float = 0.02,
        late_periods: float = 3.0,
    ):
        for key, value in (("period_s", period_s), ("command_timeout_s", command_timeout_s), ("command_period_s", command_period_s), ("late_periods", late_periods)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"motor_control.{key}: must be a positive number, got {value!r}")
        if late_periods * command_period_s > command_timeout_s:
            raise ConfigError(
                f"motor_control.late_periods x command_period_s = {late_periods * command_period_s:g} s must be <= command_timeout_s = {command_timeout_s:g} s"
            )
        self.spec = spec or default_spec()
        self.period_s = period_s
        self.timeout_ns = int(command_timeout_s * 1e9)
        self.late_ns = int(round(late_periods * command_period_s * 1e9))
        self.limiter = TractionLimiter(
            max_velocity=self.spec.drive.max_speed_mps,
            max_acceleration=self.spec.drive.max_accel_mps2,
            max_deceleration=self.spec.drive.emergency_decel_mps2,
            max_jerk=math.nan,  # jerk is shaped by the central unit; braking must not wait for it
        )
        self._cmd_stamp: int | None = None
        self._cmd_seen_ns = 0
        self._steer = 0.0
        self._v0 = 0.0
        self._v1 = 0.0
        self.refused = 0

    def _check(self, cmd: s.ActuatorCommand) -> str | None:
        g, d, st = self.spec.geometry, self.spec.drive, self.spec.steering
        if not (math.isfinite(cmd.steer_rad) and math.isfinite(cmd.wheel_radps)):
            return "non-finite"
        if abs(cmd.steer_rad) > st.max_angle_rad + 1e-9:
            return "steer"
        v = cmd.wheel_radps * g.wheel_radius_m * math.cos(cmd.steer_rad)
        if v > d.max_speed_mps + 1e-9 or v < -d.max_reverse_mps - 1e-9:
            return "speed"
        # the wheel itself must not spin beyond what the maximum speed needs at full lock
        if abs(cmd.wheel_radps) * g.wheel_radius_m > d.max_speed_mps + 1e-9:
            return "wheel"
        return None

    def update(self, t_ns, inputs):
        cmd = inputs.get("vehicle/actuator_command")
        meas = inputs.get("vehicle/wheel_state")
        limits: list[str] = []
        steer_target, speed_target = self._steer, 0.0
        if cmd is None or not cmd.valid:
            limits.append("no-command")
        elif t_ns - cmd.t_ns > self.timeout_ns:
            limits.append("stale")
        else:
            why = self._check(cmd)
            if why:
                self.refused += 1
                limits.append(f"refused:{why}")
            else:
                steer_target = cmd.steer_rad
                speed_target = cmd.wheel_radps * self.spec.geometry.wheel_radius_m
                if cmd.t_ns != self._cmd_stamp:
                    self._cmd_stamp, self._cmd_seen_ns = cmd.t_ns, t_ns
                # late = no NEW command for three periods (the central unit vanished); a command
                # that keeps arriving but late (a loaded network) is bounded by the timeout instead
                if t_ns - self._cmd_seen_ns > self.late_ns:
                    limits.append("late")
                    step = self.spec.drive.max_decel_mps2 * self.period_s
                    # towards zero from the current speed, never faster than commanded
                    slowed = max(abs(self._v0) - step, 0.0)
                    speed_target = math.copysign(min(slowed, abs(speed_target)), speed_target)
        dt = self.period_s
        max_step = self.spec.steering.max_rate_radps * dt
        dsteer = steer_target - self._steer
        if abs(dsteer) > max_step:
            limits.append("steer_rate")
            dsteer = math.copysign(max_step, dsteer)
        self._steer += dsteer
        measured = meas.steer_rad if (meas is not None and meas.valid) else self._steer
        factor = steering_speed_factor(steer_target - measured)
        if factor < 1.0:
            limits.append("steer_factor")
        v, fired = self.limiter.limit(speed_target * factor, self._v0, self._v1, dt)
        limits.extend(fired)
        self._v1, self._v0 = self._v0, v
        wheel = v / self.spec.geometry.wheel_radius_m
        return {
            "vehicle/drive_command": s.ActuatorCommand(
                t_ns=t_ns,
                steer_rad=self._steer,
                wheel_radps=wheel,
                source=cmd.source if cmd is not None else "",
                limits=tuple(limits),
            )
        }
