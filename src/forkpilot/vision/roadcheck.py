"""The road-edge check of the vision node: a verge estimate is trusted only while it is consistent
with being the edge of the road the truck drives on.

Two tests, both on the flat ground plane through the camera mount:

- *The verge passes beside the truck.* The truck drives on the road, so the verge it follows lies
  at least half the truck's width to the side of its axis at the nearest look-ahead
  (``clearance_at_m``, on the verge's side). A verge nearer than that, or on the other side, runs
  under the truck: either the estimate follows another edge (a shadow boundary sweeping across
  the road, a lane line seen across) or the truck is already heading over the verge. In both
  cases following it is wrong; stopping is safe.
- *The road implied by a held verge has a plausible width.* While the verge is held beyond the
  image border (or coasted) it is a prediction, not a measurement. The road it implies lies on
  the road side of it; in a window row where the ego road component ends before the opposite
  image border, that end is the road's other edge, and the ground distance between the two
  edges is the road's width there. When at least ``width_rows`` rows measure a width below
  ``min_road_width_m`` the prediction contradicts the frame: the truck has drifted towards the
  opposite verge while the held verge stayed where it was.

Interpretation: the paper tracks the verge in the image alone and does not say when an estimate
stops being the road's edge; these tests use only the frame's own segmentation, the camera mount
and the truck's width, and a failed test ends the track (the next frame re-initialises).
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.vehicle.mounts import pixel_to_ground
from forkpilot.vehicle.spec import CameraMount
from forkpilot.vision.config import RoadCheckConfig
from forkpilot.vision.ground import lateral_heading, working_mount
from forkpilot.vision.pipeline import GRID_COLS, ROW_CENTRES, WIN

#: prefixes of the tracker's reasons for a valid verge that is a prediction, not a measurement
PREDICTED_REASONS = ("verge beyond the image border", "coasting")


def road_widths_m(coeffs: tuple[float, float, float], windows: np.ndarray, side: str, mount: CameraMount) -> np.ndarray:
    """Per window row (12,), the ground width [m] of the road between the verge and the far end of
    the ego road component on the road side of it; inf where that component reaches the opposite
    image border (the width is at least what is visible), NaN where the row has no road on the road
    side of the verge."""
    a, b, c = coeffs
    xv = a * ROW_CENTRES * ROW_CENTRES + b * ROW_CENTRES + c
    centres = WIN * np.arange(GRID_COLS) + (WIN - 1) / 2.0
    m = working_mount(mount)
    out = np.full(len(ROW_CENTRES), np.nan)
    for i, (y, x) in enumerate(zip(ROW_CENTRES, xv)):
        if not math.isfinite(x):
            continue
        road_side = centres < x if side == "right" else centres > x
        cols = np.nonzero(windows[i] & road_side)[0]
        if not len(cols):
            continue
        if side == "right":
            j = int(cols.min())
            if j == 0:
                out[i] = math.inf
                continue
            x_edge = WIN * j - 0.5
        else:
            j = int(cols.max())
            if j == GRID_COLS - 1:
                out[i] = math.inf
                continue
            x_edge = WIN * (j + 1) - 0.5
        g = pixel_to_ground(m, np.array([[x_edge, y], [x, y]]))
        if np.isfinite(g).all():
            out[i] = float(np.hypot(*(g[0] - g[1])))
    return out


def road_edge_problem(
    coeffs: tuple[float, float, float], windows: np.ndarray, side: str, mount: CameraMount, cfg: RoadCheckConfig, predicted: bool,
    polyline: np.ndarray | None = None,
) -> str | None:
    """Why the verge ``coeffs`` (320x240 working image) is not the road's edge, or None.
    ``windows`` is the frame's ego road component (12, 32), ``predicted`` whether the estimate is a
    prediction (held beyond the border or coasted) rather than a measurement."""
    (y_near,), _ = lateral_heading(coeffs, mount, (cfg.clearance_at_m,), polyline)
    beside = -y_near if side == "right" else y_near  # distance to the verge's side of the axis
    if math.isfinite(beside) and beside < cfg.clearance_m:
        return f"verge runs under the truck ({beside:+.2f} m beside its axis at {cfg.clearance_at_m:g} m, below {cfg.clearance_m:g} m)"
    if predicted and cfg.min_road_width_m > 0:
        w = road_widths_m(coeffs, windows, side, mount)
        narrow = np.isfinite(w) & (w < cfg.min_road_width_m)
        if int(narrow.sum()) >= cfg.width_rows:
            return f"held verge implies a road {float(np.median(w[narrow])):.1f} m wide on {int(narrow.sum())} rows (below {cfg.min_road_width_m:g} m)"
    return None





class VergeMemory:
    """Where the verge was seen: the recent measured verges, each the curve the node reported
    sampled on the ground over the node's look-ahead span, with the odometry pose it was seen
    from, kept for the last ``memory_m`` of travel (at most ``memory_frames`` frames).

    Interpretation (re-acquisition): the verge is fixed in the world, so a verge found again after
    the track was lost must lie where the truck saw it, moved by the dead reckoning (0.2 m and 1°
    of drift over 15 m on the random roads). A re-initialisation starts from the road prior, the
    bottom-centre windows; when the truck faces the verge at a steep angle (returning from a skirt)
    that seed straddles the verge, the "road" class is half the verge's material, and the verge
    found lies out in that material, beside the truck and clear of the clearance test. Such a
    verge contradicts the memory by metres; the true verge found again agrees with it.

    A remembered frame judges only the stretch it saw: a point is *covered* by a frame when it lies
    inside that frame's look-ahead span (x forward of the frame's pose, whatever its side), and
    its offset from the frame is its distance to that frame's verge curve. The memory's offset of
    a point is the median over the older half of the frames covering it: a few frames on a wrong
    edge do not decide, and an estimate that slides off the verge a little every frame is compared
    with what was seen metres of travel before, not with its own last frames. Only measured verges that passed the road-edge check are remembered (never a held or
    coasted prediction), and not one whose covered points stray farther than ``memory_tol_m``
    (median) from the memory: a verge fixed in the world stays where it was, so an estimate sliding or
    jumping off it (onto a shadow's boundary, an obstacle's flank) is not taken for it, and neither
    is the rest of that track."""

    def __init__(self, cfg: RoadCheckConfig, span_m: tuple[float, float], side: str = "right") -> None:
        self.cfg = cfg
        self.span_m = span_m
        self._outward = -1.0 if side == "right" else 1.0  # the verge's outer side: right of a right verge
        # (odometry distance [m], pose (x, y, θ), (N, 2) truck-frame ground samples of the verge)
        self._frames: list[tuple[float, tuple[float, float, float], np.ndarray]] = []
        self._straying = False  # the current track has left the remembered verge
        self._stack = None  # (version, padded arrays of the frames): _stacked
        self._version = 0  # bumped whenever the frames change
        # (F, S, 2) samples and (F, 5) x, y, θ, cos θ, sin θ of the frames, kept in step with them
        # while every frame has the same S samples (None: rebuilt from the frames when needed)
        self._inc: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def enabled(self) -> bool:
        return self.cfg.memory_m > 0

    def __len__(self) -> int:
        return len(self._frames)

    @staticmethod
    def world_points(ground_truck: np.ndarray, pose) -> np.ndarray:
        """(N, 2) world points [m] of truck-frame ground points (x forward, y left) seen from
        ``pose`` (Pose2D of P); non-finite points are dropped."""
        g = np.asarray(ground_truck, dtype=float).reshape(-1, 2)
        g = g[np.isfinite(g).all(axis=1)]
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        return np.stack([pose.x_m + c * g[:, 0] - s * g[:, 1], pose.y_m + s * g[:, 0] + c * g[:, 1]], axis=1)

    def prune(self, distance_m: float) -> None:
        """Forget the frames seen more than ``memory_m`` of travel before odometry distance
        ``distance_m``; an emptied memory trusts the track again."""
        keep_from = float(distance_m) - self.cfg.memory_m
        popped = 0
        while self._frames and (self._frames[0][0] < keep_from or len(self._frames) > self.cfg.memory_frames):
            self._frames.pop(0)
            self._version += 1
            popped += 1
        if popped and self._inc is not None:
            self._inc = (self._inc[0][popped:], self._inc[1][popped:]) if self._frames else None
        if not self._frames:
            self._straying = False

    def resume(self) -> None:
        """A re-initialised verge agreed with the memory: the track is remembered again."""
        self._straying = False

    def suspend(self) -> None:
        """A re-initialised verge was accepted without the memory confirming it: the track is
        followed but not remembered (:meth:`judge`)."""
        self._straying = True

    def judge(self, world_pts: np.ndarray) -> tuple[str | None, bool]:
        """A re-initialised verge (its world points) against the memory: (why it is refused or
        None, whether the memory confirms it).

        Interpretation (confirmation): a re-initialisation that is not refused is not therefore the
        verge. One found inside the remembered verge, or where the memory saw too little of it to
        refuse it (fewer than ``reacquire_points`` covered samples), may be an obstacle's flank,
        static in the world like a verge. At the first skirt of ``obstacles`` two such
        re-initialisations (2.3 m and 1.1-1.8 m inside the true verge, 2 samples covered) were
        taken in as the verge; from then on the memory refused the true verge found again as
        1.1-2.0 m "outside" and the truck stopped for good at 28.2 m. So a re-initialisation resumes
        remembering only when its covered samples lie within ``memory_tol_m`` of the memory
        (median; the rule a measured verge is remembered by), or when none is covered (ground the
        memory never saw: nothing speaks against it, and a memory that stopped learning there would
        not cover the next departure, random:25). Any other accepted one is followed but its track
        is not remembered, until a re-initialisation is confirmed or the memory runs empty."""
        problem = self.contradiction(world_pts)
        if problem is not None:
            return problem, False
        d = self.offsets_m(world_pts)
        d = d[np.isfinite(d)]
        return None, bool(len(d) == 0 or float(np.median(d)) <= self.cfg.memory_tol_m)

    def add(self, distance_m: float, ground_truck: np.ndarray, pose) -> bool:
        """Remember the verge ``ground_truck`` (truck-frame samples) seen from ``pose`` at odometry
        distance ``distance_m``, unless it strays from the memory (class docstring). Once a verge
        has strayed, nothing more of that track is remembered: the estimate that slid off the
        verge would otherwise be taken in again as soon as the truck has driven past the
        remembered stretch. The next re-initialisation that the memory accepts (:meth:`resume`)
        or the memory running empty ends that. Returns whether the verge was remembered."""
        g = np.asarray(ground_truck, dtype=float).reshape(-1, 2)
        g = g[np.isfinite(g).all(axis=1)]
        if not self.enabled or len(g) < 2 or self._straying:
            return False
        d = self.offsets_m(self.world_points(g, pose))
        d = d[np.isfinite(d)]
        if len(d) >= self.cfg.reacquire_points and float(np.median(d)) > self.cfg.memory_tol_m:
            self._straying = True
            return False
        self._frames.append((float(distance_m), (pose.x_m, pose.y_m, pose.theta_rad), g))
        self._version += 1
        # math's cos/sin, as the frame-at-a-time form had (numpy's may differ in the last bit)
        row = np.array([[pose.x_m, pose.y_m, pose.theta_rad, math.cos(pose.theta_rad), math.sin(pose.theta_rad)]], dtype=float)
        if len(self._frames) == 1:
            self._inc = (g[None].copy(), row)
        elif self._inc is not None and self._inc[0].shape[1] == len(g):
            self._inc = (np.concatenate([self._inc[0], g[None]]), np.concatenate([self._inc[1], row]))
        else:
            self._inc = None
        self.prune(distance_m)
        return True

    def _stacked(self):
        """The remembered frames as padded arrays, rebuilt only when the frames changed: poses
        (F, 3) and, per frame, its segments' starts ``a`` and directions ``ab`` (F, M, 2), their
        squared lengths (F, M) and which are real (F, M; a frame with fewer samples is padded)."""
        key = self._version
        if self._stack is not None and self._stack[0] == key:
            return self._stack[1]
        if self._inc is not None and len(self._inc[0]) == len(self._frames):
            # the usual case: every frame sampled the whole look-ahead span, stacked as they came
            g_all, rows = self._inc
            a, ab = g_all[:, :-1], g_all[:, 1:] - g_all[:, :-1]
            real = np.ones(a.shape[:2], dtype=bool)
        else:
            # frames of different sizes: padded (the padding is never nearest, ``real`` is False)
            m, n = max(len(g) for _, _, g in self._frames) - 1, len(self._frames)
            a = np.zeros((n, m, 2))
            ab = np.zeros((n, m, 2))
            real = np.zeros((n, m), dtype=bool)
            for f, (_, _, g) in enumerate(self._frames):
                k = len(g) - 1
                a[f, :k] = g[:-1]
                ab[f, :k] = g[1:] - g[:-1]
                real[f, :k] = True
            # math's cos/sin, as the frame-at-a-time form had (numpy's may differ in the last bit)
            rows = np.array([(x, y, th, math.cos(th), math.sin(th)) for _, (x, y, th), _ in self._frames], dtype=float)
        L2 = np.maximum((ab * ab).sum(axis=2), 1e-12)
        stack = (rows[:, :3], rows[:, 3:5], a, ab, L2, real)
        self._stack = (key, stack)
        return stack

    def offsets_m(self, world_pts: np.ndarray, signed: bool = False) -> np.ndarray:
        """Per world point (N,), the median over the older half of the remembered frames that saw
        its ground of its distance [m] to that frame's verge curve (NaN where no frame saw it);
        ``signed``: positive on the verge's outer side (away from the road), negative inside.

        All frames at once on padded arrays (the node calls this every frame, over up to
        ``memory_frames`` frames); element for element the same operations as one frame at a time
        (``tests/vision/test_reacquire.py`` keeps that form as the reference)."""
        q = np.asarray(world_pts, dtype=float).reshape(-1, 2)
        out = np.full(len(q), np.nan)
        if not self._frames or not len(q):
            return out
        lo, hi = self.span_m
        poses, cs, a, ab, L2, real = self._stacked()
        c, s = cs[:, 0:1], cs[:, 1:2]
        dx, dy = q[None, :, 0] - poses[:, 0:1], q[None, :, 1] - poses[:, 1:2]
        xq, yq = c * dx + s * dy, -s * dx + c * dy  # (F, N): the queries in each frame's truck coordinates
        seen = (xq >= lo) & (xq <= hi)
        # only the (frame, point) pairs a frame saw: a frame sees a few metres of the road, so of a
        # 20 m memory about a fifth of the frames see any given point
        fi, pi = np.nonzero(seen)
        pq = np.stack([xq[fi, pi], yq[fi, pi]], axis=1)  # (P, 2)
        af, abf, rf = a[fi], ab[fi], real[fi]  # (P, M, 2), (P, M, 2), (P, M)
        t = np.clip(((pq[:, None, :] - af) * abf).sum(axis=2) / L2[fi], 0.0, 1.0)
        near = af + t[..., None] * abf
        dist = np.sqrt(((pq[:, None, :] - near) ** 2).sum(axis=2))  # (P, M)
        dist = np.where(rf, dist, np.inf)
        k = dist.argmin(axis=1)
        rows = np.arange(len(pq))
        best_p = dist[rows, k]
        if signed:
            # the side of the nearest segment (samples run forward, so left of it is +y)
            aq = pq - af[rows, k]
            cross = abf[rows, k, 0] * aq[:, 1] - abf[rows, k, 1] * aq[:, 0]
            best_p = np.where(cross * self._outward >= 0.0, best_p, -best_p)
        best = np.full(seen.shape, np.inf)
        best[fi, pi] = best_p
        # per point, the median of the older half of the frames that saw it (frames run oldest
        # first): the first ceil(n/2) of its n seen frames, sorted; the middle one, or the mean of
        # the middle two as numpy's median takes it
        n = seen.sum(axis=0)
        half = (n + 1) // 2
        older = seen & (np.cumsum(seen, axis=0) <= half[None, :])
        vals = np.sort(np.where(older, best, np.inf), axis=0)
        cols = np.nonzero(n > 0)[0]
        h = half[cols]
        lo_v = vals[(h - 1) // 2, cols]
        hi_v = vals[h // 2, cols]
        out[cols] = np.where(h % 2 == 1, lo_v, (lo_v + hi_v) / 2.0)
        return out

    def contradiction(self, world_pts: np.ndarray) -> str | None:
        """Why a re-acquired verge (its world points) is not the verge remembered, or None: at
        least ``reacquire_points`` of its points are covered by the memory and one of them lies
        farther than ``reacquire_tol_m`` beyond it, on the verge's outer side (the near end
        matters: a re-initialised quadratic can meet the true verge far ahead and swing metres
        away from it at the nearest look-ahead).

        Interpretation (one side): a verge found outside the remembered one puts the path the
        truck follows, ``offset_m`` inside it, off the road (random:25, 30, 47); one found inside
        it (an obstacle's flank during a skirt) keeps the path on the road, and the clearance test
        ends it when it comes under the truck. Refusing those as well turned skirts into
        vision-loss stops (random:49: 5 s of refusals at an obstacle's flank 2.1 m inside). Inside
        it is refused only beyond ``reacquire_inward_m``: with the path 1.5 m inside the verge and
        half the truck's width (0.55 m), a verge 2.45 m inside the true one on the narrowest road
        of the site (4.5 m) already puts the truck's side on the opposite edge (and a line found
        across the road is metres inside at 6-8 m). Measured, that bound was not safe: with
        ``reacquire_inward_m`` = 2 the 120 s campaign had 33 vision-loss stops instead of 36 but
        random:10 left the road by 21.9 m, so the shipped value is 1 m, both sides alike."""
        if not self.enabled:
            return None
        d = self.offsets_m(world_pts, signed=True)
        d = d[np.isfinite(d)]
        if len(d) < self.cfg.reacquire_points:
            return None
        worst = float(d.max())
        if worst > self.cfg.reacquire_tol_m:
            return f"re-acquired verge lies up to {worst:.1f} m outside where the verge was seen (dead-reckoned, {len(d)} points covered; above {self.cfg.reacquire_tol_m:g} m)"
        inside = -float(d.min())
        if inside > self.cfg.reacquire_inward_m:
            return f"re-acquired verge lies up to {inside:.1f} m inside where the verge was seen (dead-reckoned, {len(d)} points covered; above {self.cfg.reacquire_inward_m:g} m)"
        return None
