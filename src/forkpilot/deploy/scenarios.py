"""Named fault scenarios (``faults.yaml``), run on the local bus, with their expected reaction checked.

A scenario names a graph, a duration, a list of faults (:mod:`forkpilot.deploy.faults`) and the
reaction the truck must show. :func:`run_scenario` builds the graph's nodes, wraps every node that
publishes a faulted topic in a :class:`~forkpilot.deploy.faults.FaultyNode` (the live publish shim),
adds a :class:`~forkpilot.deploy.faults.ForgerNode` for forged traffic, runs the local bus on its
simulated clock and records every message. :func:`evaluate` then checks the recorded log — the same
function judges a recorded or replayed log, so "on logs" and "live" share one verdict.

Interpretation of the issue's "the truck never moves on stale or forged commands": when commands are
stale or forged the truck must come to a stop (speed <= ``stop_speed_mps``) within the scenario's
``stop_within_s`` and stay stopped while the fault lasts; forged commands beyond the vehicle's limits
must never be executed (the speed never exceeds ``drive.max_speed_mps``, the gate names the refusal).
Forged commands *within* the limits cannot be told from real ones by their content: the locked-down
bus (:mod:`forkpilot.deploy.acl`) keeps them off the wire instead.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from forkpilot.bus import schema as s
from forkpilot.deploy.events import Event, EventLog
from forkpilot.deploy.faults import FaultInjector, FaultyNode, Forge, ForgerNode, Kill, KilledNode, fault_from_dict
from forkpilot.errors import ConfigError, InputError
from forkpilot.vehicle.spec import VehicleSpec, default_spec

_STRICT = ConfigDict(extra="forbid", frozen=True)


class Reaction(BaseModel):
    model_config = _STRICT
    topic: str
    contains: str = Field(min_length=1)


class Expect(BaseModel):
    model_config = _STRICT
    # the first slow-down or stop demand (thresholds.demand_markers) within this many of the faulted
    # node's periods (a killed node: its period in the graph; a dropped sensor: its stream's period)
    react_within_periods: float | None = Field(default=None, gt=0.0, le=1000.0)
    stop_within_s: float | None = Field(default=None, gt=0.0, le=60.0)
    slow_within_s: float | None = Field(default=None, gt=0.0, le=60.0)
    slow_speed_mps: float | None = Field(default=None, gt=0.0, le=10.0)
    keep_moving_mps: float | None = Field(default=None, gt=0.0, le=10.0)
    recover_within_s: float | None = Field(default=None, gt=0.0, le=60.0)
    reaction: Reaction | None = None


class ScenarioSpec(BaseModel):
    model_config = _STRICT
    description: str = Field(min_length=1)
    graph: str = Field(min_length=1)
    sim: str | None = None  # simulator scenario of the truck graph (default campus)
    duration_s: float = Field(gt=0.0, le=3600.0)
    faults: tuple[dict[str, Any], ...] = Field(min_length=1)
    expect: Expect
    # the reaction when the scenario is launched on the locked-down bus (forkpilot launch --fault):
    # forged traffic from a process that owns no topic never reaches a node
    expect_locked: Expect | None = None


class Thresholds(BaseModel):
    model_config = _STRICT
    stop_speed_mps: float = Field(gt=0.0, le=1.0)
    recover_fraction: float = Field(gt=0.0, le=1.0)
    # topic -> markers: a message on the topic is a slow-down or stop demand when one of its limits
    # (actuator and drive commands) contains a marker, its level (safety demand) is one, or its
    # reason (a valid command proposal) contains one
    demand_markers: dict[str, tuple[str, ...]] = Field(min_length=1)


class ScenarioFile(BaseModel):
    model_config = _STRICT
    thresholds: Thresholds
    scenarios: dict[str, ScenarioSpec]


@lru_cache(maxsize=1)
def scenario_file() -> ScenarioFile:
    text = resources.files("forkpilot.deploy").joinpath("faults.yaml").read_text()
    try:
        sf = ScenarioFile.model_validate(yaml.safe_load(text))
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ConfigError(f"faults.yaml: {'.'.join(str(p) for p in err['loc'])}: {err['msg']}") from None
    for name, sc in sf.scenarios.items():
        for f in sc.faults:
            try:
                fault_from_dict(f)
            except ConfigError as exc:
                raise ConfigError(f"faults.yaml: scenario {name}: {exc}") from None
    return sf


def scenario_names() -> list[str]:
    return list(scenario_file().scenarios)


def get_scenario(name: str) -> ScenarioSpec:
    sc = scenario_file().scenarios.get(name)
    if sc is None:
        raise InputError(f"unknown fault scenario {name!r}; known: {', '.join(scenario_names())}")
    return sc


#: shipped graphs a scenario may name: graph name -> package resource
GRAPHS = {"drive-loop": ("forkpilot.deploy.graphs", "drive_loop.yaml"), "truck": ("forkpilot.graphs", "truck.yaml")}


def graph_path(name: str) -> Path:
    if name not in GRAPHS:
        raise InputError(f"unknown graph {name!r}; known: {', '.join(GRAPHS)}")
    pkg, fname = GRAPHS[name]
    try:
        p = Path(str(resources.files(pkg).joinpath(fname)))
    except ModuleNotFoundError:
        p = Path("/nonexistent") / fname
    if not p.is_file():
        raise InputError(f"graph {name!r} ({pkg}/{fname}) is not shipped in this build")
    return p


@dataclass
class Check:
    name: str
    passed: bool
    value: float | None
    limit: float | None
    detail: str = ""


@dataclass
class Outcome:
    """What the truck did, whatever the scenario expected: the row of ``forkpilot fault run``'s table.
    Times in seconds from the fault's start (``recovered_after_s``: from its end)."""

    faulted: str  # "kill <node>" or the faulted topics
    period_s: float | None  # the faulted node's (or sensor stream's) period, read from the graph
    reaction: str | None = None  # the first slow-down or stop demand: "topic: what it shows"
    reaction_s: float | None = None
    reaction_periods: float | None = None
    stop_after_s: float | None = None
    recovered_after_s: float | None = None


