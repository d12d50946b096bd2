"""The virtual space (paper §6.2): from the stripe's 3D points to obstacle outlines, their
configuration-space growth and the safest free arc.

Steps, as the paper lists them:

1. **Filter and unify adjacent points**: points out of range or not finite are dropped; the rest,
   in stripe order, are smoothed by a running median of ``median_window`` (adjacent values unified).
2. **Vacant / obstructed zones, first sectorisation**: each point is ground or obstacle, and the
   bearings ahead of the truck are cut into sectors of ``sector_deg``: obstructed when an obstacle
   point lies within the safety distance of the truck, vacant when only ground (or far obstacles)
   is seen, unknown when nothing is.
3. **Outlines without concavities**: obstacle points are grouped (neighbours closer than
   ``max_gap_m``), each group's outline is its convex hull, and hulls closer than ``merge_gap_m``
   (a gap the truck cannot pass) merge into one hull, so no cul-de-sac is left between them.
4. **Configuration space**: an obstacle O grown by the truck footprint F at heading θ is the exact
   Minkowski sum O ⊕ (−R(θ)·F) (convex polygons: the hull of all vertex sums), so the truck is the
   point P: P is in the grown obstacle iff the truck there, at heading θ, touches O.
5. **Free path**: candidate arcs of constant curvature from P; along each, poses every
   ``arc_step_m`` up to the safety distance are tested against the grown obstacles (at each pose's
   heading) and the arc's clearance is its smallest separation; the safest free arc maximises
   ``min(clearance, clearance_cap_m) − curvature_weight_m2·|κ − κ_preferred|``.

Interpretation (obstacle points): a stripe point is an obstacle when it stands more than
``obstacle_height_m`` above the ground plane z = 0, or lies more than ``drop_depth_m`` below it (a
drop-off). For points on the laser plane, which tilts down ahead of the truck, "above the ground"
and "nearer than where flat ground would be along the camera ray" are the same test, so one is
used. A drop-off point is placed where its camera ray crosses z = 0 (the near side of the hole,
where the truck would fall), not at the hole's bottom.

Interpretation (distances): ``safety_distance_m`` and ``nearest_m`` are measured from the truck's
outline (its footprint rectangle), so they mean the same whatever the size of the truck; arcs are
followed by P for ``safety_distance_m``, so the front sweeps exactly that far ahead.

Interpretation (separation along an arc): for a convex obstacle and the rectangular footprint, the
separating-axis test on the footprint's two axes and the obstacle's edge normals decides membership
of P in the Minkowski sum exactly; its largest axis gap is a lower bound of the true distance,
hence a conservative clearance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from forkpilot.infrared.config import VirtualSpaceConfig


# ---------------------------------------------------------------- convex geometry


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull vertices (k, 2) of (N, 2) points, without the closing vertex;
    a point or a segment comes back as 1 or 2 vertices."""
    import shapely

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return np.zeros((0, 2))
    hull = shapely.convex_hull(shapely.multipoints(pts))
    if hull.geom_type == "Polygon":
        ring = shapely.get_coordinates(hull.exterior)[:-1]
        if _signed_area(ring) < 0:
            ring = ring[::-1]
        return ring
    coords = shapely.get_coordinates(hull)
    if len(coords) == 2 and np.array_equal(coords[0], coords[1]):
        return coords[:1]
    return coords


def _signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - y[:-1] @ x[1:] + x[-1] * y[0] - y[-1] * x[0])


def polygon_area(ring: np.ndarray) -> float:
    return abs(_signed_area(np.asarray(ring, dtype=np.float64))) if len(ring) >= 3 else 0.0


def minkowski_sum(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact Minkowski sum of two convex polygons (vertex arrays): the hull of all vertex sums."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    return convex_hull((a[:, None, :] + b[None, :, :]).reshape(-1, 2))


def rotate(poly: np.ndarray, theta_rad: float) -> np.ndarray:
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.asarray(poly, dtype=np.float64) @ np.array([[c, s], [-s, c]])


def box(xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
    return np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]], dtype=np.float64)


def pad_footprint(footprint: np.ndarray, pad_m: float) -> np.ndarray:
    """The footprint grown by a square of half-side ``pad_m`` (exact Minkowski sum, corners stay
    square: a disc would cut them and under-protect the truck's corners)."""
    if pad_m <= 0:
        return np.asarray(footprint, dtype=np.float64)
    return minkowski_sum(footprint, box(-pad_m, -pad_m, pad_m, pad_m))


