"""The simulated truck against closed forms: circles of radius L/tan(phi), the first-order speed
loop, steering rate, encoders read by the project's dead reckoning, collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_helpers import quiet_config, straight_scenario

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.truck import CollisionChecker, TruckModel
from forkpilot.sim.world import World
from forkpilot.vehicle.odometry import DeadReckoning
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
CFG = quiet_config().truck


def run(truck, steer, wheel, seconds, dt=0.01):
    for _ in range(int(round(seconds / dt))):
        truck.step(dt, steer, wheel)


@settings(max_examples=10, deadline=None)
@given(phi=st.floats(0.1, 1.0), w=st.floats(3.0, 12.0))
def test_constant_steering_drives_a_circle_of_radius_l_over_tan_phi(phi, w):
    truck = TruckModel(SPEC, CFG, Pose2D(0.0, 0.0, 0.0), np.random.default_rng(0))
    run(truck, phi, w, 4.0)  # settle steering and speed
    r = SPEC.geometry.wheelbase_m / math.tan(phi)
    st0 = truck.state
    cx, cy = st0.x_m - r * math.sin(st0.theta_rad), st0.y_m + r * math.cos(st0.theta_rad)
    radii = []
    for _ in range(200):
        truck.step(0.01, phi, w)
        radii.append(math.hypot(truck.state.x_m - cx, truck.state.y_m - cy))
    assert max(abs(x - r) for x in radii) < 1e-9 * max(1.0, r)


def test_speed_follows_the_first_order_loop_and_the_acceleration_limit():
    truck = TruckModel(SPEC, CFG, Pose2D(0.0, 0.0, 0.0), np.random.default_rng(0))
    r = SPEC.geometry.wheel_radius_m
    v_cmd = 1.0
    speeds = []
    for _ in range(300):
        truck.step(0.01, 0.0, v_cmd / r)
        speeds.append(truck.speed_mps())
    acc = np.diff(speeds) / 0.01
    assert acc.max() <= SPEC.drive.max_accel_mps2 + 1e-9
    # far from the target the limit rules (0.8 m/s^2), near it the first-order loop: after the
    # ramp the error decays by exp(-dt/tau) per step
    tail = np.array(speeds[-60:-40])
    err = v_cmd - tail
    ratio = err[1:] / err[:-1]
    assert np.allclose(ratio, math.exp(-0.01 / SPEC.drive.time_constant_s), rtol=1e-6)
    assert abs(speeds[-1] - v_cmd) < 1e-3


def test_steering_moves_no_faster_than_its_rate():
    truck = TruckModel(SPEC, CFG, Pose2D(0.0, 0.0, 0.0), np.random.default_rng(0))
    angles = []
    for _ in range(100):
        truck.step(0.01, 1.0, 0.0)
        angles.append(truck.state.steer_rad)
    rate = np.diff(angles) / 0.01
    assert rate.max() <= SPEC.steering.max_rate_radps + 1e-9
    assert abs(angles[-1] - 1.0) < 0.05


def test_encoders_fed_to_dead_reckoning_reproduce_the_true_path():
    # second method: the vehicle room's dead reckoning reading our quantised encoders
    truck = TruckModel(SPEC, CFG, Pose2D(0.0, 0.0, 0.0), np.random.default_rng(0))
    dr = DeadReckoning(SPEC)
    t_ns = 0
    d, s_ = truck.encoder_counts()
    dr.update_counts(t_ns, d, s_)
    for k in range(1000):
        phi = 0.3 * math.sin(k * 0.01)
        truck.step(0.01, phi, 9.0)
        t_ns += 10_000_000
        d, s_ = truck.encoder_counts()
        dr.update_counts(t_ns, d, s_)
    est = dr.state()
    st0 = truck.state
    err = math.hypot(est.pose.x_m - st0.x_m, est.pose.y_m - st0.y_m) if hasattr(est, "pose") else math.hypot(est.x_m - st0.x_m, est.y_m - st0.y_m)
    assert err < 0.02 * st0.distance_m  # quantisation and the steer-hold rule only


def test_slip_makes_the_ground_lag_the_wheel():
    truck = TruckModel(SPEC, quiet_config(truck={"slip_std": 0.05}).truck, Pose2D(0.0, 0.0, 0.0), np.random.default_rng(7))
    run(truck, 0.0, 10.0, 20.0)
    rolled = truck.state.wheel_angle_rad * SPEC.geometry.wheel_radius_m
    assert abs(truck.state.x_m - rolled) > 0.01  # the encoder no longer tells the exact distance
    assert abs(truck.state.x_m - rolled) < 0.2 * rolled


def test_collision_and_clearance_from_the_footprint():
    front = SPEC.geometry.front_m
    world = World(straight_scenario(obstacles=[{"kind": "box", "at": {"x_m": front + 1.5 + 0.25, "y_m": 0.0}, "length_m": 0.5, "width_m": 0.5, "height_m": 1.0}]), quiet_config())
    cc = CollisionChecker(world)
    truck = TruckModel(SPEC, CFG, Pose2D(0.0, 0.0, 0.0), np.random.default_rng(0))
    hit, clearance = cc.check(truck.footprint_world(), 0.0)
    assert not hit
    assert clearance == pytest.approx(1.5, abs=1e-9)
    truck2 = TruckModel(SPEC, CFG, Pose2D(1.6, 0.0, 0.0), np.random.default_rng(0))
    hit, clearance = cc.check(truck2.footprint_world(), 0.0)
    assert hit and clearance == 0.0
