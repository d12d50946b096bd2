"""``forkpilot bench bus``: local-bus overhead per delivered message, codec cost, and Zenoh loopback
latency / throughput through our path against bare zenoh put/subscribe in the same run.

Zenoh rows use a second process (the ping echo) on a free 127.0.0.1 port. Ours and bare are
measured in alternating blocks so that load from other processes hits both alike; the ratio
ours / bare is the figure of merit (goal: within 1.2x)."""

from __future__ import annotations

import time

import msgspec
import numpy as np

from forkpilot.benchkit import BenchRow, median, percentile, time_call
from forkpilot.bus import codec
from forkpilot.bus import schema as s
from forkpilot.bus.local import LocalBus
from forkpilot.bus.node import NodeCore

STAGE = "bus"


class _Burst(NodeCore):
    name = "burst"
    outputs = ("system/status",)

    def __init__(self, msgs):
        self.period_s = 0.01
        self.msgs = msgs

    def update(self, t_ns, inputs):
        return {"system/status": self.msgs}


class _Sink(NodeCore):
    def __init__(self, name, mode):
        self.name = name
        self.period_s = 0.01
        self.inputs = {"system/status": mode}
        self.n = 0

    def update(self, t_ns, inputs):
        v = inputs["system/status"]
        self.n += len(v) if isinstance(v, list) else 1
        return {}


def _local_rows(quick: bool) -> list[BenchRow]:
    per_step = 200
    msgs = [s.NodeStatus(t_ns=0, node="b", state="ok", heartbeat=k) for k in range(per_step)]
    steps = 20 if quick else 100

    def run_bus():
        bus = LocalBus([_Burst(msgs), _Sink("q1", "queue"), _Sink("q2", "queue"), _Sink("l", "latest")])
        bus.run((steps - 1) * 10_000_000)
        return bus

    deliveries = run_bus().delivered

    def bare():
        # the least any dispatcher must do: per message one latest slot and one append per queue
        latest: dict = {}
        q1: list = []
        q2: list = []
        for _ in range(steps):
            for m in msgs:
                latest["system/status"] = m
                q1.append(m)
                q2.append(m)
            q1.clear()
            q2.clear()

    ours = time_call(run_bus, repeat=5 if quick else 11)
    base = time_call(bare, repeat=5 if quick else 11)
    per = [t / deliveries for t in ours]
    return [
        BenchRow(
            stage=STAGE,
            case=f"local bus, per delivered message ({deliveries} deliveries: 1 publisher, 2 queue + 1 latest subscribers)",
            median_s=median(per),
            p99_s=percentile(per, 99),
            baseline="bare dict/list dispatch loop",
            baseline_median_s=median([t / deliveries for t in base]),
            goal="< 10 µs per delivered message",
            goal_met=median(per) < 10e-6,
            extra={"deliveries": deliveries},
        )
    ]


class _Replay(NodeCore):
    """A node that returns, step after step, what a real node returned in a recorded run."""

    def __init__(self, node: NodeCore, outputs: list):
        self.name = node.name
        self.period_s = node.period_s
        self.offset_ns = int(getattr(node, "offset_ns", 0))
        self.inputs = dict(node.inputs)
        self.outputs = tuple(node.outputs)
        self._outs = outputs
        self._k = 0

    def update(self, t_ns, inputs):
        k = self._k
        self._k = k + 1
        return self._outs[k] if k < len(self._outs) else {}


def _truck_traffic(duration_s: float):
    """Every node of ``forkpilot run``'s graph (campus) run for ``duration_s``; returns the nodes and
    what each returned at each step."""
    from forkpilot.bus.graph import build_nodes, graph_from_text
    from forkpilot.guidance.run import RunOptions, build_graph_text, mission_for
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.vehicle.spec import default_spec

    opts = RunOptions(scenario="campus")
    nodes = build_nodes(graph_from_text(build_graph_text(opts, mission_for(load_scenario("campus"), default_spec()))))
    rec: dict[str, list] = {n.name: [] for n in nodes}
    for n in nodes:
        inner = n.update

        def recording(t_ns, inputs, _inner=inner, _out=rec[n.name]):
            out = _inner(t_ns, inputs)
            _out.append(out)
            return out

        n.update = recording
    LocalBus(nodes).run(int(duration_s * 1e9))
    return nodes, rec


def _truck_rows(quick: bool) -> list[BenchRow]:
    duration_s = 2.0 if quick else 5.0
    nodes, rec = _truck_traffic(duration_s)
    horizon = int(duration_s * 1e9)

    def ours():
        LocalBus([_Replay(n, rec[n.name]) for n in nodes]).run(horizon)

    # a plain dispatcher of the same traffic, written the obvious way: call every node at its
    # recorded steps (same order) with a fresh inputs dict built from its declarations, keep each
    # topic's latest message, append it to every queue subscriber's list, hand the lists over
    probe = LocalBus([_Replay(n, rec[n.name]) for n in nodes])
    stepped: list[int] = []
    for i, n in enumerate(probe.nodes):
        inner = n.update

        def mark(t_ns, inputs, _inner=inner, _i=i):
            stepped.append(_i)
            return _inner(t_ns, inputs)

        n.update = mark
    probe.run(horizon)
    order = stepped
    queues = {}
    for i, n in enumerate(nodes):
        for topic, mode in n.inputs.items():
            if mode == "queue":
                queues.setdefault(topic, []).append((i, topic))

    def bare():
        replays = [_Replay(n, rec[n.name]) for n in nodes]
        latest: dict = {}
        boxes = {key: [] for subs in queues.values() for key in subs}
        for i in order:
            node = replays[i]
            inputs = {}
            for topic, mode in node.inputs.items():
                if mode == "latest":
                    inputs[topic] = latest.get(topic)
                else:
                    inputs[topic] = boxes[(i, topic)]
                    boxes[(i, topic)] = []
            out = node.update(0, inputs)
            for topic, value in out.items():
                for m in value if isinstance(value, list) else (value,):
                    latest[topic] = m
                    for key in queues.get(topic, ()):
                        boxes[key].append(m)

    rep = 5 if quick else 15
    t_ours = time_call(ours, repeat=rep)
    t_bare = time_call(bare, repeat=rep)
    per_sim_s = [t / duration_s for t in t_ours]
    return [
        BenchRow(
            stage=STAGE,
            case=f"local bus, the truck graph's recorded traffic (campus, {duration_s:.0f} s: {probe.steps} steps, {probe.published} messages), wall s per simulated s",
            median_s=median(per_sim_s),
            p99_s=percentile(per_sim_s, 99),
            baseline="plain dict/list dispatch of the same traffic, written the obvious way (no schedule, no checks)",
            baseline_median_s=median([t / duration_s for t in t_bare]),
            goal="<= 0.6 ms per simulated s (half the 1.0-1.2 ms of the heap-scheduled bus on a quiet machine)",
            goal_met=median(per_sim_s) <= 0.6e-3,
            extra={"steps_per_sim_s": probe.steps / duration_s, "messages_per_sim_s": probe.published / duration_s},
        )
    ]


