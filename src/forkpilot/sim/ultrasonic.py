"""Ultrasonic geometry of the 5 × 4 transducers and the sweep waveforms (paper §5).

Echo paths, in the horizontal plane of the transducers (Interpretation: the beams are horizontal
and reflectors are vertical; things lower than ``sonar.min_reflector_height_m`` pass under them):

- walls (faces of boxes, buildings, parked vehicles): specular, by the image source — the
  emitter mirrored in the face's line; the path counts when the reflection point lies on the face
  and both transducers are in front of it; length |E' − R|;
- edges and corners (convex vertices of the outlines): point reflectors, length |E − V| + |V − R|,
  strength ``edge_coefficient``;
- cylinders (people, posts, trunks): the glint point on the circle towards the transducers,
  strength ``cylinder_coefficient`` × √(a / r) (a curved reflector spreads the echo);
- every leg must be clear of the other faces and cylinders (occlusion).

Amplitude = strength × spreading × air absorption × beam pattern at emission × at reception:
spreading (2 r₀)/L for an image source and r₀²/(L₁ L₂) for a point reflector, so an ideal wall
at ``reference_range_m`` r₀ head-on gives 1; absorption 10^(−α (L − 2 r₀)/20) with α
``absorption_db_per_m``. Interpretation (beam pattern): a circular piston, D(θ) = |2 J₁(x)/x| with
x = ka sin θ and ka = 3.8317 / sin α, so the first null is at the spec's beam half-angle α; its
side lobes give the crosstalk between sensors. Every emitter of a sweep (the sonar room's
``emitter_slots``, each with its own code) is heard by all 20 transducers.

Waveforms: the sonar room's signal model (:func:`forkpilot.sonar.signal.synthesize_sweep`) defines
them. :class:`SweepSynthesizer` produces the same waveform faster for the running simulator: the
emitters' ringing is computed once with ``synthesize_sweep`` (it never changes), each echo is its
code's template shifted by a precomputed sub-sample phase (1/64 sample), and the noise is sliced
from a bank of white Gaussian samples. A test checks it against ``synthesize_sweep``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.world import BOX, CYLINDER, World
from forkpilot.sonar import signal as sig
from forkpilot.vehicle.spec import VehicleSpec, default_spec

_PISTON_FIRST_ZERO = 3.8317059702075125


def piston_directivity(theta_rad: np.ndarray, half_angle_rad: float) -> np.ndarray:
    """|2 J1(x) / x|, x = ka sin θ, first null at ``half_angle_rad``; 0 behind the transducer."""
    from scipy.special import j1

    ka = _PISTON_FIRST_ZERO / math.sin(half_angle_rad)
    x = ka * np.sin(np.asarray(theta_rad, dtype=float))
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(np.abs(x) < 1e-9, 1.0, np.abs(2.0 * j1(x) / x))
    return np.where(np.cos(theta_rad) > 0, d, 0.0)


def _reflectors_of(solids, h_min: float):
    faces, normals, verts, vnorm, circles = [], [], [], [], []
    for s in solids:
        if not s.obstacle or s.top_m < h_min:
            continue
        if s.shape == BOX:
            fp = s.footprint()  # counter-clockwise
            nxt = np.roll(fp, -1, axis=0)
            e = nxt - fp
            n = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1, keepdims=True)
            for i in range(4):
                faces.append((fp[i], nxt[i]))
                normals.append(n[i])
                verts.append(fp[i])
                vnorm.append((n[i - 1], n[i]))
        elif s.shape == CYLINDER:
            circles.append((s.x_m, s.y_m, s.radius_m))
    return (
        np.array(faces, float).reshape(-1, 2, 2),
        np.array(normals, float).reshape(-1, 2),
        np.array(verts, float).reshape(-1, 2),
        np.array(vnorm, float).reshape(-1, 2, 2),
        np.array(circles, float).reshape(-1, 3),
    )


def reflectors(world: World, t_s: float, near: tuple[float, float, float] | None = None):
    """Faces (W, 2, 2) with outward normals (W, 2), convex vertices (K, 2) with their two face
    normals (K, 2, 2), circles (M, 3) [x, y, radius]. Static ones are built once per world; with
    ``near`` = (x, y, radius) only those within reach are returned."""
    h_min = world.config.sonar.min_reflector_height_m
    static = world.renderer(("sonar-reflectors",), lambda: _reflectors_of(world.static_solids, h_min))
    parts = [static]
    if world.moving_solids:
        parts.append(_reflectors_of([s.at(t_s) for s in world.moving_solids], h_min))
    faces, fn, verts, vn, circ = (np.concatenate([p[i] for p in parts]) for i in range(5))
    if near is not None:
        x, y, r = near
        if len(faces):
            # distance from the point to each face segment
            a, b = faces[:, 0], faces[:, 1]
            ab = b - a
            u = np.clip(((np.array([x, y]) - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
            d = np.hypot(*(a + u[:, None] * ab - (x, y)).T)
            keep = d <= r
            faces, fn = faces[keep], fn[keep]
        if len(verts):
            keep = np.hypot(verts[:, 0] - x, verts[:, 1] - y) <= r
            verts, vn = verts[keep], vn[keep]
        if len(circ):
            circ = circ[np.hypot(circ[:, 0] - x, circ[:, 1] - y) - circ[:, 2] <= r]
    return faces, fn, verts, vn, circ


_TRANSDUCERS: dict = {}


def transducers_world(pose: Pose2D, spec: VehicleSpec) -> np.ndarray:
    """(20, 3) transducer positions and axis angles in the world frame."""
    # the truck-frame poses are fixed by the spec (a frozen model): computed once per spec
    hit = _TRANSDUCERS.get(id(spec))
    if hit is None or hit[0] is not spec:
        hit = _TRANSDUCERS[id(spec)] = (spec, np.asarray(sig.transducer_poses(spec), float))
    tp = hit[1]
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    x = pose.x_m + c * tp[:, 0] - s * tp[:, 1]
    y = pose.y_m + s * tp[:, 0] + c * tp[:, 1]
    return np.stack([x, y, tp[:, 2] + pose.theta_rad], axis=1)


def _segments_cross(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Proper intersection of segments p-q (N, 2) with a-b (W, 2): (N, W) bool."""

    def orient(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

    P, Q = p[:, None, :], q[:, None, :]
    A, B = a[None, :, :], b[None, :, :]
    d1, d2 = orient(A, B, P), orient(A, B, Q)
    d3, d4 = orient(P, Q, A), orient(P, Q, B)
    return (d1 * d2 < -1e-12) & (d3 * d4 < -1e-12)


def _seg_hits_circle(p: np.ndarray, q: np.ndarray, circ: np.ndarray, shrink: float = 0.999) -> np.ndarray:
    """Does segment p-q (N, 2) pass through circle (M, 3) (shrunk slightly so glints on the circle
    itself do not block their own paths)? (N, M) bool."""
    d = (q - p)[:, None, :]
    f = p[:, None, :] - circ[None, :, :2]
    a = np.maximum((d * d).sum(-1), 1e-18)
    t = np.clip(-(f * d).sum(-1) / a, 0.0, 1.0)
    closest = f + t[..., None] * d
    return (closest**2).sum(-1) < (circ[None, :, 2] * shrink) ** 2


def sonar_arrivals(world: World, pose: Pose2D | tuple, t_s: float = 0.0, spec: VehicleSpec | None = None, signal_config=None) -> list[sig.EchoArrival]:
    """Every echo of one sweep at ``pose``: one :class:`~forkpilot.sonar.signal.EchoArrival`
    per (emitter, receiver, reflector) path within the listening time, strongest
    ``sonar.max_paths`` per pair."""
    pose = pose if isinstance(pose, Pose2D) else Pose2D(*map(float, pose))
    spec = spec or default_spec()
    scfg = world.config.sonar
    so = spec.sensors.sonar
    c = sig.speed_of_sound_mps(scfg.temperature_c)
    max_len = scfg.duration_s * c
    tw = transducers_world(pose, spec)
    n_ch = len(tw)
    emit = np.array(sig.emitter_channels(n_ch, signal_config), dtype=int)
    E, ae = tw[emit, :2], tw[emit, 2]
    R, ar = tw[:, :2], tw[:, 2]
    reach = max_len / 2 + float(np.max(np.hypot(*(tw[:, :2] - (pose.x_m, pose.y_m)).T)))
    faces, fn, verts, vn, circ = reflectors(world, t_s, (pose.x_m, pose.y_m, reach))
    r0 = scfg.reference_range_m
    alpha = scfg.absorption_db_per_m
    half = so.beam_half_angle_rad
    cand = []  # (emitter idx, receiver idx, L, amp, legs p->q twice, kind index)

    def beam(dirs, axes):
        ang = np.arctan2(dirs[..., 1], dirs[..., 0]) - axes
        return piston_directivity(ang, half)

    def absorb(L):
        return 10.0 ** (-alpha * (L - 2 * r0) / 20.0)

    # ---- walls by image sources: arrays (Ne, Nr, W)
    if len(faces):
        p1, p2 = faces[:, 0], faces[:, 1]
        de = ((E[:, None, :] - p1[None]) * fn[None]).sum(-1)  # (Ne, W)
        dr = ((R[:, None, :] - p1[None]) * fn[None]).sum(-1)  # (Nr, W)
        img = E[:, None, :] - 2 * de[..., None] * fn[None]  # (Ne, W, 2)
        I = img[:, None, :, :]  # (Ne, 1, W, 2)
        Rr = R[None, :, None, :]
        seg = Rr - I
        denom = (seg * fn[None, None]).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = ((p1[None, None] - I) * fn[None, None]).sum(-1) / denom
        Q = I + lam[..., None] * seg
        ev = p2 - p1
        mu = ((Q - p1[None, None]) * ev[None, None]).sum(-1) / (ev * ev).sum(-1)[None, None]
        ok = (de[:, None, :] > 1e-6) & (dr[None, :, :] > 1e-6) & (mu >= 0) & (mu <= 1) & np.isfinite(lam)
        L = np.linalg.norm(seg, axis=-1)
        ok &= L < max_len
        if np.any(ok):
            ie, ir, iw = np.nonzero(ok)
            q = Q[ie, ir, iw]
            Lk = L[ie, ir, iw]
            amp = scfg.wall_reflectivity * (2 * r0 / Lk) * absorb(Lk) * beam(q - E[ie], ae[ie]) * beam(q - R[ir], ar[ir])
            cand.append((ie, ir, Lk, amp, q, iw))
    # ---- convex vertices as point reflectors
    if len(verts):
        dE = E[:, None, :] - verts[None]  # (Ne, K, 2)
        dR = R[:, None, :] - verts[None]
        visE = ((dE[:, :, None, :] * vn[None]).sum(-1) > 0).any(-1)  # (Ne, K)
        visR = ((dR[:, :, None, :] * vn[None]).sum(-1) > 0).any(-1)
        l1 = np.linalg.norm(dE, axis=-1)
        l2 = np.linalg.norm(dR, axis=-1)
        L = l1[:, None, :] + l2[None, :, :]
        ok = visE[:, None, :] & visR[None, :, :] & (L < max_len)
        if np.any(ok):
            ie, ir, iv = np.nonzero(ok)
            v = verts[iv]
            Lk = L[ie, ir, iv]
            amp = scfg.edge_coefficient * (r0 * r0 / (l1[ie, iv] * l2[ir, iv])) * absorb(Lk) * beam(v - E[ie], ae[ie]) * beam(v - R[ir], ar[ir])
            cand.append((ie, ir, Lk, amp, v, np.full(len(ie), -1)))
    # ---- cylinders: glint towards the midpoint of emitter and receiver
    if len(circ):
        M = 0.5 * (E[:, None, :] + R[None, :, :])  # (Ne, Nr, 2)
        to = M[:, :, None, :] - circ[None, None, :, :2]
        dist = np.linalg.norm(to, axis=-1)
        Q = circ[None, None, :, :2] + circ[None, None, :, 2:3] * to / np.maximum(dist[..., None], 1e-9)
        l1 = np.linalg.norm(Q - E[:, None, None, :], axis=-1)
        l2 = np.linalg.norm(Q - R[None, :, None, :], axis=-1)
        L = l1 + l2
        ok = (dist > circ[None, None, :, 2]) & (L < max_len)
        if np.any(ok):
            ie, ir, ic = np.nonzero(ok)
            q = Q[ie, ir, ic]
            Lk = L[ie, ir, ic]
            a = circ[ic, 2]
            amp = scfg.cylinder_coefficient * np.minimum(1.0, np.sqrt(a / (0.5 * Lk))) * (2 * r0 / Lk) * absorb(Lk)
            amp = amp * beam(q - E[ie], ae[ie]) * beam(q - R[ir], ar[ir])
            cand.append((ie, ir, Lk, amp, q, np.full(len(ie), -2)))
    if not cand:
        return []
    ie = np.concatenate([x[0] for x in cand])
    ir = np.concatenate([x[1] for x in cand])
    L = np.concatenate([x[2] for x in cand])
    amp = np.concatenate([x[3] for x in cand])
    q = np.concatenate([x[4] for x in cand])
    own = np.concatenate([x[5] for x in cand])
    keep = amp > 1e-4
    ie, ir, L, amp, q, own = ie[keep], ir[keep], L[keep], amp[keep], q[keep], own[keep]
    # occlusion: both legs clear of every face (but the reflecting one) and every cylinder
    if len(ie) and len(faces):
        # pull the reflection point back a hair towards each transducer so its own face/vertex is not hit
        for side in ("emitter", "receiver"):
            leg = E[ie] if side == "emitter" else R[ir]
            qq = q + 1e-4 * (leg - q) / np.maximum(np.linalg.norm(leg - q, axis=1, keepdims=True), 1e-12)
            blocked = _segments_cross(leg, qq, faces[:, 0], faces[:, 1])
            if np.any(own >= 0):
                rows = np.flatnonzero(own >= 0)
                blocked[rows, own[rows]] = False
            clear = ~blocked.any(axis=1)
            ie, ir, L, amp, q, own = ie[clear], ir[clear], L[clear], amp[clear], q[clear], own[clear]
            if not len(ie):
                break
    if len(ie) and len(circ):
        for side in ("emitter", "receiver"):
            leg = E[ie] if side == "emitter" else R[ir]
            clear = ~_seg_hits_circle(leg, q, circ).any(axis=1)
            ie, ir, L, amp, q, own = ie[clear], ir[clear], L[clear], amp[clear], q[clear], own[clear]
    # strongest max_paths per pair
    order = np.lexsort((-amp, ir, ie))
    out: list[sig.EchoArrival] = []
    last, count = None, 0
    for k in order:
        key = (ie[k], ir[k])
        count = count + 1 if key == last else 1
        last = key
        if count <= scfg.max_paths:
            out.append(sig.EchoArrival(channel=int(ir[k]), tof_s=float(L[k] / c), amplitude=float(amp[k]), emitter=int(emit[ie[k]])))
    return out


class SweepSynthesizer:
    """Fast, equivalent form of :func:`forkpilot.sonar.signal.synthesize_sweep` for a fixed
    channel count and duration (see the module docstring)."""

    PHASES = 64

    def __init__(self, n_channels: int, duration_s: float, config=None, noise_rms: float | None = None, noise_bank_samples: int = 1 << 22):
        cfg = config or sig.SonarSignalConfig.default()
        self.cfg = cfg
        self.n_channels = n_channels
        self.n = int(round(duration_s * cfg.fs_hz))
        self.duration_s = duration_s
        self.noise_rms = cfg.noise_rms if noise_rms is None else float(noise_rms)
        self.ringing = sig.synthesize_sweep([], n_channels, duration_s, np.random.default_rng(0), cfg, noise_rms=0.0, ringing=True).astype(np.float32)
        self.templates = []
        for i in range(len(cfg.codes)):
            tpl = np.asarray(sig.echo_template(i, cfg), dtype=float)
            m = len(tpl) + 2
            nfft = 1 << int(math.ceil(math.log2(2 * m)))
            spec = np.fft.rfft(tpl, nfft)
            f = np.fft.rfftfreq(nfft)
            bank = np.stack([np.fft.irfft(spec * np.exp(-2j * np.pi * f * (k / self.PHASES)), nfft)[:m] for k in range(self.PHASES + 1)]).astype(np.float32)
            self.templates.append(bank)
        self.noise_bank_samples = max(int(noise_bank_samples), 4 * self.n)
        self._bank: np.ndarray | None = None
        self._prev_offsets: np.ndarray | None = None
        self._delays: dict[int, float] = {}

    def prime_noise(self, rng: np.random.Generator) -> None:
        """Draw the noise bank now (otherwise on the first sweep; ~50 ms for 2^22 samples)."""
        if self._bank is None and self.noise_rms > 0:
            n, big = self.n, self.noise_bank_samples
            bank = np.empty(big + n, np.float32)
            bank[:big] = rng.standard_normal(big, dtype=np.float32)
            bank[big:] = bank[:n]  # the wrap-around of the circle, so every window is one slice
            self._bank = bank

    def _add_noise(self, base: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``base`` plus white Gaussian noise of ``noise_rms`` from a circular bank drawn once from ``rng``
        (fresh draws cost ~4 ms a sweep). Every channel reads its own window at an independent
        random offset, never overlapping that channel's window of the previous sweep, so no
        channel repeats noise from one sweep to the next; other windows share samples only by
        chance (about 2n/L of a window in expectation, ~0.8 % with the default bank of 2^22)."""
        n, big = self.n, self.noise_bank_samples
        self.prime_noise(rng)
        if self._prev_offsets is None:
            off = rng.integers(0, big, size=self.n_channels)
        else:
            # a start in [prev + n, prev + big - n] (mod big): disjoint from the previous window
            off = (self._prev_offsets + n + rng.integers(0, big - 2 * n + 1, size=self.n_channels)) % big
        self._prev_offsets = off
        k = float(self.noise_rms)
        bank = self._bank
        out = np.empty_like(base)
        for ch, o in enumerate(off.tolist()):
            cv2.scaleAdd(bank[o : o + n], k, base[ch], dst=out[ch])  # base + noise, no temporary
        return out

    def _delay(self, emitter: int) -> float:
        """Firing delay of an emitter after the sweep start (the sonar room's staggered firing)."""
        d = self._delays.get(emitter)
        if d is None:
            fn = getattr(sig, "emitter_delay_s", None)
            d = self._delays[emitter] = float(fn(emitter, self.cfg)) if fn is not None else 0.0
        return d

    def synthesize(self, arrivals, rng: np.random.Generator) -> np.ndarray:
        cfg = self.cfg
        # ringing plus noise in one pass per channel (the noise windows are drawn first; the
        # echoes are added after)
        out = self._add_noise(self.ringing, rng) if self.noise_rms > 0 else self.ringing.copy()
        n = self.n
        fs = cfg.fs_hz
        for a in arrivals:
            if not (0.0 <= a.tof_s < self.duration_s) or a.amplitude == 0.0:
                continue
            em = sig.own_emitter(a.channel, cfg) if a.emitter < 0 else a.emitter
            bank = self.templates[sig.code_index(em, cfg)]
            t_arr = a.tof_s + self._delay(em)
            if t_arr >= self.duration_s:
                continue
            pos = t_arr * fs
            n0 = int(math.floor(pos))
            k = int(round((pos - n0) * self.PHASES))
            tpl = bank[k]
            m = min(len(tpl), n - n0)
            if m > 0:
                out[a.channel, n0 : n0 + m] += np.float32(a.amplitude) * tpl[:m]
        if cfg.clip_level is not None:
            np.clip(out, -cfg.clip_level, cfg.clip_level, out=out)
        return out
