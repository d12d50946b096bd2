"""Guidance cores against closed forms: stopping distance, pure pursuit on a circle, Stanley,
pre-eminence, expiry, watchdog, latched emergency stop, config errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus import schema as s
from forkpilot.errors import ConfigError
from forkpilot.guidance.central import CentralUnitNode, pick_proposal
from forkpilot.guidance.config import config_from_dict, default_config, with_overrides
from forkpilot.guidance.geometry import arc_coordinates, point_polyline_distance, project_on_polyline, swept_gap_m
from forkpilot.guidance.safety import SafetyNode, speed_for_gap_mps, stopping_distance_m
from forkpilot.guidance.tracking import PathTracker, PathTrackingNode, pure_pursuit_curvature, stanley_steer
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
CFG = default_config()
MS = 1_000_000


def odom(t_ns, x=0.0, y=0.0, th=0.0, v=0.0, yaw=0.0, steer=0.0, valid=True, dist=0.0):
    return s.Odometry(t_ns=t_ns, valid=valid, pose=s.Pose2D(x, y, th), speed_mps=v, yaw_rate_radps=yaw, steer_rad=steer, distance_m=dist)


def proposal(t_ns, pre, k=0.0, v=1.0, life_ms=200, valid=True, stop=False, src="x"):
    return s.CommandProposal(t_ns=t_ns, valid=valid, source=src, preeminence=int(pre), curvature_1pm=k, speed_mps=v, expiry_ns=t_ns + life_ms * MS, stop=stop)


def clear(t_ns, level="clear", limit=2.0):
    return s.SafetyDemand(t_ns=t_ns, level=level, speed_limit_mps=limit)


# ---------------------------------------------------------------- stopping distance


def test_stopping_distance_closed_form():
    # 1 m/s, 1.5 m/s², 0.3 s, 0.3 m: 1/3 + 0.3 + 0.3
    assert stopping_distance_m(1.0, 1.5, 0.3, 0.3) == pytest.approx(1.0 / 3.0 + 0.6, abs=1e-12)
    # 2 m/s: 4/3 + 0.6 + 0.3
    assert stopping_distance_m(2.0, 1.5, 0.3, 0.3) == pytest.approx(4.0 / 3.0 + 0.9, abs=1e-12)
    assert stopping_distance_m(0.0, 1.5, 0.3, 0.3) == pytest.approx(0.3)


@given(st.floats(0.0, 3.0), st.floats(0.2, 5.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
@settings(max_examples=200, deadline=None)
def test_speed_for_gap_inverts_stopping_distance(v, a, t_r, margin):
    gap = stopping_distance_m(v, a, t_r, margin)
    back = speed_for_gap_mps(gap, a, t_r, margin)
    # exact up to the rounding of gap − margin (which dominates only below ~1e-6 m/s)
    assert back == pytest.approx(v, rel=1e-9, abs=1e-6)
    assert stopping_distance_m(back, a, t_r, margin) == pytest.approx(gap, abs=1e-12)


def test_safety_fields_scale_with_speed():
    node = SafetyNode(SPEC, CFG)
    e1, s1, w1 = node.fields(1.0)
    e2, s2, w2 = node.fields(2.0)
    sp, dr = SPEC.safety, SPEC.drive
    assert s1 == pytest.approx(1.0 / (2 * dr.max_decel_mps2) + sp.response_time_s + sp.margin_m)
    assert e2 == pytest.approx(4.0 / (2 * dr.emergency_decel_mps2) + 2 * sp.response_time_s + CFG.safety.estop_margin_m)
    assert w1 == pytest.approx(sp.slow_zone_factor * s1)
    assert e1 < s1 < w1 and s2 > s1


# ---------------------------------------------------------------- geometry


def test_arc_coordinates_on_a_circle():
    r = 5.0
    ang = np.linspace(0.05, 1.2, 9)
    for sign in (1.0, -1.0):
        # points on the arc of radius r turning left (right): s = r·angle, d = 0
        pts = np.stack([r * np.sin(ang), sign * r * (1 - np.cos(ang))], axis=1)
        s_arc, d = arc_coordinates(pts, sign / r)
        np.testing.assert_allclose(s_arc, r * ang, atol=1e-9)
        np.testing.assert_allclose(d, 0.0, atol=1e-9)
        # 0.5 m toward the centre of turn is +0.5 left for a left turn, and -0.5 (right) for a right turn
        inner = np.stack([(r - 0.5) * np.sin(ang), sign * (r - (r - 0.5) * np.cos(ang))], axis=1)
        np.testing.assert_allclose(arc_coordinates(inner, sign / r)[1], sign * 0.5, atol=1e-9)


def test_polyline_projection_and_distance():
    line = np.array([[0.0, 0.0], [10.0, 0.0]])
    s_, d, h, _ = project_on_polyline(line, (3.0, 2.0))
    assert (s_, d, h) == pytest.approx((3.0, 2.0, 0.0))
    assert project_on_polyline(line, (4.0, -1.5))[1] == pytest.approx(-1.5)
    pts = np.array([[5.0, 3.0], [12.0, 0.0], [-3.0, 4.0]])
    np.testing.assert_allclose(point_polyline_distance(pts, line), [3.0, 2.0, 5.0])


# ---------------------------------------------------------------- tracking


def circle_path(r, n=4000, arc=math.pi):
    a = np.linspace(0.0, arc, n)
    return np.stack([r * np.sin(a), r * (1 - np.cos(a))], axis=1)


@pytest.mark.parametrize("r", [3.0, 8.0, 20.0])
def test_pure_pursuit_on_circle_gives_one_over_r(r):
    tracker = PathTracker(SPEC, CFG.tracking, "pure_pursuit")
    xy = circle_path(r)
    # truck on the circle, tangent to it: every chord target gives κ = 1/R exactly
    cmd = tracker.command((0.0, 0.0, 0.0), 1.0, xy, np.full(len(xy), 1.0))
    assert cmd.curvature_1pm == pytest.approx(1.0 / r, rel=2e-3)
    assert cmd.cross_track_m == pytest.approx(0.0, abs=1e-9)
    assert cmd.speed_mps == pytest.approx(1.0)


def test_pure_pursuit_closed_form_and_mirror():
    assert pure_pursuit_curvature(3.0, 4.0) == pytest.approx(2 * 4.0 / 25.0)
    assert pure_pursuit_curvature(3.0, -4.0) == pytest.approx(-8.0 / 25.0)


@pytest.mark.parametrize("r", [4.0, 10.0])
def test_stanley_on_circle_steers_at_the_circle_angle(r):
    # front wheel on the circle of P? On the tricycle, P on a circle of radius R with the front wheel
    # tangent to the path means φ = atan(L/R): place P on the circle and look at the wheel's own path.
    L = SPEC.geometry.wheelbase_m
    rf = math.hypot(r, L)  # the front wheel runs on this circle about the same centre
    a = np.linspace(-0.5, math.pi, 800)
    # the front wheel's circle, centred at (0, r)
    xy = np.stack([rf * np.sin(a), r - rf * np.cos(a)], axis=1)
    # the truck at P = (0, 0), heading 0: its front wheel (L, 0) is on that circle
    tracker = PathTracker(SPEC, CFG.tracking, "stanley")
    cmd = tracker.command((0.0, 0.0, 0.0), 1.0, xy, np.full(len(xy), 1.0))
    assert math.atan(cmd.curvature_1pm * L) == pytest.approx(math.atan(L / r), abs=3e-3)


def test_stanley_law_signs():
    assert stanley_steer(0.0, 0.5, 1.0, 1.5, 0.5) == pytest.approx(-math.atan(1.5 * 0.5 / 1.5))
    assert stanley_steer(0.2, 0.0, 1.0, 1.5, 0.5) == pytest.approx(0.2)


def test_tracker_node_refuses_stale_path():
    node = PathTrackingNode(SPEC, CFG)
    path = s.PathMsg(t_ns=0, xs=(0.0, 5.0), ys=(0.0, 0.0), speeds_mps=(1.0, 1.0))
    out = node.update(100 * MS, {"guidance/path": path, "vehicle/odometry": odom(100 * MS)})["guidance/proposal"]
    assert out.valid and out.speed_mps == pytest.approx(1.0) and out.preeminence == s.Preeminence.VISION
    late = int((CFG.tracking.path_timeout_s + 0.1) * 1e9)
    out = node.update(late, {"guidance/path": path, "vehicle/odometry": odom(late)})["guidance/proposal"]
    # path generation gone: a stop request at the rank it drove at, which beats vision's own proposal
    assert out.valid and out.stop and out.speed_mps == 0.0 and "stale" in out.reason
    vision = proposal(late, s.Preeminence.VISION, v=1.0)
    assert pick_proposal(late, [("guidance/proposal", out), ("vision/proposal", vision)], int(0.5e9))[0] == "guidance/proposal"
    empty = s.PathMsg(t_ns=late, xs=(), ys=())
    out = node.update(late, {"guidance/path": empty, "vehicle/odometry": odom(late)})["guidance/proposal"]
    assert out.valid and out.stop and out.speed_mps == 0.0


def test_tracker_stops_when_path_generation_has_no_road():
    """An invalid path (path generation alive, no road: verge lost or refused) is a stop request
    that beats the vision node's own verge-pursuit proposal; before, it handed the truck to it."""
    node = PathTrackingNode(SPEC, CFG)
    t = 100 * MS
    bad = s.PathMsg(t_ns=t, valid=False, xs=(), ys=(), reason="no verge in memory")
    out = node.update(t, {"guidance/path": bad, "vehicle/odometry": odom(t)})["guidance/proposal"]
    assert out.valid and out.stop and out.speed_mps == 0.0 and "no verge in memory" in out.reason
    vision = proposal(t, s.Preeminence.VISION, v=1.0)
    assert pick_proposal(t, [("guidance/proposal", out), ("vision/proposal", vision)], int(0.5e9))[0] == "guidance/proposal"


