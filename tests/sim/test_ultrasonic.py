"""Sonar geometry against closed forms: a wall at r gives 2r/c; image sources; edges; beam pattern;
the fast sweep synthesis against the sonar room's synthesize_sweep."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_helpers import quiet_config, straight_scenario

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.ultrasonic import SweepSynthesizer, piston_directivity, sonar_arrivals
from forkpilot.sim.world import World
from forkpilot.sonar import signal as sig
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
CENTRE = 2  # the sensor facing straight ahead (yaw 0)


def wall_world(face_x_m: float, yaw_deg: float = 0.0, width_m: float = 6.0):
    """A 0.2 m thick wall whose face towards the truck (at the origin, heading +x) is at x = face."""
    return World(
        straight_scenario(obstacles=[{"kind": "wall", "at": {"x_m": face_x_m + 0.1, "y_m": 0.0}, "length_m": 0.2, "width_m": width_m, "height_m": 2.0, "yaw_deg": yaw_deg}]),
        quiet_config(),
    )


def arrivals_by(arr, emitter, channel):
    return sorted([a for a in arr if a.emitter == emitter and a.channel == channel], key=lambda a: a.tof_s)


@settings(max_examples=15, deadline=None)
@given(r=st.floats(0.4, 4.5))
def test_wall_at_distance_r_gives_2r_over_c(r):
    tp = sig.transducer_poses(SPEC)
    ch = 4 * CENTRE  # R1 of the centre sensor, an emitter
    x_t = tp[ch, 0]
    world = wall_world(x_t + r)
    arr = sonar_arrivals(world, Pose2D(0.0, 0.0, 0.0), 0.0, SPEC)
    c = sig.speed_of_sound_mps(world.config.sonar.temperature_c)
    own = arrivals_by(arr, ch, ch)
    assert own, "the emitter hears its own wall echo"
    assert math.isclose(own[0].tof_s, 2 * r / c, rel_tol=0, abs_tol=1e-12)
    # the neighbour receiver 1 spacing away hears the image source: sqrt((2r)^2 + d^2) / c
    d = SPEC.sensors.sonar.transducer_spacing_m
    nb = arrivals_by(arr, ch, ch + 1)
    assert math.isclose(nb[0].tof_s, math.hypot(2 * r, d) / c, rel_tol=0, abs_tol=1e-12)


def test_amplitude_falls_with_spreading_and_absorption():
    tp = sig.transducer_poses(SPEC)
    ch = 4 * CENTRE
    amps = []
    for r in (1.0, 2.0):
        arr = sonar_arrivals(wall_world(tp[ch, 0] + r), Pose2D(0.0, 0.0, 0.0), 0.0, SPEC)
        amps.append(arrivals_by(arr, ch, ch)[0].amplitude)
    cfg = quiet_config().sonar
    # head-on wall: reflectivity * (2 r0 / 2r) * 10^(-alpha (2r - 2 r0) / 20)
    for r, a in zip((1.0, 2.0), amps):
        exp = cfg.wall_reflectivity * (cfg.reference_range_m / r) * 10 ** (-cfg.absorption_db_per_m * (2 * r - 2 * cfg.reference_range_m) / 20)
        assert math.isclose(a, exp, rel_tol=1e-9)


def test_tilted_wall_reflection_obeys_the_law_of_reflection():
    # a wall tilted by 10 deg: the emitter's own echo returns only if it hits the wall at normal
    # incidence, i.e. along the wall's normal: tof = 2 * (distance of the transducer to the wall's line) / c
    tp = sig.transducer_poses(SPEC)
    ch = 4 * CENTRE
    face = 3.0
    world = wall_world(face, yaw_deg=10.0)
    arr = sonar_arrivals(world, Pose2D(0.0, 0.0, 0.0), 0.0, SPEC)
    c = sig.speed_of_sound_mps(world.config.sonar.temperature_c)
    n = np.array([math.cos(math.radians(10.0)), math.sin(math.radians(10.0))])
    centre = np.array([face + 0.1, 0.0])
    p_face = centre - 0.1 * n
    dist = float((p_face - tp[ch, :2]) @ n)
    own = arrivals_by(arr, ch, ch)
    assert math.isclose(own[0].tof_s, 2 * dist / c, abs_tol=1e-12)
    # off-axis by 10 deg: weaker than the head-on wall at the same distance by the beam pattern squared
    half = SPEC.sensors.sonar.beam_half_angle_rad
    assert math.isclose(own[0].amplitude / (0.9 * (1.0 / dist) * 10 ** (-1.6 * (2 * dist - 2) / 20)), float(piston_directivity(math.radians(10.0), half)) ** 2, rel_tol=1e-6)


def test_corner_is_a_point_reflector():
    # a box corner straight ahead: path = |E - V| + |V - R|
    tp = sig.transducer_poses(SPEC)
    ch = 4 * CENTRE
    world = World(straight_scenario(obstacles=[{"kind": "box", "at": {"x_m": 4.0, "y_m": 0.0}, "length_m": 0.5, "width_m": 0.5, "height_m": 1.0, "yaw_deg": 45.0}]), quiet_config())
    arr = sonar_arrivals(world, Pose2D(0.0, 0.0, 0.0), 0.0, SPEC)
    c = sig.speed_of_sound_mps(world.config.sonar.temperature_c)
    v = np.array([4.0 - 0.25 * math.sqrt(2), 0.0])  # the corner pointing at the truck
    for rx in (ch, ch + 3):
        L = np.linalg.norm(v - tp[ch, :2]) + np.linalg.norm(v - tp[rx, :2])
        tofs = [a.tof_s for a in arrivals_by(arr, ch, rx)]
        assert min(abs(t - L / c) for t in tofs) < 1e-12


def test_beam_pattern_first_null_at_the_half_angle():
    half = SPEC.sensors.sonar.beam_half_angle_rad
    assert piston_directivity(0.0, half) == 1.0
    assert piston_directivity(half, half) < 1e-6
    assert piston_directivity(half / 2, half) > 0.5
    assert piston_directivity(math.pi * 0.75, half) == 0.0


def test_obstacle_behind_a_wall_is_hidden():
    tp = sig.transducer_poses(SPEC)
    ch = 4 * CENTRE
    world = World(
        straight_scenario(
            obstacles=[
                {"kind": "wall", "at": {"x_m": tp[ch, 0] + 2.1, "y_m": 0.0}, "length_m": 0.2, "width_m": 3.0, "height_m": 2.0},
                {"kind": "person", "at": {"x_m": tp[ch, 0] + 3.5, "y_m": 0.0}, "radius_m": 0.25, "height_m": 1.7},
            ]
        ),
        quiet_config(),
    )
    arr = sonar_arrivals(world, Pose2D(0.0, 0.0, 0.0), 0.0, SPEC)
    c = sig.speed_of_sound_mps(20.0)
    assert all(a.tof_s < 2 * (2.0 + 0.3) / c for a in arr if a.emitter == ch and a.channel == ch)


def test_fast_synthesis_matches_the_sonar_signal_model():
    world = World(straight_scenario(obstacles=[{"kind": "box", "at": {"x_m": 4.0, "y_m": 0.5}, "length_m": 0.8, "width_m": 0.8, "height_m": 1.0}]), quiet_config())
    arr = sonar_arrivals(world, Pose2D(0.0, 0.0, 0.0), 0.0, SPEC)
    assert len(arr) > 10
    duration = world.config.sonar.duration_s
    ref = sig.synthesize_sweep(arr, 20, duration, np.random.default_rng(0), noise_rms=0.0)
    fast = SweepSynthesizer(20, duration, noise_rms=0.0).synthesize(arr, np.random.default_rng(0))
    echo_peak = max(a.amplitude for a in arr)
    assert np.max(np.abs(fast - ref)) < 0.01 * echo_peak


def test_matched_filter_finds_the_wall_echo_at_2r_over_c():
    tp = sig.transducer_poses(SPEC)
    ch = 4 * CENTRE
    r = 2.0
    world = wall_world(tp[ch, 0] + r)
    arr = sonar_arrivals(world, Pose2D(0.0, 0.0, 0.0), 0.0, SPEC)
    syn = SweepSynthesizer(20, world.config.sonar.duration_s)
    wf = syn.synthesize(arr, np.random.default_rng(5)).astype(float)
    tpl = np.asarray(sig.echo_template(sig.code_index(ch), syn.cfg))
    corr = np.correlate(wf[ch], tpl, mode="valid")
    env = np.abs(corr)
    start = int(0.004 * syn.cfg.fs_hz)  # past the emitter's own ringing
    k = start + int(np.argmax(env[start:]))
    c = sig.speed_of_sound_mps(20.0)
    assert abs(k - 2 * r / c * syn.cfg.fs_hz) <= 1.0
