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
        self.recorder = recorder
        self._observers: list[Observer] = list(observers)
        self._latest: dict[str, Message] = {}
        # per node: its outputs set and, per input topic, the mode; per topic: the queue inboxes
        self._outputs: list[frozenset[str]] = []
        self._inputs: list[tuple[tuple[str, str], ...]] = []
        self._queues: list[dict[str, list[Message]]] = []
        self._inboxes: dict[str, list[list[Message]]] = {}
        self._n_subscribers: dict[str, int] = {}
        self._types = {name: t.type for name, t in TOPICS.items()}
        heap: list[tuple[int, int]] = []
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
            self._outputs.append(frozenset(node.outputs))
            self._inputs.append(tuple(node.inputs.items()))
            q: dict[str, list[Message]] = {}
            for topic, mode in node.inputs.items():
                self._n_subscribers[topic] = self._n_subscribers.get(topic, 0) + 1
                if mode == "queue":
                    q[topic] = []
                    self._inboxes.setdefault(topic, []).append(q[topic])
            self._queues.append(q)
            heapq.heappush(heap, (self.start_ns + offset_ns, i))
        self._heap = heap
        self.published = 0  # messages published
        self.delivered = 0  # (message, subscribing node) pairs, latest and queue alike
        self.steps = 0  # node updates run

    # ------------------------------------------------------------------ driver API

    def observe(self, observer: Observer) -> None:
        self._observers.append(observer)

    def latest(self, topic: str) -> Message | None:
        """The newest message of ``topic`` (``None`` before the first)."""
        if topic not in TOPICS:
            raise KeyError(f"unknown topic {topic!r}")
        return self._latest.get(topic)

    def publish(self, topic: str, msg: Message) -> None:
        """Publish from outside the nodes (a driver, a test), stamped with ``now_ns``."""
        self._deliver(topic, msg, self.now_ns)

    @property
    def next_ns(self) -> int | None:
        """Time of the next node step (``None`` when there are no nodes)."""
        return self._heap[0][0] if self._heap else None

    def step(self) -> int:
        """Run every node due at the next event time, in node order; returns that time [ns]."""
        if not self._heap:
            raise BusError("the bus has no nodes to step")
        t = self._heap[0][0]
        self.now_ns = t
        heap = self._heap
        while heap and heap[0][0] == t:
            _, i = heapq.heappop(heap)
            self._run_node(i, t)
            heapq.heappush(heap, (t + self.nodes[i].period_ns, i))
        return t

    def run(self, until_ns: int) -> int:
        """Step until the next event would be after ``until_ns`` (inclusive); returns the steps run."""
        n = 0
        while self._heap and self._heap[0][0] <= until_ns:
            self.step()
            n += 1
        if self.now_ns < until_ns:
            self.now_ns = int(until_ns)
        return n

    # ------------------------------------------------------------------ internals

    def _run_node(self, i: int, t: int) -> None:
        node = self.nodes[i]
        inputs: dict[str, object] = {}
        queues = self._queues[i]
        latest = self._latest
        for topic, mode in self._inputs[i]:
            if mode == "latest":
                inputs[topic] = latest.get(topic)
            else:
                q = queues[topic]
                inputs[topic] = q[:]
                q.clear()
        try:
            out = node.update(t, inputs)
        except Exception as exc:
            raise BusError(f"node {self.names[i]!r} raised at t={t} ns: {type(exc).__name__}: {exc}") from exc
        self.steps += 1
        if not out:
            return
        allowed = self._outputs[i]
        for topic, value in out.items():
            if topic not in allowed:
                raise BusError(f"node {self.names[i]!r} published {topic!r}, which is not among its outputs {sorted(allowed)}")
            if value is None:
                continue
            if isinstance(value, (list, tuple)):
                for m in value:
                    self._deliver(topic, m, t)
            else:
                self._deliver(topic, value, t)

    def _deliver(self, topic: str, msg: Message, t: int) -> None:
        expected = self._types.get(topic)
        if expected is None:
            raise BusError(f"unknown topic {topic!r}")
        if type(msg) is not expected:
            raise BusError(f"topic {topic!r} carries {expected.__name__}, got {type(msg).__name__}")
        self._latest[topic] = msg
        self.published += 1
        boxes = self._inboxes.get(topic)
        if boxes:
            for box in boxes:
                box.append(msg)
        self.delivered += self._n_subscribers.get(topic, 0)
        if self.recorder is not None:
            self.recorder.write(topic, msg, t)
        for obs in self._observers:
            obs(topic, msg, t)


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
