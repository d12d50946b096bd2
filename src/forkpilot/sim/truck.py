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
        fp = np.array(self.spec.geometry.footprint)
        return np.stack([st.x_m + c * fp[:, 0] - s * fp[:, 1], st.y_m + s * fp[:, 0] + c * fp[:, 1]], axis=1)


def _padded(polys: list[np.ndarray]) -> np.ndarray:
    """Polygons (K_i, 2) as one (M, V, 2) array, each padded by repeating its first vertex (the
    padding edges have zero length: they neither separate nor bring anything nearer)."""
    v = max((len(p) for p in polys), default=1)
    out = np.empty((len(polys), v, 2))
    for i, p in enumerate(polys):
        out[i, : len(p)] = p
        out[i, len(p) :] = p[0]
    return out


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` (..., 2) to segments a-b (..., 2), broadcast."""
    ab = b - a
    ap = p - a
    den = np.maximum((ab * ab).sum(-1), 1e-30)
    t = np.clip((ap * ab).sum(-1) / den, 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.sqrt((d * d).sum(-1))


def convex_distances(fp: np.ndarray, polys: np.ndarray) -> np.ndarray:
    """Distance (M,) from the convex polygon ``fp`` (K, 2) to each convex polygon of ``polys``
    (M, V, 2): 0 when they overlap or touch (no separating axis among both polygons' edge
    normals), else the least vertex-to-edge distance either way — what shapely's distance gives
    for convex outlines, without building geometry objects every 10 ms."""
    fa, fb = fp, np.roll(fp, -1, axis=0)
    pa, pb = polys, np.roll(polys, -1, axis=1)
    d1 = _point_segment_distance(fp[None, None, :, :], pa[:, :, None, :], pb[:, :, None, :]).min(axis=(1, 2))
    d2 = _point_segment_distance(polys[:, :, None, :], fa[None, None, :, :], fb[None, None, :, :]).min(axis=(1, 2))
    dist = np.minimum(d1, d2)
    # separating axis test: the edge normals of both polygons
    ef = fb - fa
    ep = pb - pa
    axes = np.concatenate([np.broadcast_to(np.stack([-ef[:, 1], ef[:, 0]], -1), (len(polys), len(fp), 2)), np.stack([-ep[..., 1], ep[..., 0]], -1)], axis=1)
    proj_f = np.einsum("mak,vk->mav", axes, fp)
    proj_p = np.einsum("mak,mvk->mav", axes, polys)
    separated = (proj_f.max(-1) < proj_p.min(-1)) | (proj_p.max(-1) < proj_f.min(-1))
    return np.where(separated.any(axis=1), dist, 0.0)


class CollisionChecker:
    """Footprint vs obstacle outlines (convex: boxes, circles as 16-gons). Static outlines are
    tabulated once; moving ones taken at each query time."""

    def __init__(self, world, search_m: float = 6.0):
        self.world = world
        self.search_m = search_m
        obst = [s for s in world.static_solids if s.obstacle]
        self.static = _padded([s.footprint() for s in obst])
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
        c = footprint.mean(axis=0)
        if self._free is not None:
            fx, fy, ft, slack = self._free
            if math.hypot(c[0] - fx, c[1] - fy) + self.max_mover_speed_mps * abs(t_s - ft) < slack:
                return False, math.inf
        self._free = None
        reach = float(np.max(np.hypot(*(footprint - c).T)))
        slack = math.inf
        near = np.zeros(0, int)
        if len(self.radii):
            gaps = np.hypot(*(self.centres - c).T) - self.radii - reach - self.search_m
            slack = float(gaps.min())
            near = np.flatnonzero(gaps <= 0.0)
        movers = []
        for s in self.world.moving_solids:
            m = s.at(t_s)
            gap = math.hypot(m.x_m - c[0], m.y_m - c[1]) - m.bound_radius_m - reach - self.search_m
            if gap <= 0.0:
                movers.append(m)
            slack = min(slack, gap)
        if not len(near) and not movers:
            self._free = (float(c[0]), float(c[1]), float(t_s), slack)
            return False, math.inf  # nothing within reach: skip the polygon tests
        # an outline within search_m of the footprint has its bounding circle within
        # reach + search_m of the footprint's centre: the others cannot be the answer
        fp = np.asarray(footprint, float)
        m = math.inf
        if len(near):
            m = float(convex_distances(fp, self.static[near]).min())
        if movers:
            m = min(m, float(convex_distances(fp, _padded([q.footprint() for q in movers])).min()))
        if m > self.search_m:
            return False, math.inf
        return bool(m <= 0.0), m
