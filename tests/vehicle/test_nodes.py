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


def _cruise_then_silence(node, silence_at_ms, steps, period_ms=20):
    """Commands at the central unit's 50 Hz until ``silence_at_ms``, then none: the last one stays."""

    def commands(t):
        last = min(t // (period_ms * MS), (silence_at_ms - period_ms) // period_ms) * period_ms * MS
        return cmd(last, 0.1, 10.0)

    return run_motor(node, commands, steps)


def test_motor_slows_within_three_periods_of_a_vanished_central_unit():
    node = MotorControlNode(SPEC, command_timeout_s=0.2, command_period_s=0.02, late_periods=3)
    outs = _cruise_then_silence(node, silence_at_ms=3000, steps=400)
    v = [o.wheel_radps * SPEC.geometry.wheel_radius_m for o in outs]  # rim speed of the drive wheel
    # the last command was stamped 2.98 s; the central unit's next one was due at 3.00 s
    first_late = next(k for k, o in enumerate(outs) if "late" in o.limits)
    late_after_s = first_late * 0.01 - 2.98
    assert 0.06 < late_after_s <= 0.06 + 0.01 + 1e-9  # three central periods, then the next motor step
    assert (late_after_s - 0.02) / 0.02 <= 3.0 + 0.5  # counted from the missed command: within three periods
    # while late: steering held, speed ramps down at the normal deceleration, not the emergency one
    late = [k for k, o in enumerate(outs) if "late" in o.limits]
    assert all(outs[k].steer_rad == pytest.approx(0.1) for k in late)
    drops = [v[k - 1] - v[k] for k in late]
    assert max(drops) == pytest.approx(SPEC.drive.max_decel_mps2 * 0.01, rel=1e-6)
    # then stale at the timeout, braked to zero
    first_stale = next(k for k, o in enumerate(outs) if "stale" in o.limits)
    assert first_stale * 0.01 - 2.98 == pytest.approx(0.21, abs=0.011)
    assert outs[-1].wheel_radps == 0.0


def test_motor_rides_through_single_lost_commands():
    node = MotorControlNode(SPEC)

    def every_other(t):  # the central unit's 50 Hz with every second command lost: 40 ms gaps
        return cmd((t // (40 * MS)) * 40 * MS, 0.0, 10.0)

    outs = run_motor(node, every_other, 600)
    assert not any("late" in o.limits or "stale" in o.limits for o in outs)
    assert outs[-1].wheel_radps == pytest.approx(10.0)


@pytest.mark.parametrize(
    "kwargs, key",
    [({"late_periods": 0.0}, "late_periods"), ({"command_period_s": math.nan}, "command_period_s"), ({"late_periods": 20.0}, "command_timeout_s")],
)
def test_motor_refuses_bad_timing_parameters(kwargs, key):
    from forkpilot.errors import ConfigError

    with pytest.raises(ConfigError, match=key):
        MotorControlNode(SPEC, **kwargs)


def test_dead_reckoning_rides_one_lost_tick_and_flags_the_second():
    node = DeadReckoningNode(SPEC)
    tick = lambda t: {"sensors/encoders": [s.EncoderTicks(t_ns=t, drive_count=0, steer_count=0)]}  # noqa: E731
    assert node.update(0, tick(0))["vehicle/odometry"].valid
    assert node.update(10 * MS, {"sensors/encoders": []})["vehicle/odometry"].valid  # one tick lost
    assert node.update(20 * MS, {"sensors/encoders": []})["vehicle/odometry"].valid  # the second is due now
    assert not node.update(30 * MS, {"sensors/encoders": []})["vehicle/odometry"].valid  # two missed: invalid
    assert node.update(40 * MS, tick(40 * MS))["vehicle/odometry"].valid  # back with the next tick
