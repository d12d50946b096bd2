"""Issue 9's health target, node by node, in simulated time: each node of the truck graph killed (or
each of the simulator's sensors unplugged) in turn; the first slow-down or stop demand must come
within three of that node's periods (read from the graph), the truck must stand still within its
bound, and the run's log must hold the fault and the reaction."""

from __future__ import annotations

import pytest

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.deploy import scenarios as sc_mod
from forkpilot.deploy.events import EventLog
from forkpilot.deploy.faults import Kill, KilledNode, fault_from_dict
from forkpilot.errors import ConfigError, InputError

NODE_SCENARIOS = [n for n in sc_mod.scenario_names() if sc_mod.get_scenario(n).expect.react_within_periods is not None]

#: scenarios whose reaction is not yet within three periods, and why (measured on seed 0)
WAITING: dict[str, str] = {}  # scenario -> why its reaction is not yet within three periods


def _truck_available() -> None:
    pytest.importorskip("forkpilot.guidance.run", reason="forkpilot run's graph builder is not in this build")
    try:
        sc_mod.graph_path("truck")
    except InputError as exc:
        pytest.skip(str(exc))


def _params():
    for name in NODE_SCENARIOS:
        marks = [pytest.mark.xfail(strict=True, reason=WAITING[name])] if name in WAITING else []
        yield pytest.param(name, marks=marks, id=name)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(_params()))
def test_every_node_of_the_truck_reacts_within_three_of_its_periods(name):
    _truck_available()
    sc = sc_mod.get_scenario(name)
    res = sc_mod.run_scenario(name, seed=0)
    o = res.outcome
    # the period is the graph's, not the scenario's: a killed node's period_s, a sensor's stream period
    assert o.period_s is not None and o.period_s > 0
    checks = {c.name: c for c in res.checks}
    assert checks["no_collision"].passed and checks["max_speed"].passed
    kinds = [e.kind for e in res.events]
    assert "fault_start" in kinds, kinds  # the log records the fault ...
    assert o.reaction is not None, "no slow-down or stop demand at all"
    assert o.reaction_periods <= sc.expect.react_within_periods, (o.reaction, o.reaction_periods)
    assert any(e.kind == "reaction" and e.t_ns / 1e9 >= res.fault_window_s[0] for e in res.events)  # ... and the reaction
    assert o.stop_after_s is not None and o.stop_after_s <= sc.expect.stop_within_s, o.stop_after_s
    if sc.expect.recover_within_s is not None:
        assert o.recovered_after_s is not None and o.recovered_after_s <= sc.expect.recover_within_s
    assert res.passed, [(c.name, c.value, c.limit) for c in res.checks if not c.passed]


def test_every_node_and_sensor_of_the_truck_graph_has_a_scenario():
    """Every node of the shipped truck graph but the simulator (the world itself) and motor control
    (whose loss the simulated drives cannot notice: see docs) is killed by a scenario, and every raw
    sensor stream of the simulator is unplugged by one."""
    from forkpilot.bus.graph import load_graph

    g = load_graph(sc_mod.graph_path("truck"))
    killed, dropped = set(), set()
    for name in NODE_SCENARIOS:
        for f in sc_mod.get_scenario(name).faults:
            if f["kind"] == "kill":
                killed.add(f["node"])
            elif f["kind"] == "drop":
                dropped.update(f["topics"])
    assert killed == {n.name for n in g.nodes} - {"simulator", "motor_control"}
    assert dropped == {t for t in g.node("simulator").outputs if t.startswith("sensors/")}


