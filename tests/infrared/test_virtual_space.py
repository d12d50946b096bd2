"""Virtual space: hulls, exact Minkowski configuration space, separation, arcs, the whole pipeline."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.infrared.config import default_config, with_overrides
from forkpilot.infrared.virtual_space import (
    arc_poses,
    bound_vertices,
    box,
    build_virtual_space,
    classify,
    convex_hull,
    grow_obstacle,
    merge_hulls,
    minkowski_sum,
    pad_footprint,
    polygon_area,
    rotate,
    separation,
)
from forkpilot.vehicle.spec import default_spec

VS = default_config().virtual_space
FOOTPRINT = np.array(default_spec().geometry.footprint)


def test_u_shaped_cul_de_sac_hull():
    # Boost.Geometry's convex-hull case: a 9-point closed U ring -> a 5-point closed hull, area 12
    ring = np.array([(0, 0), (0, 4), (1, 4), (1, 1), (2, 1), (2, 4), (3, 4), (3, 0), (0, 0)], float)
    assert len(ring) == 9
    hull = convex_hull(ring)
    closed = np.vstack([hull, hull[:1]])
    assert len(closed) == 5
    assert polygon_area(hull) == pytest.approx(12.0)
    assert shapely.Polygon(ring).area == pytest.approx(9.0)  # the concave outline: 12 less the 1 x 3 notch


def test_configuration_space_box():
    grown = minkowski_sum(box(9, -1, 11, 1), -box(-2, -0.5, 2, 0.5))
    assert tuple(grown.min(axis=0)) + tuple(grown.max(axis=0)) == pytest.approx((7, -1.5, 13, 1.5))
    assert polygon_area(grown) == pytest.approx(18.0)


def test_footprint_padding_is_square_not_a_disc():
    padded = pad_footprint(box(-1, -1, 1, 1), 0.5)
    assert tuple(padded.min(axis=0)) + tuple(padded.max(axis=0)) == pytest.approx((-1.5, -1.5, 1.5, 1.5))
    assert polygon_area(padded) == pytest.approx(9.0)  # a disc buffer would give 9 - (4 - pi)/4 = 8.785
    assert shapely.Polygon(box(-1, -1, 1, 1)).buffer(0.5).area == pytest.approx(9 - (4 - np.pi) * 0.25, rel=1e-3)


def test_minkowski_matches_shapely_union_of_translates(rng):
    # second method: union of the obstacle translated to every vertex and along every edge of -F
    for _ in range(5):
        a = convex_hull(rng.uniform(-1, 1, (8, 2)))
        b = convex_hull(rng.uniform(-0.5, 0.5, (6, 2)))
        ours = shapely.Polygon(minkowski_sum(a, b))
        pieces = [shapely.affinity.translate(shapely.Polygon(a), *v) for v in b]
        ref = shapely.convex_hull(shapely.union_all(pieces))
        assert ours.symmetric_difference(ref).area < 1e-9


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    x=st.floats(-4, 4), y=st.floats(-4, 4), th=st.floats(-np.pi, np.pi), seed=st.integers(0, 10_000)
)
def test_separation_decides_c_space_membership(x, y, th, seed):
    rng = np.random.default_rng(seed)
    obstacle = convex_hull(rng.uniform(-1.0, 1.0, (6, 2)) + rng.uniform(-1, 1, 2))
    rect = (float(FOOTPRINT[:, 0].min()), float(FOOTPRINT[:, 1].min()), float(FOOTPRINT[:, 0].max()), float(FOOTPRINT[:, 1].max()))
    gap = float(separation(np.array([[x, y, th]]), rect, obstacle)[0])
    placed = shapely.Polygon(rotate(FOOTPRINT, th) + [x, y])
    true_dist = placed.distance(shapely.Polygon(obstacle))
    grown = shapely.Polygon(grow_obstacle(obstacle, FOOTPRINT, th))
    inside = grown.contains(shapely.Point(x, y))
    if abs(gap) > 1e-9 and true_dist > 1e-9:
        assert (gap < 0) == inside == (true_dist == 0)
    assert gap <= true_dist + 1e-9  # a lower bound of the true distance: conservative clearance
    if true_dist > 0:
        assert gap > 0


def test_bound_vertices_contains_and_caps(rng):
    ang = np.sort(rng.uniform(0, 2 * np.pi, 60))
    pts = np.stack([2.0 * np.cos(ang), 0.7 * np.sin(ang)], axis=1)  # an elliptic obstacle outline
    hull = convex_hull(pts)
    assert len(hull) > 16
    b = bound_vertices(hull, 16)
    assert len(b) == 16
    assert shapely.Polygon(b).buffer(1e-9).contains(shapely.Polygon(hull))
    # a circle's circumscribed 16-gon is 1.3 % larger; an irregular hull a little more
    assert shapely.Polygon(b).area < 1.08 * shapely.Polygon(hull).area
    assert np.array_equal(bound_vertices(box(0, 0, 1, 1), 16), box(0, 0, 1, 1))


def test_arc_poses_closed_form():
    k, length = 0.5, 2.0
    p = arc_poses(k, length, 0.1)
    chord = np.hypot(p[-1, 0], p[-1, 1])
    assert chord == pytest.approx(2.0 / k * np.sin(k * length / 2.0))
    assert p[-1, 2] == pytest.approx(k * length)
    assert np.allclose(np.hypot(p[:, 0], p[:, 1] - 1.0 / k), 1.0 / k)  # on the circle of radius 1/k


def test_merging_closes_narrow_gaps():
    a, b = box(3, -1.0, 3.2, -0.2), box(3, 0.3, 3.2, 1.0)
    assert len(merge_hulls([a, b], 1.1)) == 1  # 0.5 m gap: the truck cannot pass, no cul-de-sac
    c = box(3, 2.5, 3.2, 3.0)
    assert len(merge_hulls([a, c], 1.1)) == 2


def _stripe_scene(boxes, x_ground=4.4, n=640):
    """Stripe points of a laser plane tilted down (truck frame): ground trace at x_ground, boxes
    (ymin, ymax, x_face) cut the plane at their face, at the plane's height there."""
    y = np.linspace(-2.0, 2.0, n)
    x = np.full(n, x_ground)
    z = np.zeros(n)
    slope = np.tan(0.12)
    for ymin, ymax, xf in boxes:
        m = (y >= ymin) & (y <= ymax)
        x[m] = xf
        z[m] = (x_ground - xf) * slope
    return np.stack([x, y, z], axis=1)


