"""The compiled 8-bit passes (forkpilot.vision.kernels) against the numpy/OpenCV path they replace,
which stays the reference: every array must be bit for bit the same (docs/vision.md, Speed)."""

import logging
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vision import pipeline
from forkpilot.vision.paint import suppress_paint
from forkpilot.vision.pipeline import VergeTracker, ZoneFeatures
from forkpilot.vision.synth import RoadScene, render

kernels = pytest.importorskip("forkpilot.vision.kernels", reason="numba is not installed")

FEATURES = ("r", "p", "rn", "grad")


def _frames(rng, n):
    for k in range(n):
        scene = RoadScene(width_m=3.5, offset_m=0.3 * np.sin(0.8 * k), curvature_1pm=0.02 * np.cos(0.5 * k), shadow=[None, (2.0, 4.0)][k % 2], shadow_gain=0.5, noise=10.0)
        rgb = render(scene, rng)[0]
        if k % 3 == 2:
            # painted lines, black and saturated pixels: the top-hat, S = 0 and the int16 range
            rgb = rgb.copy()
            rgb[:, 40 + 7 * k : 44 + 7 * k] = 255
            rgb[200:205, 100:110] = 0
        yield rgb


def _camvid_zones(shared_data, n):
    import cv2

    paths = sorted((shared_data / "camvid-dev" / "0016E5" / "images").iterdir())[:n]
    return [pipeline.to_working(cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB))[120:] for p in paths]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kernel_px=st.integers(2, 11), contrast=st.floats(0.0, 300.0), lines=st.booleans())
def test_paint_kernel_equals_suppress_paint(seed, kernel_px, contrast, lines):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 30)), int(rng.integers(1, 40))
    zone = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    if lines:
        zone //= 3
        zone[:, rng.integers(0, w, 3)] = 250
    ref = suppress_paint(zone, kernel_px, contrast)
    out = np.empty_like(zone)
    kernels.paint_open_u8(zone, kernel_px, kernel_px // 2, contrast, out, np.empty(3 * w, np.uint8))
    assert np.array_equal(out, ref)


def _features(zone, compiled, paint=(7, 60.0)):
    zf = ZoneFeatures(zone, FEATURES, bands=True, paint=paint, compiled=compiled)
    rgb, ratio = zf._bands()
    every = zf.band(np.arange(12), np.tile(np.arange(320), (12, 1)))  # the band features of every column
    return zf, [zf.windows, rgb, ratio, zf.band_rgb_sums(), zf.band_rgb(None, None), every]


def _assert_same_features(zone):
    assert pipeline.compiled_kernels() is not None
    _, ref = _features(zone, False)
    zf, got = _features(zone, True)
    assert zf._raw_sums.dtype == np.uint16
    for a, b in zip(ref, got):
        assert a.shape == b.shape and a.dtype == b.dtype
        assert np.array_equal(a, b)


def test_zone_features_compiled_equal_numpy_synthetic(rng):
    for rgb in _frames(rng, 6):
        _assert_same_features(rgb[120:])


def test_zone_features_compiled_equal_numpy_camvid(shared_data):
    for zone in _camvid_zones(shared_data, 8):
        _assert_same_features(zone)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), features=st.lists(st.sampled_from(["r", "g", "b", "p", "rn", "gn", "grad"]), min_size=1, max_size=6, unique=True))
