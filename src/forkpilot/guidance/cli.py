"""``forkpilot run`` and ``forkpilot campaign``: the closed loop on the simulator, one run or many."""

from __future__ import annotations

import json
import math

import typer

TRACKERS = ("pure_pursuit", "stanley")


def _sensors(text: str) -> tuple[str, ...]:
    from forkpilot.errors import ConfigError
    from forkpilot.guidance.run import SENSORS

    items = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [x for x in items if x not in SENSORS]
    if bad or not items:
        raise ConfigError(f"--sensors: {bad[0] if bad else text!r} is not a sensor; give a comma list of {', '.join(SENSORS)}")
    return items


def _tracker(name: str | None) -> str | None:
    from forkpilot.errors import ConfigError

    if name is not None and name not in TRACKERS:
        raise ConfigError(f"--tracker must be one of {', '.join(TRACKERS)}, got {name!r}")
    return name


def reproduce_command(summary: dict) -> str:
    cmd = f"forkpilot run --scenario {summary['scenario']} --seed {summary['seed']}"
    if summary.get("speed_mps") is not None:
        cmd += f" --speed {summary['speed_mps']}"
    if summary.get("tracker"):
        cmd += f" --tracker {summary['tracker']}"
    if summary.get("duration_limit_s") is not None:
        cmd += f" --duration {summary['duration_limit_s']}"
    return cmd


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.3f}" if math.isfinite(v) else str(v)
    return str(v)


def _one_run(args: dict) -> dict:
    """Worker of ``campaign`` (module level so that a process pool can pickle it)."""
    from forkpilot.guidance.run import RunOptions, public, run

    try:
        out = public(run(RunOptions(**args)))
    except Exception as exc:  # one broken run must not sink the campaign: it is reported as such
        out = {"scenario": args["scenario"], "seed": args["seed"], "completed": False, "error": f"{type(exc).__name__}: {exc}"}
    out["speed_mps"] = args.get("speed_mps")
    out["tracker"] = args.get("tracker")
    out["duration_limit_s"] = args.get("duration_s")
    return out


def badness(r: dict) -> tuple:
    """Sort key, worst first: errors, collisions, left the road (furthest first), not completed,
    emergency stops, clearance, cross-track."""
    clr = r.get("min_clearance_m")
    return (
        0 if "error" in r else 1,
        -(r.get("collisions") or 0),
        -(r.get("off_road_m") or 0.0),
        1 if r.get("completed") else 0,
        -(r.get("emergency_stops") or 0),
        clr if clr is not None else math.inf,
        -(r.get("max_abs_cross_track_m") or 0.0),
    )


