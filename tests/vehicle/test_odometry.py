"""Dead reckoning against the closed-form arc, Euler, step splitting and Monte Carlo covariance."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vehicle.odometry import DeadReckoning, arc_step, closed_form_pose, euler_pose, wrap_angle
from forkpilot.vehicle.sim_encoders import encoder_counts, ideal_encoders, integrate_constant
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
L, R = SPEC.geometry.wheelbase_m, SPEC.geometry.wheel_radius_m


def drive(dr, wheel, steer, duration, dt=0.01):
    n = int(round(duration / dt))
    for k in range(n):
        dr.update_increment((k + 1) * int(dt * 1e9), wheel * dt, steer)
    return dr.state()


def test_reference_one_second_arc():
    st_ = drive(DeadReckoning(SPEC), 10.0, 0.2, 1.0)
    assert (st_.x_m, st_.y_m, st_.theta_rad) == pytest.approx((0.976105, 0.076202, 0.155819), abs=1e-6)
    ref = closed_form_pose(10.0, 0.2, 1.0, L, R)
    assert (st_.x_m, st_.y_m, st_.theta_rad) == pytest.approx(ref, abs=1e-12)


def test_not_plain_euler():
    st_ = drive(DeadReckoning(SPEC), 10.0, 0.2, 1.0)
    ex, ey, _ = euler_pose(10.0, 0.2, 1.0, 0.01, L, R)
    assert ey == pytest.approx(0.075442, abs=1e-6)
    assert abs(st_.y_m - ey) > 7e-4  # Euler is ~0.76 mm off after one second; we are not


def test_yaw_increment_is_an_angle_not_a_rate():
    # regression for integrating the yaw *rate* as if it were the increment
    dr = DeadReckoning(SPEC)
    dr.update_increment(10_000_000, 10.0 * 0.01, 0.2)
    expected = 10.0 * 0.01 * R * math.sin(0.2) / L
    assert dr.state().theta_rad == pytest.approx(expected, rel=1e-12)
    assert dr.state().theta_rad != pytest.approx(10.0 * R * math.sin(0.2) / L)


def test_encoder_counts_give_reference_with_ideal_encoders():
    st_ = integrate_constant(ideal_encoders(SPEC), 10.0, 0.2, 1.0, 0.01)
    assert (st_.x_m, st_.y_m, st_.theta_rad) == pytest.approx((0.976105, 0.076202, 0.155819), abs=1e-6)


def test_spec_encoders_quantisation_error_is_bounded():
    st_ = integrate_constant(SPEC, 10.0, 0.2, 1.0, 0.01)
    ref = closed_form_pose(10.0, 0.2, 1.0, L, R)
    # the steering code error is at most half a count; its effect on θ after 1 s bounds the error
    dphi = SPEC.steer_rad_per_count / 2
    dtheta = 10.0 * R * (math.sin(0.2 + dphi) - math.sin(0.2)) / L
    assert abs(st_.theta_rad - ref[2]) <= dtheta + 1e-9
    assert math.hypot(st_.x_m - ref[0], st_.y_m - ref[1]) < 1e-3


@settings(max_examples=150, deadline=None)
@given(
    wheel=st.floats(-25, 25),
    steer=st.floats(-1.5, 1.5),
    duration=st.floats(0.01, 60.0),
)
def test_constant_inputs_match_closed_form(wheel, steer, duration):
    dr = DeadReckoning(SPEC)
    dr.update_increment(int(duration * 1e9), wheel * duration, steer)
    ref = closed_form_pose(wheel, steer, duration, L, R)
    assert dr.x == pytest.approx(ref[0], abs=1e-9)
    assert dr.y == pytest.approx(ref[1], abs=1e-9)
    assert dr.theta == pytest.approx(ref[2], abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(
    ds=st.floats(-3, 3),
    dth=st.floats(-2, 2),
    frac=st.floats(0.0, 1.0),
    th0=st.floats(-math.pi, math.pi),
)
def test_splitting_a_step_changes_nothing(ds, dth, frac, th0):
    one = arc_step(0.3, -0.2, th0, ds, dth)
    a = arc_step(0.3, -0.2, th0, ds * frac, dth * frac)
    two = arc_step(*a, ds * (1 - frac), dth * (1 - frac))
    assert two == pytest.approx(one, abs=1e-9)


def test_arc_step_against_subtraction_formula_and_taylor():
    # moderate turn: the textbook form r(sin θ1 − sin θ0), −r(cos θ1 − cos θ0) is accurate there
    for dth in (0.3, -0.05, 1e-3):
        r = 1.7 / dth
        ref = (r * (math.sin(0.4 + dth) - math.sin(0.4)), -r * (math.cos(0.4 + dth) - math.cos(0.4)))
        assert arc_step(0, 0, 0.4, 1.7, dth)[:2] == pytest.approx(ref, abs=1e-12)
    # around the switch to the midpoint rule: third-order Taylor expansion of the arc
    for dth in (0.99e-6, 1.01e-6):
        ds, th = 1.0, 0.4
        tx = ds * (math.cos(th) - math.sin(th) * dth / 2 - math.cos(th) * dth**2 / 6)
        ty = ds * (math.sin(th) + math.cos(th) * dth / 2 - math.sin(th) * dth**2 / 6)
        assert arc_step(0, 0, th, ds, dth)[:2] == pytest.approx((tx, ty), abs=1e-13)


def test_rolling_window_speed():
    dt = 0.01
    # ideal encoders through update_counts
    spec = ideal_encoders(SPEC)
    dr = DeadReckoning(spec)
    for k in range(51):
        t = k * dt
        d, s = encoder_counts(spec, 0.5 * 0.5 * t * t / R, 0.0)
        dr.update_counts(int(round(t * 1e9)), d, s)
    v, w = dr.speeds()
    # mean speed over the window (5 steps = 50 ms) centred 25 ms before t = 0.5 s
    assert v == pytest.approx(0.5 * (0.5 - 0.025), abs=1e-6)
    assert w == pytest.approx(0.0, abs=1e-12)


def test_reset_and_set_pose():
    dr = DeadReckoning(SPEC)
    drive(dr, 10.0, 0.3, 2.0)
    dr.set_pose(5.0, -2.0, 1.0)
    dr.update_increment(3_000_000_000, 1.0, 0.0)
    assert (dr.x, dr.y) == pytest.approx((5.0 + R * math.cos(1.0), -2.0 + R * math.sin(1.0)))
    dr.reset(1.0, 2.0, 3.0)
    st_ = dr.state()
    assert (st_.x_m, st_.y_m, st_.theta_rad, st_.distance_m) == (1.0, 2.0, wrap_angle(3.0), 0.0)
    assert np.all(st_.covariance == 0)


def test_covariance_grows_with_distance_and_steering():
    straight = drive(DeadReckoning(SPEC), 10.0, 0.0, 5.0).covariance
    longer = drive(DeadReckoning(SPEC), 10.0, 0.0, 10.0).covariance
    bend = drive(DeadReckoning(SPEC), 10.0, 0.4, 5.0).covariance
    assert np.trace(longer) > np.trace(straight) > 0
    # steering adds the distance noise to the heading (dθ/ds_w = sin φ / L)
    assert bend[2, 2] > straight[2, 2]
    for c in (straight, longer, bend):
        assert np.allclose(c, c.T)
        assert np.all(np.linalg.eigvalsh(c) > -1e-15)


def test_covariance_matches_monte_carlo(rng):
    """The propagated covariance against a Monte Carlo of the same error model."""
    spec = SPEC
    n_steps, wheel_step, steer = 100, 0.1, 0.25
    dr = DeadReckoning(spec)
    for k in range(n_steps):
        dr.update_increment((k + 1) * 10_000_000, wheel_step, steer)
    cov = dr.state().covariance
    n = 4000
    ks, vphi = spec.odometry.var_distance_m2_per_m, spec.odometry.var_steer_rad2
    poses = np.zeros((n, 3))
    ds_w = wheel_step * R
    for _ in range(n_steps):
        dsw = ds_w + rng.normal(0, math.sqrt(ks * ds_w), n)
        phi = steer + rng.normal(0, math.sqrt(vphi), n)
        ds, dth = dsw * np.cos(phi), dsw * np.sin(phi) / L
        mid = poses[:, 2] + dth / 2
        poses[:, 0] += ds * np.cos(mid)
        poses[:, 1] += ds * np.sin(mid)
        poses[:, 2] += dth
    mc = np.cov(poses.T)
    for i in range(3):
        assert cov[i, i] == pytest.approx(mc[i, i], rel=0.1)
