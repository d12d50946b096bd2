"""``forkpilot bench run``: the whole truck on the local bus, every sensor simulated, against the
simulator alone, in wall-clock seconds per simulated second; plus each guidance core's update."""

from __future__ import annotations

import time

from forkpilot.benchkit import BenchRow, median, percentile, time_call


def _timed_nodes(nodes, clock: dict):
    """Wrap every node's update to add its wall time to ``clock[name]``."""
    for node in nodes:
        inner = node.update
        name = node.name

        def timed(t_ns, inputs, _inner=inner, _name=name):
            t0 = time.perf_counter()
            out = _inner(t_ns, inputs)
            clock[_name] = clock.get(_name, 0.0) + time.perf_counter() - t0
            return out

        node.update = timed
    return nodes


def whole_stack(duration_s: float, scenario: str = "campus") -> tuple[float, float, dict]:
    """Wall and process-CPU seconds per simulated second of the whole truck graph, and the wall
    share per node. CPU above wall means threads beside the bus loop (OpenCV's, BLAS's) took a
    second core."""
    from forkpilot.bus.graph import build_nodes, graph_from_text
    from forkpilot.bus.local import LocalBus
    from forkpilot.guidance.run import RunOptions, build_graph_text, mission_for
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.vehicle.spec import default_spec

    opts = RunOptions(scenario=scenario)
    mission = mission_for(load_scenario(scenario), default_spec())
    nodes = build_nodes(graph_from_text(build_graph_text(opts, mission)))
    clock: dict = {}
    bus = LocalBus(_timed_nodes(nodes, clock))
    bus.run(int(1e9))  # warm-up: first frames, caches
    clock.clear()
    t0, c0 = time.perf_counter(), time.process_time()
    bus.run(int((1.0 + duration_s) * 1e9))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall / duration_s, cpu / duration_s, {k: round(v / duration_s, 5) for k, v in sorted(clock.items(), key=lambda kv: -kv[1])}


def simulator_alone(duration_s: float, scenario: str = "campus") -> float:
    from forkpilot.bus.local import LocalBus
    from forkpilot.sim.nodes import SimulatorNode

    bus = LocalBus([SimulatorNode(scenario=scenario, seed=0)])
    bus.run(int(1e9))
    t0 = time.perf_counter()
    bus.run(int((1.0 + duration_s) * 1e9))
    return (time.perf_counter() - t0) / duration_s


