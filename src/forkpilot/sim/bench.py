"""``forkpilot bench sim``: the cost of each sensor per frame and of the whole simulator.

Each row is timed against a baseline measured in the same run:

- camera frame: ours reads the ground from the baked albedo map (one perspective warp); the
  baseline is the same frame through the per-field path (lateral offset -> material -> texture
  lookups), the one the ground-truth layers use;
- IR frame: ours renders the sunlight background at 1/``background_scale``; the baseline renders
  it at full resolution;
- sonar sweep: echo geometry + our sweep synthesiser; the baseline synthesises the same arrivals
  with the sonar room's reference ``synthesize_sweep``;
- truck step: one 10 ms step with truth and the footprint collision check; no baseline;
All times are CPU time of this process (one core: OpenCV is set to one thread for the bench).

- whole simulator: CPU seconds per simulated second with every sensor at its rate (camera, IR,
  sonar 10 Hz, encoders 100 Hz), against real time (1 s per simulated second): the speedup is
  the factor faster than real time, goal >= 20x on one core (OpenCV limited to one thread).
"""

from __future__ import annotations

import time

import numpy as np

from forkpilot.benchkit import BenchRow, median, percentile


def time_call(fn, repeat: int = 15, min_batch_s: float = 2e-3) -> list[float]:
    """Like :func:`forkpilot.benchkit.time_call` but in CPU time of this process
    (``time.process_time``), so a machine shared with other jobs does not inflate the numbers;
    OpenCV runs single-threaded during the bench, so CPU time is one core's time."""
    fn()
    number = 1
    while True:
        t0 = time.process_time()
        for _ in range(number):
            fn()
        dt = time.process_time() - t0
        if dt >= min_batch_s or number >= 1 << 20:
            break
        number *= 2
    samples = [dt / number]
    for _ in range(repeat - 1):
        t0 = time.process_time()
        for _ in range(number):
            fn()
        samples.append((time.process_time() - t0) / number)
    return samples


def _poses(world, n: int):
    from forkpilot.bus.schema import Pose2D

    out = []
    for s in np.linspace(5.0, world.lane.length_m - 5.0, n):
        x, y, h = world.lane.point_at(float(s))
        out.append(Pose2D(x, y, h))
    return out


def run(quick: bool = False) -> list[BenchRow]:
    import cv2

    from forkpilot.bus import schema as s
    from forkpilot.sim.camera import ColourCamera
    from forkpilot.sim.config import default_config, with_overrides
    from forkpilot.sim.ir import IrCamera
    from forkpilot.sim.nodes import SimulatorNode
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.sim.ultrasonic import SweepSynthesizer, sonar_arrivals
    from forkpilot.sim.world import World
    from forkpilot.sonar import signal as sig

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    rows: list[BenchRow] = []
    repeat = 3 if quick else 9
    try:
        for name in ("campus", "obstacles"):
            world = World(load_scenario(name))
            world.albedo_maps
            poses = _poses(world, 6 if quick else 12)
            rng = np.random.default_rng(0)
            cam = ColourCamera(world)
            k = {"i": 0}

            def cam_fast():
                k["i"] += 1
                cam.render(poses[k["i"] % len(poses)], 0.0, rng)

            def cam_layers():
                k["i"] += 1
                cam.render(poses[k["i"] % len(poses)], 0.0, rng, layers=True)

            ours, base = time_call(cam_fast, repeat), time_call(cam_layers, repeat)
            rows.append(BenchRow("sim", f"camera frame 320x240 ({name})", median(ours), "per-field ground lookups", median(base), p99_s=percentile(ours, 99), goal="< 5 ms", goal_met=median(ours) < 5e-3))
            ir = IrCamera(world)
            ir_full = IrCamera(World(world.scenario, with_overrides(default_config(), ir={"background_scale": 1})))
            ir_full.world.albedo_maps

            def ir_ours():
                k["i"] += 1
                ir.render(poses[k["i"] % len(poses)], 0.0, rng)

            def ir_base():
                k["i"] += 1
                ir_full.render(poses[k["i"] % len(poses)], 0.0, rng)

            ours, base = time_call(ir_ours, repeat), time_call(ir_base, repeat)
            rows.append(BenchRow("sim", f"IR frame 640x480 ({name})", median(ours), "full-resolution background", median(base), p99_s=percentile(ours, 99), goal="< 3 ms", goal_met=median(ours) < 3e-3))
            n_ch = len(sig.transducer_poses())
            syn = SweepSynthesizer(n_ch, world.config.sonar.duration_s)
            arrivals = [sonar_arrivals(world, p, 0.0) for p in poses]

            def sonar_ours():
                k["i"] += 1
                p = poses[k["i"] % len(poses)]
                syn.synthesize(sonar_arrivals(world, p, 0.0), rng)

            def sonar_base():
                k["i"] += 1
                p = poses[k["i"] % len(poses)]
                sig.synthesize_sweep(sonar_arrivals(world, p, 0.0), n_ch, world.config.sonar.duration_s, rng)

            ours = time_call(sonar_ours, repeat)
            base = time_call(sonar_base, max(2, repeat // 3), min_batch_s=0.0)
            rows.append(
                BenchRow("sim", f"sonar sweep 20 ch ({name})", median(ours), "sonar.signal.synthesize_sweep", median(base), p99_s=percentile(ours, 99), goal="< 3 ms", goal_met=median(ours) < 3e-3, extra={"mean_arrivals": float(np.mean([len(a) for a in arrivals]))})
            )
        # the whole simulator at its rates
        seconds = 2.0 if quick else 6.0
        for name in ("campus", "obstacles"):
            node = SimulatorNode(name, seed=1)
            cmd = s.ActuatorCommand(t_ns=0, steer_rad=0.0, wheel_radps=10.0)
            steps = int(round(seconds / node.period_s))
            counts = {}
            t0, c0 = time.perf_counter(), time.process_time()
            for i in range(steps):
                out = node.update(i * node.period_ns, {"vehicle/drive_command": cmd})
                for topic in out:
                    counts[topic] = counts.get(topic, 0) + 1
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            per_sim_s = cpu / seconds
            rows.append(
                BenchRow(
                    "sim",
                    f"whole simulator, every sensor at its rate ({name}, {seconds:.0f} s simulated)",
                    per_sim_s,
                    "real time (1 s per simulated s)",
                    1.0,
                    goal=">= 20x faster than real time",
                    goal_met=1.0 / per_sim_s >= 20.0,
                    extra={"x_real_time_cpu": 1.0 / per_sim_s, "x_real_time_wall": seconds / wall, "messages": counts},
                )
            )
        truck_node = SimulatorNode("obstacles", seed=1, config=with_overrides(default_config(), rates={"camera": False, "ir": False, "sonar": False}))
        st = {"i": 0}

        def step():
            st["i"] += 1
            truck_node.update(st["i"] * 10_000_000, {"vehicle/drive_command": cmd})

        ours = time_call(step, repeat)
        rows.append(BenchRow("sim", "truck step + truth + collision (10 ms)", median(ours), p99_s=percentile(ours, 99), goal="< 0.1 ms", goal_met=median(ours) < 1e-4))
    finally:
        cv2.setNumThreads(threads)
    return rows
