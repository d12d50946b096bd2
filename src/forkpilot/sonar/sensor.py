"""The sensor of four transducers (paper §5 mid level, Table 2, Figure 10).

Layout (see :mod:`forkpilot.sonar.signal`): R1..R4 on the sensor's lateral axis at spacing d, R1
leftmost; R1 and R4 emit with different codes; A is the midpoint of R1-R2, B of R3-R4. Path lengths
``L_ek = c · tof`` of emitter e to receiver k.

Correspondence (echoes grouped when their difference is below d/c·sin α, with ``grouping_margin``
and two samples of slack):

- **R1-R2**: the monostatic echo R1→R1 and the bistatic R1→R2. Read as an edge, r1 = L11/2,
  r2 = L12 − r1 and the reflector seen from A is at ρ_A² = (r1² + r2²)/2 − d²/4,
  sin θ_A = (r2² − r1²)/(2 d ρ_A) (exact). Read as a wall, the image-source relation gives the
  perpendicular distances exactly (see :meth:`SensorProcessor._end`); the wall reading is used once
  the type is known to be a wall.
- **R3-R4**: likewise from R4→R4 and R4→R3 (mirrored: sin θ_B = (r4² − r3²)/(2 d ρ_B)).
- **R1-R4**: the crossed paths R1→R4 and R4→R1 (baseline b = 3d) against the two monostatic ones.
  For an edge (point) L14 = (L11 + L44)/2; for a wall (plane, image source) L14² = b² + L11·L44.
  The two differ by ≈ b² cos²θ / (2 L); the measured crossed path is classed by the nearer of the two
  predictions. Correspondence requires |r_A − r_B| <= b sin α and the crossed path within both
  predictions ± tolerance.

The pair differences are measured twice, once per emitter (R1→R2 − R1→R1 and R4→R2 − R4→R1
for A), and averaged when they agree. When they differ by about one carrier wavelength one of
them slipped a cycle; both readings are kept and the one that agrees with the other end (the same
wall normal from A and B, or the same edge point) is chosen.

Table 2 then gives, per reading: r_A and r_B always; θ_A when R1-R2 correspond; θ_B when R3-R4 do;
the type only when all three correspond. Interpretation of "double confirmation ... in the event of
discrepancy the lower distance is chosen": an end whose two transducers do not correspond takes,
for its nearest reading, the lower of the two distances they measured (R1's r1 = L11/2 and R2's
first L12/2, whatever reflector R2 heard: the conservative choice) and is flagged unconfirmed;
an end with no echo at all has range ``inf``. Interpretation of "one reading": every
monostatic echo of R1 (up to 4) and of R4 is paired with the nearest echo of the other end within
b sin α, so a sensor reports up to four reflectors, nearest first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forkpilot.sonar.config import SensorConfig, SonarSignalConfig
from forkpilot.sonar.echoes import DetectedEchoes
from forkpilot.sonar.signal import POINT_OFFSETS_D, SLOT_OFFSETS_D, TRANSDUCERS_PER_SENSOR, code_index


@dataclass(frozen=True)
class EndReading:
    """What one end (A or B) of a sensor measured for one reflector. ``range_m`` / ``theta_rad``
    follow the reflector's kind once known (edge geometry until then); both geometries are kept."""

    range_m: float
    theta_rad: float | None  # listening angle from the sensor axis, left positive
    confirmed: bool  # both transducers of the end saw it (double confirmation)
    mono_path_m: float  # the emitter's monostatic path length L11 or L44 [m]
    wall_range_m: float | None = None  # the same pair read as a plane: distance of the wall from the end point
    wall_theta_rad: float | None = None  # ... and its normal
    alternative: "EndReading | None" = None  # the crossed pair's reading when the two pairs disagree by a cycle

    def as_wall(self) -> "EndReading":
        if self.wall_range_m is None:
            return self
        alt = self.alternative.as_wall() if self.alternative is not None else None
        return EndReading(self.wall_range_m, self.wall_theta_rad, self.confirmed, self.mono_path_m, self.wall_range_m, self.wall_theta_rad, alt)

    def candidates(self) -> tuple["EndReading", ...]:
        return (self,) if self.alternative is None else (self, self.alternative)