# ---------------------------------------------------------------- central unit


def central_inputs(t, props, demand="clear", od=True):
    d = {"safety/demand": clear(t, demand) if isinstance(demand, str) else demand, "vehicle/odometry": odom(t) if od else None}
    d.update(props)
    return d


def test_preeminence_order():
    assert [p.name for p in sorted(s.Preeminence, reverse=True)] == ["SAFETY", "INFRARED", "ULTRASONIC", "VISION", "MISSION"]
    t = 10 * MS
    props = [
        ("guidance/proposal", proposal(t, s.Preeminence.MISSION, k=0.1)),
        ("vision/proposal", proposal(t, s.Preeminence.VISION, k=0.2)),
        ("sonar/proposal", proposal(t, s.Preeminence.ULTRASONIC, k=0.3)),
        ("ir/proposal", proposal(t, s.Preeminence.INFRARED, k=0.4)),
    ]
    # drop the winner one at a time: the next pre-eminence wins each time
    for expect in ("ir/proposal", "sonar/proposal", "vision/proposal", "guidance/proposal"):
        won = pick_proposal(t, props, 500 * MS)
        assert won[0] == expect
        props = [(tp, p) for tp, p in props if tp != expect]
    assert pick_proposal(t, props, 500 * MS) is None


def test_expired_invalid_and_old_proposals_are_ignored():
    t = 1000 * MS
    props = [
        ("ir/proposal", proposal(t - 300 * MS, s.Preeminence.INFRARED, life_ms=200)),  # expired
        ("sonar/proposal", proposal(t, s.Preeminence.ULTRASONIC, valid=False)),
        ("vision/proposal", proposal(t - 600 * MS, s.Preeminence.VISION, life_ms=5000)),  # unexpired but too old
        ("guidance/proposal", proposal(t, s.Preeminence.MISSION, k=0.05)),
    ]
    assert pick_proposal(t, props, 500 * MS)[0] == "guidance/proposal"
    # exactly at expiry it is no longer a candidate
    p = proposal(t, s.Preeminence.INFRARED, life_ms=0)
    assert pick_proposal(t, [("ir/proposal", p)], 500 * MS) is None


