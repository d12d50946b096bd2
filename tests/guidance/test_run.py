"""forkpilot run / campaign: the filled-in truck graph, the mission, a short closed loop on the
simulator (every node, no ground truth in perception), replay of its log, and the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from forkpilot.guidance.run import RunOptions, build_graph_text, mission_for, public, run
from forkpilot.sim.scenario import load_scenario
from forkpilot.vehicle.spec import default_spec

REQUIRED_KEYS = {
    "scenario", "seed", "completed", "distance_m", "duration_s", "mean_abs_cross_track_m", "max_abs_cross_track_m",
    "collisions", "min_clearance_m", "emergency_stops", "mean_speed_mps", "real_time_factor",
}
FORKPILOT = [sys.executable, "-m", "forkpilot"]


def test_mission_matches_the_simulator_start_and_lane():
    from forkpilot.sim.road import Road

    sc = load_scenario("campus")
    m = mission_for(sc, default_spec())
    rs = sc.road
    road = Road.from_segments(rs.start_x_m, rs.start_y_m, math.radians(rs.start_heading_deg), [(g.length_m, g.curvature_1pm) for g in rs.segments], closed=rs.closed)
    # the simulator's lane is the offset curve of the centre-line (a second construction of the start)
    x, y, h = road.offset(-rs.width_m / 4).point_at(sc.start.s_m)
    assert m.start == pytest.approx((x, y, h), abs=1e-9)
    assert m.verge_offset_m == pytest.approx(sc.road.width_m / 4)
    assert m.route_m == pytest.approx(427.08, abs=0.05)  # the campus loop's length, from its segments
    # shifting towards the verge keeps the footprint 0.25 m inside the asphalt
    assert m.max_shift_verge_m == pytest.approx(sc.road.width_m / 4 - 0.55 - 0.25)
    # shifting into the road keeps the verge inside the image 8 m ahead (pinhole: x·cx/fx), by 0.3 m
    cam = default_spec().sensors.camera
    in_view = (8.0 - cam.x_m) * cam.cx / cam.fx - 0.3
    assert m.max_shift_interior_m == pytest.approx(min(in_view - sc.road.width_m / 4, 0.75 * sc.road.width_m - 0.55 - 0.25))


def test_mission_start_is_on_the_lane_arc_length_past_a_bend():
    """The scenario's start is an arc length along the lane (the simulator's reading): on
    `obstacles` (80 m east from (-40, -10), then an R 15 m left bend, the right-hand lane 1.375 m
    outside it on radius 16.375 m) lane s = 80 + 16.375·π/2 + 10 m is 10 m up the straight north
    after the bend, at the closed-form point (56.375, 15) heading north; the centre line's arc
    length put it 2.16 m further on."""
    from forkpilot.sim.scenario import Start

    sc = load_scenario("obstacles")
    s_m = 80.0 + (15.0 + sc.road.width_m / 4) * math.pi / 2 + 10.0
    m = mission_for(sc.model_copy(update={"start": Start(s_m=s_m)}), default_spec())
    assert m.start == pytest.approx((40.0 + 15.0 + sc.road.width_m / 4, 5.0 + 10.0, math.pi / 2), abs=1e-6)


@pytest.mark.slow
def test_truck_graph_passes_the_graph_check():
    from forkpilot.bus.graph import check_graph, graph_from_text

    m = mission_for(load_scenario("campus"), default_spec())
    graph = graph_from_text(build_graph_text(RunOptions(), m))
    rep = check_graph(graph)  # instantiates every node: class declarations against the graph and registry
    assert rep.ok, [p.message for p in rep.errors]


def test_degraded_sensors_drop_their_nodes():
    from forkpilot.bus.graph import graph_from_text

    m = mission_for(load_scenario("campus"), default_spec())
    g = graph_from_text(build_graph_text(RunOptions(sensors=("camera", "ir")), m))
    names = [n.name for n in g.nodes]
    assert "sonar" not in names and "infrared" in names
    assert "sonar/proposal" not in g.node("central_unit").inputs
    assert g.node("safety").params["overrides"]["safety"]["required_inputs"] == ["vehicle/odometry", "ir/obstacles"]


def test_a_logged_camera_gets_whole_frames():
    # the simulator renders only the road tracker's rows unless the camera is logged (Foxglove)
    from forkpilot.bus.graph import graph_from_text

    m = mission_for(load_scenario("campus"), default_spec())
    cases = {(None, None): False, ("r.mcap", None): True, ("r.mcap", "vehicle/*,vision/*"): False, ("r.mcap", "*,!sensors/camera"): False, ("r.mcap", "sensors/*"): True}
    for (log, topics), whole in cases.items():
        g = graph_from_text(build_graph_text(RunOptions(log=log, log_topics=topics), m))
        assert g.node("simulator").params.get("whole_frames", False) is whole, (log, topics)


@pytest.mark.slow
def test_short_closed_loop_and_replay(tmp_path):
    from forkpilot.bus.replay import replay

    log = tmp_path / "run.mcap"
    out = run(RunOptions(scenario="campus", duration_s=12.0, log=str(log)))
    pub = public(out)
    assert REQUIRED_KEYS <= set(pub)
    json.dumps(pub)  # the summary is one JSON document
    # on the first straight of the campus the truck follows the lane centre
    assert pub["distance_m"] > 9.0
    assert pub["collisions"] == 0 and pub["emergency_stops"] == 0
    assert pub["mean_abs_cross_track_m"] < 0.15
    assert pub["command_sources"].get("guidance/proposal", 0) > 0.9 * sum(pub["command_sources"].values())
    # the truth is scored, never fed: no guidance node reads sim/truth
    from forkpilot.bus.graph import graph_from_text
    from forkpilot.bus.logread import metadata

    from mcap.reader import make_reader

    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert "sensors/sonar" not in counts and counts["vehicle/odometry"] >= 1000
    assert 5 <= counts["sonar/grid"] <= 7  # 0.5 Hz over 12 s, not 2 Hz (24)
    graph = graph_from_text(metadata(log)["forkpilot.graph"]["graph"])
    assert not any("sim/truth" in n.inputs for n in graph.nodes)
    # replay of the log through each guidance node reproduces its outputs exactly
    for node in ("path_generation", "path_tracking", "safety", "central_unit"):
        rep = replay(log, node)
        assert rep.compared > 0 and rep.mismatch_count == 0 and rep.identical == rep.compared, (node, rep.mismatches[:3])


def test_cli_refuses_bad_input_with_one_line():
    for args, needle in (
        (["run", "--scenario", "nowhere"], "unknown scenario"),
        (["run", "--speed", "5"], "--speed"),
        (["run", "--sensors", "radar"], "--sensors"),
        (["run", "--log-topics", "radar/*"], "--log-topics"),
        (["run", "--log-topics", "vehicle/*@fast"], "--log-topics"),
        (["campaign", "--scenarios", "campus,nowhere"], "unknown scenario"),
    ):
        p = subprocess.run(FORKPILOT + args, capture_output=True, text=True, timeout=120)
        assert p.returncode == 2, (args, p.stdout, p.stderr)
        assert p.stderr.strip().startswith("error:") and needle in p.stderr and "Traceback" not in p.stderr


def test_log_selection_globs_drops_and_rates():
    from forkpilot.bus.registry import TOPICS
    from forkpilot.errors import ConfigError
    from forkpilot.guidance.run import DEFAULT_LOG_TOPICS, ThinnedRecorder, log_selection
    from forkpilot.bus import schema as s

    logged = {n for n, t in TOPICS.items() if t.logged}
    assert set(log_selection("*")) == logged and set(log_selection("*").values()) == {0.0}
    sel = log_selection(DEFAULT_LOG_TOPICS)
    assert set(sel) == logged - {"sensors/sonar"} and sel["sonar/grid"] == pytest.approx(2.0)
    assert set(log_selection("vehicle/*,!vehicle/odometry")) == {n for n in logged if n.startswith("vehicle/")} - {"vehicle/odometry"}
    with pytest.raises(ConfigError, match="matches no logged topic"):
        log_selection("guidance/*,nothing/here")
    # thinning: a message is forwarded when its own time is >= the interval after the last forwarded
    got = []
    rec = ThinnedRecorder(type("R", (), {"write": lambda self, tp, m, lt=None, d=None: got.append((tp, m.t_ns))})(), {"safety/demand": 0.5, "guidance/path": 0.0})
    for k in range(12):
        t = k * 200_000_000
        rec.write("safety/demand", s.SafetyDemand(t_ns=t, level="clear", speed_limit_mps=1.0), t)
        rec.write("guidance/path", s.PathMsg(t_ns=t, xs=(), ys=()), t)
        rec.write("vehicle/odometry", s.Odometry(t_ns=t, pose=s.Pose2D(0, 0, 0), speed_mps=0, yaw_rate_radps=0, steer_rad=0, distance_m=0), t)
    assert [t for tp, t in got if tp == "safety/demand"] == [0, 600_000_000, 1_200_000_000, 1_800_000_000]
    assert len([1 for tp, _ in got if tp == "guidance/path"]) == 12 and not any(tp == "vehicle/odometry" for tp, _ in got)


def test_campaign_worst_runs_reproduce_commands():
    from forkpilot.guidance.cli import badness, reproduce_command

    runs = [
        {"scenario": "campus", "seed": 0, "completed": True, "collisions": 0, "emergency_stops": 0, "min_clearance_m": 2.0, "max_abs_cross_track_m": 0.1},
        {"scenario": "obstacles", "seed": 3, "completed": False, "collisions": 1, "emergency_stops": 0, "min_clearance_m": 0.0, "max_abs_cross_track_m": 0.4, "speed_mps": 2.0},
        {"scenario": "random:7", "seed": 7, "completed": False, "collisions": 0, "emergency_stops": 1, "min_clearance_m": 0.5, "max_abs_cross_track_m": 0.2},
    ]
    worst = sorted(runs, key=badness)
    assert [r["scenario"] for r in worst] == ["obstacles", "random:7", "campus"]
    assert reproduce_command(worst[0]) == "forkpilot run --scenario obstacles --seed 3 --speed 2.0"


@pytest.mark.slow
def test_campaign_runs_in_processes_and_names_the_worst():
    p = subprocess.run(
        FORKPILOT + ["campaign", "--scenarios", "campus", "--n", "2", "--seed", "5", "--duration", "1.5", "--workers", "2", "--worst", "1", "--json"],
        capture_output=True, text=True, timeout=900,
    )
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)  # exactly one JSON document
    assert [(r["scenario"], r["seed"]) for r in doc["runs"]] == [("campus", 5), ("campus", 6)]
    assert all(REQUIRED_KEYS <= set(r) for r in doc["runs"])
    assert doc["totals"]["runs"] == 2 and doc["totals"]["collisions"] == 0
    assert len(doc["worst"]) == 1 and doc["worst"][0]["command"].startswith("forkpilot run --scenario campus --seed ")
    assert doc["worst"][0]["command"].endswith("--duration 1.5")


class _Box:
    obstacle = True
    bound_radius_m = 0.5

    def __init__(self, x0, x1, y0, y1):
        self._fp = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]

    def footprint(self):
        import numpy as np

        return np.array(self._fp, dtype=float)


class _World:
    def __init__(self, solids):
        self._solids = solids

    def solids_at(self, t_s):
        return self._solids


def test_unanswered_hazard_is_counted_and_a_stop_answers_it():
    from forkpilot.bus import schema as s
    from forkpilot.guidance.config import default_config
    from forkpilot.guidance.run import Scorer, _hazard_probe

    spec = default_spec()
    front = spec.geometry.front_m
    # a box 0.5 m ahead of the front edge: inside the 0.93 m stopping distance at 1 m/s
    probe = _hazard_probe(_World([_Box(front + 0.5, front + 1.0, -0.3, 0.3)]), spec, default_config())
    gap, d_stop = probe(0.0, s.Pose2D(0.0, 0.0, 0.0), 1.0, 0.0)
    assert gap == pytest.approx(0.5, abs=1e-9) and d_stop == pytest.approx(1 / 3 + 0.6)

    def drive(level):
        sc = Scorer(route_m=100.0, closed=False, hazard=probe, response_s=spec.safety.response_time_s)
        sc("safety/demand", s.SafetyDemand(t_ns=0, level=level, speed_limit_mps=0.0), 0)
        for k in range(100):  # 1 s at 100 Hz, standing still in the world (the box stays 0.5 m ahead)
            g = s.GroundTruth(t_ns=k * 10_000_000, pose=s.Pose2D(0.0, 0.0, 0.0), speed_mps=1.0, cross_track_m=0.0, route_s_m=0.0)
            sc("sim/truth", g, g.t_ns)
        return sc.hazard_events

    assert drive("clear") == 1  # counted once, after the response time
    assert drive("stop") == 0


def test_off_road_is_how_far_the_footprint_passed_the_road_edge():
    from forkpilot.bus import schema as s
    from forkpilot.guidance.run import Scorer

    width, half_truck = 5.0, 0.6
    # right-hand traffic: the lane centre 1.25 m right of the road's centre line
    sc = Scorer(route_m=100.0, closed=False, lane_m=-width / 4, road_half_m=width / 2, truck_half_m=half_truck)
    for k, xt in enumerate((0.0, 1.0, 3.0, 4.2, 2.0, -1.5)):  # left +; -1.5: 0.85 m past the right edge
        g = s.GroundTruth(t_ns=k * 10_000_000, pose=s.Pose2D(0.0, 0.0, 0.0), speed_mps=1.0, cross_track_m=xt, route_s_m=float(k))
        sc("sim/truth", g, g.t_ns)
    # worst: 4.2 m left of the lane centre, the left side at -1.25 + 4.2 + 0.6 = 3.55 m, 1.05 m past the edge
    assert sc.off_road_m == pytest.approx(-width / 4 + 4.2 + half_truck - width / 2)
    on = Scorer(route_m=100.0, closed=False, lane_m=-width / 4, road_half_m=width / 2, truck_half_m=half_truck)
    g = s.GroundTruth(t_ns=0, pose=s.Pose2D(0.0, 0.0, 0.0), speed_mps=1.0, cross_track_m=0.5, route_s_m=0.0)
    on("sim/truth", g, 0)
    assert on.off_road_m == 0.0  # stayed on the road


def test_campaign_ranks_a_run_that_left_the_road_before_an_incomplete_one():
    from forkpilot.guidance.cli import badness

    runs = [
        {"scenario": "random:1", "seed": 1, "completed": False, "collisions": 0, "emergency_stops": 0, "min_clearance_m": 0.32, "max_abs_cross_track_m": 1.5, "off_road_m": 0.0},
        {"scenario": "random:31", "seed": 31, "completed": False, "collisions": 0, "emergency_stops": 0, "min_clearance_m": 3.2, "max_abs_cross_track_m": 81.9, "off_road_m": 79.4},
        {"scenario": "random:2", "seed": 2, "completed": False, "collisions": 1, "emergency_stops": 0, "min_clearance_m": 0.0, "max_abs_cross_track_m": 0.4, "off_road_m": 0.0},
    ]
    assert [r["scenario"] for r in sorted(runs, key=badness)] == ["random:2", "random:31", "random:1"]


def test_default_budget_is_the_route_at_two_thirds_of_cruise_plus_a_minute():
    from forkpilot.guidance.run import default_duration_s

    route_m = mission_for(load_scenario("obstacles"), default_spec()).route_m
    budget = default_duration_s(route_m, 1.0)
    # a truck averaging two thirds of 1 m/s covers the route with one minute to spare
    assert (budget - 60.0) * (2.0 / 3.0) == pytest.approx(route_m, rel=1e-12)
    # and the budget scales inversely with the cruise speed
    assert default_duration_s(route_m, 2.0) - 60.0 == pytest.approx((budget - 60.0) / 2.0, rel=1e-12)