@dataclass(frozen=True)
class SensorReading:
    """One reflector of one sensor (paper Table 2). Ranges [m] from A and B, angles [rad]."""

    sensor: int
    a: EndReading | None
    b: EndReading | None
    kind: str  # "wall" | "edge" | "unknown"
    cross_path_m: float | None = None

    @property
    def r_a_m(self) -> float:
        return self.a.range_m if self.a else math.inf

    @property
    def r_b_m(self) -> float:
        return self.b.range_m if self.b else math.inf

    @property
    def nearest_m(self) -> float:
        return min(self.r_a_m, self.r_b_m)


def point_from_pair(r_near: float, r_far: float, d: float) -> tuple[float, float]:
    """(ρ, sin θ) of a point from its distances to two receivers ±d/2 about their midpoint, where
    ``r_near`` is the distance to the one on the positive-angle side."""
    rho2 = 0.5 * (r_near**2 + r_far**2) - 0.25 * d * d
    rho = math.sqrt(max(rho2, 1e-12))
    return rho, (r_far**2 - r_near**2) / (2.0 * d * rho)


def edge_cross_path(l11: float, l44: float) -> float:
    return 0.5 * (l11 + l44)


def wall_cross_path(l11: float, l44: float, baseline_m: float) -> float:
    return math.sqrt(baseline_m**2 + l11 * l44)


