"""The enhanced method's compiled frame path beyond the feature passes: the 3:2 zone scaling of
480x360 frames (against OpenCV's 8-bit area resampling, the reference) and the tracker's
results through it (docs/vision.md, Speed)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vision import pipeline
from forkpilot.vision.pipeline import VergeTracker, to_working, to_working_zone_u8
from forkpilot.vision.synth import RoadScene, render

kernels = pytest.importorskip("forkpilot.vision.kernels", reason="numba is not installed")


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), half_w=st.integers(1, 40), half_h=st.integers(1, 20), levels=st.sampled_from([256, 2, 5]))
def test_area_kernel_equals_opencv_inter_area(seed, half_w, half_h, levels):
    """Bit for bit OpenCV's 8-bit INTER_AREA at 3:2, on random levels and on few-level images
    (0/255 and steps of 64), where a float rounding would show first."""
    import cv2

    rng = np.random.default_rng(seed)
    w, h = 2 * half_w, 2 * half_h
    img = (rng.integers(0, levels, (3 * h // 2, 3 * w // 2, 3)) * (255 // (levels - 1))).astype(np.uint8)
    out = np.empty((h, w, 3), np.uint8)
    kernels.area_3to2_u8(img, out, np.empty(3 * img.shape[1], np.uint16), np.empty(3 * img.shape[1], np.uint16))
    assert np.array_equal(out, cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA))


@pytest.mark.parametrize("size", [(480, 360), (640, 480), (1280, 720), (400, 300), (321, 241), (200, 150), (355, 262), (320, 240)])
def test_zone_u8_is_the_zone_of_the_working_frame(size, rng):
    w, h = size
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    ref = to_working(img)[120:]
    for kern in (None, kernels):
        zone = to_working_zone_u8(img, kern)
        assert zone.dtype == np.uint8 and np.array_equal(zone, ref)
    # a strided view (the lower half of a cropped frame) as well
    big = rng.integers(0, 256, (h, w + 8, 3), dtype=np.uint8)
    assert np.array_equal(to_working_zone_u8(big[:, 4 : 4 + w], kernels), to_working(np.ascontiguousarray(big[:, 4 : 4 + w]))[120:])


def _results_equal(ra, rb) -> bool:
    if ra.reason != rb.reason or ra.reinitialised != rb.reinitialised or not np.array_equal(ra.windows, rb.windows):
        return False
    if (ra.verge is None) != (rb.verge is None):
        return False
    return ra.verge is None or (ra.verge.coeffs == rb.verge.coeffs and np.array_equal(ra.verge.points, rb.verge.points) and ra.verge.confidence == rb.verge.confidence)


@pytest.mark.parametrize("side", ["right", "left"])
def test_enhanced_process_scaled_is_process_of_the_working_frame(side, rng):
    """For the enhanced method a 480x360 frame through ``process_scaled`` gives bit for bit the
    results of ``process(to_working(frame))``; the paper method keeps the unrounded float zone."""
    import cv2

    frames = []
    for k in range(10):
        scene = RoadScene(width_m=3.5, offset_m=0.3 * np.sin(0.8 * k), curvature_1pm=0.02 * np.cos(0.5 * k), shadow=[None, (2.0, 4.0)][k % 2], shadow_gain=0.5, noise=10.0)
        frames.append(cv2.resize(render(scene, rng)[0], (480, 360), interpolation=cv2.INTER_CUBIC))
    a, b = VergeTracker(side, "enhanced"), VergeTracker(side, "enhanced")
    found = 0
    for f in frames:
        ra, rb = a.process(to_working(f)), b.process_scaled(f)
        assert _results_equal(ra, rb)
        found += ra.verge is not None
    assert found >= 5
    assert pipeline.to_working_zone(frames[0]).dtype == np.float32  # what the paper method reads


def test_enhanced_process_scaled_camvid(shared_data):
    import cv2

    paths = sorted((shared_data / "camvid-dev" / "0006R0" / "images").iterdir())[:30]
    frames = [cv2.resize(cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB), (480, 360), interpolation=cv2.INTER_AREA) for p in paths]
    a, b = VergeTracker("left", "enhanced"), VergeTracker("left", "enhanced")
    assert all(_results_equal(a.process(to_working(f)), b.process_scaled(f)) for f in frames)


@pytest.mark.parametrize("contrast", [-5.0, 0.0, 0.5, 59.5, 60.0, 60.2, 764.9, 765.0, 766.0, 1e6])
@pytest.mark.parametrize("kernel_px", [2, 7, 8, 16])
def test_paint_kernel_thresholds_and_windows(contrast, kernel_px, rng):
    """The compiled paint suppression's integer threshold (ceil of the float32 one) and its
    power-of-two windows, against the OpenCV form, at the threshold's edges and for kernels up to
    wider than a power of two (16: one window, no overlap)."""
    from forkpilot.vision.paint import suppress_paint

    zone = rng.integers(0, 256, (12, 37, 3), dtype=np.uint8)
    zone[:, 5:8] = 255  # narrow bright lines: a top-hat up to 765
    zone[3, 20:22] = (250, 10, 0)
    out = np.empty_like(zone)
    kernels.paint_open_u8(zone, kernel_px, kernel_px // 2, contrast, out, np.empty(3 * 37, np.uint8))
    assert np.array_equal(out, suppress_paint(zone, kernel_px, contrast))


def _close(a, b, rel=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= rel * np.maximum(np.abs(b), np.abs(b).max() * 1e-3 + 1e-300)))


def _numpy_tracker(side="right"):
    """An enhanced tracker that runs the numpy forms (the reference)."""
    t = VergeTracker(side, "enhanced")
    t._compiled = False
    return t


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), spread=st.sampled_from([1e-3, 0.05, 0.3]))
def test_prior_stats_kernel_close_to_numpy(seed, spread):
    """The road-prior statistics, compiled (row-order sums, a stable sort for the k farthest)
    against the numpy form (BLAS sums, argpartition): the same to 1e-9 relative."""
    rng = np.random.default_rng(seed)
    feats = rng.normal(0.5, spread, (12, 32, 4))
    feats[9:, 10:22] += 0.4 * spread  # a road seed that stands apart
    compiled, ref = VergeTracker("right", "enhanced"), _numpy_tracker()
    a, b = compiled._prior_classifier(feats), ref._prior_classifier(feats)
    assert _close(a.means, b.means) and _close(a.covs, b.covs) and np.array_equal(a.priors, b.priors)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), gate=st.sampled_from([0.0, 1.0, 9.0]), fitted=st.booleans(), road_fraction=st.sampled_from([0.005, 0.5, 0.995]))
def test_adapt_stats_kernel_close_to_numpy(seed, gate, fitted, road_fraction):
    """The per-frame adaptation, compiled against the numpy form: the gate's road windows and the
    blended statistics to 1e-9 relative; too few windows in a class keep the old statistics."""
    from forkpilot.vision.classifier import GaussianBayes

    rng = np.random.default_rng(seed)
    feats = rng.normal(0.5, 0.1, (12, 32, 4))
    comp = rng.random((12, 32)) < road_fraction
    compiled, ref = VergeTracker("right", "enhanced"), _numpy_tracker()
    theta = np.array([60.0 + 40.0 * rng.random(), -20.0, 3.0])
    for t in (compiled, ref):
        t.method = t.method.model_copy(update={"adapt_gate": gate})
        t.rls.theta = theta
    clf = GaussianBayes("linear", 1e-4)
    if fitted:
        clf.set_stats(rng.normal(0.5, 0.1, (2, 4)), np.stack([np.cov(rng.normal(0, 0.1, (4, 40))) for _ in range(2)]), np.array([0.4, 0.6]))
    a, b = compiled._adapted(clf, feats, comp), ref._adapted(clf, feats, comp)
    assert a.fitted == b.fitted
    if a.fitted:
        assert _close(a.means, b.means) and _close(a.covs, b.covs) and _close(a.priors, b.priors)


def test_inverse_kernel_close_to_opencv(rng):
    from forkpilot.vision.classifier import inverse

    for d in range(1, 7):
        for _ in range(20):
            m = rng.normal(0, 1, (d, d + 3))
            a = m @ m.T + 1e-4 * np.eye(d)
            out = np.empty((d, d))
            kernels._inverse_into(a, out)
            assert np.allclose(out, inverse(a), rtol=1e-9, atol=1e-9 * np.abs(inverse(a)).max())


def _random_classifier(rng, d, kern):
    from forkpilot.vision.classifier import GaussianBayes

    c = GaussianBayes("linear", 1e-4)
    c.kern = kern
    covs = np.stack([np.cov(rng.normal(0, rng.uniform(0.01, 0.3), (d, 3 * d + 5))) for _ in range(2)])
    c.set_stats(rng.normal(0.5, 0.2, (2, d)), covs, np.array([0.3, 0.7]))
    return c


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), d=st.integers(3, 6))
def test_discriminant_and_separation_kernels_close_to_numpy(seed, d):
    """The linear discriminant (w, k), the scores and the Bhattacharyya separation, compiled
    against the OpenCV/BLAS forms: 1e-9 relative (two features keep their closed form)."""
    rng = np.random.default_rng(seed)
    a = _random_classifier(rng, d, pipeline._compiled_ref())
    b = a.copy()
    b.kern = None
    pa, pb = a._prepared(), b._prepared()
    assert pa[0] == pb[0] == "linear"
    assert _close(pa[1], pb[1]) and abs(pa[2] - pb[2]) <= 1e-9 * max(abs(pb[2]), np.abs(pb[1]).max())
    x = rng.normal(0.5, 0.2, (12, 32, d))
    sa, sb = a.score(x), b.score(x)
    assert np.allclose(sa, sb, rtol=1e-9, atol=1e-9 * np.abs(sb).max())
    assert abs(a.separation() - b.separation()) <= 1e-9 * abs(b.separation())


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), straight=st.sampled_from([0.0, 1.0]), lam=st.sampled_from([0.35, 0.6, 1.0]), given_phi=st.booleans())
def test_rls_update_kernel_close_to_numpy(seed, n, straight, lam, given_phi):
    """The RLS block update, compiled (Cholesky in loop order) against the OpenCV/BLAS form,
    over a few frames from the prior: θ and P to 1e-9 of their largest entry."""
    from forkpilot.vision.rls import VergeRLS, regressor

    rng = np.random.default_rng(seed)
    a, b = VergeRLS(lam, (1e4, 1e4, 100.0)), VergeRLS(lam, (1e4, 1e4, 100.0))
    a.kern = pipeline._compiled_ref()
    for _ in range(3):
        y = 124.5 + 10.0 * rng.choice(12, n, replace=False)
        x = 100.0 + 0.5 * (y - 120.0) + rng.normal(0, 3, n)
        w = rng.uniform(0.05, 0.5, n)
        phi = regressor(y) if given_phi else None
        a.update(y, x, w, straight_weight=straight, phi=phi)
        b.update(y, x, w, straight_weight=straight, phi=phi)
        assert a.updates == b.updates
        # relative to the largest entry: P0's prior scale (1e4) against its small off-diagonal
        # entries makes an entry-wise relative figure meaningless for those
        for got, ref in ((a.theta, b.theta), (a.P, b.P)):
            assert np.abs(got - ref).max() <= 1e-9 * np.abs(ref).max()


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), outliers=st.integers(0, 4), lean=st.sampled_from([0.0, 0.295, 2.0]), bend=st.sampled_from([0.0, 0.004, 0.05]))
def test_consensus_kernel_equals_numpy(seed, n, outliers, lean, bend):
    """The exhaustive consensus, compiled against the numpy form: the same point indices and
    the same screen flag, on point sets with outliers, implausible bends and leans (the shortcut,
    the screened and the unscreened hypotheses, and the fall-backs)."""
    from forkpilot.vision.rls import regressor

    rng = np.random.default_rng(seed)
    rows = np.sort(rng.choice(12, n, replace=False))
    y = 124.5 + 10.0 * rows
    x = 200.0 - 0.6 * (y - 120.0) + bend * (y - 180.0) ** 2 + rng.normal(0, 1.5, n)
    bad = rng.choice(n, min(outliers, n), replace=False)
    x[bad] += rng.choice([-1.0, 1.0], len(bad)) * rng.uniform(15, 80, len(bad))
    x = np.round(x) + 0.5  # the tracker's points lie on half pixels: residuals tie with the tolerance
    w = rng.uniform(0.1, 0.5, n)
    compiled, ref = VergeTracker("right", "enhanced"), _numpy_tracker()
    for t in (compiled, ref):
        t.method = t.method.model_copy(update={"min_lean": lean})
    phi = regressor(y)
    ka, sa = compiled._consensus(y, x, w, phi.T)
    kb, sb = ref._consensus(y, x, w, phi.T)
    assert np.array_equal(ka, kb) and sa == sb


def test_consensus_residuals_bit_for_bit_numpy(rng):
    """The consensus residuals |φᵢ·θ − xᵢ| of the compiled kernel against numpy's product
    (OpenBLAS's fused multiply-adds) on hypotheses through half-pixel points, bit for bit."""
    from forkpilot.vision.pipeline import _hypotheses, _triple_cols
    from forkpilot.vision.rls import regressor

    for n in (4, 7, 12):
        y = 124.5 + 10.0 * np.arange(n)
        x = np.round(rng.normal(150, 40, n)) + 0.5
        phi = regressor(y)
        hyp = np.ascontiguousarray(_hypotheses(phi[1], x, *_triple_cols(n)).T)
        ref = np.abs(phi.T @ hyp.T - x[:, None])
        got = np.array([[kernels._residual(phi, i, hyp, t, x) for t in range(len(hyp))] for i in range(n)])
        assert np.array_equal(got, ref)
