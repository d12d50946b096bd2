"""Kinematics against ROS 2 tricycle_controller's published reference numbers and closed forms."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.errors import ConfigError
from forkpilot.vehicle.kinematics import TractionLimiter, forward, inverse, inverse_curvature, steering_speed_factor

L, R = 1.275, 0.1


@pytest.mark.parametrize(
    "v, w, steer, wheel",
    [
        (1.0, 0.0, 0.0, 10.0),
        (1.0, 0.5, 0.567538, 11.859200),
        (0.0, 0.5, math.pi / 2, 6.375),
        (2.0, 0.3, 0.188968, 20.362481),
        (-1.0, 0.5, -0.567538, -11.8592),
    ],
)
def test_inverse_reference_cases(v, w, steer, wheel):
    s, om = inverse(v, w, L, R)
    assert s == pytest.approx(steer, abs=1e-6)
    assert om == pytest.approx(wheel, abs=1e-6)


def test_turn_on_the_spot_both_ways():
    assert inverse(0.0, -0.5, L, R) == pytest.approx((-math.pi / 2, 6.375))
    tw = forward(6.375, math.pi / 2, L, R)
    assert tw.speed_mps == pytest.approx(0.0, abs=1e-12)
    assert tw.yaw_rate_radps == pytest.approx(0.5)


def test_forward_reference_case():
    tw = forward(10.0, 0.2, L, R)
    assert tw.speed_mps == pytest.approx(0.980067, abs=1e-6)
    assert tw.yaw_rate_radps == pytest.approx(0.155819, abs=1e-6)
    assert tw.radius_m == pytest.approx(6.289772, abs=1e-6)
    # radius is L / tan(φ), independent of the wheel speed
    assert tw.radius_m == pytest.approx(L / math.tan(0.2), rel=1e-12)


def test_curvature_inverse_matches_yaw_rate_inverse():
    for v, k in [(1.0, 0.2), (2.0, -0.5), (-1.0, 0.3)]:
        assert inverse_curvature(v, k, L, R) == pytest.approx(inverse(v, v * k, L, R), abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(
    steer=st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3),
    wheel=st.floats(-30.0, 30.0).filter(lambda w: abs(w) > 1e-3),
)
def test_ik_after_fk_is_identity(steer, wheel):
    tw = forward(wheel, steer, L, R)
    s2, w2 = inverse(tw.speed_mps, tw.yaw_rate_radps, L, R)
    assert s2 == pytest.approx(steer, abs=1e-9)
    assert w2 == pytest.approx(wheel, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("delta, factor", [(0.0, 1.0), (0.5, 1.0), (0.6, 0.825336), (1.0, 0.540302), (1.6, 0.01), (-1.0, 0.540302)])
def test_steering_speed_factor(delta, factor):
    assert steering_speed_factor(delta) == pytest.approx(factor, abs=1e-6)


LIMITS = dict(
    min_velocity=0.5, max_velocity=1.0, min_acceleration=0.5, max_acceleration=1.0,
    min_deceleration=2.0, max_deceleration=3.0, min_jerk=0.5, max_jerk=5.0,
)


def test_velocity_clamp():
    lim = TractionLimiter(**LIMITS)
    assert lim.limit_velocity(10.0) == 1.0
    assert lim.limit_velocity(0.1) == 0.5
    assert lim.limit_velocity(-10.0) == -1.0


def test_full_limiter_from_rest():
    v, fired = TractionLimiter(**LIMITS).limit(10.0, 0.0, 0.0, 0.5)
    assert v == pytest.approx(0.5)
    assert "jerk" in fired and "acceleration" in fired


def test_jerk_only():
    v, fired = TractionLimiter(min_jerk=0.5, max_jerk=5.0).limit(10.0, 0.0, 0.0, 0.5)
    assert v == pytest.approx(2.5)
    assert fired == ("jerk",)


def test_deceleration():
    lim = TractionLimiter(min_deceleration=2.0, max_deceleration=3.0)
    v, fired = lim.limit(0.0, 10.0, 10.0, 0.5)
    assert v == pytest.approx(8.5)
    assert fired == ("deceleration",)


def test_nan_means_no_limit():
    lim = TractionLimiter()
    assert lim.limit(7.3, -2.0, 4.0, 0.01) == (7.3, ())


@pytest.mark.parametrize(
    "kwargs",
    [dict(max_velocity=-1.0), dict(min_acceleration=-0.1), dict(min_jerk=2.0, max_jerk=1.0), dict(min_velocity=1.0, max_velocity=0.5)],
)
def test_bad_limits_refused(kwargs):
    with pytest.raises(ConfigError):
        TractionLimiter(**kwargs)


@settings(max_examples=200, deadline=None)
@given(target=st.floats(-5, 5), v0=st.floats(-2, 2))
def test_limiter_respects_acceleration_bounds(target, v0):
    lim = TractionLimiter(max_velocity=2.0, max_acceleration=1.0, max_deceleration=2.0)
    dt = 0.01
    v, _ = lim.limit(target, v0, v0, dt)
    assert abs(v) <= 2.0 + 1e-12
    assert abs(v - v0) <= 2.0 * dt + 1e-12