def grow_obstacle(obstacle: np.ndarray, footprint: np.ndarray, heading_rad: float = 0.0) -> np.ndarray:
    """Configuration-space obstacle O ⊕ (−R(θ)·F): where P may not be with the truck at heading θ."""
    return minkowski_sum(obstacle, -rotate(footprint, heading_rad))


def bound_vertices(poly: np.ndarray, k: int) -> np.ndarray:
    """A convex polygon with at most k vertices that contains ``poly`` (the k-direction discrete
    orientation polytope: supports in k evenly spaced directions), or ``poly`` itself when it
    already has at most k vertices. Growing, never cutting, keeps the bound conservative."""
    poly = np.asarray(poly, dtype=np.float64)
    if len(poly) <= k:
        return poly
    ang = 2.0 * np.pi * np.arange(k) / k
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    h = (poly @ u.T).max(axis=0)
    u2, h2 = np.roll(u, -1, axis=0), np.roll(h, -1)
    det = u[:, 0] * u2[:, 1] - u[:, 1] * u2[:, 0]
    x = (h * u2[:, 1] - h2 * u[:, 1]) / det
    y = (u[:, 0] * h2 - u2[:, 0] * h) / det
    return np.stack([x, y], axis=1)


def rect_distance(points: np.ndarray, rect: tuple[float, float, float, float]) -> np.ndarray:
    """Euclidean distance of (N, 2) points from an axis-aligned rectangle (xmin, ymin, xmax, ymax);
    0 inside."""
    xmin, ymin, xmax, ymax = rect
    dx = np.maximum(np.maximum(xmin - points[:, 0], points[:, 0] - xmax), 0.0)
    dy = np.maximum(np.maximum(ymin - points[:, 1], points[:, 1] - ymax), 0.0)
    return np.hypot(dx, dy)


def _edge_normals(poly: np.ndarray) -> np.ndarray:
    """Unit outward normals (m, 2) of a CCW polygon; both normals of a segment; none of a point."""
    if len(poly) < 2:
        return np.zeros((0, 2))
    if len(poly) == 2:
        d = poly[1] - poly[0]
        n = np.array([d[1], -d[0]]) / max(np.linalg.norm(d), 1e-12)
        return np.stack([n, -n])
    e = np.roll(poly, -1, axis=0) - poly
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def separation(poses: np.ndarray, rect: tuple[float, float, float, float], obstacle: np.ndarray) -> np.ndarray:
    """Separating-axis gap [m] between the footprint rectangle (in the truck's own frame) placed at
    each pose (P, 3: x, y, θ) and a convex obstacle (vertices); < 0 means they overlap."""
    xmin, ymin, xmax, ymax = rect
    v = np.asarray(obstacle, dtype=np.float64).reshape(-1, 2)
    p = poses[:, :2]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    ux = np.stack([c, s], axis=1)
    uy = np.stack([-s, c], axis=1)
    gaps = []
    for u, lo, hi in ((ux, xmin, xmax), (uy, ymin, ymax)):
        pv = v @ u.T  # (m, P)
        pp = np.einsum("ij,ij->i", p, u)
        gaps.append(np.maximum(pv.min(axis=0) - (pp + hi), (pp + lo) - pv.max(axis=0)))
    normals = _edge_normals(v)
    if len(normals):
        h = (v @ normals.T).max(axis=0)  # support of the obstacle along each normal (m,)
        corners = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
        # footprint corners at each pose projected on each normal: p·n + (R c)·n
        cn_x = normals[:, 0][None, :] * c[:, None] + normals[:, 1][None, :] * s[:, None]  # (P, m) = (Rᵀn)_x
        cn_y = -normals[:, 0][None, :] * s[:, None] + normals[:, 1][None, :] * c[:, None]
        proj_min = np.min(corners[:, 0][None, None, :] * cn_x[:, :, None] + corners[:, 1][None, None, :] * cn_y[:, :, None], axis=2)
        gaps.append(((p @ normals.T) + proj_min - h[None, :]).max(axis=1))
    return np.max(np.stack(gaps, axis=1), axis=1)


def arc_poses(curvature_1pm: float, length_m: float, step_m: float) -> np.ndarray:
    """Poses (x, y, θ) of P every ``step_m`` along a constant-curvature arc from the origin."""
    n = max(1, int(np.ceil(length_m / step_m)))
    s = np.linspace(0.0, length_m, n + 1)
    k = curvature_1pm
    if abs(k) < 1e-9:
        return np.stack([s, np.zeros_like(s), np.zeros_like(s)], axis=1)
    th = k * s
    return np.stack([np.sin(th) / k, (1.0 - np.cos(th)) / k, th], axis=1)