def _core_rows(quick: bool) -> list[BenchRow]:
    import numpy as np

    from forkpilot.bus import schema as s
    from forkpilot.guidance.central import CentralUnitNode
    from forkpilot.guidance.path import PathGenerationNode
    from forkpilot.guidance.safety import SafetyNode
    from forkpilot.guidance.tracking import PathTrackingNode

    rows = []
    rep = 5 if quick else 15
    t = 1_000_000_000
    od = s.Odometry(t_ns=t, pose=s.Pose2D(0.0, 0.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0)
    prop = s.CommandProposal(t_ns=t, source="x", preeminence=20, curvature_1pm=0.05, speed_mps=1.0, expiry_ns=t + 10**9)
    cu = CentralUnitNode()
    inp = {"guidance/proposal": prop, "vision/proposal": prop, "safety/demand": s.SafetyDemand(t_ns=t, level="clear", speed_limit_mps=2.0), "vehicle/odometry": od}
    smp = time_call(lambda: cu.update(t, inp), repeat=rep)
    rows.append(BenchRow("run", "central unit update", median(smp), p99_s=percentile(smp, 99), goal="<= 1 ms (50 Hz)", goal_met=median(smp) <= 1e-3))
    sf = SafetyNode()
    echoes = s.Echoes(t_ns=t, echoes=tuple(s.Echo(channel=c, tof_s=0.01, range_m=1.5 + 0.1 * c, amplitude=1.0) for c in range(20)))
    box = s.Polygon(xs=(3.0, 3.5, 3.5, 3.0), ys=(-0.3, -0.3, 0.3, 0.3))
    sin = {"vehicle/odometry": od, "sonar/echoes": echoes, "ir/obstacles": s.VirtualObstacles(t_ns=t, obstacles=(box,))}
    smp = time_call(lambda: sf.update(t, sin), repeat=rep)
    rows.append(BenchRow("run", "safety update (20 echoes, 1 IR obstacle)", median(smp), p99_s=percentile(smp, 99), goal="<= 1 ms (50 Hz)", goal_met=median(smp) <= 1e-3))
    gen = PathGenerationNode()
    xs = np.arange(4.0, 9.0, 2.0)
    for k in range(30):  # fill the verge memory as a drive along a straight would
        tk = k * 100_000_000
        o = s.Odometry(t_ns=tk, pose=s.Pose2D(0.1 * k, 0.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.1 * k)
        v = s.VergeEstimate(t_ns=tk, side="right", confidence=0.9, lookahead_m=tuple(xs), lateral_m=(-1.4,) * 3, heading_rad=(0.0,) * 3)
        gen.update(tk, {"vision/verge": v, "vehicle/odometry": [o], "ir/obstacles": None, "sonar/grid": None})
    tq = 3_000_000_000
    oq = s.Odometry(t_ns=tq, pose=s.Pose2D(3.0, 0.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=3.0)
    obox = s.VirtualObstacles(t_ns=tq, obstacles=(s.Polygon(xs=(4.0, 4.6, 4.6, 4.0), ys=(-0.2, -0.2, 0.4, 0.4)),))
    for label, obs in (("path generation update (clear road)", None), ("path generation update (skirting a box)", obox)):
        smp = time_call(lambda obs=obs: gen.update(tq, {"vision/verge": None, "vehicle/odometry": [oq], "ir/obstacles": obs, "sonar/grid": None}), repeat=rep)
        rows.append(BenchRow("run", label, median(smp), p99_s=percentile(smp, 99), goal="<= 5 ms (10 Hz)", goal_met=median(smp) <= 5e-3))
    path = s.PathMsg(t_ns=tq, xs=tuple(np.linspace(0, 8, 33)), ys=(0.0,) * 33, speeds_mps=(1.0,) * 33)
    for method in ("pure_pursuit", "stanley"):
        trk = PathTrackingNode(method=method)
        smp = time_call(lambda trk=trk: trk.update(tq, {"guidance/path": path, "vehicle/odometry": oq}), repeat=rep)
        rows.append(BenchRow("run", f"path tracking update ({method})", median(smp), p99_s=percentile(smp, 99), goal="<= 1 ms (20 Hz)", goal_met=median(smp) <= 1e-3))
    return rows


def run(quick: bool = False) -> list[BenchRow]:
    import cv2

    duration = 5.0 if quick else 20.0
    repeats = 1 if quick else 3
    whole, cpu, shares = [], [], {}
    # "On one core": OpenCV's own worker threads would add a second core to the figure.
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        for _ in range(repeats):
            w, c, shares = whole_stack(duration)
            whole.append(w)
            cpu.append(c)
        sim = [simulator_alone(duration) for _ in range(repeats)]
    finally:
        cv2.setNumThreads(threads)
    ours = median(whole)
    rows = [
        BenchRow(
            "run",
            f"whole truck, every sensor simulated (campus, {duration:.0f} s), wall s per simulated s",
            ours,
            baseline="simulator alone",
            baseline_median_s=median(sim),
            goal=">= 10x faster than real time (<= 0.1 s per simulated s)",
            goal_met=ours <= 0.1,
            extra={"real_time_factor": round(1.0 / ours, 2), "cpu_s_per_sim_s": round(median(cpu), 4), "simulator_alone_real_time_factor": round(1.0 / median(sim), 2), "wall_s_per_sim_s_by_node": shares},
        )
    ]
    rows.extend(_core_rows(quick))
    return rows
