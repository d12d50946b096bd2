"""``forkpilot launch``, ``forkpilot fault ...``, ``forkpilot drivers ...``, ``forkpilot security ...``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer

fault_app = typer.Typer(help="Named fault scenarios: list them, run them and check the truck's reaction.", no_args_is_help=True)
drivers_app = typer.Typer(help="Hardware drivers: OpenCV camera, CANopen traction and steering drives.", no_args_is_help=True)
security_app = typer.Typer(help="Locked-down bus: credentials and Zenoh access control for a graph.", no_args_is_help=True)


def _echo_json(obj) -> None:
    typer.echo(json.dumps(obj, default=_default, allow_nan=False))


def _default(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if hasattr(o, "__dict__"):
        return o.__dict__
    return str(o)


def _clean(obj):
    """JSON has no inf/nan: map them to null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


@fault_app.command("list")
def fault_list(as_json: bool = typer.Option(False, "--json", help="Print one JSON document.")) -> None:
    """The shipped fault scenarios, their faults and expected reactions."""
    from forkpilot.deploy.scenarios import get_scenario, scenario_names

    rows = []
    for name in scenario_names():
        sc = get_scenario(name)
        rows.append({"name": name, "graph": sc.graph, "duration_s": sc.duration_s, "description": sc.description, "faults": list(sc.faults), "expect": sc.expect.model_dump(exclude_none=True)})
    if as_json:
        _echo_json({"scenarios": rows})
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title="fault scenarios (forkpilot fault run NAME)")
    for c in ("name", "graph", "faults", "expected reaction"):
        t.add_column(c)
    for r in rows:
        t.add_row(r["name"], r["graph"], "; ".join(f"{f['kind']} {f['node'] if f['kind'] == 'kill' else ','.join(f.get('topics', []))}" for f in r["faults"]), ", ".join(f"{k}={v}" for k, v in r["expect"].items()))
    Console().print(t)


def _fmt_s(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f} s"


