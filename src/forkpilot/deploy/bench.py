"""``forkpilot bench launch``: camera frame -> actuator command latency, distributed against in-process.

The chain is the vision node (frame -> road-following proposal) and the central unit (proposal ->
actuator command), the path by which a camera frame reaches the motors.

- **in-process**: both cores called one after the other in this process (what the local bus does
  when a frame arrives, without its scheduling);
- **distributed**: each core in its own process, event-driven (a core steps the moment its input
  arrives), over Zenoh peers on loopback; this process puts a frame and times the arrival of the
  actuator command stamped with that frame's time. With ``locked`` the three processes run the
  locked-down bus of ``forkpilot launch`` (user/password authentication, the graph-derived ACL,
  every process a client of an authenticating router: one more hop).

Both add the same work; the difference is what distribution costs (encode, two loopback hops,
decode, and the callbacks). In the launched system each node also waits for its next period
before it steps (up to 100 ms for vision, 20 ms for the central unit): that scheduling delay is
the same in- and out-of-process and is not part of these numbers.

The frames are rendered by the simulator's camera on the campus scenario (rendering is not timed).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from forkpilot.benchkit import BenchRow, median, percentile

VEHICLE = "bench"
FRAME_PERIOD_NS = 100_000_000


def _frames(n: int) -> list:
    from forkpilot.sim.nodes import SimulatorNode

    sim = SimulatorNode(scenario="campus", seed=0)
    frames = []
    t = 0
    while len(frames) < n:
        out = sim.update(t, {"vehicle/drive_command": None})
        if "sensors/camera" in out:
            frames.append(out["sensors/camera"])
        t += sim.period_ns
    return frames


def _context(t_ns: int):
    """Fresh safety demand and odometry so the central unit acts on the proposal."""
    from forkpilot.bus import schema as s

    demand = s.SafetyDemand(t_ns=t_ns, level="clear", speed_limit_mps=2.0)
    odom = s.Odometry(t_ns=t_ns, pose=s.Pose2D(0.0, 0.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0)
    return demand, odom


def _central():
    from forkpilot.guidance.central import CentralUnitNode

    return CentralUnitNode(proposal_topics=("vision/proposal",))


class InProcessChain:
    """The same two cores in this process; :meth:`latency` runs one frame through them."""

    def __init__(self):
        from forkpilot.vision.node import VisionNode

        self.vision, self.central = VisionNode(), _central()

    def latency(self, f) -> float:
        demand, odom = _context(f.t_ns)
        t0 = time.perf_counter()
        prop = self.vision.update(f.t_ns, {"sensors/camera": f})["vision/proposal"]
        cmd = self.central.update(f.t_ns, {"vision/proposal": prop, "safety/demand": demand, "vehicle/odometry": odom})["vehicle/actuator_command"]
        dt = time.perf_counter() - t0
        if not cmd.source.startswith("vision/proposal"):
            raise RuntimeError(f"the in-process central unit did not act on the vision proposal: {cmd.source!r}")
        return dt


# ---------------------------------------------------------------------- distributed


def serve(role: str, config_path: str) -> int:
    """A bench process: ``vision`` or ``central``, stepping on each arrival of its trigger input."""
    from forkpilot.bus import codec
    from forkpilot.bus import schema as s
    from forkpilot.bus.zenoh_bus import alive_key, topic_key
    from forkpilot.deploy.worker import ConfiguredZenohBus

    bus = ConfiguredZenohBus(VEHICLE, json.loads(Path(config_path).read_text()))
    done = threading.Event()
    if role == "vision":
        from forkpilot.vision.node import VisionNode

        core = VisionNode()
        pub = bus.publisher("vision/proposal")

        def on_frame(msg):
            pub.put(core.update(msg.t_ns, {"sensors/camera": msg})["vision/proposal"])

        bus.subscribe("sensors/camera", on_frame)
    else:
        core = _central()
        pub = bus.publisher("vehicle/actuator_command")

        def on_prop(msg):
            demand, odom = _context(msg.t_ns)
            pub.put(core.update(msg.t_ns, {"vision/proposal": msg, "safety/demand": demand, "vehicle/odometry": odom})["vehicle/actuator_command"])

        bus.subscribe("vision/proposal", on_prop)
    bus.token(role)
    bus.session.declare_subscriber(topic_key(VEHICLE, "_bench/stop"), lambda s_: done.set())
    done.wait(120.0)
    bus.close()
    return 0


def distributed_latencies(frames: list, locked: bool, warmup: int = 3) -> tuple[list[float], list[float]]:
    """Latencies [s] of each frame through the distributed chain and, interleaved frame by frame
    (so that both see the same machine load), through the in-process chain."""
    import zenoh

    from forkpilot.bus import codec
    from forkpilot.bus.zenoh_bus import free_port, topic_key
    from forkpilot.deploy.acl import make_bundle
    from forkpilot.deploy.worker import ConfiguredZenohBus, plain_config

    names = ["driver", "vision", "central"]
    eps = {n: f"tcp/127.0.0.1:{free_port()}" for n in names}
    tmp = Path(tempfile.mkdtemp(prefix="forkpilot-bench-"))
    bundle = None
    if locked:
        producers = {"sensors/camera": ["driver"], "vision/proposal": ["vision"], "vehicle/actuator_command": ["central"]}
        bundle = make_bundle(tmp / "sec", VEHICLE, producers, mode="usrpwd")

    def conf(n):
        if bundle is None:
            return plain_config([eps[n]], [e for m, e in eps.items() if m != n])
        # the locked-down topology of forkpilot launch: clients of an authenticating router
        if n == "driver":
            c = bundle.session_config(n, [eps[n]], [])
            c["mode"] = "router"
        else:
            c = bundle.session_config(n, [], [eps["driver"]])
            c["mode"] = "client"
        return c

    procs = []
    for role in ("vision", "central"):
        p = tmp / f"{role}.json"
        p.write_text(json.dumps(conf(role)))
        procs.append(subprocess.Popen([sys.executable, "-m", "forkpilot.deploy.bench", "serve", role, str(p)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    bus = ConfiguredZenohBus(VEHICLE, conf("driver"))
    arrived: dict[int, float] = {}
    sources: dict[int, str] = {}
    cond = threading.Condition()

    def on_cmd(msg):
        with cond:
            arrived.setdefault(msg.t_ns, time.perf_counter())
            sources.setdefault(msg.t_ns, msg.source)
            cond.notify_all()

    bus.subscribe("vehicle/actuator_command", on_cmd)
    pub = bus.publisher("sensors/camera")
    lat: list[float] = []
    lat_in: list[float] = []
    chain = InProcessChain()
    try:
        deadline = time.monotonic() + 30.0
        while set(bus.alive_nodes(timeout_s=0.5)) < {"vision", "central"} and time.monotonic() < deadline:
            time.sleep(0.1)
        # the subscriptions may still be propagating: resend the first frame until it comes back
        first = frames[0]
        while first.t_ns not in arrived and time.monotonic() < deadline:
            pub.put(first)
            with cond:
                cond.wait(0.2)
        if first.t_ns not in arrived:
            raise RuntimeError("the distributed chain never answered (bench processes did not come up)")
        chain.latency(first)
        for k, f in enumerate(frames[1:], start=1):
            t_in = chain.latency(f)
            t0 = time.perf_counter()
            pub.put(f)
            with cond:
                cond.wait_for(lambda: f.t_ns in arrived, timeout=5.0)
            if f.t_ns in arrived and k > warmup:
                lat.append(arrived[f.t_ns] - t0)
                lat_in.append(t_in)
                if not sources[f.t_ns].startswith("vision/proposal"):
                    raise RuntimeError(f"the central unit did not act on the vision proposal of frame {k}: source {sources[f.t_ns]!r}")
    finally:
        bus.session.put(topic_key(VEHICLE, "_bench/stop"), b"")
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        bus.close()
    return lat, lat_in


def run(quick: bool) -> list[BenchRow]:
    n = 25 if quick else 120
    frames = _frames(n)
    rows = []
    for locked in (False, True):
        dist, inproc = distributed_latencies(frames, locked)
        case = "camera->actuator, 3 processes over zenoh" + (", locked-down (usrpwd + ACL)" if locked else "")
        rows.append(
            BenchRow(
                stage="launch",
                case=case,
                median_s=median(dist),
                p99_s=percentile(dist, 99),
                baseline="same two cores in one process (interleaved)",
                baseline_median_s=median(inproc),
                goal="p50 and p99 reported; distributed p99 below one camera period (100 ms)",
                goal_met=percentile(dist, 99) < FRAME_PERIOD_NS / 1e9,
                extra={
                    "frames": len(dist),
                    "p50_ms": median(dist) * 1e3,
                    "p99_ms": percentile(dist, 99) * 1e3,
                    "in_process_p50_ms": median(inproc) * 1e3,
                    "in_process_p99_ms": percentile(inproc, 99) * 1e3,
                    "overhead_p50_ms": median([d - i for d, i in zip(dist, inproc)]) * 1e3,
                },
            )
        )
    return rows


if __name__ == "__main__":
    if len(sys.argv) >= 4 and sys.argv[1] == "serve":
        sys.exit(serve(sys.argv[2], sys.argv[3]))
    print("usage: python -m forkpilot.deploy.bench serve ROLE CONFIG", file=sys.stderr)
    sys.exit(2)
