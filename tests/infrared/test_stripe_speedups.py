"""The faster forms in the stripe extraction against the forms they replace: the same stripe,
bit for bit, on synthetic, simulated and (when present) real frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.infrared import stripe as S
from forkpilot.infrared.config import default_config, with_overrides
from forkpilot.infrared.synthetic import gaussian_stripe_image

CFG = default_config().stripe


def _noise_sigma_reference(image):
    """The float form: the median of the differences by np.partition."""
    a = image[::16]
    n = (a.shape[1] // 2) * 2
    d = np.abs(a[:, 1:n:4].astype(np.float32) - a[:, 0 : n - 1 : 4]).ravel()
    if d.size == 0:
        return 0.0
    k = d.size // 2
    return float(1.4826 * np.partition(d, k)[k] / np.sqrt(2.0))


def _judge_reference(lines, cols, ridx, w, cfg, min_contrast):
    """The clamped-index gather and argmax form of ``_judge``."""
    n_along, n_across = lines.shape
    offs = np.arange(-w, w + 1)
    rows = np.minimum(np.maximum(ridx[None, :] + offs[:, None], 0), n_across - 1)
    wt = lines.ravel()[cols[None, :] * n_across + rows].astype(np.float32)
    win = wt.T
    centre = w + np.argmax(wt[w - 1 : w + 2], axis=0) - 1
    ok, contrast, floor = S.judge_windows(wt, centre, ridx, w, n_across, cfg, min_contrast)
    return ok, win, centre, contrast, floor


def _steger_and_level_reference(win, idx, centre, w, k, d1, d2):
    """The sliding-window gather of the Steger samples and the boolean sum of the flat-top test."""
    subs = np.lib.stride_tricks.sliding_window_view(win[:, w - 1 - k : w + 2 + k], 2 * k + 1, axis=1)
    vals = subs[idx, centre - (w - 1)].astype(np.float64)
    top = win[idx, centre]
    near = win[:, max(w - 3, 0) : w + 4]
    return vals @ d1, vals @ d2, np.sum(near >= top[:, None] - 0.5, axis=1)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), h=st.integers(1, 80), w=st.integers(1, 80), kind=st.sampled_from(["uniform", "noise", "flat"]))
def test_noise_sigma_by_histogram_equals_the_partition(seed, h, w, kind):
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        img = rng.integers(0, 256, (h, w)).astype(np.uint8)
    elif kind == "noise":
        img = np.clip(rng.normal(60, rng.uniform(0, 6), (h, w)), 0, 255).astype(np.uint8)
    else:
        img = np.full((h, w), rng.integers(0, 256), np.uint8)
    assert S.noise_sigma(img) == _noise_sigma_reference(img)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_along=st.integers(1, 40), n_across=st.integers(3, 60), w=st.integers(1, 14), dtype=st.sampled_from([np.uint8, np.float32]))
def test_judge_on_padded_lines_equals_the_clamped_gather(seed, n_along, n_across, w, dtype):
    rng = np.random.default_rng(seed)
    lines = rng.integers(0, 256, (n_along, n_across)).astype(dtype)
    if rng.random() < 0.5:  # plateaus: ties for the argmax of the centre
        lines = (lines // 64 * 64).astype(dtype)
    cols = np.sort(rng.choice(n_along, size=int(rng.integers(1, n_along + 1)), replace=False))
    ridx = rng.integers(0, n_across, cols.size)
    got = S._judge(lines, cols, ridx, w, CFG, 8.0)
    ref = _judge_reference(lines, cols, ridx, w, CFG, 8.0)
    for a, b in zip(got, ref):
        assert a.dtype == b.dtype and np.array_equal(a, b)


def test_steger_gather_and_flat_count_equal_the_sliding_window_form(rng):
    w, k = CFG.max_width_px + 2, 5
    d1, d2 = S._steger_kernels(CFG.line_sigma_px, k)
    win = np.ascontiguousarray(rng.integers(0, 256, (500, 2 * w + 1)).astype(np.float32))
    win[::7, w - 2 : w + 3] = 255.0  # flat tops
    idx = np.arange(len(win))
    centre = w + rng.integers(-1, 2, len(win))
    first = idx * win.shape[1] + centre - k
    vals = win.reshape(-1).take(first[:, None] + np.arange(2 * k + 1)[None, :]).astype(np.float64)
    near = win[:, w - 3 : w + 4]
    top = win[idx, centre]
    level = (near >= top[:, None] - 0.5).astype(np.float32) @ np.ones(near.shape[1], np.float32)
    r1, r2, level_ref = _steger_and_level_reference(win, idx, centre, w, k, d1, d2)
    assert np.array_equal(vals @ d1, r1) and np.array_equal(vals @ d2, r2)
    assert np.array_equal(level, level_ref) and level_ref.max() >= 3


def _reference_extract(img, cfg):
    """extract_stripe with the replaced forms patched back in."""
    orig = S._judge, S.noise_sigma
    S._judge = lambda lines, cols, ridx, w, cfg, mc, padded=None: _judge_reference(lines, cols, ridx, w, cfg, mc)
    S.noise_sigma = _noise_sigma_reference
    try:
        return S.extract_stripe(img, cfg)
    finally:
        S._judge, S.noise_sigma = orig


def _same(a, b):
    return a.reason == b.reason and all(np.array_equal(x, y) for x, y in ((a.along, b.along), (a.across, b.across), (a.peak, b.peak)))


@pytest.mark.parametrize("method", ["steger", "gauss", "cog"])
def test_extract_stripe_same_as_the_reference_forms_on_synthetic_frames(method, rng):
    cfg = with_overrides(default_config(), "stripe", method=method).stripe
    for k in range(12):
        centre = 240 + 60 * np.sin(np.linspace(0, 3, 640) + k)
        img = gaussian_stripe_image(centre, 480, 1.2 + 0.2 * k, 60.0 + 25 * k, 10.0, 2.0, rng)
        if k % 3 == 0:
            img[100:140, 200:260] = 255  # a wide blob: rejected candidates, retries
        assert _same(S.extract_stripe(img, cfg), _reference_extract(img, cfg))


def test_extract_stripe_same_as_the_reference_forms_on_simulated_frames():
    """Laser frames of the simulator (saturated near stripe, obstacles, sunlight): every frame."""
    from forkpilot.sim.ir import render_ir
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.sim.world import World

    world = World(load_scenario("obstacles"))
    rng = np.random.default_rng(3)
    n_flat = 0
    for s in np.linspace(10.0, 80.0, 15):
        x, y, h = world.lane.pose_at(np.array([s]))
        img = render_ir(world, (float(x[0]), float(y[0]), float(h[0])), t_s=float(s), rng=rng)
        a = S.extract_stripe(img, CFG)
        n_flat += int(len(a) > 0)
        assert _same(a, _reference_extract(img, CFG))
    assert n_flat >= 10