def test_assemble_kernel_equals_assemble(seed, features):
    # any feature list without "std" (which keeps the numpy path), on float32 means with
    # values whose float32 products by 1/255 round differently from float64 ones
    rng = np.random.default_rng(seed)
    names = [n for k, n in pipeline._RATIO_NAMES if k in features]
    h, w = int(rng.integers(1, 13)), int(rng.integers(1, 33))
    sums = np.empty((3 + len(names), h, w), np.float32)
    sums[:3] = rng.uniform(0.0, 255.0, (3, h, w))
    sums[3:] = rng.uniform(0.0, 3.0, (len(names), h, w))
    planes = sums.transpose(1, 2, 0)
    ref = pipeline._assemble(planes[..., :3], planes[..., 3:], names, tuple(features))
    ratio = dict(pipeline._RATIO_NAMES)
    codes = np.array([kernels.ASSEMBLE_CODES[n] for n in features], np.int64)
    idx = np.array([names.index(ratio[n]) if n in ratio else 0 for n in features], np.int64)
    out = np.empty((h, w, len(features)))
    kernels.assemble_bands(sums, codes, idx, out)
    assert np.array_equal(out, ref)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), dim=st.integers(1, 6), mirrored=st.booleans())
def test_refine_kernel_equals_numpy(seed, dim, mirrored):
    # the linear band scores x·w + k of the gathered span columns, and the refined columns,
    # against the numpy form of VergeTracker._refined (spans cross both image borders)
    rng = np.random.default_rng(seed)
    feats = rng.normal(0.0, 1.0, (12, 320, dim)) * rng.uniform(0.01, 100.0, dim)
    w, k = rng.normal(0.0, 50.0, dim), float(rng.normal(0.0, 10.0))
    n = int(rng.integers(1, 13))
    rows = np.sort(rng.choice(12, n, replace=False)).astype(np.int64)
    jj = rng.integers(1, 32, n).astype(np.int64)
    jj[0] = 1 if rng.random() < 0.5 else 31
    span = np.minimum(np.maximum((10 * jj - 10)[:, None] + np.arange(20)[None, :], 0), 319)
    cols = 319 - span if mirrored else span
    ref_score = feats[rows[:, None], cols] @ w + k
    ref_x = (10 * jj - 10).astype(float) + (ref_score <= 0).sum(axis=1) - 0.5
    x, score = np.empty(n), np.empty((n, 20))
    kernels.refine_points(np.ascontiguousarray(feats), w, k, rows, jj, mirrored, 10, x, score)
    np.testing.assert_allclose(score, ref_score, rtol=1e-9, atol=1e-9 * np.abs(feats).max() * np.abs(w).max() * dim)
    if dim == 4:
        assert np.array_equal(score, ref_score)  # the order of the enhanced method's 4 features is kept
    assert np.array_equal((score <= 0), (ref_score <= 0)) and np.array_equal(x, ref_x)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), s_max=st.integers(1, 60), halves=st.booleans())
def test_snap_spans_kernel_equals_numpy(seed, s_max, halves):
    # the span and start of VergeTracker._edge_snap, with x on half and whole pixels (ties of
    # the half-to-even rounding) or anywhere
    rng = np.random.default_rng(seed)
    rows = np.arange(12, dtype=np.int64)
    x = rng.integers(-40, 360, 12) * 0.5 if halves else rng.uniform(-40.0, 360.0, 12)
    ref_span = np.round(s_max * (1.0 + 2.0 * rows / 11) / 3.0).astype(int)
    ref_start = np.round(x + 0.5).astype(int) - ref_span
    span, start = np.empty(12, np.int64), np.empty(12, np.int64)
    kernels.snap_spans(rows, x, s_max, 12, span, start)
    assert np.array_equal(span, ref_span) and np.array_equal(start, ref_start)


def test_compiled_path_serves_only_8bit_zones_with_paint(rng):
    # a float zone, or no paint suppression, keeps the numpy path, whose arrays are its own
    rgb = next(_frames(rng, 1))
    zone_f = rgb[120:].astype(np.float32) + rng.uniform(0.0, 1.0, (120, 320, 3)).astype(np.float32)
    zf = ZoneFeatures(zone_f, FEATURES, paint=(7, 60.0), compiled=True)
    assert zf.band_rgb_sums().dtype == np.float32
    a = ZoneFeatures(rgb[120:], FEATURES, paint=(0, 0.0), compiled=True)
    b = ZoneFeatures(rgb[120:], FEATURES, paint=(0, 0.0), compiled=False)
    assert np.array_equal(a.windows, b.windows)


