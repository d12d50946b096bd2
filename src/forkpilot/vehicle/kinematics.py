"""Tricycle kinematics of the paper's truck (§3): one front wheel drives and steers, reference point P
at the midpoint of the rear axle.

    dx/dt = ωR cosφ cosθ,   dy/dt = ωR cosφ sinθ,   dθ/dt = (ωR / L) sinφ

with φ the steering angle [rad] (left positive), ω the drive-wheel angular speed [rad/s], R the wheel
radius [m] and L the wheelbase [m]. ROS 2's ``tricycle_controller`` uses the same front-wheel-drive
model; its published numbers are the reference cases of the tests.

Written here rather than taken from a library because no maintained Python package provides the
front-wheel-drive tricycle with turning on the spot, reverse and the steering speed reduction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from forkpilot.errors import ConfigError


@dataclass(frozen=True)
class Twist:
    """Body motion at P: longitudinal speed [m/s] and yaw rate [rad/s]."""

    speed_mps: float
    yaw_rate_radps: float

    @property
    def radius_m(self) -> float:
        """Turning radius of P [m] (signed, left positive); ``inf`` when driving straight."""
        if self.yaw_rate_radps == 0.0:
            return math.inf
        return self.speed_mps / self.yaw_rate_radps


def forward(wheel_radps: float, steer_rad: float, wheelbase_m: float, wheel_radius_m: float) -> Twist:
    """Wheel motion (ω, φ) -> body motion (v, θ̇) at P."""
    vf = wheel_radps * wheel_radius_m
    return Twist(vf * math.cos(steer_rad), vf * math.sin(steer_rad) / wheelbase_m)


def inverse(speed_mps: float, yaw_rate_radps: float, wheelbase_m: float, wheel_radius_m: float) -> tuple[float, float]:
    """Body motion (v, θ̇) at P -> (steer_rad, wheel_radps).

    The front wheel moves at the speed of P plus the rotation about P: its velocity is
    (v, θ̇·L), so φ = atan(θ̇L / v) and |ω|R = √(v² + (θ̇L)²). Reversing (v < 0) keeps φ in
    (−π/2, π/2) and turns the wheel backwards. With v = 0 and θ̇ ≠ 0 the truck turns on the spot
    about P: φ = ±π/2 and the wheel runs forwards (its sign follows θ̇ through φ)."""
    lateral = yaw_rate_radps * wheelbase_m
    if speed_mps == 0.0:
        if yaw_rate_radps == 0.0:
            return 0.0, 0.0
        return math.copysign(math.pi / 2, yaw_rate_radps), abs(lateral) / wheel_radius_m
    steer = math.atan(lateral / speed_mps)
    wheel = math.copysign(math.hypot(speed_mps, lateral), speed_mps) / wheel_radius_m
    return steer, wheel


def inverse_curvature(speed_mps: float, curvature_1pm: float, wheelbase_m: float, wheel_radius_m: float) -> tuple[float, float]:
    """(v, κ) -> (steer_rad, wheel_radps), with κ = θ̇ / v the path curvature of P [1/m].

    φ = atan(κL) does not depend on the speed, so a curvature command keeps its steering angle
    when the speed is zero (the wheel is set before the truck moves)."""
    steer = math.atan(curvature_1pm * wheelbase_m)
    wheel = speed_mps / (wheel_radius_m * math.cos(steer))
    return steer, wheel


def steering_speed_factor(steer_error_rad: float) -> float:
    """Drive-speed reduction while the wheel is still turning towards its command.

    Δ = |commanded − measured|: 1 for Δ < π/6, cos Δ for π/6 <= Δ <= π/2, 0.01 beyond (creep, so the
    wheel still rolls and can turn). Same schedule as ROS 2's tricycle_controller."""
    d = abs(steer_error_rad)
    if d < math.pi / 6:
        return 1.0
    if d <= math.pi / 2:
        return math.cos(d)
    return 0.01