def test_central_converts_with_inverse_kinematics():
    node = CentralUnitNode(SPEC, CFG)
    L, R = SPEC.geometry.wheelbase_m, SPEC.geometry.wheel_radius_m
    k, v_goal = 0.5, 1.0
    t = 0
    out = None
    for i in range(400):  # let the traction limiter reach the goal speed
        t = i * 20 * MS
        out = node.update(t, central_inputs(t, {"guidance/proposal": proposal(t, s.Preeminence.MISSION, k=k, v=v_goal)}))["vehicle/actuator_command"]
    steer = math.atan(L * k)
    # the front wheel at full lock would exceed the drive's maximum: here 1 m/s / cos φ < 2 m/s, so no cap
    assert out.steer_rad == pytest.approx(steer, abs=1e-12)
    assert out.wheel_radps == pytest.approx(v_goal / (R * math.cos(steer)), rel=1e-9)  # ik(1, 0.5) = 11.8592
    assert out.wheel_radps == pytest.approx(11.859200, abs=1e-5)
    assert out.source == "guidance/proposal:x"


def test_central_traction_limiter_fires_and_is_reported():
    node = CentralUnitNode(SPEC, CFG)
    out = node.update(0, central_inputs(0, {"guidance/proposal": proposal(0, s.Preeminence.MISSION, v=2.0)}))["vehicle/actuator_command"]
    v = out.wheel_radps * SPEC.geometry.wheel_radius_m
    # first step from rest: jerk-limited to 2·j·dt² (the limiter's own jerk step)
    assert v == pytest.approx(SPEC.drive.max_jerk_mps3 * 2 * 0.02**2, rel=1e-9)
    assert "jerk" in out.limits


