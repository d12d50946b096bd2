"""Path generation: the path to follow, from the road verge, kept in the world frame and smoothed
over time, moved sideways round obstacles inside the road and back, or cut short when no way through.

Road path. Each verge estimate gives the verge in the truck frame at the vision node's look-ahead
distances (lateral offset and heading). The path point is the verge point moved ``verge_offset_m``
along the verge normal towards the road (to the left of a right verge, to the right of a left one).
Those points are put in the world frame with the odometry pose *at the camera frame's time* (a
pose history interpolated), so that they stay where they are as the truck drives on. At every
update the remembered points are brought into the current truck frame and a weighted ridge
local quadratic regression y(x) (:func:`local_quadratic_fit`, kernel ``fit_bandwidth_m``) gives
the road path, each point weighted by its confidence and by 2^(−age/half_life) (exponential
forgetting: smoothing over time), a ridge (``curvature_prior``) steadying the curvature term when the
points are few. The camera
sees the ground from ~3.6 m ahead of P, so the stretch from P to there comes from memory.

Interpretation: the paper tracks the verge and follows it; it does not say how the path is made.
An offset curve of the tracked verge, fused over time in the world frame, is the reading that keeps
the verge as "the robot's fundamental reference" while tolerating frames where vision is lost:
the path then shortens (it never runs further than ``extrapolate_m`` past the farthest remembered
point) and its speed profile brings the truck to a stop at its end, instead of driving blind.

A verge frame that disagrees with the remembered road (see :meth:`PathGenerationNode._consistent`)
is left out: a tracker that jumps to a wrong edge for a few frames then bends the path no more
than the gate allows, and one that drifts away for good leaves the truck to stop at the end of
its memory (a vision-loss stop) rather than steer it off the road.

Obstacles. Sonar reflectors with a measured angle (``sonar_reflectors``), outlines of the infrared
virtual obstacles (truck frame at their time, moved to the world frame and remembered as cells until
they are behind the truck, or until the sensor that reported them shows their place empty:
:meth:`PathGenerationNode._clear_ir`, :meth:`PathGenerationNode._clear_sonar`) and the
occupied cells of the sonar grid (world frame, CV above ``grid_occupied_cv``). Candidate paths are
the road path shifted sideways by d (``shift_step_m`` steps within the allowed shifts), joined to
the current offset by a smoothstep ramp (``ramp_m``, or 0.6 of it when the long one is blocked);
a candidate is free when the footprint rectangle, placed at every path sample along the path's
heading, keeps ``clearance_m`` from every obstacle point (if the truck is already closer than
that, no more than its present clearance is asked, so that it can still get away).
Choice: the road path itself when free (so the truck returns to it once an obstacle is passed);
else the current shift while it stays free (no dithering); else the free shift nearest the road
path, ties towards the road's interior. No free candidate: the road path cut short before the
first blocked point, and no path at all (a stop) when what is left is shorter than ``min_path_m``.
While skirting, the verge is not used: the road ahead of the memory is its tangent, or, round
something standing across the verge (which hides it), the arc the truck was driving on the road
when the skirt began (:meth:`PathGenerationNode.road_arc`).

Movers. Tracked outlines (stripe) are carried along their velocity; the truck stops short of that
way and waits (``mover_yield``, :meth:`PathGenerationNode.yield_cut`) instead of skirting it; where a moving outline was seen
stays a zone for a while (a person walking to and fro comes back); the side sonars' first echoes are
followed sweep to sweep and one closing faster than any still reflector of the beam allows is a
mover approaching: an obstacle when the truck can still stop short of it, otherwise the truck
escapes (drives on, shifted away from its side). See :meth:`PathGenerationNode._track_sonar`,
:meth:`PathGenerationNode.sonar_mover_points`, :meth:`PathGenerationNode.mover_zone_points`.

Backing off. A truck that stands for good with an obstacle close ahead backs along its own
recorded track for a short, bounded distance, when nothing that moves is about, and plans the way
on from where it then stands (:meth:`PathGenerationNode.reverse_check`).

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
from forkpilot.guidance.config import resolve, resolve_spec, GuidanceConfig, PathConfig, default_config
from forkpilot.guidance.geometry import (
    densify_polygon,
    polyline_lengths,
    project_on_polyline,
    truck_from_world,
    world_from_truck,
)
from forkpilot.vehicle.spec import VehicleSpec, default_spec


_CELL_M = 0.1  # cell of the world-frame obstacle memory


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


def verge_lateral_near(verge: s.VergeEstimate, x_m: np.ndarray) -> np.ndarray:
    """The verge's lateral offset [m] at truck-frame x nearer than its look-ahead distances: the
    tangent at the nearest reported point followed back (exact on a straight; in a bend of
    radius R off by (x₁ − x)²/2R, towards the truck in a bend away from the verge's side)."""
    n = min(len(verge.lookahead_m), len(verge.lateral_m), len(verge.heading_rad))
    p = np.stack([np.asarray(verge.lookahead_m[:n], dtype=float), np.asarray(verge.lateral_m[:n], dtype=float), np.asarray(verge.heading_rad[:n], dtype=float)], axis=1)
    p = p[np.isfinite(p).all(axis=1) & (np.abs(p[:, 2]) < 1.4)] if n else np.zeros((0, 3))
    xq = np.asarray(x_m, dtype=float)
    if len(p) == 0:
        return np.full(xq.shape, np.nan)
    x1, y1, h1 = p[np.argmin(p[:, 0])]
    return y1 + math.tan(h1) * (xq - x1)


def verge_inside_footprint_m(verge: s.VergeEstimate, half_width_m: float, front_m: float) -> float:
    """How far [m] the verge reaches inside the truck's side line (y = ∓half width on the verge's
    side) at the front edge; negative when it stays outside, −inf when it cannot be told.

    Interpretation: judged at the front edge, not at P: the tangent followed back from the first
    look-ahead (4 m) errs by (4 − x)²/2R, 0.3 m at the front edge of the narrow lane's R 10 m
    bend against 0.8 m at P; the curvature of the heading change between look-aheads, followed
    back, was worse (a bend starting between 4 and 6 m made the straight behind look bent: 29
    good frames of `obstacles` refused at its bend entries)."""
    y = float(verge_lateral_near(verge, np.array([front_m]))[0])
    if not math.isfinite(y):
        return -math.inf
    return y + half_width_m if verge.side == "right" else half_width_m - y


def local_quadratic_fit(x: np.ndarray, y: np.ndarray, w: np.ndarray, stations: np.ndarray, bandwidth_m: float, ridge: float) -> tuple[np.ndarray, np.ndarray]:
    """Kernel-weighted local quadratic regression (LOESS) of y(x), evaluated at ``stations``.

    At each station x_j the points get weights w_i·exp(−½((x_i − x_j)/h)²) and
    y ≈ a + b·(x − x_j) + c·(x − x_j)² is fitted; returns (a_j, b_j) = (y, dy/dx) at the stations.
    A local quadratic reproduces any quadratic exactly and has no curvature bias in a bend, unlike a
    global polynomial over a long window (an arc of 15 m radius is no cubic over 12 m). ``ridge``
    (× the station's total weight × h⁴) pulls c towards 0 where the points are too few to fix it."""
    dx = x[None, :] - stations[:, None]  # (J, N)
    k = w[None, :] * np.exp(-0.5 * (dx / bandwidth_m) ** 2)
    k1 = k * dx
    k2 = k1 * dx
    s0 = k.sum(axis=1)
    s1 = k1.sum(axis=1)
    s2 = k2.sum(axis=1)
    s3 = (k2 * dx).sum(axis=1)
    s4 = (k2 * (dx * dx)).sum(axis=1)
    t0 = k @ y
    t1 = k1 @ y
    t2 = k2 @ y
    a = np.empty((len(stations), 3, 3))
    a[:, 0] = np.stack([s0, s1, s2], axis=1)
    a[:, 1] = np.stack([s1, s2, s3], axis=1)
    a[:, 2] = np.stack([s2, s3, s4], axis=1)
    a[:, 2, 2] += ridge * np.maximum(s0, 1e-300) * bandwidth_m**4
    a[:, 1, 1] += 1e-12 * np.maximum(s0, 1e-300)  # keeps a single-x cluster solvable (flat slope)
    rhs = np.stack([t0, t1, t2], axis=1)
    coef = np.linalg.solve(a, rhs[..., None])[..., 0]
    return coef[:, 0], coef[:, 1]


def arc_points(p0: np.ndarray, psi0_rad: float, kappa_1pm: float, length_m: float, step_m: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 2) and headings [rad] of the circular arc of curvature ``kappa_1pm`` (left
    positive) from ``p0`` at heading ``psi0_rad``, every ``step_m`` over ``length_m``: after arc
    length u, p0 + u·(cos, sin)(ψ0 + κu/2)·sinc(κu/2) (exact for any κ; κ = 0 the tangent)."""
    u = np.linspace(0.0, length_m, max(2, int(math.ceil(length_m / step_m)) + 1))
    half = 0.5 * kappa_1pm * u
    chord = u * np.sinc(half / math.pi)
    pts = np.stack([p0[0] + chord * np.cos(psi0_rad + half), p0[1] + chord * np.sin(psi0_rad + half)], axis=1)
    return pts, psi0_rad + kappa_1pm * u


def first_echo_ranges(msg: s.Echoes, n_sensors: int, min_range_m: float) -> np.ndarray:
    """Range of the first echo of each sonar sensor (its four transducers together) in a sweep, inf
    where it heard nothing beyond its blind range."""
    first = np.full(n_sensors, math.inf)
    for e in msg.echoes:
        k = e.channel // 4
        if 0 <= k < n_sensors and math.isfinite(e.range_m) and e.range_m >= min_range_m:
            first[k] = min(first[k], e.range_m)
    return first


def smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


class PathGenerationNode(NodeCore):
    """Verge + odometry + obstacles -> ``guidance/path`` (world frame, with a speed per point)."""

    name = "path_generation"

    def __init__(self, spec: VehicleSpec | str | None = None, config: GuidanceConfig | str | None = None, overrides: dict | None = None, cruise_speed_mps: float | None = None, verge_side: str | None = None):
        self.spec = resolve_spec(spec)
        self.cfg: PathConfig = resolve(config, overrides).path
        self.period_s = self.cfg.period_s
        self.cruise_mps = cruise_speed_mps if cruise_speed_mps is not None else self.cfg.cruise_speed_mps
        self.verge_side = verge_side or self.cfg.verge_side
        from forkpilot.guidance.health import period_s

        self.verge_stale_s = self.cfg.verge_stale_periods * period_s("vision/verge")
        self.inputs = {"vision/verge": "latest", "vehicle/odometry": "queue", "ir/obstacles": "latest", "sonar/grid": "latest", "sonar/reflectors": "queue", "sonar/echoes": "queue"}
        self._sonar_points = None  # (sensors, 2, 3): poses of the end points A, B of each sonar sensor
        self.outputs = ("guidance/path",)
        self._poses: deque[tuple[int, float, float, float, float]] = deque(maxlen=400)  # t, x, y, θ, distance
        self._verge_pts: list[tuple[np.ndarray, int, float]] = []  # world points, t_ns, weight
        self._bend_hold: tuple[float, float, float, float] | None = None  # the road carried on as an arc while skirting: world x, y, heading of the road path at P when the skirt began, and its curvature [1/m]
        self._driven: deque[tuple[float, float]] = deque(maxlen=400)  # (odometry distance, heading) every 0.1 m driven on the road path
        self._was_skirting = False
        self._verge_cache = None
        self._last_verge_ns: int | None = None
        self._verge_seen: tuple[int, float] | None = None  # (t, odometry distance) of the last usable verge
        self._verge_valid_ns: int | None = None  # time of the last valid verge the vision node reported, skirting or not
        self._rejecting_since: int | None = None
        self.rejected_frames = 0
        self.implausible_frames = 0
        self.reacquisitions = 0
        self._last_ir_ns: int | None = None
        # world 0.1 m cells, one memory per sensor, each cleared only by the sensor that put it there:
        # infrared cell -> [last seen ns, least height of the laser plane where it was seen, m]
        self._obs_ir: dict[tuple[int, int], list] = {}
        # sonar cell -> [last seen ns, sweeps since then that saw its place empty]
        self._obs_sonar: dict[tuple[int, int], list] = {}
        self._last_echoes_ns: int | None = None
        self._tracks: list[dict] = []  # infrared outlines followed frame to frame (moving obstacles)
        # sonar sensor -> its first echoes, sweep after sweep: (t, range, sensor x, y, yaw in the world)
        self._sonar_hist: dict[int, deque] = {}
        self._sonar_movers: dict[int, dict] = {}  # sonar sensor -> the mover it last heard approaching
        self._last_track_echoes_ns: int | None = None
        # world 0.1 m cells where a moving object was seen (walking to and fro: its observed extent)
        # -> last time seen there [ns]
        self._mover_zone: dict[tuple[int, int], int] = {}
        self._lost_walkers: list[dict] = []  # walkers out of view: last seen t, centroid c, way, pts, vmax
        self._grid: s.OccupancyGrid | None = None  # the sonar grid in use (taken every grid_period_s)
        self._grid_cells = None  # (grid, its occupied (rows, cols))
        laser = self.spec.sensors.laser
        self._laser_tan = math.tan(laser.pitch_rad)
        self._x_ground = laser.x_m + laser.z_m / self._laser_tan  # where the plane meets flat ground
        self._offset_now = 0.0  # lateral offset of the planned path from the road path, at P
        self._target = 0.0
        self._ramp = self.cfg.ramp_m
        self._ramp_start_m: float | None = None  # odometry distance where the ramp under way began
        self._ramp_from = 0.0
        g = self.spec.geometry
        self._half_width = g.width_m / 2.0
        self.last_status = "starting"
        self._yield_since: int | None = None  # time the truck began to wait for a mover's way
        self._released_at_m: float | None = None  # odometry distance where the last wait ended
        self.yields = 0
        self._walker_absences: deque[float] = deque(maxlen=8)  # observed times [s] a walker stayed out of the stripe's view
        self._commit_until_m: float | None = None  # odometry distance to which a crossing accepted in a gap is driven on
        self._commit_deadline_ns = 0  # ... and the time by which it should be across
        self.crossings = 0
        self._track: deque[tuple[int, float, float, float]] = deque(maxlen=400)  # (t, x, y, θ) every 0.05 m driven: the ground the footprint has covered
        self._track_dist = -math.inf
        self._stand_since: int | None = None  # time the truck came to a standstill
        self._reverse: dict | None = None  # the reverse manoeuvre under way (see reverse_check)
        self._reversals_here = 0  # reverses since the truck last drove reverse_reset_m forwards
        self._reverse_end_m: float | None = None  # odometry distance where the last reverse ended
        self._after_reverse = False
        self.reversals = 0
        self.last_reverse_refusal = ""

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
                if o.distance_m - self._track_dist >= 0.05:
                    self._track.append((o.t_ns, o.pose.x_m, o.pose.y_m, o.pose.theta_rad))
                    self._track_dist = o.distance_m
        verge = inputs.get("vision/verge")
        # Interpretation: while skirting, the camera looks past the obstacle or across the road (the
        # truck yaws by tens of degrees) and the verge it reports drifts with low confidence (the first
        # skirt of `obstacles` followed such a drift 2.3 m across the road and lost the verge for
        # good); the road is then the remembered one, driven on odometry, for at most skirt_blind_m
        skirting = self._skirting()
        if verge is not None and verge.valid and verge.confidence >= self.cfg.min_confidence and verge.side == self.verge_side:
            self._verge_valid_ns = verge.t_ns  # the camera sees a road (skirting or not): reverse_check
        if verge is not None and verge.t_ns != self._last_verge_ns and not skirting:
            self._last_verge_ns = verge.t_ns
            usable = verge.valid and verge.confidence >= self.cfg.min_confidence and verge.side == self.verge_side
            if usable and verge_inside_footprint_m(verge, self._half_width, self.spec.geometry.front_m) > self.cfg.verge_inside_max_m:
                # Interpretation: the truck stands on the road (it got there on the road path), so a
                # verge under its own footprint is a wrong edge, not the road's: `random:9` cleared its
                # memory for such a verge (4 m off, the truck's centre line on it) and left the road
                usable = False
                self.implausible_frames += 1
            if usable:
                self._verge_seen = (t_ns, self._poses[-1][4] if self._poses else 0.0)
                pose = self._pose_at(verge.t_ns)
                pts = path_points_from_verge(verge, self.cfg.verge_offset_m)
                if pose is not None and len(pts):
                    world = world_from_truck(pose, pts)
                    if self._consistent(t_ns, world):
                        self._verge_pts.append((world, verge.t_ns, float(verge.confidence)))
                        self._bend_hold = None
        ir = inputs.get("ir/obstacles")
        if ir is not None and ir.valid and ir.t_ns != self._last_ir_ns:
            self._last_ir_ns = ir.t_ns
            pose = self._pose_at(ir.t_ns)
            outl = [densify_polygon(p.xs, p.ys, 0.1) for p in ir.obstacles if len(p.xs) == len(p.ys) and len(p.xs)]
            outl = [p for p in outl if len(p) and np.isfinite(p).all()]
            if pose is not None:
                seen = np.concatenate(outl) if outl else np.zeros((0, 2))
                if len(seen):
                    # the laser plane's height where each point was met: the obstacle is at least that tall
                    h = self._plane_height(seen[:, 0])
                    keys = np.floor(world_from_truck(pose, seen) / _CELL_M).astype(np.int64).tolist()
                    # remembered as 0.1 m cells: a box seen in 50 frames is still ~30 points, not 1,500
                    for key, hk in zip(map(tuple, keys), h.tolist()):
                        old = self._obs_ir.get(key)
                        self._obs_ir[key] = [ir.t_ns, hk if old is None else max(old[1], hk)]
                self._clear_ir(ir.t_ns, pose, seen)
                self._track_ir(ir.t_ns, [world_from_truck(pose, o) for o in outl])
        if self.cfg.sonar_reflectors:
            for refl in inputs.get("sonar/reflectors") or []:
                self._ingest_reflectors(refl)
        for echoes in inputs.get("sonar/echoes") or []:
            self._track_sonar(echoes)
            self._clear_sonar(echoes)
        mem_ns = int(self.cfg.memory_s * 1e9)
        if skirting and self._bend_hold is None:
            self._bend_hold = self._road_arc_now(t_ns)
            if self._bend_hold is not None:
                self._driven.clear()  # the road driven after this skirt is measured afresh
        if self._was_skirting and not skirting and self._bend_hold is not None:
            # the skirt is over: from here the vision has the usual grace to show the verge again
            # (stale_speed_cap: slowing after verge_stale_periods, standing within verge_blind_m), the
            # road meanwhile the arc; a skirt's blind distance does not carry on past its end
            self._verge_seen = (t_ns, self._poses[-1][4] if self._poses else 0.0)
        self._was_skirting = skirting
        if not skirting and self._bend_hold is None and self._poses:
            d, th = self._poses[-1][4], self._poses[-1][3]
            if not self._driven or d - self._driven[-1][0] >= 0.1:
                self._driven.append((d, th))
        if not skirting and self._bend_hold is None:
            self._verge_pts = [v for v in self._verge_pts if t_ns - v[1] <= mem_ns]

    def _track_ir(self, t_ns: int, outlines_world: list[np.ndarray]) -> None:
        """Follow the infrared outlines frame to frame: each outline's centroid is matched to the
        nearest track (its position predicted at its velocity) within ``track_gate_m``; the velocity
        is smoothed (``track_alpha``) from the centroid's displacement. Tracks unseen for
        ``track_forget_s`` are dropped. The stripe's outlines are precise (a person's near face), the
        sonar's reflectors too scattered for a velocity, so only the stripe is tracked."""
        cfg = self.cfg
        keep = []
        for tr in self._tracks:
            if t_ns - tr["t"] <= cfg.track_forget_s * 1e9:
                keep.append(tr)
            elif tr.get("walker"):
                # a person who walked out of the stripe's view is not where it last saw them (their
                # way was carried on for track_coast_s; where they walked is the zone's)
                for key in tr["cells"]:
                    self._obs_ir.pop(key, None)
                self._drop_walker_echoes(tr.get("visited", set()) | tr["cells"], set())
                # the direction they left in: over the last second, or (cut by the fan's edge, the
                # outline's centroid stalls there) since the track began
                way = self._walk_direction(tr)
                self._lost_walkers.append({"t": tr["t"], "c": tr["c"], "way": way, "pts": tr["pts"], "vmax": tr.get("vmax", 0.0)})
        self._tracks = keep
        used: set[int] = set()
        for pts in outlines_world:
            c = pts.mean(axis=0)
            best, best_d = None, cfg.track_gate_m
            for i, tr in enumerate(self._tracks):
                if i in used or tr["t"] >= t_ns:
                    continue
                dt = (t_ns - tr["t"]) * 1e-9
                d = float(np.hypot(*(c - (tr["c"] + tr["v"] * dt))))
                if d < best_d:
                    best, best_d = i, d
            if best is None:
                tr = {"c": c, "t": t_ns, "v": np.zeros(2), "n": 1, "pts": pts, "hist": deque([(t_ns, c)], maxlen=12), "trail": [pts], "cells": self._cells_of(pts), "c0": c, "born_skirting": self._skirting()}
                lost = self._is_lost_walker(t_ns, c)
                if lost is not None:
                    tr.update(mover=True, walker=True, vmax=lost["vmax"], way=lost["way"])
                    self._walker_absences.append((t_ns - lost["t"]) * 1e-9)
                    self._lost_walkers.remove(lost)
                self._tracks.append(tr)
                used.add(len(self._tracks) - 1)
                continue
            tr = self._tracks[best]
            tr["hist"].append((t_ns, c))
            # the velocity over the last second (at least half of one), not frame to frame: the outline
            # of a box being revealed, or a sonar-like jitter of a few cm, is no walking person
            t0, c0 = tr["hist"][0]
            span = (t_ns - t0) * 1e-9
            raw = (c - c0) / span if span >= 0.5 else np.zeros(2)
            tr["v"] = raw if tr["n"] == 1 else tr["v"] + cfg.track_alpha * (raw - tr["v"])
            tr.update(c=c, t=t_ns, n=tr["n"] + 1, pts=pts)
            used.add(best)
            if tr["trail"] is not None:
                tr["trail"] = tr["trail"][-39:] + [pts]
            now_cells = self._cells_of(pts)
            tr.setdefault("seen", deque(maxlen=12)).append((t_ns, now_cells))
            # Interpretation: an outline first seen while the truck already skirts something is
            # most likely that obstacle revealed face by face (the box at s = 60 m of `obstacles`:
            # 0.31 m/s, its outline off its own place of a second before, and yielded to as a
            # mover it left the truck standing beside it); such a track is never waited for
            # (unless the truck stands: then no face is being revealed, and an outline whose centroid
            # walks is a walker, even one cut by the fan's edge and so not leaving its place there;
            # the walking person of `obstacles`, first heard by the sonar and skirted before the
            # stripe saw them, was otherwise a standing obstacle and, once their zone had faded,
            # skirted at 0.2 m)
            standing_by = tr["born_skirting"] and abs(self._speed_now()) < 0.05
            if tr["n"] >= cfg.track_min_hits and float(np.hypot(*tr["v"])) >= cfg.track_min_speed_mps and (standing_by or (not tr["born_skirting"] and self._outline_moved(tr, t_ns, now_cells))):
                # Interpretation: once an outline is seen walking it stays a mover, also
                # while it turns round at the end of its walk (its speed over the last second then
                # falls under the bar, and a truck waiting for it would take it for a standing obstacle
                # and skirt it: `obstacles`, s = 150 m)
                tr["mover"] = True
                tr["walker"] = tr.get("walker") or float(np.hypot(*(c - tr["c0"]))) >= cfg.track_trail_min_m  # a box revealed face by face shifts less
            if cfg.mover_yield and tr.get("walker"):
                # Interpretation: a walking person's earlier outlines are where they were, not standing
                # obstacles; kept as such they lay a trail across the lane that a truck waiting for
                # them cannot clear (outside the stripe's fan from where it stands: the planner found
                # "no free path" for good after the person had crossed). Their way is the prediction's
                # and their walk the zone's; only the outline seen now stays an obstacle
                left = tr["cells"] - now_cells
                for key in left:
                    self._obs_ir.pop(key, None)
                self._drop_walker_echoes(left, now_cells)
                tr["visited"] = (tr.get("visited", set()) | now_cells) if len(tr.get("visited", ())) < 4000 else now_cells
                tr["vmax"] = max(tr.get("vmax", 0.0), float(np.hypot(*tr["v"])))
                tr["cells"] = now_cells
            else:
                tr["cells"] = tr["cells"] | now_cells
            if tr["n"] >= cfg.track_min_hits and float(np.hypot(*tr["v"])) >= cfg.mover_zone_min_speed_mps:
                # a slower bar than the prediction's: a person turning round at the end of their walk
                # (0.3 m/s over the last second at s = 150 m of `obstacles`) is still a mover; once
                # it is one, the whole way it was seen on is its zone (it walked in front of the truck
                # before its velocity was known)
                self._mark_zone(t_ns, np.concatenate(tr["trail"]) if tr["trail"] else pts, tr["v"])
                tr["trail"] = None

    def _is_lost_walker(self, t_ns: int, c: np.ndarray) -> dict | None:
        """Whether an outline first seen at world point ``c`` is a walking person the stripe lost
        (walked out of its fan) within ``walker_reid_s``, within ``walker_reid_m`` of where it
        was last seen.

        Interpretation: a person walking to and fro across the lane leaves the stripe's narrow fan
        at each end of their walk and comes back into it; a new track then starts with no speed
        (they turn round at the fan's edge, `obstacles` s = 150 m) and was taken for a standing
        obstacle: its cells, outside the fan once they had gone, stayed in front of the waiting
        truck for good. Seen again where a walker was lost, it is that walker from the start."""
        hold_ns = int(self.cfg.walker_reid_s * 1e9)
        self._lost_walkers = [w for w in self._lost_walkers if t_ns - w["t"] <= hold_ns]
        near = [w for w in self._lost_walkers if float(np.hypot(*(c - w["c"]))) <= self.cfg.walker_reid_m]
        return max(near, key=lambda w: w["t"]) if near else None

    def _walk_direction(self, tr: dict) -> np.ndarray:
        """World vector along which a walking person left the stripe's view (unit, or zero when it
        cannot be told).

        Interpretation: the stripe's fan sees a person only a few tenths of a metre of their walk in
        front of a standing truck, and cut by the fan's edge their outline's centroid stalls there;
        their zone (where they were seen walking, also while the truck approached) shows the line
        they walk on. Its principal axis is that line, pointing from where they were lost towards
        the zone's far part; without a zone, their track's own displacement."""
        c = tr["c"]
        if self._mover_zone:
            z = (np.asarray(list(self._mover_zone), dtype=float) + 0.5) * _CELL_M
            z = z[np.hypot(z[:, 0] - c[0], z[:, 1] - c[1]) <= 5.0]
            if len(z) >= 5:
                m = z.mean(axis=0)
                w, vec = np.linalg.eigh(np.cov((z - m).T))
                u = vec[:, int(np.argmax(w))]
                if float(np.dot(m - c, u)) < 0:
                    u = -u
                if float(np.sqrt(w.max())) >= 0.2:
                    return u
        if "way" in tr and float(np.hypot(*tr["way"])) > 0.5:
            return tr["way"]  # the line they were lost on before, seen again where they left it
        way = c - tr["c0"]
        n = float(np.hypot(*way))
        return way / n if n >= 0.2 else np.zeros(2)

    def _drop_walker_echoes(self, left: set, now: set) -> None:
        """Forget the sonar cells within ``walker_echo_radius_m`` of the cells a walking person's
        outline has left (``left``), unless as near the outline seen now (``now``).

        Interpretation: the sonar places a walking person's echoes as reflectors too; the sweeps
        clear them only where a beam shows their place empty beyond the blind range, so those met
        in front of a truck standing before the person (0.3-0.5 m from its front edge, `obstacles`
        s = 150 m) stayed as a wall after they had walked off. They are the person's, whose way is
        the prediction's; a standing obstacle there is heard again at the next sweep."""
        r = self.cfg.walker_echo_radius_m
        if not left or not self._obs_sonar or r <= 0:
            return
        keys = list(self._obs_sonar)
        p = (np.asarray(keys, dtype=float) + 0.5) * _CELL_M

        def near(cells):
            if not cells:
                return np.zeros(len(keys), dtype=bool)
            q = (np.asarray(list(cells), dtype=float) + 0.5) * _CELL_M
            return (np.hypot(p[:, None, 0] - q[None, :, 0], p[:, None, 1] - q[None, :, 1]) <= r).any(axis=1)

        drop = near(left) & ~near(now)
        for key, d in zip(keys, drop):
            if d:
                del self._obs_sonar[key]

    def _outline_moved(self, tr: dict, t_ns: int, now_cells: set) -> bool:
        """Whether the outline seen now lies off the oldest one kept (0.5-1.1 s ago): fewer than
        ``mover_overlap_max`` of its cells within one cell of the old outline's.

        Interpretation: a box revealed face by face as the truck skirts it (the box at s = 60 m of
        `obstacles`) has a centroid that moves at a walking pace, but what the stripe sees of it
        stays where it was seen; a walking person's outline leaves its own place within a second
        (0.3-0.6 m at 0.3-0.6 m/s, more than their outline is deep). Only the first is a standing
        obstacle to skirt."""
        t_old, old = tr["seen"][0]  # the oldest kept, up to ~1.1 s ago
        if (t_ns - t_old) * 1e-9 < 0.5 or not now_cells:
            return False
        near = {(i + di, j + dj) for i, j in old for di in (-1, 0, 1) for dj in (-1, 0, 1)}
        return len(now_cells & near) / len(now_cells) < self.cfg.mover_overlap_max

    @staticmethod
    def _cells_of(world_pts: np.ndarray) -> set[tuple[int, int]]:
        return set(map(tuple, np.floor(world_pts / _CELL_M).astype(np.int64).tolist()))

    def _mark_zone(self, t_ns: int, world_pts: np.ndarray, velocity: np.ndarray) -> None:
        """Mark the cells of ``world_pts`` and of the line they lie on along ``velocity``, both ways
        for ``mover_zone_extend_m``: a person walking to and fro goes on and comes back along it."""
        ext = self.cfg.mover_zone_extend_m
        if ext > 0:
            u = velocity / max(float(np.hypot(*velocity)), 1e-9)
            d = np.arange(-ext, ext + 1e-9, _CELL_M)
            world_pts = (world_pts[None, :, :] + d[:, None, None] * u[None, None, :]).reshape(-1, 2)
        for key in set(map(tuple, np.floor(world_pts / _CELL_M).astype(np.int64).tolist())):
            self._mover_zone[key] = t_ns

    def mover_zone_points(self, t_ns: int, pose) -> np.ndarray:
        """Truck-frame centres of the cells where a moving object was seen within the last
        ``mover_zone_hold_s`` (dropped once behind the truck).

        Interpretation: a person walking to and fro across the road comes back; where they were
        seen walking is where they may be again. The `obstacles` person at s = 150 m, remembered
        only where last seen and predicted 3 s ahead, walked away, was forgotten, and walked back
        into the side of the truck ramping back to its lane; kept as a zone, the skirt holds its
        shift (or the truck stops short) until the zone is behind."""
        if not self._mover_zone:
            return np.zeros((0, 2))
        hold_ns = int(self.cfg.mover_zone_hold_s * 1e9)
        keys = [k for k, v in self._mover_zone.items() if t_ns - v <= hold_ns]
        p = truck_from_world(pose, (np.asarray(keys, dtype=float) + 0.5) * _CELL_M) if keys else np.zeros((0, 2))
        behind = -self.spec.geometry.rear_overhang_m - self.cfg.obstacle_forget_behind_m
        keep = p[:, 0] >= behind
        self._mover_zone = {k: self._mover_zone[k] for k, ok in zip(keys, keep) if ok}
        return p[keep]

    def predicted_points(self, t_ns: int) -> np.ndarray:
        """World points where the moving tracks' outlines will be over the next ``track_predict_s``
        (every 0.25 s), for tracks seen ``track_min_hits`` times, last within 0.5 s, moving faster
        than ``track_min_speed_mps``.

        Interpretation: the paper's obstacles stand still; a person walking across the road does
        not. Remembering only where they were seen let the truck drive on while a person walked
        towards its lane (`obstacles`, s = 150 m: they walked into its side). Their outline carried
        along their velocity makes the planner wait, or stop short, until they have walked clear."""
        cfg = self.cfg
        out = []
        taus = np.arange(0.25, cfg.track_predict_s + 1e-9, 0.25)
        for tr in self._tracks:
            moving = tr.get("mover", False) if cfg.mover_yield else tr["n"] >= cfg.track_min_hits and float(np.hypot(*tr["v"])) >= cfg.track_min_speed_mps
            if not moving or t_ns - tr["t"] > cfg.track_coast_s * 1e9:
                continue
            lead = (t_ns - tr["t"]) * 1e-9
            out.append((tr["pts"][None, :, :] + tr["v"][None, None, :] * (lead + taus)[:, None, None]).reshape(-1, 2))
        return np.concatenate(out) if out else np.zeros((0, 2))

    def _track_sonar(self, msg: s.Echoes) -> None:
        """Follow each side sonar sensor's first echo sweep to sweep and tell a mover closing in.

        Interpretation: an echo is a range, not a bearing. A reflector that stands still, anywhere in
        the beam (mount yaw ± beam half-angle), was at the range the sensor's motion explains: for
        each bearing of the beam the point heard now is placed in the world and its range from
        where the sensor was ``sonar_track_window_s`` ago is worked out (our own odometry). A first
        echo whose range shrank by more than every such still point allows, by
        ``sonar_track_margin_mps``, is a mover approaching (a person walking in from beside the
        lane, outside the stripe's fan: `obstacles`, s = 150 m); one whose range grew by more than
        any still point allows is moving away. Range jumps above ``sonar_track_jump_m`` between
        sweeps are another reflector: the history restarts."""
        cfg = self.cfg
        if not msg.valid or msg.t_ns == self._last_track_echoes_ns or not cfg.sonar_track_sensors:
            return
        self._last_track_echoes_ns = msg.t_ns
        pose = self._pose_at(msg.t_ns)
        if pose is None:
            return
        son = self.spec.sensors.sonar
        first = first_echo_ranges(msg, len(son.mounts), son.min_range_m)
        c, sn = math.cos(pose[2]), math.sin(pose[2])
        window_ns = int(cfg.sonar_track_window_s * 1e9)
        offs = np.linspace(-son.beam_half_angle_rad, son.beam_half_angle_rad, 7)
        for k in cfg.sonar_track_sensors:
            if not 0 <= k < len(son.mounts):
                continue
            hist = self._sonar_hist.setdefault(k, deque(maxlen=64))
            r = float(first[k])
            if r > son.max_range_m:  # nothing heard within range (inf: nothing at all)
                hist.clear()
                continue
            if hist and abs(r - hist[-1][1]) > cfg.sonar_track_jump_m:
                hist.clear()
            m = son.mounts[k]
            sx, sy = pose[0] + c * m.x_m - sn * m.y_m, pose[1] + sn * m.x_m + c * m.y_m
            hist.append((msg.t_ns, r, sx, sy, pose[2] + m.yaw_rad))
            while msg.t_ns - hist[0][0] > window_ns:
                hist.popleft()
            t0, r0, x0, y0, _ = hist[0]
            dt = (msg.t_ns - t0) * 1e-9
            if len(hist) < cfg.sonar_track_min_sweeps or dt < 0.5 * cfg.sonar_track_window_s:
                continue
            bearings = pose[2] + m.yaw_rad + offs
            pts = np.stack([sx + r * np.cos(bearings), sy + r * np.sin(bearings)], axis=1)
            r0_still = np.hypot(pts[:, 0] - x0, pts[:, 1] - y0)
            closing = (r0 - r0_still.max()) / dt  # faster than any still reflector of the beam
            opening = (r0_still.min() - r0) / dt
            if closing > cfg.sonar_track_margin_mps:
                # towards the truck's centre line, across the travel direction (the road's width)
                side = -1.0 if m.y_m > 0 else 1.0
                normal = np.array([-sn, c]) * side
                speed = min(cfg.sonar_track_max_speed_mps, closing / max(abs(math.sin(m.yaw_rad)), 0.3))
                self._sonar_movers[k] = {"t": msg.t_ns, "pts": pts, "dir": normal, "speed": speed, "side": 1.0 if m.y_m > 0 else -1.0}
            elif opening > cfg.sonar_track_margin_mps:
                self._sonar_movers.pop(k, None)

    def sonar_mover_points(self, t_ns: int, pose) -> tuple[np.ndarray, float]:
        """Truck-frame points where the movers the side sonars heard approaching may be over the next
        ``sonar_track_predict_s`` (the beam's arc at their range, carried towards the lane at their
        speed, kept ``sonar_track_hold_s`` after they were last heard approaching), and whether the
        truck must escape instead: (points, side of the mover to escape from: +1 left, −1 right, 0 none).

        Interpretation: the bearing is unknown, so the whole arc is carried; the direction is across
        the travel direction (a person walks across a road, not along the truck). A mover the truck
        can still stop short of (its nearest arc point, less ``clearance_m``, beyond the front edge
        by more than the stopping distance v²/(2a) + v·t_response at the present speed) becomes an
        obstacle: the path shifts round it or stops before its crossing line. One heard too late for
        that would walk into the side of a truck that stopped: it is left out of the obstacles and
        the truck drives on and away (escape: the shift under way held, the skirt speed cap lifted)."""
        cfg = self.cfg
        v = abs(self._speed_now())
        d_stop = v * v / (2.0 * cfg.decel_mps2) + v * self.spec.safety.response_time_s
        out = []
        escape = 0.0
        for k, mv in list(self._sonar_movers.items()):
            age_s = (t_ns - mv["t"]) * 1e-9
            if age_s > cfg.sonar_track_hold_s:
                del self._sonar_movers[k]
                continue
            reach = mv["speed"] * (age_s + cfg.sonar_track_predict_s)
            d = np.arange(0.0, reach + 1e-9, 0.1)
            band = truck_from_world(pose, (mv["pts"][None, :, :] + d[:, None, None] * mv["dir"][None, None, :]).reshape(-1, 2))
            room = float(band[:, 0].min()) - self.spec.geometry.front_m - cfg.clearance_m
            if room >= d_stop:
                out.append(band)
            elif float(band[:, 0].max()) > -self.spec.geometry.rear_overhang_m:
                escape = mv["side"]
        return (np.concatenate(out) if out else np.zeros((0, 2))), escape

    @property
    def obstacle_cells(self) -> set[tuple[int, int]]:
        """Every remembered obstacle cell (world frame, ``_CELL_M`` squares), from either sensor."""
        return set(self._obs_ir) | set(self._obs_sonar)

    def _plane_height(self, x_truck: np.ndarray) -> np.ndarray:
        """Height [m] of the laser plane above flat ground at truck-frame x (0 beyond where it meets it)."""
        laser = self.spec.sensors.laser
        return np.maximum(laser.z_m - (np.asarray(x_truck, dtype=float) - laser.x_m) * self._laser_tan, 0.0)

    def _clearable(self, p: np.ndarray) -> np.ndarray:
        """Cells (truck frame) a skirting truck may still clear: only well ahead of its front edge.
        Beside the truck the sensors do not cover an obstacle, and a flat face seen obliquely
        returns no sonar echo: unseen there says nothing, and the ramp back to the road must still
        keep clear of it (forgetting it turned the ramp back towards a box in an early run)."""
        if not self._skirting() or self._speed_now() < 0.05:
            # standing, the view does not change: what the sensors show empty is empty (a person who
            # walked away from in front of a truck stopped short while shifted left no ghost)
            return np.ones(len(p), dtype=bool)
        return p[:, 0] > self.spec.geometry.front_m + self.cfg.skirt_keep_ahead_m

    def _clear_ir(self, t_ns: int, pose, seen: np.ndarray) -> None:
        """Forget the infrared cells that this stripe frame shows empty.

        Interpretation: the stripe sees an obstacle wherever the laser plane passes below the
        obstacle's top. A cell was seen where the plane ran at height h (so the obstacle is at least
        h tall); it is seen again, if still there, wherever the plane runs no higher than h: from
        that distance out to where the plane meets the ground, within the fan, and not behind a
        nearer point of this frame on the same bearing. There, a cell unseen for ``ir_forget_s`` is
        forgotten. A low obstacle (a pallet, seen only in the last ~0.5 m before the plane meets the
        ground) is therefore kept once it is closer, under the plane: forgetting it there by time let
        a truck that had stopped short of a pallet drive into it. A person (seen at any distance)
        who walks away is forgotten one ``ir_forget_s`` after the stripe last met them."""
        if not self._obs_ir:
            return
        forget_ns = int(self.cfg.ir_forget_s * 1e9)
        old = [k for k, v in self._obs_ir.items() if t_ns - v[0] >= forget_ns]
        if not old:
            return
        laser = self.spec.sensors.laser
        p = truck_from_world(pose, (np.asarray(old, dtype=float) + 0.5) * _CELL_M)
        h_seen = np.array([self._obs_ir[k][1] for k in old])
        dx, dy = p[:, 0] - laser.x_m, p[:, 1] - laser.y_m
        vis = (dx > 0.0) & (p[:, 0] <= self._x_ground) & (np.abs(dy) <= dx * math.tan(laser.fan_half_angle_rad))
        vis &= self._plane_height(p[:, 0]) <= h_seen + 0.02
        if len(seen) and vis.any():
            # occlusion: a point of this frame nearer on (about) the same bearing hides the cell
            b_seen = np.arctan2(seen[:, 1] - laser.y_m, seen[:, 0] - laser.x_m)
            r_seen = np.hypot(seen[:, 0] - laser.x_m, seen[:, 1] - laser.y_m)
            b, r = np.arctan2(dy, dx), np.hypot(dx, dy)
            hidden = ((np.abs(b[:, None] - b_seen[None, :]) < 0.03) & (r_seen[None, :] < r[:, None] - 0.15)).any(axis=1)
            vis &= ~hidden
        vis &= self._clearable(p)
        for key, forget in zip(old, vis):
            if forget:
                del self._obs_ir[key]

    def _clear_sonar(self, msg: s.Echoes) -> None:
        """Forget the sonar cells that sweeps keep showing empty.

        Interpretation: a sensor's first echo bounds the free space of its beam: nothing that
        reflects stands nearer than that range within the beam's cone (mount yaw ± beam half-angle,
        narrowed by ``sonar_clear_beam_frac`` where the beam is weak). A sonar cell inside that cone,
        beyond the blind zone and more than ``sonar_clear_margin_m`` short of the first echo (no echo:
        the maximum range), counts one empty sweep; after ``sonar_clear_sweeps`` of them, with no
        reflector placing it again in between, it is forgotten. Cells behind the first echo (in its
        shadow) or outside every cone are kept: a person who walked onto the road leaves no trail,
        an obstacle out of view stays remembered."""
        if not msg.valid or msg.t_ns == self._last_echoes_ns:
            return
        self._last_echoes_ns = msg.t_ns
        if not self._obs_sonar:
            return
        pose = self._pose_at(msg.t_ns)
        if pose is None:
            return
        son = self.spec.sensors.sonar
        first = np.minimum(first_echo_ranges(msg, len(son.mounts), son.min_range_m), son.max_range_m)
        keys = list(self._obs_sonar)
        p = truck_from_world(pose, (np.asarray(keys, dtype=float) + 0.5) * _CELL_M)
        empty = np.zeros(len(keys), dtype=bool)
        half = son.beam_half_angle_rad * self.cfg.sonar_clear_beam_frac
        for k, m in enumerate(son.mounts):
            dx, dy = p[:, 0] - m.x_m, p[:, 1] - m.y_m
            r = np.hypot(dx, dy)
            off = np.abs(np.arctan2(np.sin(np.arctan2(dy, dx) - m.yaw_rad), np.cos(np.arctan2(dy, dx) - m.yaw_rad)))
            empty |= (off <= half) & (r >= son.min_range_m) & (r <= first[k] - self.cfg.sonar_clear_margin_m)
        empty &= self._clearable(p)
        for key, e in zip(keys, empty):
            if e and self._obs_sonar[key][0] < msg.t_ns:
                self._obs_sonar[key][1] += 1
                if self._obs_sonar[key][1] >= self.cfg.sonar_clear_sweeps:
                    del self._obs_sonar[key]

    def _ingest_reflectors(self, msg: s.Reflectors) -> None:
        """Sonar reflectors with a measured angle become obstacle points (reaching ~5 m past the
        front, twice as far as the laser stripe, so that there is room to skirt). The point is
        placed from the sensor's end point A (or B) along its listening angle, in the world with
        our own odometry at the emission time (never the pose a driver may attach)."""
        if not msg.valid or not msg.reflectors:
            return
        if self._sonar_points is None:
            from forkpilot.sonar.signal import point_poses

            self._sonar_points = point_poses(self.spec)
        pose = self._pose_at(msg.t_ns)
        if pose is None:
            return
        pts = []
        for r in msg.reflectors:
            if not (0 <= r.sensor < len(self._sonar_points)):
                continue
            for j, (rng, th) in enumerate(((r.r_a_m, r.theta_a_rad), (r.r_b_m, r.theta_b_rad))):
                if th is None or not (math.isfinite(rng) and math.isfinite(th)) or rng > self.cfg.sonar_max_range_m:
                    continue
                x0, y0, yaw = self._sonar_points[r.sensor, j]
                pts.append((x0 + rng * math.cos(yaw + th), y0 + rng * math.sin(yaw + th)))
        if pts:
            w = world_from_truck(pose, np.asarray(pts))
            for key in set(map(tuple, np.floor(w / _CELL_M).astype(np.int64).tolist())):
                self._obs_sonar[key] = [msg.t_ns, 0]

    def _verge_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The remembered verge points as arrays (world points, their frame times [ns], confidence),
        rebuilt only when the memory changed (it is read two or three times per update)."""
        key = (len(self._verge_pts), id(self._verge_pts[0][0]), id(self._verge_pts[-1][0]))
        if self._verge_cache is None or self._verge_cache[0] != key:
            pts = np.concatenate([v[0] for v in self._verge_pts])
            lens = [len(v[0]) for v in self._verge_pts]
            t_pts = np.repeat(np.array([v[1] for v in self._verge_pts], dtype=np.int64), lens)
            conf = np.repeat(np.array([v[2] for v in self._verge_pts], dtype=float), lens)
            self._verge_cache = (key, pts, t_pts, conf)
        return self._verge_cache[1:]

    def _consistent(self, t_ns: int, world: np.ndarray) -> bool:
        """Gate a new verge frame against the remembered road path.

        Where memory covers the frame's points, the new path points must lie within ``gate_m`` of
        the fitted path; beyond the farthest remembered point the road may bend, so the gate
        widens by ½·κ_max·d² (d: distance beyond memory, κ_max = ``gate_curvature_1pm``). A frame
        that fails is rejected (counted in ``rejected_frames``). If frames keep failing for
        ``reacquire_s`` the memory is judged wrong instead and cleared, so a stale or mistaken
        memory cannot lock the vision out for good."""
        cfg = self.cfg
        if not self._verge_pts or not self._poses:
            return True
        pose = self._poses[-1][1:4]
        p = truck_from_world(pose, world)
        if self._bend_hold is not None:
            # after a skirt driven on the road's arc: a new verge must agree with that arc, whose
            # error grows as ½·δκ·d² with the distance d from where it was taken (δκ:
            # skirt_gate_curvature_1pm, the uncertainty of the driven curvature)
            xs = np.arange(min(float(p[:, 0].min()), 0.0) - 0.5, max(float(p[:, 0].max()), 0.0) + 0.5, cfg.spacing_m)
            y_arc, _ = self.road_arc(pose, xs)
            y_fit = np.interp(p[:, 0], xs, y_arc)
            anchor = truck_from_world(pose, np.array([self._bend_hold[:2]]))[0]
            d = np.hypot(p[:, 0] - anchor[0], p[:, 1] - anchor[1])
            allowed = cfg.gate_m + 0.5 * cfg.skirt_gate_curvature_1pm * d**2
            x_support = -math.inf
        else:
            fit = self.road_fit(t_ns, pose, p[:, 0])
            if fit is None:
                return True
            y_fit, _, x_support = fit
            beyond = np.maximum(p[:, 0] - x_support, 0.0)
            allowed = cfg.gate_m + 0.5 * cfg.gate_curvature_1pm * beyond**2
        if np.all(np.abs(p[:, 1] - y_fit) <= allowed):
            self._rejecting_since = None
            return True
        self.rejected_frames += 1
        if self._rejecting_since is None:
            self._rejecting_since = t_ns
        elif t_ns - self._rejecting_since >= cfg.reacquire_s * 1e9 and x_support < cfg.min_path_m + cfg.extrapolate_m + 2.0:
            self._verge_pts.clear()
            self._rejecting_since = None
            self.reacquisitions += 1
            return True
        return False

    def _obstacle_points_truck(self, pose, grid: s.OccupancyGrid | None) -> np.ndarray:
        parts = []
        behind = -self.spec.geometry.rear_overhang_m - self.cfg.obstacle_forget_behind_m
        for mem in (self._obs_ir, self._obs_sonar):
            if not mem:
                continue
            keys = list(mem) if mem is self._obs_ir else [k for k in mem if k not in self._obs_ir]
            if not keys:
                continue
            p = truck_from_world(pose, (np.asarray(keys, dtype=float) + 0.5) * _CELL_M)
            keep = p[:, 0] >= behind
            for k, ok in zip(keys, keep):
                if not ok:
                    del mem[k]
            parts.append(p[keep])
        occupied = self._grid_occupied(grid)
        if occupied is not None:
            rows_all, cols_all = occupied
            if len(rows_all):
                res = grid.resolution_m
                r = self.cfg.grid_radius_m
                c0 = int(math.floor((pose[0] - r - grid.origin_x_m) / res))
                r0 = int(math.floor((pose[1] - r - grid.origin_y_m) / res))
                c1, r1 = c0 + int(2 * r / res) + 2, r0 + int(2 * r / res) + 2
                c0, r0 = max(c0, 0), max(r0, 0)
                win = (rows_all >= r0) & (rows_all < r1) & (cols_all >= c0) & (cols_all < c1)
                rows, cols = rows_all[win], cols_all[win]
                if len(rows):
                    wx = grid.origin_x_m + (cols + 0.5) * res
                    wy = grid.origin_y_m + (rows + 0.5) * res
                    p = truck_from_world(pose, np.stack([wx, wy], axis=1))
                    parts.append(p[p[:, 0] >= behind])
        return np.concatenate(parts) if parts else np.zeros((0, 2))

    def _grid_occupied(self, grid) -> tuple[np.ndarray, np.ndarray] | None:
        """(rows, cols) of the grid's cells above ``grid_occupied_cv`` (row-major order), found once
        per grid taken, not once per update; None for no usable grid."""
        if grid is None or not grid.valid:
            return None
        if self._grid_cells is not None and self._grid_cells[0] is grid:
            return self._grid_cells[1]
        try:
            cells = grid.cells.to_numpy()
        except ValueError:
            cells = None
        occ = None
        if cells is not None and cells.ndim == 2 and grid.resolution_m > 0:
            occ = np.nonzero(cells > self.cfg.grid_occupied_cv)
        self._grid_cells = (grid, occ)
        return occ

    # ------------------------------------------------------------------ planning
    def road_fit(self, t_ns: int, pose, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
        """The road path in the current truck frame at the stations ``x``: (y, dy/dx) and the
        farthest supported x [m]; None when memory holds too little."""
        if not self._verge_pts:
            return None
        pts, t_pts, conf = self._verge_arrays()
        ages = (t_ns - t_pts) * 1e-9
        p = truck_from_world(pose, pts)
        sel = (p[:, 0] >= -self.cfg.fit_back_m) & (p[:, 0] <= self.cfg.fit_ahead_m)
        if sel.sum() < 3 or float(np.ptp(p[sel, 0])) < 0.5:
            return None
        w = conf[sel] * np.exp2(-ages[sel] / self.cfg.half_life_s)
        y, dy = local_quadratic_fit(p[sel, 0], p[sel, 1], w, x, self.cfg.fit_bandwidth_m, self.cfg.curvature_prior)
        if not (np.isfinite(y).all() and np.isfinite(dy).all()):
            return None
        return y, dy, float(p[sel, 0].max())

    def road_tail(self, t_ns: int, pose) -> tuple[float, float, float] | None:
        """(y, dy/dx, x) of the remembered road path at its farthest point, when that lies
        behind the stretch :meth:`road_fit` uses (all of it more than ``fit_back_m`` behind P), from
        the points within ``skirt_blind_m`` behind P; None when too few.

        Interpretation: a skirt drives on the remembered road carried on as its tangent beyond its
        end (verge unused while shifted); a long skirt (the box at s = 360 m of `obstacles`, backed
        off from and skirted again) outlasted the memory ahead of P, and the ramp back, 10 m past
        where the skirt began, stood at "no verge in memory" though the tangent was as good as before."""
        if not self._verge_pts:
            return None
        pts, t_pts, conf = self._verge_arrays()
        p = truck_from_world(pose, pts)
        sel = (p[:, 0] >= -self.cfg.skirt_blind_m) & (p[:, 0] <= self.cfg.fit_ahead_m)
        if sel.sum() < 3 or float(np.ptp(p[sel, 0])) < 0.5:
            return None
        w = conf[sel] * np.exp2(-((t_ns - t_pts[sel]) * 1e-9) / self.cfg.half_life_s)
        x_end = float(p[sel, 0].max())
        y, dy = local_quadratic_fit(p[sel, 0], p[sel, 1], w, np.array([x_end]), self.cfg.fit_bandwidth_m, self.cfg.curvature_prior)
        if not (np.isfinite(y).all() and np.isfinite(dy).all()):
            return None
        return float(y[0]), float(dy[0]), x_end

    def driven_curvature(self) -> float | None:
        """Curvature [1/m] of the way the truck drove on the road path over the last
        ``skirt_curve_driven_m``: the least-squares slope of its odometry heading along the distance
        driven (a circle gives 1/R exactly); None with less than half that distance recorded.

        Interpretation: the truck got there following the road, so its own heading change measures
        the road's bend; odometry measures it better than the vision's remembered verge points,
        whose far look-aheads sit ~0.1 m inside the bend (`obstacles`, R 20 m bend before the van:
        a parabola fitted to the memory gave R 25 m against the lane's 18.6 m, the heading along
        the odometry R 20 m)."""
        span = self.cfg.skirt_curve_driven_m
        if len(self._driven) < 3:
            return None
        d = np.array([v[0] for v in self._driven])
        sel = d >= d[-1] - span
        if float(np.ptp(d[sel])) < 0.5 * span or sel.sum() < 3:
            return None
        dd = d[sel] - d[sel].mean()
        th = np.unwrap(np.array([v[1] for v in self._driven])[sel])
        return float(np.dot(dd, th - th.mean()) / np.dot(dd, dd))

    def _road_arc_now(self, t_ns: int) -> tuple[float, float, float, float] | None:
        """The arc the road is carried on as while skirting (:meth:`road_arc`): world x, y and
        heading of the road path at P now, and the curvature the truck drove
        (:meth:`driven_curvature`); None when either cannot be told.

        The place and heading are the weighted least-squares fit, with that curvature fixed, of the
        remembered path points within ``fit_back_m`` of P (the local fit's weights): 6 m of memory
        fix a heading better than the local quadratic's kernel, and the memory's far end, which
        the obstacle may already have bent (the van), is left out.

        Interpretation: only a skirt round something that hides the verge (:meth:`hides_verge`)
        is driven on the arc; round an obstacle inside the road the camera still sees the verge
        beside it and the remembered road (its local fit, then its tangent) is kept. On the whole
        loop the arc for every skirt changed the skirt of the box at s = 60 m of `obstacles`
        (straight road: the arc is the road's tangent at P instead of the remembered points ahead),
        and the truck came to the walking person at s = 150 m 14 s earlier, in a phase of their walk
        where it waits for good (docs/guidance.md)."""
        if not self._poses or not self._verge_pts:
            return None
        pose = self._poses[-1][1:4]
        if not self.hides_verge(t_ns, pose):
            return None
        kappa = self.driven_curvature()
        if kappa is None:
            return None
        kappa = float(np.clip(kappa, -self.cfg.gate_curvature_1pm, self.cfg.gate_curvature_1pm))
        pts, t_pts, conf = self._verge_arrays()
        p = truck_from_world(pose, pts)
        sel = np.abs(p[:, 0]) <= self.cfg.fit_back_m
        if sel.sum() < 3 or float(np.ptp(p[sel, 0])) < 1.0:
            return None
        w = conf[sel] * np.exp2(-((t_ns - t_pts[sel]) * 1e-9) / self.cfg.half_life_s)
        x, y = p[sel, 0], p[sel, 1]
        # y ≈ a + b·x + (κ/2)·x² near P (the circle of curvature κ, slope b small)
        sw = np.sqrt(w)
        (a, b), *_ = np.linalg.lstsq(np.stack([np.ones_like(x), x], axis=1) * sw[:, None], (y - 0.5 * kappa * x * x) * sw, rcond=None)
        wx, wy = world_from_truck(pose, np.array([[0.0, float(a)]]))[0]
        return float(wx), float(wy), pose[2] + math.atan(float(b)), kappa

    def hides_verge(self, t_ns: int, pose) -> bool:
        """Whether something remembered (infrared or sonar cells, from the rear edge to
        ``fit_ahead_m`` ahead) stands across the road's verge, hiding it from the camera: cells at
        least ``skirt_verge_hidden_m`` inside the verge and others at least that far beyond it,
        within ``skirt_verge_span_m`` of each other (one object half on the verge). The verge is
        the remembered road path moved ``verge_offset_m`` towards the tracked side.

        Interpretation: the van at s = 205 m of `obstacles` stands half on the verge (0.9 m inside
        it, 1.0 m beyond); the pallets, boxes and standing person of that loop stand 0.85 m or more
        inside it, and a person walking across it (0.5 m wide) cannot reach 0.5 m both sides at
        once: with "near the verge" alone, the walker at s = 150 m made the skirt round them one
        driven on the arc, and the verge frame that ended it was a wrong edge (0.8 m off the road
        after the crossing)."""
        cells = self.obstacle_cells
        if not cells:
            return False
        cfg = self.cfg
        p = truck_from_world(pose, (np.asarray(list(cells), dtype=float) + 0.5) * _CELL_M)
        p = p[(p[:, 0] >= -self.spec.geometry.rear_overhang_m) & (p[:, 0] <= cfg.fit_ahead_m)]
        if len(p) < 2:
            return False
        order = np.argsort(p[:, 0])
        fit = self.road_fit(t_ns, pose, p[order, 0])
        if fit is None:
            return False
        y_road = np.empty(len(p))
        y_road[order] = fit[0]
        side_in = 1.0 if self.verge_side == "right" else -1.0  # the road's interior is to the left of a right verge
        inside_m = side_in * (p[:, 1] - y_road) + cfg.verge_offset_m  # how far inside the verge each point stands
        a, b = p[inside_m >= cfg.skirt_verge_hidden_m], p[inside_m <= -cfg.skirt_verge_hidden_m]
        if not len(a) or not len(b):
            return False
        d2 = (a[:, None, 0] - b[None, :, 0]) ** 2 + (a[:, None, 1] - b[None, :, 1]) ** 2
        return bool((d2 <= cfg.skirt_verge_span_m**2).any())

    def road_arc(self, pose, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The road carried on while skirting, at the truck-frame stations ``x`` (ascending): (y,
        dy/dx) of the circular arc through the road path's place and heading at P when the skirt
        began, of the curvature the truck drove on the road before it (``_bend_hold``).

        Interpretation: skirting, the verge is not used (it may be hidden by what is skirted, or out
        of the camera's view) and the road is dead-reckoned. A road bends on at its curvature; the
        tangent of the remembered road at its far end (the first reading) is right on a straight
        but errs by d²/2R in a bend: the van at s = 205 m of `obstacles` stands in an R 20 m bend
        and hides the verge for its length, 7 m of tangent are 1.2 m off, and the ramp back past it
        took the truck off its side of the road. The remembered verge points do not give the bend
        well enough either: their far end sat 0.1-0.3 m inside it (the last frames already saw
        part of the van, within the gate's tolerance), and one parabola fitted to them gave
        R 25-26 m for the lane's 18.6 m (0.5 m off 8 m past them, 1.3 m at 12 m). The truck got
        there following the road, so its own odometry heading along the distance driven measures
        the bend (R 19.2 m there), and the memory near P, where it is densest, places it: 0.03 /
        0.17 / 0.43 m off the lane 4 / 8 / 12 m ahead (docs/guidance.md). Past a heading of
        ±1.4 rad from the truck's axis (y must stay a function of x) the arc runs on straight."""
        x = np.asarray(x, dtype=float)
        ax, ay, ah, kappa = self._bend_hold
        a = truck_from_world(pose, np.array([[ax, ay]]))[0]
        h0 = math.atan2(math.sin(ah - pose[2]), math.cos(ah - pose[2]))
        back = max(0.0, float(a[0] - x[0])) / max(math.cos(h0), 0.2) + 1.0
        ahead = max(0.0, float(x[-1] - a[0])) * 1.6 + 1.0
        fwd, hf = arc_points(a, h0, kappa, ahead)
        rev, hr = arc_points(a, h0 + math.pi, -kappa, back)
        line = np.concatenate([rev[::-1], fwd[1:]])
        head = np.concatenate([hr[::-1] - math.pi, hf[1:]])
        head = np.arctan2(np.sin(head), np.cos(head))
        lim = 1.4
        if (np.abs(head) > lim).any():
            # beyond the limit heading, straight on: the part of the arc within it, then its tangent
            ok = np.abs(head) <= lim
            i0, i1 = int(np.argmax(ok)), len(ok) - int(np.argmax(ok[::-1])) - 1
            line, head = line[i0 : i1 + 1], head[i0 : i1 + 1]
        y = np.interp(x, line[:, 0], line[:, 1])
        lo, hi = x < line[0, 0], x > line[-1, 0]
        y[lo] = line[0, 1] + math.tan(head[0]) * (x[lo] - line[0, 0])
        y[hi] = line[-1, 1] + math.tan(head[-1]) * (x[hi] - line[-1, 0])
        dy = np.tan(np.interp(x, line[:, 0], head))
        return y, dy

    def _candidate(self, x: np.ndarray, yroad: np.ndarray, dyroad: np.ndarray, shift: float, ramp: float, driven_m: float) -> np.ndarray:
        """The road path moved sideways by the offset profile o(x) that ramps to ``shift``. The ramp
        under way (same shift and length) keeps its start, so re-planning every period does not
        restart it (a smoothstep restarted each time would never leave its flat start)."""
        if self._ramp_start_m is not None and shift == self._target and ramp == self._ramp:
            u = (driven_m - self._ramp_start_m + x) / ramp
            o = self._ramp_from + (shift - self._ramp_from) * smoothstep(u)
        else:
            o = self._offset_now + (shift - self._offset_now) * smoothstep(x / ramp)
        norm = np.sqrt(1.0 + dyroad**2)
        return np.stack([x - o * dyroad / norm, yroad + o / norm], axis=1)

    def _candidate_from_truck(self, x: np.ndarray, yroad: np.ndarray, dyroad: np.ndarray, shift: float, ramp: float) -> np.ndarray:
        """The road path shifted by ``shift``, reached from P along the truck's own heading: behind P
        the truck's axis, over x in [0, ramp] the cubic Hermite curve from P (heading 0 in the truck
        frame) to the shifted line's point and heading at station ``ramp``, then the shifted line."""
        norm = np.sqrt(1.0 + dyroad**2)
        line = np.stack([x - shift * dyroad / norm, yroad + shift / norm], axis=1)
        xe = min(ramp, float(x[-1]))
        j = int(np.clip(np.searchsorted(x, xe), 0, len(x) - 1))
        p1, t1 = line[j], np.array([1.0, dyroad[j]]) / norm[j]
        length = float(np.hypot(*p1))  # tangent magnitudes: the chord, a curve without loops
        u = np.clip(x / max(x[j], 1e-9), 0.0, 1.0)[:, None]
        h10, h01, h11 = u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        curve = h10 * length * np.array([1.0, 0.0]) + h01 * p1 + h11 * length * t1
        out = np.where((x <= x[j])[:, None], curve, line)
        out[x < 0] = np.stack([x[x < 0], np.zeros(int((x < 0).sum()))], axis=1)
        return out

    def _first_clear(self, batch: np.ndarray, shifts: list, obst: np.ndarray, need: float):
        """The first candidate of ``batch`` (C, J, 2) whose every sample keeps ``need`` of clearance:
        ((shift, ramp, path), its clearance per sample), or None when none does."""
        clr_all = self.body_clearance(batch, obst)
        ok = np.nonzero(clr_all.min(axis=1) >= need)[0]
        if not len(ok):
            return None
        i = int(ok[0])
        return (shifts[i][0], shifts[i][1], batch[i]), clr_all[i]

    def body_clearance(self, xy: np.ndarray, obst: np.ndarray) -> np.ndarray:
        """Per path sample: the distance [m] from the footprint rectangle (P at the sample, heading
        along the path) to the nearest obstacle point; inf without obstacles. ``xy`` is (J, 2) or a
        batch of candidates (C, J, 2)."""
        if len(obst) == 0:
            return np.full(xy.shape[:-1], np.inf)
        return self._body_distances(xy, obst).min(axis=-1)

    def _set_ramp(self, shift: float, ramp: float, driven_m: float) -> None:
        if self._ramp_start_m is None or shift != self._target or ramp != self._ramp:
            self._ramp_start_m, self._ramp_from = driven_m, self._offset_now
        self._target, self._ramp = shift, ramp

    def update(self, t_ns, inputs):
        self._ingest(t_ns, inputs)
        grid = inputs.get("sonar/grid")
        # Interpretation: the grid is a slow map (HAM evidence builds up over many sweeps, and only
        # near-certain cells count), so it is taken every grid_period_s by its own time: the rule of
        # the default log (sonar/grid@0.5), which keeps replay of this node exact on that log
        if grid is not None and (self._grid is None or grid.t_ns - self._grid.t_ns >= int(round(self.cfg.grid_period_s * 1e9))):
            self._grid = grid
        return {"guidance/path": self._plan_or_reverse(t_ns, self._grid)}

    # ------------------------------------------------------------------ reversing
    def _plan_or_reverse(self, t_ns: int, grid) -> s.PathMsg:
        """The forward plan, or the bounded reverse manoeuvre (:meth:`reverse_check`) when the
        truck stands for good before an obstacle."""
        if self._reverse is not None:
            msg = self._reverse_path(t_ns)
            if msg is not None:
                return msg
        out = self._plan(t_ns, self._grid)
        if not self.cfg.reverse or not self._poses:
            return out
        dist_m = self._poses[-1][4]
        if self._reverse_end_m is not None and dist_m - self._reverse_end_m >= self.cfg.reverse_reset_m:
            self._reversals_here, self._reverse_end_m = 0, None
        if abs(self._speed_now()) >= 0.05:
            self._stand_since = None
            return out
        if self._stand_since is None:
            self._stand_since = t_ns
        if (t_ns - self._stand_since) * 1e-9 < self.cfg.reverse_after_s:
            return out
        started = self.reverse_check(t_ns, out, grid)
        if started is None:
            return out
        return self._reverse_path(t_ns) or out

    def reverse_check(self, t_ns: int, out: s.PathMsg, grid) -> dict | None:
        """Start a reverse manoeuvre if the truck, standing for ``reverse_after_s`` although its path
        asks it to drive (the safety node's field holds it), is held before an obstacle with free
        ground behind; returns the manoeuvre (also kept in ``_reverse``) or
        None, with the reason it was not started in ``last_reverse_refusal``.

        Conditions, all: no wait for a mover (yield, crossing) and no mover known about (a tracked
        walker, a side-sonar mover, a lost walker, a mover zone: a person may walk behind); not a
        stop for want of a road or a verge, and a valid verge reported within ``reverse_verge_age_s`` (skirting or not); a real obstacle point (the stripe's or the reflectors'
        memory; not the grid: see :meth:`backed_off`; none under the footprint) lies within ``reverse_trigger_m`` of the footprint, ahead of the rear axle (what holds
        it); fewer than ``reverse_max`` reverses since the truck last drove ``reverse_reset_m``
        forwards; the truck's own track covers ``reverse_m`` within the last ``reverse_recent_s``
        and its last 0.3 m run within ``reverse_heading_max_rad`` of the truck's heading,
        and the footprint widened by ``reverse_margin_m`` each side, placed along that track,
        keeps clear of every remembered obstacle cell.

        Interpretation: the paper's truck never reverses; its sensors all face forwards, so what
        is behind is known only from where the truck has just been. The manoeuvre therefore backs
        along the truck's own recorded track (the ground its footprint has just swept), at most
        ``reverse_m`` at ``reverse_speed_mps``, and assumes that ground is still free: nothing that
        moves is about (the mover conditions above). Then the planner skirts from there, with the
        room the ramps need and the obstacle now remembered. A real truck would add a rear sensor
        or bumper; the safety node's field of a truck moving backwards sweeps the footprint
        backwards against everything it is given (the forward sensors' points do not hold it; the
        scoring probe tests that sweep against the true obstacles)."""
        cfg, g = self.cfg, self.spec.geometry
        self.last_reverse_refusal = ""

        def refuse(why: str):
            self.last_reverse_refusal = why
            return None

        if out.reason.startswith(("yielding", "no verge", "remembered road", "no odometry")) or "crossing" in out.reason or "stopped" in out.reason:
            return refuse(f"not for this stop ({out.reason})")
        if not self._path_says_go(out):
            # "no free path" (or a path that ends here): the planner's own wait, as before; backing
            # off then, in the 50-seed campaign, only added stops (26 vision-loss and 8 "no free
            # path" stops against 21 and 6, random:4 31.4 m with two reverses)
            return refuse(f"the path does not ask to drive ({out.reason})")
        if self._yield_since is not None or self._commit_until_m is not None:
            return refuse("waiting for a mover")
        if self._reversals_here >= cfg.reverse_max:
            return refuse(f"{self._reversals_here} reverses here already")
        verge_age_s = math.inf if self._verge_valid_ns is None else (t_ns - self._verge_valid_ns) * 1e-9
        if verge_age_s > cfg.reverse_verge_age_s:
            # a truck that stands because the camera lost the road has no road to rejoin past the
            # obstacle: the skirt from its heading then follows whatever edge the vision re-finds
            # (random:25 whole road: reversed 15 s after its last verge and left the road by 2.9 m)
            return refuse(f"no usable verge for {verge_age_s:.1f} s")
        hold_ns = int(cfg.mover_zone_hold_s * 1e9)
        if any(tr.get("mover") for tr in self._tracks) or self._sonar_movers or self._lost_walkers or any(t_ns - v <= hold_ns for v in self._mover_zone.values()):
            return refuse("a mover is about")
        _, px, py, pth, dist_m = self._poses[-1]
        pose = (px, py, pth)
        # the stripe's and the reflectors' memory only: see backed_off
        obst = self._obstacle_points_truck(pose, None)
        if len(obst):
            # a remembered cell under the truck's own footprint is a ghost (a solid there would be
            # a collision): it neither holds the truck nor blocks the way back
            under = (obst[:, 0] >= -g.rear_overhang_m) & (obst[:, 0] <= g.front_m) & (np.abs(obst[:, 1]) <= g.width_m / 2.0)
            obst = obst[~under]
        ahead = obst[obst[:, 0] > 0.0] if len(obst) else obst
        if not len(ahead):
            return refuse("nothing ahead")
        gap = float(self.body_clearance(np.array([[0.0, 0.0], [0.1, 0.0]]), ahead)[0])
        if gap > cfg.reverse_trigger_m:
            return refuse(f"nearest obstacle {gap:.2f} m from the footprint")
        back = self.track_back(t_ns, cfg.reverse_m)
        if back is None:
            return refuse(f"less than {cfg.reverse_m:.1f} m of track driven within {cfg.reverse_recent_s:.0f} s")
        # backing retraces the track only if the truck stands along it (P leads when backing; a
        # truck turned on the spot would swing its body off the ground it swept: 0.31 m in the
        # harness after a 0.77 rad turn, against 0.03 m aligned in `obstacles`)
        j = int(np.searchsorted(polyline_lengths(back), 0.3))
        j = min(max(j, 1), len(back) - 1)
        d = back[0] - back[j]
        off = abs(math.remainder(math.atan2(d[1], d[0]) - pth, 2 * math.pi))
        if off > cfg.reverse_heading_max_rad:
            return refuse(f"the truck stands {off:.2f} rad off its track")
        if len(obst):
            # the widened footprint at every pose of the way back keeps clear of every remembered cell
            wide = self._body_distances_wide(back, obst, cfg.reverse_margin_m)
            if (wide <= 0.0).any():
                return refuse("a remembered obstacle on the way back")
        self._reverse = {"t0": t_ns, "xy": back, "gap": gap}
        self._reversals_here += 1
        self.reversals += 1
        return self._reverse

    def _path_says_go(self, out: s.PathMsg) -> bool:
        """Whether ``out`` asks the truck to drive: valid, and its speed at the sample nearest P
        above 0.1 m/s (the truck stands all the same: something else holds it)."""
        if not out.valid or len(out.xs) < 2 or len(out.speeds_mps) != len(out.xs):
            return False
        _, px, py, _, _ = self._poses[-1]
        i = int(np.argmin(np.hypot(np.asarray(out.xs) - px, np.asarray(out.ys) - py)))
        return float(out.speeds_mps[i]) > 0.1

    def backed_off(self, dist_m: float) -> bool:
        """Whether the truck is within ``reverse_reset_m`` of forward driving after a reverse.

        Interpretation: then the way on is planned from the truck as it stands (curves along its
        own heading) and without the sonar grid. The grid's certainty is built by repetition
        (CV ← m·f + (1 − m)·CV every sweep); for a truck that stood before an obstacle for
        seconds, a spurious reading repeated at every sweep (the `obstacles` box at s = 360 m:
        cells 0.4-1.1 m left of a truck standing 0.4 m right of the box, one under its own
        footprint) became near-certain and, left of the truck, blocked every shift away from the
        box ("no free path" beside it). The stripe's outlines and the reflectors, which place what
        they see with a bearing, are kept."""
        return self._reverse_end_m is not None and dist_m - self._reverse_end_m < self.cfg.reverse_reset_m

    def track_back(self, t_ns: int, length_m: float) -> np.ndarray | None:
        """World (x, y) of the truck's own recorded track from where it stands back over
        ``length_m`` of arc length (driven within ``reverse_recent_s``), newest first; None when
        the recent track is shorter."""
        recent = [p for p in self._track if (t_ns - p[0]) * 1e-9 <= self.cfg.reverse_recent_s]
        if len(recent) < 2:
            return None
        xy = np.asarray([[p[1], p[2]] for p in reversed(recent)])
        _, px, py, _, _ = self._poses[-1]
        xy = np.concatenate([[[px, py]], xy[np.hypot(xy[:, 0] - px, xy[:, 1] - py) > 0.01]])
        s_cum = polyline_lengths(xy)
        if s_cum[-1] < length_m:
            return None
        n = int(np.searchsorted(s_cum, length_m)) + 1
        out = xy[:n].copy()
        seg = s_cum[n - 1] - s_cum[n - 2]
        u = (length_m - s_cum[n - 2]) / max(seg, 1e-9)
        out[-1] = xy[n - 2] + u * (xy[n - 1] - xy[n - 2])
        return out

    def _body_distances_wide(self, xy_world: np.ndarray, pts_truck: np.ndarray, margin_m: float) -> np.ndarray:
        """(J, K): distance from the footprint widened by ``margin_m`` each side, placed at each
        world sample of the way back ``xy_world`` (newest first) facing the way the truck faces on
        it (against the order of the samples), to each truck-frame point (through the current
        pose); ≤ 0 inside."""
        pose = self._poses[-1][1:4]
        xy = truck_from_world(pose, xy_world)[::-1]
        return self._body_distances(xy, pts_truck)[::-1] - margin_m

    def _reverse_path(self, t_ns: int) -> s.PathMsg | None:
        """The reverse under way: the truck's track from where it began, back over ``reverse_m``,
        with its speed profile (``reverse_speed_mps``, to 0 at the end at ``decel_mps2``); None (and
        the manoeuvre over) once there, or after its time is up."""
        cfg, rv = self.cfg, self._reverse
        _, px, py, pth, dist_m = self._poses[-1]
        track = rv["xy"]
        s_cum = polyline_lengths(track)
        done_m, _, _, _ = project_on_polyline(track, (px, py))
        left = float(s_cum[-1]) - done_m
        late = (t_ns - rv["t0"]) * 1e-9 > cfg.reverse_m / cfg.reverse_speed_mps + cfg.reverse_after_s + 5.0
        if left <= 0.03 or late:
            self._reverse = None
            self._reverse_end_m = dist_m
            self._after_reverse = True
            self._stand_since = None
            self._verge_seen = (t_ns, dist_m)  # the verge has its usual grace from here
            return None
        v = np.minimum(cfg.reverse_speed_mps, np.sqrt(2.0 * cfg.decel_mps2 * np.maximum(s_cum[-1] - s_cum, 0.0)))
        xy = track
        why = f"reversing ({done_m:.2f} of {cfg.reverse_m:.1f} m back along the track; obstacle {rv['gap']:.2f} m from the footprint)"
        self.last_status = why
        return s.PathMsg(t_ns=t_ns, xs=tuple(float(a) for a in xy[:, 0]), ys=tuple(float(a) for a in xy[:, 1]), speeds_mps=tuple(float(a) for a in v), reason=why)

    def _no_path(self, t_ns: int, why: str, valid: bool) -> s.PathMsg:
        self.last_status = why
        return s.PathMsg(t_ns=t_ns, valid=valid, xs=(), ys=(), speeds_mps=(), reason=why)

    def _speed_now(self) -> float:
        """Speed from the odometry distance over the last ~0.1 s of the pose history."""
        if len(self._poses) < 2:
            return 0.0
        t1, d1 = self._poses[-1][0], self._poses[-1][4]
        for p in reversed(self._poses):
            if t1 - p[0] >= 100_000_000:
                break
        return (d1 - p[4]) / max(1e-9, (t1 - p[0]) * 1e-9)

    def _skirting(self) -> bool:
        return abs(self._target) > 1e-3 or abs(self._offset_now) > 0.05

    def _plan(self, t_ns: int, grid) -> s.PathMsg:
        if not self._poses:
            return self._no_path(t_ns, "no odometry", False)
        _, px, py, pth, dist_m = self._poses[-1]
        pose = (px, py, pth)
        cfg = self.cfg
        x0 = -self.spec.geometry.rear_overhang_m
        x = np.arange(x0, cfg.horizon_m + 1e-9, cfg.spacing_m)
        fit = self.road_fit(t_ns, pose, x)
        if self._bend_hold is not None:
            # shifted round something that hides the verge: the road is the arc it was on when the
            # skirt began, dead-reckoned (road_arc), until a verge is used again; for at most
            # skirt_hidden_blind_m past the last usable verge (stale_speed_cap)
            yroad, dyroad = self.road_arc(pose, x)
            x_end = cfg.horizon_m
        elif fit is None and not (self._skirting() and (tail := self.road_tail(t_ns, pose)) is not None):
            return self._no_path(t_ns, "no verge in memory", False)
        elif fit is None:
            # skirting past the end of the remembered road (it lies wholly behind P now): carried
            # on as its tangent where it ends, as beyond its end in any skirt (road_tail)
            y0, dy0, x0_tail = tail
            yroad, dyroad = y0 + dy0 * (x - x0_tail), np.full(len(x), dy0)
            x_end = cfg.horizon_m
        else:
            yroad, dyroad, x_support = fit
            x_end = min(cfg.horizon_m, x_support + cfg.extrapolate_m)
            if self._skirting() and x_support < cfg.horizon_m:
                # Interpretation: shifted round an obstacle the verge may leave the camera's view; the
                # road is then carried on as the tangent of the remembered path at its end (dead
                # reckoning on odometry), for at most skirt_blind_m past the last usable verge
                # (stale_speed_cap); round something that hides the verge, the arc above
                x_end = cfg.horizon_m
                i = int(np.searchsorted(x, x_support))
                i = min(max(i - 1, 0), len(x) - 1)
                beyond = x > x[i]
                yroad = np.where(beyond, yroad[i] + dyroad[i] * (x - x[i]), yroad)
                dyroad = np.where(beyond, dyroad[i], dyroad)
        if x_end < cfg.min_path_m:
            return self._no_path(t_ns, "remembered road too short", False)
        keep = x <= x_end + 1e-9
        x, yroad, dyroad = x[keep], yroad[keep], dyroad[keep]
        if self._after_reverse:
            # backed off: the truck's own offset from the road path is where any ramp starts
            self._after_reverse = False
            n0 = math.sqrt(1.0 + float(np.interp(0.0, x, dyroad)) ** 2)
            self._offset_now = self._target = self._ramp_from = -float(np.interp(0.0, x, yroad)) / n0
            self._ramp_start_m = None

        # the planned offset where the truck is now, on the ramp under way
        if self._ramp_start_m is not None:
            u = (dist_m - self._ramp_start_m) / self._ramp
            self._offset_now = self._ramp_from + (self._target - self._ramp_from) * float(smoothstep(np.array(u)))
        backed_off = self.backed_off(dist_m)
        obst = self._obstacle_points_truck(pose, None if backed_off else grid)
        moving = self.predicted_points(t_ns)
        moving = truck_from_world(pose, moving) if len(moving) else np.zeros((0, 2))
        heard, escape = self.sonar_mover_points(t_ns, pose)
        zone = self.mover_zone_points(t_ns, pose)
        g = self.spec.geometry
        # a mover's zone alongside: it may walk (back) into the side, so the truck does not ramp back
        # towards it and drives on past it at its speed rather than at the skirt's crawl
        beside = (zone[:, 0] > -g.rear_overhang_m - 0.5) & (zone[:, 0] < g.front_m + 0.5) & (np.abs(zone[:, 1]) < g.width_m / 2 + cfg.clearance_m + 1.0)
        if not escape and beside.any():
            escape = 1.0 if float(zone[beside, 1].mean()) > 0 else -1.0
        ways = np.zeros((0, 2))
        if self._commit_until_m is not None and t_ns > self._commit_deadline_ns:
            # not across in the time the gap was judged on (something real stopped it short): the
            # crossing is off, the truck waits on its held course and judges the next gap
            self._commit_until_m = None
            self._released_at_m = dist_m
        if self._commit_until_m is not None and dist_m >= self._commit_until_m:
            # past their line: the wait and the course held for it are over
            self._commit_until_m = None
            self._released_at_m = None
            self._lost_walkers.clear()
        if cfg.mover_yield and cfg.gap_accept and self._commit_until_m is None and (self._yield_since is not None or self._released_at_m is not None):
            course = self._candidate(x, yroad, dyroad, self._target, self._ramp, dist_m)
            gap = self.gap_crossing(t_ns, pose, course, x, dyroad)
            if gap is not None:
                passed_m, cross_s = gap
                self._commit_deadline_ns = t_ns + int((cross_s + cfg.gap_delay_s + 1.0) * 1e9)
                # the sonar's cells on the line the person walks are their echoes (heard as they
                # walked out of the stripe's view): the gap check has answered for them
                self._drop_walker_echoes(self._walk_line_cells(pose, x, dyroad), set())
                obst = self._obstacle_points_truck(pose, None if backed_off else grid)
                self._commit_until_m = dist_m + passed_m
                self._yield_since = None
                self.crossings += 1
        crossing = self._commit_until_m is not None
        if crossing:
            # committed to a crossing accepted in a gap: the walker's predicted way and zone are the
            # gap check's (done), not the planner's; what the sensors show now stays an obstacle
            zone, heard = np.zeros((0, 2)), np.zeros((0, 2))
            moving = np.zeros((0, 2))
            escape = 0.0
        if cfg.mover_yield:
            # Interpretation: a mover is not skirted but waited for (see yield_cut): its way is left
            # out of the candidates and cuts the chosen path short instead; while yielding, where it
            # was seen walking ahead is the yield's to watch, not a zone to skirt round
            ways, moving = np.concatenate([moving, heard]), zone
            if self._yield_since is None and len(ways) and not crossing:
                heading = self._candidate(x, yroad, dyroad, self._target, self._ramp, dist_m)
                self._update_yield(t_ns, heading, ways)
            if self._yield_since is not None or self._released_at_m is not None:
                moving = self._drop_zone_ahead(zone, pose)
        else:
            moving = np.concatenate([moving, heard, zone])
        real = np.ones(len(obst), dtype=bool)
        if len(moving):
            obst = np.concatenate([obst, moving])
            real = np.concatenate([real, np.zeros(len(moving), dtype=bool)])
        if len(obst):
            # only what a candidate's body could come near matters
            # behind the rear edge nothing is in the way of a truck driving forwards (the memory
            # keeps those cells until they are further back, for the clearance of a stop)
            near = (obst[:, 0] > -self.spec.geometry.rear_overhang_m) & (obst[:, 0] < x[-1] + self.spec.geometry.front_m + 1.0)
            near &= np.abs(obst[:, 1] - np.interp(obst[:, 0], x, yroad)) < max(cfg.max_shift_left_m, cfg.max_shift_right_m) + self._half_width + cfg.clearance_m + 1.0
            obst, real = obst[near], real[near]
        # already closer than the wanted clearance (an obstacle that appeared late): ask no more than
        # the truck has now, so that it may still leave; never less than a tenth of the clearance
        # (measured to what is there, not to where a walking person is predicted to be)
        now = float(self.body_clearance(np.array([[0.0, 0.0], [0.1, 0.0]]), obst[real])[0]) if real.any() else math.inf
        # (only when clearly inside it: a truck that stopped short at the clearance must not creep on)
        need = cfg.clearance_m if now >= cfg.clearance_m - 0.05 else max(0.1 * cfg.clearance_m, now - 0.02)
        alongside = self.alongside_side(x, yroad, obst[real]) if real.any() and self._skirting() else 0.0
        side_in = 1.0 if self.verge_side == "right" else -1.0  # +: the road's interior is to the left
        shifts = np.arange(-cfg.max_shift_right_m, cfg.max_shift_left_m + 1e-9, cfg.shift_step_m)
        shifts = shifts[np.argsort(np.abs(shifts) - 1e-6 * side_in * shifts)]  # nearest first, interior first
        chosen = None
        ramps = (cfg.ramp_m, 0.6 * cfg.ramp_m)
        if self._speed_now() < cfg.tight_speed_mps:
            # slow or standing (stopped short of an obstacle seen late): tight turns are cheap, so
            # the short ramp is offered too; at cruise speed its curvature would not be driveable
            ramps = ramps + (cfg.tight_ramp_m,)
        first = [(0.0, cfg.ramp_m), (self._target, self._ramp)]
        if escape:
            # a mover heard too late to stop short of, or its zone alongside: move away from its side
            # (a gentle shift, the full ramp: at speed a larger one would slow the truck in its way)
            # and keep a shift already further away
            away = (-escape * cfg.escape_shift_m, cfg.ramp_m)
            first = [(self._target, self._ramp), (0.0, cfg.ramp_m)] if -escape * self._target >= cfg.escape_shift_m - 1e-6 else [away, (self._target, self._ramp)]
        elif now < cfg.clearance_m or alongside:
            # something alongside already closer than wanted: hold the shift under way rather than
            # ramp back towards it (random:4 ramped back past a person 0.27 m away and the truck,
            # turning hard at a crawl, came within 0.03 m of them)
            first.reverse()
        order = first + [(float(d), r) for r in ramps for d in shifts]
        if alongside:
            # nothing that turns the truck's front towards what is beside it
            order = [(d, r) for d, r in order if alongside * (d - self._offset_now) <= 0.05]
        if self._released_at_m is not None and dist_m - self._released_at_m >= cfg.yield_hold_m:
            self._released_at_m = None
        if self._yield_since is not None or self._released_at_m is not None or crossing:
            # waiting for a mover, and for yield_hold_m after it has gone: the course is held (a new
            # skirt chosen round what is seen of them now would be one more way across theirs: in
            # the crossing test the planner took and dropped a skirt frame after frame while the
            # person walked across; on `obstacles` started at s = 136 m a skirt begun from the
            # standing truck after the wait crawled across the person's line and they walked back
            # into its side). Blocked, the held course stops the truck short: it waits on
            order = [(self._target, self._ramp)]
        clr = None
        from_truck = False
        if backed_off and order:
            # backed off from an obstacle that held the truck: the way on is planned from the truck
            # as it stands (curves along its own heading, what the tracker will drive), so that the
            # skirt chosen is one the safety field lets it drive, not again one that turns its
            # front into the obstacle on the way to a line parallel to the road
            # (beside what it backed off from, no closer than it is: a curve along its own heading
            # asks no more than the clearance it has now, less 2 cm)
            batch = np.stack([self._candidate_from_truck(x, yroad, dyroad, d, r) for d, r in order])
            hit = self._first_clear(batch, order, obst, max(0.1 * cfg.clearance_m, min(cfg.clearance_m, now - 0.02)))
            if hit is not None:
                (chosen, clr), from_truck = hit, True
        for d, ramp in (order[:2] if chosen is None else ()):  # the usual answers first, one at a time
            xy = self._candidate(x, yroad, dyroad, d, ramp, dist_m)
            clr = self.body_clearance(xy, obst)
            if clr.min() >= need:
                chosen = (d, ramp, xy)
                break
        if chosen is None and len(order) > 2:  # then every shift at once (one vectorised clearance over all candidates)
            rest = order[2:]
            batch = np.stack([self._candidate(x, yroad, dyroad, d, r, dist_m) for d, r in rest])
            hit = self._first_clear(batch, rest, obst, need)
            if hit is not None:
                chosen, clr = hit
        if chosen is None and cfg.from_truck_candidates:
            # Interpretation: every candidate above starts from the planned offset, parallel to the
            # road; a truck yawed on a steep ramp (`obstacles`, the person at s = 100 m revealed 3 m
            # ahead in the R 15 m bend: 27° off the road's heading) would have to swing its front
            # back into what it is skirting to start along one of them. Then the shifts are also
            # tried as curves leaving from the truck as it stands, along its own heading
            batch = np.stack([self._candidate_from_truck(x, yroad, dyroad, d, r) for d, r in order])
            hit = self._first_clear(batch, order, obst, need)
            if hit is not None:
                (chosen, clr), from_truck = hit, True
        course = None  # the path before any cut: where the truck is heading, for the yield
        if chosen is None:
            xy = self._candidate(x, yroad, dyroad, self._offset_now, cfg.ramp_m, dist_m)
            course = xy
            clr = self.body_clearance(xy, obst)
            blocked = np.nonzero(clr < cfg.clearance_m)[0]  # stopping short: never closer than the full clearance
            xy, clr = xy[: blocked[0]], clr[: blocked[0]]
            if len(xy) < 2 or polyline_lengths(xy)[-1] - (-x0) < cfg.min_path_m:
                self._set_ramp(self._offset_now, cfg.ramp_m, dist_m)
                waiting = self._update_yield(t_ns, course, ways) < len(course)
                return self._no_path(t_ns, "yielding: waiting for a mover to pass" if waiting else "no free path", True)
            d, ramp = self._offset_now, cfg.ramp_m
            status = "blocked: stopping short"
        else:
            d, ramp, xy = chosen
            status = "road" if d == 0.0 and abs(self._offset_now) < 1e-3 else f"skirting (shift {d:+.1f} m)"
            if from_truck:
                status += ", from the truck's heading"
        if from_truck:
            # the ramp under way now starts where the truck stands (its offset from the road path)
            n0 = math.sqrt(1.0 + float(np.interp(0.0, x, dyroad)) ** 2)
            self._target, self._ramp, self._ramp_start_m = d, ramp, dist_m
            self._ramp_from = -float(np.interp(0.0, x, yroad)) / n0
        else:
            self._set_ramp(d, ramp, dist_m)
        full = course if course is not None else xy
        cut = self._update_yield(t_ns, full, ways) if not crossing else len(full)
        if cut < len(full):
            cut = min(cut, len(xy))
            xy, clr = xy[:cut], clr[:cut]
            if len(xy) < 2 or polyline_lengths(xy)[-1] - (-x0) < cfg.min_path_m:
                return self._no_path(t_ns, "yielding: waiting for a mover to pass", True)
            status = "yielding: stopping short of a mover's way"
        if crossing:
            status = f"{status}; crossing a mover's way in a gap"
        if escape:
            # escaping a mover: slowing down for it (predicted, its zone, or what the sensors show of
            # it beside the truck) keeps the truck in its way longer; only what is ahead of the front
            # edge slows it
            ahead = real & (obst[:, 0] > g.front_m)
            clr = self.body_clearance(xy, obst[ahead]) if ahead.any() else np.full(len(xy), np.inf)
        speeds = self._speeds(xy, clr)
        if self._skirting() and not escape and not crossing:
            # a skirt is planned on what the sensors have revealed so far; slow, the truck can still
            # stop short or take a tight ramp when more of the obstacle shows (the box at s = 60 m of
            # `obstacles`, revealed over 3 m at 1 m/s, left no way round from where it stopped)
            speeds = np.minimum(speeds, cfg.skirt_speed_mps)
        cap, stale = self.stale_speed_cap(t_ns, dist_m)
        if stale:
            speeds = np.minimum(speeds, cap)
            status = f"{status}; verge stale: {'stopped' if cap <= 0.0 else 'slowing'}"
        self.last_status = status
        world = world_from_truck(pose, xy)
        return s.PathMsg(t_ns=t_ns, xs=tuple(float(v) for v in world[:, 0]), ys=tuple(float(v) for v in world[:, 1]), speeds_mps=tuple(float(v) for v in speeds), reason=status)

    def _update_yield(self, t_ns: int, course: np.ndarray, ways: np.ndarray) -> int:
        """The yield's cut of ``course`` (:meth:`yield_cut`), starting or ending the wait."""
        cut = self.yield_cut(course, ways)
        if cut < len(course):
            if self._yield_since is None:
                self._yield_since = t_ns
                self.yields += 1
        elif self._yield_since is not None:
            self._yield_since = None
            self._released_at_m = self._poses[-1][4] if self._poses else 0.0
        return cut

    def walk_axis(self, w: dict, pose, x: np.ndarray, dyroad: np.ndarray) -> np.ndarray | None:
        """Truck-frame unit vector along which the lost walker ``w`` walked away: the road's normal
        at where they were lost, pointing to the side they left for; None when that side cannot be
        told.

        Interpretation: a person walks across a road, not along it (as for the side sonars' movers);
        the stripe sees too little of their walk for its direction (their zone, drawn along noisy
        velocities, was 50° off on `obstacles`), but enough for its side."""
        c = truck_from_world(pose, w["c"][None, :])[0]
        dy = float(np.interp(c[0], x, dyroad))
        n = np.array([-dy, 1.0]) / math.hypot(1.0, dy)
        hint = w["way"]
        if float(np.hypot(*hint)) < 0.5:
            return None
        th = pose[2]
        hint_t = np.array([math.cos(th) * hint[0] + math.sin(th) * hint[1], -math.sin(th) * hint[0] + math.cos(th) * hint[1]])
        side = float(np.dot(n, hint_t))
        if abs(side) < 0.2:
            return None
        return n if side > 0 else -n

    def gap_crossing(self, t_ns: int, pose, course: np.ndarray, x: np.ndarray, dyroad: np.ndarray) -> tuple[float, float] | None:
        """Space-time gap acceptance for a truck waiting for a walking person who has walked out of
        the stripe's view: (distance [m] from P along ``course`` to drive on, committed, and the
        time [s] that crossing is predicted to take) if it keeps ``clearance_m`` from where they may
        be; None to wait on. ``course``: truck-frame path samples from the rear edge; ``x``,
        ``dyroad``: the road path's stations and slope (its normal is the line they walk).

        Interpretation: the paper's truck only ever meets standing obstacles; the walking person of
        `obstacles` (to and fro across the lane at 0.6 m/s) leaves the lane free ~4-8 s in each
        12 s, and the stripe's narrow fan sees them only in front of the truck. Once they have been
        seen to leave the view and come back (an observed absence), they are predicted to stay out
        of view, beyond where they left it, for ``gap_return_fraction`` of the shortest absence
        seen, and from then on to walk back along the line they left on at the fastest speed seen
        of them, along the road's normal (a turn-round at any time after that). Until one absence has been seen the truck
        waits (a person's walk is not known from one crossing). The truck's own motion is the
        course driven from its speed now with ``gap_accel_mps2`` up to ``gap_speed_mps`` after
        ``gap_delay_s``; the crossing is accepted when at every sample the footprint keeps
        ``clearance_m`` from every point of the person's outline they could have reached along
        their line by then, until the truck's rear edge is that far past the line."""
        cfg = self.cfg
        if not self._lost_walkers or not self._walker_absences:
            return None
        coast_ns = int(cfg.track_coast_s * 1e9)
        if any(tr.get("walker") and t_ns - tr["t"] <= coast_ns for tr in self._tracks):
            return None  # in view: the yield watches them
        absent_s = min(self._walker_absences)
        g = self.spec.geometry
        xy = course
        s_cum = polyline_lengths(xy)
        i0 = int(np.argmin(np.abs(xy[:, 0])))  # P's sample
        s_p = np.maximum(s_cum - s_cum[i0], 0.0)
        v0 = max(0.0, self._speed_now())
        a, vc = cfg.gap_accel_mps2, max(cfg.gap_speed_mps, v0)
        s_acc = max(0.0, (vc * vc - v0 * v0) / (2.0 * a))
        t_drive = np.where(s_p <= s_acc, (np.sqrt(v0 * v0 + 2.0 * a * s_p) - v0) / a, (vc - v0) / a + (s_p - s_acc) / vc)
        t_at = cfg.gap_delay_s + t_drive  # seconds from now at each sample
        d = np.arange(0.0, cfg.gap_line_m + 1e-9, 0.1)
        pts_all, d_all, back_all, speed_all = [], [], [], []
        for w in self._lost_walkers:
            u = self.walk_axis(w, pose, x, dyroad)
            if u is None:
                return None  # left without a side: no line to predict along
            back_s = (w["t"] - t_ns) * 1e-9 + cfg.gap_return_fraction * absent_s  # from now
            pts_t = truck_from_world(pose, w["pts"])
            pts_all.append((pts_t[None, :, :] - d[:, None, None] * u[None, None, :]).reshape(-1, 2))
            d_all.append(np.repeat(d, len(w["pts"])))
            back_all.append(np.full(len(d) * len(pts_t), back_s))
            speed_all.append(np.full(len(d) * len(pts_t), max(w["vmax"], cfg.track_min_speed_mps)))
        pts, dk, back, speed = np.concatenate(pts_all), np.concatenate(d_all), np.concatenate(back_all), np.concatenate(speed_all)
        dist = self._body_distances(xy, pts)  # (J, K)
        reach = speed[None, :] * np.maximum(0.0, t_at[:, None] - back[None, :])  # (J, K)
        live = dk[None, :] < reach
        clr = np.where(live, dist, np.inf).min(axis=1)
        # the crossing ends where the rear edge is clearance_m past every point of the line
        lx = self._body_local_x(xy, pts)
        passed = np.nonzero((lx < -g.rear_overhang_m - cfg.clearance_m).all(axis=1) & (s_p > 0))[0]
        if not len(passed):
            return None
        j = int(passed[0])
        if clr[: j + 1].min() < cfg.clearance_m:
            return None
        return float(s_p[j]), float(t_at[j])

    def _walk_line_cells(self, pose, x: np.ndarray, dyroad: np.ndarray) -> set:
        """World cells of the lines the lost walkers walk on (``gap_line_m`` back from where they
        left the stripe's view, and as far on)."""
        d = np.arange(-self.cfg.gap_line_m, self.cfg.gap_line_m + 1e-9, 0.1)
        cells: set = set()
        for w in self._lost_walkers:
            u = self.walk_axis(w, pose, x, dyroad)
            if u is not None:
                c = truck_from_world(pose, w["c"][None, :])[0]
                cells |= self._cells_of(world_from_truck(pose, c[None, :] - d[:, None] * u[None, :]))
        return cells

    def _body_distances(self, xy: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """(J, K), or (C, J, K) for a batch of paths: distance [m] from the footprint at each path
        sample (P at the sample, heading along the path) to each point."""
        g = self.spec.geometry
        dd = np.gradient(xy, axis=-2)
        h = np.arctan2(dd[..., 1], dd[..., 0])
        c, s_ = np.cos(h)[..., None], np.sin(h)[..., None]
        dx, dy = pts[:, 0] - xy[..., 0, None], pts[:, 1] - xy[..., 1, None]
        lx, ly = c * dx + s_ * dy, -s_ * dx + c * dy
        ex = np.maximum(np.maximum(-g.rear_overhang_m - lx, lx - g.front_m), 0.0)
        ey = np.maximum(np.abs(ly) - g.width_m / 2.0, 0.0)
        return np.sqrt(ex * ex + ey * ey)

    @staticmethod
    def _body_local_x(xy: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """(J, K): each point's x in the footprint frame at each path sample (along its heading)."""
        dd = np.gradient(xy, axis=0)
        h = np.arctan2(dd[:, 1], dd[:, 0])
        return np.cos(h)[:, None] * (pts[None, :, 0] - xy[:, 0, None]) + np.sin(h)[:, None] * (pts[None, :, 1] - xy[:, 1, None])

    def yield_cut(self, xy: np.ndarray, ways: np.ndarray) -> int:
        """How many samples of the path ``xy`` the truck may drive before its footprint comes within
        ``yield_clearance_m`` of a mover's way (``ways``: truck-frame points of the movers' predicted
        motion); ``len(xy)`` when the path stays clear of it.

        Interpretation: the paper's truck skirts obstacles; a person walking across its lane is
        not one to skirt. Skirted like a standing one, the walking person of `obstacles` (s = 150 m,
        to and fro across the lane at 0.6 m/s, seen ~3 m ahead) met the truck's side at 0.11-0.20 m
        whatever the shift: the shift that clears their whole walk (2.1 m) cannot be reached in
        the 3 m they are seen ahead. The truck stops short of where they will walk over the next
        ``track_predict_s`` (the outline carried along its velocity, inflated by the footprint's
        clearance) and waits until that band has left the lane ahead (walked on past it, or faded
        ``track_coast_s`` after the stripe last saw them); a stopping distance no longer available
        is the safety node's to answer. On `obstacles` (tree a0e7aed) the truck so waited before
        the walking person, 0.75 m or more from them, but did not get past: see docs/guidance.md."""
        if not len(ways) or len(xy) == 0:
            return len(xy)
        clr = self.body_clearance(xy, ways)
        blocked = np.nonzero(clr < self.cfg.yield_clearance_m)[0]
        return int(blocked[0]) if len(blocked) else len(xy)

    def _drop_zone_ahead(self, zone: np.ndarray, pose) -> np.ndarray:
        """While yielding to a mover (and while the course is held after it), forget the zone cells
        ahead of the front edge (where it was seen walking across the lane ahead, which the yield
        watches) and return the rest.

        Interpretation: the zone remembers a mover's walk so that a truck driving past it does not
        ramp back into it; ahead of a truck that stopped for that mover, the same cells would keep
        it waiting for good (the person walks to and fro, marking them again at each crossing),
        whereas the tracked outline tells when they have left the lane."""
        if not len(zone):
            return zone
        ahead = zone[:, 0] > self.spec.geometry.front_m
        if ahead.any():
            keys = np.floor(world_from_truck(pose, zone[ahead]) / _CELL_M).astype(np.int64)
            for key in map(tuple, keys.tolist()):
                self._mover_zone.pop(key, None)
        return zone[~ahead]

    def alongside_side(self, x: np.ndarray, yroad: np.ndarray, obst: np.ndarray) -> float:
        """The side (+1 left, −1 right, 0 none) of an obstacle beside a shifted truck or
        diagonally ahead of its front, on the side where the road path lies, within
        ``clearance_m + slow_band_m`` of the footprint's side and of its front edge: ramping back
        towards it would move the truck's side into it.

        Interpretation: "return to the road path once the obstacle is passed" — passed meaning
        behind the rear edge. The candidate check places the footprint exactly on the planned
        path, but a steep ramp back at a crawl is not driven exactly (`random:1`: a ramp back from
        +1.6 m started beside a person 0.43 m from the front right corner, "free" at 0.43 m on
        paper, and the truck came within 0.18 m of them, an unanswered hazard; held only while
        they were ahead of P, it ramped back with them beside P and came within 0.30 m)."""
        if not len(obst):
            return 0.0
        cfg, g = self.cfg, self.spec.geometry
        y0 = float(np.interp(0.0, x, yroad))
        sigma = 1.0 if y0 > 0 else -1.0
        band = g.width_m / 2.0 + cfg.clearance_m + cfg.slow_band_m
        reach = g.front_m + cfg.clearance_m + cfg.slow_band_m
        hit = (obst[:, 0] >= -g.rear_overhang_m) & (obst[:, 0] <= reach) & (sigma * obst[:, 1] > 0) & (np.abs(obst[:, 1]) <= band)
        return sigma if hit.any() else 0.0

    def stale_speed_cap(self, t_ns: int, dist_m: float) -> tuple[float, bool]:
        """Speed cap while no usable verge arrives (vision node dead, its output dropped or invalid).

        Interpretation: the remembered path alone lets the truck drive on for several metres at
        cruise speed (the deploy test: ~1 m/s for 4 s with the vision node killed); the paper keeps
        the verge as the fundamental reference, so driving on memory is allowed only briefly. Once the
        last usable verge is older than ``verge_stale_periods`` of the verge's period (3 × 0.1 s: the
        three periods of a stale input of issue 9), the speed falls linearly to 0 at
        ``verge_stop_s`` and is also held to √(2·a·(``verge_blind_m`` − driven since)), so that the
        truck stands at the latest ``verge_blind_m`` past the last verge whatever its speed. A new
        usable verge lifts the cap. While skirting an obstacle (the path shifted off the road path,
        where the verge may be out of the camera's view) only the distance counts, up to
        ``skirt_blind_m``: the truck drives the skirt on odometry, then stops if the verge has not
        come back. Returns (cap, stale)."""
        cfg = self.cfg
        if self._verge_seen is None:
            return math.inf, False
        age_s = (t_ns - self._verge_seen[0]) * 1e-9
        if age_s <= self.verge_stale_s:
            return math.inf, False
        driven_m = dist_m - self._verge_seen[1]
        if self._skirting():
            # round something that hides the verge (driven on the road's arc) the skirt is longer: the
            # verge stays hidden for the obstacle's length and the ramp back (skirt_hidden_blind_m)
            blind_m = cfg.skirt_hidden_blind_m if self._bend_hold is not None else cfg.skirt_blind_m
            return math.sqrt(2.0 * cfg.decel_mps2 * max(0.0, blind_m - driven_m)), True
        by_time = self.cruise_mps * max(0.0, (cfg.verge_stop_s - age_s) / (cfg.verge_stop_s - self.verge_stale_s))
        by_dist = math.sqrt(2.0 * cfg.decel_mps2 * max(0.0, cfg.verge_blind_m - driven_m))
        return min(by_time, by_dist), True

    def _speeds(self, xy: np.ndarray, clearance: np.ndarray) -> np.ndarray:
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
        if cfg.slow_band_m > 0 and np.isfinite(clearance).any():
            gap = clearance - cfg.clearance_m
            f = cfg.slow_factor_min + (1.0 - cfg.slow_factor_min) * np.clip(gap / cfg.slow_band_m, 0.0, 1.0)
            v = v * f
        return v