def register(root: typer.Typer) -> None:
    @root.command("run")
    def run_command(
        scenario: str = typer.Option("campus", "--scenario", help="Built-in scenario (campus, shadows, obstacles, narrow, dusk), random:<seed>, or a YAML file."),
        seed: int = typer.Option(0, "--seed", min=0, help="Seed of the simulator's noise."),
        speed: float = typer.Option(None, "--speed", help="Cruise speed in m/s (default: the guidance config's, 1.0)."),
        duration: float = typer.Option(None, "--duration", help="Simulated seconds (default: the route at two thirds of the cruise speed + 60 s; a completed run ends sooner)."),
        log: str = typer.Option(None, "--log", help="Write an MCAP log (opens in Foxglove); what it keeps: --log-topics."),
        log_topics: str = typer.Option(None, "--log-topics", help="Comma list of globs applied in order: PATTERN logs, !PATTERN drops, PATTERN@HZ thins (default: '*,!sensors/sonar,sonar/grid@0.5'; '*' logs everything)."),
        report: str = typer.Option(None, "--report", help="Folder for the report PNGs."),
        tracker: str = typer.Option(None, "--tracker", help="Path tracker: pure_pursuit or stanley (default: the config's)."),
        sensors: str = typer.Option("camera,sonar,ir", "--sensors", help="Sensors whose nodes run (camera is required)."),
        spec: str = typer.Option(None, "--spec", help="Vehicle spec YAML (default: the paper's truck)."),
        config: str = typer.Option(None, "--config", help="Guidance config YAML (default: the shipped guidance.yaml)."),
        as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
    ) -> None:
        """Drive the truck with every node on the local bus against the simulator, and score it."""
        from forkpilot.guidance.run import RunOptions, public, run

        opts = RunOptions(
            scenario=scenario, seed=seed, speed_mps=speed, duration_s=duration, log=log, report=report,
            sensors=_sensors(sensors), tracker=_tracker(tracker), spec=spec, config=config, log_topics=log_topics,
        )
        if as_json:
            out = public(run(opts))
            typer.echo(json.dumps(out))
            return
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
        from rich.table import Table

        console = Console(stderr=True)
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=console, transient=True) as bar:
            task = bar.add_task(f"run {scenario}", total=1.0, info="")

            def progress(t_s, dur_s, done_m, route_m):
                frac = min(1.0, max(done_m / route_m if route_m > 0 else 0.0, t_s / dur_s))
                bar.update(task, completed=frac, info=f"{done_m:6.1f} / {route_m:.0f} m  t={t_s:5.0f} s")

            out = run(opts, progress)
        pub = public(out)
        table = Table(title=f"forkpilot run: {scenario} (seed {seed})")
        table.add_column("metric")
        table.add_column("value", justify="right")
        for k, v in pub.items():
            if k in ("command_sources", "stop_causes", "sensors", "report_files"):
                v = ", ".join(f"{a}: {b}" for a, b in v.items()) if isinstance(v, dict) else ", ".join(map(str, v))
            table.add_row(k, _fmt(v))
        Console().print(table)
        if log:
            typer.echo(f"log: {log} (forkpilot log info {log}; opens in Foxglove)")
        for f in pub.get("report_files", []):
            typer.echo(f"report: {f}")

    @root.command("campaign")
    def campaign_command(
        scenarios: str = typer.Option("random", "--scenarios", help="Comma list of scenarios, or 'random' for N generated ones."),
        n: int = typer.Option(None, "--n", min=1, help="Runs per scenario (a list) or number of random scenarios (default 1 / 10)."),
        seed: int = typer.Option(0, "--seed", min=0, help="First seed; run i uses seed + i."),
        workers: int = typer.Option(2, "--workers", min=1, max=64, help="Parallel processes."),
        speed: float = typer.Option(None, "--speed", help="Cruise speed in m/s."),
        duration: float = typer.Option(None, "--duration", help="Simulated seconds per run (default: the route at two thirds of the cruise speed + 60 s)."),
        tracker: str = typer.Option(None, "--tracker", help="pure_pursuit or stanley."),
        worst: int = typer.Option(3, "--worst", min=0, help="How many worst runs to name."),
        as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
    ) -> None:
        """Many runs in parallel processes: one table, and the worst runs with the command that reproduces each."""
        from concurrent.futures import ProcessPoolExecutor, as_completed

        from forkpilot.errors import ConfigError

        _tracker(tracker)
        if scenarios.strip() == "random":
            count = n or 10
            jobs = [dict(scenario=f"random:{seed + i}", seed=seed + i) for i in range(count)]
        else:
            names = [x.strip() for x in scenarios.split(",") if x.strip()]
            if not names:
                raise ConfigError("--scenarios: give a comma list of scenario names or 'random'")
            from forkpilot.sim.scenario import load_scenario

            for name in names:
                load_scenario(name)  # refuse a bad name before starting any process
            count = n or 1
            jobs = [dict(scenario=name, seed=seed + i) for name in names for i in range(count)]
        for j in jobs:
            j.update(speed_mps=speed, duration_s=duration, tracker=tracker)
        results: list[dict] = []
        if as_json:
            progress = None
        else:
            from rich.console import Console
            from rich.progress import Progress

            progress = Progress(console=Console(stderr=True), transient=True)
        ctx = progress if progress is not None else _Null()
        with ctx:
            task = progress.add_task("campaign", total=len(jobs)) if progress is not None else None
            with ProcessPoolExecutor(max_workers=workers) as pool:
                futures = [pool.submit(_one_run, j) for j in jobs]
                for f in as_completed(futures):
                    results.append(f.result())
                    if progress is not None:
                        progress.advance(task)
        order = {(j["scenario"], j["seed"]): i for i, j in enumerate(jobs)}
        results.sort(key=lambda r: order.get((r["scenario"], r["seed"]), 0))
        ranked = sorted(results, key=badness)[:worst]
        worst_list = [{"command": reproduce_command(r), **{k: r.get(k) for k in ("scenario", "seed", "completed", "collisions", "min_clearance_m", "emergency_stops", "max_abs_cross_track_m", "off_road_m", "error")}} for r in ranked]
        ok = [r for r in results if "error" not in r]
        totals = {
            "runs": len(results),
            "errors": len(results) - len(ok),
            "completed": sum(1 for r in ok if r.get("completed")),
            "collisions": sum(r.get("collisions") or 0 for r in ok),
            "emergency_stops": sum(r.get("emergency_stops") or 0 for r in ok),
            "min_clearance_m": min((r["min_clearance_m"] for r in ok if r.get("min_clearance_m") is not None), default=None),
            "mean_abs_cross_track_m": (sum(r["mean_abs_cross_track_m"] for r in ok if r.get("mean_abs_cross_track_m") is not None) / max(1, sum(1 for r in ok if r.get("mean_abs_cross_track_m") is not None))) if ok else None,
            "max_abs_cross_track_m": max((r["max_abs_cross_track_m"] for r in ok if r.get("max_abs_cross_track_m") is not None), default=None),
            "left_the_road": sum(1 for r in ok if (r.get("off_road_m") or 0.0) > 0.0),
            "off_road_m": max((r.get("off_road_m") or 0.0 for r in ok), default=None),
        }
        if as_json:
            typer.echo(json.dumps({"runs": results, "totals": totals, "worst": worst_list}))
            return
        from rich.console import Console
        from rich.table import Table

        cols = ("scenario", "seed", "completed", "distance_m", "mean_abs_cross_track_m", "max_abs_cross_track_m", "off_road_m", "collisions", "min_clearance_m", "emergency_stops", "stops", "real_time_factor")
        table = Table(title=f"forkpilot campaign: {len(results)} runs")
        for c in cols:
            table.add_column(c.replace("_", " "))
        for r in results:
            table.add_row(*(_fmt(r.get(c)) if "error" not in r or c in ("scenario", "seed") else ("error" if c == "completed" else "-") for c in cols))
        con = Console()
        con.print(table)
        con.print("totals: " + ", ".join(f"{k} {_fmt(v)}" for k, v in totals.items()))
        if worst_list:
            con.print("worst runs (reproduce with):")
            for w in worst_list:
                extra = f"  [{w['error']}]" if w.get("error") else ""
                con.print(f"  {w['command']}{extra}")


class _Null:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False