def _codec_rows(quick: bool) -> list[BenchRow]:
    img = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    frame = s.CameraFrame(t_ns=1, image=s.Array.from_numpy(img))
    data = codec.encode(frame)
    enc = msgspec.msgpack.Encoder()
    dec = msgspec.msgpack.Decoder(s.CameraFrame)
    raw = enc.encode(frame)
    rep = 5 if quick else 15
    rows = []
    for case, ours_fn, base_fn in (
        ("codec encode, 230 KB camera frame", lambda: codec.encode(frame), lambda: enc.encode(frame)),
        ("codec decode, 230 KB camera frame (checked)", lambda: codec.decode(data, s.CameraFrame), lambda: dec.decode(raw)),
    ):
        ours, base = time_call(ours_fn, repeat=rep), time_call(base_fn, repeat=rep)
        rows.append(BenchRow(stage=STAGE, case=case, median_s=median(ours), p99_s=percentile(ours, 99), baseline="plain msgspec msgpack (no envelope)", baseline_median_s=median(base)))
    return rows


def _zenoh_rows(quick: bool) -> list[BenchRow]:
    from forkpilot.bus.ping import EchoProcess, Pinger
    from forkpilot.bus.zenoh_bus import ZenohBus, tune_malloc_for_large_messages

    tune_malloc_for_large_messages()
    rows: list[BenchRow] = []
    blocks = 4
    n_rtt = 100 if quick else 500
    n_burst = 200 if quick else 1000
    with EchoProcess(vehicle="bench") as echo:
        bus = ZenohBus(echo.vehicle, listen=[], connect=[echo.endpoint])
        try:
            p = Pinger(bus)
            p.wait_ready()
            for size, label in ((1024, "1 KiB"), (320 * 240 * 3, "230 KB")):
                p.roundtrips("ours", 20, size)  # warm both paths
                p.roundtrips("bare", 20, size)
                rtt = {"ours": [], "bare": []}
                lost = {"ours": 0, "bare": 0}
                for _ in range(blocks):
                    for mode in ("ours", "bare"):
                        r = p.roundtrips(mode, n_rtt // blocks, size)
                        rtt[mode] += r["rtt_s"]
                        lost[mode] += r["lost"]
                o50, b50 = median(rtt["ours"]), median(rtt["bare"])
                rows.append(
                    BenchRow(
                        stage=STAGE,
                        case=f"zenoh loopback round trip, {label} (2 processes)",
                        median_s=o50,
                        p99_s=percentile(rtt["ours"], 99),
                        baseline="bare zenoh put/subscribe",
                        baseline_median_s=b50,
                        goal="p50 within 1.2x of bare zenoh",
                        goal_met=o50 <= 1.2 * b50,
                        extra={"ratio_p50": o50 / b50, "bare_p99_s": percentile(rtt["bare"], 99), "ratio_p99": percentile(rtt["ours"], 99) / percentile(rtt["bare"], 99), "lost": lost, "samples": len(rtt["ours"])},
                    )
                )
                per = {"ours": [], "bare": []}
                got = {"ours": 0, "bare": 0}
                for _ in range(blocks):
                    for mode in ("ours", "bare"):
                        r = p.burst(mode, n_burst // blocks, size)
                        per[mode].append(r["duration_s"] / max(r["received"], 1))
                        got[mode] += r["received"]
                o, b = median(per["ours"]), median(per["bare"])
                rows.append(
                    BenchRow(
                        stage=STAGE,
                        case=f"zenoh loopback burst, {label}, time per echoed message",
                        median_s=o,
                        p99_s=max(per["ours"]),
                        baseline="bare zenoh put/subscribe",
                        baseline_median_s=b,
                        goal="within 1.2x of bare zenoh",
                        goal_met=o <= 1.2 * b,
                        extra={"ratio": o / b, "msgs_per_s": 1.0 / o, "bare_msgs_per_s": 1.0 / b, "MB_per_s": size / o / 1e6, "received": got, "sent": blocks * (n_burst // blocks)},
                    )
                )
        finally:
            bus.close()
    return rows


def run(quick: bool = False) -> list[BenchRow]:
    t0 = time.perf_counter()
    rows = _local_rows(quick) + _truck_rows(quick) + _codec_rows(quick) + _zenoh_rows(quick)
    for r in rows:
        r.extra.setdefault("bench_wall_s", round(time.perf_counter() - t0, 2))
    return rows