def test_central_caps_by_safety_and_stops():
    node = CentralUnitNode(SPEC, CFG)
    node._v0 = node._v1 = 1.0
    t = 0
    out = node.update(t, central_inputs(t, {"guidance/proposal": proposal(t, s.Preeminence.MISSION, v=1.0)}, demand=clear(t, "slow", 0.4)))["vehicle/actuator_command"]
    v = out.wheel_radps * SPEC.geometry.wheel_radius_m
    assert v == pytest.approx(1.0 - CFG.central.stop_decel_mps2 * 0.02)  # braking towards 0.4 at service deceleration
    assert "safety_slow" in out.limits and "deceleration" in out.limits
    out = node.update(t, central_inputs(t, {"guidance/proposal": proposal(t, s.Preeminence.MISSION, v=1.0, k=0.3)}, demand="stop"))["vehicle/actuator_command"]
    assert "safety_stop" in out.limits
    # a controlled stop keeps the winner's steering so the wheel can be set while stopping
    assert out.steer_rad == pytest.approx(math.atan(0.3 * SPEC.geometry.wheelbase_m))
    out = node.update(t, central_inputs(t, {"guidance/proposal": proposal(t, s.Preeminence.MISSION, v=1.0, k=-0.3)}, demand="estop"))["vehicle/actuator_command"]
    assert out.wheel_radps == 0.0 and "safety_estop" in out.limits
    assert out.steer_rad == pytest.approx(math.atan(0.3 * SPEC.geometry.wheelbase_m))  # frozen


@pytest.mark.parametrize("what", ["no_safety", "stale_safety", "stale_odometry", "invalid_odometry", "no_proposal"])
def test_stale_or_invalid_inputs_never_drive(what):
    node = CentralUnitNode(SPEC, CFG)
    node._v0 = node._v1 = 1.0
    t = 1000 * MS
    inp = central_inputs(t, {"guidance/proposal": proposal(t, s.Preeminence.MISSION, v=1.0)})
    if what == "no_safety":
        inp["safety/demand"] = None
    elif what == "stale_safety":
        inp["safety/demand"] = clear(t - int(CFG.central.safety_timeout_s * 1e9) - 1)
    elif what == "stale_odometry":
        inp["vehicle/odometry"] = odom(t - int(CFG.central.odometry_timeout_s * 1e9) - 1)
    elif what == "invalid_odometry":
        inp["vehicle/odometry"] = odom(t, valid=False)
    else:
        inp["guidance/proposal"] = None
    out = node.update(t, inp)["vehicle/actuator_command"]
    v = out.wheel_radps * SPEC.geometry.wheel_radius_m * math.cos(out.steer_rad)
    assert v < 1.0  # slowing down, never speeding up
    for i in range(1, 60):
        out = node.update(t + i * 20 * MS, inp)["vehicle/actuator_command"]
    assert out.wheel_radps == 0.0


