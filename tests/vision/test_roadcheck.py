"""The node's road-edge check (``forkpilot.vision.roadcheck``) against ground geometry drawn
through the camera model, and the odometry motion of the held verge (``forkpilot.vision.motion``)
against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus.schema import Pose2D
from forkpilot.vehicle.mounts import project_truck_points
from forkpilot.vehicle.spec import default_spec
from forkpilot.vision.config import default_config
from forkpilot.vision.ground import lateral_heading, working_mount
from forkpilot.vision.motion import apply, arc_pose, compose, held_warp, invert, relative_pose
from forkpilot.vision.pipeline import COL_CENTRES, GRID_COLS, GRID_ROWS, ROW_CENTRES
from forkpilot.vision.roadcheck import road_edge_problem, road_widths_m

MOUNT = default_spec().sensors.camera
WM = working_mount(MOUNT)


def _line_coeffs(y_m: float, heading_rad: float = 0.0) -> tuple[float, float, float]:
    """Image quadratic (least squares) of the ground line through (0, y_m) at the given heading,
    drawn through the camera model over 3-12 m ahead."""
    x = np.linspace(3.0, 12.0, 60)
    pts = np.stack([x, y_m + x * math.tan(heading_rad), np.zeros_like(x)], axis=1)
    uv, _ = project_truck_points(WM, pts)
    a, b, c = np.polyfit(uv[:, 1], uv[:, 0], 2)
    return float(a), float(b), float(c)


def _ground_of_pixels(uv: np.ndarray) -> np.ndarray:
    """Ground points (N, 2) of pixels (N, 2) by bisection on the forward model
    (project_truck_points), a second method against the ray intersection the check uses."""
    uv = np.atleast_2d(uv)
    n = len(uv)
    lo, hi = np.full(n, 0.5), np.full(n, 200.0)
    for _ in range(60):  # the row falls monotonically with the distance ahead
        mid = 0.5 * (lo + hi)
        v = project_truck_points(WM, np.stack([mid, np.zeros(n), np.zeros(n)], axis=1))[0][:, 1]
        lo, hi = np.where(v > uv[:, 1], mid, lo), np.where(v > uv[:, 1], hi, mid)
    x = 0.5 * (lo + hi)
    ylo, yhi = np.full(n, -100.0), np.full(n, 100.0)
    for _ in range(60):  # the column falls monotonically with the lateral offset (left positive)
        mid = 0.5 * (ylo + yhi)
        u = project_truck_points(WM, np.stack([x, mid, np.zeros(n)], axis=1))[0][:, 0]
        ylo, yhi = np.where(u > uv[:, 0], mid, ylo), np.where(u > uv[:, 0], yhi, mid)
    return np.stack([x, 0.5 * (ylo + yhi)], axis=1)


def test_clearance_matches_the_truck_spec():
    """The shipped clearance is half the truck's width."""
    assert default_config().road_check.clearance_m == pytest.approx(default_spec().geometry.width_m / 2)


@pytest.mark.parametrize(
    "side, y_m, problem",
    [("right", -1.5, False), ("right", -0.6, False), ("right", -0.3, True), ("right", 0.8, True),
     ("left", 1.5, False), ("left", 0.3, True), ("left", -0.8, True)],
)
def test_verge_must_pass_beside_the_truck(side, y_m, problem):
    """A verge parallel to the truck at y_m: beside the truck by at least half its width on the
    verge's side passes; nearer, or on the other side, the verge runs under the truck."""
    cfg = default_config().road_check
    coeffs = _line_coeffs(y_m)
    (y4,), _ = lateral_heading(coeffs, MOUNT, (cfg.clearance_at_m,))
    assert y4 == pytest.approx(y_m, abs=0.02)  # the drawn line is where it was put
    windows = np.ones((GRID_ROWS, GRID_COLS), dtype=bool)
    got = road_edge_problem(coeffs, windows, side, MOUNT, cfg, predicted=False)
    assert (got is not None) == problem
    if problem:
        assert "under the truck" in got


