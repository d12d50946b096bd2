"""The Zenoh bus: the same node cores, one process each, over Eclipse Zenoh.

- Peer mode; multicast scouting off; explicit endpoints only. By default a session listens on
  ``tcp/127.0.0.1:<port>`` (loopback) and connects where it is told (``--connect``).
- Key of a topic: ``forkpilot/<vehicle>/<topic>`` (e.g. ``forkpilot/demo/vehicle/odometry``).
- Liveliness: each running node holds the token ``forkpilot/<vehicle>/alive/<node>``; query
  ``forkpilot/<vehicle>/alive/*`` (:meth:`ZenohBus.alive_nodes`) to see which nodes are up.
- Publishers are reliable with blocking congestion control: a slow subscriber slows the publisher
  instead of losing messages (the paper's bus stresses reliable delivery of a moderate data rate).
- Payloads are the :mod:`codec` bytes; a payload that fails to decode is counted and dropped, never
  raised into the node.

:class:`NodeShell` runs one :class:`NodeCore` at its period, paced by the wall clock (``t_ns`` is
the scheduled instant on ``time.time_ns()``, shared by every process of the machine) or by the
``sim/clock`` topic (the node steps at its scheduled simulated instants as the clock passes them).
Unlike the local bus, which stops at a node's exception (a simulation must fail loudly), the shell
counts the exception, skips that step and keeps the node's process, token and other steps alive.
"""

from __future__ import annotations

import json
import socket
import sys
import threading
import time
from typing import Callable, Iterable

from forkpilot.bus import codec
from forkpilot.bus.node import NodeCore
from forkpilot.bus.registry import TOPICS
from forkpilot.bus.schema import Clock, Message
from forkpilot.errors import ConfigError

PREFIX = "forkpilot"


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that is free right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def loopback_endpoint(port: int | None = None) -> str:
    """``tcp/<zenoh.listen_host>:<port>`` (a free port by default; the host is 127.0.0.1 as shipped)."""
    from forkpilot.bus.config import bus_config

    host = bus_config().zenoh.listen_host
    return f"tcp/{host}:{free_port(host) if port is None else port}"


def _check_endpoint(e: str) -> str:
    proto, sep, rest = e.partition("/")
    if not sep or proto not in ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws") or not rest:
        raise ConfigError(f"endpoint {e!r} must look like tcp/127.0.0.1:7447")
    return e


def make_config(listen: Iterable[str] = (), connect: Iterable[str] = ()):
    """A peer-mode config with only the given endpoints and multicast scouting off."""
    import zenoh

    listen = [_check_endpoint(e) for e in listen]
    connect = [_check_endpoint(e) for e in connect]
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


def topic_key(vehicle: str, topic: str) -> str:
    return f"{PREFIX}/{vehicle}/{topic}"


def alive_key(vehicle: str, node: str) -> str:
    return f"{PREFIX}/{vehicle}/alive/{node}"