def test_classification_ground_and_obstacles():
    pts = _stripe_scene([(-0.3, 0.3, 3.0)])
    kept, obst, oxy = classify(pts, VS)
    truth = np.abs(pts[:, 1]) <= 0.3
    # the running median moves the boundary by at most half its window
    assert np.sum(obst != truth) <= VS.median_window
    assert np.allclose(oxy[:, 0], 3.0)


def test_drop_off_is_placed_on_its_near_side():
    cam = np.array([1.45, 0.0, 0.9])
    hole = np.array([[4.0, 0.0, -0.5]])
    _, obst, oxy = classify(np.repeat(hole, 5, axis=0), with_overrides(default_config(), "virtual_space", median_window=1).virtual_space, cam)
    assert obst.all()
    t = 0.9 / (0.9 + 0.5)
    assert oxy[0, 0] == pytest.approx(1.45 + t * (4.0 - 1.45))


def test_clear_scene_keeps_the_preferred_curvature():
    vs = build_virtual_space(_stripe_scene([]), FOOTPRINT, VS, preferred_curvature_1pm=0.11)
    assert not vs.obstacles and vs.nearest_m == np.inf
    assert vs.chosen is not None
    ks = np.linspace(-VS.max_curvature_1pm, VS.max_curvature_1pm, VS.arc_count)
    assert vs.chosen.curvature_1pm == pytest.approx(ks[np.argmin(np.abs(ks - 0.11))])
    assert all(s.state == "vacant" for s in vs.sectors)


def test_box_ahead_blocks_straight_and_a_free_arc_is_chosen():
    vs = build_virtual_space(_stripe_scene([(-0.3, 0.3, 3.0)]), FOOTPRINT, VS)
    front = FOOTPRINT[:, 0].max()
    assert vs.nearest_m == pytest.approx(3.0 - front, abs=1e-6)
    assert len(vs.obstacles) == 1 and len(vs.grown) == 1
    straight = [a for a in vs.arcs if abs(a.curvature_1pm) < 1e-9][0]
    assert not straight.free
    # the straight arc runs into the grown box where the padded front meets the face
    pad = VS.footprint_pad_m
    assert straight.free_length_m == pytest.approx(3.0 - front - pad - VS.min_clearance_m, abs=VS.arc_step_m)
    assert vs.chosen is not None and abs(vs.chosen.curvature_1pm) > 0.2
    assert vs.chosen.clearance_m >= VS.min_clearance_m
    # the grown box holds the point P exactly where the truck (heading 0) would touch the box
    grown = shapely.Polygon(vs.grown[0])
    assert grown.contains(shapely.Point(3.0 - front - pad + 0.01, 0.0))
    assert not grown.contains(shapely.Point(3.0 - front - pad - 0.01, 0.0))
    assert any(s.state == "obstructed" for s in vs.sectors)


