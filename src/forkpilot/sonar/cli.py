"""``forkpilot sonar``: echoes of recorded waveforms, synthetic captures, the HAM map of a run, and
the evaluations behind the numbers in docs/sonar.md."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import typer

from forkpilot.errors import InputError

app = typer.Typer(help="Ultrasonic module of paper §5 (Barker-coded ranging, Table 2, HAM map).", no_args_is_help=True)


def _json(obj) -> str:
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(obj))


@app.command("echoes")
def echoes_cmd(
    file: Path = typer.Argument(..., help="Recorded waveform: CSV (time [s], sample; header allowed) or .npy (with --fs)."),
    fs: Optional[float] = typer.Option(None, "--fs", help="Sampling rate [Hz] (required for .npy and single-column CSV; checked against a time column)."),
    carrier: float = typer.Option(50000.0, "--carrier", help="Carrier frequency [Hz]."),
    code: str = typer.Option("barker13", "--code", help="barker13 (BPSK, 2 cycles per chip) or burst:N (N uncoded carrier cycles)."),
    temperature: float = typer.Option(20.0, "--temperature", help="Air temperature [°C] for the speed of sound."),
    as_json: bool = typer.Option(False, "--json", help="Print exactly one JSON document."),
) -> None:
    """Find the echoes (first ones, nearest first) in a recorded single-transducer waveform."""
    from forkpilot.sonar.recording import find_echoes, read_waveform, recording_config
    from forkpilot.sonar.signal import speed_of_sound_mps

    speed_of_sound_mps(temperature)  # validates the temperature before reading
    wave = read_waveform(file, fs)
    cfg = recording_config(wave.fs_hz, carrier, code)
    res = find_echoes(wave, cfg, temperature)
    if as_json:
        typer.echo(_json(res))
        return
    typer.echo(f"{file}: {wave.samples.size} samples at {wave.fs_hz:g} Hz, code {code} on {carrier:g} Hz")
    if not res["echoes"]:
        typer.echo(f"no echoes: {res['reason']}")
    for e in res["echoes"]:
        typer.echo(f"  tof {e['tof_s'] * 1e3:9.4f} ms   range {e['range_m']:8.4f} m   amplitude {e['amplitude']:.4g}")


@app.command("synth")
def synth_cmd(
    out: Path = typer.Argument(..., help="Output file: .csv (time, sample) or .npy."),
    ranges: str = typer.Option("1.0,2.5", "--ranges", help="Comma-separated reflector ranges [m]."),
    snr_db: float = typer.Option(30.0, "--snr-db", help="Post-filter SNR of each echo [dB]."),
    fs: float = typer.Option(500000.0, "--fs", help="Sampling rate [Hz]."),
    carrier: float = typer.Option(50000.0, "--carrier", help="Carrier [Hz]."),
    code: str = typer.Option("barker13", "--code", help="barker13 or burst:N."),
    duration_s: float = typer.Option(0.03, "--duration", help="Record length [s]."),
    dc: float = typer.Option(0.0, "--dc", help="DC offset added (in output units)."),
    counts: float = typer.Option(1.0, "--counts-per-unit", help="ADC scale: output units per unit of echo amplitude."),
    clip: Optional[float] = typer.Option(None, "--clip", help="Clip at dc ± this (ADC saturation)."),
    interferer: Optional[float] = typer.Option(None, "--interferer-hz", help="Add uncoded 8-cycle bursts at this carrier every 7 ms."),
    temperature: float = typer.Option(20.0, "--temperature", help="Air temperature [°C]."),
    seed: int = typer.Option(0, "--seed", help="Noise seed."),
) -> None:
    """Write a synthetic single-transducer capture (for trying ``sonar echoes``)."""
    import numpy as np

    from forkpilot.sonar.recording import synth_recording

    try:
        rs = [float(v) for v in ranges.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--ranges must be comma-separated numbers, got {ranges!r}") from None
    if duration_s <= 0 or duration_s > 1.0:
        raise InputError(f"--duration must be in (0, 1] s, got {duration_s}")
    x, cfg = synth_recording(rs, snr_db, fs, carrier, code, np.random.default_rng(seed), duration_s, temperature, dc, counts, clip, interferer)
    if out.suffix.lower() == ".npy":
        np.save(out, x)
    elif out.suffix.lower() == ".csv":
        t = np.arange(x.size) / fs
        np.savetxt(out, np.stack([t, x], axis=1), delimiter=",", header="time_s,sample", comments="", fmt=("%.9f", "%.6f"))
    else:
        raise InputError(f"{out}: output must end in .csv or .npy")
    typer.echo(f"wrote {out}: {x.size} samples at {fs:g} Hz, echoes at {', '.join(f'{r:g}' for r in rs)} m")


def _grid_from_log(path: Path):
    """(cells, origin_x, origin_y, resolution, source) from an MCAP log (its last sonar/grid, or the
    grid rebuilt by running the sonar node over its sweeps and odometry) or an .npz dump."""
    import numpy as np

    if path.suffix.lower() == ".npz":
        try:
            z = np.load(path)
            return z["cells"], float(z["origin_x_m"]), float(z["origin_y_m"]), float(z["resolution_m"]), "npz"
        except (KeyError, ValueError, OSError) as exc:
            raise InputError(f"{path}: not a sonar grid .npz (needs cells, origin_x_m, origin_y_m, resolution_m): {exc}") from None
    from forkpilot.bus.logread import iter_raw

    try:
        last_grid = None
        for rec in iter_raw(path, {"sonar/grid"}):
            last_grid = rec
        if last_grid is not None:
            g = last_grid.decode()
            return g.cells.to_numpy(), g.origin_x_m, g.origin_y_m, g.resolution_m, "sonar/grid"
        from forkpilot.sonar.node import SonarNode

        node = SonarNode()
        odom = None
        n = 0
        for rec in iter_raw(path, {"sensors/sonar", "vehicle/odometry"}):
            msg = rec.decode()
            if rec.topic == "vehicle/odometry":
                odom = msg
            else:
                node.update(msg.t_ns, {"sensors/sonar": [msg], "vehicle/odometry": odom})
                n += 1
    except InputError:
        raise
    except Exception as exc:  # a damaged or foreign file: one line, no traceback
        raise InputError(f"{path}: cannot read the log ({exc.__class__.__name__}: {exc})") from None
    if n == 0:
        raise InputError(f"{path}: the log holds neither sonar/grid nor sensors/sonar messages")
    g = node.pipeline.grid
    return g.cv, g.origin[0], g.origin[1], g.res, f"rebuilt from {n} sweeps"


def draw_grid(cells, origin_x: float, origin_y: float, res: float, out: Path, title: str, truth=None, crop: bool = True) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cv = np.asarray(cells, dtype=float)
    y0, y1, x0, x1 = 0, cv.shape[0], 0, cv.shape[1]
    if crop:
        seen = np.nonzero(np.abs(cv) > 1e-3)
        if seen[0].size:
            y0, y1 = max(0, seen[0].min() - 10), min(cv.shape[0], seen[0].max() + 11)
            x0, x1 = max(0, seen[1].min() - 10), min(cv.shape[1], seen[1].max() + 11)
    ext = (origin_x + x0 * res, origin_x + x1 * res, origin_y + y0 * res, origin_y + y1 * res)
    w = max(4.0, min(16.0, (ext[1] - ext[0]) / 1.5))
    h = max(3.0, min(12.0, (ext[3] - ext[2]) / 1.5 + 1.0))
    fig, ax = plt.subplots(figsize=(w, h))
    im = ax.imshow(cv[y0:y1, x0:x1], origin="lower", cmap="RdBu_r", vmin=-1, vmax=1, extent=ext, interpolation="nearest")
    if truth is not None:
        ax.contour(truth[y0:y1, x0:x1].astype(float), levels=[0.5], colors="k", linewidths=0.6, extent=ext)
    ax.set_xlabel("x [m] (world)")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label="CV (full > 0 > vacant)", shrink=0.8)
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=100)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot write {out}: {exc}") from None
    finally:
        plt.close(fig)


@app.command("map")
def map_cmd(
    log: Path = typer.Option(..., "--log", help="MCAP log of a run (or an .npz grid dump)."),
    out: Path = typer.Option(Path("map.png"), "--out", help="Image to write (.png)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document about the grid."),
) -> None:
    """Draw the HAM grid of a run (red full, blue vacant)."""
    import numpy as np

    if not log.is_file():
        raise InputError(f"{log}: no such file")
    cells, ox, oy, res, source = _grid_from_log(log)
    draw_grid(cells, ox, oy, res, out, f"HAM grid ({source})")
    cv = np.asarray(cells)
    info = {"out": str(out), "source": source, "shape": list(cv.shape), "resolution_m": res, "occupied_cells": int((cv > 0.1).sum()), "free_cells": int((cv < -0.1).sum())}
    typer.echo(_json(info) if as_json else f"wrote {out} ({source}; {info['occupied_cells']} full, {info['free_cells']} vacant cells)")


@app.command("corridor")
def corridor_cmd(
    out: Optional[Path] = typer.Option(None, "--out", help="Also draw the map with the true outlines."),
    npz: Optional[Path] = typer.Option(None, "--npz", help="Also dump the grid (.npz: cells, origin_x_m, origin_y_m, resolution_m) for `sonar map --log`."),
    step_m: float = typer.Option(0.1, "--step-m", help="Distance between sweeps [m]."),
    seed: int = typer.Option(1, "--seed", help="Noise seed."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Drive the simulated corridor with boxes and score the HAM map against the true occupancy."""
    import numpy as np

    from forkpilot.sonar.evaluate import corridor_run

    if not 0.01 <= step_m <= 2.0:
        raise InputError(f"--step-m must be within 0.01..2 m, got {step_m}")
    pipe, world, metrics = corridor_run(np.random.default_rng(seed), step_m=step_m)
    g = pipe.grid
    if out is not None:
        draw_grid(g.cv, g.origin[0], g.origin[1], g.res, out, "HAM map of the corridor (black: true outlines)", world.truth(g.nx, g.ny, g.origin, g.res))
        metrics["out"] = str(out)
    if npz is not None:
        g.save_npz(npz)
        metrics["npz"] = str(npz)
    if as_json:
        typer.echo(_json(metrics))
        return
    for k, v in metrics.items():
        typer.echo(f"{k}: {v}")


