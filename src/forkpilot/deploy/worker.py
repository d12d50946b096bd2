"""One launched process: one node of a graph on the Zenoh bus (``python -m forkpilot.deploy.worker SPEC``).

The launcher writes a JSON spec per process (graph file, node name, endpoints, security config,
pacing). The worker:

- opens a Zenoh session with the given config (locked-down when the launcher made one);
- runs the node core in a :class:`forkpilot.bus.zenoh_bus.NodeShell`;
- publishes a heartbeat (:class:`NodeStatus` on ``system/status``) once per ``heartbeat_s`` of
  simulated time, so health is seen even for nodes with rare outputs;
- as the *clock source* (the simulator, or the launcher's own clock process when the graph has no
  simulator) it waits until every node of the graph holds its liveliness token, then steps at
  simulated instants k·period paced by the wall clock ``time_scale`` times faster than real time,
  publishing ``sim/clock`` if the node does not do it itself;
- exits 0 at the end of ``duration_s`` of simulated time, or on SIGTERM.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

from forkpilot.bus.zenoh_bus import NodeShell, ZenohBus


class ConfiguredZenohBus(ZenohBus):
    """A :class:`ZenohBus` opened with a full Zenoh config (access control, authentication, TLS)
    instead of the plain loopback config of the bus room."""

    def __init__(self, vehicle: str, config: dict) -> None:
        import zenoh

        self.vehicle = vehicle
        self.listen = list(config.get("listen", {}).get("endpoints", []))
        self.connect = list(config.get("connect", {}).get("endpoints", []))
        try:
            self.session = zenoh.open(zenoh.Config.from_json5(json.dumps(config)))
        except zenoh.ZError as exc:
            from forkpilot.errors import ConfigError

            raise ConfigError(f"cannot open a zenoh session with the launch config: {exc}") from None
        self._zenoh = zenoh
        self._keep = []
        self.rejected = 0

    @classmethod
    def from_file(cls, vehicle: str, path: str | Path, require_locked: bool = True) -> "ConfiguredZenohBus":
        """A bus opened with a full Zenoh config file (JSON5 or YAML: a board's file from
        ``forkpilot security generate`` or the user's own with their certificates), checked by
        :func:`forkpilot.deploy.acl.check_session_config` first: with ``require_locked`` a config
        that would not keep the bus locked down is refused, naming the key."""
        import zenoh

        from forkpilot.deploy.acl import load_session_config
        from forkpilot.errors import ConfigError

        conf = load_session_config(path, require_locked=require_locked)
        self = cls.__new__(cls)
        self.vehicle = vehicle
        self.listen = json.loads(conf.get_json("listen/endpoints") or "[]")
        self.connect = json.loads(conf.get_json("connect/endpoints") or "[]")
        try:
            self.session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise ConfigError(f"cannot open a zenoh session with {path}: {exc}") from None
        self._zenoh = zenoh
        self._keep = []
        self.rejected = 0
        return self


class FaultyPublisher:
    """Stands in for a :class:`ZenohPublisher` inside a node shell: what the node publishes goes
    through the fault injector; :meth:`pump` sends what is due (corrupted payloads as raw bytes)."""

    def __init__(self, real, injector, topic: str):
        self.real, self.injector, self.topic = real, injector, topic
        self._t_ns = 0

    def put(self, msg):
        self.injector.feed(msg.t_ns, self.topic, msg)
        return b""

    @staticmethod
    def pump(pubs: dict, injector, now_ns: int) -> None:
        for it in injector.due(now_ns):
            pub = pubs.get(it.topic)
            if pub is None:
                continue
            if isinstance(it.payload, bytes):
                pub.real._pub.put(it.payload)
            else:
                pub.real.put(it.payload)


class ForgerNode:
    """A rogue process: publishes the forged messages of its faults on the simulated clock."""

    name = "forger"
    inputs: dict = {}

    def __init__(self, injector, period_s: float = 0.01):
        self.injector = injector
        self.period_s = period_s
        self.outputs = tuple(sorted({t for f in injector.faults for t in f.topics}))

    @property
    def period_ns(self) -> int:
        return int(round(self.period_s * 1e9))

    def update(self, t_ns, inputs):
        out: dict = {}
        for it in self.injector.due(t_ns):
            out.setdefault(it.topic, []).append(it.payload)
        return out


def plain_config(listen: list[str], connect: list[str]) -> dict:
    return {
        "mode": "peer",
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect)},
    }


class ClockNode:
    """The launcher's clock when the graph has no simulator: publishes ``sim/clock`` only."""

    name = "clock"
    inputs: dict = {}
    outputs = ("sim/clock",)

    def __init__(self, period_s: float):
        self.period_s = period_s

    @property
    def period_ns(self) -> int:
        return int(round(self.period_s * 1e9))

    def update(self, t_ns, inputs):
        from forkpilot.bus import schema as s

        return {"sim/clock": s.Clock(t_ns=t_ns)}


def _wait_for_tokens(bus: ZenohBus, names: list[str], timeout_s: float, stop: threading.Event) -> bool:
    deadline = time.monotonic() + timeout_s
    want = set(names)
    while time.monotonic() < deadline and not stop.is_set():
        if want <= set(bus.alive_nodes(timeout_s=0.5)):
            return True
        stop.wait(0.1)
    return False


def run_clock_source(shell: NodeShell, bus: ZenohBus, spec: dict, stop: threading.Event) -> None:
    from forkpilot.bus import schema as s

    node = shell.node
    period = node.period_ns
    publishes_clock = "sim/clock" in node.outputs
    clock_pub = None if publishes_clock else bus.publisher("sim/clock")
    scale = float(spec["time_scale"])
    duration_ns = int(spec["duration_s"] * 1e9)
    t_start_ns = int(spec.get("start_ns", 0))
    if not _wait_for_tokens(bus, spec["all_nodes"], spec["startup_timeout_s"], stop):
        print(f"worker {spec['node']}: not every node came up within {spec['startup_timeout_s']} s; starting anyway", file=sys.stderr)
    # the clock source is never restarted (its world state would be gone), so it always starts at t_start
    wall0 = time.monotonic_ns()
    k = 0
    while not stop.is_set():
        t_sim = t_start_ns + k * period
        if t_sim - t_start_ns > duration_ns:
            break
        target = wall0 + int((t_sim - t_start_ns) / scale)
        now = time.monotonic_ns()
        if target > now and stop.wait((target - now) / 1e9):
            break
        shell.step(t_sim)
        if clock_pub is not None:
            clock_pub.put(s.Clock(t_ns=t_sim))
        k += 1


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    spec = json.loads(Path(argv[0]).read_text())
    from forkpilot.bus import schema as s
    from forkpilot.bus.graph import build_node, load_graph
    from forkpilot.bus.zenoh_bus import tune_malloc_for_large_messages

    tune_malloc_for_large_messages()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    parent = os.getppid()

    def orphan_watch() -> None:
        # a worker whose launcher died must not run on unsupervised
        while not stop.wait(0.5):
            if os.getppid() != parent:
                print(f"worker {spec['node']}: the launcher is gone; stopping", file=sys.stderr)
                stop.set()

    threading.Thread(target=orphan_watch, daemon=True).start()
    if spec.get("zenoh_config"):
        # the launcher's file, checked like a user's: a locked-down launch must get a locked-down session
        locked = "access_control" in json.loads(Path(spec["zenoh_config"]).read_text())
        bus = ConfiguredZenohBus.from_file(spec["vehicle"], spec["zenoh_config"], require_locked=locked)
    else:
        bus = ConfiguredZenohBus(spec["vehicle"], plain_config([], spec["connect"]))
    import logging

    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(message)s")
    injector = None
    if spec.get("faults"):
        import numpy as np

        from forkpilot.deploy.events import EventLog
        from forkpilot.deploy.faults import FaultInjector, fault_from_dict

        injector = FaultInjector([fault_from_dict(f) for f in spec["faults"]], np.random.default_rng(spec.get("fault_seed", 0)), EventLog(f"faults@{spec['node']}"))
    if spec["node"] == "clock":
        core = ClockNode(spec["clock_period_s"])
    elif spec["node"] == "forger":
        core = ForgerNode(injector)
        injector = None  # its items are published as the node's outputs
    else:
        g = load_graph(spec["graph"])
        node_spec = g.node(spec["node"])
        if spec.get("params"):
            node_spec = node_spec.model_copy(update={"params": {**node_spec.params, **spec["params"]}})
        core = build_node(node_spec)
    shell = NodeShell(core, bus, pacing="clock")
    if injector is not None:
        hit = {t for f in injector.faults for t in f.topics}
        shell._pubs = {t: (FaultyPublisher(p, injector, t) if t in hit else p) for t, p in shell._pubs.items()}
        faulty = {t: p for t, p in shell._pubs.items() if isinstance(p, FaultyPublisher)}
    status_pub = bus.publisher("system/status")
    beat = {"n": 0, "last_ns": None}
    heartbeat_ns = int(spec["heartbeat_s"] * 1e9)
    original_step = shell.step

    def step_with_heartbeat(t_ns: int) -> None:
        original_step(t_ns)
        if injector is not None:
            FaultyPublisher.pump(faulty, injector, t_ns)
        if beat["last_ns"] is None or t_ns - beat["last_ns"] >= heartbeat_ns:
            beat["n"] += 1
            beat["last_ns"] = t_ns
            status_pub.put(s.NodeStatus(t_ns=t_ns, node=spec["node"], state="ok", heartbeat=beat["n"], detail=f"steps={shell.steps} overruns={shell.overruns} rejected={bus.rejected}"))

    shell.step = step_with_heartbeat
    try:
        if spec["clock_source"]:
            run_clock_source(shell, bus, spec, stop)
        else:
            shell.run(duration_s=spec["duration_s"] + 1.0, stop=stop)
    finally:
        stats = {"node": spec["node"], "steps": shell.steps, "published": shell.published, "received": shell.received, "rejected": bus.rejected, "overruns": shell.overruns}
        print(json.dumps({"worker_stats": stats}), flush=True)
        bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