def _check_pair(name: str, lo: float, hi: float) -> None:
    for side, v in (("min", lo), ("max", hi)):
        if not math.isnan(v) and v < 0:
            raise ConfigError(f"traction limiter: {side}_{name} = {v} must be >= 0 or NaN (no limit)")
    if not math.isnan(lo) and not math.isnan(hi) and lo > hi:
        raise ConfigError(f"traction limiter: min_{name} = {lo} must be <= max_{name} = {hi}")


def _clamp_magnitude(x: float, lo: float, hi: float) -> float:
    """Clamp |x| into [lo, hi] keeping the sign of x; NaN bounds mean no bound."""
    mag = abs(x)
    if not math.isnan(hi):
        mag = min(mag, hi)
    if not math.isnan(lo):
        mag = max(mag, lo)
    return math.copysign(mag, x)


@dataclass(frozen=True)
class TractionLimiter:
    """Velocity, acceleration, deceleration and jerk limits on a speed command (all magnitudes >= 0;
    NaN means no limit). Semantics follow ROS 2's tricycle_controller ``TractionLimiter``:
    minima are magnitudes too (a minimum velocity keeps a moving truck above creep speed)."""

    min_velocity: float = math.nan
    max_velocity: float = math.nan
    min_acceleration: float = math.nan
    max_acceleration: float = math.nan
    min_deceleration: float = math.nan
    max_deceleration: float = math.nan
    min_jerk: float = math.nan
    max_jerk: float = math.nan

    def __post_init__(self) -> None:
        _check_pair("velocity", self.min_velocity, self.max_velocity)
        _check_pair("acceleration", self.min_acceleration, self.max_acceleration)
        _check_pair("deceleration", self.min_deceleration, self.max_deceleration)
        _check_pair("jerk", self.min_jerk, self.max_jerk)

    def limit_velocity(self, v: float) -> float:
        return _clamp_magnitude(v, self.min_velocity, self.max_velocity)

    def limit_acceleration(self, v: float, v0: float, dt: float) -> float:
        """Limit the change from the previous command v0 over dt [s]. Accelerating means the speed
        magnitude grows without reversing; anything else (slowing, reversing) is decelerating."""
        dv = v - v0
        if dv == 0.0:
            return v
        if abs(v) > abs(v0) and v * v0 >= 0:
            lo, hi = self.min_acceleration, self.max_acceleration
        else:
            lo, hi = self.min_deceleration, self.max_deceleration
        limited = _clamp_magnitude(dv, lo * dt, hi * dt)
        return v if limited == dv else v0 + limited

    def limit_jerk(self, v: float, v0: float, v1: float, dt: float) -> float:
        """Limit the change of acceleration given the two previous commands v0 (last) and v1."""
        dt2 = 2.0 * dt * dt
        da = (v - v0) - (v0 - v1)
        if da == 0.0:
            return v
        limited = _clamp_magnitude(da, self.min_jerk * dt2, self.max_jerk * dt2)
        return v if limited == da else v0 + (v0 - v1) + limited

    def limit(self, v: float, v0: float, v1: float, dt: float) -> tuple[float, tuple[str, ...]]:
        """All limits in order jerk, acceleration, velocity. Returns the limited speed and the
        names of the limits that changed it."""
        if not (math.isfinite(v) and math.isfinite(v0) and math.isfinite(v1)) or dt <= 0:
            raise ValueError(f"traction limiter needs finite speeds and dt > 0, got v={v}, v0={v0}, v1={v1}, dt={dt}")
        fired = []
        out = self.limit_jerk(v, v0, v1, dt)
        if out != v:
            fired.append("jerk")
        nxt = self.limit_acceleration(out, v0, dt)
        if nxt != out:
            fired.append("acceleration" if abs(out) > abs(v0) and out * v0 >= 0 else "deceleration")
        out = nxt
        nxt = self.limit_velocity(out)
        if nxt != out:
            fired.append("velocity")
        return nxt, tuple(fired)

    @classmethod
    def from_spec(cls, spec) -> "TractionLimiter":
        d = spec.drive
        return cls(
            max_velocity=d.max_speed_mps,
            max_acceleration=d.max_accel_mps2,
            max_deceleration=d.max_decel_mps2,
            max_jerk=d.max_jerk_mps3,
        )