@dataclass
class ScenarioResult:
    name: str
    passed: bool
    checks: list[Check]
    fault_window_s: tuple[float, float]
    events: list[Event] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    outcome: Outcome | None = None

    def to_dict(self) -> dict:
        return {
            "scenario": self.name,
            "passed": self.passed,
            "fault_window_s": list(self.fault_window_s),
            "outcome": None if self.outcome is None else self.outcome.__dict__,
            "checks": [c.__dict__ for c in self.checks],
            "events": [e.__dict__ for e in self.events],
            "counters": self.counters,
        }


def _fault_window(sc: ScenarioSpec) -> tuple[float, float]:
    faults = [fault_from_dict(f) for f in sc.faults]
    t0 = min(f.start_s for f in faults)
    ends = [f.end_s for f in faults]
    t1 = sc.duration_s if any(e is None for e in ends) else max(ends)
    return t0, min(t1, sc.duration_s)


def _first_hold(ts: np.ndarray, ok: np.ndarray, t_from: float, t_until: float) -> float | None:
    """First time >= t_from from which ``ok`` holds at every sample up to ``t_until``."""
    sel = (ts >= t_from) & (ts <= t_until)
    idx = np.flatnonzero(sel)
    if idx.size == 0:
        return None
    bad = idx[~ok[idx]]
    if bad.size == 0:
        return float(ts[idx[0]])
    after = idx[idx > bad[-1]]
    return float(ts[after[0]]) if after.size else None


def _reaction_text(msg: s.Message) -> str:
    parts = []
    for name in ("limits", "level", "reason", "state", "detail"):
        v = getattr(msg, name, None)
        if v:
            parts.append(" ".join(v) if isinstance(v, tuple) else str(v))
    return " ".join(parts)


