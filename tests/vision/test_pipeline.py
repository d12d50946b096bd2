"""The tracker on synthetic roads rendered through the mount, and its bad-input behaviour."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vision.evaluate import score_frame
from forkpilot.vision.pipeline import VergeTracker, ZoneFeatures, _area_mean, _assemble, _ratio_planes, preprocess, to_working, to_working_zone, window_features
from forkpilot.vision.synth import RoadScene, render
from forkpilot.vision.truth import verge_truth


def test_preprocess_formula():
    rgb = np.array([[[30, 60, 90], [0, 0, 0], [255, 255, 255]]], np.uint8)
    p = preprocess(rgb)
    assert np.allclose(p[0], [90 / 255 + 90 / 180, 0.0, 1.0 + 1 / 3], atol=1e-6)


def test_preprocess_attenuates_a_shadow():
    """A shadow scales every band by k: B/(R+G+B) is unchanged, so P changes far less than B."""
    lit = np.full((1, 1, 3), (120, 110, 130), np.uint8)
    shade = (lit * 0.4).astype(np.uint8)
    dp = abs(preprocess(lit)[0, 0] - preprocess(shade)[0, 0]) / preprocess(lit)[0, 0]
    db = abs(130.0 - float(shade[0, 0, 2])) / 130.0
    # closed form: only the absolute term B/255 changes
    p_lit = 130 / 255 + 130 / 360
    assert np.isclose(dp, (130 - 52) / 255 / p_lit, rtol=1e-5)
    assert dp < 0.6 * db


def test_window_features_equal_reshape_means(rng):
    zone = rng.integers(0, 256, (120, 320, 3), dtype=np.uint8)
    zone[5, 7] = 0  # black pixels (R+G+B = 0) must give ratios of 0, not NaN
    zone[60:70, 100:110] = 0
    f = window_features(zone, ("r", "g", "b", "p", "rn", "gn", "std"))
    assert np.isfinite(f).all()
    z = zone.astype(float)
    s = np.maximum(z.sum(axis=2), 1.0)
    win = lambda a: a.reshape(12, 10, 32, 10).mean(axis=(1, 3))  # noqa: E731
    i = z.sum(axis=2) / 765
    ref = [win(z[..., 0] / 255), win(z[..., 1] / 255), win(z[..., 2] / 255), win(z[..., 2] / 255 + z[..., 2] / s),
           win(z[..., 0] / s), win(z[..., 1] / s), np.sqrt(win(i * i) - win(i) ** 2)]
    assert np.allclose(f, np.stack(ref, axis=-1), atol=1e-5)
    # texture energy: central differences of the intensity (OpenCV ksize=1 Sobel, reflected border)
    g = window_features(zone, ("grad",))[..., 0]
    ip = np.pad(i, 1, mode="reflect")
    energy = np.abs(ip[1:-1, 2:] - ip[1:-1, :-2]) + np.abs(ip[2:, 1:-1] - ip[:-2, 1:-1])
    assert np.allclose(g, win(energy), atol=1e-5)
    # the band profile of a window row is the mean over its 10 pixel rows
    zf = ZoneFeatures(zone, ("r", "p"))
    b = zf.band(np.array([3]), np.array([[7, 8, 200]]))
    assert np.allclose(b[0, :, 0], z[30:40, [7, 8, 200], 0].mean(axis=0) / 255, atol=1e-5)


@pytest.mark.parametrize("features", [("r", "p"), ("p",), ("p", "b"), ("b", "r", "p")])
def test_single_resize_paper_features_equal_the_separate_planes(features, rng):
    """Without band profiles, R and P come from one area resize of the planes R, B/S, B: the same
    window means, bit for bit, as the separate RGB and B/S resizes, for 8-bit and float zones
    (black pixels included), and within float32 rounding of the float64 window means."""
    zone = rng.integers(0, 256, (120, 320, 3)).astype(np.uint8)
    zone[:10, :40] = 0
    for z in (zone, zone.astype(np.float32) * 0.9 + 0.3):
        f, ratio, names = _ratio_planes(z, features)  # the separate RGB and B/S area resizes
        ref = _assemble(_area_mean(f, (32, 12)), _area_mean(ratio, (32, 12)), names, features)
        one = ZoneFeatures(z, features, bands=False)
        assert np.array_equal(one.windows, ref)
        with pytest.raises(RuntimeError):
            one.band(np.array([0]), np.array([[0]]))
    f64 = zone.astype(float)
    s = np.maximum(f64.sum(axis=2), 1.0)
    win = lambda a: a.reshape(12, 10, 32, 10).mean(axis=(1, 3))  # noqa: E731
    plain = {"r": win(f64[..., 0] / 255), "b": win(f64[..., 2] / 255), "p": win(f64[..., 2] / 255 + f64[..., 2] / s)}
    assert np.allclose(ZoneFeatures(zone, features, bands=False).windows, np.stack([plain[k] for k in features], axis=-1), atol=1e-5)


@pytest.mark.parametrize("method", ["paper", "enhanced"])
@pytest.mark.parametrize("side", ["right", "left"])
def test_tracks_a_synthetic_verge(method, side, rng):
    tracker = VergeTracker(side, method)
    errs = []
    for k in range(8):
        scene = RoadScene(width_m=3.5, offset_m=0.2 * np.sin(0.3 * k), curvature_1pm=0.02 * np.cos(0.3 * k))  # smooth motion
        rgb, mask = render(scene, rng)
        res = tracker.process(rgb)
        assert res.verge is not None, res.reason
        s = score_frame(res.verge, res.windows, mask, side).summary()
        errs.append(s["verge_mean_px"])
        assert s["window_f1"] > 0.9
    # window-grid points (paper) sit on the 10 px grid (error below one window); the band refinement
    # reaches pixels, less the lag of the forgetting factor behind a moving road
    assert np.mean(errs) < (8.0 if method == "paper" else 4.0)


def test_left_and_right_are_mirror_images(rng):
    rgb, _ = render(RoadScene(width_m=3.5, offset_m=0.3, curvature_1pm=0.01), rng)
    right = VergeTracker("right", "enhanced").process(rgb).verge
    left = VergeTracker("left", "enhanced").process(np.ascontiguousarray(rgb[:, ::-1])).verge
    a, b, c = right.coeffs
    assert np.allclose(left.coeffs, (-a, -b, 319 - c), atol=1e-6)


def test_shadow_band_is_bridged_by_the_tracker(rng):
    tracker = VergeTracker("right", "paper")
    for k in range(4):
        rgb, mask = render(RoadScene(width_m=3.5, shadow=(4.5 + 0.4 * k, 5.5 + 0.4 * k)), rng)
        res = tracker.process(rgb)
        assert res.verge is not None
        rows, x = verge_truth(mask, "right")
        sel = (rows >= res.verge.rows[0]) & (rows <= res.verge.rows[1])
        assert np.mean(np.abs(res.verge.x_at(rows[sel]) - x[sel])) < 8.0


def test_loss_is_reported_and_recovered(rng):
    tracker = VergeTracker("right", "enhanced")
    rgb, _ = render(RoadScene(width_m=3.5), rng)
    before = tracker.process(rgb).verge
    assert before is not None
    for bad, word in [(np.zeros_like(rgb), "black"), (np.full_like(rgb, 255), "saturated"), (np.full_like(rgb, 90), "uniform")]:
        res = tracker.process(bad)
        assert res.verge is None and word in res.reason
    # an unusable frame is a dropout: the state coasts and the next good frame continues the track
    res = tracker.process(rgb)
    assert res.verge is not None and not res.reinitialised
    assert abs(res.verge.x_at(200.0) - before.x_at(200.0)) < 2.0
    # frames without any road: the tracker coasts on its prediction with a halving confidence for
    # coast_frames frames, then reports the track lost; the next road frame re-initialises
    grass, _ = render(RoadScene(width_m=0.0), rng)
    last = res.verge.confidence
    for k in range(tracker.config.tracker.coast_frames):
        res = tracker.process(grass)
        assert res.verge is not None and res.reason.startswith("coasting") and len(res.verge.points) == 0
        assert np.isclose(res.verge.confidence, last * 0.5 ** (k + 1))
    res = tracker.process(grass)
    assert res.verge is None and "contrast" in res.reason
    res = tracker.process(rgb)
    assert res.verge is not None and res.reinitialised
    res = tracker.process(rng.integers(0, 256, (100, 100, 3), dtype=np.uint8))
    assert res.verge is None and "320x240" in res.reason


def test_supervised_start_and_bad_supervision(rng):
    rgb, mask = render(RoadScene(width_m=3.5), rng)
    t = VergeTracker("right", "paper")
    t.supervise(mask)
    assert t.process(rgb).verge is not None
    bad = mask.astype(float)
    bad[150, 10] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        t.supervise(bad)
    with pytest.raises(ValueError, match="320x240"):
        t.supervise(mask[:100])
    with pytest.raises(ValueError, match="road"):
        t.supervise(np.zeros_like(mask))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["paper", "enhanced"]), st.sampled_from(["left", "right"]))
def test_never_raises_on_arbitrary_frames(seed, method, side):
    """Noise, flat patches, stripes, saturation: a sequence of hostile frames never raises, and every
    result is either a finite verge or null with a reason."""
    r = np.random.default_rng(seed)
    tracker = VergeTracker(side, method)
    road, _ = render(RoadScene(width_m=float(r.uniform(0.0, 6.0)), offset_m=float(r.uniform(-2, 2))), r)
    for k in range(6):
        kind = r.integers(0, 5)
        if kind == 0:
            img = r.integers(0, 256, (240, 320, 3), dtype=np.uint8)
        elif kind == 1:
            img = np.full((240, 320, 3), r.integers(0, 256, 3), np.uint8)
            img[r.integers(120, 240) :, : r.integers(0, 320)] = r.integers(0, 256, 3)
        elif kind == 2:
            img = np.zeros((240, 320, 3), np.uint8)
            img[:, :: r.integers(2, 40)] = 255
        elif kind == 3:
            img = np.clip(road.astype(int) * r.uniform(0.0, 4.0), 0, 255).astype(np.uint8)
        else:
            img = road
        res = tracker.process(img)
        assert res.windows.shape == (12, 32)
        if res.verge is None:
            assert res.reason
        else:
            assert np.all(np.isfinite(res.verge.coeffs)) and 0.0 <= res.verge.confidence <= 1.0
            assert 120 <= res.verge.rows[0] <= res.verge.rows[1] <= 239


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-300.0, 600.0), min_size=3, max_size=12), st.permutations(range(12)))
def test_consensus_interpolants_equal_the_vandermonde_solve(xs, order):
    """The divided-difference quadratics through every triple equal numpy's 3x3 solve."""
    from forkpilot.vision.pipeline import ROW_CENTRES, _interpolants, _triples
    from forkpilot.vision.rls import regressor

    x = np.array(xs)
    y = ROW_CENTRES[np.array(order[: len(x)])]  # one point per window row, as the candidates are
    phi = regressor(y).T
    idx = _triples(len(x))
    ref = np.linalg.solve(phi[idx], x[idx][..., None])[..., 0]
    assert np.allclose(_interpolants(phi[:, 1], x, idx), ref, rtol=1e-9, atol=1e-7)