@app.command("eval")
def eval_cmd(
    trials: int = typer.Option(200, "--trials", help="Trials per SNR point and per reflector set."),
    seed: int = typer.Option(7, "--seed", help="Seed."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Range error against SNR, listening-angle error and wall/edge classification (simulated)."""
    import numpy as np

    from forkpilot.sonar import evaluate as ev
    from forkpilot.vehicle.spec import default_spec

    if not 10 <= trials <= 100000:
        raise InputError(f"--trials must be within 10..100000, got {trials}")
    rng = np.random.default_rng(seed)
    curve = ev.ranging_curve([10, 14, 17, 20, 25, 30, 40], rng, trials)
    tr = ev.single_sensor_trials(rng, trials, 20.0)
    d = default_spec().sensors.sonar.transducer_spacing_m
    res = {"range_vs_snr": curve, "angle_20db": ev.angle_stats(tr, d), "classification_20db": ev.classification_rate(tr)}
    if as_json:
        typer.echo(_json(res))
        return
    typer.echo("post-filter SNR [dB]  detected  bias [mm]  std [mm]")
    for r in curve:
        typer.echo(f"{r['snr_db']:>20.0f}  {r['detected']:8.3f}  {r['bias_mm']:9.4f}  {r['std_mm']:8.4f}")
    a = res["angle_20db"]
    typer.echo(f"angle (20 dB weakest echo): bias {a['bias_deg']:.3f}°, std {a['std_deg']:.3f}°, max |err| {a['max_abs_deg']:.3f}° over {a['n']}")
    c = res["classification_20db"]
    typer.echo(f"wall correct {c['wall']['correct']:.3f}, edge correct {c['edge']['correct']:.3f}, overall {c['overall']:.3f}")


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="sonar")
