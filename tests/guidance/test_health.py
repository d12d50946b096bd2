"""Issue 9 "Health" at core level, in simulated time: every input the central unit, the safety node,
path tracking and path generation rely on stops arriving (its node died: a "latest" input keeps
handing over the last message); the core must start slowing within three of that input's periods
of its last message, not before n periods (no false alarm), ramp the speed down at the vehicle's
service deceleration, stop, and recover once the input is fresh again."""

from __future__ import annotations

import math

import pytest

from forkpilot.bus import schema as s
from forkpilot.guidance.central import CentralUnitNode
from forkpilot.guidance.config import default_config
from forkpilot.guidance.health import period_s
from forkpilot.guidance.safety import SafetyNode
from forkpilot.guidance.tracking import PathTrackingNode
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
CFG = default_config()
MS = 1_000_000
A = SPEC.drive.max_decel_mps2
T_DROP, T_BACK, T_END = 2.0, 3.5, 5.0


def _last_pub(t_ns: int, topic: str, dropped: str | None) -> int:
    """Time of the last message of ``topic`` at t: every period, except while dropped."""
    p = int(round(period_s(topic) * 1e9))
    last = (t_ns // p) * p
    if topic == dropped and int(T_DROP * 1e9) < last < int(T_BACK * 1e9):
        last = (int(T_DROP * 1e9) // p) * p
    return last


def _central_inputs(t: int, dropped: str | None) -> dict:
    def prop(topic, **kw):
        tp = _last_pub(t, topic, dropped)
        base = dict(t_ns=tp, source="x", preeminence=int(s.Preeminence.VISION), curvature_1pm=0.0, speed_mps=1.0, expiry_ns=tp + 250 * MS)
        base.update(kw)
        return s.CommandProposal(**base)

    to = _last_pub(t, "vehicle/odometry", dropped)
    return {
        "vehicle/odometry": s.Odometry(t_ns=to, pose=s.Pose2D(0.0, 0.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0),
        "safety/demand": s.SafetyDemand(t_ns=_last_pub(t, "safety/demand", dropped), level="clear", speed_limit_mps=2.0),
        "guidance/proposal": prop("guidance/proposal"),
        "ir/proposal": prop("ir/proposal", preeminence=int(s.Preeminence.INFRARED), reason="clear: nothing within the safety distance"),
        "sonar/proposal": prop("sonar/proposal", valid=False, preeminence=int(s.Preeminence.ULTRASONIC)),
        "vision/proposal": prop("vision/proposal"),
    }


def _first(rows, pred, after=0.0):
    return next((r for r in rows if r[0] > after and pred(r)), None)


@pytest.mark.parametrize("topic", ["vehicle/odometry", "safety/demand", "guidance/proposal", "ir/proposal", "sonar/proposal", "vision/proposal"])
def test_central_unit_slows_within_three_periods_of_a_silent_input(topic):
    node = CentralUnitNode(SPEC, CFG)
    rows = []  # (t_s, v_cmd, limits)
    for k in range(int(T_END / node.period_s) + 1):
        t = k * int(node.period_s * 1e9)
        cmd = node.update(t, _central_inputs(t, topic))["vehicle/actuator_command"]
        rows.append((t * 1e-9, cmd.wheel_radps * SPEC.geometry.wheel_radius_m * math.cos(cmd.steer_rad), cmd.limits))
    mark = f"stale_slow:{topic}"
    assert not any(mark in r[2] or any("stale_slow" in x for x in r[2]) for r in rows if r[0] <= T_DROP), "a false alarm before the drop"
    before = [r for r in rows if r[0] <= T_DROP]
    assert before[-1][1] == pytest.approx(1.0, abs=1e-6)  # cruising when the input falls silent
    p = period_s(topic)
    t_last = _last_pub(int(T_DROP * 1e9) + 1, topic, topic) * 1e-9
    react = _first(rows, lambda r: mark in r[2], T_DROP)
    assert react is not None
    n = CFG.central.slow_after_periods[topic]
    dt = react[0] - t_last
    assert n * p < dt + 1e-9 and dt <= 3 * p + 1e-9, dt / p
    # the cap ramps down from the speed of that moment at the service deceleration
    i0 = rows.index(react)
    v0 = rows[i0 - 1][1]
    for t_s, v, _ in rows[i0:]:
        if t_s >= T_BACK:
            break
        assert v <= max(0.0, v0 - A * (t_s - react[0])) + 1e-6
    assert _first(rows, lambda r: r[1] == 0.0, T_DROP)[0] <= react[0] + v0 / A + 0.05  # standing
    # fresh again: the cap is lifted and the truck drives on
    after = [r for r in rows if r[0] >= T_BACK + 0.1]
    assert not any(mark in r[2] for r in after)
    assert after[-1][1] > 0.5


def _safety_inputs(t: int, dropped: str | None) -> dict:
    return {
        "vehicle/odometry": s.Odometry(t_ns=_last_pub(t, "vehicle/odometry", dropped), pose=s.Pose2D(0.0, 0.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0),
        "sonar/echoes": s.Echoes(t_ns=_last_pub(t, "sonar/echoes", dropped), echoes=()),
        "ir/obstacles": s.VirtualObstacles(t_ns=_last_pub(t, "ir/obstacles", dropped), obstacles=()),
    }


@pytest.mark.parametrize("topic", ["vehicle/odometry", "sonar/echoes", "ir/obstacles"])
def test_safety_node_slows_within_three_periods_then_stops_then_clears(topic):
    node = SafetyNode(SPEC, CFG)
    rows = []
    for k in range(int(T_END / node.period_s) + 1):
        t = k * int(node.period_s * 1e9)
        d = node.update(t, _safety_inputs(t, topic))["safety/demand"]
        rows.append((t * 1e-9, d.level, d.speed_limit_mps, d.reason))
    assert all(r[1] == "clear" for r in rows if r[0] <= T_DROP)
    p = period_s(topic)
    t_last = _last_pub(int(T_DROP * 1e9) + 1, topic, topic) * 1e-9
    react = _first(rows, lambda r: r[1] != "clear", T_DROP)
    assert react[1] == "slow" and topic in react[3] and "late" in react[3]
    dt = react[0] - t_last
    assert CFG.safety.slow_after_periods[topic] * p < dt + 1e-9 and dt <= 3 * p + 1e-9, dt / p
    for t_s, level, cap, _ in rows:
        if react[0] <= t_s < T_BACK and level == "slow":
            assert cap == pytest.approx(max(0.0, 1.0 - A * (t_s - react[0])), abs=1e-9)  # odometry speed 1 m/s
    stop = _first(rows, lambda r: r[1] == "stop", T_DROP)
    assert "watchdog" in stop[3] and stop[0] - t_last == pytest.approx(CFG.safety.watchdog_timeout_s[topic], abs=node.period_s + 1e-9)
    assert rows[-1][1] == "clear"  # recovered


def test_path_tracking_slows_within_three_periods_of_the_last_path_then_stops():
    node = PathTrackingNode(SPEC, CFG)
    rows = []
    path_p = period_s("guidance/path")
    for k in range(int(T_END / node.period_s) + 1):
        t = k * int(node.period_s * 1e9)
        tp = _last_pub(t, "guidance/path", "guidance/path")
        path = s.PathMsg(t_ns=tp, xs=(0.0, 10.0), ys=(0.0, 0.0), speeds_mps=(1.0, 1.0), reason="road")
        odo = s.Odometry(t_ns=t, pose=s.Pose2D(0.0, 0.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0)
        out = node.update(t, {"guidance/path": path, "vehicle/odometry": odo})["guidance/proposal"]
        rows.append((t * 1e-9, out.valid, out.stop, out.speed_mps, out.reason))
    assert all(r[3] == pytest.approx(1.0) and not r[2] for r in rows if r[0] <= T_DROP)
    t_last = _last_pub(int(T_DROP * 1e9) + 1, "guidance/path", "guidance/path") * 1e-9
    react = _first(rows, lambda r: "late" in r[4], T_DROP)
    dt = react[0] - t_last
    assert CFG.tracking.path_slow_after_periods * path_p < dt + 1e-9 and dt <= 3 * path_p + 1e-9, dt / path_p
    stop = _first(rows, lambda r: r[2], T_DROP)
    assert stop[1] and "stale" in stop[4] or stop[3] == 0.0
    assert rows[-1][3] == pytest.approx(1.0) and not rows[-1][2]  # a fresh path: driving again
