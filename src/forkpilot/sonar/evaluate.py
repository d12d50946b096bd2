"""Scoring of the ultrasonic module on simulated signals with known truth.

- :func:`ranging_curve`: range bias and standard deviation against post-filter SNR (single echo,
  known TOF), the detection rate with it.
- :func:`angle_stats`: listening angle from the R1-R2 pair against truth.
- :func:`classification_rate`: wall / edge from Table 2 over 0.5-4 m and ±12°.
- :func:`corridor_run`: the whole chain (geometry → waveforms → echoes → Table 2 → HAM) along a
  weaving path through the corridor of :func:`~forkpilot.sonar.corridor.default_corridor`, the map
  scored against the ground-truth occupancy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.sonar import corridor as cw
from forkpilot.sonar.config import SonarConfig, default_config
from forkpilot.sonar.echoes import processor_for
from forkpilot.sonar.signal import EchoArrival, noise_rms_for_snr, speed_of_sound_mps, synthesize_sweep

RECORD_S = 0.03


def ranging_curve(snr_db_list, rng: np.random.Generator, trials: int = 100, config: SonarConfig | None = None, temperature_c: float = 20.0) -> list[dict]:
    """For each post-filter SNR [dB]: bias, std and RMS of the range error [mm] over ``trials``
    echoes at uniform ranges in 0.5-4 m (monostatic, R1 of a single sensor), and the detection rate."""
    cfg = config or default_config()
    sig = cfg.signal
    c = speed_of_sound_mps(temperature_c)
    n = int(round(RECORD_S * sig.fs_hz))
    proc = processor_for(sig, cfg.processing, n)
    rows = []
    for snr in snr_db_list:
        sigma = noise_rms_for_snr(snr, 1.0, 0, sig)
        errs = []
        for _ in range(trials):
            r = rng.uniform(0.5, 4.0)
            tof = 2 * r / c
            x = synthesize_sweep([EchoArrival(0, tof, 1.0)], 1, RECORD_S, rng, sig, noise_rms=sigma, ringing=False)
            det = proc.process(x, min_tof_s=2 * 0.3 / c, codes_per_channel=[(0,)])
            if len(det):
                j = int(np.argmin(np.abs(det.tof_s - tof)))
                e = (det.tof_s[j] - tof) * c / 2 * 1e3
                if abs(e) < 5.0:  # further than 5 mm is a different echo (a false alarm or a cycle slip)
                    errs.append(e)
        e = np.array(errs)
        rows.append(
            {
                "snr_db": float(snr),
                "detected": len(errs) / trials,
                "bias_mm": float(e.mean()) if e.size else math.nan,
                "std_mm": float(e.std(ddof=1)) if e.size > 1 else math.nan,
                "rms_mm": float(np.sqrt((e**2).mean())) if e.size else math.nan,
            }
        )
    return rows


def _single_sensor_spec(spec):
    sonar = spec.sensors.sonar.model_copy(update={"mounts": (spec.sensors.sonar.mounts[2].model_copy(update={"x_m": 0.0, "y_m": 0.0, "yaw_rad": 0.0}),)})
    return spec.model_copy(update={"sensors": spec.sensors.model_copy(update={"sonar": sonar})})


def _reflector_world(kind: str, range_m: float, angle_rad: float) -> cw.World:
    """An edge at (range, angle) from the sensor centre, or a long wall whose foot of perpendicular from
    the sensor centre is there (normal at ``angle_rad``)."""
    ca, sa = math.cos(angle_rad), math.sin(angle_rad)
    if kind == "edge":
        return cw.World((), ((range_m * ca, range_m * sa),))
    # a long plane whose foot of perpendicular from the sensor centre is at (range, angle)
    px, py = range_m * ca, range_m * sa
    tx, ty = -sa, ca
    return cw.World((cw.Segment(px - 5 * tx, py - 5 * ty, px + 5 * tx, py + 5 * ty),), ())


@dataclass
class SingleSensorTrial:
    kind: str
    range_m: float
    angle_rad: float
    got_kind: str
    theta_a_rad: float | None
    theta_b_rad: float | None
    r_a_m: float
    r_b_m: float


def single_sensor_trials(rng: np.random.Generator, n: int, snr_db: float = 20.0, config: SonarConfig | None = None, spec=None, kinds=("wall", "edge")) -> list[SingleSensorTrial]:
    """Random walls and edges at 0.5-4 m and ±12° in front of one sensor; the echoes keep their
    geometric ratios and the weakest of the eight (2 emitters × 4 receivers) is at ``snr_db``
    after the filter."""
    from forkpilot.sonar.node import SonarPipeline
    from forkpilot.vehicle.spec import default_spec

    cfg = config or default_config()
    spec1 = _single_sensor_spec(spec or default_spec())
    pipe = SonarPipeline(spec1, cfg)
    c = speed_of_sound_mps(20.0)
    sigma = noise_rms_for_snr(snr_db, 1.0, 0, cfg.signal)
    out = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        r = rng.uniform(0.5, 4.0)
        ang = math.radians(rng.uniform(-12.0, 12.0))
        world = _reflector_world(kind, r, ang)
        arr = cw.sweep_arrivals(world, (0.0, 0.0, 0.0), spec1, c)
        if len(arr) < 8:
            continue
        k = 1.0 / min(a.amplitude for a in arr)
        arr = [EchoArrival(a.channel, a.tof_s, a.amplitude * k, a.emitter) for a in arr]
        x = synthesize_sweep(arr, 4, RECORD_S, rng, cfg.signal, noise_rms=sigma)
        res = pipe.process(x, cfg.signal.fs_hz, 20.0, None, update_map=False)
        best = min(res.readings, key=lambda rd: abs(rd.nearest_m - r), default=None)
        if best is None:
            out.append(SingleSensorTrial(kind, r, ang, "missed", None, None, math.inf, math.inf))
            continue
        out.append(SingleSensorTrial(kind, r, ang, best.kind, best.a.theta_rad if best.a else None, best.b.theta_rad if best.b else None, best.r_a_m, best.r_b_m))
    return out


def angle_stats(trials: list[SingleSensorTrial], spacing_m: float) -> dict:
    """Errors of θ_A and θ_B [deg] against the true bearing of the reflector from A and B."""
    errs = []
    for t in trials:
        for theta, off in ((t.theta_a_rad, spacing_m), (t.theta_b_rad, -spacing_m)):
            if theta is None:
                continue
            if t.kind == "edge":
                px, py = t.range_m * math.cos(t.angle_rad), t.range_m * math.sin(t.angle_rad)
                truth = math.atan2(py - off, px)
            else:
                truth = t.angle_rad  # a wall's normal is the same from every point
            errs.append(math.degrees(theta - truth))
    e = np.array(errs)
    return {"n": int(e.size), "bias_deg": float(e.mean()) if e.size else math.nan, "std_deg": float(e.std(ddof=1)) if e.size > 1 else math.nan, "max_abs_deg": float(np.abs(e).max()) if e.size else math.nan}


def classification_rate(trials: list[SingleSensorTrial]) -> dict:
    out = {}
    for kind in ("wall", "edge"):
        ts = [t for t in trials if t.kind == kind]
        out[kind] = {"n": len(ts), "correct": sum(t.got_kind == kind for t in ts) / max(1, len(ts)), "unknown": sum(t.got_kind == "unknown" for t in ts) / max(1, len(ts))}
    ts = [t for t in trials]
    out["overall"] = sum(t.got_kind == t.kind for t in ts) / max(1, len(ts))
    return out


def corridor_run(rng: np.random.Generator, config: SonarConfig | None = None, spec=None, world: cw.World | None = None, step_m: float = 0.1, noise_rms: float | None = None, pipeline=None):
    """Drive the weaving path through the corridor, one sweep every ``step_m``, feeding the HAM grid
    with the true poses. Returns (pipeline, world, metrics)."""
    from forkpilot.sonar.node import SonarPipeline
    from forkpilot.vehicle.spec import default_spec

    cfg = config or default_config()
    spec = spec or default_spec()
    world = world or cw.default_corridor()
    pipe = pipeline or SonarPipeline(spec, cfg)
    c = speed_of_sound_mps(20.0)
    for x, y, th in cw.weaving_path(step_m=step_m):
        arr = cw.sweep_arrivals(world, (x, y, th), spec, c)
        wf = synthesize_sweep(arr, pipe.n_channels, RECORD_S, rng, cfg.signal, noise_rms=noise_rms)
        pipe.process(wf, cfg.signal.fs_hz, 20.0, s.Pose2D(float(x), float(y), float(th)))
    return pipe, world, score_map(pipe.grid, world)


def score_map(grid, world: cw.World) -> dict:
    """Accuracy of the map's occupied and free cells against the truth (observed cells only), how
    far occupied cells lie from true obstacles, and where each box was found."""
    from scipy.ndimage import binary_dilation, distance_transform_edt

    truth = world.truth(grid.nx, grid.ny, grid.origin, grid.res)
    occ, free = grid.occupied(), grid.free()
    near = binary_dilation(truth, iterations=1, structure=np.ones((3, 3), bool))  # within one cell
    dist_cells = distance_transform_edt(~truth)
    out = {
        "occupied_cells": int(occ.sum()),
        "free_cells": int(free.sum()),
        "occupied_correct_within_1_cell": float(near[occ].mean()) if occ.any() else math.nan,
        "occupied_correct_exact": float(truth[occ].mean()) if occ.any() else math.nan,
        "free_correct": float((~truth[free]).mean()) if free.any() else math.nan,
        "occupied_median_dist_cells": float(np.median(dist_cells[occ])) if occ.any() else math.nan,
    }
    boxes = []
    for x0, y0, x1, y1 in world.boxes:
        ix0, iy0 = grid.cell_of(x0, y0)
        ix1, iy1 = grid.cell_of(x1, y1)
        m = np.zeros_like(occ)
        m[max(0, iy0 - 1) : iy1 + 2, max(0, ix0 - 1) : ix1 + 2] = True
        hit = occ & m
        # occupied cells within 0.3 m of the box: how many sit on it (within one cell)
        r = int(round(0.3 / grid.res))
        around = np.zeros_like(occ)
        around[max(0, iy0 - r) : iy1 + r + 1, max(0, ix0 - r) : ix1 + r + 1] = True
        local = occ & around
        boxes.append(
            {
                "box": [x0, y0, x1, y1],
                "occupied_cells_on_box": int(hit.sum()),
                "occupied_within_0.3m": int(local.sum()),
                "of_those_within_1_cell": float(near[local].mean()) if local.any() else math.nan,
            }
        )
    out["boxes"] = boxes
    # wall lines: fraction of the true wall cells seen along the driven stretch marked occupied within a cell
    occ_near = binary_dilation(occ, iterations=1, structure=np.ones((3, 3), bool))
    seen = np.abs(grid.cv) > grid.cfg.occupied_threshold
    seen_near = binary_dilation(seen, iterations=2)
    wall_truth = truth & seen_near
    out["truth_cells_seen"] = int(wall_truth.sum())
    out["truth_seen_marked_within_1_cell"] = float(occ_near[wall_truth].mean()) if wall_truth.any() else math.nan
    return out