# ---------------------------------------------------------------- the virtual space


@dataclass(frozen=True)
class Sector:
    start_rad: float
    end_rad: float
    state: str  # "vacant" | "obstructed" | "unknown"
    nearest_m: float


@dataclass(frozen=True)
class ArcCheck:
    curvature_1pm: float
    free_length_m: float
    clearance_m: float
    free: bool
    score: float


@dataclass
class VirtualSpace:
    obstacles: list[np.ndarray]
    grown: list[np.ndarray]
    sectors: list[Sector]
    nearest_m: float
    arcs: list[ArcCheck]
    chosen: ArcCheck | None
    n_ground: int
    n_obstacle: int
    obstacle_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    current: ArcCheck | None = None  # the present course (preferred curvature), checked like the candidates

    @property
    def stop(self) -> bool:
        return self.chosen is None


def _arc_rows(ks: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses (x, y, θ) of P along arcs of curvatures ``ks`` at arc lengths ``s``, arc after arc."""
    kk = ks[:, None]
    th = kk * s[None, :]
    small = np.abs(kk) < 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        px = np.where(small, s[None, :], np.sin(th) / np.where(small, 1.0, kk))
        py = np.where(small, 0.0, (1.0 - np.cos(th)) / np.where(small, 1.0, kk))
    return np.stack([px.ravel(), py.ravel(), th.ravel()], axis=1)


@lru_cache(maxsize=16)
def _candidate_arcs(max_curvature_1pm: float, arc_count: int, safety_m: float, arc_step_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The candidate curvatures, the arc lengths sampled and the candidates' poses (read-only)."""
    ks = np.linspace(-max_curvature_1pm, max_curvature_1pm, arc_count) if arc_count > 1 else np.zeros(1)
    n_steps = max(1, int(np.ceil(safety_m / arc_step_m)))
    s = np.linspace(0.0, safety_m, n_steps + 1)
    poses = _arc_rows(ks, s)
    for a in (ks, s, poses):
        a.setflags(write=False)
    return ks, s, poses


_FOOTPRINT_FRAMES: dict = {}


def _footprint_frames(footprint: np.ndarray, pad_m: float) -> tuple[np.ndarray, tuple, tuple]:
    """The padded footprint, its bounding rectangle and the raw footprint's, (xmin, ymin, xmax,
    ymax); built once per footprint and pad (a node's footprint never changes)."""
    key = (footprint.shape, footprint.tobytes(), float(pad_m))
    hit = _FOOTPRINT_FRAMES.get(key)
    if hit is None:
        fp = np.array(pad_footprint(footprint, pad_m))  # a copy: unpadded, it would be the caller's array
        fp.setflags(write=False)
        rect = (float(fp[:, 0].min()), float(fp[:, 1].min()), float(fp[:, 0].max()), float(fp[:, 1].max()))
        raw_rect = (float(np.min(footprint[:, 0])), float(np.min(footprint[:, 1])), float(np.max(footprint[:, 0])), float(np.max(footprint[:, 1])))
        if len(_FOOTPRINT_FRAMES) > 64:
            _FOOTPRINT_FRAMES.clear()
        hit = _FOOTPRINT_FRAMES[key] = (fp, rect, raw_rect)
    return hit


# compare-exchange pairs of an optimal sorting network for five values (Knuth, 9 comparators)
_SORT5 = ((0, 1), (3, 4), (2, 4), (2, 3), (0, 3), (0, 2), (1, 4), (1, 3), (1, 2))


def _running_median(a: np.ndarray, window: int) -> np.ndarray:
    """scipy.ndimage.median_filter(a, size=(w, 1), mode="nearest") with w = min(window, len | 1).
    The default window of five runs as a sorting network of elementwise min / max on the five
    shifted copies (edge rows repeated): the same selected values, without the generic filter's
    per-call set-up, which costs more than the work on a few hundred points."""
    if window <= 1 or len(a) < 3:
        return a
    w = min(window, len(a) | 1)
    if w != 5 or a.ndim != 2:
        from scipy.ndimage import median_filter

        return median_filter(a, size=(w, 1), mode="nearest")
    n = len(a)
    padded = np.concatenate([a[:1], a[:1], a, a[-1:], a[-1:]])
    v = [padded[k : k + n] for k in range(5)]
    for i, j in _SORT5:
        lo = np.minimum(v[i], v[j])
        v[j] = np.maximum(v[i], v[j])
        v[i] = lo
    return v[2]


def _unique_inverse(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """np.unique(keys, return_inverse=True) for integer keys of a small range (sector indices):
    by counting instead of sorting."""
    lo = int(keys.min())
    off = keys - lo
    present = np.bincount(off) > 0
    rank = np.cumsum(present) - 1
    return lo + np.flatnonzero(present), rank[off]


def classify(points_truck: np.ndarray, cfg: VirtualSpaceConfig, camera_origin: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Filter and unify the stripe points (N, 3, stripe order, NaN rows allowed). Returns the kept
    points (M, 3) after the running median, the obstacle mask (M,), and the obstacle (x, y) [m]
    (drop-offs moved to where their camera ray crosses z = 0)."""
    p = np.asarray(points_truck, dtype=np.float64).reshape(-1, 3)
    ok = np.all(np.isfinite(p), axis=1)
    ok[ok] = np.hypot(p[ok, 0], p[ok, 1]) <= cfg.max_range_m
    p = _running_median(p[ok], cfg.median_window)
    high = p[:, 2] > cfg.obstacle_height_m
    drop = p[:, 2] < -cfg.drop_depth_m
    xy = p[:, :2].copy()
    if camera_origin is not None and drop.any():
        o = np.asarray(camera_origin, dtype=np.float64)
        t = o[2] / (o[2] - p[drop, 2])  # ray o + t (p - o) meets z = 0
        xy[drop] = o[:2] + t[:, None] * (p[drop, :2] - o[:2])
    obst = high | drop
    return p, obst, xy[obst]


def cluster_points(xy: np.ndarray, gap_m: float) -> list[np.ndarray]:
    """Groups of points linked by neighbours closer than ``gap_m`` (cells of side gap_m, 8-connected:
    points within gap_m always share a group; groups may absorb points up to 2√2·gap_m apart)."""
    if len(xy) == 0:
        return []
    from scipy.ndimage import label

    cell = np.floor(xy / gap_m).astype(np.int64)
    lo = cell.min(axis=0)
    cell -= lo
    shape = tuple(int(v) + 1 for v in cell.max(axis=0))
    grid = np.zeros(shape, dtype=bool)
    grid[cell[:, 0], cell[:, 1]] = True
    labels, n = label(grid, structure=np.ones((3, 3), dtype=bool))
    lab = labels[cell[:, 0], cell[:, 1]]
    order = np.argsort(lab, kind="stable")
    splits = np.flatnonzero(np.diff(lab[order])) + 1
    return [xy[idx] for idx in np.split(order, splits)]


def split_sequence(xy: np.ndarray, gap_m: float) -> list[np.ndarray]:
    """Runs of consecutive points (stripe order) whose neighbours are closer than ``gap_m``."""
    if len(xy) == 0:
        return []
    step = np.hypot(*np.diff(xy, axis=0).T)
    cuts = np.flatnonzero(step > gap_m) + 1
    return np.split(xy, cuts)


def merge_hulls(hulls: list[np.ndarray], gap_m: float) -> list[np.ndarray]:
    """Merge convex outlines closer than ``gap_m`` into the hull of their union, until none are."""
    import shapely

    hulls = [h for h in hulls if len(h)]
    changed = True
    while changed and len(hulls) > 1:
        changed = False
        geoms = [shapely.Polygon(h) if len(h) >= 3 else (shapely.LineString(h) if len(h) == 2 else shapely.Point(h[0])) for h in hulls]
        for i in range(len(hulls)):
            for j in range(i + 1, len(hulls)):
                if geoms[i].distance(geoms[j]) < gap_m:
                    merged = convex_hull(np.vstack([hulls[i], hulls[j]]))
                    hulls = [h for k, h in enumerate(hulls) if k not in (i, j)] + [merged]
                    changed = True
                    break
            if changed:
                break
    return hulls


def build_virtual_space(
    points_truck: np.ndarray,
    footprint: np.ndarray,
    cfg: VirtualSpaceConfig,
    preferred_curvature_1pm: float = 0.0,
    camera_origin: np.ndarray | None = None,
    extra_obstacle_xy: np.ndarray | None = None,
    safety_distance_m: float | None = None,
) -> VirtualSpace:
    """The whole §6.2 pipeline on one frame of stripe points (truck frame), plus remembered obstacle
    points ``extra_obstacle_xy`` (truck frame, e.g. moved from earlier frames by odometry)."""
    safety = cfg.safety_distance_m if safety_distance_m is None else safety_distance_m
    fp, rect, raw_rect = _footprint_frames(np.asarray(footprint, dtype=np.float64), cfg.footprint_pad_m)

    pts, obst, oxy = classify(points_truck, cfg, camera_origin)
    if extra_obstacle_xy is not None and len(extra_obstacle_xy):
        oxy = np.vstack([oxy, np.asarray(extra_obstacle_xy, dtype=np.float64).reshape(-1, 2)])
    # first sectorisation: bearings seen from the middle of the front edge
    step = np.radians(cfg.sector_deg)
    sectors: list[Sector] = []
    all_xy = np.vstack([pts[:, :2], oxy]) if len(oxy) else pts[:, :2]
    d_all = rect_distance(all_xy, raw_rect)
    dist = d_all[len(all_xy) - len(oxy) :]  # the obstacle points are the tail of all_xy
    nearest = float(dist.min()) if len(dist) else float("inf")
    if len(all_xy):
        bear = np.arctan2(all_xy[:, 1], all_xy[:, 0] - raw_rect[2])
        is_obst = np.concatenate([obst, np.ones(len(all_xy) - len(pts), dtype=bool)])
        keys, inv = _unique_inverse(np.floor(bear / step).astype(np.int64))
        near = np.bincount(inv, weights=(is_obst & (d_all <= safety)).astype(np.float64), minlength=len(keys)) > 0
        d_sec = np.full(len(keys), np.inf)
        np.minimum.at(d_sec, inv[is_obst], d_all[is_obst])
        sectors = [
            Sector(float(k * step), float((k + 1) * step), "obstructed" if n else "vacant", float(d))
            for k, n, d in zip(keys.tolist(), near.tolist(), d_sec.tolist())
        ]

    # one frame's points come in stripe order: adjacent means consecutive; remembered points have
    # no order and are grouped on a grid
    n_now = len(oxy) - (0 if extra_obstacle_xy is None else len(np.asarray(extra_obstacle_xy).reshape(-1, 2)))
    groups = split_sequence(oxy, cfg.max_gap_m) if n_now == len(oxy) else cluster_points(oxy, cfg.max_gap_m)
    hulls = [convex_hull(c) for c in groups if len(c) >= cfg.min_obstacle_points]
    hulls = merge_hulls(hulls, cfg.merge_gap_m)
    hulls = [bound_vertices(h, cfg.max_hull_vertices) for h in hulls]
    grown = [grow_obstacle(h, fp, 0.0) for h in hulls]

    arcs: list[ArcCheck] = []
    # the candidates' poses depend on the configuration only (built once); the truck's present
    # course is checked too (last row): avoiding is needed only when it is blocked. Every arc's
    # poses in one array: one vectorised separation pass per obstacle
    cand_ks, s, cand_poses = _candidate_arcs(cfg.max_curvature_1pm, cfg.arc_count, float(safety), cfg.arc_step_m)
    pref = float(np.clip(preferred_curvature_1pm, -10.0, 10.0))
    ks = np.append(cand_ks, pref)
    if hulls:
        poses = np.concatenate([cand_poses, _arc_rows(np.array([pref]), s)])
        gap = np.min(np.stack([separation(poses, rect, h) for h in hulls]), axis=0).reshape(len(ks), -1)
    else:
        gap = np.full((len(ks), len(s)), np.inf)
    bad = gap < cfg.min_clearance_m
    free = ~bad.any(axis=1)
    free_len = np.where(free, safety, s[np.argmax(bad, axis=1)])
    clear = gap.min(axis=1)
    score = np.minimum(clear, cfg.clearance_cap_m) - cfg.curvature_weight_m2 * np.abs(ks - preferred_curvature_1pm)
    score = np.where(free, score, -np.inf)
    checked = [
        ArcCheck(k, fl, c, f, sc)
        for k, fl, c, f, sc in zip(ks.tolist(), free_len.tolist(), clear.tolist(), free.tolist(), score.tolist())
    ]
    arcs, current = checked[:-1], checked[-1]
    free_arcs = [a for a in arcs if a.free]
    chosen = max(free_arcs, key=lambda a: (a.score, -abs(a.curvature_1pm))) if free_arcs else None
    return VirtualSpace(hulls, grown, sectors, nearest, arcs, chosen, int((~obst).sum()), int(len(oxy)), oxy, current)