def test_wheel_speed_capped_at_large_steering():
    node = CentralUnitNode(SPEC, CFG)
    node._v0 = node._v1 = 2.0
    k = 1.0  # φ = atan(1.275) = 51.9°: the wheel at 2 m/s at P would run at 3.24 m/s
    out = node.update(0, central_inputs(0, {"guidance/proposal": proposal(0, s.Preeminence.MISSION, k=k, v=2.0)}))["vehicle/actuator_command"]
    assert abs(out.wheel_radps) * SPEC.geometry.wheel_radius_m <= SPEC.drive.max_speed_mps + 1e-9
    assert "wheel_speed" in out.limits


# ---------------------------------------------------------------- safety node


def echo_ahead(t_ns, range_m, channel=8, lone=False):
    # channel 8 = sensor 2 (the centre one, facing forward); a reflector is heard by two of the
    # sensor's transducers (channels 8 and 9), a ghost by one (``lone``)
    chans = (channel,) if lone else (channel, channel + 1)
    return s.Echoes(t_ns=t_ns, echoes=tuple(s.Echo(channel=c, tof_s=2 * range_m / 343.0, range_m=range_m + 0.01 * i, amplitude=1.0) for i, c in enumerate(chans)))


def test_a_lone_echo_in_the_emergency_field_gives_a_controlled_stop_not_a_latch():
    """One transducer's echo inside the emergency field (no other transducer of the sensor heard it
    within estop_corroborate_m): a controlled stop, not latched; the same echo heard by two
    transducers latches the emergency stop."""
    mount_x, front = SPEC.sensors.sonar.mounts[2].x_m, SPEC.geometry.front_m
    rng = 0.3 + front - mount_x + 0.05
    node = SafetyNode(SPEC, CFG)
    out = node.update(0, safety_inputs(0, 1.0, echo_ahead(0, rng, lone=True)))["safety/demand"]
    assert out.level == "stop" and node.latched is None and node.emergency_stops == 0
    t = int(1e9)
    assert node.update(t, safety_inputs(t, 0.0))["safety/demand"].level == "clear"  # gone: drives on
    far = s.Echoes(t_ns=0, echoes=(s.Echo(channel=8, tof_s=0.0, range_m=rng, amplitude=1.0), s.Echo(channel=9, tof_s=0.0, range_m=rng + CFG.safety.estop_corroborate_m + 0.05, amplitude=1.0)))
    assert SafetyNode(SPEC, CFG).update(0, safety_inputs(0, 1.0, far))["safety/demand"].level == "stop"
    node = SafetyNode(SPEC, CFG)
    assert node.update(0, safety_inputs(0, 1.0, echo_ahead(0, rng)))["safety/demand"].level == "estop" and node.latched


def safety_inputs(t, v=1.0, echoes=None, obstacles=None, od_valid=True):
    return {
        "vehicle/odometry": odom(t, v=v, valid=od_valid),
        "sonar/echoes": echoes if echoes is not None else s.Echoes(t_ns=t, echoes=()),
        "ir/obstacles": obstacles if obstacles is not None else s.VirtualObstacles(t_ns=t, obstacles=()),
    }


