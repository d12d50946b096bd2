"""Fault injection on message streams: pure, seeded, the same code live and on logs.

A stream is a sequence of :class:`Item` (delivery time, topic, message). A :class:`Fault` turns each
item into zero, one or more items (dropped, delayed, altered, corrupted to bytes) and may inject items
of its own (forged commands). :class:`FaultInjector` runs a list of faults:

- **on logs**: :meth:`FaultInjector.apply` maps a recorded list of items to the faulty list, sorted by
  delivery time (stable);
- **live**: :meth:`FaultInjector.feed` takes each message as it is published and
  :meth:`FaultInjector.due` releases what a subscriber would have received by ``now_ns`` — the shim
  :class:`FaultyPublish` wraps any ``publish(topic, msg)`` callable (a Zenoh publisher, a local bus),
  and :class:`FaultyNode` wraps a node core so its outputs pass through the faults on the local bus.

Every random draw comes from one ``np.random.Generator`` seeded by the caller, in stream order, so
the same seed and the same stream give the same faults. Each fault also logs when it starts acting
and when it stops (:class:`~forkpilot.deploy.events.EventLog`), which is how a run's log records the fault.

Corruption is made on the wire encoding (:func:`forkpilot.bus.codec.encode`): a corrupted item
carries ``bytes``; a receiver decodes it with :func:`forkpilot.bus.codec.decode`, which refuses it
(counted) or, if the flipped bits happen to land in a value, yields a wrong but well-formed message,
exactly as on a real wire without checksums.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import msgspec
import numpy as np

from forkpilot.bus import codec
from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.bus.registry import topic as registry_topic
from forkpilot.deploy.events import EventLog
from forkpilot.errors import ConfigError


@dataclass(frozen=True)
class Item:
    """One delivery: at ``t_ns`` [ns] subscribers of ``topic`` receive ``payload`` (a message, or raw
    bytes when corrupted)."""

    t_ns: int
    topic: str
    payload: s.Message | bytes
    #: the message a corrupted payload was made from (a log writer needs its type and stamp)
    original: s.Message | None = None


def _ns(seconds: float | None) -> int | None:
    return None if seconds is None else int(round(seconds * 1e9))


@dataclass
class Fault:
    """Base: a time window [start_s, end_s) (``end_s`` None = to the end) and the topics it hits."""

    topics: tuple[str, ...]
    start_s: float = 0.0
    end_s: float | None = None
    kind: str = field(default="fault", init=False)

    def __post_init__(self) -> None:
        self.topics = tuple(self.topics)
        for t in self.topics:
            try:
                registry_topic(t)
            except KeyError as exc:
                raise ConfigError(f"fault {self.kind}: {exc.args[0]}") from None
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ConfigError(f"fault {self.kind}: end_s ({self.end_s}) must be after start_s ({self.start_s})")
        self._active = False

    def active(self, t_ns: int) -> bool:
        start, end = _ns(self.start_s), _ns(self.end_s)
        return t_ns >= start and (end is None or t_ns < end)

    def hits(self, item: Item) -> bool:
        return item.topic in self.topics and self.active(item.t_ns)

    def transform(self, item: Item, rng: np.random.Generator) -> list[Item]:
        return [item]

    def inject(self, until_ns: int, rng: np.random.Generator) -> list[Item]:
        """Items this fault adds by ``until_ns`` (forged traffic); none by default."""
        return []

    def describe(self) -> str:
        window = f"{self.start_s:g} s .. {'end' if self.end_s is None else f'{self.end_s:g} s'}"
        return f"{self.kind} on {', '.join(self.topics)} ({window})"


@dataclass
class Drop(Fault):
    """Every message of the topics is lost: a sensor unplugged, a node killed (its outputs stop)."""

    def __post_init__(self) -> None:
        self.kind = "drop"
        super().__post_init__()

    def transform(self, item, rng):
        return []


@dataclass
class Loss(Fault):
    """Each message is lost with probability ``share`` (independent draws)."""

    share: float = 0.5

    def __post_init__(self) -> None:
        self.kind = "loss"
        if not 0.0 <= self.share <= 1.0:
            raise ConfigError(f"fault loss: share must be in [0, 1], got {self.share}")
        super().__post_init__()

    def transform(self, item, rng):
        return [] if rng.random() < self.share else [item]


@dataclass
class Delay(Fault):
    """Delivery ``delay_s`` late plus a jitter uniform in [0, ``jitter_s``]. With ``keep_order`` (a
    TCP-like link) a message never overtakes the previous one of its topic."""

    delay_s: float = 0.1
    jitter_s: float = 0.0
    keep_order: bool = True

    def __post_init__(self) -> None:
        self.kind = "delay"
        if self.delay_s < 0 or self.jitter_s < 0:
            raise ConfigError(f"fault delay: delay_s and jitter_s must be >= 0, got {self.delay_s}, {self.jitter_s}")
        super().__post_init__()
        self._last: dict[str, int] = {}

    def transform(self, item, rng):
        extra = self.delay_s + (rng.random() * self.jitter_s if self.jitter_s > 0 else 0.0)
        t = item.t_ns + int(round(extra * 1e9))
        if self.keep_order:
            t = max(t, self._last.get(item.topic, t))
            self._last[item.topic] = t
        return [Item(t, item.topic, item.payload, item.original)]


def _spike_value(value, magnitude: float, rng: np.random.Generator):
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + int(sign * magnitude)
    if isinstance(value, float):
        return value + sign * magnitude
    if isinstance(value, s.Array):
        a = value.to_numpy().copy()
        if a.size == 0:
            return value
        k = int(rng.integers(a.size))
        flat = a.reshape(-1)
        if np.issubdtype(a.dtype, np.integer):
            info = np.iinfo(a.dtype)
            flat[k] = np.clip(int(flat[k]) + int(sign * magnitude), info.min, info.max)
        else:
            flat[k] = flat[k] + sign * magnitude
        return s.Array.from_numpy(a)
    raise ConfigError(f"fault spikes: cannot add a spike to a field of type {type(value).__name__}")


def _get_path(obj, path: str):
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _replace_path(obj, path: str, value):
    head, _, rest = path.partition(".")
    if not rest:
        return msgspec.structs.replace(obj, **{head: value})
    return msgspec.structs.replace(obj, **{head: _replace_path(getattr(obj, head), rest, value)})


@dataclass
class Spikes(Fault):
    """With probability ``probability`` a message gets ``field`` (dotted path, e.g. ``pose.x_m``)
    offset by ±``magnitude`` (random sign; on an array, one random element)."""

    field: str = ""
    magnitude: float = 1.0
    probability: float = 0.1

    def __post_init__(self) -> None:
        self.kind = "spikes"
        if not 0.0 <= self.probability <= 1.0:
            raise ConfigError(f"fault spikes: probability must be in [0, 1], got {self.probability}")
        super().__post_init__()
        for t in self.topics:
            cls = registry_topic(t).type
            head = self.field.split(".")[0]
            if head not in cls.__struct_fields__:
                raise ConfigError(f"fault spikes: {cls.__name__} (topic {t}) has no field {head!r}; fields: {', '.join(cls.__struct_fields__)}")

    def transform(self, item, rng):
        if isinstance(item.payload, bytes) or rng.random() >= self.probability:
            return [item]
        value = _get_path(item.payload, self.field)
        if value is None:
            return [item]
        spiked = _replace_path(item.payload, self.field, _spike_value(value, self.magnitude, rng))
        return [Item(item.t_ns, item.topic, spiked)]


@dataclass
class Corrupt(Fault):
    """With probability ``share`` the wire bytes of a message get ``n_bits`` random bits flipped."""

    share: float = 0.2
    n_bits: int = 8

    def __post_init__(self) -> None:
        self.kind = "corrupt"
        if not 0.0 <= self.share <= 1.0 or self.n_bits < 1:
            raise ConfigError(f"fault corrupt: share must be in [0, 1] and n_bits >= 1, got {self.share}, {self.n_bits}")
        super().__post_init__()

    def transform(self, item, rng):
        if rng.random() >= self.share:
            return [item]
        raw = bytearray(item.payload if isinstance(item.payload, bytes) else codec.encode(item.payload))
        for bit in rng.integers(0, len(raw) * 8, size=self.n_bits):
            raw[int(bit) // 8] ^= 1 << (int(bit) % 8)
        original = item.original if isinstance(item.payload, bytes) else item.payload
        return [Item(item.t_ns, item.topic, bytes(raw), original)]


@dataclass
class Forge(Fault):
    """Injects a message every ``period_s`` on each topic: ``fields`` of the topic's message type
    (``t_ns`` set to the injection time), as a rogue process on the bus would."""

    fields: dict = field(default_factory=dict)
    period_s: float = 0.02

    def __post_init__(self) -> None:
        self.kind = "forge"
        if self.period_s <= 0:
            raise ConfigError(f"fault forge: period_s must be > 0, got {self.period_s}")
        super().__post_init__()
        for t in self.topics:
            cls = registry_topic(t).type
            try:
                cls(t_ns=0, **self.fields)
            except (TypeError, msgspec.ValidationError) as exc:
                raise ConfigError(f"fault forge: cannot build {cls.__name__} from fields {self.fields}: {exc}") from None
        self._next_ns = _ns(self.start_s)

    def hits(self, item):
        return False

    def inject(self, until_ns, rng):
        out: list[Item] = []
        period = _ns(self.period_s)
        end = _ns(self.end_s)
        while self._next_ns <= until_ns and (end is None or self._next_ns < end):
            for t in self.topics:
                out.append(Item(self._next_ns, t, registry_topic(t).type(t_ns=self._next_ns, **self.fields)))
            self._next_ns += period
        return out


@dataclass
class Kill(Fault):
    """The process of ``node`` dies at ``start_s``: the node stops stepping (no outputs, no state
    change). ``restart`` says how it comes back at ``end_s``: ``fresh`` (rebuilt from its graph
    parameters, as the launcher restarts a crashed process), ``never`` (it stays down: ``end_s``
    is ignored), or ``None``: the node's restart policy in the deploy config (``on-failure`` ->
    ``fresh``). The topics it hits are the node's outputs, filled in from the graph by the scenario.

    Interpretation: "kill a node" on the local bus is the process vanishing, so the inner core must
    not go on integrating its inputs meanwhile (a dropped-outputs fault would let it); a restarted
    process has lost its state, so it is rebuilt, never resumed."""

    node: str = ""
    restart: str | None = None

    def __post_init__(self) -> None:
        self.kind = "kill"
        if not self.node:
            raise ConfigError("fault kill: name the node to kill (node: NAME)")
        if self.restart is None:
            from forkpilot.deploy.config import default_config

            self.restart = "fresh" if default_config().launch.policy(self.node) == "on-failure" else "never"
        if self.restart not in ("fresh", "never"):
            raise ConfigError(f"fault kill: restart must be fresh or never, got {self.restart!r}")
        if self.restart == "never":
            self.end_s = None
        super().__post_init__()

    def hits(self, item):
        return False  # a killed node publishes nothing: see KilledNode

    def describe(self) -> str:
        window = f"{self.start_s:g} s .. {'never back' if self.end_s is None else f'{self.end_s:g} s (restarted fresh)'}"
        return f"kill {self.node} ({window})"


FAULT_KINDS: dict[str, type[Fault]] = {"drop": Drop, "loss": Loss, "delay": Delay, "spikes": Spikes, "corrupt": Corrupt, "forge": Forge, "kill": Kill}


def fault_from_dict(d: dict) -> Fault:
    d = dict(d)
    kind = d.pop("kind", None)
    cls = FAULT_KINDS.get(kind)
    if cls is None:
        raise ConfigError(f"fault kind {kind!r} unknown; choose from {', '.join(FAULT_KINDS)}")
    if "topics" in d:
        d["topics"] = tuple(d["topics"])
    elif cls is Kill:
        d["topics"] = ()  # a killed node's outputs: the scenario reads them from the graph
    try:
        return cls(**d)
    except TypeError as exc:
        raise ConfigError(f"fault {kind}: {exc}") from None


class FaultInjector:
    """Runs ``faults`` in order on a stream (each fault sees the output of the previous one)."""

    def __init__(self, faults: Sequence[Fault], rng: np.random.Generator, log: EventLog | None = None):
        self.faults = list(faults)
        self.rng = rng
        self.log = log or EventLog("faults")
        self._pending: list[tuple[int, int, Item]] = []
        self._counter = itertools.count()
        self.affected = {id(f): 0 for f in self.faults}

    def _note(self, t_ns: int) -> None:
        for f in self.faults:
            now = f.active(t_ns)
            if now != f._active:
                f._active = now
                self.log.record(t_ns, "fault_start" if now else "fault_end", f.describe())

    def _through(self, item: Item) -> list[Item]:
        items = [item]
        for f in self.faults:
            nxt: list[Item] = []
            for it in items:
                if f.hits(it):
                    out = f.transform(it, self.rng)
                    if out != [it]:
                        self.affected[id(f)] += 1
                    nxt.extend(out)
                else:
                    nxt.append(it)
            items = nxt
        return items

    def feed(self, t_ns: int, topic: str, payload) -> None:
        """A message published at ``t_ns`` (live use); collect deliveries with :meth:`due`."""
        self._note(t_ns)
        for it in self._through(Item(int(t_ns), topic, payload)):
            heapq.heappush(self._pending, (it.t_ns, next(self._counter), it))

    def due(self, now_ns: int) -> list[Item]:
        """Deliveries with time <= ``now_ns`` (forged ones included), in delivery order."""
        self._note(now_ns)
        for f in self.faults:
            for it in f.inject(now_ns, self.rng):
                self.affected[id(f)] += 1
                # forged traffic comes from elsewhere: the scenario's other faults do not act on it
                heapq.heappush(self._pending, (it.t_ns, next(self._counter), it))
        out: list[Item] = []
        while self._pending and self._pending[0][0] <= now_ns:
            out.append(heapq.heappop(self._pending)[2])
        return out

    def apply(self, items: Iterable[Item]) -> list[Item]:
        """The faulty version of a recorded stream (items in publish order)."""
        out: list[Item] = []
        last = 0
        for it in items:
            self.feed(it.t_ns, it.topic, it.payload)
            last = max(last, it.t_ns)
            out.extend(self.due(it.t_ns))
        out.extend(self.due(max(last, max((p[0] for p in self._pending), default=last))))
        out.sort(key=lambda i: i.t_ns)  # stable: equal times keep publish order
        return out


class FaultyPublish:
    """A shim around a bus publish: ``publish(topic, msg)`` goes through the faults; call
    :meth:`pump` with the current time (e.g. once per period) to release delayed and forged items.
    Corrupted items are handed to ``publish_bytes`` when given (a Zenoh put of raw bytes), else
    dropped and counted (a local bus carries only messages)."""

    def __init__(self, injector: FaultInjector, publish: Callable[[str, s.Message], None], publish_bytes: Callable[[str, bytes], None] | None = None):
        self.injector, self._publish, self._publish_bytes = injector, publish, publish_bytes
        self.undeliverable = 0

    def publish(self, t_ns: int, topic: str, msg: s.Message) -> None:
        self.injector.feed(t_ns, topic, msg)

    def pump(self, now_ns: int) -> int:
        n = 0
        for it in self.injector.due(now_ns):
            if isinstance(it.payload, bytes):
                if self._publish_bytes is not None:
                    self._publish_bytes(it.topic, it.payload)
                    n += 1
                    continue
                try:
                    msg = codec.decode(it.payload, registry_topic(it.topic).type)
                except codec.DecodeError:
                    self.undeliverable += 1
                    continue
                self._publish(it.topic, msg)
            else:
                self._publish(it.topic, it.payload)
            n += 1
        return n


def _take_schedule(wrapper: NodeCore, inner: NodeCore) -> None:
    """A wrapping core runs on the bus exactly where the wrapped one would: same name, period, phase,
    inputs and outputs."""
    wrapper.name = inner.name
    wrapper.period_s = inner.period_s
    wrapper.inputs = inner.inputs
    wrapper.outputs = inner.outputs
    if hasattr(inner, "offset_ns"):
        wrapper.offset_ns = inner.offset_ns


class FaultyNode(NodeCore):
    """A node core whose outputs pass through faults (the local-bus form of the publish shim).

    Delayed items come out at the node's later steps (the local bus publishes only when a node
    steps), so a delay is rounded up to the node's period. Corrupted payloads are decoded as a
    receiver would: refused ones are lost (counted in :attr:`refused_payloads`), the rest delivered.
    Forged items appear on the node's declared outputs (or, for topics it does not declare, must
    come from a node that declares them: see :class:`ForgerNode`)."""

    def __init__(self, inner: NodeCore, injector: FaultInjector):
        self.inner = inner
        self.injector = injector
        _take_schedule(self, inner)
        self.refused_payloads = 0

    def update(self, t_ns, inputs):
        for topic, value in self.inner.update(t_ns, inputs).items():
            for msg in value if isinstance(value, list) else [value]:
                self.injector.feed(t_ns, topic, msg)
        return _collect(self.injector.due(t_ns), self)


class KilledNode(NodeCore):
    """A node core whose process is killed for the :class:`Kill` fault's window: it does not step
    at all meanwhile, and at ``end_s`` it comes back built anew by ``rebuild`` (``restart: fresh``),
    or never. The kill and the restart are logged in ``log``."""

    def __init__(self, inner: NodeCore, kill: Kill, rebuild: Callable[[], NodeCore], log: EventLog):
        self.inner, self.kill, self.rebuild, self.log = inner, kill, rebuild, log
        _take_schedule(self, inner)
        self.state = "up"
        self.restarts = 0

    def update(self, t_ns, inputs):
        start, end = _ns(self.kill.start_s), _ns(self.kill.end_s)
        if self.state == "up" and t_ns >= start and self.restarts == 0:
            self.state = "down"
            self.log.record(t_ns, "fault_start", self.kill.describe())
        if self.state == "down":
            if end is None or t_ns < end:
                return {}
            self.inner = self.rebuild()
            self.state = "up"
            self.restarts += 1
            self.log.record(t_ns, "fault_end", f"{self.name} restarted fresh from its graph parameters")
        return self.inner.update(t_ns, inputs)


def _collect(items: list[Item], owner) -> dict:
    out: dict[str, list] = {}
    for it in items:
        payload = it.payload
        if isinstance(payload, bytes):
            try:
                payload = codec.decode(payload, registry_topic(it.topic).type)
            except codec.DecodeError:
                owner.refused_payloads += 1
                continue
        if it.topic in owner.outputs:
            out.setdefault(it.topic, []).append(payload)
    # "latest" consumers see the newest; keep lists so queue consumers see every item
    return {t: (v if len(v) > 1 else v[0]) for t, v in out.items()}


class ForgerNode(NodeCore):
    """A rogue process on the bus: publishes the forged items of its faults and nothing else."""

    inputs: dict = {}

    def __init__(self, faults: Sequence[Forge], rng: np.random.Generator, name: str = "forger", period_s: float = 0.01):
        self.name = name
        self.period_s = period_s
        self.outputs = tuple(sorted({t for f in faults for t in f.topics}))
        self.injector = FaultInjector(list(faults), rng, EventLog(name))
        self.refused_payloads = 0

    def update(self, t_ns, inputs):
        return _collect(self.injector.due(t_ns), self)


def apply_to_log(path_in, path_out, faults: Sequence[Fault], rng: np.random.Generator) -> dict:
    """Write the faulty version of an MCAP log made by :class:`forkpilot.bus.recorder.Recorder`:
    every raw message goes through the faults (corrupted ones are written as their corrupted
    bytes, so a replay meets them as a receiver would); the graph metadata is kept, so
    ``forkpilot replay`` can feed the faulty inputs through any node. Returns counts."""
    from forkpilot.bus.logread import iter_raw, metadata
    from forkpilot.bus.recorder import Recorder

    meta = metadata(path_in).get("forkpilot.graph", {})
    end = metadata(path_in).get("forkpilot.end", {})
    faults = list(faults)
    if any(isinstance(f, Kill) for f in faults):
        # on a log a killed node is its outputs gone for the window (there is no process to stop)
        from forkpilot.bus.graph import graph_from_text

        if not meta.get("graph"):
            raise ConfigError(f"{path_in}: the log embeds no graph, so a kill cannot be turned into the node's outputs")
        g = graph_from_text(meta["graph"], f"graph of {path_in}")
        out = []
        for f in faults:
            if isinstance(f, Kill):
                try:
                    topics = tuple(g.node(f.node).outputs)
                except (KeyError, ConfigError, ValueError):
                    raise ConfigError(f"kill {f.node!r}: not a node of the log's graph ({', '.join(n.name for n in g.nodes)})") from None
                f = Drop(topics=topics, start_s=f.start_s, end_s=f.end_s)
            out.append(f)
        faults = out
    items: list[Item] = []
    unreadable = 0
    for rec in iter_raw(path_in):
        try:
            msg = rec.decode()
        except codec.DecodeError:
            unreadable += 1
            continue
        items.append(Item(rec.log_time_ns, rec.topic, msg))
    inj = FaultInjector(faults, rng)
    out = inj.apply(items)
    counts: dict[str, int] = {"read": len(items), "unreadable": unreadable, "written": 0, "corrupted": 0}
    node_order = meta.get("node_order")
    with Recorder(path_out, viz=False, graph_text=meta.get("graph"), node_order=node_order.split(",") if node_order else None, start_ns=int(meta.get("start_ns", 0))) as rec:
        if "end_ns" in end:
            rec.end_ns = int(end["end_ns"])
        for it in out:
            if isinstance(it.payload, bytes):
                if it.original is None:
                    continue
                rec.write(it.topic, it.original, it.t_ns, data=it.payload)
                counts["corrupted"] += 1
            else:
                rec.write(it.topic, it.payload, it.t_ns)
            counts["written"] += 1
    counts["faults"] = [f.describe() for f in faults]
    counts["events"] = [e.__dict__ for e in inj.log.events]
    return counts