class SensorProcessor:
    """Turns the echoes of a sweep into the readings of every sensor (Table 2)."""

    def __init__(self, spacing_m: float, beam_half_angle_rad: float, signal: SonarSignalConfig, sensor: SensorConfig):
        if signal.emitter_slots != (0, 3):
            raise ValueError(f"the Table 2 sensor needs R1 and R4 as emitters (signal.emitter_slots = [0, 3]), got {list(signal.emitter_slots)}")
        self.d = float(spacing_m)
        self.b = 3.0 * self.d
        self.alpha = float(beam_half_angle_rad)
        self.signal = signal
        self.cfg = sensor
        self.slack_m = 2.0 * 343.0 / signal.fs_hz  # two samples of path length

    def _tol(self, baseline_m: float) -> float:
        return self.cfg.grouping_margin * baseline_m * math.sin(self.alpha) + self.slack_m

    def _end(self, slots: tuple[int, int, int], mono: np.ndarray, bi: np.ndarray, other: tuple[np.ndarray, np.ndarray] | None = None) -> list[EndReading]:
        """Readings of one end. ``slots`` = (emitter, neighbour, other emitter) transducer slots;
        ``mono`` the emitter's monostatic paths, ``bi`` its paths to the neighbour, ``other`` the
        other emitter's paths to (emitter, neighbour) — the crossed pair, which measures the same
        geometry a second time and is averaged in when it agrees within a quarter wavelength (a
        disagreement by about a wavelength is a cycle slip of one of them).

        Edge (point): r_e = L_ee/2, r_n = L_en − r_e, then the exact two-circle intersection.
        Wall (plane, image source): L_jk² = (y_j − y_k)² + 4 p_j p_k with p the perpendicular
        distances, so p_n = (L_en² − (y_e − y_n)²) / (4 p_e), sin θ = (p_n − p_e)/(y_e − y_n) and
        the wall's distance from the end point (p_e + p_n)/2."""
        d = self.d
        ye, yn, yo = (SLOT_OFFSETS_D[k] * d for k in slots)
        sign = 1.0 if ye > yn else -1.0
        out = []
        tol = self._tol(d)
        quarter_wave = 0.25 * 343.0 / self.signal.carrier_hz
        used = np.zeros(bi.size, dtype=bool)
        for l_mono in mono:
            r_e = 0.5 * l_mono
            j = -1
            if bi.size:
                diff = np.abs(bi - l_mono)
                diff[used] = np.inf
                j = int(np.argmin(diff))
                if diff[j] > tol:
                    j = -1
            if j >= 0:
                l_en = float(bi[j])
                delta = l_en - l_mono  # r_n − r_e (edge reading)
                p_e = r_e
                p_n = (l_en**2 - (ye - yn) ** 2) / (4.0 * p_e)
                alt = None
                if other is not None and other[0].size and other[1].size:
                    xe, xn = other
                    near_x = xe[np.abs(xe - l_mono) <= 2.0 * self.b + tol]
                    for v in near_x[np.argsort(np.abs(near_x - l_mono))]:
                        w = xn[np.abs(xn - v - delta) <= 6.0 * quarter_wave]
                        if not w.size:
                            continue
                        l_on = float(w[np.argmin(np.abs(w - v - delta))])
                        delta_x = l_on - v
                        p_o = (v**2 - (yo - ye) ** 2) / (4.0 * p_e)
                        p_nx = (l_on**2 - (yo - yn) ** 2) / (4.0 * p_o) if p_o > 0 else p_n
                        if abs(delta_x - delta) <= quarter_wave:
                            delta, p_n = 0.5 * (delta + delta_x), 0.5 * (p_n + p_nx)
                        else:
                            alt = self._pair_reading(r_e, delta_x, p_e, p_nx, ye, yn, sign, l_mono)
                        break
                got = self._pair_reading(r_e, delta, p_e, p_n, ye, yn, sign, l_mono)
                if got is not None:
                    used[j] = True
                    if alt is not None:
                        got = EndReading(got.range_m, got.theta_rad, True, l_mono, got.wall_range_m, got.wall_theta_rad, alt)
                    out.append(got)
                    continue
            # no correspondence: the lower of the two distances (paper's discrepancy rule) for the
            # end's nearest reading; the neighbour's nearer echo may be another, closer obstacle
            alt = [0.5 * v for k, v in enumerate(bi) if not used[k]] if not out else []
            out.append(EndReading(min([r_e] + alt), None, False, l_mono))
        if not mono.size and bi.size:
            # the emitter missed it but its neighbour heard it: range from the bistatic path alone
            out.append(EndReading(0.5 * float(bi[0]), None, False, math.nan))
        return out

    def _pair_reading(self, r_e: float, delta: float, p_e: float, p_n: float, ye: float, yn: float, sign: float, l_mono: float) -> EndReading | None:
        rho, s_edge = point_from_pair(r_e, r_e + delta, self.d)
        theta = sign * math.asin(max(-1.0, min(1.0, s_edge)))
        if abs(theta) > self.cfg.max_angle_rad:
            return None
        theta_w = math.asin(max(-1.0, min(1.0, (p_n - p_e) / (ye - yn))))
        return EndReading(rho, theta, True, l_mono, 0.5 * (p_e + p_n), theta_w)

    def _resolve(self, a: EndReading, b: EndReading, kind: str) -> tuple[EndReading, EndReading]:
        """Pick, where an end has two readings a cycle apart, the pair that agrees across the ends:
        one wall normal seen from A and B, or one edge point."""
        if a.alternative is None and b.alternative is None:
            return a, b
        best, cost = (a, b), math.inf
        ya, yb = POINT_OFFSETS_D["A"] * self.d, POINT_OFFSETS_D["B"] * self.d
        for ca in a.candidates():
            for cb in b.candidates():
                if kind == "wall":
                    c = abs(ca.theta_rad - cb.theta_rad)
                else:
                    pa = (ca.range_m * math.cos(ca.theta_rad), ya + ca.range_m * math.sin(ca.theta_rad))
                    pb = (cb.range_m * math.cos(cb.theta_rad), yb + cb.range_m * math.sin(cb.theta_rad))
                    c = math.hypot(pa[0] - pb[0], pa[1] - pb[1])
                if c < cost:
                    best, cost = (ca, cb), c
        return best

    def readings(self, det: DetectedEchoes, speed_of_sound_mps: float, n_sensors: int) -> list[SensorReading]:
        c = speed_of_sound_mps
        out: list[SensorReading] = []
        # the echoes grouped once by (channel, code): the per-sensor look-ups below are then dict hits
        # instead of a pass over every echo of the sweep each
        groups: dict[tuple[int, int], list[float]] = {}
        for ch, k, t in zip(det.channel.tolist(), det.code.tolist(), det.tof_s.tolist()):
            groups.setdefault((ch, k), []).append(t)
        none = np.zeros(0)
        for s in range(n_sensors):
            base = s * TRANSDUCERS_PER_SENSOR
            ca = code_index(base + 0, self.signal)
            cb = code_index(base + 3, self.signal)

            def paths(code: int, slot: int) -> np.ndarray:
                got = groups.get((base + slot, code))
                return none if got is None else np.sort(np.array(got)) * c

            a_end = self._end((0, 1, 3), paths(ca, 0), paths(ca, 1), (paths(cb, 0), paths(cb, 1)))
            b_end = self._end((3, 2, 0), paths(cb, 3), paths(cb, 2), (paths(ca, 3), paths(ca, 2)))
            x14, x41 = paths(ca, 3), paths(cb, 0)
            out.extend(self._pair(s, a_end, b_end, x14, x41))
        return out

    def _pair(self, s: int, a_end: list[EndReading], b_end: list[EndReading], x14: np.ndarray, x41: np.ndarray) -> list[SensorReading]:
        max_gap = self.b * math.sin(self.alpha) + self._tol(self.d)
        used_b = set()
        res: list[SensorReading] = []
        for a in a_end:
            best, gap = None, math.inf
            for k, b in enumerate(b_end):
                if k in used_b:
                    continue
                g = abs(a.range_m - b.range_m)
                if g <= max_gap and g < gap:
                    best, gap = k, g
            if best is None:
                res.append(SensorReading(s, a, None, "unknown"))
                continue
            used_b.add(best)
            b = b_end[best]
            kind, cross = "unknown", None
            if a.confirmed and b.confirmed and math.isfinite(a.mono_path_m) and math.isfinite(b.mono_path_m):
                kind, cross = self._classify(a.mono_path_m, b.mono_path_m, x14, x41)
                if kind == "wall":
                    a, b = a.as_wall(), b.as_wall()
            if a.theta_rad is not None and b.theta_rad is not None:
                a, b = self._resolve(a, b, kind)
            res.append(SensorReading(s, a, b, kind, cross))
        for k, b in enumerate(b_end):
            if k not in used_b:
                res.append(SensorReading(s, None, b, "unknown"))
        res.sort(key=lambda r: r.nearest_m)
        return res

    def _classify(self, l11: float, l44: float, x14: np.ndarray, x41: np.ndarray) -> tuple[str, float | None]:
        le = edge_cross_path(l11, l44)
        lw = wall_cross_path(l11, l44, self.b)
        tol = 2.0 * self.slack_m
        lo, hi = min(le, lw) - tol, max(le, lw) + tol
        found = []
        for xs in (x14, x41):
            ok = xs[(xs >= lo) & (xs <= hi)]
            if ok.size:
                found.append(float(ok[np.argmin(np.abs(ok - 0.5 * (le + lw)))]))
        if not found:
            return "unknown", None
        if len(found) == 2 and abs(found[0] - found[1]) > tol:
            found = [min(found, key=lambda v: min(abs(v - le), abs(v - lw)))]
        cross = sum(found) / len(found)
        return ("wall" if abs(cross - lw) < abs(cross - le) else "edge"), cross
