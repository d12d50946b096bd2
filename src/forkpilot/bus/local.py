"""The in-process bus: every node in one process, on a simulated clock, deterministically.

Scheduling. Node ``i`` steps at ``start_ns + offset_ns_i + k * period_ns_i`` (k = 0, 1, ...), integer
nanoseconds, so 10 ms and 100 ms schedules meet exactly and never drift. ``offset_ns`` is an optional
attribute of a node (default 0).

Delivery order (defined, and what replay reproduces):

1. Events are taken in time order. Nodes due at the same time step in **node order** (the order of
   the list given to :class:`LocalBus`, i.e. the graph file's order).
2. A message is delivered the moment it is published. A node stepping later at the same time, or at
   any later time, sees it; a node that already stepped at that time sees it at its next step. A node
   sees its own messages at its next step.
3. ``"latest"`` inputs get the newest message of the topic (``None`` until one arrives); ``"queue"``
   inputs get every message published since that node's previous step, oldest first (an empty list
   when there is none).
4. A driver's :meth:`LocalBus.publish` between steps is stamped with the time of the last step
   (``now_ns``) and is seen by every node at its next step.

The bus draws no random numbers and reads no clock: the same nodes with the same seeds give the same
messages in the same order, hence a byte-identical log.
"""

from __future__ import annotations

import heapq
import math
from typing import Callable, Iterable, Sequence

from forkpilot.bus.node import NodeCore
from forkpilot.bus.registry import TOPICS
from forkpilot.bus.schema import Message
from forkpilot.errors import ConfigError

#: ``observer(topic, message, t_ns)`` is called for every published message, in publish order
Observer = Callable[[str, Message, int], None]


class BusError(RuntimeError):
    """A node broke its contract (published an undeclared topic or a wrong type, or raised)."""


def node_name(node: NodeCore) -> str:
    return str(getattr(node, "name", type(node).__name__))


class _Schedule:
    """Which nodes step when: node ``i`` at ``start + offset_i + k·period_i``, due nodes of one time
    in node order. :meth:`take` returns the nodes due at :attr:`next_ns` and moves on.

    When the periods and offsets share a tick g whose hyperperiod (lcm of the periods) holds at
    most ``MAX_TICKS`` ticks, which is the case of every graph of the project (10 ms .. 100 ms:
    10 ticks), the due sets of one hyperperiod are tabulated once and the schedule only walks the
    table; otherwise a heap of (time, node) gives the same sequence."""

    MAX_TICKS = 4096

    def __init__(self, start_ns: int, offsets_ns: Sequence[int], periods_ns: Sequence[int]) -> None:
        self.start = int(start_ns)
        self.heap: list[tuple[int, int]] | None = None
        n = len(periods_ns)
        if n == 0:
            self.next_ns: int | None = None
            self.heap = []
            return
        g = math.gcd(*periods_ns, *offsets_ns)
        hyper = math.lcm(*periods_ns) // g
        k0 = max(offsets_ns) // g  # from this tick on every node is in its periodic regime
        if hyper + k0 <= self.MAX_TICKS:
            self.g, self.k0, self.hyper = g, k0, hyper
            self.table = [
                tuple(i for i in range(n) if k * g >= offsets_ns[i] and (k * g - offsets_ns[i]) % periods_ns[i] == 0) for k in range(k0 + hyper)
            ]
            # ticks to the next non-empty entry after each one (the table wraps over the hyperperiod)
            self.skip = []
            for k in range(k0 + hyper):
                d = 1
                while not self.table[self._index(k + d)]:
                    d += 1
                self.skip.append(d)
            self.k = 0 if self.table[0] else self.skip[0]
            self.next_ns = self.start + self.k * g
        else:
            self.periods = list(periods_ns)
            self.heap = [(self.start + off, i) for i, off in enumerate(offsets_ns)]
            heapq.heapify(self.heap)
            self.next_ns = self.heap[0][0]

    def _index(self, k: int) -> int:
        return k if k < self.k0 + self.hyper else self.k0 + (k - self.k0) % self.hyper

    def take(self) -> tuple[int, ...]:
        heap = self.heap
        if heap is None:
            j = self._index(self.k)
            self.k += self.skip[j]
            self.next_ns = self.start + self.k * self.g
            return self.table[j]
        t = heap[0][0]
        due = []
        while heap and heap[0][0] == t:
            i = heap[0][1]
            due.append(i)
            heapq.heapreplace(heap, (t + self.periods[i], i))
        self.next_ns = heap[0][0]
        return tuple(due)