@pytest.mark.parametrize("size", [(480, 360), (640, 480), (1280, 720), (400, 300), (321, 241), (200, 150), (355, 262)])
def test_zone_only_scaling_equals_scaling_the_whole_frame(size, rng):
    """Area averaging of the lower half alone is exactly the lower half of the scaled frame; when
    shrinking, the zone keeps the unrounded means (within half a level of the 8-bit frame)."""
    import cv2

    w, h = size
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    zone = to_working_zone(img)
    if zone.dtype == np.float32:
        whole = cv2.resize(img.astype(np.float32), (320, 240), interpolation=cv2.INTER_AREA)
        assert np.array_equal(zone, whole[120:])
        assert np.abs(zone - to_working(img)[120:]).max() <= 0.5 + 1e-3
    else:
        assert np.array_equal(zone, to_working(img)[120:])


def test_process_scaled_matches_process_of_the_scaled_frame(rng):
    import cv2

    frames = [cv2.resize(render(RoadScene(offset_m=0.1 * k), rng)[0], (480, 360), interpolation=cv2.INTER_CUBIC) for k in range(4)]
    for method in ("paper", "enhanced"):
        a, b = VergeTracker("right", method), VergeTracker("right", method)
        found = 0
        for f in frames:
            ra, rb = a.process(to_working(f)), b.process_scaled(f)
            assert np.array_equal(ra.windows, rb.windows) and ra.reason == rb.reason
            assert (ra.verge is None) == (rb.verge is None)
            if ra.verge is not None:
                found += 1
                # the only difference is the 8-bit rounding of the scaled levels
                assert np.abs(ra.verge.x_at(np.arange(120, 240)) - rb.verge.x_at(np.arange(120, 240))).max() < 0.5
        assert found >= 3