class ZenohBus:
    """One Zenoh session bound to a vehicle's key space."""

    def __init__(self, vehicle: str = "forkpilot", *, listen: Iterable[str] | None = None, connect: Iterable[str] = ()) -> None:
        import zenoh

        self.vehicle = vehicle
        self.listen = list(listen) if listen is not None else [loopback_endpoint()]
        self.connect = list(connect)
        try:
            self.session = zenoh.open(make_config(self.listen, self.connect))
        except zenoh.ZError as exc:
            raise ConfigError(f"cannot open a zenoh session (listen {self.listen}, connect {self.connect}): {exc}") from None
        self._zenoh = zenoh
        self._keep: list = []
        self.rejected = 0

    def publisher(self, topic: str) -> "ZenohPublisher":
        if topic not in TOPICS:
            raise ConfigError(f"unknown topic {topic!r}")
        pub = self.session.declare_publisher(topic_key(self.vehicle, topic), **self.publisher_qos())
        self._keep.append(pub)
        return ZenohPublisher(topic, pub)

    def publisher_qos(self) -> dict:
        """Reliability and congestion control of every publisher, from ``bus.yaml``."""
        from forkpilot.bus.config import bus_config

        z, c = self._zenoh, bus_config().zenoh
        return {
            "congestion_control": z.CongestionControl.BLOCK if c.block_when_congested else z.CongestionControl.DROP,
            "reliability": z.Reliability.RELIABLE if c.reliable else z.Reliability.BEST_EFFORT,
        }

    def subscribe(self, topic: str, callback: Callable[[Message], None]):
        """Call ``callback(message)`` (on a Zenoh thread) for each decodable message of ``topic``."""
        if topic not in TOPICS:
            raise ConfigError(f"unknown topic {topic!r}")
        expected = TOPICS[topic].type

        def on_sample(sample) -> None:
            try:
                msg = codec.decode(sample.payload.to_bytes(), expected)
            except codec.DecodeError:
                self.rejected += 1
                return
            callback(msg)

        sub = self.session.declare_subscriber(topic_key(self.vehicle, topic), on_sample)
        self._keep.append(sub)
        return sub

    def token(self, node: str):
        tok = self.session.liveliness().declare_token(alive_key(self.vehicle, node))
        self._keep.append(tok)
        return tok

    def alive_nodes(self, timeout_s: float = 1.0) -> list[str]:
        """Names of the nodes whose liveliness token is visible from this session."""
        prefix = f"{PREFIX}/{self.vehicle}/alive/"
        out = []
        for reply in self.session.liveliness().get(prefix + "*", timeout=timeout_s):
            if reply.ok is not None:
                out.append(str(reply.ok.key_expr)[len(prefix) :])
        return sorted(set(out))

    def close(self) -> None:
        for obj in reversed(self._keep):
            try:
                obj.undeclare()
            except Exception:  # already gone with the session
                pass
        self._keep.clear()
        self.session.close()

    def __enter__(self) -> "ZenohBus":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ZenohPublisher:
    def __init__(self, topic: str, pub) -> None:
        self.topic = topic
        self._pub = pub
        self._type = TOPICS[topic].type
        self._buf = bytearray()

    def wait_for_subscribers(self, timeout_s: float = 10.0) -> bool:
        """Block until some subscriber matches this topic (routes are up) or ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            status = self._pub.matching_status
            if (status.matching if hasattr(status, "matching") else bool(status)):
                return True
            time.sleep(0.01)
        return False

    def put(self, msg: Message) -> bytearray:
        """Encode into this publisher's reusable buffer and send it. Returns the buffer, valid until
        the next ``put`` (copy it to keep it)."""
        if type(msg) is not self._type:
            raise TypeError(f"topic {self.topic!r} carries {self._type.__name__}, got {type(msg).__name__}")
        # Zenoh copies the payload on put, so one warm buffer per publisher spares a fresh large
        # allocation per message (for a 230 KB frame that allocation costs more than the encoding).
        codec.encode_into(msg, self._buf)
        self._pub.put(self._buf)
        return self._buf


class NodeShell:
    """Bind one node core to a :class:`ZenohBus` and step it at its period.

    ``pacing="wall"``: steps at ``t0 + k·period`` of the wall clock; a step that overruns is not
    repeated (the schedule skips to the next future instant, and ``overruns`` counts it).
    ``pacing="clock"``: steps at ``start + k·period`` of the simulated clock received on ``sim/clock``.
    ``recorder`` (optional) logs what the node receives and publishes.
    """

    def __init__(self, node: NodeCore, bus: ZenohBus, *, pacing: str = "wall", recorder=None) -> None:
        if pacing not in ("wall", "clock"):
            raise ConfigError(f"pacing must be 'wall' or 'clock', got {pacing!r}")
        self.node = node
        self.bus = bus
        self.pacing = pacing
        self.recorder = recorder
        self.name = str(getattr(node, "name", type(node).__name__))
        self._lock = threading.Lock()
        self._latest: dict[str, Message] = {}
        self._queues: dict[str, list[Message]] = {t: [] for t, m in node.inputs.items() if m == "queue"}
        self._clock_ns: int | None = None
        self._wake = threading.Condition(self._lock)
        self.received = 0
        self.published = 0
        self.steps = 0
        self.overruns = 0
        self.errors = 0  # updates that raised (skipped; the first is printed on stderr)
        self.last_error: str | None = None
        self._pubs = {t: bus.publisher(t) for t in node.outputs}
        for topic in node.inputs:
            bus.subscribe(topic, self._make_cb(topic))
        if pacing == "clock" and "sim/clock" not in node.inputs:
            bus.subscribe("sim/clock", self._on_clock)
        self.token = bus.token(self.name)

    def _make_cb(self, topic: str):
        def cb(msg: Message) -> None:
            with self._lock:
                self.received += 1
                self._latest[topic] = msg
                if topic in self._queues:
                    self._queues[topic].append(msg)
                if self.recorder is not None:
                    self.recorder.write(topic, msg, msg.t_ns)
            if topic == "sim/clock" and self.pacing == "clock":
                self._on_clock(msg)

        return cb

    def _on_clock(self, msg: Clock) -> None:
        with self._wake:
            if self._clock_ns is None or msg.t_ns > self._clock_ns:
                self._clock_ns = msg.t_ns
            self._wake.notify_all()

    def step(self, t_ns: int) -> None:
        with self._lock:
            inputs: dict[str, object] = {}
            for topic, mode in self.node.inputs.items():
                if mode == "latest":
                    inputs[topic] = self._latest.get(topic)
                else:
                    inputs[topic] = self._queues[topic]
                    self._queues[topic] = []
        try:
            out = self.node.update(t_ns, inputs) or {}
        except Exception as exc:  # a node's bug must not take its process (and its token) down
            self.errors += 1
            if self.last_error is None:
                print(f"node {self.name}: update raised at t={t_ns} ns: {type(exc).__name__}: {exc}", file=sys.stderr)
            self.last_error = f"{type(exc).__name__}: {exc}"
            return
        self.steps += 1
        for topic, value in out.items():
            pub = self._pubs.get(topic)
            if pub is None:
                raise ConfigError(f"node {self.name!r} published {topic!r}, which is not among its outputs")
            for m in value if isinstance(value, (list, tuple)) else [value]:
                if m is None:
                    continue
                data = pub.put(m)
                self.published += 1
                if self.recorder is not None:
                    with self._lock:
                        self.recorder.write(topic, m, t_ns, data=bytes(data))

    def run(self, duration_s: float | None = None, stop: threading.Event | None = None) -> None:
        """Step until ``duration_s`` (wall time for wall pacing, simulated time for clock pacing)
        has passed or ``stop`` is set."""
        stop = stop or threading.Event()
        period = self.node.period_ns
        if self.pacing == "wall":
            t0 = time.time_ns()
            k = 0
            end = None if duration_s is None else t0 + int(duration_s * 1e9)
            while not stop.is_set():
                target = t0 + k * period
                if end is not None and target > end:
                    break
                now = time.time_ns()
                if target > now:
                    if stop.wait((target - now) * 1e-9):
                        break
                self.step(target)
                k += 1
                behind = (time.time_ns() - t0) // period
                if behind > k:
                    self.overruns += int(behind - k)
                    k = int(behind)
            return
        start = None
        k = 0
        while not stop.is_set():
            with self._wake:
                if self._clock_ns is None:
                    self._wake.wait(0.1)
                    continue
                clock = self._clock_ns
            if start is None:
                start = clock
            target = start + k * period
            if duration_s is not None and target > start + int(duration_s * 1e9):
                break
            if target <= clock:
                self.step(target)
                k += 1
            else:
                with self._wake:
                    self._wake.wait(0.1)


def tune_malloc_for_large_messages() -> bool:
    """Keep freed large buffers in the heap instead of unmapping them (glibc only; a no-op elsewhere).

    A 230 KB camera frame is above glibc's initial mmap threshold, so every payload copy would be a
    fresh mmap + page faults + munmap, which costs more than the encoding itself. Raising the mmap
    and trim thresholds makes those buffers reuse warm memory. Called by the process entry points
    (``forkpilot node``, the ping echo, the bus bench), never on import. Returns whether it applied."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    from forkpilot.bus.config import bus_config

    c = bus_config().zenoh
    m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's mallopt parameter numbers
    ok = mallopt(m_mmap_threshold, int(c.malloc_mmap_threshold_bytes)) == 1
    ok = (mallopt(m_trim_threshold, int(c.malloc_trim_threshold_bytes)) == 1) and ok
    return ok