class LocalBus:
    """Run ``nodes`` on a simulated clock starting at ``start_ns``.

    ``recorder`` (optional) has ``write(topic, message, log_time_ns)``; it receives every published
    message (it decides which topics to keep). ``observe`` registers more observers.
    """

    def __init__(self, nodes: Sequence[NodeCore], *, recorder=None, start_ns: int = 0, observers: Iterable[Observer] = ()) -> None:
        self.nodes: list[NodeCore] = list(nodes)
        names = [node_name(n) for n in self.nodes]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ConfigError(f"node names must be unique; repeated: {', '.join(sorted(dup))}")
        self.names = names
        self.start_ns = int(start_ns)
        self.now_ns = int(start_ns)
        self._observers: list[Observer] = list(observers)
        self._recorder = recorder
        self._sinks: tuple = ()
        self._refresh_sinks()
        self._latest: dict[str, Message] = {}
        # Everything a step needs is resolved here once, so that the hot loop does no per-message
        # lookups by name. Per topic, a route: [expected type, the queue inboxes of its
        # subscribers, the number of subscribers]. Per node: its period, its input plan (latest
        # topics, (topic, inbox) pairs of its queues) and its output routes by topic (which is
        # also the check that a node publishes only what it declared).
        self._routes: dict = {topic: (t.type, [], [0]) for topic, t in TOPICS.items()}
        self._period_ns: list[int] = []
        self._latest_inputs: list[tuple[str, ...]] = []
        self._queue_inputs: list[tuple[tuple[str, list[Message]], ...]] = []
        offsets: list[int] = []
        for i, node in enumerate(self.nodes):
            period_ns = int(node.period_ns)
            if period_ns <= 0:
                raise ConfigError(f"node {names[i]!r}: period_s must be > 0, got {node.period_s}")
            offset_ns = int(getattr(node, "offset_ns", 0))
            if offset_ns < 0:
                raise ConfigError(f"node {names[i]!r}: offset_ns must be >= 0, got {offset_ns}")
            for topic in list(node.inputs) + list(node.outputs):
                if topic not in TOPICS:
                    raise ConfigError(f"node {names[i]!r}: unknown topic {topic!r}")
            for topic, mode in node.inputs.items():
                if mode not in ("latest", "queue"):
                    raise ConfigError(f"node {names[i]!r}: input {topic!r} mode must be 'latest' or 'queue', got {mode!r}")
            latest_in, queue_in = [], []
            for topic, mode in node.inputs.items():
                route = self._routes[topic]
                route[2][0] += 1
                if mode == "queue":
                    box: list[Message] = []
                    route[1].append(box)
                    queue_in.append((topic, box))
                else:
                    latest_in.append(topic)
            self._period_ns.append(period_ns)
            self._latest_inputs.append(tuple(latest_in))
            self._queue_inputs.append(tuple(queue_in))
            offsets.append(offset_ns)
        # the subscriber counts are final now: freeze every route as (type, inboxes, count)
        self._routes = {topic: (r[0], tuple(r[1]), r[2][0]) for topic, r in self._routes.items()}
        self._out_routes = [{topic: self._routes[topic] for topic in node.outputs} for node in self.nodes]
        self._schedule = _Schedule(self.start_ns, offsets, self._period_ns)
        self.published = 0  # messages published
        self.delivered = 0  # (message, subscribing node) pairs, latest and queue alike
        self.steps = 0  # node updates run

    # ------------------------------------------------------------------ driver API

    @property
    def recorder(self):
        return self._recorder

    @recorder.setter
    def recorder(self, value) -> None:
        self._recorder = value
        self._refresh_sinks()

    def _refresh_sinks(self) -> None:
        # the recorder first, then the observers in registration order
        rec = () if self._recorder is None else (self._recorder.write,)
        self._sinks = rec + tuple(self._observers)

    def observe(self, observer: Observer) -> None:
        self._observers.append(observer)
        self._refresh_sinks()

    def latest(self, topic: str) -> Message | None:
        """The newest message of ``topic`` (``None`` before the first)."""
        if topic not in TOPICS:
            raise KeyError(f"unknown topic {topic!r}")
        return self._latest.get(topic)

    def publish(self, topic: str, msg: Message) -> None:
        """Publish from outside the nodes (a driver, a test), stamped with ``now_ns``."""
        route = self._routes.get(topic)
        if route is None:
            raise BusError(f"unknown topic {topic!r}")
        self._deliver(topic, route, msg, self.now_ns)

    @property
    def next_ns(self) -> int | None:
        """Time of the next node step (``None`` when there are no nodes)."""
        return self._schedule.next_ns

    def step(self) -> int:
        """Run every node due at the next event time, in node order; returns that time [ns]."""
        t = self._schedule.next_ns
        if t is None:
            raise BusError("the bus has no nodes to step")
        self._advance(t)
        return t

    def run(self, until_ns: int) -> int:
        """Step until the next event would be after ``until_ns`` (inclusive); returns the steps run."""
        n = self._advance(until_ns)
        if self.now_ns < until_ns:
            self.now_ns = int(until_ns)
        return n

    # ------------------------------------------------------------------ internals

    def _advance(self, until_ns: int) -> int:
        """Run every node step due at or before ``until_ns``, in (time, node order); returns the
        number of event times. The one hot loop of the bus: node inputs, the update and the
        delivery of its outputs are inlined here (a Python call per message or per step costs as
        much as the work itself)."""
        sched = self._schedule
        nodes, names = self.nodes, self.names
        latest_inputs, queue_inputs, out_routes = self._latest_inputs, self._queue_inputs, self._out_routes
        latest = self._latest
        sinks = self._sinks
        # bound once per call (a node's update replaced between calls is still honoured)
        updates = [node.update for node in nodes]
        times = steps = published = delivered = 0
        try:
            while True:
                t = sched.next_ns
                if t is None or t > until_ns:
                    break
                self.now_ns = t
                times += 1
                for i in sched.take():
                    # a plain loop: a comprehension is a function call of its own before Python 3.12
                    inputs: dict[str, object] = {}
                    for topic in latest_inputs[i]:
                        inputs[topic] = latest.get(topic)
                    for topic, box in queue_inputs[i]:
                        inputs[topic] = box[:]
                        box.clear()
                    try:
                        out = updates[i](t, inputs)
                    except Exception as exc:
                        raise BusError(f"node {names[i]!r} raised at t={t} ns: {type(exc).__name__}: {exc}") from exc
                    steps += 1
                    if not out:
                        continue
                    routes = out_routes[i]
                    for topic, value in out.items():
                        route = routes.get(topic)
                        if route is None:
                            raise BusError(f"node {names[i]!r} published {topic!r}, which is not among its outputs {sorted(routes)}")
                        if value is None:
                            continue
                        expected, boxes, n_subs = route
                        if type(value) is expected:  # one message (the common case)
                            latest[topic] = value
                            published += 1
                            delivered += n_subs
                            for box in boxes:
                                box.append(value)
                            for sink in sinks:
                                sink(topic, value, t)
                            continue
                        msgs = value if isinstance(value, (list, tuple)) else (value,)
                        for m in msgs:
                            if type(m) is not expected:
                                raise BusError(f"topic {topic!r} carries {expected.__name__}, got {type(m).__name__}")
                            if boxes:
                                for box in boxes:
                                    box.append(m)
                            if sinks:
                                latest[topic] = m
                                for sink in sinks:
                                    sink(topic, m, t)
                        if msgs:
                            latest[topic] = msgs[-1]
                            published += len(msgs)
                            delivered += len(msgs) * n_subs
        finally:
            self.steps += steps
            self.published += published
            self.delivered += delivered
        return times

    def _deliver(self, topic: str, route: tuple, msg: Message, t: int) -> None:
        expected, boxes, n_subs = route
        if type(msg) is not expected:
            raise BusError(f"topic {topic!r} carries {expected.__name__}, got {type(msg).__name__}")
        self._latest[topic] = msg
        self.published += 1
        for box in boxes:
            box.append(msg)
        self.delivered += n_subs
        for sink in self._sinks:
            sink(topic, msg, t)


def run_graph(graph, until_ns: int, *, log: str | None = None, start_ns: int = 0, observers: Iterable[Observer] = (), viz: bool = True) -> LocalBus:
    """Build ``graph``'s nodes, run them on a :class:`LocalBus` until ``until_ns`` and, with ``log``,
    record an MCAP file that embeds the graph (so ``forkpilot replay`` needs only the log).
    Returns the bus (its ``latest`` values and counters) after the run."""
    from forkpilot.bus.graph import build_nodes
    from forkpilot.bus.recorder import Recorder

    nodes = build_nodes(graph)
    if log is None:
        bus = LocalBus(nodes, start_ns=start_ns, observers=observers)
        bus.run(until_ns)
        return bus
    with Recorder(log, graph_text=graph.text, node_order=[node_name(n) for n in nodes], start_ns=start_ns, viz=viz) as rec:
        bus = LocalBus(nodes, recorder=rec, start_ns=start_ns, observers=observers)
        try:
            bus.run(until_ns)
        finally:
            rec.end_ns = bus.now_ns
    return bus
