"""Dead reckoning of P from the drive-wheel incremental encoder and the absolute steering encoder,
every 10 ms (paper §2 c).

Each step the wheel rolls Δs_w = Δcount · 2π R / counts_per_rev with the steering angle φ held
(the mean of the two readings that bound the step); P then travels Δs = Δs_w cosφ and turns
Δθ = Δs_w sinφ / L *along an arc*, integrated exactly:

    x += (Δs/Δθ)(sin(θ+Δθ) − sin θ),   y −= (Δs/Δθ)(cos(θ+Δθ) − cos θ)

(evaluated as a chord 2(Δs/Δθ)sin(Δθ/2) along θ + Δθ/2, free of cancellation) and, for straight
motion (|Δθ| < 1e-6), by the second-order midpoint rule x += Δs cos(θ + Δθ/2), y += Δs sin(θ + Δθ/2).
Plain Euler drifts ~1 mm/s at 10 ms and 1 m/s on a bend; the tests show we do not do that.

Covariance: the wheel distance has variance k_s·|Δs_w| and the steering reading variance σ_φ²;
both are propagated through the Jacobians of the exact step, so the ellipse grows with travelled
distance and with steering.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from forkpilot.vehicle.spec import VehicleSpec

_SMALL_DTHETA = 1e-6


def arc_step(x: float, y: float, theta: float, ds: float, dtheta: float) -> tuple[float, float, float]:
    """Advance pose (x, y, θ) by a path length ds [m] of P and a heading change dtheta [rad].

    The exact arc moves P along the chord 2(ds/dθ)·sin(dθ/2) in the direction θ + dθ/2; written
    with sin(h)/h (h = dθ/2) it has no cancellation for small dθ. Below |dθ| = 1e-6 the
    second-order midpoint rule (chord = ds) is used; its error ds·dθ²/24 is under 1e-13·ds."""
    mid = theta + 0.5 * dtheta
    h = 0.5 * dtheta
    chord = ds if abs(dtheta) < _SMALL_DTHETA else ds * math.sin(h) / h
    return x + chord * math.cos(mid), y + chord * math.sin(mid), theta + dtheta


def wrap_angle(a: float) -> float:
    """Angle in [-π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class OdometryState:
    t_ns: int
    x_m: float
    y_m: float
    theta_rad: float
    speed_mps: float
    yaw_rate_radps: float
    steer_rad: float
    distance_m: float
    covariance: np.ndarray


class DeadReckoning:
    """Integrates encoder readings into the pose of P. Pure: the time comes with every reading.

    ``theta_rad`` is kept continuous (not wrapped) so that integrating is invariant to splitting
    steps; :meth:`state` reports it wrapped to [-π, π)."""

    def __init__(self, spec: VehicleSpec, x_m: float = 0.0, y_m: float = 0.0, theta_rad: float = 0.0):
        self.spec = spec
        self._L = spec.geometry.wheelbase_m
        self._R = spec.geometry.wheel_radius_m
        self._drive_rad = spec.drive_rad_per_count
        self._steer_rad = spec.steer_rad_per_count
        self._window = spec.odometry.speed_window
        self._k_s = spec.odometry.var_distance_m2_per_m
        self._var_phi = spec.odometry.var_steer_rad2
        self.reset(x_m, y_m, theta_rad)

    def reset(self, x_m: float = 0.0, y_m: float = 0.0, theta_rad: float = 0.0) -> None:
        """Forget everything: pose set, covariance zero, next reading only primes the encoders."""
        self.x, self.y, self.theta = float(x_m), float(y_m), float(theta_rad)
        self.distance_m = 0.0
        self.cov = [[0.0] * 3 for _ in range(3)]
        self._last: tuple[int, int, int] | None = None  # t_ns, drive_count, steer_count
        self._history: deque[tuple[int, float, float]] = deque(maxlen=self._window + 1)  # t, s, θ
        self._s_total = 0.0
        self._steer = 0.0
        self._t_ns = 0

    def set_pose(self, x_m: float, y_m: float, theta_rad: float, covariance: np.ndarray | None = None) -> None:
        """Replace the pose (e.g. from a beacon fix) keeping encoder continuity."""
        self.x, self.y, self.theta = float(x_m), float(y_m), float(theta_rad)
        self.cov = [[0.0] * 3 for _ in range(3)] if covariance is None else np.array(covariance, dtype=float).reshape(3, 3).tolist()
        self._history.clear()

    def update_increment(self, t_ns: int, wheel_delta_rad: float, steer_rad: float, steer_prev_rad: float | None = None) -> None:
        """Integrate one step from a wheel rotation [rad] and the steering angle [rad]."""
        phi = steer_rad if steer_prev_rad is None else 0.5 * (steer_rad + steer_prev_rad)
        ds_w = wheel_delta_rad * self._R
        ds = ds_w * math.cos(phi)
        dth = ds_w * math.sin(phi) / self._L
        self._propagate_cov(ds_w, phi)
        self.x, self.y, self.theta = arc_step(self.x, self.y, self.theta, ds, dth)
        self.distance_m += abs(ds)
        self._s_total += ds
        self._steer = steer_rad
        if not self._history:
            self._history.append((self._t_ns, self._s_total - ds, self.theta - dth))
        self._t_ns = int(t_ns)
        self._history.append((self._t_ns, self._s_total, self.theta))

    def update_counts(self, t_ns: int, drive_count: int, steer_count: int) -> None:
        """Integrate one encoder reading (cumulative drive count, absolute steering count)."""
        steer = steer_count * self._steer_rad
        if self._last is None:
            self._last = (int(t_ns), int(drive_count), int(steer_count))
            self._t_ns = int(t_ns)
            self._steer = steer
            self._history.append((self._t_ns, self._s_total, self.theta))
            return
        _, last_drive, last_steer = self._last
        self._last = (int(t_ns), int(drive_count), int(steer_count))
        self.update_increment(t_ns, (drive_count - last_drive) * self._drive_rad, steer, last_steer * self._steer_rad)

    def _propagate_cov(self, ds_w: float, phi: float) -> None:
        """P <- F P Fᵀ + G Q Gᵀ for the midpoint form of the step (exact to second order, ample for
        a covariance). Written out on floats: a 3x3 numpy product costs ten times more than the
        whole pose update at 100 Hz."""
        L = self._L
        c, s = math.cos(phi), math.sin(phi)
        ds, dth = ds_w * c, ds_w * s / L
        mid = self.theta + 0.5 * dth
        cm, sm = math.cos(mid), math.sin(mid)
        a, b = -ds * sm, ds * cm  # F = I + [a, b, 0]ᵀ e_θᵀ
        p = self.cov
        p00, p01, p02, p11, p12, p22 = p[0][0], p[0][1], p[0][2], p[1][1], p[1][2], p[2][2]
        m00, m01, m02 = p00 + a * p02, p01 + a * p12, p02 + a * p22
        m11, m12 = p11 + b * p12, p12 + b * p22
        n00 = m00 + a * m02
        n01 = m01 + b * m02
        n11 = m11 + b * m12
        # G columns: d(x, y, θ)/d(ds_w) and d(x, y, θ)/d(φ)
        dth_dsw, dth_dphi = s / L, ds_w * c / L
        dds_dsw, dds_dphi = c, -ds_w * s
        g0 = (cm * dds_dsw + a * 0.5 * dth_dsw, sm * dds_dsw + b * 0.5 * dth_dsw, dth_dsw)
        g1 = (cm * dds_dphi + a * 0.5 * dth_dphi, sm * dds_dphi + b * 0.5 * dth_dphi, dth_dphi)
        q0, q1 = self._k_s * abs(ds_w), self._var_phi
        c00 = n00 + q0 * g0[0] * g0[0] + q1 * g1[0] * g1[0]
        c01 = n01 + q0 * g0[0] * g0[1] + q1 * g1[0] * g1[1]
        c02 = m02 + q0 * g0[0] * g0[2] + q1 * g1[0] * g1[2]
        c11 = n11 + q0 * g0[1] * g0[1] + q1 * g1[1] * g1[1]
        c12 = m12 + q0 * g0[1] * g0[2] + q1 * g1[1] * g1[2]
        c22 = p22 + q0 * g0[2] * g0[2] + q1 * g1[2] * g1[2]
        self.cov = [[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]

    def speeds(self) -> tuple[float, float]:
        """Speed [m/s] and yaw rate [rad/s] over the rolling window of the last readings."""
        if len(self._history) < 2:
            return 0.0, 0.0
        t0, s0, th0 = self._history[0]
        t1, s1, th1 = self._history[-1]
        dt = (t1 - t0) * 1e-9
        if dt <= 0:
            return 0.0, 0.0
        return (s1 - s0) / dt, (th1 - th0) / dt

    def state(self) -> OdometryState:
        v, w = self.speeds()
        return OdometryState(
            t_ns=self._t_ns,
            x_m=self.x,
            y_m=self.y,
            theta_rad=wrap_angle(self.theta),
            speed_mps=v,
            yaw_rate_radps=w,
            steer_rad=self._steer,
            distance_m=self.distance_m,
            covariance=np.array(self.cov),
        )


def closed_form_pose(wheel_radps: float, steer_rad: float, duration_s: float, wheelbase_m: float, wheel_radius_m: float) -> tuple[float, float, float]:
    """Exact pose after driving constant (ω, φ) from the origin for ``duration_s`` [s]."""
    v = wheel_radps * wheel_radius_m * math.cos(steer_rad)
    w = wheel_radps * wheel_radius_m * math.sin(steer_rad) / wheelbase_m
    th = w * duration_s
    if abs(th) < 1e-12:
        return v * duration_s, 0.5 * v * duration_s * th, th
    r = v / w
    return r * math.sin(th), 2.0 * r * math.sin(0.5 * th) ** 2, th


def euler_pose(wheel_radps: float, steer_rad: float, duration_s: float, dt_s: float, wheelbase_m: float, wheel_radius_m: float) -> tuple[float, float, float]:
    """Plain forward-Euler integration (heading from the start of each step): the reference for
    what dead reckoning must *not* do."""
    v = wheel_radps * wheel_radius_m * math.cos(steer_rad)
    w = wheel_radps * wheel_radius_m * math.sin(steer_rad) / wheelbase_m
    x = y = th = 0.0
    for _ in range(int(round(duration_s / dt_s))):
        x += v * math.cos(th) * dt_s
        y += v * math.sin(th) * dt_s
        th += w * dt_s
    return x, y, th
