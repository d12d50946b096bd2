"""The restructured per-frame path of the enhanced method (docs/vision.md, Speed, sixth round): the
row-sum features against float64 means and against the former area resizes, and the reused arrays
against fresh ones."""

import numpy as np
import pytest

from forkpilot.vision.paint import suppress_paint
from forkpilot.vision.pipeline import GRID_COLS, GRID_ROWS, WIDTH, Scratch, VergeTracker, ZoneFeatures, _area_mean, _assemble, _ratio_planes
from forkpilot.vision.synth import RoadScene, render

FEATURES = ("r", "g", "b", "p", "rn", "gn", "std", "grad")


def _zones(rng):
    zone = rng.integers(0, 256, (120, 320, 3)).astype(np.uint8)
    zone[:10, :40] = 0  # black pixels: ratios 0, not NaN
    zone[50:53, 100:200] = 250  # bright rows of paint width
    return zone, zone.astype(np.float32) * 0.9 + rng.uniform(0.0, 1.0, zone.shape).astype(np.float32)


def _reference_planes(zone: np.ndarray) -> dict[str, np.ndarray]:
    """Per-pixel float64 planes of every feature, written out from their definitions."""
    z = zone.astype(float)
    s = z.sum(axis=2)
    sd = np.maximum(s, 1.0)
    i = s / 765.0
    ip = np.pad(i, 1, mode="reflect")  # OpenCV's default border for the ksize=1 Sobel
    grad = np.abs(ip[1:-1, 2:] - ip[1:-1, :-2]) + np.abs(ip[2:, 1:-1] - ip[:-2, 1:-1])
    return {"r": z[..., 0] / 255, "g": z[..., 1] / 255, "b": z[..., 2] / 255, "p": z[..., 2] / 255 + z[..., 2] / sd,
            "rn": z[..., 0] / sd, "gn": z[..., 1] / sd, "i": i, "i2": i * i, "grad": grad}


def _reference_former(zone: np.ndarray, features) -> tuple[np.ndarray, np.ndarray]:
    """The former band path: area resizes of the RGB and ratio planes to the windows and the bands."""
    f, ratio, names = _ratio_planes(zone, features)
    windows = _assemble(_area_mean(f, (GRID_COLS, GRID_ROWS)), _area_mean(ratio, (GRID_COLS, GRID_ROWS)), names, features)
    bands = _assemble(_area_mean(f, (WIDTH, GRID_ROWS)), _area_mean(ratio, (WIDTH, GRID_ROWS)), names, features)
    return windows, bands


def test_row_sum_features_equal_float64_means(rng):
    for zone in _zones(rng):
        ref = _reference_planes(zone)
        win = lambda a: a.reshape(12, 10, 32, 10).mean(axis=(1, 3))  # noqa: E731
        band = lambda a: a.reshape(12, 10, 320).mean(axis=1)  # noqa: E731
        zf = ZoneFeatures(zone, FEATURES)
        std = np.sqrt(np.maximum(win(ref["i2"]) - win(ref["i"]) ** 2, 0.0))
        want = np.stack([win(ref[k]) for k in FEATURES[:6]] + [std, win(ref["grad"])], axis=-1)
        assert np.abs(zf.windows - want).max() < 2e-6
        rows = np.arange(GRID_ROWS)
        cols = np.tile(np.arange(WIDTH), (GRID_ROWS, 1))
        got = zf.band(rows, cols)
        for k, name in enumerate(FEATURES):
            if name != "std":
                assert np.abs(got[..., k] - band(ref[name])).max() < 2e-6, name
        assert np.allclose(zf.band_rgb(rows, cols), zone.astype(float).reshape(12, 10, 320, 3).mean(axis=1), rtol=1e-6, atol=1e-6)


def test_row_sum_features_match_the_former_area_resizes(rng):
    """Within float32 rounding of the former resizes (not bit for bit: the sums run in another order)."""
    for zone in _zones(rng):
        for features in (FEATURES, ("r", "p", "rn", "grad")):
            ref_w, ref_b = _reference_former(zone, features)
            zf = ZoneFeatures(zone, features)
            assert np.abs(zf.windows - ref_w).max() < 1e-6
            rows = np.arange(GRID_ROWS)
            assert np.abs(zf.band(rows, np.tile(np.arange(WIDTH), (GRID_ROWS, 1))) - ref_b).max() < 1e-6