def test_rival_prior_keeps_the_better_supported_of_the_two_classifiers():
    """With ``rival_prior`` the frame's estimate is the one of two independent runs, the tracked
    classifier and this frame's road-prior classifier, both searched around the same prediction,
    that has more consensus points (then the lower RMS)."""
    import copy

    from forkpilot.vision.config import default_config

    rng = np.random.default_rng(12345)
    cfg = default_config()
    enh = cfg.methods["enhanced"].model_copy(update={"prior_weight": 0.0, "rival_prior": True})
    cfg = cfg.model_copy(update={"methods": {**cfg.methods, "enhanced": enh}})
    plain_cfg = cfg.model_copy(update={"methods": {**cfg.methods, "enhanced": enh.model_copy(update={"rival_prior": False})}})
    tracker = VergeTracker("right", "enhanced", cfg)
    compared = differing = 0
    for k in range(16):
        shadow = [(4.0 + 0.5 * k, 5.0 + 0.5 * k), (2.0, 3.5), None, (3.0, 9.0)][k % 4]
        scene = RoadScene(width_m=3.5, offset_m=0.3 * np.sin(0.9 * k), curvature_1pm=0.02 * np.cos(0.7 * k), shadow=shadow, shadow_gain=0.4, noise=12.0)
        rgb, _ = render(scene, rng)
        a = b = None
        if tracker.tracking:
            tracked = copy.deepcopy(tracker)
            tracked.config, tracked.method = plain_cfg, plain_cfg.methods["enhanced"]
            prior = copy.deepcopy(tracked)
            feats = np.ascontiguousarray(ZoneFeatures(rgb[120:], enh.features, paint=(enh.paint_open_px, enh.paint_min_contrast)).windows[:, ::-1])  # right verge: mirrored grid
            prior.classifier = prior._prior_classifier(feats)
            a, b = tracked.process(rgb), prior.process(rgb)
        res = tracker.process(rgb)
        if a is None or a.verge is None or b.verge is None or a.reinitialised or b.reinitialised:
            continue
        key = lambda v: (len(v.points), -v.rms_px)  # noqa: E731
        want = b if key(b.verge) > key(a.verge) else a
        compared += 1
        differing += len(a.verge.points) != len(b.verge.points)
        assert np.allclose(res.verge.coeffs, want.verge.coeffs, rtol=1e-9, atol=1e-12)
        assert np.array_equal(res.windows, want.windows)
    assert compared >= 10 and differing >= 1


