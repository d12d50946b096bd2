"""Dead-reckoning and motor-control node cores: staleness, refusals, limits."""

import math

import pytest

from forkpilot.bus import schema as s
from forkpilot.vehicle.nodes import DeadReckoningNode, MotorControlNode
from forkpilot.vehicle.odometry import closed_form_pose
from forkpilot.vehicle.sim_encoders import encoder_counts, ideal_encoders
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
MS = 1_000_000


def test_dead_reckoning_node_follows_arc_and_goes_stale():
    spec = ideal_encoders(SPEC)
    node = DeadReckoningNode(spec)
    for k in range(101):
        t = k * 10 * MS
        d, st = encoder_counts(spec, 10.0 * k * 0.01, 0.2)
        out = node.update(t, {"sensors/encoders": [s.EncoderTicks(t_ns=t, drive_count=d, steer_count=st)]})
    odo = out["vehicle/odometry"]
    assert odo.valid
    ref = closed_form_pose(10.0, 0.2, 1.0, SPEC.geometry.wheelbase_m, SPEC.geometry.wheel_radius_m)
    assert (odo.pose.x_m, odo.pose.y_m, odo.pose.theta_rad) == pytest.approx(ref, abs=1e-6)
    # no ticks for 40 ms (> 3 periods): the pose is flagged invalid, not silently frozen
    out = node.update(1040 * MS, {"sensors/encoders": []})
    assert not out["vehicle/odometry"].valid


def test_invalid_ticks_are_skipped_and_counted():
    node = DeadReckoningNode(SPEC)
    node.update(0, {"sensors/encoders": [s.EncoderTicks(t_ns=0, drive_count=0, steer_count=0)]})
    out = node.update(10 * MS, {"sensors/encoders": [s.EncoderTicks(t_ns=10 * MS, valid=False, drive_count=10**9, steer_count=0)]})
    assert node.rejected == 1
    assert out["vehicle/odometry"].pose.x_m == 0.0


def cmd(t, steer, wheel, valid=True):
    return s.ActuatorCommand(t_ns=t, valid=valid, steer_rad=steer, wheel_radps=wheel, source="test")


def run_motor(node, commands, steps, dt_ms=10):
    outs = []
    for k in range(steps):
        t = k * dt_ms * MS
        c = commands(t)
        outs.append(node.update(t, {"vehicle/actuator_command": c, "vehicle/wheel_state": None})["vehicle/drive_command"])
    return outs


def test_motor_limits_acceleration_and_steer_rate():
    node = MotorControlNode(SPEC)
    outs = run_motor(node, lambda t: cmd(t, 0.5, 15.0), 100)
    speeds = [o.wheel_radps * SPEC.geometry.wheel_radius_m for o in outs]
    dv = [b - a for a, b in zip(speeds, speeds[1:])]
    assert max(dv) <= SPEC.drive.max_accel_mps2 * 0.01 + 1e-12
    steers = [o.steer_rad for o in outs]
    assert max(b - a for a, b in zip(steers, steers[1:])) <= SPEC.steering.max_rate_radps * 0.01 + 1e-12
    assert steers[-1] == pytest.approx(0.5)
    assert "steer_rate" in outs[0].limits


@pytest.mark.parametrize(
    "steer, wheel, why",
    [(math.nan, 1.0, "non-finite"), (2.0, 1.0, "steer"), (0.0, 25.0, "speed"), (0.0, -15.0, "speed"), (0.0, math.inf, "non-finite")],
)
def test_motor_refuses_out_of_limit_commands(steer, wheel, why):
    node = MotorControlNode(SPEC)
    # first a good command gets the truck rolling
    run_motor(node, lambda t: cmd(t, 0.0, 10.0), 200)
    v_before = node._v0
    outs = run_motor(node, lambda t: cmd(t, steer, wheel), 300)
    assert f"refused:{why}" in outs[0].limits
    assert node.refused == 300
    assert outs[-1].wheel_radps == 0.0  # braked to a stop
    assert all(abs(o.steer_rad) <= SPEC.steering.max_angle_rad for o in outs)
    assert v_before > 0.5


def test_motor_stops_on_stale_command():
    node = MotorControlNode(SPEC, command_timeout_s=0.2)
    first = cmd(0, 0.0, 10.0)
    outs = run_motor(node, lambda t: first if t > 0 else first, 400)
    # the single command at t=0 drives for 0.2 s at most, then the truck brakes to zero
    assert "stale" in outs[-1].limits
    assert outs[-1].wheel_radps == 0.0
    assert max(o.wheel_radps for o in outs) * SPEC.geometry.wheel_radius_m <= SPEC.drive.max_accel_mps2 * 0.21 + 1e-9