@fault_app.command("run")
def fault_run(
    names: list[str] = typer.Argument(None, help="Scenario names (default: every scenario whose graph is shipped)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the fault draws."),
    checks: bool = typer.Option(False, "--checks", help="Also list every check (default: only the failed ones)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Run scenarios on the local bus (simulated time) and check each expected reaction. Exit 1 if one fails.

    The table gives, per scenario: what was taken away (a killed node, an unplugged sensor), its
    period read from the graph, the first slow-down or stop demand, how many of those periods it
    took, when the truck stood still (from the fault's start) and when it was back to speed (from
    the fault's end)."""
    from forkpilot.deploy.scenarios import get_scenario, graph_path, run_scenario, scenario_names
    from forkpilot.errors import InputError

    chosen = list(names) if names else []
    for n in chosen:
        get_scenario(n)  # an unknown name fails before anything runs
    if not chosen:
        for n in scenario_names():
            try:
                graph_path(get_scenario(n).graph)
            except InputError:
                continue
            chosen.append(n)
    results = [run_scenario(n, seed=seed) for n in chosen]
    if as_json:
        _echo_json(_clean({"seed": seed, "passed": all(r.passed for r in results), "results": [r.to_dict() for r in results]}))
    else:
        from rich.console import Console
        from rich.table import Table

        console = Console(width=max(Console().width, 160))
        t = Table(title=f"fault scenarios, seed {seed} (simulated time)")
        for c in ("scenario", "node / fault", "period", "reaction", "periods to react", "stop after", "recovered after", "ok"):
            t.add_column(c)
        for r in results:
            o = r.outcome
            limit = get_scenario(r.name).expect.react_within_periods
            n = "-" if o.reaction_periods is None else f"{o.reaction_periods:.1f}" + ("" if limit is None else f" (<= {limit:g})")
            t.add_row(r.name, o.faulted, "-" if o.period_s is None else f"{o.period_s * 1e3:g} ms", o.reaction or "none", n, _fmt_s(o.stop_after_s), _fmt_s(o.recovered_after_s), "yes" if r.passed else "NO")
        console.print(t)
        rows = [(r.name, c) for r in results for c in r.checks if checks or not c.passed]
        if rows:
            ct = Table(title="checks" if checks else "failed checks")
            for c in ("scenario", "check", "value", "limit", "ok", "detail"):
                ct.add_column(c)
            for name, c in rows:
                ct.add_row(name, c.name, "-" if c.value is None else f"{c.value:.3f}", "-" if c.limit is None else f"{c.limit:g}", "yes" if c.passed else "NO", c.detail)
            console.print(ct)
    if not all(r.passed for r in results):
        raise typer.Exit(1)


@fault_app.command("apply")
def fault_apply(
    log: Path = typer.Argument(..., help="MCAP log written by forkpilot (forkpilot run --log, forkpilot bus demo --log)."),
    name: str = typer.Argument(..., help="Fault scenario whose faults to apply (forkpilot fault list)."),
    out: Path = typer.Option(..., "--out", help="Faulty log to write."),
    seed: int = typer.Option(0, "--seed", help="Seed of the fault draws."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Write the faulty version of a log; feed it through a node with forkpilot replay OUT --node NAME."""
    import numpy as np

    from forkpilot.deploy.faults import apply_to_log, fault_from_dict
    from forkpilot.deploy.scenarios import get_scenario
    from forkpilot.errors import InputError

    if not log.is_file():
        raise InputError(f"log {log} not found")
    if out.resolve() == log.resolve():
        raise InputError("--out must differ from the input log")
    sc = get_scenario(name)
    counts = apply_to_log(log, out, [fault_from_dict(f) for f in sc.faults], np.random.default_rng(seed))
    if as_json:
        _echo_json(counts)
    else:
        typer.echo(f"{counts['read']} messages read, {counts['written']} written ({counts['corrupted']} corrupted) to {out}: {'; '.join(counts['faults'])}")


@drivers_app.command("camera")
def drivers_camera(
    device: int = typer.Option(None, "--device", help="Camera device index (e.g. 0 for /dev/video0)."),
    video: Path = typer.Option(None, "--video", help="Video file to play as the camera."),
    frames: int = typer.Option(0, "--frames", help="Stop after this many periods (0: until the video ends)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Read the camera through the driver node and report what it would publish on sensors/camera."""
    from forkpilot.deploy.camera import CameraDriverNode, open_capture

    node = CameraDriverNode(open_capture(device=device, video=video))
    period = node.period_ns
    k = 0
    shape = None
    try:
        while frames <= 0 or k < frames:
            msg = node.update(k * period, {}).get("sensors/camera")
            k += 1
            if msg is None:
                continue  # a file slower than the node: no frame due this period
            if msg.valid:
                shape = list(msg.image.shape)
            elif frames <= 0:
                break  # end of the video
    finally:
        node.close()
    out = {
        "periods": k, "frames_ok": node.frames_ok, "failures": node.failures, "shape": shape, "encoding": "rgb8", "state": node.state,
        "timestamps": node.cfg.timestamps, "clock_offset_ms": None if node.clock_offset_ns is None else node.clock_offset_ns / 1e6,
        "max_stamp_lag_ms": node.max_lag_seen_ns / 1e6, "frames_skipped": getattr(node.source, "skipped", 0),
        "events": [e.__dict__ for e in node.log.events],
    }
    if as_json:
        _echo_json(out)
    else:
        typer.echo(f"{node.frames_ok} frames of {shape} rgb8 in {k} periods, {node.failures} failed reads, state {node.state}")


@drivers_app.command("canopen")
def drivers_canopen(
    channel: str = typer.Option("vcan0", "--channel", help="CAN channel (socketcan: can0/vcan0; virtual: any name)."),
    interface: str = typer.Option("socketcan", "--interface", help="python-can interface: socketcan, virtual, pcan, kvaser, ..."),
    duration: float = typer.Option(2.0, "--duration", help="How long to run the master, in seconds."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Bring the drives up (NMT start, CiA 402 enable) with a zero command and report their state.
    Exit 1 when a drive did not reach operation enabled."""
    import time

    import can

    from forkpilot.deploy.canopen import CanDriveNode
    from forkpilot.errors import InputError

    if not (0 < duration <= 3600):
        raise InputError(f"--duration must be in (0, 3600] s, got {duration}")
    try:
        bus = can.Bus(interface=interface, channel=channel)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise InputError(f"cannot open CAN interface {interface!r} channel {channel!r}: {exc}") from None
    node = CanDriveNode(bus)
    t0 = time.monotonic_ns()
    k = 0
    out = {}
    try:
        while True:
            target = t0 + k * node.period_ns
            now = time.monotonic_ns()
            if target - t0 > duration * 1e9:
                break
            if target > now:
                time.sleep((target - now) / 1e9)
            out = node.update(target - t0, {"vehicle/drive_command": None})
            k += 1
    finally:
        bus.shutdown()
    drives = {r: {"node_id": d.node_id, "nmt": d.nmt.name if d.nmt is not None else None, "state": d.state.value, "lost": d.lost, "position_count": d.position_count, "velocity_count_s": d.velocity_count_s, "configured": d.configured, "config_error": d.config_error, "identity": d.identity} for r, d in node.master.drives.items()}
    ok = bool(out.get("vehicle/wheel_state") and out["vehicle/wheel_state"].valid)
    res = {"ready": ok, "cycles": k, "drives": drives, "events": [e.__dict__ for e in node.log.events]}
    if as_json:
        _echo_json(res)
    else:
        for r, d in drives.items():
            ident = ", ".join(f"{k} 0x{v:08X}" for k, v in d["identity"].items() if k in ("vendor_id", "product_code", "serial"))
            extra = " (no heartbeat)" if d["lost"] else f" configuration failed: {d['config_error']}" if d["config_error"] else f" [{ident}]" if ident else ""
            typer.echo(f"{r}: node {d['node_id']} NMT {d['nmt']} {d['state']}{extra}")
    if not ok:
        raise typer.Exit(1)


@security_app.command("generate")
def security_generate(
    graph: Path = typer.Argument(..., help="Graph YAML whose producers define who may put what."),
    out: Path = typer.Option(..., "--out", help="Directory for credentials, ACL and per-node configs (created, mode 0700)."),
    mode: str = typer.Option("usrpwd", "--mode", help="usrpwd (user/password) or tls (mutual TLS, needs openssl)."),
    extra: list[str] = typer.Option([], "--extra", help="Extra principal (a recorder, a monitor); repeatable."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Write the locked-down bus of a graph: identities, the access_control block, one config per node."""
    from forkpilot.bus.graph import load_graph
    from forkpilot.deploy.acl import make_bundle, producers_of

    g = load_graph(graph)
    prod = producers_of(g)
    bundle = make_bundle(out, g.vehicle, prod, extra=list(extra) + ["launcher"], mode=mode)
    principals = sorted({p for ps in prod.values() for p in ps} | set(extra) | {"launcher"})
    paths = bundle.write_configs(principals, listen={}, connect={})
    (out / "access_control.json5").write_text(json.dumps(bundle.acl, indent=2))
    res = {"mode": mode, "directory": str(out), "principals": principals, "rules": len(bundle.acl["rules"]), "configs": [str(p) for p in paths]}
    if as_json:
        _echo_json(res)
    else:
        typer.echo(f"{len(principals)} principals, {res['rules']} deny rules, configs in {out} (fill in listen/connect endpoints)")


@security_app.command("check")
def security_check(
    config: Path = typer.Argument(..., help="A Zenoh session config (JSON5/YAML): a board's file from 'security generate' or your own."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Say whether a Zenoh session config keeps the bus locked down (scouting off, access control on,
    authenticated identities, credential files private). Exit 1 and name the keys when it does not."""
    from forkpilot.deploy.acl import check_session_config

    rep = check_session_config(config)
    if as_json:
        _echo_json(rep)
    else:
        typer.echo(f"{config}: mode {rep['mode']}, auth {rep['auth']}{' as ' + rep['user'] if rep['user'] else ''}, {rep['acl_rules']} ACL rules, endpoints {', '.join(rep['endpoints']) or 'none'}")
        typer.echo("locked down" if rep["locked_down"] else "NOT locked down:")
        for prob in rep["problems"]:
            typer.echo(f"  {prob}")
    if not rep["locked_down"]:
        raise typer.Exit(1)


def register(root: typer.Typer) -> None:
    from forkpilot.deploy.launch import launch_command

    root.command("launch")(launch_command)
    root.add_typer(fault_app, name="fault")
    root.add_typer(drivers_app, name="drivers")
    root.add_typer(security_app, name="security")