def test_the_faulted_period_is_read_from_the_graph():
    """A killed node's period is its graph period (a graph override included); a dropped sensor's is
    the longer of its producer's period and the registry's 1/rate."""
    from forkpilot.bus.graph import build_nodes, load_graph

    nodes = build_nodes(load_graph(sc_mod.graph_path("drive-loop")))
    by = {n.name: n for n in nodes}
    kill = sc_mod.get_scenario("kill-central-unit")  # drops vehicle/actuator_command (50 Hz)
    assert sc_mod.faulted_period(kill, nodes) == ("drop vehicle/actuator_command", pytest.approx(by["central_unit"].period_s))
    by["central_unit"].period_s = 0.05  # as `period_s: 0.05` in the graph would set it: slower than the registry's 50 Hz
    assert sc_mod.faulted_period(kill, nodes)[1] == pytest.approx(0.05)
    sc = kill.model_copy(update={"faults": ({"kind": "kill", "node": "central_unit", "start_s": 1.0, "end_s": 2.0},)})
    assert sc_mod.faulted_period(sc, nodes) == ("kill central_unit", pytest.approx(0.05))
    # the simulator steps every 10 ms but delivers camera frames at the registry's 10 Hz
    sim = type("Sim", (), {"name": "simulator", "period_s": 0.01, "outputs": ("sensors/camera", "sensors/encoders")})()
    cam = kill.model_copy(update={"faults": ({"kind": "drop", "topics": ["sensors/camera"], "start_s": 1.0},)})
    enc = kill.model_copy(update={"faults": ({"kind": "drop", "topics": ["sensors/encoders"], "start_s": 1.0},)})
    assert sc_mod.faulted_period(cam, [sim])[1] == pytest.approx(0.1)
    assert sc_mod.faulted_period(enc, [sim])[1] == pytest.approx(0.01)


class Counter(NodeCore):
    """Counts its own steps: shows whether a core stepped while killed and whether it was rebuilt."""

    name = "counter"
    period_s = 0.1
    outputs = ("system/status",)

    def __init__(self) -> None:
        self.n = 0

    def update(self, t_ns, inputs):
        self.n += 1
        return {"system/status": s.NodeStatus(t_ns=t_ns, node="counter", state="ok", heartbeat=self.n)}


def _run(node: NodeCore, steps: int) -> list[tuple[int, int]]:
    out = []
    for k in range(steps):
        t = k * 100_000_000
        msg = node.update(t, {}).get("system/status")
        if msg is not None:
            out.append((t, msg.heartbeat))
    return out


def test_a_killed_node_does_not_step_and_comes_back_fresh():
    log = EventLog("faults")
    kill = Kill(topics=(), node="counter", start_s=0.3, end_s=0.6, restart="fresh")
    got = _run(KilledNode(Counter(), kill, Counter, log), 10)
    # steps 0-2 count 1-3; 0.3-0.5 s silent; from 0.6 s a new core counts from 1 again
    assert got == [(0, 1), (100_000_000, 2), (200_000_000, 3), (600_000_000, 1), (700_000_000, 2), (800_000_000, 3), (900_000_000, 4)]
    assert [(e.kind, e.t_ns) for e in log.events] == [("fault_start", 300_000_000), ("fault_end", 600_000_000)]


def test_a_node_with_restart_policy_never_stays_down():
    # dead reckoning's policy in deploy.yaml is never: its kill has no end whatever end_s says
    kill = fault_from_dict({"kind": "kill", "node": "dead_reckoning", "start_s": 0.3, "end_s": 0.6})
    assert kill.restart == "never" and kill.end_s is None
    assert fault_from_dict({"kind": "kill", "node": "vision", "start_s": 0.3, "end_s": 0.6}).restart == "fresh"
    got = _run(KilledNode(Counter(), Kill(topics=(), node="counter", start_s=0.3, restart="never"), Counter, EventLog("f")), 10)
    assert got == [(0, 1), (100_000_000, 2), (200_000_000, 3)]
    with pytest.raises(ConfigError, match="name the node"):
        fault_from_dict({"kind": "kill", "start_s": 1.0})
    with pytest.raises(ConfigError, match="fresh or never"):
        fault_from_dict({"kind": "kill", "node": "vision", "restart": "resume"})


def test_a_kill_of_a_node_not_in_the_graph_is_refused():
    from forkpilot.bus.graph import build_nodes, load_graph

    nodes = build_nodes(load_graph(sc_mod.graph_path("drive-loop")))
    name = "truck-kill-vision"  # the drive loop has no vision node
    with pytest.raises(InputError, match="vision, not a node of graph"):
        sc_mod.run_scenario(name, nodes=nodes)


