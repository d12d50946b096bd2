"""The road as a chain of exact primitives (straights and circular arcs) and its frame.

A road is a centre-line built from segments, each a straight of length ``l`` or an arc of radius
``R`` turning by ``Δψ`` (left positive). Everything the simulator and the scorer need is closed form
on that chain: the pose at arc length ``s``, and the projection of any world point to
``(s, lateral)`` (lateral offset from the centre-line, left positive).

Interpretation: the reference path for scoring is the lane centre in right-hand traffic, i.e. the
centre-line offset by ``lane_offset_m`` (negative = to the right, −width/4 by default). An offset
curve of a line or an arc is again a line or an arc, so the lane is a :class:`Road` too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Primitive:
    """One segment: start pose (x0, y0, heading0), length [m], curvature [1/m] (0 = straight),
    arc length at its start ``s0``."""

    x0: float
    y0: float
    h0: float
    length_m: float
    curvature_1pm: float
    s0: float

    def pose_at(self, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ds = np.asarray(ds, dtype=float)
        k = self.curvature_1pm
        h = self.h0 + k * ds
        if abs(k) < 1e-12:
            return self.x0 + ds * math.cos(self.h0), self.y0 + ds * math.sin(self.h0), h
        return (
            self.x0 + (np.sin(h) - math.sin(self.h0)) / k,
            self.y0 - (np.cos(h) - math.cos(self.h0)) / k,
            h,
        )

    def project(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ds, lateral) of points on this primitive's own parametrisation; ds may fall outside
        [0, length] (the caller decides which primitive owns the point)."""
        k = self.curvature_1pm
        c, s = math.cos(self.h0), math.sin(self.h0)
        dx, dy = x - self.x0, y - self.y0
        if abs(k) < 1e-12:
            return dx * c + dy * s, -dx * s + dy * c
        r = 1.0 / abs(k)
        sg = 1.0 if k > 0 else -1.0
        # centre of the circle: left of the start for a left turn
        cxc, cyc = self.x0 - sg * r * s, self.y0 + sg * r * c
        vx, vy = x - cxc, y - cyc
        dist = np.hypot(vx, vy)
        ang = np.arctan2(vy, vx)
        ang0 = math.atan2(self.y0 - cyc, self.x0 - cxc)
        sweep = np.mod(sg * (ang - ang0), 2 * math.pi)
        # points just before the start wrap to ~2π: map the part of the circle not covered by the
        # arc half to "before the start" and half to "after the end"
        gap = 2 * math.pi - self.length_m / r
        sweep = np.where(sweep > self.length_m / r + gap / 2, sweep - 2 * math.pi, sweep)
        return sweep * r, sg * (r - dist)