def test_tight_left_bend_outer_verge_passes():
    """The outer (right) verge of an R 8 m left bend of a 3.6 m lane, the truck 1.5 m inside it on
    the lane's circle: at 4 m ahead that verge is 0.65 m beside the axis, so it passes."""
    r_path, r_verge = 8.0 + 1.8 - 1.5, 8.0 + 1.8
    x = np.linspace(3.0, 9.0, 60)
    y = r_path - np.sqrt(r_verge**2 - x**2)  # the circle about (0, r_path), right of the truck
    uv, _ = project_truck_points(WM, np.stack([x, y, np.zeros_like(x)], axis=1))
    coeffs = tuple(float(c) for c in np.polyfit(uv[:, 1], uv[:, 0], 2))
    (y4,), _ = lateral_heading(coeffs, MOUNT, (4.0,))
    # the image quadratic fitted to the circle's image over 3-9 m is within 0.15 m of it at 4 m
    assert y4 == pytest.approx(r_path - math.sqrt(r_verge**2 - 16.0), abs=0.15)
    assert road_edge_problem(coeffs, np.ones((GRID_ROWS, GRID_COLS), bool), "right", MOUNT, default_config().road_check, False) is None


def _band_windows(y_verge_m: float, y_far_m: float) -> np.ndarray:
    """Windows whose centre lies on the ground between the verge (right) and the far edge (left)."""
    vv, uu = np.meshgrid(ROW_CENTRES, COL_CENTRES, indexing="ij")
    yg = _ground_of_pixels(np.stack([uu.ravel(), vv.ravel()], axis=1))[:, 1].reshape(vv.shape)
    return (y_verge_m < yg) & (yg < y_far_m)


def test_road_width_from_the_windows():
    """A 3 m road to the left of a verge 1.5 m right of the truck: each row whose far edge is in
    view measures 3 m to within the window grid (one window = the ground width of 10 px there);
    where the road reaches the left border the width is only bounded (inf)."""
    y_v, w = -1.5, 3.0
    win = _band_windows(y_v, y_v + w)
    coeffs = _line_coeffs(y_v)
    got = road_widths_m(coeffs, win, "right", MOUNT)
    measured = np.isfinite(got)
    assert measured.sum() >= 6
    for i in np.nonzero(measured)[0]:
        x_row = _ground_of_pixels(np.array([[160.0, ROW_CENTRES[i]]]))[0, 0]
        cell = 10.0 * x_row / WM.fx  # ground width of one window at that row
        assert abs(got[i] - w) <= cell + 0.05, (i, got[i])
    # a road much wider than the view reaches the border in every row
    wide = road_widths_m(coeffs, _band_windows(y_v, y_v + 30.0), "right", MOUNT)
    assert np.isinf(wide).all()


def test_width_contradiction_only_for_a_held_verge():
    cfg = default_config().road_check
    y_v = -1.5
    coeffs = _line_coeffs(y_v)
    narrow = _band_windows(y_v, y_v + 2.5)
    assert road_edge_problem(coeffs, narrow, "right", MOUNT, cfg, predicted=False) is None
    got = road_edge_problem(coeffs, narrow, "right", MOUNT, cfg, predicted=True)
    assert got is not None and "road" in got and "wide" in got
    assert road_edge_problem(coeffs, _band_windows(y_v, y_v + 6.0), "right", MOUNT, cfg, predicted=True) is None
    off = cfg.model_copy(update={"min_road_width_m": 0.0})
    assert road_edge_problem(coeffs, narrow, "right", MOUNT, off, predicted=True) is None


def test_road_check_config_is_validated():
    from forkpilot.errors import ConfigError
    from forkpilot.vision.config import parse_config

    for key, bad in (("clearance_m", -0.1), ("width_rows", 0), ("min_road_width_m", 50.0)):
        data = default_config().model_dump(mode="json")
        data["road_check"][key] = bad
        with pytest.raises(ConfigError, match=f"road_check.{key}"):
            parse_config(data)
    data = default_config().model_dump(mode="json")
    data["motion"]["max_step_m"] = 0.0
    with pytest.raises(ConfigError, match="motion.max_step_m"):
        parse_config(data)


