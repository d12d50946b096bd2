"""HAM occupancy grid (paper §5.1, after Song & Chen 1996).

Each end (A or B) of a sensor reading updates the cells of its beam (|φ| <= α about the sensor axis)
with

    f = [1 − (ρ − d_min) / (2 (d_max − d_min))] · exp(−(φ − θc)² / (2σ²))
    CV(k) = m · f + (1 − m) · CV(k − 1)

where (ρ, φ) is the cell centre relative to the end point and the sensor axis, θc the listening
angle, σ = 5° in the full zone (30° for a wall), 10° in the vacant zone, m = 0.4 full, 0.2 vacant.
CV lies in [−1, 1]: positive full, negative vacant, 0 unknown. The range factor is clipped to
[0.5, 1] (cells nearer than d_min count as at d_min).

Interpretation (zones): the **full** zone is the arc |ρ − r| <= t (``full_thickness_m``) for an edge
or unknown reflector, and for a wall whose normal θ is known the strip |ρ cos(φ − θ) − r| <= t
along the wall line ("its angle of inclination determines the full zone"). The **vacant** zone is
ρ < r − t; its update drives CV toward −f: CV(k) = m_v · (−f_v) + (1 − m_v) · CV(k − 1).
Interpretation (certainty): a listening angle obtained (double confirmation at that end) gives
θc = θ and full weight; otherwise θc = 0 (the axis) and f is scaled by ``unconfirmed_certainty``.
An end without echo updates nothing (a missing echo may be a specular miss, not free space); a
range beyond d_max updates only the vacant zone up to d_max.

Templates: f is evaluated once for every cell of the beam, for beam headings in one octant
(0..45° in ``heading_step_deg`` steps) and for each listening angle of ``angles_deg``
(−12..+12° in 3° steps), cells sorted by ρ (and, for walls, by ρ cos(φ − θ)), so a reading's zones
are contiguous slices. The other seven octants reuse them by symmetry: a reflection about the
diagonal (which mirrors θc) and rotations by 90°. The end point is taken at the centre of its cell
(position error <= half a cell) and the heading at the nearest template step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forkpilot.sonar.config import HamConfig


@dataclass
class _Base:
    dx: np.ndarray  # int64 cell offsets, sorted by rho
    dy: np.ndarray
    rho: np.ndarray  # float64 [m]
    f_full: np.ndarray  # (n_angles, n) float32, sigma_full
    f_vac: np.ndarray  # (n_angles, n) float32, sigma_vacant (positive: the update uses −f)
    wall_order: np.ndarray  # (n_angles, n) int64, cells sorted by rho·cos(φ − θc)
    wall_q: np.ndarray  # (n_angles, n) float64, that projection, sorted
    f_wall: np.ndarray  # (n_angles, n) float32, sigma_wall, in wall order


def range_factor(rho_m: np.ndarray, d_min_m: float, d_max_m: float) -> np.ndarray:
    return np.clip(1.0 - (np.asarray(rho_m) - d_min_m) / (2.0 * (d_max_m - d_min_m)), 0.5, 1.0)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class HamTemplates:
    """f precomputed per (octant heading, listening angle) for the beam of one sensor end."""

    def __init__(self, cfg: HamConfig, d_min_m: float, d_max_m: float, beam_half_angle_rad: float):
        if d_max_m <= d_min_m:
            raise ValueError(f"d_max ({d_max_m} m) must exceed d_min ({d_min_m} m)")
        self.cfg = cfg
        self.d_min, self.d_max = float(d_min_m), float(d_max_m)
        self.alpha = float(beam_half_angle_rad)
        self.res = cfg.resolution_m
        self.t = cfg.full_thickness_m
        self.angles = np.radians(np.array(cfg.angles_deg))
        self.step = math.radians(cfg.heading_step_deg)
        self.per_quadrant = int(round(90.0 / cfg.heading_step_deg))
        self.radius = int(math.ceil((self.d_max + self.t) / self.res)) + 1
        self._bases: dict[int, _Base] = {}

    # ------------------------------------------------------------ symmetry

    def variant(self, heading_rad: float) -> tuple[int, bool, int]:
        """(base heading index in the octant, reflected about the diagonal, quarter turns)."""
        q = int(round(heading_rad / self.step)) % (4 * self.per_quadrant)
        k, g = divmod(q, self.per_quadrant)
        if 2 * g <= self.per_quadrant:
            return g, False, k
        return self.per_quadrant - g, True, k

    def angle_index(self, theta_rad: float | None) -> int:
        if theta_rad is None:
            return int(np.argmin(np.abs(self.angles)))
        return int(np.argmin(np.abs(self.angles - theta_rad)))

    @staticmethod
    def transform(dx: np.ndarray, dy: np.ndarray, reflect: bool, k: int) -> tuple[np.ndarray, np.ndarray]:
        if reflect:
            dx, dy = dy, dx
        for _ in range(k % 4):
            dx, dy = -dy, dx
        return dx, dy

    # ------------------------------------------------------------ building

    def cells(self, heading_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Beam cells for a heading: offsets (dx, dy), ρ [m] and φ − heading [rad], sorted by ρ."""
        r = self.radius
        g = np.arange(-r, r + 1)
        dx, dy = np.meshgrid(g, g, indexing="xy")
        dx, dy = dx.ravel(), dy.ravel()
        rho = np.hypot(dx, dy) * self.res
        phi = _wrap(np.arctan2(dy, dx) - heading_rad)
        m = (np.abs(phi) <= self.alpha + 1e-12) & (rho <= self.d_max + self.t) & (rho > 0)
        order = np.argsort(rho[m], kind="stable")
        return dx[m][order], dy[m][order], rho[m][order], phi[m][order]

    def f_values(self, rho: np.ndarray, phi: np.ndarray, theta_c: float, sigma_rad: float) -> np.ndarray:
        return range_factor(rho, self.d_min, self.d_max) * np.exp(-((phi - theta_c) ** 2) / (2.0 * sigma_rad**2))

    def base(self, b: int) -> _Base:
        got = self._bases.get(b)
        if got is not None:
            return got
        dx, dy, rho, phi = self.cells(b * self.step)
        c = self.cfg
        s_full, s_wall, s_vac = (math.radians(v) for v in (c.sigma_full_deg, c.sigma_wall_deg, c.sigma_vacant_deg))
        n_a = len(self.angles)
        f_full = np.empty((n_a, rho.size), np.float32)
        f_vac = np.empty_like(f_full)
        f_wall = np.empty_like(f_full)
        wall_order = np.empty((n_a, rho.size), np.int64)
        wall_q = np.empty((n_a, rho.size))
        for i, th in enumerate(self.angles):
            f_full[i] = self.f_values(rho, phi, th, s_full)
            f_vac[i] = self.f_values(rho, phi, th, s_vac)
            q = rho * np.cos(phi - th)
            o = np.argsort(q, kind="stable")
            wall_order[i], wall_q[i] = o, q[o]
            f_wall[i] = self.f_values(rho, phi, th, s_wall)[o]
        got = _Base(dx.astype(np.int64), dy.astype(np.int64), rho, f_full, f_vac, wall_order, wall_q, f_wall)
        self._bases[b] = got
        return got

    def build_all(self) -> None:
        for b in range(self.per_quadrant // 2 + 1):
            self.base(b)


class HamGrid:
    """A world-frame HAM grid of certainty values (rows = y, cols = x), fed end by end."""

    def __init__(self, cfg: HamConfig, templates: HamTemplates):
        self.cfg = cfg
        self.tpl = templates
        self.res = cfg.resolution_m
        self.nx = int(round(cfg.width_m / self.res))
        self.ny = int(round(cfg.height_m / self.res))
        self.origin = (cfg.origin_x_m, cfg.origin_y_m)
        self.cv = np.zeros((self.ny, self.nx), np.float32)
        self._flat: dict[tuple[int, bool, int], np.ndarray] = {}
        self.updates = 0

    def follow(self, x_m: float, y_m: float, margin_m: float) -> bool:
        """Keep (x, y) at least ``margin_m`` inside the grid: when it comes nearer to an edge, shift the
        grid by whole cells to centre it (the map scrolls with the truck; what leaves it is
        forgotten). Returns whether the grid moved."""
        ix, iy = self.cell_of(x_m, y_m)
        m = int(math.ceil(margin_m / self.res))
        if m <= ix < self.nx - m and m <= iy < self.ny - m:
            return False
        sx, sy = ix - self.nx // 2, iy - self.ny // 2
        moved = np.zeros_like(self.cv)
        xs0, xs1 = max(0, sx), min(self.nx, self.nx + sx)
        ys0, ys1 = max(0, sy), min(self.ny, self.ny + sy)
        if xs0 < xs1 and ys0 < ys1:
            moved[ys0 - sy : ys1 - sy, xs0 - sx : xs1 - sx] = self.cv[ys0:ys1, xs0:xs1]
        self.cv = moved
        self.origin = (self.origin[0] + sx * self.res, self.origin[1] + sy * self.res)
        return True

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        return int(math.floor((x_m - self.origin[0]) / self.res)), int(math.floor((y_m - self.origin[1]) / self.res))

    def cell_centre(self, ix: int, iy: int) -> tuple[float, float]:
        return self.origin[0] + (ix + 0.5) * self.res, self.origin[1] + (iy + 0.5) * self.res

    def _offsets(self, key: tuple[int, bool, int]) -> np.ndarray:
        got = self._flat.get(key)
        if got is None:
            base = self.tpl.base(key[0])
            dx, dy = self.tpl.transform(base.dx, base.dy, key[1], key[2])
            got = dy * self.nx + dx
            self._flat[key] = got
        return got

    def _apply(self, idx: np.ndarray, target: np.ndarray, m: float) -> None:
        flat = self.cv.reshape(-1)
        flat[idx] = m * target + (1.0 - m) * flat[idx]

    def update_end(self, x_m: float, y_m: float, heading_rad: float, range_m: float, theta_rad: float | None = None, kind: str = "unknown", vacant: bool = True) -> None:
        """Apply one end's reading: end point (x, y) [m, world], beam axis heading [rad, world],
        measured range [m], listening angle [rad, from the axis] or None, reflector kind. With
        ``vacant=False`` only the full zone is updated (later echoes of the same end: the space
        before them is not known to be empty)."""
        if not math.isfinite(range_m) or range_m <= 0:
            return
        tpl = self.tpl
        b, reflect, k = tpl.variant(heading_rad)
        j = tpl.angle_index(theta_rad)
        if reflect:
            j = len(tpl.angles) - 1 - j
        w = 1.0 if theta_rad is not None else self.cfg.unconfirmed_certainty
        base = tpl.base(b)
        offs = self._offsets((b, reflect, k))
        ix, iy = self.cell_of(x_m, y_m)
        r = tpl.radius
        inside = r <= ix < self.nx - r and r <= iy < self.ny - r
        origin = iy * self.nx + ix
        t = tpl.t
        i_v = int(np.searchsorted(base.rho, range_m - t))
        full_ok = range_m <= tpl.d_max
        if kind == "wall" and theta_rad is not None and full_ok:
            lo = int(np.searchsorted(base.wall_q[j], range_m - t, side="left"))
            hi = int(np.searchsorted(base.wall_q[j], range_m + t, side="right"))
            sel = base.wall_order[j][lo:hi]
            f_sel = base.f_wall[j][lo:hi]
            full_idx = (sel, f_sel)
        elif full_ok:
            hi = int(np.searchsorted(base.rho, range_m + t, side="right"))
            full_idx = (slice(i_v, hi), base.f_full[j][i_v:hi])
        else:
            full_idx = None
        vac = (slice(0, i_v), base.f_vac[j][:i_v]) if vacant else None
        for zone, m, sign in ((vac, self.cfg.m_vacant, -1.0), (full_idx, self.cfg.m_full, 1.0)):
            if zone is None:
                continue
            sel, f = zone
            idx = offs[sel] + origin
            if not inside:
                dx, dy = tpl.transform(base.dx[sel], base.dy[sel], reflect, k)
                ok = (ix + dx >= 0) & (ix + dx < self.nx) & (iy + dy >= 0) & (iy + dy < self.ny)
                idx, f = idx[ok], f[ok]
            self._apply(idx, (sign * w) * f, m)
        self.updates += 1

    def update_end_direct(self, x_m: float, y_m: float, heading_rad: float, range_m: float, theta_rad: float | None = None, kind: str = "unknown", vacant: bool = True) -> None:
        """The same update evaluating f for every cell of the beam's bounding square directly (no
        templates), with the same quantised heading and listening angle: the reference and the
        baseline of the templates."""
        if not math.isfinite(range_m) or range_m <= 0:
            return
        tpl, c = self.tpl, self.cfg
        psi = int(round(heading_rad / tpl.step)) * tpl.step
        th = float(tpl.angles[tpl.angle_index(theta_rad)]) if theta_rad is not None else 0.0
        w = 1.0 if theta_rad is not None else c.unconfirmed_certainty
        ix, iy = self.cell_of(x_m, y_m)
        r = tpl.radius
        x0, x1, y0, y1 = max(0, ix - r), min(self.nx, ix + r + 1), max(0, iy - r), min(self.ny, iy + r + 1)
        gy, gx = np.mgrid[y0:y1, x0:x1]
        dx, dy = gx - ix, gy - iy
        rho = np.hypot(dx, dy) * self.res
        phi = _wrap(np.arctan2(dy, dx) - psi)
        beam = (np.abs(phi) <= tpl.alpha + 1e-12) & (rho <= tpl.d_max + tpl.t) & (rho > 0)
        view = self.cv[y0:y1, x0:x1]
        vac = beam & (rho < range_m - tpl.t)
        if vacant:
            f_v = tpl.f_values(rho, phi, th, math.radians(c.sigma_vacant_deg))
            view[vac] = c.m_vacant * (-w * f_v[vac]) + (1 - c.m_vacant) * view[vac]
        if range_m <= tpl.d_max:
            if kind == "wall" and theta_rad is not None:
                q = rho * np.cos(phi - th)
                full = beam & (q >= range_m - tpl.t) & (q <= range_m + tpl.t)
                f_f = tpl.f_values(rho, phi, th, math.radians(c.sigma_wall_deg))
            else:
                full = beam & (rho >= range_m - tpl.t) & (rho <= range_m + tpl.t)
                f_f = tpl.f_values(rho, phi, th, math.radians(c.sigma_full_deg))
            view[full] = c.m_full * (w * f_f[full]) + (1 - c.m_full) * view[full]
        self.updates += 1

    # ------------------------------------------------------------ reading out

    def save_npz(self, path) -> None:
        """Dump the grid for ``forkpilot sonar map --log FILE.npz``."""
        from forkpilot.errors import InputError

        try:
            np.savez_compressed(path, cells=self.cv, origin_x_m=self.origin[0], origin_y_m=self.origin[1], resolution_m=self.res)
        except OSError as exc:
            raise InputError(f"cannot write {path}: {exc.strerror}") from None

    def occupied(self) -> np.ndarray:
        return self.cv > self.cfg.occupied_threshold

    def free(self) -> np.ndarray:
        return self.cv < -self.cfg.occupied_threshold
