"""``forkpilot bench sonar``: a whole 20-channel sweep and one HAM reading, each against a baseline
measured in the same run on the same data."""

from __future__ import annotations

import math

import numpy as np

from forkpilot.benchkit import BenchRow, median, percentile, time_call


def _sweep(rng: np.random.Generator):
    from forkpilot.bus import schema as s
    from forkpilot.sonar import corridor as cw
    from forkpilot.sonar.config import default_config
    from forkpilot.sonar.node import SonarPipeline
    from forkpilot.sonar.signal import speed_of_sound_mps, synthesize_sweep
    from forkpilot.vehicle.spec import default_spec

    cfg = default_config()
    spec = default_spec()
    pipe = SonarPipeline(spec, cfg)
    world = cw.default_corridor()
    pose = (5.0, 0.3, 0.35)
    arr = cw.sweep_arrivals(world, pose, spec, speed_of_sound_mps(20.0))
    x = synthesize_sweep(arr, pipe.n_channels, 0.03, rng, cfg.signal)
    return cfg, pipe, x, s.Pose2D(*pose)


def run(quick: bool) -> list[BenchRow]:
    import scipy.signal as ss

    from forkpilot.sonar.echoes import processor_for
    from forkpilot.sonar.signal import echo_template

    rng = np.random.default_rng(0)
    repeat = 5 if quick else 15
    cfg, pipe, x, pose = _sweep(rng)
    proc = processor_for(cfg.signal, cfg.processing, x.shape[1])
    templates = [echo_template(c, cfg.signal) for c in proc.codes]

    def ours():
        return proc.process(x, min_tof_s=0.00175, codes_per_channel=pipe.codes_per_channel)

    def baseline():
        # the textbook way: one real FFT convolution per channel and code, then the analytic
        # envelope by scipy's Hilbert transform (no detection at all)
        out = []
        for t in templates:
            y = ss.fftconvolve(x, t[None, ::-1].astype(np.float32), mode="full", axes=-1)
            out.append(np.abs(ss.hilbert(y, axis=-1)))
        return out

    ts = time_call(ours, repeat=repeat)
    tb = time_call(baseline, repeat=max(3, repeat // 3))
    m, mb = median(ts), median(tb)
    rows = [
        BenchRow(
            stage="sonar",
            case=f"sweep {x.shape[0]} ch × {x.shape[1] / cfg.signal.fs_hz * 1e3:.0f} ms ({len(proc.codes)}-code bank + detection + sub-sample TOF)",
            median_s=m,
            p99_s=percentile(ts, 99),
            baseline=f"scipy fftconvolve + hilbert, {len(proc.codes)} codes, envelope only",
            baseline_median_s=mb,
            goal="<= 3 ms and >= 3x faster than the baseline",
            goal_met=bool(m <= 3e-3 and mb / m >= 3.0),
            extra={"echoes": len(ours())},
        )
    ]

    # one HAM reading: an end at 3 m with a listening angle, full + vacant zones
    g = pipe.grid
    pipe.templates.build_all()
    state = {"k": 0}
    headings = np.radians(np.arange(0.0, 360.0, 7.0))

    def ham_ours():
        k = state["k"] = (state["k"] + 1) % len(headings)
        g.update_end(0.525, 0.525, float(headings[k]), 3.0, math.radians(4.0), "edge")

    def ham_direct():
        k = state["k"] = (state["k"] + 1) % len(headings)
        g.update_end_direct(0.525, 0.525, float(headings[k]), 3.0, math.radians(4.0), "edge")

    th = time_call(ham_ours, repeat=repeat)
    td = time_call(ham_direct, repeat=max(3, repeat // 3))
    m, mb = median(th), median(td)
    rows.append(
        BenchRow(
            stage="sonar",
            case="HAM reading (one end at 3 m, full + vacant zones, octant templates)",
            median_s=m,
            p99_s=percentile(th, 99),
            baseline="f evaluated for every cell of the beam's bounding square",
            baseline_median_s=mb,
            goal="<= 50 µs and >= 10x faster than direct evaluation",
            goal_met=bool(m <= 50e-6 and mb / m >= 10.0),
            extra={"template_cells": int(pipe.templates.base(0).rho.size)},
        )
    )

    def table2():
        det = ours()
        return pipe.sensor.readings(det, 343.2, pipe.n_sensors)

    # the node as the truck runs it: a float16 sweep off the bus (the simulator's wire format)
    # through the whole chain, map and proposal included, at 10 sweeps per second
    from forkpilot.bus import schema as sch
    from forkpilot.sonar.node import SonarNode

    x16 = x.astype(np.float16)
    node = SonarNode()
    odo = sch.Odometry(t_ns=0, pose=pose, speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0)
    msg = sch.SonarSweep(t_ns=0, waveforms=sch.Array.from_numpy(x16), fs_hz=cfg.signal.fs_hz, emitters=(0, 3), pose=pose)
    tick = {"t": 0}

    def node_update():
        tick["t"] += 100_000_000
        return node.update(tick["t"], {"sensors/sonar": [msg], "vehicle/odometry": odo})

    def node_numpy_widening():
        # the same chain with numpy's element-wise float16 -> float32 (the previous conversion)
        return pipe.process(np.asarray(x16, dtype=np.float32), cfg.signal.fs_hz, 20.0, pose)

    node_update()
    tn = time_call(node_update, repeat=repeat)
    tw = time_call(node_numpy_widening, repeat=repeat)
    rows.append(
        BenchRow(
            stage="sonar",
            case="node update: float16 sweep -> echoes, Table 2, HAM, grid, proposal",
            median_s=median(tn),
            p99_s=percentile(tn, 99),
            baseline="sweep widened by numpy, echo processing + Table 2 + HAM (no messages)",
            baseline_median_s=median(tw),
            goal="<= 0.8 ms (0.008 s per simulated s at 10 sweeps/s)",
            goal_met=bool(median(tn) <= 0.8e-3),
        )
    )

    tt = time_call(lambda: pipe.sensor.readings(proc.process(x, min_tof_s=0.00175, codes_per_channel=pipe.codes_per_channel), 343.2, pipe.n_sensors), repeat=repeat)
    rows.append(BenchRow(stage="sonar", case="sweep + Table 2 readings of the five sensors", median_s=median(tt), p99_s=percentile(tt, 99), extra={"readings": len(table2())}))
    return rows