def test_min_lean_is_the_slope_of_a_line_beside_the_truck():
    """The enhanced ``min_lean`` is the image slope, in the 320x240 working image, of a ground
    line parallel to the truck axis at half the truck's width, projected through the vehicle's
    camera mount; the paper method has no such screen."""
    from forkpilot.vehicle.mounts import project_truck_points
    from forkpilot.vehicle.spec import default_spec
    from forkpilot.vision.config import default_config
    from forkpilot.vision.ground import working_mount

    spec = default_spec()
    mount = working_mount(spec.sensors.camera)
    x_m = np.linspace(2.0, 40.0, 200)
    for side in (1.0, -1.0):
        pts = np.stack([x_m, np.full_like(x_m, side * spec.geometry.width_m / 2), np.zeros_like(x_m)], axis=1)
        uv, depth = project_truck_points(mount, pts)
        seen = (depth > 0) & (uv[:, 1] >= 120) & (uv[:, 1] <= 239)
        slope = np.polyfit(uv[seen, 1], uv[seen, 0], 1)[0]
        assert abs(abs(slope) - default_config().methods["enhanced"].min_lean) < 0.005
        assert np.sign(slope) == -side  # a left verge leans right going up the image, a right one left
    assert default_config().methods["paper"].min_lean == 0.0