@pytest.mark.parametrize("side", ["left", "right"])
def test_snap_table_kernel_equals_numpy(side, rng):
    for rgb in _frames(rng, 3):
        tr = VergeTracker(side, "enhanced")
        tr.process(rgb)
        tr._snap = None
        tr._compiled = True
        got, pad = tr._snap_table()
        got = got.copy()
        tr._snap = None
        tr._compiled = False  # the numpy form
        ref, pad_ref = tr._snap_table()
        assert pad == pad_ref and got.dtype == ref.dtype == np.int16
        assert np.array_equal(got, ref)


def _key(r):
    """A frame result: the points, rows, windows, reason and re-initialisation as bytes (bit for
    bit), and the coefficients, confidence and RMS. Those come through the classifier statistics,
    which the compiled path sums in row order and BLAS in its own (docs/vision.md, ninth speed
    round), so they are compared to 1e-9 relative (:func:`_same`)."""
    v = r.verge
    exact = None if v is None else np.array(v.rows).tobytes() + v.points.tobytes()
    numbers = None if v is None else np.array([*v.coeffs, v.confidence, v.rms_px])
    return (exact, r.windows.tobytes(), r.reason, r.reinitialised), numbers


def _same(a, b) -> bool:
    if [k for k, _ in a] != [k for k, _ in b]:
        return False
    for (_, x), (_, y) in zip(a, b):
        if (x is None) != (y is None):
            return False
        if x is not None and not np.allclose(x, y, rtol=1e-9, atol=0.0, equal_nan=True):
            return False
    return True


def _results(frames, side, kern):
    saved = list(pipeline._KERNELS)
    pipeline._KERNELS[:] = [kern]
    try:
        tr = VergeTracker(side, "enhanced")
        out = []
        for f in frames:
            r = tr.process(f)
            out.append(_key(r))
        return out
    finally:
        pipeline._KERNELS[:] = saved


@pytest.mark.parametrize("side", ["left", "right"])
def test_tracker_sequence_compiled_equals_numpy(side, rng):
    frames = list(_frames(rng, 24))
    kern = pipeline.compiled_kernels()
    assert _same(_results(frames, side, kern), _results(frames, side, None))


@pytest.mark.parametrize("side", ["left", "right"])
def test_tracker_camvid_compiled_equals_numpy(side, shared_data):
    zones = _camvid_zones(shared_data, 40)
    frames = [np.concatenate([np.zeros_like(z), z]) for z in zones]  # only rows 120.. are read
    kern = pipeline.compiled_kernels()
    assert _same(_results(frames, side, kern), _results(frames, side, None))


def test_numba_failure_falls_back_with_one_warning(monkeypatch, caplog, rng):
    frames = list(_frames(rng, 6))
    kern = pipeline.compiled_kernels()
    ref = _results(frames, "right", kern)
    # numba missing: its import fails, so the kernels module cannot load
    monkeypatch.setitem(sys.modules, "numba", None)
    monkeypatch.delitem(sys.modules, "forkpilot.vision.kernels")
    monkeypatch.delattr(sys.modules["forkpilot.vision"], "kernels")
    monkeypatch.setattr(pipeline, "_KERNELS", [])
    with caplog.at_level(logging.WARNING, logger="forkpilot.vision.pipeline"):
        tr1, tr2 = VergeTracker("right", "enhanced"), VergeTracker("left", "enhanced")
        assert pipeline.compiled_kernels() is None
    warnings = [r for r in caplog.records if "numpy path" in r.getMessage()]
    assert len(warnings) == 1 and "numba" in warnings[0].getMessage()
    assert tr1._compiled and tr2._compiled  # they ask, and get the numpy path
    tr = VergeTracker("right", "enhanced")
    got = []
    for f in frames:
        r = tr.process(f)
        got.append(_key(r))
    assert _same(got, ref)