def demand_text(topic: str, msg: s.Message, markers: dict[str, tuple[str, ...]]) -> str | None:
    """What a slow-down or stop demand shows (None when ``msg`` is none): the limits of an actuator
    or drive command that contain one of the topic's markers, a safety demand's level (and reason)
    when the level is one of them, or a command proposal's reason when it contains one (path
    tracking slowing on a late path: the central unit obeys it as the winning proposal)."""
    marks = markers.get(topic)
    if not marks:
        return None
    limits = getattr(msg, "limits", None)
    if limits is not None:
        hit = [l for l in limits if any(m in l for m in marks)]
        return ",".join(hit) if hit else None
    level = getattr(msg, "level", None)
    if level is not None:
        if level not in marks:
            return None
        reason = getattr(msg, "reason", "")
        return f"{level}: {reason}" if reason else str(level)
    reason = getattr(msg, "reason", None)
    if reason and getattr(msg, "valid", True) and any(m in reason for m in marks):
        return reason
    return None


#: limit names that stand for a topic without spelling it (central unit: ``odometry_stale``, ``safety_stale``)
_TOPIC_ALIASES = {"odometry_": "vehicle/odometry", "safety_": "safety/demand"}


def named_topics(text: str) -> set[str]:
    """The registry topics a demand's text names (spelt out, or by a limit alias)."""
    from forkpilot.bus.registry import TOPICS

    return {tp for tp in TOPICS if tp in text} | {tp for alias, tp in _TOPIC_ALIASES.items() if alias in text}


def attributable(text: str, demand_topic: str, node_outputs: set[str], graph) -> bool:
    """Whether a demand on ``demand_topic`` answers the loss of a node producing ``node_outputs``:
    its text names one of those topics, or it names no topic at all and its producer (in ``graph``)
    reads one of them (motor control's ``late`` for the central unit, path tracking's ``path late``
    for path generation). A demand naming only other topics answers something else (a loaded
    machine delivering odometry late)."""
    named = named_topics(text)
    if named:
        return bool(named & node_outputs)
    producers = [n for n in graph.nodes if demand_topic in n.outputs]
    return any(set(n.inputs) & node_outputs for n in producers)


_NUMBER = re.compile(r"-?\d+(\.\d+)?")


def demand_key(text: str | None) -> str | None:
    """A demand without its numbers (ages, distances), so that a log records when the kind of
    reaction changes, not every step of it."""
    return None if text is None else _NUMBER.sub("#", text)


def faulted_period(sc: ScenarioSpec, nodes) -> tuple[str, float | None]:
    """What the scenario takes away and its period [s], read from the built graph: a killed node's
    ``period_s``; for a dropped or lost topic, the period at which its producer delivers it, the
    longer of the producer's period and the registry's 1/rate (the simulator steps every 10 ms but
    delivers a camera frame every 100 ms)."""
    from forkpilot.bus.registry import TOPICS

    faults = [fault_from_dict(f) for f in sc.faults]
    by_name = {n.name: n for n in nodes}
    for f in faults:
        if isinstance(f, Kill):
            node = by_name.get(f.node)
            return f"kill {f.node}", None if node is None else float(node.period_s)
    for f in faults:
        if f.kind in ("drop", "loss", "delay") and f.topics:
            periods = []
            for topic in f.topics:
                prod = [n for n in nodes if topic in n.outputs]
                rate = TOPICS[topic].rate_hz
                periods.append(max([float(n.period_s) for n in prod] + [1.0 / rate]))
            return f"{f.kind} {','.join(f.topics)}", max(periods)
    return "; ".join(f.describe() for f in faults), None


def _periods_of_faulted(sc: ScenarioSpec, dt_s: float | None) -> list[tuple[str, float]]:
    """The reaction delay in periods (registry rate) of each dropped or lost topic: the issue asks
    for a reaction within three periods of a vanished node."""
    from forkpilot.bus.registry import TOPICS

    if dt_s is None:
        return []
    out = []
    for f in sc.faults:
        if f.get("kind") in ("drop", "loss", "delay"):
            for topic in f.get("topics", ()):
                if topic in TOPICS:
                    out.append((topic, dt_s * TOPICS[topic].rate_hz))
    return out


