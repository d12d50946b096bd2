"""Local bus: scheduling, delivery order, latest/queue semantics, determinism, contract errors."""

from __future__ import annotations

import hashlib
from unittest.mock import patch

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus import schema as s
from forkpilot.bus.graph import load_graph
from forkpilot.bus.local import BusError, LocalBus, _Schedule, run_graph
from forkpilot.bus.node import NodeCore
from forkpilot.errors import ConfigError


class Ticker(NodeCore):
    """Publishes a NodeStatus whose heartbeat counts its own steps."""

    outputs = ("system/status",)

    def __init__(self, name="ticker", period_s=0.01, offset_ns=0):
        self.name = name
        self.period_s = period_s
        self.offset_ns = offset_ns
        self.k = 0

    def update(self, t_ns, inputs):
        self.k += 1
        return {"system/status": s.NodeStatus(t_ns=t_ns, node=self.name, state="ok", heartbeat=self.k)}


class Listener(NodeCore):
    """Records what it was given at each step."""

    def __init__(self, name, mode, period_s=0.01, topic="system/status"):
        self.name = name
        self.period_s = period_s
        self.inputs = {topic: mode}
        self.topic = topic
        self.seen: list[tuple[int, object]] = []

    def update(self, t_ns, inputs):
        v = inputs[self.topic]
        if isinstance(v, list):
            self.seen.append((t_ns, [m.heartbeat for m in v]))
        else:
            self.seen.append((t_ns, None if v is None else v.heartbeat))
        return {}


def test_steps_on_integer_schedule():
    fast, slow = Ticker("fast", 0.01), Ticker("slow", 0.1)
    bus = LocalBus([fast, slow])
    bus.run(1_000_000_000)
    # inclusive of t = 0 and t = 1 s: 101 and 11 steps, no float drift
    assert (fast.k, slow.k) == (101, 11)
    assert bus.now_ns == 1_000_000_000


def test_offset_shifts_schedule():
    t = Ticker("t", 0.1, offset_ns=30_000_000)
    seen = []
    bus = LocalBus([t], observers=[lambda topic, m, tt: seen.append(tt)])
    bus.run(350_000_000)
    assert seen == [30_000_000, 130_000_000, 230_000_000, 330_000_000]


def test_same_time_visibility_follows_node_order():
    before = Listener("before", "latest")
    tick = Ticker("tick")
    after = Listener("after", "latest")
    bus = LocalBus([before, tick, after])
    bus.run(20_000_000)
    # 'after' steps after the publisher at the same t: sees this step's message
    assert after.seen == [(0, 1), (10_000_000, 2), (20_000_000, 3)]
    # 'before' steps first: sees nothing at t=0, then always the previous step's message
    assert before.seen == [(0, None), (10_000_000, 1), (20_000_000, 2)]


def test_queue_gets_every_message_once_latest_only_newest():
    tick = Ticker("tick", 0.01)
    q = Listener("q", "queue", period_s=0.05)
    l = Listener("l", "latest", period_s=0.05)
    bus = LocalBus([tick, q, l])
    bus.run(100_000_000)
    assert q.seen == [(0, [1]), (50_000_000, [2, 3, 4, 5, 6]), (100_000_000, [7, 8, 9, 10, 11])]
    assert l.seen == [(0, 1), (50_000_000, 6), (100_000_000, 11)]
    assert bus.delivered == 2 * 11  # two subscribers, 11 messages


def test_external_publish_seen_at_next_step():
    l = Listener("l", "queue", period_s=0.01)
    bus = LocalBus([l])
    bus.step()  # t = 0
    bus.publish("system/status", s.NodeStatus(t_ns=0, node="drv", state="ok", heartbeat=42))
    assert bus.latest("system/status").heartbeat == 42
    bus.step()
    assert l.seen == [(0, []), (10_000_000, [42])]


def test_contract_errors():
    class Liar(NodeCore):
        outputs = ("system/status",)

        def update(self, t_ns, inputs):
            return {"vehicle/odometry": s.Clock(t_ns=t_ns)}

    with pytest.raises(BusError, match="not among its outputs"):
        LocalBus([Liar()]).step()

    class WrongType(NodeCore):
        outputs = ("system/status",)

        def update(self, t_ns, inputs):
            return {"system/status": s.Clock(t_ns=t_ns)}

    with pytest.raises(BusError, match="carries NodeStatus"):
        LocalBus([WrongType()]).step()
    with pytest.raises(ConfigError, match="unique"):
        LocalBus([Ticker("a"), Ticker("a")])
    with pytest.raises(ConfigError, match="unknown topic"):
        LocalBus([Listener("x", "latest", topic="no/such")])
    with pytest.raises(ConfigError, match="mode"):
        LocalBus([Listener("x", "sometimes")])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(1, 50), min_size=1, max_size=4), st.integers(0, 300))
