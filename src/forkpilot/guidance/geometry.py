"""Plane geometry shared by the guidance cores: frames, arcs and polylines (all numpy, no I/O).

Frames: world (x east, y north), truck (origin P, x forward, y left). A pose (x, y, θ) is the
truck frame's placement in the world.
"""

from __future__ import annotations

import math

import numpy as np


def world_from_truck(pose: tuple[float, float, float], pts_truck: np.ndarray) -> np.ndarray:
    """(N, 2) truck-frame points -> world frame, for the truck at ``pose`` = (x, y, θ)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    p = np.asarray(pts_truck, dtype=float).reshape(-1, 2)
    return np.stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]], axis=1)


def truck_from_world(pose: tuple[float, float, float], pts_world: np.ndarray) -> np.ndarray:
    """(N, 2) world-frame points -> truck frame at ``pose``."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    p = np.asarray(pts_world, dtype=float).reshape(-1, 2)
    dx, dy = p[:, 0] - x, p[:, 1] - y
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle wrapped into [-π, π)."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def arc_coordinates(pts_truck: np.ndarray, curvature_1pm: float) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates of truck-frame points relative to the arc that P drives at constant curvature κ
    (left positive) from the origin along +x.

    Returns (s, d): arc length [m] from P to the foot of each point on the arc, and the signed
    lateral offset [m] from the arc (left positive). With R = 1/κ the centre of turn is (0, R);
    a point at distance ρ from it has d = sign(κ)(|R| − ρ) and s = |R|·atan2(x, |R| − y·sign κ).
    Points behind the start (s < 0) come out negative, so a caller can drop them. For |κ| < 1e-6
    the arc is the x axis."""
    p = np.asarray(pts_truck, dtype=float).reshape(-1, 2)
    if abs(curvature_1pm) < 1e-6:
        return p[:, 0].copy(), p[:, 1].copy()
    sign = 1.0 if curvature_1pm > 0 else -1.0
    r = 1.0 / abs(curvature_1pm)
    y = p[:, 1] * sign  # mirror a right turn onto a left one
    rho = np.hypot(p[:, 0], y - r)
    ang = np.arctan2(p[:, 0], r - y)
    return r * ang, sign * (r - rho)


def resample_polyline(xy: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points every ``spacing_m`` along a polyline (first and last point kept)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) < 2:
        return xy.copy()
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return xy[:1].copy()
    n = max(2, int(math.floor(s[-1] / spacing_m)) + 1)
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])], axis=1)


def polyline_lengths(xy: np.ndarray) -> np.ndarray:
    """Cumulative arc length at each vertex [m]."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])


def project_on_polyline(xy: np.ndarray, point: tuple[float, float]) -> tuple[float, float, float, int]:
    """Closest point of a polyline to ``point``: (s along the line [m], signed lateral offset of the
    point [m], left of the direction of travel positive; heading of that segment [rad]; segment index)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    a, b = xy[:-1], xy[1:]
    ab = b - a
    l2 = np.maximum((ab**2).sum(axis=1), 1e-18)
    p = np.asarray(point, dtype=float)
    t = np.clip(((p - a) * ab).sum(axis=1) / l2, 0.0, 1.0)
    foot = a + ab * t[:, None]
    dist2 = ((p - foot) ** 2).sum(axis=1)
    i = int(np.argmin(dist2))
    s0 = polyline_lengths(xy)
    s = s0[i] + t[i] * math.sqrt(l2[i])
    heading = math.atan2(ab[i, 1], ab[i, 0])
    cross = ab[i, 0] * (p[1] - a[i, 1]) - ab[i, 1] * (p[0] - a[i, 0])
    d = math.copysign(math.sqrt(dist2[i]), cross) if dist2[i] > 0 else 0.0
    return float(s), float(d), heading, i


def point_polyline_distance(points: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] from each of (N, 2) points to a polyline (M, 2), vectorised."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return np.zeros(0)
    if len(xy) == 1:
        return np.hypot(pts[:, 0] - xy[0, 0], pts[:, 1] - xy[0, 1])
    a, ab = xy[:-1], np.diff(xy, axis=0)
    l2 = np.maximum((ab**2).sum(axis=1), 1e-18)
    ap = pts[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab[None]).sum(axis=2) / l2[None], 0.0, 1.0)
    d = ap - ab[None] * t[..., None]
    return np.sqrt((d**2).sum(axis=2).min(axis=1))


def densify_polygon(xs: tuple[float, ...], ys: tuple[float, ...], step_m: float) -> np.ndarray:
    """The outline of a polygon as points no further than ``step_m`` apart (closed)."""
    v = np.stack([np.asarray(xs, float), np.asarray(ys, float)], axis=1)
    if len(v) == 0:
        return np.zeros((0, 2))
    if len(v) == 1:
        return v
    out = []
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        n = max(1, int(math.ceil(math.hypot(*(b - a)) / step_m)))
        t = np.arange(n)[:, None] / n
        out.append(a + (b - a) * t)
    return np.concatenate(out)


def swept_gap_m(pts_truck: np.ndarray, curvature_1pm: float, rear_m: float, front_m: float, half_width_m: float, reach_m: float, step_m: float = 0.05) -> float:
    """How far P may drive along the arc of constant curvature κ before the rectangle
    [rear_m, front_m] × [−half_width_m, half_width_m] (truck frame, moving with the truck) first
    touches one of the points; 0 when a point is inside it already, ``inf`` when none is touched
    within ``reach_m``.

    The rectangle is placed along the arc at steps of at most ``step_m`` of the fastest-moving
    corner, so no point can slip between two placements. On a straight it is x − front for a point
    within the half-width, the same as measuring along :func:`arc_coordinates`; on a tight arc it is
    the footprint that sweeps, not a band round P's arc (a band of half-width w round an arc of
    radius < w would hold the centre of the turn, where nothing moves)."""
    p = np.asarray(pts_truck, dtype=float).reshape(-1, 2)
    if len(p) == 0 or reach_m < 0.0:
        return math.inf
    k = float(curvature_1pm)
    corner = math.hypot(max(abs(rear_m), abs(front_m)), half_width_m)
    ds = step_m / max(1.0, abs(k) * corner)
    n = int(math.ceil(reach_m / ds)) + 1
    s = np.minimum(np.arange(n) * ds, reach_m)
    th = k * s
    if abs(k) < 1e-9:
        x, y = s, np.zeros_like(s)
    else:
        x, y = np.sin(th) / k, (1.0 - np.cos(th)) / k
    c, sn = np.cos(th)[:, None], np.sin(th)[:, None]
    dx = p[None, :, 0] - x[:, None]
    dy = p[None, :, 1] - y[:, None]
    lx = c * dx + sn * dy
    ly = -sn * dx + c * dy
    hit = ((lx >= rear_m) & (lx <= front_m) & (np.abs(ly) <= half_width_m)).any(axis=1)
    i = np.argmax(hit)
    if not hit[i]:
        return math.inf
    return float(s[i])