def test_safety_levels_follow_the_fields():
    mount_x = SPEC.sensors.sonar.mounts[2].x_m
    front = SPEC.geometry.front_m
    t = 0
    node = SafetyNode(SPEC, CFG)
    e, st_, sl = node.fields(1.0)
    for gap, level in ((sl + 0.2, "clear"), (0.5 * (st_ + sl), "slow"), (0.5 * (e + st_), "stop")):
        node = SafetyNode(SPEC, CFG)
        rng = gap + front - mount_x
        out = node.update(t, safety_inputs(t, 1.0, echo_ahead(t, rng)))["safety/demand"]
        assert out.level == level, (gap, out)
        if level == "slow":
            sp = SPEC.safety
            assert out.speed_limit_mps == pytest.approx(max(CFG.safety.slow_speed_mps, speed_for_gap_mps(node.last_fields["gap_m"], SPEC.drive.max_decel_mps2, sp.response_time_s, sp.margin_m)))
    # at 2 m/s the emergency field (1.45 m) reaches beyond the sonar's blind zone
    node = SafetyNode(SPEC, CFG)
    e2 = node.fields(2.0)[0]
    out = node.update(t, safety_inputs(t, 2.0, echo_ahead(t, 0.5 * e2 + front - mount_x)))["safety/demand"]
    assert out.level == "estop" and node.emergency_stops == 1
    # an echo inside the blind zone (below min_range_m) is not a measurement
    node = SafetyNode(SPEC, CFG)
    blind = SPEC.sensors.sonar.min_range_m * 0.5
    assert node.update(t, safety_inputs(t, 1.0, echo_ahead(t, blind)))["safety/demand"].level == "clear"


def test_emergency_stop_is_latched():
    node = SafetyNode(SPEC, CFG)
    mount_x, front = SPEC.sensors.sonar.mounts[2].x_m, SPEC.geometry.front_m
    assert node.update(0, safety_inputs(0, 1.0, echo_ahead(0, 0.3 + front - mount_x + 0.05)))["safety/demand"].level == "estop"
    # the obstacle goes away and the truck is at rest: still latched
    for i in range(1, 100):
        t = i * 20 * MS
        out = node.update(t, safety_inputs(t, 0.0))["safety/demand"]
        assert out.level == "estop" and out.speed_limit_mps == 0.0
    node.reset()
    assert node.update(2000 * MS, safety_inputs(2000 * MS, 0.0))["safety/demand"].level == "clear"


def test_controlled_stop_resumes_after_hold():
    node = SafetyNode(SPEC, CFG)
    front = SPEC.geometry.front_m
    # at rest the stop field is the margin (0.3 m): a box 0.2 m ahead of the front edge is inside it
    box = s.Polygon(xs=(front + 0.2, front + 0.5, front + 0.5, front + 0.2), ys=(-0.2, -0.2, 0.2, 0.2))
    inp = safety_inputs(0, 0.0, obstacles=s.VirtualObstacles(t_ns=0, obstacles=(box,)))
    assert node.update(0, inp)["safety/demand"].level == "stop"
    hold = CFG.safety.clear_hold_s
    t = int((hold - 0.05) * 1e9)
    assert node.update(t, safety_inputs(t, 0.0))["safety/demand"].level == "stop"
    t = int((hold + 0.05) * 1e9)
    assert node.update(t, safety_inputs(t, 0.0))["safety/demand"].level == "clear"


def test_side_echo_outside_corridor_is_ignored():
    node = SafetyNode(SPEC, CFG)
    # sensor 0 faces 60° left: an echo at 1 m lies 1 m+ to the left of the corridor
    out = node.update(0, safety_inputs(0, 1.0, echo_ahead(0, 1.0, channel=0)))["safety/demand"]
    assert out.level == "clear"


def test_ir_obstacle_in_a_bend():
    node = SafetyNode(SPEC, CFG)
    front = SPEC.geometry.front_m
    # a box 1.2 m ahead of the front, straight ahead: in the field when driving straight
    box = s.Polygon(xs=(front + 1.2, front + 1.5, front + 1.5, front + 1.2), ys=(-0.2, -0.2, 0.2, 0.2))
    obs = s.VirtualObstacles(t_ns=0, obstacles=(box,))
    assert node.update(0, safety_inputs(0, 1.0, obstacles=obs))["safety/demand"].level == "slow"
    # turning hard left (R = 2 m): the arc leaves the box to its right, out of the corridor
    node = SafetyNode(SPEC, CFG)
    inp = safety_inputs(0, 1.0, obstacles=obs)
    inp["vehicle/odometry"] = odom(0, v=1.0, yaw=0.5)
    assert node.update(0, inp)["safety/demand"].level == "clear"


