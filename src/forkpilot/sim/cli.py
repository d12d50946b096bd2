"""``forkpilot scenarios`` and ``forkpilot sim ...``: list the worlds, render what each sensor sees."""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer

app = typer.Typer(help="The simulator: render sensor views of a scenario.", no_args_is_help=True)

ScenarioOpt = typer.Option("campus", "--scenario", help="Built-in name (see 'forkpilot scenarios'), random:<seed>, or a YAML file.")
PoseOpt = typer.Option(None, "--pose", help="Truck pose X,Y,THETA in the world frame [m, m, rad] (default: the scenario's start).")


def _pose(world, text: str | None):
    from forkpilot.bus.schema import Pose2D
    from forkpilot.errors import InputError
    from forkpilot.sim.nodes import start_pose

    if text is None:
        return start_pose(world)
    parts = text.split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"--pose must be X,Y,THETA (three numbers separated by commas), got {text!r}") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise InputError(f"--pose must be X,Y,THETA (three finite numbers), got {text!r}")
    return Pose2D(*vals)


def _world(name: str):
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.sim.world import World

    return World(load_scenario(name))


def _check_out(out: Path) -> None:
    from forkpilot.errors import InputError

    if out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise InputError(f"--out {out}: use a .png or .jpg file name")
    if not out.parent.exists():
        raise InputError(f"--out {out}: directory {out.parent} does not exist")


def sonar_figure(waveforms, fs_hz: float, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    n_ch, n = waveforms.shape
    t_ms = np.arange(n) / fs_hz * 1e3
    fig, ax = plt.subplots(figsize=(8, 6), dpi=100)
    # scale on the echoes (after the emitters' ringing), let the ringing clip
    late = waveforms[:, int(0.003 * fs_hz) :]
    scale = float(np.abs(late).max()) if late.size and np.abs(late).max() > 0 else 1.0
    for ch in range(n_ch):
        ax.plot(t_ms, ch + 0.45 * np.clip(waveforms[ch] / scale, -1.5, 1.5), lw=0.4, color="k" if ch % 4 in (0, 3) else "tab:blue")
    ax.set_yticks(range(n_ch), [f"S{ch // 4 + 1}R{ch % 4 + 1}" for ch in range(n_ch)], fontsize=6)
    ax.set_xlabel("time since emission [ms]")
    ax.set_title(title, fontsize=9)
    ax.set_xlim(0, t_ms[-1])
    fig.tight_layout()
    return fig


@app.command("render")
def render(
    scenario: str = ScenarioOpt,
    pose: str = PoseOpt,
    sensor: str = typer.Option("camera", "--sensor", help="camera | ir | sonar."),
    out: Path = typer.Option(..., "--out", help="Output PNG (image for camera/ir, waveform plot for sonar)."),
    time_s: float = typer.Option(0.0, "--time", help="Scenario time [s] (clouds, moving obstacles)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sensor noise."),
    overlay: bool = typer.Option(False, "--overlay", help="Camera: draw the true verge (red) and the horizon (yellow)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON summary."),
) -> None:
    """Render one sensor's view of a scenario at a pose."""
    import cv2
    import numpy as np

    from forkpilot.errors import InputError

    if sensor not in ("camera", "ir", "sonar"):
        raise InputError(f"--sensor must be camera, ir or sonar, got {sensor!r}")
    if not math.isfinite(time_s) or time_s < 0:
        raise InputError(f"--time must be a finite number >= 0, got {time_s}")
    _check_out(out)
    world = _world(scenario)
    p = _pose(world, pose)
    rng = np.random.default_rng(seed)
    summary: dict = {"scenario": world.scenario.name, "sensor": sensor, "pose": [p.x_m, p.y_m, p.theta_rad], "out": str(out)}
    if sensor == "camera":
        from forkpilot.sim.camera import render_camera, verge_in_image
        from forkpilot.vehicle.mounts import horizon_row
        from forkpilot.vehicle.spec import default_spec

        img = render_camera(world, p, time_s, rng)
        if overlay:
            img = img.copy()
            rows, cols = verge_in_image(world, p)
            for r, c in zip(rows, cols):
                if np.isfinite(c) and 0 <= c < img.shape[1]:
                    img[int(r), int(round(c))] = (255, 0, 0)
            hr = int(round(horizon_row(default_spec().sensors.camera)))
            if 0 <= hr < img.shape[0]:
                img[hr, ::4] = (255, 255, 0)
        cv2.imwrite(str(out), img[:, :, ::-1])
        summary["shape"] = list(img.shape)
    elif sensor == "ir":
        from forkpilot.sim.ir import render_ir

        img, st = render_ir(world, p, time_s, rng, truth=True)
        cv2.imwrite(str(out), img)
        summary["shape"] = list(img.shape)
        summary["stripe_columns"] = int(len(np.unique(st["cols"])))
    else:
        from forkpilot.sim.ultrasonic import SweepSynthesizer, sonar_arrivals
        from forkpilot.sonar import signal as sig

        arr = sonar_arrivals(world, p, time_s)
        n_ch = len(sig.transducer_poses())
        syn = SweepSynthesizer(n_ch, world.config.sonar.duration_s)
        wf = syn.synthesize(arr, rng)
        fig = sonar_figure(wf, syn.cfg.fs_hz, f"{world.scenario.name}: sonar sweep at ({p.x_m:.1f}, {p.y_m:.1f}, {p.theta_rad:.2f})")
        fig.savefig(out)
        summary["arrivals"] = len(arr)
        summary["shape"] = list(wf.shape)
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        typer.echo(f"wrote {out}")


def top_view(ax, world, pose, t_s: float, half_m: float = 25.0) -> None:
    """World around the truck from above: road surface, obstacles, lane, truck footprint."""
    import numpy as np

    from forkpilot.sim.truck import TruckModel
    from forkpilot.vehicle.spec import default_spec

    x0, y0 = pose.x_m - half_m, pose.y_m - half_m
    n = 300
    xs = np.linspace(x0, x0 + 2 * half_m, n)
    ys = np.linspace(y0, y0 + 2 * half_m, n)
    gx, gy = np.meshgrid(xs, ys)
    mat, lit, tex = world.ground_layers(gx.ravel(), gy.ravel())
    rgb = world.material_rgb[mat] * tex[:, None] * (0.4 + 0.6 * lit[:, None])
    rgb = np.clip(rgb / np.percentile(rgb, 99) * 0.9, 0, 1).reshape(n, n, 3)
    ax.imshow(rgb, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]))
    lane = world.lane.polyline(0.5)
    ax.plot(lane[:, 0], lane[:, 1], "w--", lw=0.8, label="lane centre (reference)")
    for poly in world.obstacle_polygons(t_s):
        ax.fill(poly[:, 0], poly[:, 1], color="tab:red", alpha=0.8)
    spec = default_spec()
    tm = TruckModel(spec, world.config.truck, pose, np.random.default_rng(0))
    fp = tm.footprint_world()
    ax.fill(fp[:, 0], fp[:, 1], color="yellow", alpha=0.9, label="truck")
    ax.set_xlim(xs[0], xs[-1])
    ax.set_ylim(ys[0], ys[-1])
    ax.set_aspect("equal")
    ax.legend(loc="lower left", fontsize=6)
    ax.set_title("top view (world frame) [m]", fontsize=9)


