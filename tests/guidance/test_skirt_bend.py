"""Skirting in a bend: the road carried on as the arc the truck drove, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus import schema as s
from forkpilot.guidance.config import default_config
from forkpilot.guidance.path import PathGenerationNode, arc_points
from forkpilot.vehicle.spec import default_spec

from guidance_harness import MS, run_loop

SPEC = default_spec()
CFG = default_config()
R_LANE = 20.0  # lane-centre radius of the bend [m] (the van's bend of `obstacles`)
CENTRE = np.array([0.0, -R_LANE])  # a right bend starting at the origin, heading +x


@settings(max_examples=60, deadline=None)
@given(kappa=st.floats(-0.2, 0.2), psi0=st.floats(-math.pi, math.pi), length=st.floats(0.1, 30.0))
def test_arc_points_lie_on_the_closed_form_circle(kappa, psi0, length):
    p0 = np.array([1.0, -2.0])
    pts, head = arc_points(p0, psi0, kappa, length)
    u = np.linspace(0.0, length, len(pts))
    np.testing.assert_allclose(head, psi0 + kappa * u, atol=1e-12)
    if abs(kappa) < 1e-9:
        np.testing.assert_allclose(pts, p0 + u[:, None] * np.array([math.cos(psi0), math.sin(psi0)]), atol=1e-9)
        return
    centre = p0 + np.array([-math.sin(psi0), math.cos(psi0)]) / kappa
    np.testing.assert_allclose(np.hypot(*(pts - centre).T), 1.0 / abs(kappa), atol=1e-9 / min(1.0, abs(kappa)))
    # and the arc length between samples is the step along u (chords of a circle: 2/κ·sin(κΔu/2))
    du = u[1] - u[0]
    chord = np.hypot(*np.diff(pts, axis=0).T)
    np.testing.assert_allclose(chord, 2.0 / abs(kappa) * abs(math.sin(kappa * du / 2.0)), atol=1e-9)


def _lane_pose(s_m: float) -> tuple[float, float, float]:
    """Pose on the lane centre: 20 m straight towards the origin, then the R 20 m right bend."""
    if s_m <= 0:
        return s_m, 0.0, 0.0
    a = s_m / R_LANE
    return R_LANE * math.sin(a), -R_LANE + R_LANE * math.cos(a), -a


def test_driven_curvature_of_a_circle_is_one_over_the_radius():
    gen = PathGenerationNode(SPEC, CFG)
    for k in range(150):  # 1 m/s, an update every 0.1 s: 15 m of it in the bend
        t = k * 100 * MS
        x, y, th = _lane_pose(k * 0.1)
        odo = s.Odometry(t_ns=t, pose=s.Pose2D(x, y, th), speed_mps=1.0, yaw_rate_radps=-1.0 / R_LANE, steer_rad=0.0, distance_m=k * 0.1)
        gen.update(t, {"vehicle/odometry": [odo]})
    assert gen.driven_curvature() == pytest.approx(-1.0 / R_LANE, rel=1e-3)


def test_road_arc_is_the_closed_form_circle_in_the_truck_frame():
    gen = PathGenerationNode(SPEC, CFG)
    gen._bend_hold = (0.0, 0.0, 0.0, -1.0 / R_LANE)  # the lane at the bend's start
    pose = _lane_pose(6.0)
    pose = (pose[0] + 0.3 * math.sin(pose[2]), pose[1] - 0.3 * math.cos(pose[2]), pose[2] + 0.2)  # off the lane, yawed
    x = np.arange(-0.5, 8.0, 0.25)
    y, dy = gen.road_arc(pose, x)
    c, sn = math.cos(pose[2]), math.sin(pose[2])
    world = np.stack([pose[0] + c * x - sn * y, pose[1] + sn * x + c * y], axis=1)
    np.testing.assert_allclose(np.hypot(*(world - CENTRE).T), R_LANE, atol=2e-3)
    # the slope is the circle's tangent there, seen from the truck
    a = np.arctan2(world[:, 0] - CENTRE[0], world[:, 1] - CENTRE[1])
    np.testing.assert_allclose(np.arctan(dy), -a - pose[2], atol=2e-3)


def _bend_world(hidden_from_m: float, hidden_to_m: float):
    """Lane centre and right verge (1.5 m right of it) polylines, the verge cut where it is hidden
    (along-lane arc length from the bend's start)."""
    s_all = np.arange(-20.0, 2.5 * R_LANE + 1e-9, 0.2)
    poses = np.array([_lane_pose(v) for v in s_all])
    normal = np.stack([-np.sin(poses[:, 2]), np.cos(poses[:, 2])], axis=1)  # left of travel
    lane = poses[:, :2]
    verge = lane - CFG.path.verge_offset_m * normal
    shown = (s_all < hidden_from_m) | (s_all > hidden_to_m)
    return lane, verge[shown], s_all, shown


def _box(s0_m: float, s1_m: float, lat0_m: float, lat1_m: float) -> np.ndarray:
    """Outline of an object on the bend between lane arc lengths s0..s1 and lateral offsets
    lat0..lat1 from the lane centre (left positive), its long sides along the bend."""
    a = np.linspace(s0_m, s1_m, 10) / R_LANE
    inner = np.stack([CENTRE[0] + (R_LANE + lat0_m) * np.sin(a), CENTRE[1] + (R_LANE + lat0_m) * np.cos(a)], axis=1)
    outer = np.stack([CENTRE[0] + (R_LANE + lat1_m) * np.sin(a), CENTRE[1] + (R_LANE + lat1_m) * np.cos(a)], axis=1)
    return np.concatenate([inner, outer[::-1]])


def _drive_past_a_van(monkeypatch=None, tangent=False):
    # the van of `obstacles`: 4.5 m long, 0.5 m right of the lane centre to 2.4 m (over the verge),
    # 18 m into the R 20 m right bend; the verge behind it (and 1 m before, in its shadow) unseen
    s0, s1 = 18.0 - 2.25, 18.0 + 2.25
    van = _box(s0, s1, -0.5, -2.4)
    lane, verge, _, _ = _bend_world(s0 - 1.0, s1 + 1.0)
    if tangent:
        # the previous reading: the remembered road carried on as its tangent at the memory's end
        monkeypatch.setattr(PathGenerationNode, "_road_arc_now", lambda self, t_ns: None)
    rows, gen, _ = run_loop(SPEC, CFG, verge, lane, 70.0, start=(-20.0, 0.0, 0.0), obstacles=[van])
    t, x, y, th, cross, speed, clr = rows.T
    ang = np.arctan2(x - CENTRE[0], y - CENTRE[1])
    s_lane = np.where(x > 0, ang * R_LANE, x)  # along-lane arc length of P
    r_off = np.hypot(x - CENTRE[0], y - CENTRE[1]) - R_LANE  # closed-form offset from the lane (left +)
    return s_lane, r_off, clr, gen, (s0, s1)


def test_a_verge_hidden_by_an_obstacle_in_a_bend_is_skirted_on_the_driven_arc():
    """The van's case at the core: the skirt keeps the clearance and the truck is back on the
    lane's arc (closed form, |r − R|) past it; the tangent reading turns off the bend."""
    s_lane, r_off, clr, gen, (s0, s1) = _drive_past_a_van()
    assert clr.min() >= 0.3  # shapely footprint to the van [m]
    beside = (s_lane > s0) & (s_lane < s1)
    assert r_off[beside].max() > 0.3  # shifted left, round it
    assert s_lane[-1] > s1 + 12.0  # drove on past it
    after = s_lane > s1 + 8.0
    assert np.abs(r_off[after]).max() < 0.10  # back on the lane's arc
    assert gen.last_status == "road"


def test_the_tangent_reading_fails_the_same_drive(monkeypatch):
    """Control: with the road carried on as the tangent at the memory's end (the earlier code)
    the same drive does not get back onto the lane's arc past the van, or stops beside it."""
    s_lane, r_off, clr, _, (_, s1) = _drive_past_a_van(monkeypatch, tangent=True)
    after = s_lane > s1 + 8.0
    ok = clr.min() >= 0.3 and s_lane[-1] > s1 + 12.0 and np.abs(r_off[after]).max() < 0.10
    assert not ok


def _gen_on_a_straight(verge_y_m: float = -2.0) -> PathGenerationNode:
    """A path generation node that has driven 6 m along a straight verge at y = ``verge_y_m``."""
    from guidance_harness import straight_verge, verge_estimate

    gen = PathGenerationNode(SPEC, CFG)
    verge = straight_verge(verge_y_m)
    for k in range(60):
        t = k * 100 * MS
        pose = (k * 0.1, 0.0, 0.0)
        odo = s.Odometry(t_ns=t, pose=s.Pose2D(*pose), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=k * 0.1)
        gen.update(t, {"vehicle/odometry": [odo], "vision/verge": verge_estimate(t, pose, verge)})
    return gen


@pytest.mark.parametrize("inside_m, beyond_m, hidden", [(0.9, 1.0, True), (0.9, None, False), (None, 1.0, False), (0.2, 0.2, False), (0.9, 0.4, False)])
def test_an_obstacle_hides_the_verge_only_across_it(inside_m, beyond_m, hidden):
    """The verge 2 m right of the truck's axis, cells 4 m ahead `inside_m` inside it (towards the
    road) and `beyond_m` beyond it: the verge is hidden only by something reaching
    ``skirt_verge_hidden_m`` (0.5 m) both sides (the van: 0.9 m inside, 1.0 m beyond), not by
    something beside it on one side or by a narrow thing on it (a person, 0.5 m wide)."""
    gen = _gen_on_a_straight(-2.0)
    pose = gen._poses[-1][1:4]
    cells = {}
    for off in (inside_m, None if beyond_m is None else -beyond_m):
        if off is not None:
            cells[(int(math.floor((pose[0] + 4.0) / 0.1)), int(math.floor((-2.0 + off) / 0.1 + 0.5)))] = [0, 1.0]
    gen._obs_ir = cells
    assert gen.hides_verge(gen._poses[-1][0], pose) is hidden