def test_direction_screen_prefers_a_verge_that_passes_beside_the_truck():
    """Seven points on a vertical image line (a pole, or a car's flank: it would run under the
    truck) and five on a line leaning like a verge: without the screen the consensus is the
    larger vertical set; with it, the leaning set, and the fitted state is held to the bound."""
    from forkpilot.vision.config import default_config
    from forkpilot.vision.pipeline import _LEAN_BOTTOM, ROW_CENTRES

    y = ROW_CENTRES.copy()
    x = np.where(np.arange(12) < 7, 60.0, 200.0 - 1.2 * (y - ROW_CENTRES[7]))
    w = np.ones(12)
    lean_set = set(range(7, 12))
    assert np.polyfit(y[7:], x[7:], 1)[0] < -default_config().methods["enhanced"].min_lean
    cfg = default_config()
    off = cfg.model_copy(update={"methods": {**cfg.methods, "enhanced": cfg.methods["enhanced"].model_copy(update={"min_lean": 0.0})}})
    keep, screened = VergeTracker("left", "enhanced", off)._consensus(y, x, w)
    assert not screened and set(range(7)) <= set(keep.tolist())
    tracker = VergeTracker("left", "enhanced")
    keep, screened = tracker._consensus(y, x, w)
    assert screened and set(keep.tolist()) == lean_set
    # only vertical points: nothing plausible, so the screen is dropped rather than losing the frame
    keep, screened = tracker._consensus(y[:7], x[:7], w[:7])
    assert not screened and len(keep) == 7
    # the state is held to the bound: a fit of a steeper-than-allowed point set ends on it
    tracker.rls.update(y[:7], x[:7] + 0.1 * (y[:7] - 120), w[:7])
    assert tracker.rls.theta @ _LEAN_BOTTOM > -tracker.method.min_lean
    tracker.rls.constrain(_LEAN_BOTTOM, -tracker.method.min_lean)
    assert abs(tracker.rls.theta @ _LEAN_BOTTOM + tracker.method.min_lean) < 1e-9
    a, b, _ = tracker.rls.coeffs()
    assert abs(2 * a * 239 + b + tracker.method.min_lean) < 1e-9  # dx/dy at the bottom row, from the pixel coefficients


def _consensus_reference(y, x, w, a_max_px, lean, tol):
    """The consensus rule written out plainly: one 3x3 solve per triple, then the best inlier set."""
    from itertools import combinations

    from forkpilot.vision.pipeline import _LEAN_BOTTOM
    from forkpilot.vision.rls import regressor

    n = len(y)
    if n <= 3:
        return list(range(n)), False
    phi = regressor(y).T
    a_max = a_max_px * 3600.0
    th = np.linalg.solve((phi.T * w) @ phi + 1e-9 * np.eye(3), (phi.T * w) @ x)
    fits = abs(th[2]) <= a_max and np.abs(phi @ th - x).max() <= tol
    if fits and (lean <= 0 or th @ _LEAN_BOTTOM <= -lean):
        return list(range(n)), lean > 0
    hyps = [np.linalg.solve(phi[list(t)], x[list(t)]) for t in combinations(range(n), 3)]
    ok = [abs(h[2]) <= a_max for h in hyps]
    screened = False
    if lean > 0:
        plausible = [o and h @ _LEAN_BOTTOM <= -lean for o, h in zip(ok, hyps)]
        if any(plausible):
            ok, screened = plausible, True
        elif fits:
            return list(range(n)), False
    if not any(ok):
        return list(range(n)), screened
    best, best_score = None, -np.inf
    for h, o in zip(hyps, ok):
        if not o:
            continue
        res = np.abs(phi @ h - x)
        inl = res <= tol
        score = float(np.sum(w * inl) - 1e-3 * np.sum(res * inl))
        if score > best_score:
            best, best_score = np.nonzero(inl)[0].tolist(), score
    return best, screened


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 12), st.integers(0, 2**31 - 1), st.sampled_from(["paper", "enhanced"]))
def test_consensus_equals_the_plain_triple_by_triple_rule(n, seed, method):
    """The vectorised consensus (divided differences, one residual matrix) returns the inlier set
    and screen flag of the rule evaluated one triple at a time with numpy's solver."""
    r = np.random.default_rng(seed)
    rows = np.sort(r.choice(12, size=n, replace=False))
    from forkpilot.vision.pipeline import ROW_CENTRES

    y = ROW_CENTRES[rows]
    x = 200.0 - 0.8 * (y - 180.0) + r.normal(0.0, 4.0, n)
    out = r.random(n) < 0.3
    x[out] += r.uniform(-80.0, 80.0, out.sum())  # outliers
    w = np.maximum(r.random(n), 0.1)
    tracker = VergeTracker("left", method)
    t, m = tracker.config.tracker, tracker.method
    keep, screened = tracker._consensus(y, x, w)
    ref_keep, ref_screened = _consensus_reference(y, x, w, t.max_abs_curvature, m.min_lean, t.inlier_px)
    assert keep.tolist() == ref_keep and screened == ref_screened