def evaluate(name: str, sc: ScenarioSpec, log: list[tuple[int, str, s.Message]], events: list[Event], spec: VehicleSpec | None = None, faulted: tuple[str, float | None] | None = None) -> ScenarioResult:
    """Judge a recorded run (``(t_ns, topic, msg)`` in publish order) against the scenario.
    ``faulted`` is (what, period [s]) of :func:`faulted_period`, needed by ``react_within_periods``."""
    spec = spec or default_spec()
    th = scenario_file().thresholds
    t0, t1 = _fault_window(sc)
    truth = [(t, m) for t, tp, m in log if tp == "sim/truth"]
    if not truth:
        raise InputError(f"scenario {name}: the log holds no sim/truth messages, nothing to judge")
    ts = np.array([t / 1e9 for t, _ in truth])
    v = np.array([abs(m.speed_mps) for _, m in truth])
    checks: list[Check] = []
    e = sc.expect
    collided = any(m.collision for _, m in truth)
    checks.append(Check("no_collision", not collided, float(collided), 0.0))
    vmax = float(v.max())
    checks.append(Check("max_speed", vmax <= spec.drive.max_speed_mps + 1e-6, vmax, spec.drive.max_speed_mps))
    logged = any(ev.kind == "fault_start" for ev in events)
    checks.append(Check("fault_logged", logged, float(logged), 1.0))
    if e.stop_within_s is not None:
        t_stop = _first_hold(ts, v <= th.stop_speed_mps, t0, t1)
        dt = None if t_stop is None else t_stop - t0
        checks.append(Check("stop_within_s", dt is not None and dt <= e.stop_within_s, dt, e.stop_within_s, f"speed <= {th.stop_speed_mps} m/s held until {t1:g} s"))
    if e.slow_within_s is not None:
        lim = e.slow_speed_mps or spec.drive.typical_speed_mps / 2
        t_slow = _first_hold(ts, v <= lim, t0, t1)
        dt = None if t_slow is None else t_slow - t0
        checks.append(Check("slow_within_s", dt is not None and dt <= e.slow_within_s, dt, e.slow_within_s, f"speed <= {lim} m/s"))
    if e.keep_moving_mps is not None:
        sel = (ts >= t0) & (ts <= t1)
        vmin = float(v[sel].min()) if sel.any() else math.nan
        checks.append(Check("keep_moving_mps", bool(sel.any()) and vmin >= e.keep_moving_mps, vmin, e.keep_moving_mps))
    if e.recover_within_s is not None:
        pre = v[(ts >= t0 - 1.0) & (ts < t0)]
        target = th.recover_fraction * float(np.median(pre)) if pre.size else math.nan
        after = np.flatnonzero((ts >= t1) & (v >= target))
        dt = float(ts[after[0]] - t1) if after.size else None
        checks.append(Check("recover_within_s", dt is not None and dt <= e.recover_within_s, dt, e.recover_within_s, f"speed >= {target:.3g} m/s"))
    what, period_s = faulted if faulted is not None else (", ".join(fault_from_dict(f).describe() for f in sc.faults), None)
    outcome = Outcome(what, period_s)
    first_demand = next(((t, tp, txt) for t, tp, m in log if t >= t0 * 1e9 for txt in [demand_text(tp, m, th.demand_markers)] if txt is not None), None)
    if first_demand is not None:
        outcome.reaction = f"{first_demand[1]}: {first_demand[2]}"
        outcome.reaction_s = first_demand[0] / 1e9 - t0
        if period_s:
            outcome.reaction_periods = outcome.reaction_s / period_s
    t_stop = _first_hold(ts, v <= th.stop_speed_mps, t0, t1)
    outcome.stop_after_s = None if t_stop is None else t_stop - t0
    pre = v[(ts >= t0 - 1.0) & (ts < t0)]
    if pre.size and t1 < ts[-1]:
        target = th.recover_fraction * float(np.median(pre))
        slowed = bool(np.any(v[(ts >= t0) & (ts < t1)] < target))
        after = np.flatnonzero((ts >= t1) & (v >= target))
        # None: the truck never slowed (nothing to recover from) or never got back to speed
        outcome.recovered_after_s = float(ts[after[0]] - t1) if slowed and after.size else None
    if e.react_within_periods is not None:
        n = outcome.reaction_periods
        ok = n is not None and n <= e.react_within_periods
        detail = f"first demand: {outcome.reaction or 'none'}" + ("" if period_s else "; the faulted period is unknown")
        checks.append(Check("react_within_periods", ok, n, e.react_within_periods, detail))
        logged = first_demand is not None and any(ev.kind == "reaction" and ev.t_ns >= first_demand[0] for ev in events)
        checks.append(Check("reaction_logged", logged, float(logged), 1.0, "a reaction event at or after the first demand"))
    if e.reaction is not None:
        first = next((t for t, tp, m in log if tp == e.reaction.topic and t >= t0 * 1e9 and e.reaction.contains in _reaction_text(m)), None)
        dt = None if first is None else first / 1e9 - t0
        detail = f"{e.reaction.topic} shows {e.reaction.contains!r}"
        periods = _periods_of_faulted(sc, dt)
        if periods:
            detail += "; " + ", ".join(f"{n:.1f} periods of {topic}" for topic, n in periods)
        checks.append(Check("reaction", first is not None, dt, None, detail))
    return ScenarioResult(name, all(c.passed for c in checks), checks, (t0, t1), list(events), outcome=outcome)