def test_band_rgb_keeps_the_pixels_before_paint_suppression(rng):
    zone = _zones(rng)[0]
    zf = ZoneFeatures(zone, ("r", "p", "rn", "grad"), paint=(7, 60.0))
    rows, cols = np.array([5]), np.arange(100, 200)[None, :]
    raw = zone.astype(float).reshape(12, 10, 320, 3).mean(axis=1)
    assert np.allclose(zf.band_rgb(rows, cols), raw[5, 100:200], rtol=1e-6, atol=1e-6)
    painted = suppress_paint(zone, 7, 60.0).astype(float).reshape(12, 10, 320, 3).mean(axis=1)
    assert not np.allclose(painted[5, 100:200], raw[5, 100:200])  # the paint rows were changed ...
    assert np.abs(zf.band(rows, cols)[..., 0] - painted[5, 100:200, 0] / 255).max() < 2e-6  # ... and the features see that


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_suppress_paint_into_reused_arrays_equals_fresh_arrays(dtype, rng):
    scratch = Scratch()
    for zone in _zones(rng):
        z = zone.astype(dtype)
        fresh = suppress_paint(z, 7, 60.0)
        reused = suppress_paint(z, 7, 60.0, scratch)
        assert reused.dtype == z.dtype and np.array_equal(fresh, reused)
        assert np.array_equal(suppress_paint(z[::-1].copy(), 7, 60.0, scratch), suppress_paint(z[::-1].copy(), 7, 60.0))


@pytest.mark.parametrize("side", ["left", "right"])
def test_reused_arrays_carry_nothing_from_frame_to_frame(side, rng):
    """A tracker whose arrays are reused gives the results of one given fresh arrays every frame."""
    reused, fresh = VergeTracker(side, "enhanced"), VergeTracker(side, "enhanced")
    for k in range(16):
        scene = RoadScene(width_m=3.5, offset_m=0.4 * np.sin(0.9 * k), curvature_1pm=0.02 * np.cos(0.7 * k), shadow=[(4.0, 5.5), None][k % 2], shadow_gain=0.4, noise=12.0)
        rgb = render(scene, rng)[0]
        fresh._scratch = Scratch()
        a, b = reused.process(rgb), fresh.process(rgb)
        assert a.reason == b.reason and np.array_equal(a.windows, b.windows)
        assert (a.verge is None) == (b.verge is None)
        if a.verge is not None:
            assert a.verge.coeffs == b.verge.coeffs and np.array_equal(a.verge.points, b.verge.points)


def _reference_step_strengths(zone: np.ndarray, pad: int, mirrored: bool) -> np.ndarray:
    """|sum of the 3 band columns right of each boundary − sum of the 3 left of it|, summed over R,
    G, B, on float64 band sums with ``pad`` replicated columns each side; boundary t of the padded
    band is left of padded column t (0 where the 6 columns are not all inside the padded band)."""
    sums = zone.astype(float).reshape(12, 10, 320, 3).sum(axis=1)
    if mirrored:
        sums = sums[:, ::-1]
    p = np.concatenate([np.repeat(sums[:, :1], pad, axis=1), sums, np.repeat(sums[:, -1:], pad, axis=1)], axis=1)
    n = p.shape[1]
    out = np.zeros((12, n))
    for t in range(3, n - 2):
        out[:, t] = np.abs(p[:, t : t + 3].sum(axis=1) - p[:, t - 3 : t].sum(axis=1)).sum(axis=1)
    return out


@pytest.mark.parametrize("side", ["left", "right"])
def test_step_strength_table_equals_the_float64_strengths(side, rng):
    """Exact (integers) for an 8-bit zone, within float32 rounding for a float zone."""
    tracker = VergeTracker(side, "enhanced")
    for zone in _zones(rng):
        tracker.process_zone(zone)
        tracker._snap = None  # the table of this frame's zone, whatever the frame's outcome
        table, pad = tracker._snap_table()
        ref = _reference_step_strengths(zone, pad, side == "right")
        if zone.dtype == np.uint8:
            assert table.dtype == np.int16 and np.array_equal(table, ref)
        else:
            assert np.allclose(table, ref, rtol=1e-5, atol=1e-2)
