"""`forkpilot run --sensors`: every subset with the camera builds a graph whose nodes all accept their
configuration, and the central unit watches exactly the proposals that some node of that graph publishes."""

from __future__ import annotations

import pytest

from forkpilot.bus.graph import build_nodes, graph_from_text
from forkpilot.guidance.config import resolve_spec
from forkpilot.guidance.run import RunOptions, build_graph_text, mission_for
from forkpilot.sim.scenario import load_scenario

SUBSETS = [("camera",), ("camera", "sonar"), ("camera", "ir"), ("camera", "sonar", "ir")]


@pytest.mark.parametrize("sensors", SUBSETS, ids=["+".join(s) for s in SUBSETS])
def test_every_sensor_subset_builds_and_watches_only_published_proposals(sensors):
    opts = RunOptions(scenario="campus", sensors=sensors)
    mission = mission_for(load_scenario("campus"), resolve_spec(None))
    graph = graph_from_text(build_graph_text(opts, mission), "test graph")
    nodes = build_nodes(graph)  # raised ConfigError for camera-only before the watch was filtered
    published = {t for n in nodes for t in n.outputs}
    central = next(n for n in nodes if type(n).__name__ == "CentralUnitNode")
    watched = set(central.cfg.slow_after_periods)
    assert watched <= published | {"vehicle/odometry", "safety/demand"}
    assert ("ir/proposal" in watched) == ("ir" in sensors)
    assert ("sonar/proposal" in watched) == ("sonar" in sensors)
    assert "vision/proposal" in watched