def test_wall_across_the_view_means_stop():
    vs = build_virtual_space(_stripe_scene([(-2.0, 2.0, 2.2)]), FOOTPRINT, VS)
    assert vs.chosen is None and vs.stop
    assert vs.nearest_m == pytest.approx(2.2 - FOOTPRINT[:, 0].max(), abs=1e-6)


def test_far_obstacle_beyond_safety_distance_does_not_block():
    cfg = with_overrides(default_config(), "virtual_space", safety_distance_m=1.0).virtual_space
    vs = build_virtual_space(_stripe_scene([(-0.3, 0.3, 4.0)]), FOOTPRINT, cfg)
    assert vs.chosen is not None and vs.chosen.curvature_1pm == pytest.approx(0.0)


def test_garbage_points_are_ignored():
    pts = _stripe_scene([])
    pts[::3] = np.nan
    pts[1::7] = [1e6, 0, 5]
    vs = build_virtual_space(pts, FOOTPRINT, VS)
    assert vs.chosen is not None and not vs.obstacles


def test_present_course_is_checked_like_a_candidate():
    pts = _stripe_scene([(-0.3, 0.3, 3.0)])
    vs = build_virtual_space(pts, FOOTPRINT, VS, preferred_curvature_1pm=0.0)
    straight = [a for a in vs.arcs if abs(a.curvature_1pm) < 1e-9][0]
    assert vs.current.curvature_1pm == 0.0
    assert (vs.current.free, vs.current.free_length_m, vs.current.clearance_m) == (straight.free, straight.free_length_m, straight.clearance_m)
    beside = build_virtual_space(_stripe_scene([(1.2, 1.6, 2.6)]), FOOTPRINT, VS, preferred_curvature_1pm=0.0)
    assert beside.current.free and beside.nearest_m < VS.safety_distance_m
    # the clearance of the straight course is the lateral gap to the padded footprint's side
    pad = VS.footprint_pad_m
    assert beside.current.clearance_m == pytest.approx(1.2 - FOOTPRINT[:, 1].max() - pad, abs=0.02)


def test_adjacent_points_split_where_the_stripe_jumps():
    from forkpilot.infrared.virtual_space import cluster_points, split_sequence

    a = np.stack([np.full(20, 3.0), np.linspace(-0.5, 0.0, 20)], axis=1)
    b = np.stack([np.full(20, 3.5), np.linspace(0.5, 1.0, 20)], axis=1)
    xy = np.vstack([a, b])
    groups = split_sequence(xy, VS.max_gap_m)
    assert [len(g) for g in groups] == [20, 20]
    # the unordered grid grouping (for remembered points) agrees on the shuffled points
    grid = cluster_points(np.random.default_rng(0).permutation(xy), VS.max_gap_m)
    assert sorted(len(g) for g in grid) == [20, 20]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 80), st.integers(1, 9))
def test_running_median_equals_scipy_median_filter(seed, n, window):
    """The stripe's running median (a sorting network for the default window of five) selects the
    same values as scipy's median filter with edge rows repeated, ties included."""
    from scipy.ndimage import median_filter

    from forkpilot.infrared.virtual_space import _running_median

    rng = np.random.default_rng(seed)
    a = np.round(rng.normal(size=(n, 3)), 1)  # rounding makes ties common
    want = a if (window <= 1 or n < 3) else median_filter(a, size=(min(window, n | 1), 1), mode="nearest")
    assert np.array_equal(_running_median(a, window), want)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(-40, 40), min_size=1, max_size=200))
def test_sector_keys_by_counting_equal_np_unique(keys):
    from forkpilot.infrared.virtual_space import _unique_inverse

    k = np.array(keys, dtype=np.int64)
    got_keys, got_inv = _unique_inverse(k)
    want_keys, want_inv = np.unique(k, return_inverse=True)
    assert np.array_equal(got_keys, want_keys) and np.array_equal(got_inv, want_inv)


def test_cached_candidate_arcs_follow_the_closed_form():
    """The tabulated candidate poses are the arcs of arc_poses (x = sin(κs)/κ, y = (1 − cos κs)/κ)."""
    from forkpilot.infrared.virtual_space import _candidate_arcs, arc_poses

    vs = default_config().virtual_space
    ks, s, poses = _candidate_arcs(vs.max_curvature_1pm, vs.arc_count, vs.safety_distance_m, vs.arc_step_m)
    rows = poses.reshape(len(ks), len(s), 3)
    for i, k in enumerate(ks):
        np.testing.assert_allclose(rows[i], arc_poses(float(k), vs.safety_distance_m, vs.arc_step_m), rtol=0, atol=1e-12)
    assert not poses.flags.writeable