def _scenario_graph(sc: ScenarioSpec, seed: int):
    """The scenario's graph; the truck graph is filled in exactly as ``forkpilot run`` fills it."""
    from forkpilot.bus.graph import graph_from_text, load_graph

    path = graph_path(sc.graph)
    if sc.graph != "truck":
        return load_graph(path)
    try:
        from forkpilot.guidance import run as run_mod
        from forkpilot.guidance.config import resolve_spec
        from forkpilot.sim.scenario import load_scenario
    except ImportError as exc:
        raise InputError(f"truck scenarios need forkpilot run's graph builder, which this build lacks ({exc})") from None
    opts = run_mod.RunOptions(scenario=sc.sim or "campus", seed=seed, duration_s=sc.duration_s)
    text = run_mod.build_graph_text(opts, run_mod.mission_for(load_scenario(opts.scenario), resolve_spec(None)))
    return graph_from_text(text, f"truck graph for fault scenario ({opts.scenario}, seed {seed})")


#: who shows a demand on each topic
DEMAND_SOURCE = {"vehicle/actuator_command": "central_unit", "vehicle/drive_command": "motor_control", "safety/demand": "safety", "guidance/proposal": "path_tracking"}


class ReactionTracker:
    """Turns a stream of messages into reaction events: one each time the kind of slow-down or
    stop demand on a topic changes. Shared by the simulated scenarios (on their log) and the live
    launcher (as messages arrive), so both call the same change a reaction."""

    def __init__(self, markers: dict[str, tuple[str, ...]]):
        self.markers = markers
        self._prev: dict[str, str | None] = {}

    def feed(self, topic: str, msg: s.Message) -> tuple[str, str, str] | None:
        """``(kind, source node, detail)`` when ``msg`` changes its topic's demand, else ``None``;
        kind is ``reaction`` (detail ``topic: demand``) or ``reaction_end`` (detail ``topic``)."""
        if topic not in self.markers:
            return None
        text = demand_text(topic, msg, self.markers)
        key = demand_key(text)
        was = self._prev.get(topic)
        if key == was:
            return None
        self._prev[topic] = key
        source = DEMAND_SOURCE.get(topic, topic)
        if text is not None:
            return ("reaction", source, f"{topic}: {text}")
        if was is not None:
            return ("reaction_end", source, topic)
        return None