class Road:
    """A centre-line chain of primitives; ``closed`` roads are loops (s wraps at ``length_m``)."""

    def __init__(self, primitives: list[Primitive], closed: bool):
        if not primitives:
            raise ValueError("a road needs at least one segment")
        self.primitives = primitives
        self.closed = closed
        self.length_m = primitives[-1].s0 + primitives[-1].length_m
        self._s0 = np.array([p.s0 for p in primitives])

    @classmethod
    def from_segments(cls, x0: float, y0: float, h0: float, segments: list[tuple[float, float]], closed: bool) -> "Road":
        """``segments``: (length_m, curvature_1pm) pairs."""
        prims = []
        x, y, h, s = x0, y0, h0, 0.0
        for length, k in segments:
            p = Primitive(x, y, h, float(length), float(k), s)
            xe, ye, he = p.pose_at(np.array(length))
            prims.append(p)
            x, y, h, s = float(xe), float(ye), float(he), s + length
        return cls(prims, closed)

    def end_pose(self) -> tuple[float, float, float]:
        p = self.primitives[-1]
        x, y, h = p.pose_at(np.array(p.length_m))
        return float(x), float(y), float(h)

    def offset(self, lateral_m: float) -> "Road":
        """The parallel curve at ``lateral_m`` (left positive): arcs change radius, not centre."""
        prims = []
        s = 0.0
        for p in self.primitives:
            nx, ny = -math.sin(p.h0), math.cos(p.h0)
            k = p.curvature_1pm
            if abs(k) < 1e-12:
                length, k2 = p.length_m, 0.0
            else:
                scale = 1.0 - k * lateral_m
                if scale <= 0:
                    raise ValueError(f"offset {lateral_m} m exceeds the radius {1 / abs(k):.2f} m of a bend")
                length, k2 = p.length_m * scale, k / scale
            prims.append(Primitive(p.x0 + lateral_m * nx, p.y0 + lateral_m * ny, p.h0, length, k2, s))
            s += length
        return Road(prims, self.closed)

    def wrap_s(self, s: np.ndarray) -> np.ndarray:
        return np.mod(s, self.length_m) if self.closed else np.asarray(s, dtype=float)

    def pose_at(self, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World x, y, heading at arc length s (clamped to the ends of an open road)."""
        s = self.wrap_s(np.asarray(s, dtype=float))
        if not self.closed:
            s = np.clip(s, 0.0, self.length_m)
        i = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self.primitives) - 1)
        xs, ys, hs = np.empty_like(s), np.empty_like(s), np.empty_like(s)
        for j in np.unique(i):
            m = i == j
            p = self.primitives[j]
            xs[m], ys[m], hs[m] = p.pose_at(s[m] - p.s0)
        return xs, ys, hs

    def point_at(self, s: float, lateral_m: float = 0.0) -> tuple[float, float, float]:
        x, y, h = self.pose_at(np.array([s]))
        return float(x[0] - lateral_m * math.sin(h[0])), float(y[0] + lateral_m * math.cos(h[0])), float(h[0])

    def project(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """World points -> (s, lateral) on the nearest segment (lateral left positive). Off the ends
        of an open road the distance to the end point counts, signed by the side."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        best_d = np.full(x.shape, np.inf)
        best_s = np.zeros(x.shape)
        best_l = np.zeros(x.shape)
        n = len(self.primitives)
        for j, p in enumerate(self.primitives):
            ds, lat = p.project(x, y)
            lo = 0.0 if (self.closed or j > 0) else -np.inf
            hi = p.length_m if (self.closed or j < n - 1) else np.inf
            dsc = np.clip(ds, lo, hi)
            d = np.where(dsc == ds, np.abs(lat), np.inf)
            # distance to the clamped end point for points beyond this primitive
            beyond = dsc != ds
            if np.any(beyond):
                ex, ey, _ = p.pose_at(np.clip(ds[beyond], 0.0, p.length_m))
                d_end = np.hypot(x[beyond] - ex, y[beyond] - ey)
                d = d.copy()
                d[beyond] = d_end
            better = d < best_d
            best_d = np.where(better, d, best_d)
            best_s = np.where(better, p.s0 + ds, best_s)
            best_l = np.where(better, np.where(beyond, np.sign(lat) * d, lat), best_l)
        return self.wrap_s(best_s), best_l

    def polyline(self, step_m: float = 0.5, lateral_m: float = 0.0) -> np.ndarray:
        """(N, 2) world points along the road at ``lateral_m``."""
        n = max(2, int(math.ceil(self.length_m / step_m)) + 1)
        s = np.linspace(0.0, self.length_m, n)
        x, y, h = self.pose_at(s if not self.closed else np.minimum(s, self.length_m - 1e-9))
        return np.stack([x - lateral_m * np.sin(h), y + lateral_m * np.cos(h)], axis=1)

    def bounds(self, margin_m: float = 0.0) -> tuple[float, float, float, float]:
        pts = self.polyline(1.0)
        return (
            float(pts[:, 0].min() - margin_m),
            float(pts[:, 1].min() - margin_m),
            float(pts[:, 0].max() + margin_m),
            float(pts[:, 1].max() + margin_m),
        )


class RoadTracker:
    """Scalar projection onto a road for a point that moves continuously (the truck): only the
    primitive of the previous call and its neighbours are tried, in plain floating point, so a
    10 ms ground-truth step costs microseconds. Falls back to :meth:`Road.project` when the point
    is on none of them."""

    def __init__(self, road: Road):
        self.road = road
        self.hint = 0

    def project(self, x: float, y: float) -> tuple[float, float]:
        road = self.road
        prims = road.primitives
        n = len(prims)
        best = None
        for j in (self.hint, self.hint + 1, self.hint - 1):
            if road.closed:
                j %= n
            elif not 0 <= j < n:
                continue
            p = prims[j]
            ds, lat = _project_scalar(p, x, y)
            if -1e-9 <= ds <= p.length_m + 1e-9 and (best is None or abs(lat) < abs(best[2])):
                best = (j, p.s0 + ds, lat)
        if best is None or abs(best[2]) > 20.0:
            s, lat = road.project(np.array([x]), np.array([y]))
            i = int(np.clip(np.searchsorted(road._s0, s[0], side="right") - 1, 0, n - 1))
            self.hint = i
            return float(s[0]), float(lat[0])
        self.hint = best[0]
        s = best[1] % road.length_m if road.closed else best[1]
        return s, best[2]


def _project_scalar(p: Primitive, x: float, y: float) -> tuple[float, float]:
    k = p.curvature_1pm
    c, s = math.cos(p.h0), math.sin(p.h0)
    dx, dy = x - p.x0, y - p.y0
    if abs(k) < 1e-12:
        return dx * c + dy * s, -dx * s + dy * c
    r = 1.0 / abs(k)
    sg = 1.0 if k > 0 else -1.0
    cxc, cyc = p.x0 - sg * r * s, p.y0 + sg * r * c
    vx, vy = x - cxc, y - cyc
    dist = math.hypot(vx, vy)
    ang = math.atan2(vy, vx)
    ang0 = math.atan2(p.y0 - cyc, p.x0 - cxc)
    sweep = (sg * (ang - ang0)) % (2 * math.pi)
    gap = 2 * math.pi - p.length_m / r
    if sweep > p.length_m / r + gap / 2:
        sweep -= 2 * math.pi
    return sweep * r, sg * (r - dist)
