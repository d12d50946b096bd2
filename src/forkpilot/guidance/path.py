"""Path generation: the path to follow, from the road verge, kept in the world frame and smoothed
over time, moved sideways round obstacles inside the road and back, or cut short when no way through.

Road path. Each verge estimate gives the verge in the truck frame at the vision node's look-ahead
distances (lateral offset and heading). The path point is the verge point moved ``verge_offset_m``
along the verge normal towards the road (to the left of a right verge, to the right of a left one).
Those points are put in the world frame with the odometry pose *at the camera frame's time* (a
pose history interpolated), so that they stay where they are as the truck drives on. At every
update the remembered points are brought into the current truck frame and a weighted ridge
least-squares polynomial y(x) = c0 + c1·x + c2·x² + c3·x³ is fitted, each point weighted by its
confidence and by 2^(−age/half_life) (exponential forgetting: smoothing over time), the ridge
(``curvature_prior``) pulling the higher terms towards zero when the points are few. The camera
sees the ground from ~3.6 m ahead of P, so the stretch from P to there comes from memory.

Interpretation: the paper tracks the verge and follows it; it does not say how the path is made.
An offset curve of the tracked verge, fused over time in the world frame, is the reading that keeps
the verge as "the robot's fundamental reference" while tolerating frames where vision is lost:
the path then shortens (it never runs further than ``extrapolate_m`` past the farthest remembered
point) and its speed profile brings the truck to a stop at its end, instead of driving blind.

Obstacles. Outlines of the infrared virtual obstacles (truck frame at their time, moved to the
world frame and remembered for ``obstacle_memory_s`` or until they are behind the truck) and the
occupied cells of the sonar grid (world frame, CV above ``grid_occupied_cv``). Candidate paths are
the road path shifted sideways by d (``shift_step_m`` steps within the allowed shifts), joined to
the current offset by a smoothstep ramp; a candidate is free when every obstacle point keeps at
least half the width + ``clearance_m`` from P's path extended by the footprint's front overhang.
Choice: the road path itself when free (so the truck returns to it once an obstacle is passed);
else the current shift while it stays free (no dithering); else the free shift nearest the road
path, ties towards the road's interior. No free candidate: the road path cut short before the
first blocked point, and no path at all (a stop) when what is left is shorter than ``min_path_m``.

Speed profile along the path: the cruise speed capped by √(a_lat/|κ|), by √(2·a·remaining) to stop
at the end, and by obstacle proximity (linear from 1 to ``slow_factor_min`` as an obstacle comes
within ``clearance_m + slow_band_m`` of the footprint).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.guidance.config import GuidanceConfig, PathConfig, default_config
from forkpilot.guidance.geometry import (
    densify_polygon,
    point_polyline_distance,
    polyline_lengths,
    truck_from_world,
    world_from_truck,
)
from forkpilot.vehicle.spec import VehicleSpec, default_spec


def path_points_from_verge(verge: s.VergeEstimate, offset_m: float) -> np.ndarray:
    """(N, 2) truck-frame points of the line ``offset_m`` from the verge on the road's side."""
    n = min(len(verge.lookahead_m), len(verge.lateral_m), len(verge.heading_rad))
    if n == 0:
        return np.zeros((0, 2))
    x = np.asarray(verge.lookahead_m[:n], dtype=float)
    y = np.asarray(verge.lateral_m[:n], dtype=float)
    h = np.asarray(verge.heading_rad[:n], dtype=float)
    side = 1.0 if verge.side == "right" else -1.0  # road lies left of a right verge
    pts = np.stack([x - side * offset_m * np.sin(h), y + side * offset_m * np.cos(h)], axis=1)
    return pts[np.isfinite(pts).all(axis=1)]


def fit_polynomial(x: np.ndarray, y: np.ndarray, w: np.ndarray, ridge: float, scale_m: float, degree: int = 3) -> np.ndarray | None:
    """Weighted ridge least squares y ≈ Σ c_k x^k. The fit runs on u = x / scale_m so that every
    coefficient is in metres; the ridge (weight ``ridge`` × total weight) acts on the terms of
    degree >= 2. Returns (c0..c_degree) in x, or None when the points cannot fix a line."""
    if len(x) < 2 or float(np.sum(w)) <= 0 or float(np.ptp(x)) < 0.5:
        return None
    u = x / scale_m
    a = np.vander(u, degree + 1, increasing=True)
    ata = (a * w[:, None]).T @ a
    reg = np.zeros(degree + 1)
    reg[2:] = ridge * float(np.sum(w))
    ata += np.diag(reg)
    atb = (a * w[:, None]).T @ y
    try:
        b = np.linalg.solve(ata, atb)
    except np.linalg.LinAlgError:
        return None
    c = b / scale_m ** np.arange(degree + 1)
    return c if np.isfinite(c).all() else None


def smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


class PathGenerationNode(NodeCore):
    """Verge + odometry + obstacles -> ``guidance/path`` (world frame, with a speed per point)."""

    name = "path_generation"

    def __init__(self, spec: VehicleSpec | None = None, config: GuidanceConfig | None = None, cruise_speed_mps: float | None = None, verge_side: str | None = None):
        self.spec = spec or default_spec()
        self.cfg: PathConfig = (config or default_config()).path
        self.period_s = self.cfg.period_s
        self.cruise_mps = cruise_speed_mps if cruise_speed_mps is not None else self.cfg.cruise_speed_mps
        self.verge_side = verge_side or self.cfg.verge_side
        self.inputs = {"vision/verge": "latest", "vehicle/odometry": "queue", "ir/obstacles": "latest", "sonar/grid": "latest"}
        self.outputs = ("guidance/path",)
        self._poses: deque[tuple[int, float, float, float, float]] = deque(maxlen=400)  # t, x, y, θ, distance
        self._verge_pts: list[tuple[np.ndarray, int, float]] = []  # world points, t_ns, weight
        self._last_verge_ns: int | None = None
        self._last_ir_ns: int | None = None
        self._obstacles: list[tuple[np.ndarray, int]] = []  # world points, t_ns
        self._offset_now = 0.0  # lateral offset of the planned path from the road path, at P
        self._target = 0.0
        self._ramp = self.cfg.ramp_m
        self._plan_distance_m: float | None = None
        self._plan_offset0 = 0.0
        g = self.spec.geometry
        self._half_width = g.width_m / 2.0
        self.last_status = "starting"

    # ------------------------------------------------------------------ pose history
    def _pose_at(self, t_ns: int) -> tuple[float, float, float] | None:
        if not self._poses:
            return None
        if t_ns >= self._poses[-1][0]:
            return self._poses[-1][1:4]
        if t_ns <= self._poses[0][0]:
            return self._poses[0][1:4]
        ts = [p[0] for p in self._poses]
        i = int(np.searchsorted(ts, t_ns))
        a, b = self._poses[i - 1], self._poses[i]
        u = (t_ns - a[0]) / max(1, b[0] - a[0])
        dth = math.atan2(math.sin(b[3] - a[3]), math.cos(b[3] - a[3]))
        return (a[1] + u * (b[1] - a[1]), a[2] + u * (b[2] - a[2]), a[3] + u * dth)

    # ------------------------------------------------------------------ inputs
    def _ingest(self, t_ns: int, inputs) -> None:
        for o in inputs.get("vehicle/odometry") or []:
            if o.valid:
                self._poses.append((o.t_ns, o.pose.x_m, o.pose.y_m, o.pose.theta_rad, o.distance_m))
        verge = inputs.get("vision/verge")
        if verge is not None and verge.t_ns != self._last_verge_ns:
            self._last_verge_ns = verge.t_ns
            if verge.valid and verge.confidence >= self.cfg.min_confidence and verge.side == self.verge_side:
                pose = self._pose_at(verge.t_ns)
                pts = path_points_from_verge(verge, self.cfg.verge_offset_m)
                if pose is not None and len(pts):
                    self._verge_pts.append((world_from_truck(pose, pts), verge.t_ns, float(verge.confidence)))
        ir = inputs.get("ir/obstacles")
        if ir is not None and ir.valid and ir.t_ns != self._last_ir_ns:
            self._last_ir_ns = ir.t_ns
            pose = self._pose_at(ir.t_ns)
            outl = [densify_polygon(p.xs, p.ys, 0.1) for p in ir.obstacles if len(p.xs) == len(p.ys) and len(p.xs)]
            outl = [p for p in outl if len(p) and np.isfinite(p).all()]
            if pose is not None and outl:
                self._obstacles.append((world_from_truck(pose, np.concatenate(outl)), ir.t_ns))
        mem_ns = int(self.cfg.memory_s * 1e9)
        self._verge_pts = [v for v in self._verge_pts if t_ns - v[1] <= mem_ns]
        obs_ns = int(self.cfg.obstacle_memory_s * 1e9)
        self._obstacles = [o for o in self._obstacles if t_ns - o[1] <= obs_ns]

    def _obstacle_points_truck(self, pose, grid: s.OccupancyGrid | None) -> np.ndarray:
        parts = []
        behind = -self.spec.geometry.rear_overhang_m - self.cfg.obstacle_forget_behind_m
        kept = []
        for pts, t_o in self._obstacles:
            p = truck_from_world(pose, pts)
            keep = p[:, 0] >= behind
            if keep.any():
                kept.append((pts[keep], t_o))
                parts.append(p[keep])
        self._obstacles = kept
        if grid is not None and grid.valid:
            try:
                cells = grid.cells.to_numpy()
            except ValueError:
                cells = None
            if cells is not None and cells.ndim == 2 and grid.resolution_m > 0:
                res = grid.resolution_m
                r = self.cfg.grid_radius_m
                c0 = int(math.floor((pose[0] - r - grid.origin_x_m) / res))
                r0 = int(math.floor((pose[1] - r - grid.origin_y_m) / res))
                c1, r1 = c0 + int(2 * r / res) + 2, r0 + int(2 * r / res) + 2
                c0, r0 = max(c0, 0), max(r0, 0)
                sub = cells[r0:r1, c0:c1]
                rows, cols = np.nonzero(sub > self.cfg.grid_occupied_cv)
                if len(rows):
                    wx = grid.origin_x_m + (cols + c0 + 0.5) * res
                    wy = grid.origin_y_m + (rows + r0 + 0.5) * res
                    p = truck_from_world(pose, np.stack([wx, wy], axis=1))
                    parts.append(p[p[:, 0] >= behind])
        return np.concatenate(parts) if parts else np.zeros((0, 2))

    # ------------------------------------------------------------------ planning
    def road_fit(self, t_ns: int, pose) -> tuple[np.ndarray, float] | None:
        """Polynomial coefficients of the road path in the current truck frame and the farthest
        supported x [m]; None when memory holds too little."""
        if not self._verge_pts:
            return None
        pts = np.concatenate([v[0] for v in self._verge_pts])
        ages = np.concatenate([np.full(len(v[0]), (t_ns - v[1]) * 1e-9) for v in self._verge_pts])
        conf = np.concatenate([np.full(len(v[0]), v[2]) for v in self._verge_pts])
        p = truck_from_world(pose, pts)
        sel = (p[:, 0] >= -self.cfg.fit_back_m) & (p[:, 0] <= self.cfg.fit_ahead_m)
        if sel.sum() < 3:
            return None
        w = conf[sel] * np.exp2(-ages[sel] / self.cfg.half_life_s)
        c = fit_polynomial(p[sel, 0], p[sel, 1], w, self.cfg.curvature_prior, self.cfg.fit_ahead_m)
        if c is None:
            return None
        return c, float(p[sel, 0].max())

    def _candidate(self, x: np.ndarray, yroad: np.ndarray, dyroad: np.ndarray, shift: float, ramp: float) -> np.ndarray:
        o = self._offset_now + (shift - self._offset_now) * smoothstep(x / ramp)
        norm = np.sqrt(1.0 + dyroad**2)
        return np.stack([x - o * dyroad / norm, yroad + o / norm], axis=1)

    def _free(self, xy: np.ndarray, obst: np.ndarray, need: float) -> np.ndarray:
        """Per path sample: True while every obstacle keeps ``need`` from the swept line so far."""
        if len(obst) == 0:
            return np.ones(len(xy), dtype=bool)
        front = self.spec.geometry.front_m
        d = xy[-1] - xy[-2]
        tip = xy[-1] + d / (math.hypot(*d) or 1.0) * front
        line = np.vstack([xy, tip])
        near = point_polyline_distance(obst, line) < need
        if not near.any():
            return np.ones(len(xy), dtype=bool)
        # index of the first path sample whose body (P .. P + front) reaches a blocking point
        bad = obst[near]
        dist = np.hypot(xy[:, None, 0] - bad[None, :, 0], xy[:, None, 1] - bad[None, :, 1])
        first = int(np.argmax((dist < need + front).any(axis=1)))
        ok = np.ones(len(xy), dtype=bool)
        ok[first:] = False
        return ok

    def update(self, t_ns, inputs):
        self._ingest(t_ns, inputs)
        return {"guidance/path": self._plan(t_ns, inputs.get("sonar/grid"))}

    def _no_path(self, t_ns: int, why: str, valid: bool) -> s.PathMsg:
        self.last_status = why
        return s.PathMsg(t_ns=t_ns, valid=valid, xs=(), ys=(), speeds_mps=())

    def _plan(self, t_ns: int, grid) -> s.PathMsg:
        if not self._poses:
            return self._no_path(t_ns, "no odometry", False)
        _, px, py, pth, dist_m = self._poses[-1]
        pose = (px, py, pth)
        fit = self.road_fit(t_ns, pose)
        if fit is None:
            return self._no_path(t_ns, "no verge in memory", False)
        c, x_support = fit
        cfg = self.cfg
        x_end = min(cfg.horizon_m, x_support + cfg.extrapolate_m)
        if x_end < cfg.min_path_m:
            return self._no_path(t_ns, "remembered road too short", False)
        x0 = -self.spec.geometry.rear_overhang_m
        x = np.arange(x0, x_end + 1e-9, cfg.spacing_m)
        yroad = np.polyval(c[::-1], x)
        dyroad = np.polyval(np.polyder(c[::-1]), x)

        # offset of the previous plan at the distance driven since (the line the truck is on now)
        if self._plan_distance_m is not None:
            u = (dist_m - self._plan_distance_m) / self._ramp
            self._offset_now = self._plan_offset0 + (self._target - self._plan_offset0) * float(smoothstep(np.array(u)))
        obst = self._obstacle_points_truck(pose, grid)
        need = self._half_width + cfg.clearance_m
        side_in = 1.0 if self.verge_side == "right" else -1.0  # +: the road's interior is to the left
        shifts = np.arange(-cfg.max_shift_right_m, cfg.max_shift_left_m + 1e-9, cfg.shift_step_m)
        shifts = shifts[np.argsort(np.abs(shifts) - 1e-6 * side_in * shifts)]  # nearest first, interior first
        chosen = None
        order = [(0.0, cfg.ramp_m), (self._target, self._ramp)] + [(float(d), r) for d in shifts for r in (cfg.ramp_m, 0.6 * cfg.ramp_m)]
        for d, ramp in order:
            xy = self._candidate(x, yroad, dyroad, d, ramp)
            if self._free(xy, obst, need).all():
                chosen = (d, ramp, xy)
                break
        if chosen is None:
            xy = self._candidate(x, yroad, dyroad, self._offset_now, cfg.ramp_m)
            ok = self._free(xy, obst, need)
            keep = int(np.argmin(ok)) if not ok.all() else len(xy)
            xy = xy[:keep]
            if len(xy) < 2 or polyline_lengths(xy)[-1] - (-x0) < cfg.min_path_m:
                self._target, self._plan_offset0, self._plan_distance_m = self._offset_now, self._offset_now, dist_m
                return self._no_path(t_ns, "no free path", True)
            d, ramp = self._offset_now, cfg.ramp_m
            status = "blocked: stopping short"
        else:
            d, ramp, xy = chosen
            status = "road" if d == 0.0 and abs(self._offset_now) < 1e-3 else f"skirting (shift {d:+.1f} m)"
        self._target, self._ramp, self._plan_offset0, self._plan_distance_m = d, ramp, self._offset_now, dist_m
        self.last_status = status
        speeds = self._speeds(xy, obst)
        world = world_from_truck(pose, xy)
        return s.PathMsg(t_ns=t_ns, xs=tuple(float(v) for v in world[:, 0]), ys=tuple(float(v) for v in world[:, 1]), speeds_mps=tuple(float(v) for v in speeds))

    def _speeds(self, xy: np.ndarray, obst: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        s_cum = polyline_lengths(xy)
        v = np.full(len(xy), self.cruise_mps)
        if len(xy) >= 3:
            d1 = np.gradient(xy, s_cum, axis=0)
            d2 = np.gradient(d1, s_cum, axis=0)
            kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
            with np.errstate(divide="ignore"):
                v = np.minimum(v, np.sqrt(cfg.lateral_accel_mps2 / np.maximum(kappa, 1e-9)))
        v = np.minimum(v, np.sqrt(2.0 * cfg.decel_mps2 * np.maximum(s_cum[-1] - s_cum, 0.0)))
        if len(obst) and cfg.slow_band_m > 0:
            gap = np.array([np.min(np.hypot(obst[:, 0] - p[0], obst[:, 1] - p[1])) for p in xy]) - self._half_width - cfg.clearance_m
            f = cfg.slow_factor_min + (1.0 - cfg.slow_factor_min) * np.clip(gap / cfg.slow_band_m, 0.0, 1.0)
            v = v * f
        return v