def test_step_counts_match_closed_form(periods_ms, horizon_ms):
    nodes = [Ticker(f"n{i}", p / 1000.0) for i, p in enumerate(periods_ms)]
    bus = LocalBus(nodes)
    bus.run(horizon_ms * 1_000_000)
    assert [n.k for n in nodes] == [horizon_ms // p + 1 for p in periods_ms]


def _sha(path) -> str:
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def test_same_graph_twice_gives_byte_identical_logs(tmp_path):
    g = load_graph("demo")
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    bus_a = run_graph(g, 6_000_000_000, log=str(a))
    bus_b = run_graph(g, 6_000_000_000, log=str(b))
    assert a.read_bytes() == b.read_bytes()
    assert bus_a.latest("vehicle/odometry") == bus_b.latest("vehicle/odometry")
    # and a different script changes the bytes (the comparison can fail)
    g2 = load_graph("demo")
    g2.spec.nodes[0].params["segments"] = [[6.0, 1.0, 0.1]]
    c = tmp_path / "c.mcap"
    run_graph(g2, 6_000_000_000, log=str(c))
    assert _sha(c) != _sha(a)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.sampled_from(["pub", "latest", "queue"]), st.integers(1, 7), st.integers(0, 5)), min_size=2, max_size=6),
    st.integers(0, 40),
)
def test_delivery_matches_reference_model(spec, horizon):
    """Random mixes of publishers and listeners with random periods and phases (in ms): what each
    listener sees equals an independent model of the documented rule — a message published at
    (t_pub, rank_pub) is visible at a step (t, rank) iff (t_pub, rank_pub) < (t, rank)."""
    _check_delivery(spec, horizon)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.tuples(st.sampled_from(["pub", "latest", "queue"]), st.integers(1, 7), st.integers(0, 5)), min_size=2, max_size=6),
    st.integers(0, 40),
)
def test_delivery_matches_reference_model_on_the_heap_schedule(spec, horizon):
    """The same model with the tick table switched off (the heap schedule of graphs whose
    hyperperiod is too long to tabulate)."""
    with patch.object(_Schedule, "MAX_TICKS", 0):
        _check_delivery(spec, horizon)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.tuples(st.integers(1, 40), st.integers(0, 60)), min_size=1, max_size=5),
    st.integers(0, 400),
    st.integers(0, 7),
    st.sampled_from([1, 1000, 1_000_000]),
)
def test_schedule_table_and_heap_match_enumeration(nodes, horizon, start, unit_ns):
    """Both schedules give, time after time, exactly the nodes that an enumeration of
    start + offset + k·period puts there, in node order (periods and offsets in ``unit_ns``)."""
    periods = [p * unit_ns for p, _ in nodes]
    offsets = [o * unit_ns for _, o in nodes]
    until = start + horizon * unit_ns
    expected: dict[int, list[int]] = {}
    for i, (p, o) in enumerate(zip(periods, offsets)):
        for t in range(start + o, until + 1, p):
            expected.setdefault(t, []).append(i)
    want = [(t, tuple(expected[t])) for t in sorted(expected)]
    for max_ticks in (_Schedule.MAX_TICKS, 0):
        with patch.object(_Schedule, "MAX_TICKS", max_ticks):
            sched = _Schedule(start, offsets, periods)
        got = []
        while sched.next_ns is not None and sched.next_ns <= until:
            t = sched.next_ns
            got.append((t, sched.take()))
        assert got == want, f"MAX_TICKS={max_ticks}"


def test_long_hyperperiod_uses_the_heap_and_keeps_the_schedule():
    """Coprime periods whose hyperperiod has millions of ticks are not tabulated; the steps still
    follow the closed form."""
    a, b = Ticker("a", 0.000997), Ticker("b", 0.001009)
    bus = LocalBus([a, b])
    assert bus._schedule.heap is not None
    bus.run(1_000_000_000)
    assert (a.k, b.k) == (1_000_000_000 // 997_000 + 1, 1_000_000_000 // 1_009_000 + 1)


def _check_delivery(spec, horizon):
    ms = 1_000_000
    nodes, pubs = [], []
    for i, (kind, period, offset) in enumerate(spec):
        if kind == "pub":
            n = Ticker(f"p{i}", period / 1000.0, offset_ns=offset * ms)
            pubs.append((i, period, offset))
        else:
            n = Listener(f"l{i}", kind, period_s=period / 1000.0)
            n.offset_ns = offset * ms
        nodes.append(n)
    if not pubs:
        return
    LocalBus(nodes).run(horizon * ms)
    # model: every publication as (t, rank, publisher-local heartbeat), in the bus's total order
    events = sorted((t, i, k + 1) for i, period, offset in pubs for k, t in enumerate(range(offset, horizon + 1, period)))
    for rank, (kind, period, offset) in enumerate(spec):
        if kind == "pub":
            continue
        expected, last = [], -1
        for t in range(offset, horizon + 1, period):
            visible = [j for j, e in enumerate(events) if (e[0], e[1]) < (t, rank)]
            if kind == "latest":
                expected.append((t * ms, events[visible[-1]][2] if visible else None))
            else:
                new = [events[j][2] for j in visible if j > last]
                last = visible[-1] if visible else last
                expected.append((t * ms, new))
        assert nodes[rank].seen == expected


def test_logs_identical_across_processes_with_different_hash_seeds(tmp_path):
    """Set/dict iteration order of strings changes with PYTHONHASHSEED; the log must not."""
    import os
    import subprocess
    import sys

    paths = []
    for seed in ("1", "2"):
        p = tmp_path / f"demo{seed}.mcap"
        env = {**os.environ, "PYTHONHASHSEED": seed}
        res = subprocess.run([sys.executable, "-m", "forkpilot", "bus", "demo", "--duration", "3", "--log", str(p)], capture_output=True, text=True, env=env)
        assert res.returncode == 0, res.stderr
        paths.append(p)
    assert paths[0].read_bytes() == paths[1].read_bytes()
