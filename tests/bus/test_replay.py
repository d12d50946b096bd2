"""Process replay: recorded inputs through one node reproduce its recorded outputs; changes are caught."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from forkpilot.bus.graph import graph_from_text, load_graph
from forkpilot.bus.local import run_graph
from forkpilot.bus.logread import iter_raw, log_info, metadata
from forkpilot.bus.recorder import Recorder
from forkpilot.bus.replay import Differ, replay
from forkpilot.bus import schema as s
from forkpilot.errors import InputError


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "demo.mcap"
    run_graph(load_graph("demo"), 8_000_000_000, log=str(path))
    return path


@pytest.mark.parametrize("node", ["driver", "motor_control", "truck", "dead_reckoning"])
def test_replay_reproduces_every_node(demo_log, node):
    rep = replay(demo_log, node)
    assert rep.ok, rep.to_dict()
    assert rep.compared == sum(rep.recorded_outputs.values()) > 0
    assert rep.identical == rep.compared  # byte for byte
    assert rep.steps == {"driver": 401, "motor_control": 801, "truck": 801, "dead_reckoning": 801}[node]


def _graph_with(node: str, class_path: str, params: dict):
    g = load_graph("demo")
    spec = g.node(node)
    spec.class_path = class_path
    spec.params = params
    return g


def test_small_regression_caught_and_tolerance_applies(demo_log):
    g = _graph_with("dead_reckoning", "tests.bus.helpers:NudgedDeadReckoning", {"nudge_m": 1e-7})
    rep = replay(demo_log, "dead_reckoning", graph=g)
    assert not rep.ok
    assert rep.mismatch_count == 801  # every odometry message, one field each
    assert {m.field for m in rep.mismatches} == {"pose.x_m"}
    assert abs(rep.mismatches[0].replayed - rep.mismatches[0].recorded - 1e-7) < 1e-12
    assert replay(demo_log, "dead_reckoning", graph=g, tolerances={"pose.x_m": 1e-6}).ok
    assert replay(demo_log, "dead_reckoning", graph=g, tolerances={"vehicle/odometry:pose.*": 1e-6}).ok
    assert not replay(demo_log, "dead_reckoning", graph=g, tolerances={"pose.y_m": 1e-6}).ok


def test_different_seed_caught(demo_log):
    g = load_graph("demo")
    g.node("truck").params["seed"] = 2
    rep = replay(demo_log, "truck", graph=g)
    assert not rep.ok
    assert any(m.topic == "sim/truth" for m in rep.mismatches)


def test_edited_log_caught(demo_log, tmp_path):
    """Drop one encoder reading from the log: dead reckoning's recorded odometry no longer follows
    from its inputs (openpilot's fault-injection by editing a log)."""
    meta = metadata(demo_log)["forkpilot.graph"]
    out = tmp_path / "edited.mcap"
    dropped = False
    with Recorder(str(out), graph_text=meta["graph"], node_order=meta["node_order"].split(","), viz=False) as rec:
        for r in iter_raw(demo_log):
            if r.topic == "sensors/encoders" and r.log_time_ns == 3_000_000_000 and not dropped:
                dropped = True
                continue
            rec.write(r.topic, r.decode(), r.log_time_ns, data=r.data)
    assert dropped
    rep = replay(out, "dead_reckoning")
    assert not rep.ok
    assert min(m.t_ns for m in rep.mismatches) == 3_000_000_000
    assert replay(out, "driver").ok  # nodes upstream of the edit are unaffected


def test_differ_semantics():
    d = Differ(abs_tol=1e-9)
    a = s.Odometry(t_ns=1, pose=s.Pose2D(1.0, 2.0, 0.0), speed_mps=float("nan"), yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0)
    b = s.Odometry(t_ns=1, pose=s.Pose2D(1.0 + 1e-12, 2.0, 0.0), speed_mps=float("nan"), yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0)
    assert d.diff("vehicle/odometry", a, b) == []  # within tolerance, NaN equals NaN
    c = s.Odometry(t_ns=2, valid=False, pose=s.Pose2D(1.0, 2.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0)
    assert [f for f, _, _ in d.diff("vehicle/odometry", a, c)] == ["t_ns", "valid", "speed_mps"]
    import numpy as np

    p1 = s.Points3D(t_ns=0, points=s.Array.from_numpy(np.zeros((4, 3), np.float32)))
    p2 = s.Points3D(t_ns=0, points=s.Array.from_numpy(np.full((4, 3), 1e-3, np.float32)))
    assert [f for f, _, _ in d.diff("ir/points", p1, p2)] == ["points"]
    assert Differ({"points": 1e-2}).diff("ir/points", p1, p2) == []


def test_replay_cli_exit_codes(demo_log, tmp_path):
    ok = subprocess.run([sys.executable, "-m", "forkpilot", "replay", str(demo_log), "--node", "dead_reckoning", "--json"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    doc = json.loads(ok.stdout)
    assert doc["ok"] and doc["identical"] == doc["compared"] == 801
    bad = subprocess.run([sys.executable, "-m", "forkpilot", "replay", str(demo_log), "--node", "nobody"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and "nobody" in bad.stderr


def test_log_cut_short_is_read_up_to_the_cut(demo_log, tmp_path):
    """A run killed mid-way leaves a file without summary or footer: the complete chunks before
    the cut are still read, replay still agrees on them, and a cut before any message is refused."""
    data = demo_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    full, part = log_info(demo_log), log_info(cut)
    assert 0 < part.messages < full.messages
    assert part.metadata["forkpilot.read"]["truncated"] == "true"
    rep = replay(cut, "dead_reckoning")
    assert rep.ok and rep.truncated and 0 < rep.compared < 801
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(data[:200])
    with pytest.raises(InputError, match="damaged"):
        list(iter_raw(tiny))


def test_log_info_cli_json(demo_log):
    res = subprocess.run([sys.executable, "-m", "forkpilot", "log", "info", str(demo_log), "--json"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    ch = {c["topic"]: c for c in doc["channels"]}
    assert ch["sensors/encoders"]["count"] == 801 and abs(ch["sensors/encoders"]["rate_hz"] - 100.0) < 1e-9
    assert ch["vehicle/actuator_command"]["count"] == 401 and abs(ch["vehicle/actuator_command"]["rate_hz"] - 50.0) < 1e-9
    assert doc["duration_s"] == 8.0


def test_replay_of_driver_published_topics(tmp_path):
    """Messages from outside the graph (a driver's bus.publish) are fed as the bus fed them: before
    the first step if published before it, otherwise at the node's next step."""
    from forkpilot.bus.graph import build_nodes
    from forkpilot.bus.local import LocalBus

    text = "graph: ext\nvehicle: ext\nexternal: [system/status]\nnodes:\n  - name: tally\n    class: tests.bus.helpers:StatusTally\n"
    g = graph_from_text(text)
    path = tmp_path / "ext.mcap"
    hb = iter(range(1, 10_000))
    with Recorder(str(path), graph_text=text, node_order=["tally"]) as rec:
        bus = LocalBus(build_nodes(g), recorder=rec)
        status = lambda: s.NodeStatus(t_ns=bus.now_ns, node="drv", state="ok", heartbeat=next(hb))  # noqa: E731
        bus.publish("system/status", status())  # before the first step: seen at t = 0
        for k in range(50):
            bus.step()
            for _ in range(k % 3):
                bus.publish("system/status", status())
        rec.end_ns = bus.now_ns
    first = next(r.decode() for r in iter_raw(path, {"vehicle/wheel_state"}))
    assert (first.steer_rad, first.wheel_radps) == (1.0, 1.0)
    rep = replay(path, "tally")
    assert rep.ok and rep.compared == 50 and rep.identical == 50


def test_replay_reports_a_raising_node_and_skips_unlogged_outputs(tmp_path):
    text = "graph: r\nvehicle: r\nnodes:\n  - name: clk\n    class: tests.bus.helpers:TickingClock\n  - name: tally\n    class: tests.bus.helpers:StatusTally\n"
    path = tmp_path / "r.mcap"
    run_graph(graph_from_text(text), 100_000_000, log=str(path))
    clk = replay(path, "clk")
    assert clk.ok and clk.unlogged_outputs == ["sim/clock"] and clk.compared == 11
    raising = graph_from_text(text.replace("tests.bus.helpers:StatusTally", "tests.bus.helpers:RaisingTally"))
    rep = replay(path, "tally", graph=raising)
    assert not rep.ok and rep.steps == 3
    assert "ZeroDivisionError" in rep.error and "t=30000000" in rep.error


def test_replay_all_nodes_cli(demo_log):
    res = subprocess.run([sys.executable, "-m", "forkpilot", "replay", str(demo_log), "--all", "--json"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["ok"] and [n["node"] for n in doc["nodes"]] == ["driver", "motor_control", "truck", "dead_reckoning"]
    both = subprocess.run([sys.executable, "-m", "forkpilot", "replay", str(demo_log), "--all", "--node", "truck"], capture_output=True, text=True)
    assert both.returncode == 2 and "exactly one" in both.stderr