@pytest.mark.parametrize("what", ["missing", "invalid", "stale"])
@pytest.mark.parametrize("topic", ["vehicle/odometry", "sonar/echoes", "ir/obstacles"])
def test_watchdog_stops_on_bad_input(topic, what):
    node = SafetyNode(SPEC, CFG)
    t = 1000 * MS
    inp = safety_inputs(t, 0.5)
    if what == "missing":
        inp[topic] = None
    elif what == "invalid":
        inp[topic] = msgspec_replace(inp[topic], valid=False)
    else:
        inp[topic] = msgspec_replace(inp[topic], t_ns=t - int(CFG.safety.watchdog_timeout_s[topic] * 1e9) - MS)
    out = node.update(t, inp)["safety/demand"]
    assert out.level == "stop" and out.speed_limit_mps == 0.0 and topic in out.reason
    # the input comes back: the truck may go again (the watchdog does not latch)
    assert node.update(t, safety_inputs(t, 0.5))["safety/demand"].level == "clear"


def msgspec_replace(msg, **kw):
    import msgspec

    return msgspec.structs.replace(msg, **kw)


def test_safety_required_inputs_can_be_reduced():
    node = SafetyNode(SPEC, CFG, required_inputs=("vehicle/odometry",))
    inp = safety_inputs(0, 0.5)
    inp["sonar/echoes"] = None
    inp["ir/obstacles"] = None
    assert node.update(0, inp)["safety/demand"].level == "clear"


# ---------------------------------------------------------------- config


def test_config_errors_name_the_key():
    data = CFG.model_dump(mode="python")
    data["path"]["verge_offset_m"] = -1.0
    with pytest.raises(ConfigError, match=r"path\.verge_offset_m.*>= 0"):
        config_from_dict(data)
    data = CFG.model_dump(mode="python")
    data["safety"]["required_inputs"] = ["vehicle/odometry", "sonar/grid"]
    with pytest.raises(ConfigError, match="sonar/grid"):
        config_from_dict(data)
    with pytest.raises(ConfigError, match="tracking.method"):
        with_overrides(CFG, tracking={"method": "magic"})
    data = CFG.model_dump(mode="python")
    del data["central"]["period_s"]
    with pytest.raises(ConfigError, match=r"central\.period_s"):
        config_from_dict(data)


def test_advisory_clear_proposal_does_not_win():
    t = 10 * MS
    clear_ir = s.CommandProposal(t_ns=t, source="infrared", preeminence=int(s.Preeminence.INFRARED), curvature_1pm=0.3, speed_mps=1.0, expiry_ns=t + 300 * MS, reason="clear: no obstacle within 2.50 m")
    road = proposal(t, s.Preeminence.VISION, k=0.01)
    props = [("ir/proposal", clear_ir), ("guidance/proposal", road)]
    assert pick_proposal(t, props, 500 * MS, ("clear",))[0] == "guidance/proposal"
    avoid = s.CommandProposal(t_ns=t, source="infrared", preeminence=int(s.Preeminence.INFRARED), curvature_1pm=0.3, speed_mps=0.3, expiry_ns=t + 300 * MS, reason="avoiding: obstacle at 1.2 m")
    assert pick_proposal(t, [("ir/proposal", avoid), ("guidance/proposal", road)], 500 * MS, ("clear",))[0] == "ir/proposal"