def test_cli_and_paper_method_do_not_import_numba():
    import subprocess

    code = (
        "import sys, numpy as np\n"
        "import forkpilot.cli\n"
        "from forkpilot.vision.pipeline import VergeTracker\n"
        "tr = VergeTracker('right', 'paper')\n"
        "tr.process(np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8))\n"
        "print('numba' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_compile_failure_falls_back(monkeypatch, caplog, rng):
    frames = list(_frames(rng, 4))
    ref = _results(frames, "left", pipeline.compiled_kernels())

    def broken():
        raise RuntimeError("no LLVM target")  # what a failed compile raises is numba's; any error counts

    monkeypatch.setattr(kernels, "warm_up", broken)
    monkeypatch.setattr(pipeline, "_KERNELS", [])
    with caplog.at_level(logging.WARNING, logger="forkpilot.vision.pipeline"):
        assert pipeline.compiled_kernels() is None
        assert pipeline.compiled_kernels() is None  # tried once
    assert sum("no LLVM target" in r.getMessage() for r in caplog.records) == 1
    assert _same(_results(frames, "left", None), ref)


@pytest.mark.parametrize("side", ["left", "right"])
def test_edge_snap_kernel_equals_numpy(side, rng):
    for rgb in _frames(rng, 3):
        tr = VergeTracker(side, "enhanced")
        tr.process(rgb)
        rows = rng.integers(0, 12, 40)
        x = np.concatenate([rng.uniform(-30.0, 350.0, 30), [-0.5, 319.5, 0.0, 5.5, 312.5, -200.0, 600.0, 159.5, 9.5, 300.0]])
        tr._compiled = True
        got = tr._edge_snap(rows, x)
        tr._compiled = False
        ref = tr._edge_snap(rows, x)
        assert got.dtype == ref.dtype and np.array_equal(got, ref)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 1.0), tracking=st.booleans(), beyond=st.booleans(), nan_rows=st.integers(0, 3))
def test_step_candidates_kernel_equals_numpy(seed, density, tracking, beyond, nan_rows):
    rng = np.random.default_rng(seed)
    comp = rng.random((12, 32)) < density
    tr = VergeTracker("left", "enhanced")
    tr.method = tr.method.model_copy(update={"beyond_border": beyond})
    predicted = None
    if tracking:
        # predictions on and between the step positions, so that equal distances occur
        predicted = 5.0 * rng.integers(-4, 70, 12).astype(float) - 0.5
        predicted[rng.integers(0, 12, nan_rows)] = np.nan
    ref_rows, ref_jj = tr._steps(comp, predicted)
    rows, jj = np.empty(12, np.int64), np.empty(12, np.int64)
    n = kernels.step_candidates(comp, beyond, tracking, np.zeros(12) if predicted is None else predicted, float(tr.config.tracker.margin_px), rows, jj)
    assert np.array_equal(rows[:n], ref_rows) and np.array_equal(jj[:n], ref_jj)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 1.0), fill_holes=st.booleans(), tracker_seed=st.booleans())
def test_ego_component_kernel_equals_connected_components(seed, density, fill_holes, tracker_seed):
    # the reference labels with cv2.connectedComponents; ties between components of equal seed
    # counts (small random seed sets) check that both number the labels alike
    rng = np.random.default_rng(seed)
    road = rng.random((12, 32)) < density
    if tracker_seed:
        prior = VergeTracker("left", "enhanced")._seed[0]
    else:
        prior = rng.choice(384, int(rng.integers(0, 6)), replace=False).astype(np.int64)
    ref = pipeline._ego_component(road, prior, fill_holes)
    got = np.empty((12, 32), bool)
    kernels.ego_component(road, prior, fill_holes, got)
    assert np.array_equal(got, ref)
