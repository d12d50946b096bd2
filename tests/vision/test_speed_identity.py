"""The faster per-frame forms of the enhanced method against the forms they replaced, kept here as
references: each must give bit-identical results (docs/vision.md, Speed)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vision.pipeline import GRID_ROWS, WIDTH, VergeTracker, ZoneFeatures, _assemble
from forkpilot.vision.synth import RoadScene, render


def _reference_band(zf: ZoneFeatures, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The former ZoneFeatures.band: gather the band means, then assemble the features."""
    rgb, ratio = zf._bands()
    return _assemble(rgb[rows[:, None], cols], ratio[rows[:, None], cols], zf._names, zf.features)


def _reference_edge_snap(tracker: VergeTracker, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The former VergeTracker._edge_snap, computed for every row (np.clip for the border), on the
    band sums of an 8-bit zone (integers, so the float64 running sums are exact; on the float32
    band means their rounding broke exact ties between steps one way or the other)."""
    s_max = int(tracker.method.edge_snap_px)
    h = 3
    span = np.round(s_max * (1.0 + 2.0 * rows / (GRID_ROWS - 1)) / 3.0).astype(int)
    start = np.round(x + 0.5).astype(int) - span
    offs = np.arange(-h, s_max + 4 + h)
    cols = np.clip(start[:, None] + offs[None, :], 0, WIDTH - 1)
    sums = tracker._zf.band_rgb_sums().astype(float)
    prof = sums[rows[:, None], (WIDTH - 1) - cols if tracker._mirrored else cols]
    c = np.cumsum(np.concatenate([np.zeros((len(rows), 1, 3)), prof], axis=1), axis=1)
    b = np.arange(h, len(offs) - h + 1)
    mag = np.abs((c[:, b + h] - c[:, b]) - (c[:, b] - c[:, b - h])).sum(axis=-1) / h
    inside = (b - h)[None, :] <= (span + 4)[:, None]
    mag = np.where(inside, mag, 0.0)
    strong = mag >= tracker.method.edge_snap_rel * mag.max(axis=1, keepdims=True)
    k = strong.argmax(axis=1)
    idx = np.arange(len(b))[None, :]
    after = idx >= k[:, None]
    run = np.cumprod(np.where(after, strong, True), axis=1).astype(bool) & after
    k = np.where(run, mag, -1.0).argmax(axis=1)
    return (cols[np.arange(len(rows)), b[k]] - 0.5).astype(float)


def _frames(rng, n):
    for k in range(n):
        scene = RoadScene(width_m=3.5, offset_m=0.3 * np.sin(0.8 * k), curvature_1pm=0.02 * np.cos(0.5 * k), shadow=[None, (2.0, 4.0)][k % 2], shadow_gain=0.5, noise=10.0)
        yield render(scene, rng)[0]


@pytest.mark.parametrize("paint", [(0, 0.0), (7, 60.0)])
def test_band_gather_equals_the_assembled_gather(paint, rng):
    features = ("r", "p", "rn", "grad")
    for rgb in _frames(rng, 3):
        zone = rgb[120:].astype(np.float32) + rng.uniform(0.0, 1.0, (120, 320, 3)).astype(np.float32)  # non-integer levels, as a scaled zone has
        zf = ZoneFeatures(zone, features, paint=paint)
        rows = rng.integers(0, GRID_ROWS, 7)
        cols = rng.integers(0, WIDTH, (7, 20))
        ref = _reference_band(zf, rows, cols)
        got = zf.band(rows, cols)
        assert got.shape == ref.shape and got.dtype == ref.dtype
        assert np.array_equal(got, ref)
        assert np.array_equal(zf.band(rows[::-1], cols[::-1]), ref[::-1])  # a second gather from the cache


@pytest.mark.parametrize("side", ["left", "right"])
def test_edge_snap_table_equals_a_fresh_snap_of_every_row(side, rng):
    """The per-frame table of step strengths against the snap computed row by row from the band
    profile (the form before the table, and before the per-row memo)."""
    tracker = VergeTracker(side, "enhanced")
    checked = 0
    for rgb in _frames(rng, 6):
        tracker.process(rgb)  # sets the frame's pixels and builds its table while tracking
        for _ in range(4):
            rows = np.sort(rng.choice(GRID_ROWS, size=int(rng.integers(1, GRID_ROWS + 1)), replace=False))
            # points near the borders and beyond them too, where the step detector's columns are clipped
            x = rng.choice([rng.uniform(-80.0, WIDTH + 80.0), *rng.uniform(0, WIDTH, 3)], size=len(rows)) + 0.0
            ref = _reference_edge_snap(tracker, rows, x)
            assert np.array_equal(tracker._edge_snap(rows, x), ref)
            checked += len(rows)
    assert checked > 24


def _reference_ego_component(road: np.ndarray, prior: np.ndarray, fill_holes: bool) -> np.ndarray:
    """The former _ego_component: border hole labels found with np.unique."""
    import cv2

    n, labels = cv2.connectedComponents(road.astype(np.uint8), connectivity=4)
    if n <= 1:
        return np.zeros_like(road)
    counts = np.bincount(labels.ravel().take(prior), minlength=n)
    counts[0] = 0
    best = int(counts.argmax())
    if counts[best] == 0:
        bottom = np.bincount(labels[-3:].ravel(), minlength=n)
        bottom[0] = 0
        best = int(bottom.argmax())
        if bottom[best] == 0:
            return np.zeros_like(road)
    comp = labels == best
    if fill_holes:
        nh, holes = cv2.connectedComponents((~comp).astype(np.uint8), connectivity=4)
        if nh > 2:
            border = np.unique(np.concatenate([holes[0], holes[-1], holes[:, 0], holes[:, -1]]))
            inner = np.ones(nh, dtype=bool)
            inner[border] = False
            inner[0] = False
            comp = comp | inner[holes]
    return comp


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.2, 0.8), st.booleans())
def test_ego_component_equals_the_unique_form(seed, density, fill_holes):
    from forkpilot.vision.pipeline import _ego_component

    g = np.random.default_rng(seed)
    road = g.random((GRID_ROWS, 32)) < density
    prior = VergeTracker("left", "enhanced")._seed[0]
    got = _ego_component(road, prior, fill_holes)
    ref = _reference_ego_component(road, prior, fill_holes)
    assert got.dtype == ref.dtype and np.array_equal(got, ref)


class _ReferenceRivalTracker(VergeTracker):
    """The former _rival: the rival attempt always runs to the end."""

    def _rival(self, feats, band, tracked, saved):
        kept = (self.rls.theta, self.rls.P, self.rls.updates)
        self.rls.theta, self.rls.P, self.rls.updates = saved
        rival = self._attempt(feats, band, self._frame_prior(feats), tracking=True)
        if rival[3] is None and (len(rival[2][0]), -rival[4]) > (len(tracked[2][0]), -tracked[4]):
            return rival
        self.rls.theta, self.rls.P, self.rls.updates = kept
        return tracked


@pytest.mark.parametrize("side", ["left", "right"])
def test_rival_early_stop_gives_the_full_rivals_results(side):
    rng = np.random.default_rng(7)
    fast, ref = VergeTracker(side, "enhanced"), _ReferenceRivalTracker(side, "enhanced")
    stopped = 0
    candidates = fast._candidates

    def spy(*args, **kwargs):
        nonlocal stopped
        out = candidates(*args, **kwargs)
        stopped += out is None
        return out

    fast._candidates = spy
    for k in range(30):
        # clutter beside the road (shadows, noise) so that the two classifiers disagree
        scene = RoadScene(width_m=3.5, offset_m=0.4 * np.sin(0.9 * k), curvature_1pm=0.025 * np.cos(0.7 * k), shadow=[(4.0, 5.5), (2.0, 3.5), None, (3.0, 9.0)][k % 4], shadow_gain=0.35, noise=18.0)
        rgb = render(scene, rng)[0]
        a, b = fast.process(rgb), ref.process(rgb)
        assert a.reason == b.reason and np.array_equal(a.windows, b.windows)
        assert (a.verge is None) == (b.verge is None)
        if a.verge is not None:
            assert a.verge.coeffs == b.verge.coeffs and np.array_equal(a.verge.points, b.verge.points)
            assert a.verge.confidence == b.verge.confidence and a.verge.rows == b.verge.rows
        assert np.array_equal(fast.rls.theta, ref.rls.theta) and np.array_equal(fast.rls.P, ref.rls.P)
    assert stopped > 0  # the early stop was exercised


def test_texture_plane_equals_the_sum_of_absolute_sobels(rng):
    import cv2

    from forkpilot.vision.pipeline import _ratio_planes

    zone = rng.uniform(0.0, 255.0, (120, 320, 3)).astype(np.float32)
    _, planes, names = _ratio_planes(zone, ("r", "p", "rn", "grad"))
    s = cv2.transform(zone, np.ones((1, 3), np.float32))
    gx = cv2.Sobel(s, cv2.CV_32F, 1, 0, ksize=1, scale=1.0 / 765.0)
    gy = cv2.Sobel(s, cv2.CV_32F, 0, 1, ksize=1, scale=1.0 / 765.0)
    assert np.array_equal(planes[..., names.index("grad")], np.abs(gx) + np.abs(gy))