@app.command("contact-sheet")
def contact_sheet(
    scenario: str = ScenarioOpt,
    pose: str = PoseOpt,
    out: Path = typer.Option(Path("docs/img/sim_contact_sheet.png"), "--out", help="Output PNG."),
    time_s: float = typer.Option(0.0, "--time", help="Scenario time [s]."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sensor noise."),
    s_m: float = typer.Option(None, "--s", help="Place the truck on the lane centre at this arc length [m] instead of --pose."),
) -> None:
    """One figure of what each sensor sees: camera, its P pre-processing, IR stripe, sonar, top view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from forkpilot.bus.schema import Pose2D
    from forkpilot.errors import InputError
    from forkpilot.sim.camera import preprocess_p, render_camera, verge_in_image
    from forkpilot.sim.ir import render_ir
    from forkpilot.sim.ultrasonic import SweepSynthesizer, sonar_arrivals
    from forkpilot.sonar import signal as sig

    _check_out(out)
    world = _world(scenario)
    if s_m is not None:
        if not math.isfinite(s_m):
            raise InputError("--s must be finite")
        x, y, h = world.lane.point_at(s_m)
        p = Pose2D(x, y, h)
    else:
        p = _pose(world, pose)
    rng = np.random.default_rng(seed)
    cam = render_camera(world, p, time_s, rng)
    ir, st = render_ir(world, p, time_s, rng, truth=True)
    arr = sonar_arrivals(world, p, time_s)
    syn = SweepSynthesizer(len(sig.transducer_poses()), world.config.sonar.duration_s)
    wf = syn.synthesize(arr, rng)
    fig = plt.figure(figsize=(14, 8), dpi=100)
    gs = fig.add_gridspec(2, 3)
    ax = fig.add_subplot(gs[0, 0])
    ax.imshow(cam)
    rows, cols = verge_in_image(world, p)
    ax.plot(cols, rows, "r-", lw=0.8, label=f"true {world.verge_side} verge")
    ax.legend(loc="upper right", fontsize=6)
    ax.set_title("camera 320x240 (rgb8)", fontsize=9)
    ax = fig.add_subplot(gs[0, 1])
    ax.imshow(preprocess_p(cam), cmap="gray")
    ax.set_title("P = B/255 + B/(R+G+B)", fontsize=9)
    ax = fig.add_subplot(gs[0, 2])
    ax.imshow(ir, cmap="gray", vmin=0, vmax=255)
    ax.plot(st["cols"], st["rows"], ",", color="tab:red", alpha=0.5)
    ax.set_title("IR camera 640x480 behind the band-pass (true stripe red)", fontsize=9)
    ax = fig.add_subplot(gs[1, 0:2])
    t_ms = np.arange(wf.shape[1]) / syn.cfg.fs_hz * 1e3
    late = wf[:, int(0.003 * syn.cfg.fs_hz) :]
    scale = float(np.abs(late).max()) if late.size and np.abs(late).max() > 0 else 1.0
    for ch in range(wf.shape[0]):
        ax.plot(t_ms, ch + 0.45 * np.clip(wf[ch] / scale, -1.5, 1.5), lw=0.3, color="k" if ch % 4 in (0, 3) else "tab:blue")
    ax.set_yticks(range(wf.shape[0]), [f"S{c // 4 + 1}R{c % 4 + 1}" for c in range(wf.shape[0])], fontsize=5)
    ax.set_xlabel("time since emission [ms]", fontsize=8)
    ax.set_title(f"sonar sweep, 20 transducers ({len(arr)} echo paths)", fontsize=9)
    top_view(fig.add_subplot(gs[1, 2]), world, p, time_s)
    fig.suptitle(f"forkpilot sim: {world.scenario.name} at x={p.x_m:.1f} m, y={p.y_m:.1f} m, θ={p.theta_rad:.2f} rad, t={time_s:.1f} s", fontsize=11)
    fig.tight_layout()
    fig.savefig(out)
    typer.echo(f"wrote {out}")


@app.command("contrast")
def contrast(
    scenario: str = typer.Option("shadows", "--scenario", help="Scenario to render."),
    s_values: str = typer.Option("20,40,60", "--s", help="Arc lengths on the lane centre [m], comma-separated."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sensor noise."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Shadow-edge contrast on asphalt in RGB and in the paper's P, on rendered camera frames."""
    import numpy as np

    from forkpilot.bus.schema import Pose2D
    from forkpilot.errors import InputError
    from forkpilot.sim.camera import render_camera, shadow_edge_contrast

    try:
        ss = [float(v) for v in s_values.split(",")]
    except ValueError:
        raise InputError(f"--s must be numbers separated by commas, got {s_values!r}") from None
    world = _world(scenario)
    rows = []
    for s in ss:
        x, y, h = world.lane.point_at(s)
        img, lay = render_camera(world, Pose2D(x, y, h), 0.0, np.random.default_rng(seed), layers=True)
        c = shadow_edge_contrast(img, lay)
        rows.append({"s_m": s, **(c or {"rgb": None, "p": None})})
    if as_json:
        typer.echo(json.dumps({"scenario": world.scenario.name, "frames": rows}))
        return
    for r in rows:
        if r["rgb"] is None:
            typer.echo(f"s = {r['s_m']:.1f} m: no shadow edge on asphalt in view")
        else:
            typer.echo(f"s = {r['s_m']:.1f} m: contrast RGB {r['rgb']:.3f}, P {r['p']:.3f} (P/RGB {r['p'] / r['rgb']:.2f})")


def register(root: typer.Typer) -> None:
    @root.command("scenarios")
    def scenarios(as_json: bool = typer.Option(False, "--json", help="Print the list as one JSON document.")) -> None:
        """List the built-in scenarios (and the seeded random generator)."""
        from forkpilot.sim.scenario import BUILTIN, load_scenario

        rows = []
        for name in BUILTIN:
            sc = load_scenario(name)
            length = sum(s.length_m for s in sc.road.segments)
            rows.append(
                {
                    "name": name,
                    "description": sc.description,
                    "road_length_m": round(length, 1),
                    "road_width_m": sc.road.width_m,
                    "closed": sc.road.closed,
                    "obstacles": sum(1 for o in sc.obstacles if o.kind not in ("building", "wall")),
                    "sun_elevation_deg": sc.sun.elevation_deg,
                }
            )
        rows.append({"name": "random:<seed>", "description": "seeded random road of 300-450 m with bends, trees, patches and obstacles", "road_length_m": None, "road_width_m": None, "closed": False, "obstacles": None, "sun_elevation_deg": None})
        if as_json:
            typer.echo(json.dumps(rows))
            return
        from rich.console import Console
        from rich.table import Table

        t = Table(title="forkpilot scenarios")
        for col in ("name", "road [m]", "width [m]", "loop", "obstacles", "sun elev [deg]", "description"):
            t.add_column(col)
        for r in rows:
            t.add_row(
                r["name"],
                "-" if r["road_length_m"] is None else f"{r['road_length_m']:.0f}",
                "-" if r["road_width_m"] is None else f"{r['road_width_m']:.1f}",
                "yes" if r["closed"] else "no",
                "-" if r["obstacles"] is None else str(r["obstacles"]),
                "-" if r["sun_elevation_deg"] is None else f"{r['sun_elevation_deg']:.0f}",
                r["description"],
            )
        Console().print(t)

    root.add_typer(app, name="sim")
