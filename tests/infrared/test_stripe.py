"""Stripe extraction against synthetic stripes whose centres are known exactly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.infrared.config import default_config, with_overrides
from forkpilot.infrared.stripe import argmax_baseline, extract_stripe, laser_intensity
from forkpilot.infrared.synthetic import gaussian_stripe_image

CFG = default_config().stripe
W, H = 640, 480


def _centres(rng, amplitude=60.0):
    cols = np.arange(W)
    phase = rng.uniform(0, 2 * np.pi)
    return 240.0 + amplitude * np.sin(cols / 90.0 + phase) + rng.uniform(-0.5, 0.5)


@pytest.mark.parametrize("method", ["gauss", "cog", "steger"])
def test_subpixel_error_at_realistic_noise(method, rng):
    # realistic 8-bit IR camera: background 15, stripe peak ~120 grey, noise sigma 2, sigma 1.5 px
    errs = []
    for _ in range(4):
        true = _centres(rng)
        img = gaussian_stripe_image(true, H, 1.5, 120.0, 15.0, 2.0, rng)
        s = extract_stripe(img, CFG, method=method)
        assert len(s) >= 0.98 * W
        errs.append(s.across - true[s.along])
    e = np.concatenate(errs)
    assert abs(e.mean()) < 0.03
    assert e.std() <= 0.1


def test_gauss_and_steger_beat_integer_argmax(rng):
    true = _centres(rng)
    img = gaussian_stripe_image(true, H, 1.5, 120.0, 15.0, 2.0, rng)
    cols, rows = argmax_baseline(img, 20.0)
    base = np.std(rows - true[cols])
    for m in ("gauss", "steger"):
        s = extract_stripe(img, CFG, method=m)
        assert np.std(s.across - true[s.along]) < 0.5 * base  # integer rounding alone gives 0.29 px


@settings(max_examples=30, deadline=None, derandomize=True)
@given(centre=st.floats(30.0, 450.0), sigma=st.floats(1.0, 2.2))
def test_noise_free_stripe_centre_is_exact(centre, sigma):
    rng = np.random.default_rng(0)
    img = gaussian_stripe_image(np.full(64, centre), H, sigma, 150.0, 10.0, 0.0, rng)
    cfg = with_overrides(default_config(), "stripe", line_sigma_px=sigma).stripe
    for m in ("gauss", "steger", "cog"):
        s = extract_stripe(img, cfg, method=m)
        assert len(s) == 64
        # 8-bit quantisation and pixel integration leave a few hundredths of a pixel
        assert np.max(np.abs(s.across - centre)) < 0.08


def test_vertical_is_the_transpose(rng):
    true = _centres(rng)
    img = gaussian_stripe_image(true, H, 1.5, 120.0, 15.0, 2.0, rng)
    h = extract_stripe(img, CFG, orientation="horizontal")
    v = extract_stripe(np.ascontiguousarray(img.T), CFG, orientation="vertical")
    assert np.array_equal(h.along, v.along)
    np.testing.assert_allclose(h.across, v.across, atol=1e-6)
    np.testing.assert_allclose(h.uv, v.uv[:, ::-1], atol=1e-6)


def test_wide_blob_is_not_a_beam(rng):
    true = np.full(W, 300.3)
    img = gaussian_stripe_image(true, H, 1.5, 120.0, 15.0, 2.0, rng).astype(np.float64)
    # a bright wide patch (a lamp, a reflection) 40 px tall over the left half
    img[100:140, :320] += 200.0
    img = np.clip(img, 0, 255).astype(np.uint8)
    s = extract_stripe(img, CFG)
    assert np.all(np.abs(s.across - 300.3) < 0.5)  # only stripe points, none on the blob
    assert len(s) > 0.95 * W


def test_laser_off_frame_removes_ambient_lines(rng):
    true = np.full(W, 260.4)
    ambient = np.zeros((H, W))
    ambient[100:103, :] = 180.0  # a bright narrow line that is not the laser (a shelf edge)
    on = np.clip(gaussian_stripe_image(true, H, 1.5, 60.0, 15.0, 2.0, rng) + ambient, 0, 255).astype(np.uint8)
    off = np.clip(15.0 + ambient + rng.normal(0, 2.0, (H, W)), 0, 255).astype(np.uint8)
    without = extract_stripe(on, CFG)
    assert np.median(without.across) < 110  # the brighter false line wins without the off frame
    with_off = extract_stripe(on, CFG, laser_off=off)
    assert len(with_off) > 0.95 * W
    assert np.all(np.abs(with_off.across - 260.4) < 0.5)


def test_no_stripe_gives_empty_with_reason(rng):
    img = np.clip(20 + rng.normal(0, 2.0, (H, W)), 0, 255).astype(np.uint8)
    s = extract_stripe(img, CFG)
    assert len(s) == 0 and s.reason
    s0 = extract_stripe(np.zeros((H, W), np.uint8), CFG)
    assert len(s0) == 0 and s0.reason


def test_colour_laser_intensity_keeps_the_laser_colour():
    img = np.full((10, 10, 3), 200, np.uint8)  # white paper
    img[5, :, 1] = 250  # green laser line on it
    img[5, :, 0] = 150
    img[5, :, 2] = 150
    g = laser_intensity(img, channel="green")
    assert g[5, 0] == pytest.approx(100.0)
    assert g[0, 0] == 0.0
    assert laser_intensity(img, channel="red")[5, 0] == 0.0
    # clipped green with the others still rising: full scale, not the shrinking excess
    img[6, :] = (235, 255, 235)
    assert laser_intensity(img, channel="green")[6, 0] == 255.0
    img[7, :] = 255  # white light clipping every channel is not laser
    assert laser_intensity(img, channel="green")[7, 0] == 0.0


def test_bad_inputs_raise_input_errors():
    from forkpilot.errors import InputError

    with pytest.raises(InputError, match="single-channel"):
        extract_stripe(np.zeros((4, 4, 3)), CFG)
    with pytest.raises(InputError, match="orientation"):
        extract_stripe(np.zeros((4, 4)), CFG, orientation="diagonal")
    with pytest.raises(InputError, match="laser-off"):
        extract_stripe(np.zeros((4, 4)), CFG, laser_off=np.zeros((5, 5)))


@pytest.mark.parametrize("method", ["gauss", "cog", "steger"])
def test_saturated_stripe_centre(method, rng):
    # an over-exposed laser: the profile clips at 255 over several pixels
    true = _centres(rng)
    img = gaussian_stripe_image(true, H, 2.0, 600.0, 15.0, 2.0, rng)
    assert np.mean(np.sum(img == 255, axis=0) >= 3) > 0.9
    s = extract_stripe(img, CFG, method=method)
    assert len(s) > 0.95 * W
    e = s.across - true[s.along]
    assert abs(e.mean()) < 0.05 and e.std() < 0.15


def test_wide_stripe_of_an_unknown_camera_is_found_at_a_wider_scale(rng):
    from forkpilot.infrared.calibration import best_stripe

    true = _centres(rng)
    img = gaussian_stripe_image(true, H, 6.0, 120.0, 15.0, 2.0, rng)
    normal = extract_stripe(img, CFG)
    assert len(normal) < 0.5 * W  # its half-height run (14 px) exceeds max_width_px: a "blob"
    name, s, uv = best_stripe(img, CFG)
    assert name.startswith("wide") and len(s) > 0.95 * W
    e = s.across - true[s.along]
    assert abs(e.mean()) < 0.05 and e.std() < 0.15


def _midpoint_by_walking(row: np.ndarray, c: int, floor: float) -> float:
    """Reference for the flat-top centre: walk out from the peak sample by sample to the first
    sample at or below half height on each side, interpolate the crossing linearly."""
    n = len(row)
    half = floor + 0.5 * (row[c] - floor)
    hi = c
    while hi + 1 < n and row[hi + 1] > half:
        hi += 1
    lo = c
    while lo - 1 >= 0 and row[lo - 1] > half:
        lo -= 1
    lo_out, hi_out = max(lo - 1, 0), min(hi + 1, n - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        fl = (half - row[lo_out]) / (row[lo] - row[lo_out])
        fr = (row[hi] - half) / (row[hi] - row[hi_out])
    fl = 1.0 if np.isnan(fl) else min(max(fl, 0.0), 1.0)
    fr = 0.0 if np.isnan(fr) else min(max(fr, 0.0), 1.0)
    return 0.5 * ((lo_out + fl) + (hi + fr))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40))
def test_half_height_midpoint_matches_a_walk_along_each_window(seed, n_rows):
    """The vectorised flat-top centre equals walking each window from its peak (flat tops, runs
    reaching the window's ends, plateaus at the half level, a peak at either end)."""
    from forkpilot.infrared.stripe import _half_height_midpoint

    rng = np.random.default_rng(seed)
    n = 29
    win = np.round(rng.uniform(0, 255, size=(n_rows, n)) * (rng.random((n_rows, n)) < 0.6)).astype(np.float32)
    win[:, 10:17] = np.maximum(win[:, 10:17], 255.0 * (rng.random((n_rows, 1)) < 0.5))  # saturated runs
    centre = rng.integers(0, n, size=n_rows)
    floor = win.min(axis=1)
    got = _half_height_midpoint(win, centre, floor)
    want = np.array([_midpoint_by_walking(win[i].astype(np.float64), int(centre[i]), float(floor[i])) for i in range(n_rows)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
