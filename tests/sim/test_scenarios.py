"""Scenario files: validation errors name the key; the built-ins meet their description; the road frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.errors import ConfigError
from forkpilot.sim.road import RoadTracker
from forkpilot.sim.scenario import BUILTIN, builtin_text, load_scenario, scenario_from_dict
from forkpilot.sim.world import World


def campus_dict():
    return yaml.safe_load(builtin_text("campus"))


def test_campus_is_a_loop_of_300_to_500_m_with_left_and_right_bends():
    sc = load_scenario("campus")
    length = sum(s.length_m for s in sc.road.segments)
    assert 300.0 <= length <= 500.0
    assert sc.road.closed
    angles = [s.angle_deg for s in sc.road.segments if s.angle_deg is not None]
    assert any(a > 0 for a in angles) and any(a < 0 for a in angles)
    assert 5.0 <= sc.road.width_m <= 6.0
    assert sc.road.verge_left == "grass" and sc.road.verge_right == "grass"


@pytest.mark.slow
def test_every_builtin_loads_and_builds():
    for name in BUILTIN:
        w = World(load_scenario(name))
        assert w.road.length_m > 100


def test_obstacles_on_the_road_leave_room_on_one_side():
    sc = load_scenario("obstacles")
    w = World(sc)
    on_road = 0
    for s in w.solids:
        if not s.obstacle or s.kind in ("building", "wall", "trunk"):
            continue
        fp = s.footprint()
        _, lat = w.road.project(fp[:, 0], fp[:, 1])
        if lat.min() < w.half_width_m and lat.max() > -w.half_width_m:
            on_road += 1
            free_left = w.half_width_m - min(lat.max(), w.half_width_m)
            free_right = max(lat.min(), -w.half_width_m) + w.half_width_m
            assert max(free_left, free_right) >= 2.0, s.kind  # the 1.1 m truck passes with margin
    assert on_road >= 5


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda d: d["road"].update(width_m=1.0), "road.width_m"),
        (lambda d: d["sun"].update(elevation_deg=120.0), "sun.elevation_deg"),
        (lambda d: d["road"]["segments"].append({"straight_m": 10.0}), "road.closed"),
        (lambda d: d.update(colour="red"), "colour"),
        (lambda d: d["road"]["segments"].__setitem__(1, {"radius_m": 15.0}), "road.segments.1"),
    ],
)
def test_bad_scenarios_are_refused_naming_the_key(mutate, key):
    d = campus_dict()
    mutate(d)
    with pytest.raises(ConfigError) as e:
        scenario_from_dict(d, "campus.yaml")
    assert key in str(e.value)


def test_unknown_scenario_and_bad_seed():
    with pytest.raises(ConfigError, match="unknown scenario"):
        load_scenario("moon")
    with pytest.raises(ConfigError, match="seed"):
        load_scenario("random:abc")


def test_random_scenarios_are_deterministic_and_differ():
    a, b, c = load_scenario("random:7"), load_scenario("random:7"), load_scenario("random:8")
    assert a.model_dump() == b.model_dump()
    assert a.model_dump() != c.model_dump()
    w = World(a)
    assert 300.0 <= w.road.length_m <= 500.0


@settings(max_examples=30, deadline=None)
@given(s=st.floats(0.0, 426.0), lat=st.floats(-3.0, 3.0))
def test_projection_inverts_the_road_frame(s, lat):
    road = World_campus().road
    x, y, _ = road.point_at(s, lat)
    s2, lat2 = road.project(np.array([x]), np.array([y]))
    ds = abs(math.remainder(float(s2[0]) - s, road.length_m))
    assert ds < 1e-6 and abs(float(lat2[0]) - lat) < 1e-6
    tr = RoadTracker(road)
    s3, lat3 = tr.project(x, y)
    assert abs(math.remainder(s3 - s, road.length_m)) < 1e-6 and abs(lat3 - lat) < 1e-6


_CAMPUS = {}


def World_campus():
    if "w" not in _CAMPUS:
        _CAMPUS["w"] = World(load_scenario("campus"))
    return _CAMPUS["w"]


def test_lane_is_the_right_half_centre_and_cross_track_is_zero_on_it():
    w = World_campus()
    assert w.lane_offset_m == pytest.approx(-w.scenario.road.width_m / 4)
    pts = w.lane.polyline(3.0)
    s, lat = w.lane.project(pts[:, 0], pts[:, 1])
    assert np.max(np.abs(lat)) < 1e-6
    _, lat_c = w.road.project(pts[:, 0], pts[:, 1])
    assert np.allclose(lat_c, w.lane_offset_m, atol=1e-6)
    assert abs(w.lane.length_m - w.road.length_m) > 1.0  # the lane is shorter on left bends


def test_true_occupancy_covers_the_obstacle_area():
    w = World(load_scenario("obstacles"))
    grid, x0, y0, res = w.occupancy(0.0, 0.05)
    area = sum(_poly_area(p) for p in w.obstacle_polygons(0.0))
    assert abs(grid.sum() * res * res - area) < 0.05 * area


def _poly_area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