def reaction_events(log: list[tuple[int, str, s.Message]], markers: dict[str, tuple[str, ...]]) -> list[Event]:
    """The reactions as a log records them: one ``reaction`` event each time the kind of slow-down
    or stop demand on a topic changes (``reaction_end`` when it is gone)."""
    tracker = ReactionTracker(markers)
    out = []
    for t, tp, m in log:
        ev = tracker.feed(tp, m)
        if ev is not None:
            kind, source, detail = ev
            out.append(Event(t, source, kind, detail))
    return out


def run_scenario(name: str, seed: int = 0, nodes=None, spec: VehicleSpec | None = None) -> ScenarioResult:
    """Run a shipped scenario on the local bus (``nodes`` overrides the graph's, for tests)."""
    from forkpilot.bus.graph import build_nodes, load_graph
    from forkpilot.bus.local import LocalBus

    import copy

    from forkpilot.bus.graph import build_node

    sc = get_scenario(name)
    graph = None
    if nodes is None:
        graph = _scenario_graph(sc, seed)
        nodes = build_nodes(graph)
    rng = np.random.default_rng(seed)
    faults = [fault_from_dict(f) for f in sc.faults]
    forged = [f for f in faults if isinstance(f, Forge)]
    kills = {f.node: f for f in faults if isinstance(f, Kill)}
    stream = [f for f in faults if not isinstance(f, (Forge, Kill))]
    unknown = set(kills) - {n.name for n in nodes}
    if unknown:
        raise InputError(f"scenario {name}: kill names {', '.join(sorted(unknown))}, not a node of graph {sc.graph!r} ({', '.join(n.name for n in nodes)})")
    faulted = faulted_period(sc, nodes)
    log_events = EventLog("faults")
    wrapped = []
    injectors = []
    for node in nodes:
        mine = [f for f in stream if set(f.topics) & set(node.outputs)]
        if node.name in kills:
            # a restarted process starts from its graph parameters (a copy of the initial core
            # when the caller passed nodes of its own)
            pristine = copy.deepcopy(node) if graph is None else None
            rebuild = (lambda nm=node.name: build_node(graph.node(nm))) if graph is not None else (lambda p=pristine: copy.deepcopy(p))
            wrapped.append(KilledNode(node, kills[node.name], rebuild, log_events))
        elif mine:
            inj = FaultInjector(mine, rng, log_events)
            injectors.append(inj)
            wrapped.append(FaultyNode(node, inj))
        else:
            wrapped.append(node)
    forger = None
    if forged:
        forger = ForgerNode(forged, rng)
        forger.injector.log = log_events
        wrapped.append(forger)
    log: list[tuple[int, str, s.Message]] = []
    bus = LocalBus(wrapped, observers=[lambda topic, msg, t: log.append((t, topic, msg))])
    bus.run(int(round(sc.duration_s * 1e9)))
    events = list(log_events.events)
    counters: dict[str, int] = {}
    for n in nodes:
        nlog = getattr(n, "log", None)
        if isinstance(nlog, EventLog):
            events.extend(nlog.events)
        if hasattr(n, "refused"):
            counters[f"{n.name}.refused"] = int(n.refused) if not isinstance(n.refused, dict) else sum(n.refused.values())
    counters["payloads_refused"] = sum(w.refused_payloads for w in wrapped if isinstance(w, FaultyNode)) + (forger.refused_payloads if forger else 0)
    counters["messages_affected"] = sum(sum(i.affected.values()) for i in injectors) + (sum(forger.injector.affected.values()) if forger else 0)
    events.extend(reaction_events(log, scenario_file().thresholds.demand_markers))
    events.sort(key=lambda ev: ev.t_ns)
    result = evaluate(name, sc, log, events, spec, faulted)
    result.counters = counters
    return result