def test_demands_are_told_from_normal_commands():
    m = sc_mod.scenario_file().thresholds.demand_markers
    cmd = lambda *limits: s.ActuatorCommand(t_ns=0, steer_rad=0.0, wheel_radps=10.0, limits=limits)  # noqa: E731
    assert sc_mod.demand_text("vehicle/actuator_command", cmd("jerk", "acceleration", "steer_limit"), m) is None
    assert sc_mod.demand_text("vehicle/actuator_command", cmd("jerk", "safety_stale"), m) == "safety_stale"
    assert sc_mod.demand_text("vehicle/drive_command", cmd("late", "deceleration"), m) == "late"
    assert sc_mod.demand_text("vehicle/drive_command", cmd("steer_rate"), m) is None
    assert sc_mod.demand_text("safety/demand", s.SafetyDemand(t_ns=0, level="clear", speed_limit_mps=2.0), m) is None
    assert sc_mod.demand_text("safety/demand", s.SafetyDemand(t_ns=0, level="stop", speed_limit_mps=0.0, reason="watchdog: x stale (120 ms)"), m) == "stop: watchdog: x stale (120 ms)"
    prop = lambda reason, valid=True: s.CommandProposal(t_ns=0, valid=valid, source="stanley", preeminence=s.Preeminence.VISION, curvature_1pm=0.0, speed_mps=0.5, expiry_ns=1, reason=reason)  # noqa: E731
    assert sc_mod.demand_text("guidance/proposal", prop("path late (310 ms): slowing"), m) == "path late (310 ms): slowing"
    assert sc_mod.demand_text("guidance/proposal", prop(""), m) is None
    assert sc_mod.demand_text("guidance/proposal", prop("path late", valid=False), m) is None  # an invalid proposal asks nothing
    assert sc_mod.demand_text("vision/proposal", prop("late"), m) is None  # a topic without markers
    # the log records a change of the kind of demand, not every step of a growing age
    assert sc_mod.demand_key("stop: watchdog: x stale (120 ms)") == sc_mod.demand_key("stop: watchdog: x stale (140 ms)")


def test_a_demand_is_attributed_to_the_node_whose_outputs_it_names_or_reads():
    from forkpilot.bus.graph import load_graph

    g = load_graph(sc_mod.graph_path("truck"))
    vision, central, odo = set(g.node("vision").outputs), set(g.node("central_unit").outputs), set(g.node("dead_reckoning").outputs)
    path_gen = set(g.node("path_generation").outputs)
    a = sc_mod.attributable
    assert a("stale_slow:vision/proposal", "vehicle/actuator_command", vision, g)
    assert not a("stale_slow:vehicle/odometry", "vehicle/actuator_command", vision, g)  # a late odometry, not the camera
    assert a("safety_stop,odometry_stale", "vehicle/actuator_command", odo, g)  # the central unit's alias for odometry
    assert a("late", "vehicle/drive_command", central, g)  # motor control reads the central unit's commands
    assert not a("late", "vehicle/drive_command", vision, g)
    assert a("path late (300 ms): slowing", "guidance/proposal", path_gen, g)  # path tracking reads guidance/path
    assert not a("path late (300 ms): slowing", "guidance/proposal", vision, g)


@pytest.mark.slow
def test_without_a_fault_the_truck_graph_shows_no_demand_and_the_verdict_fails():
    """The reactions above are the faults' doing: the same run without a fault shows no slow-down or
    stop demand in the window, and judged as a kill scenario every reaction check fails."""
    _truck_available()
    from forkpilot.bus.graph import build_nodes
    from forkpilot.bus.local import LocalBus

    sc = sc_mod.get_scenario("truck-kill-central-unit")
    nodes = build_nodes(sc_mod._scenario_graph(sc, 0))
    log = []
    LocalBus(nodes, observers=[lambda tp, msg, t: log.append((t, tp, msg))]).run(int(sc.duration_s * 1e9))
    markers = sc_mod.scenario_file().thresholds.demand_markers
    assert [e for e in sc_mod.reaction_events(log, markers) if e.t_ns >= 3e9] == []
    res = sc_mod.evaluate("truck-kill-central-unit", sc, log, events=[], faulted=sc_mod.faulted_period(sc, nodes))
    verdict = {c.name: c.passed for c in res.checks}
    assert not verdict["react_within_periods"] and not verdict["reaction_logged"] and not verdict["stop_within_s"] and not verdict["fault_logged"]
    assert res.outcome.reaction is None and res.outcome.stop_after_s is None and res.outcome.recovered_after_s is None