# ------------------------------------------------------------------ motion

poses = st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi))


@given(poses, poses)
@settings(max_examples=60, deadline=None)
def test_relative_pose_round_trip(a, b):
    """relative_pose(p0, p1) composed onto p0 gives p1 back, and inverting it undoes it."""
    p0, p1 = Pose2D(*a), Pose2D(*b)
    d = relative_pose(p0, p1)
    back = compose(a, d)
    assert back[0] == pytest.approx(b[0], abs=1e-9) and back[1] == pytest.approx(b[1], abs=1e-9)
    assert math.remainder(back[2] - b[2], math.tau) == pytest.approx(0.0, abs=1e-9)
    ident = compose(d, invert(d))
    assert np.allclose([ident[0], ident[1], math.remainder(ident[2], math.tau)], 0.0, atol=1e-9)


@given(st.floats(-0.5, 0.5), st.floats(0.0, 5.0))
@settings(max_examples=60, deadline=None)
def test_arc_pose_on_the_circle(kappa, ds):
    """The pose after ds along a circle of curvature kappa from the origin: on the circle about
    (0, 1/kappa), at heading kappa·ds (the straight line when kappa is 0)."""
    x, y, th = arc_pose(kappa, ds)
    assert th == pytest.approx(kappa * ds, abs=1e-12)
    if abs(kappa) < 1e-6:
        assert x == pytest.approx(ds, abs=1e-6) and abs(y) < 1e-5
    else:
        assert math.hypot(x, y - 1.0 / kappa) == pytest.approx(1.0 / abs(kappa), rel=1e-9)


def _held_pixels():
    coeffs = _line_coeffs(-2.0, heading_rad=-0.2)
    v = np.arange(125.0, 240.0, 10.0)
    a, b, c = coeffs
    return np.stack([a * v * v + b * v + c, v], axis=1)


def test_warp_is_identity_when_the_truck_drives_the_proposed_circle():
    """Truck on the follower's arc: the held verge stays where it was in the image."""
    kappa, ds = -0.08, 0.1
    warp = held_warp(MOUNT, arc_pose(kappa, ds), kappa, ds)
    uv = _held_pixels()
    assert np.allclose(warp(uv), uv, atol=1e-6)


def test_warp_turns_the_verge_with_the_truck():
    """The truck went straight while the follower turned right by kappa·ds: every ground point of
    the held verge is where the follower's move puts it, seen from the straight-driven truck
    (closed form with explicit rotation matrices), so the verge moves further right."""
    kappa, ds = -0.08, 0.5
    uv = _held_pixels()
    warp = held_warp(MOUNT, (ds, 0.0, 0.0), kappa, ds)
    got = warp(uv)
    g = _ground_of_pixels(uv)
    phi = kappa * ds
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    follower = np.array([math.sin(phi) / kappa, (1 - math.cos(phi)) / kappa])
    expect_g = g @ rot.T + follower - np.array([ds, 0.0])
    expect, _ = project_truck_points(WM, np.concatenate([expect_g, np.zeros((len(g), 1))], axis=1))
    assert np.allclose(got, expect, atol=0.05)
    assert (got[:, 0] > uv[:, 0]).all()  # a right turn of the verge: further right in the image
    assert np.allclose(apply((0.0, 0.0, 0.0), g), g)


def test_node_beyond_border_overrides_only_the_nodes_tracker():
    """node.beyond_border switches the border rules of the node's tracker; the method's own setting
    (what detect / eval use) is untouched, and unset it is the method's."""
    from forkpilot.vision.node import VisionNode

    base = default_config()
    paper = base.methods["paper"].beyond_border
    for bb, expect in ((True, True), (False, False), (None, paper)):
        cfg = base.model_copy(update={"node": base.node.model_copy(update={"beyond_border": bb})})
        node = VisionNode(cfg, method="paper")
        assert node.tracker.method.beyond_border is expect
        assert node.config.methods["paper"].beyond_border is paper
