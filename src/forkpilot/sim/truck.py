"""The simulated truck: drives, kinematics, slip, encoders, collisions.

Drives (what the motor-control node's drive command meets in the real truck):

- steering servo: first-order lag ``steering.lag_s`` on the set-point, then at most
  ``steering.max_rate_radps``, clamped to ±``steering.max_angle_rad``;
- traction: first-order speed loop of time constant ``drive.time_constant_s``, its change limited to
  ``drive.max_accel_mps2`` when speeding up and ``drive.emergency_decel_mps2`` when braking, the
  speed clamped to [−max_reverse, max_speed];
- longitudinal slip: the ground moves ``(1 − slip)`` of the wheel's rolling distance, slip an
  Ornstein-Uhlenbeck process (``truck.slip_std``, ``truck.slip_tau_s``) from the seeded generator.

Kinematics at P (paper §3): v = ωR cosφ, θ̇ = ωR sinφ / L, integrated exactly along the arc of each
10 ms step with φ and ω at their step means (:func:`forkpilot.vehicle.odometry.arc_step`).
Encoders read the wheel (slip included, so dead reckoning sees what a real one does) through
:func:`forkpilot.vehicle.sim_encoders.encoder_counts`. Collisions: the footprint polygon of the
spec against the obstacle outlines (shapely), with the clearance to the nearest one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.config import TruckCfg
from forkpilot.vehicle.odometry import arc_step
from forkpilot.vehicle.sim_encoders import encoder_counts
from forkpilot.vehicle.spec import VehicleSpec


@dataclass
class TruckState:
    x_m: float
    y_m: float
    theta_rad: float
    steer_rad: float = 0.0
    steer_ref_rad: float = 0.0  # servo set-point after its lag
    wheel_radps: float = 0.0
    wheel_angle_rad: float = 0.0  # cumulative drive-wheel rotation (what the encoder counts)
    slip: float = 0.0
    distance_m: float = 0.0

    @property
    def pose(self) -> Pose2D:
        return Pose2D(self.x_m, self.y_m, self.theta_rad)


class TruckModel:
    def __init__(self, spec: VehicleSpec, cfg: TruckCfg, pose: Pose2D, rng: np.random.Generator):
        self.spec = spec
        self.cfg = cfg
        self.rng = rng
        self.state = TruckState(pose.x_m, pose.y_m, pose.theta_rad)

    def speed_mps(self) -> float:
        s = self.state
        return s.wheel_radps * self.spec.geometry.wheel_radius_m * (1.0 - s.slip) * math.cos(s.steer_rad)

    def yaw_rate_radps(self) -> float:
        s, g = self.state, self.spec.geometry
        return s.wheel_radps * g.wheel_radius_m * (1.0 - s.slip) * math.sin(s.steer_rad) / g.wheelbase_m

    def step(self, dt_s: float, steer_cmd_rad: float, wheel_cmd_radps: float) -> None:
        """Advance by dt [s] under the drive set-points (non-finite set-points mean stop)."""
        if dt_s <= 0:
            return
        sp, st = self.spec, self.state
        g, d, sr = sp.geometry, sp.drive, sp.steering
        if not (math.isfinite(steer_cmd_rad) and math.isfinite(wheel_cmd_radps)):
            steer_cmd_rad, wheel_cmd_radps = st.steer_ref_rad, 0.0
        steer_cmd = max(-sr.max_angle_rad, min(sr.max_angle_rad, steer_cmd_rad))
        a = 1.0 - math.exp(-dt_s / sr.lag_s) if sr.lag_s > 0 else 1.0
        st.steer_ref_rad += a * (steer_cmd - st.steer_ref_rad)
        step = max(-sr.max_rate_radps * dt_s, min(sr.max_rate_radps * dt_s, st.steer_ref_rad - st.steer_rad))
        phi0 = st.steer_rad
        st.steer_rad = max(-sr.max_angle_rad, min(sr.max_angle_rad, st.steer_rad + step))
        # traction: first-order loop on the wheel's rim speed, limited in acceleration
        r = g.wheel_radius_m
        v_cmd = max(-d.max_reverse_mps, min(d.max_speed_mps, wheel_cmd_radps * r))
        v0 = st.wheel_radps * r
        b = 1.0 - math.exp(-dt_s / d.time_constant_s) if d.time_constant_s > 0 else 1.0
        dv = b * (v_cmd - v0)
        speeding_up = abs(v0 + dv) > abs(v0) and (v0 + dv) * v0 >= 0
        lim = (d.max_accel_mps2 if speeding_up else d.emergency_decel_mps2) * dt_s
        dv = max(-lim, min(lim, dv))
        w0 = st.wheel_radps
        st.wheel_radps = (v0 + dv) / r
        # slip: Ornstein-Uhlenbeck, stationary std slip_std
        c = self.cfg
        if c.slip_std > 0:
            rho = math.exp(-dt_s / c.slip_tau_s)
            st.slip = rho * st.slip + c.slip_std * math.sqrt(1 - rho * rho) * float(self.rng.standard_normal())
        w_mean = 0.5 * (w0 + st.wheel_radps)
        phi = 0.5 * (phi0 + st.steer_rad)
        roll = w_mean * r * dt_s
        st.wheel_angle_rad += w_mean * dt_s
        ground = roll * (1.0 - st.slip)
        ds = ground * math.cos(phi)
        dth = ground * math.sin(phi) / g.wheelbase_m
        st.x_m, st.y_m, st.theta_rad = arc_step(st.x_m, st.y_m, st.theta_rad, ds, dth)
        st.distance_m += abs(ds)

    def encoder_counts(self) -> tuple[int, int]:
        return encoder_counts(self.spec, self.state.wheel_angle_rad, self.state.steer_rad)

    def footprint_world(self) -> np.ndarray:
        st = self.state
        c, s = math.cos(st.theta_rad), math.sin(st.theta_rad)
        fp = self.__dict__.get("_fp_truck")
        if fp is None:  # the spec is frozen: its footprint polygon is built once
            fp = self.__dict__["_fp_truck"] = np.array(self.spec.geometry.footprint, float)
        out = fp @ np.array([[c, s], [-s, c]])
        out[:, 0] += st.x_m
        out[:, 1] += st.y_m
        return out


def footprint_centre(footprint: np.ndarray) -> np.ndarray:
    """``footprint.mean(axis=0)`` of an (n, 2) outline, bit for bit: numpy reduces over the rows
    one after the other and divides by n, which the scalar loop repeats without numpy's call
    overhead (the collision check asks for it every 10 ms)."""
    if footprint.ndim != 2 or footprint.shape[1] != 2 or not 0 < len(footprint) <= 16:
        return footprint.mean(axis=0)
    xs, ys = footprint[:, 0].tolist(), footprint[:, 1].tolist()
    sx, sy = xs[0], ys[0]
    for x, y in zip(xs[1:], ys[1:]):
        sx += x
        sy += y
    n = len(xs)
    return np.array([sx / n, sy / n])


class CollisionChecker:
    """Footprint vs obstacle outlines. Static outlines are indexed once (STRtree); moving ones are
    rebuilt at each query time."""

    def __init__(self, world, search_m: float = 6.0):
        import shapely

        self.world = world
        self.search_m = search_m
        obst = [s for s in world.static_solids if s.obstacle]
        self.static = [shapely.Polygon(s.footprint()) for s in obst]
        self.tree = shapely.STRtree(self.static) if self.static else None
        self.centres = np.array([[s.x_m, s.y_m] for s in obst]).reshape(-1, 2)
        self.radii = np.array([s.bound_radius_m for s in obst])
        self.max_mover_speed_mps = max((s.speed_mps for s in world.moving_solids), default=0.0)
        # (centre x, centre y, t, slack): the last query found nothing within reach with this much
        # to spare; until the footprint centre plus the fastest mover have used it up, the answer
        # cannot change (a bound on motion, not an approximation)
        self._free: tuple[float, float, float, float] | None = None

    def check(self, footprint: np.ndarray, t_s: float) -> tuple[bool, float]:
        """(collision, clearance to the nearest obstacle [m]; inf when none within ``search_m``).
        Outlines whose bounding circle is farther than ``search_m`` are skipped without polygon
        tests. Queries after one that found nothing within reach return at once while the
        footprint's centre and the fastest moving obstacle cannot have used up its margin."""
        c = footprint_centre(footprint)
        if self._free is not None:
            fx, fy, ft, slack = self._free
            if math.hypot(c[0] - fx, c[1] - fy) + self.max_mover_speed_mps * abs(t_s - ft) < slack:
                return False, math.inf
        self._free = None
        reach = float(np.max(np.hypot(*(footprint - c).T)))
        slack = math.inf
        if len(self.radii):
            slack = float(np.min(np.hypot(*(self.centres - c).T) - self.radii)) - reach - self.search_m
        near_static = slack <= 0.0
        movers = []
        for s in self.world.moving_solids:
            m = s.at(t_s)
            gap = math.hypot(m.x_m - c[0], m.y_m - c[1]) - m.bound_radius_m - reach - self.search_m
            if gap <= 0.0:
                movers.append(m)
            slack = min(slack, gap)
        if not near_static and not movers:
            self._free = (float(c[0]), float(c[1]), float(t_s), slack)
            return False, math.inf  # nothing within reach: skip the polygon tests
        import shapely

        fp = shapely.Polygon(footprint)
        cands = []
        if self.tree is not None and near_static:
            lo, hi = footprint.min(axis=0) - self.search_m, footprint.max(axis=0) + self.search_m
            idx = self.tree.query(shapely.box(lo[0], lo[1], hi[0], hi[1]))
            cands = [self.static[i] for i in idx]
        cands.extend(shapely.Polygon(m.footprint()) for m in movers)
        if not cands:
            return False, math.inf
        dist = shapely.distance(fp, np.array(cands, dtype=object))
        m = float(np.min(dist))
        if m > self.search_m:
            return False, math.inf
        return bool(m <= 0.0), m
