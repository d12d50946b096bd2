"""A small geometric world for the ultrasonic module: corridors of walls and boxes, the echoes they
return to the five sensors, and the ground-truth occupancy to score a HAM map against.

Acoustics (deliberately simple, each term a textbook one): walls and box faces are specular planes
(image source; the reflection point must lie on the segment); box corners and free wall ends are
edges (point scatterers, path = emitter→edge + edge→receiver). Amplitude = reference · spreading
(1/L for planes, 1/(L_e·L_r) metres² for edges) · air absorption exp(−β L) · the beam pattern of
emitter and receiver, Gaussian of −6 dB at the beam half-angle α, zero beyond α. A leg that crosses
another segment is occluded. No multiple reflections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from forkpilot.sonar.signal import EchoArrival, TRANSDUCERS_PER_SENSOR, transducer_poses


@dataclass(frozen=True)
class Segment:
    x0: float
    y0: float
    x1: float
    y1: float


@dataclass(frozen=True)
class Acoustics:
    wall_amplitude: float = 2.0  # peak envelope of a normal-incidence wall echo at 1 m of path
    edge_amplitude: float = 0.25  # edge echo at 1 m × 1 m legs
    absorption_per_m: float = 0.1  # amplitude attenuation β [1/m] (~0.9 dB/m at 50 kHz)


@dataclass(frozen=True)
class World:
    segments: tuple[Segment, ...]
    edges: tuple[tuple[float, float], ...]
    boxes: tuple[tuple[float, float, float, float], ...] = field(default=())  # (x0, y0, x1, y1)

    def truth(self, nx: int, ny: int, origin: tuple[float, float], res: float) -> np.ndarray:
        """Ground-truth occupancy (rows = y): cells crossed by a segment or inside a box."""
        occ = np.zeros((ny, nx), bool)
        for s in self.segments:
            n = max(2, int(math.hypot(s.x1 - s.x0, s.y1 - s.y0) / (res / 4)) + 1)
            xs = np.linspace(s.x0, s.x1, n)
            ys = np.linspace(s.y0, s.y1, n)
            ix = np.floor((xs - origin[0]) / res).astype(int)
            iy = np.floor((ys - origin[1]) / res).astype(int)
            ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
            occ[iy[ok], ix[ok]] = True
        for x0, y0, x1, y1 in self.boxes:
            ix0, ix1 = (int(math.floor((v - origin[0]) / res)) for v in (x0, x1))
            iy0, iy1 = (int(math.floor((v - origin[1]) / res)) for v in (y0, y1))
            occ[max(0, iy0) : min(ny, iy1 + 1), max(0, ix0) : min(nx, ix1 + 1)] = True
        return occ


def corridor(length_m: float = 20.0, width_m: float = 4.0, boxes: tuple[tuple[float, float, float, float], ...] = ()) -> World:
    """A straight corridor along +x from x = 0, walls at y = ±width/2, closed at x = length, with
    boxes given as (x0, y0, x1, y1)."""
    h = width_m / 2
    segs = [Segment(-2.0, h, length_m, h), Segment(-2.0, -h, length_m, -h), Segment(length_m, -h, length_m, h)]
    edges: list[tuple[float, float]] = []
    for x0, y0, x1, y1 in boxes:
        segs += [Segment(x0, y0, x1, y0), Segment(x1, y0, x1, y1), Segment(x1, y1, x0, y1), Segment(x0, y1, x0, y0)]
        edges += [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return World(tuple(segs), tuple(edges), tuple(boxes))


def default_corridor() -> World:
    """The scoring corridor: 20 m × 4 m, three 0.6 m boxes against the walls, one mid-floor box."""
    return corridor(20.0, 4.0, ((6.0, 1.3, 6.6, 1.9), (11.0, -1.9, 11.6, -1.3), (15.0, 1.2, 15.6, 1.8), (18.6, -0.3, 19.2, 0.3)))


def weaving_path(world_length_m: float = 20.0, amplitude_m: float = 0.5, wavelength_m: float = 8.0, step_m: float = 0.1, stop_x_m: float = 16.5):
    """Poses (x, y, θ) of P every ``step_m`` along y = A sin(2π x / λ): a weave makes the side
    sensors face the walls now and then (a straight run sees parallel walls only at grazing
    incidence, where a specular wall returns nothing)."""
    xs = np.arange(0.0, stop_x_m + 1e-9, step_m)
    k = 2 * math.pi / wavelength_m
    ys = amplitude_m * np.sin(k * xs)
    th = np.arctan(amplitude_m * k * np.cos(k * xs))
    return np.stack([xs, ys, th], axis=1)


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


def _occluded(p: np.ndarray, q: np.ndarray, segs: np.ndarray, skip: set[int]) -> bool:
    """Does the open segment p→q cross any world segment (except those in ``skip``)?"""
    d = q - p
    for i, (x0, y0, x1, y1) in enumerate(segs):
        if i in skip:
            continue
        e = np.array([x1 - x0, y1 - y0])
        den = _cross(d[0], d[1], e[0], e[1])
        if abs(den) < 1e-12:
            continue
        w = np.array([x0, y0]) - p
        t = _cross(w[0], w[1], e[0], e[1]) / den
        u = _cross(w[0], w[1], d[0], d[1]) / den
        if 1e-6 < t < 1 - 1e-6 and -1e-9 <= u <= 1 + 1e-9:
            return True
    return False


def _beam(angle: float, alpha: float) -> float:
    if abs(angle) > alpha:
        return 0.0
    sigma = alpha / math.sqrt(2.0 * math.log(2.0))  # −6 dB (half amplitude) at α
    return math.exp(-(angle**2) / (2.0 * sigma**2))


def _rel(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def sweep_arrivals(world: World, pose: tuple[float, float, float], spec, speed_of_sound_mps: float, acoustics: Acoustics = Acoustics(), emitter_slots: tuple[int, ...] = (0, 3)) -> list[EchoArrival]:
    """Every first-order echo of one sweep (all sensors emitting from ``emitter_slots``) with the
    truck's reference point at ``pose`` (x, y, θ) in the world."""
    x, y, th = pose
    local = transducer_poses(spec)
    ct, st = math.cos(th), math.sin(th)
    pos = np.stack([x + ct * local[:, 0] - st * local[:, 1], y + st * local[:, 0] + ct * local[:, 1]], axis=1)
    yaw = local[:, 2] + th
    alpha = spec.sensors.sonar.beam_half_angle_rad
    segs = np.array([[s.x0, s.y0, s.x1, s.y1] for s in world.segments])
    edges = np.array(world.edges) if world.edges else np.zeros((0, 2))
    c = speed_of_sound_mps
    out: list[EchoArrival] = []
    n_sensors = len(local) // TRANSDUCERS_PER_SENSOR
    for s in range(n_sensors):
        chans = range(s * TRANSDUCERS_PER_SENSOR, (s + 1) * TRANSDUCERS_PER_SENSOR)
        for e in (s * TRANSDUCERS_PER_SENSOR + k for k in emitter_slots):
            pe = pos[e]
            for r in chans:
                pr = pos[r]
                for i, (x0, y0, x1, y1) in enumerate(segs):
                    p0 = np.array([x0, y0])
                    t = np.array([x1 - x0, y1 - y0])
                    seg_len = float(np.hypot(*t))
                    t = t / seg_len
                    n = np.array([-t[1], t[0]])
                    de, dr = float((pe - p0) @ n), float((pr - p0) @ n)
                    if de * dr <= 0:
                        continue  # not both in front of the plane
                    img = pe - 2 * de * n
                    v = pr - img
                    # reflection point: where img→pr crosses the line
                    lam = de / (de + dr)
                    q = img + lam * v
                    u = float((q - p0) @ t)
                    if not 0.0 <= u <= seg_len:
                        continue
                    a_e = _rel(math.atan2(q[1] - pe[1], q[0] - pe[0]) - yaw[e])
                    a_r = _rel(math.atan2(q[1] - pr[1], q[0] - pr[0]) - yaw[r])
                    g = _beam(a_e, alpha) * _beam(a_r, alpha)
                    if g <= 0:
                        continue
                    if _occluded(pe, q, segs, {i}) or _occluded(q, pr, segs, {i}):
                        continue
                    path = float(np.hypot(*v))
                    amp = acoustics.wall_amplitude / path * math.exp(-acoustics.absorption_per_m * path) * g
                    out.append(EchoArrival(r, path / c, amp, e))
                for pe_ in edges:
                    le, lr = float(np.hypot(*(pe_ - pe))), float(np.hypot(*(pe_ - pr)))
                    a_e = _rel(math.atan2(pe_[1] - pe[1], pe_[0] - pe[0]) - yaw[e])
                    a_r = _rel(math.atan2(pe_[1] - pr[1], pe_[0] - pr[0]) - yaw[r])
                    g = _beam(a_e, alpha) * _beam(a_r, alpha)
                    if g <= 0:
                        continue
                    near = {i for i, sg in enumerate(segs) if min(math.hypot(sg[0] - pe_[0], sg[1] - pe_[1]), math.hypot(sg[2] - pe_[0], sg[3] - pe_[1])) < 1e-9}
                    if _occluded(pe, pe_, segs, near) or _occluded(pe_, pr, segs, near):
                        continue
                    path = le + lr
                    amp = acoustics.edge_amplitude / (le * lr) * math.exp(-acoustics.absorption_per_m * path) * g
                    out.append(EchoArrival(r, path / c, amp, e))
    return out
