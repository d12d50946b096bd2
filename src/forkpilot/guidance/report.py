"""The report of a run: PNG plots (matplotlib, Agg) from the scorer and the scenario's geometry.

- ``run_path.png``: the road, the lane (reference path), the truck's true path, the obstacles and
  any collision, with a few of the planned paths;
- ``run_cross_track.png``: cross-track error and speed along the route;
- ``run_verge_error.png``: the vision node's verge error per frame, at each look-ahead distance:
  its lateral offset minus the true verge's, at the truck's true pose at the frame's time;
- ``run_sonar_map.png``: the last sonar HAM grid beside the true occupancy of the same area.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from forkpilot.guidance.geometry import truck_from_world


def true_verge_lateral(verge_xy: np.ndarray, pose, lookahead: tuple[float, ...]) -> list[float]:
    """Lateral offset [m] of a verge polyline where it crosses x = lookahead in the truck frame
    (the crossing nearest the truck's axis); NaN where it does not cross."""
    d = np.hypot(verge_xy[:, 0] - pose[0], verge_xy[:, 1] - pose[1])
    near = verge_xy[d < max(lookahead, default=0.0) + 6.0]
    out = []
    if len(near) < 2:
        return [math.nan] * len(lookahead)
    p = truck_from_world(pose, near)
    for xq in lookahead:
        i = np.nonzero(((p[:-1, 0] - xq) * (p[1:, 0] - xq) <= 0) & (np.hypot(*(p[1:] - p[:-1]).T) < 1.0))[0]
        if len(i) == 0:
            out.append(math.nan)
            continue
        a, b = p[i], p[i + 1]
        u = np.where(b[:, 0] != a[:, 0], (xq - a[:, 0]) / (b[:, 0] - a[:, 0] + 1e-300), 0.0)
        y = a[:, 1] + u * (b[:, 1] - a[:, 1])
        out.append(float(y[np.argmin(np.abs(y))]))
    return out


def verge_errors(summary: dict) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    """(frame index, error per look-ahead (frames, K) with NaN when lost) of the run's verges."""
    sc = summary["_scorer"]
    scenario = summary["_scenario"]
    from forkpilot.sim.road import Road

    rs = scenario.road
    road = Road.from_segments(rs.start_x_m, rs.start_y_m, math.radians(rs.start_heading_deg), [(g.length_m, g.curvature_1pm) for g in rs.segments], closed=rs.closed)
    side = -1.0 if summary["_mission"].side == "right" else 1.0
    verge = road.polyline(0.25, side * rs.width_m / 2.0)
    t = np.asarray(sc.t)
    if not sc.verges or len(t) == 0:
        return np.zeros(0), np.zeros((0, 0)), ()
    look = next((v[2] for v in sc.verges if v[2]), ())
    errs = np.full((len(sc.verges), len(look)), np.nan)
    x, y, th = np.asarray(sc.x), np.asarray(sc.y), np.unwrap(np.asarray(sc.th))
    for k, (t_ns, valid, la, lat) in enumerate(sc.verges):
        if not valid or not la:
            continue
        ts = t_ns * 1e-9
        pose = (float(np.interp(ts, t, x)), float(np.interp(ts, t, y)), float(np.interp(ts, t, th)))
        truth = true_verge_lateral(verge, pose, la)
        for j, (m, tr) in enumerate(zip(lat, truth)):
            if j < errs.shape[1] and math.isfinite(m) and math.isfinite(tr):
                errs[k, j] = m - tr
    return np.arange(len(sc.verges)), errs, look


def write_report(folder: str | Path, summary: dict, spec) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from forkpilot.sim.world import World

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    sc = summary["_scorer"]
    scenario = summary["_scenario"]
    world = World(scenario)
    rs = scenario.road
    files = []
    title = f"{summary['scenario']} seed {summary['seed']}"

    # ---------------------------------------------------------------- path over the map
    fig, ax = plt.subplots(figsize=(9, 7))
    for lat, style in ((rs.width_m / 2, "k-"), (-rs.width_m / 2, "k-")):
        e = world.road.polyline(0.5, lat)
        ax.plot(e[:, 0], e[:, 1], style, lw=0.8)
    lane = world.lane.polyline(0.5)
    ax.plot(lane[:, 0], lane[:, 1], "--", color="0.6", lw=0.8, label="reference (lane centre)")
    for poly in world.obstacle_polygons(0.0):
        ax.fill(poly[:, 0], poly[:, 1], color="tab:red", alpha=0.5, lw=0)
    for _, xs, ys in sc.paths[:: max(1, len(sc.paths) // 40)]:
        ax.plot(xs, ys, color="tab:green", lw=0.6, alpha=0.6)
    ax.plot(sc.x, sc.y, color="tab:blue", lw=1.2, label="truck (truth)")
    if sc.collision_points:
        cp = np.asarray(sc.collision_points)
        ax.plot(cp[:, 0], cp[:, 1], "rx", ms=10, mew=2, label="collision")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{title}: path (green: planned paths, red: obstacles)")
    ax.legend(loc="best", fontsize=8)
    files.append(str(out / "run_path.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    # ---------------------------------------------------------------- cross-track and speed
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    r = np.asarray(sc.route_s)
    a1.plot(r, sc.cross, lw=0.8)
    a1.axhline(0.0, color="0.5", lw=0.5)
    a1.set_ylabel("cross-track [m] (left +)")
    a1.set_title(f"{title}: mean |e| {summary['mean_abs_cross_track_m']} m, max {summary['max_abs_cross_track_m']} m")
    a2.plot(r, sc.speed, lw=0.8, color="tab:orange")
    for ts, cause in sc.stops:
        k = int(np.searchsorted(sc.t, ts))
        a2.axvline(r[min(k, len(r) - 1)], color="tab:red", lw=0.6, alpha=0.6)
    a2.set_ylabel("speed [m/s]")
    a2.set_xlabel("distance along the route [m] (red: stops)")
    files.append(str(out / "run_cross_track.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    # ---------------------------------------------------------------- verge error per frame
    idx, errs, look = verge_errors(summary)
    fig, ax = plt.subplots(figsize=(10, 4))
    for j, la in enumerate(look):
        e = errs[:, j]
        ok = np.isfinite(e)
        mae = float(np.mean(np.abs(e[ok]))) if ok.any() else float("nan")
        ax.plot(idx, e, lw=0.6, label=f"{la:.0f} m ahead: mean |e| {mae:.3f} m")
    lost = [k for k, v in enumerate(sc.verges) if not v[1]]
    if lost:
        ax.plot(lost, np.zeros(len(lost)), "r|", ms=8, label=f"lost ({len(lost)} frames)")
    ax.set_xlabel("camera frame")
    ax.set_ylabel("verge lateral error [m]")
    ax.set_title(f"{title}: vision verge error per frame (estimate − truth, truck frame)")
    ax.legend(fontsize=8, loc="best")
    files.append(str(out / "run_verge_error.png"))
    fig.savefig(files[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    # ---------------------------------------------------------------- sonar map vs truth
    if sc.last_grid is not None:
        g = sc.last_grid
        cells = g.cells.to_numpy()
        x0, y0, res = g.origin_x_m, g.origin_y_m, g.resolution_m
        h, w = cells.shape
        bounds = (x0, y0, x0 + w * res, y0 + h * res)
        occ, ox, oy, ores = world.occupancy(summary["duration_s"], resolution_m=res, bounds=bounds)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5.5), sharex=True, sharey=True)
        ext = (bounds[0], bounds[2], bounds[1], bounds[3])
        im = a1.imshow(cells, origin="lower", extent=ext, cmap="RdBu_r", vmin=-1, vmax=1)
        a1.plot(sc.x, sc.y, color="k", lw=0.6)
        a1.set_title("sonar HAM grid (CV: red full, blue vacant)")
        fig.colorbar(im, ax=a1, fraction=0.046)
        a2.imshow(occ, origin="lower", extent=(ox, ox + occ.shape[1] * ores, oy, oy + occ.shape[0] * ores), cmap="Greys", vmin=0, vmax=1)
        a2.plot(sc.x, sc.y, color="tab:blue", lw=0.6)
        a2.set_title("true occupancy")
        for a in (a1, a2):
            a.set_aspect("equal")
            a.set_xlabel("x [m]")
        a1.set_ylabel("y [m]")
        files.append(str(out / "run_sonar_map.png"))
        fig.savefig(files[-1], dpi=110, bbox_inches="tight")
        plt.close(fig)
    return files