def test_stop_request_wins_a_tie_and_skirting_ranks_as_infrared():
    t = 10 * MS
    move = proposal(t, s.Preeminence.INFRARED, k=0.1, src="stanley")
    halt = proposal(t, s.Preeminence.INFRARED, v=0.0, stop=True, src="infrared")
    assert pick_proposal(t, [("guidance/proposal", move), ("ir/proposal", halt)], 500 * MS)[0] == "ir/proposal"
    node = PathTrackingNode(SPEC, CFG)
    od = odom(t)
    for reason, pre in (("road", s.Preeminence.VISION), ("skirting (shift +1.4 m)", s.Preeminence.INFRARED), ("blocked: stopping short", s.Preeminence.INFRARED)):
        path = s.PathMsg(t_ns=t, xs=(0.0, 5.0), ys=(0.0, 0.0), speeds_mps=(1.0, 1.0), reason=reason)
        assert node.update(t, {"guidance/path": path, "vehicle/odometry": od})["guidance/proposal"].preeminence == pre
    # "no free path" is an obstacle stop: it outranks road following and, as a stop, wins the tie
    blocked = node.update(t, {"guidance/path": s.PathMsg(t_ns=t, xs=(), ys=(), reason="no free path"), "vehicle/odometry": od})["guidance/proposal"]
    assert blocked.stop and blocked.preeminence == s.Preeminence.INFRARED
    ir_arc = proposal(t, s.Preeminence.INFRARED, k=0.5, v=0.3, src="infrared")
    assert pick_proposal(t, [("guidance/proposal", blocked), ("ir/proposal", ir_arc)], 500 * MS)[1].stop


@settings(max_examples=60, deadline=None)
@given(st.floats(0.05, 1.5), st.floats(1.0, 4.0), st.sampled_from([-1.0, 1.0]))
def test_swept_gap_of_a_point_on_the_arc_closed_form(k, s0, sign):
    """A point on P's own arc, s0 along it: the front edge (at ``front`` ahead of P, half-width w)
    reaches it when the point's local x falls to ``front``: sin(κ(s0 − s))/κ = front, so
    s = s0 − asin(κ·front)/κ (for κ·front < 1, and the point then within the half-width)."""
    g = SPEC.geometry
    k *= sign
    front, rear, w = g.front_m, -g.rear_overhang_m, g.width_m / 2
    if abs(k) * front >= 0.95 or abs(k) * s0 > 2.0:
        return
    th_c = math.asin(abs(k) * front)
    if (1 - math.cos(th_c)) / abs(k) > w - 0.02 or s0 * abs(k) < th_c:
        return  # it would enter through the side (or is beside already): not this closed form
    pt = np.array([[math.sin(k * s0) / k, (1 - math.cos(k * s0)) / k]])
    ref = s0 - th_c / abs(k)
    assert swept_gap_m(pt, k, rear, front, w, 10.0, step_m=0.002) == pytest.approx(ref, abs=0.01)


def test_swept_gap_on_a_straight_and_at_the_centre_of_a_tight_turn():
    g = SPEC.geometry
    front, rear, w = g.front_m, -g.rear_overhang_m, g.width_m / 2 + CFG.safety.corridor_margin_m
    pts = np.array([[front + 1.3, 0.5], [front + 0.7, w + 0.05], [front + 2.0, -0.1]])
    assert swept_gap_m(pts, 0.0, rear, front, w, 5.0, step_m=0.001) == pytest.approx(1.3, abs=0.002)
    assert swept_gap_m(np.array([[front + 0.5, 0.0]]), 0.0, rear, front, w, 0.4) == math.inf  # beyond reach
    assert swept_gap_m(np.array([[0.5, w - 0.05]]), 0.0, rear, front, w, 1.0) == 0.0  # beside: inside already
    # turning right on R = 0.5 m with the bare footprint (w = 0.55 m): a point 0.1 m beyond the turn
    # centre (0, -0.5) is in P's band (|d| <= w, s >= rear: "beside", gap < 0 by the band model); the
    # footprint reaches it only after turning by π/3 (its side at y = -0.55 meets the circle of 0.1 m
    # round the centre when 0.1·cos α = 0.05): s = R·π/3
    k, w0 = -1.0 / 0.5, g.width_m / 2
    pt = np.array([[0.0, -0.6]])
    s_arc, d = arc_coordinates(pt, k)
    assert abs(d[0]) <= w0 and s_arc[0] >= rear
    assert swept_gap_m(pt, k, rear, front, w0, 2.0, step_m=0.001) == pytest.approx(0.5 * math.pi / 3, abs=0.003)
    assert swept_gap_m(pt, k, rear, front, w0, 0.4) == math.inf
