"""Graph files: the shipped graphs pass; each kind of disagreement with the registry is refused."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from forkpilot.bus.graph import build_nodes, check_graph, graph_from_text, load_graph
from forkpilot.errors import ConfigError, InputError



def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "forkpilot", *args], capture_output=True, text=True)

DRIVER = """
  - name: driver
    class: forkpilot.bus.demo:ScriptedDriver
    outputs: [vehicle/actuator_command]
"""
TRUCK = """
  - name: truck
    class: forkpilot.bus.demo:TruckPlant
    params: {command_topic: vehicle/actuator_command}
    inputs: {vehicle/actuator_command: latest}
    outputs: [sensors/encoders, vehicle/wheel_state, sim/truth]
"""


def graph(nodes: str, extra: str = "") -> str:
    return textwrap.dedent(f"graph: t\nvehicle: t\n{extra}nodes:\n") + nodes


def kinds(text: str) -> list[str]:
    return [p.kind for p in check_graph(graph_from_text(text)).errors]


def test_shipped_demo_graph_is_clean():
    g = load_graph("demo")
    rep = check_graph(g)
    assert rep.ok, rep.problems
    nodes = build_nodes(g)
    assert [n.name for n in nodes] == ["driver", "motor_control", "truck", "dead_reckoning"]
    assert [n.period_ns for n in nodes] == [20_000_000, 10_000_000, 10_000_000, 10_000_000]


def test_missing_producer_refused(tmp_path):
    text = graph(TRUCK)  # nobody produces vehicle/actuator_command
    assert kinds(text) == ["no_producer"]
    f = tmp_path / "g.yaml"
    f.write_text(text)
    res = cli("graph", "check", str(f))
    assert res.returncode == 1
    assert "no node produces" in res.stdout
    # declaring it external (a driver publishes it) makes the graph acceptable
    assert kinds(graph(TRUCK, "external: [vehicle/actuator_command]\n")) == []


def test_type_mismatch_refused():
    bad = TRUCK.replace("{vehicle/actuator_command: latest}", "{vehicle/actuator_command: {mode: latest, type: Odometry}}")
    assert kinds(graph(DRIVER + bad)) == ["type_mismatch"]


def test_class_declared_type_mismatch_refused():
    assert kinds(graph("""
  - name: n
    class: tests.bus.helpers:WrongTypeNode
""", "external: [vehicle/odometry]\n")) == ["type_mismatch"]


def test_rate_a_consumer_cannot_get_refused():
    slow = DRIVER + TRUCK.replace("params: {command_topic: vehicle/actuator_command}", "params: {command_topic: vehicle/actuator_command}\n    period_s: 0.05")
    consumer = """
  - name: dr
    class: forkpilot.vehicle.nodes:DeadReckoningNode
    inputs: {sensors/encoders: {mode: queue, min_rate_hz: 100}}
    outputs: [vehicle/odometry]
"""
    ks = kinds(graph(slow + consumer))
    # the truck steps at 20 Hz: below the registry's 100 Hz for its topics, and below dr's need
    assert ks.count("rate") == 4 and set(ks) == {"rate"}, ks
    assert kinds(graph(DRIVER + TRUCK + consumer)) == []


def test_unknown_topic_class_and_two_producers():
    assert "unknown_topic" in kinds(graph(DRIVER.replace("vehicle/actuator_command", "no/such")))
    assert kinds(graph("""
  - name: n
    class: forkpilot.bus.demo:NoSuchNode
""")) == ["class"]
    assert kinds(graph("""
  - name: n
    class: no_such_module.x:Y
""")) == ["class"]
    two = DRIVER + DRIVER.replace("name: driver", "name: driver2")
    assert "two_producers" in kinds(graph(two))


def test_declaration_disagreeing_with_class_refused():
    assert kinds(graph(DRIVER.replace("outputs: [vehicle/actuator_command]", "outputs: [vehicle/odometry]"))) == ["class"]


def test_bad_files_give_one_line_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_graph(tmp_path / "nope.yaml")
    f = tmp_path / "bad.yaml"
    f.write_text("nodes: [\n")
    with pytest.raises(InputError, match="not valid YAML"):
        load_graph(f)
    with pytest.raises(ConfigError, match="nodes.0.period_s"):
        graph_from_text(graph(DRIVER + "    period_s: -1\n"))
    with pytest.raises(ConfigError, match="repeated node name"):
        graph_from_text(graph(DRIVER + DRIVER))
    # through the real entry point: one line on stderr, exit 2, no traceback
    res = cli("graph", "check", str(f))
    assert res.returncode == 2
    assert res.stderr.startswith("error: ") and "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_check_json_is_one_document(tmp_path):
    import json

    res = cli("graph", "check", "demo", "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["ok"] is True and doc["nodes"] == ["driver", "motor_control", "truck", "dead_reckoning"]
