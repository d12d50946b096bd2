"""Commands of the bus room: ``graph``, ``node``, ``log``, ``replay`` and ``bus``."""

from __future__ import annotations

import json
import math
from typing import Optional

import typer

from forkpilot.errors import ConfigError, InputError

graph_app = typer.Typer(help="Graph files: which nodes run and what they read and write.", no_args_is_help=True)
log_app = typer.Typer(help="MCAP logs written by the recorder.", no_args_is_help=True)
bus_app = typer.Typer(help="The bus itself: demo, round trips, topics.", no_args_is_help=True)


def _echo_json(obj) -> None:
    typer.echo(json.dumps(obj, indent=2, default=_json_default))


def _json_default(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return str(o)


def _finite(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# ------------------------------------------------------------------------------------- graph


@graph_app.command("check")
def graph_check(
    file: str = typer.Argument(..., help="Graph YAML file, or the name of a shipped graph (e.g. demo)."),
    no_instantiate: bool = typer.Option(False, "--no-instantiate", help="Do not import and construct the node classes."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Check a graph against the topic registry and its node classes; exit 1 on any error."""
    from forkpilot.bus.graph import check_graph, load_graph

    g = load_graph(file)
    rep = check_graph(g, instantiate=not no_instantiate)
    if as_json:
        _echo_json({"graph": g.source, "ok": rep.ok, "nodes": [n.name for n in g.nodes], "problems": [p.__dict__ for p in rep.problems]})
    else:
        for p in rep.problems:
            typer.echo(f"{p.severity}: [{p.kind}] {p.message}")
        typer.echo(f"{g.source}: {len(g.nodes)} nodes, {len(rep.errors)} errors, {len(rep.problems) - len(rep.errors)} warnings: {'ok' if rep.ok else 'FAILED'}")
    if not rep.ok:
        raise typer.Exit(1)


@graph_app.command("list")
def graph_list(as_json: bool = typer.Option(False, "--json", help="Print one JSON document.")) -> None:
    """List the graphs shipped with forkpilot."""
    from importlib import resources

    names = sorted(p.name[:-5] for p in resources.files("forkpilot.graphs").iterdir() if p.name.endswith(".yaml"))
    if as_json:
        _echo_json({"graphs": names})
    else:
        for n in names:
            typer.echo(n)


# -------------------------------------------------------------------------------------- node


def node_command(
    name: str = typer.Argument(..., help="Node name in the graph."),
    graph: str = typer.Option(..., "--graph", help="Graph YAML file, or a shipped graph name."),
    bus: str = typer.Option("zenoh", "--bus", help="zenoh (own process on the network) or local (simulated, this node alone)."),
    connect: list[str] = typer.Option([], "--connect", help="Zenoh endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447."),
    listen: list[str] = typer.Option([], "--listen", help="Zenoh endpoint to listen on (repeatable; default a free tcp/127.0.0.1 port)."),
    pacing: str = typer.Option("wall", "--pacing", help="wall (wall clock) or clock (the sim/clock topic)."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Stop after this many seconds (default: run until interrupted; 10 s on the local bus)."),
    log: Optional[str] = typer.Option(None, "--log", help="Record what the node receives and publishes to this MCAP file."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document at the end."),
) -> None:
    """Run one node of a graph as its own process (Zenoh) or alone on a local bus."""
    from forkpilot.bus.graph import build_node, load_graph
    from forkpilot.bus.recorder import Recorder

    if bus not in ("zenoh", "local"):
        raise ConfigError(f"--bus must be zenoh or local, got {bus!r}")
    if duration is not None and not (duration > 0 and math.isfinite(duration)):
        raise ConfigError(f"--duration must be > 0 seconds, got {duration}")
    g = load_graph(graph)
    core = build_node(g.node(name))
    if bus == "local":
        from forkpilot.bus.local import LocalBus

        until = int(round((duration if duration is not None else 10.0) * 1e9))
        rec = Recorder(log, graph_text=g.text, node_order=[name]) if log else None
        try:
            lb = LocalBus([core], recorder=rec)
            lb.run(until)
        finally:
            if rec is not None:
                rec.end_ns = until
                rec.close()
        summary = {"node": name, "bus": "local", "steps": lb.steps, "published": lb.published, "log": log}
    else:
        from forkpilot.bus.zenoh_bus import NodeShell, ZenohBus, tune_malloc_for_large_messages

        import signal
        import threading

        tune_malloc_for_large_messages()
        rec = Recorder(log, graph_text=g.text, node_order=[name]) if log else None
        zb = ZenohBus(g.vehicle, listen=listen or None, connect=connect)
        stop = threading.Event()
        # a launcher stops nodes with SIGTERM: finish the step, close the log, drop the token
        previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
        shell = None
        try:
            shell = NodeShell(core, zb, pacing=pacing, recorder=rec)
            if not as_json:
                typer.echo(f"node {name} up: key forkpilot/{g.vehicle}/..., listening on {', '.join(zb.listen) or '-'}, connected to {', '.join(zb.connect) or '-'}", err=True)
            try:
                shell.run(duration_s=duration, stop=stop)
            except KeyboardInterrupt:
                pass
        finally:
            signal.signal(signal.SIGTERM, previous)
            zb.close()
            if rec is not None:
                rec.close()
        summary = {"node": name, "bus": "zenoh", "listen": zb.listen, "connect": zb.connect, "steps": shell.steps, "published": shell.published, "received": shell.received, "rejected": zb.rejected, "overruns": shell.overruns, "errors": shell.errors, "last_error": shell.last_error, "log": log}
    if as_json:
        _echo_json(summary)
    else:
        typer.echo(" ".join(f"{k}={v}" for k, v in summary.items() if v is not None))


# --------------------------------------------------------------------------------------- log


@log_app.command("info")
def log_info_cmd(
    file: str = typer.Argument(..., help="MCAP log."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Summarise a log: topics, counts, rates, duration."""
    from forkpilot.bus.logread import log_info

    info = log_info(file)
    if as_json:
        _echo_json(info.to_dict())
        return
    g = info.metadata.get("forkpilot.graph", {})
    typer.echo(f"{file}: {info.messages} messages, {info.duration_s:.3f} s, schema version {g.get('schema_version', '?')}, nodes {g.get('node_order', '?')}")
    if "forkpilot.read" in info.metadata:
        typer.echo(f"warning: the log is cut short (a run that did not finish); read up to the cut: {info.metadata['forkpilot.read']['error']}")
    width = max((len(c.topic) for c in info.channels), default=5)
    typer.echo(f"{'topic'.ljust(width)}  {'count':>7}  {'rate Hz':>8}  schema")
    for c in info.channels:
        rate = f"{c.rate_hz:8.2f}" if c.rate_hz is not None else "       -"
        typer.echo(f"{c.topic.ljust(width)}  {c.count:7d}  {rate}  {c.schema}")


# ------------------------------------------------------------------------------------ replay


def _parse_tols(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for it in items:
        key, sep, val = it.rpartition("=")
        if not sep or not key:
            raise InputError(f"--tol {it!r}: expected FIELD=VALUE, e.g. pose.*=1e-6")
        try:
            v = float(val)
        except ValueError:
            raise InputError(f"--tol {it!r}: {val!r} is not a number") from None
        if not (v >= 0 and math.isfinite(v)):
            raise InputError(f"--tol {it!r}: the tolerance must be a finite number >= 0")
        out[key] = v
    return out


def replay_command(
    file: str = typer.Argument(..., help="MCAP log recorded by forkpilot."),
    node: Optional[str] = typer.Option(None, "--node", help="Node to replay (its name in the log's graph)."),
    all_nodes: bool = typer.Option(False, "--all", help="Replay every node of the log's graph, one after the other."),
    graph: Optional[str] = typer.Option(None, "--graph", help="Graph to take the node from (default: the one stored in the log)."),
    tol: list[str] = typer.Option([], "--tol", help="Per-field absolute tolerance FIELD=VALUE (fnmatch, e.g. 'pose.*=1e-6'); repeatable."),
    abs_tol: Optional[float] = typer.Option(None, "--abs-tol", help="Default absolute tolerance of float fields (default: replay.abs_tol of bus.yaml)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Feed a log's recorded inputs through one node (or --all) and diff its outputs with the
    recorded ones; exit 1 on any mismatch."""
    from forkpilot.bus.graph import load_graph
    from forkpilot.bus.replay import replay

    if abs_tol is not None and not (abs_tol >= 0 and math.isfinite(abs_tol)):
        raise InputError(f"--abs-tol must be a finite number >= 0, got {abs_tol}")
    g = load_graph(graph) if graph else None
    if all_nodes == (node is not None):
        raise InputError("give exactly one of --node NAME or --all")
    tols = _parse_tols(tol)
    if all_nodes:
        from forkpilot.bus.logread import metadata

        order = metadata(file).get("forkpilot.graph", {}).get("node_order", "")
        names = order.split(",") if order else ([n.name for n in g.nodes] if g else [])
        if not names:
            raise InputError(f"log {file} names no nodes; pass --graph")
        reports = [replay(file, n, graph=g, tolerances=tols, abs_tol=abs_tol) for n in names]
        if as_json:
            _echo_json({"ok": all(r.ok for r in reports), "nodes": [r.to_dict() for r in reports]})
        else:
            for r in reports:
                state = "OK" if r.ok else ("ERROR " + r.error if r.error else f"FAILED ({r.mismatch_count} mismatches)")
                typer.echo(f"{r.node:<20} {r.compared:6d} compared {r.identical:6d} identical  {state}")
            typer.echo("OK" if all(r.ok for r in reports) else "FAILED")
        if not all(r.ok for r in reports):
            raise typer.Exit(1)
        return
    rep = replay(file, node, graph=g, tolerances=tols, abs_tol=abs_tol)
    if as_json:
        _echo_json(rep.to_dict())
    else:
        typer.echo(f"replay {node}: {rep.steps} steps, {rep.inputs_fed} inputs fed, {rep.compared} outputs compared, {rep.identical} byte-identical, {rep.mismatch_count} mismatches")
        for t in sorted(set(rep.recorded_outputs) | set(rep.replayed_outputs)):
            typer.echo(f"  {t}: recorded {rep.recorded_outputs.get(t, 0)}, replayed {rep.replayed_outputs.get(t, 0)}")
        for m in rep.mismatches:
            d = m.to_dict()
            typer.echo(f"  mismatch {d['topic']}[{d['index']}] t={d['t_ns']} {d['field']}: recorded {d['recorded']} replayed {d['replayed']}")
        if rep.unlogged_inputs:
            typer.echo(f"  warning: inputs not in the log: {', '.join(rep.unlogged_inputs)}")
        if rep.unlogged_outputs:
            typer.echo(f"  not compared (never logged): {', '.join(rep.unlogged_outputs)}")
        if rep.error:
            typer.echo(f"  error: {rep.error}")
        typer.echo("OK" if rep.ok else "FAILED")
    if not rep.ok:
        raise typer.Exit(1)


# --------------------------------------------------------------------------------------- bus


@bus_app.command("demo")
def bus_demo(
    duration: float = typer.Option(12.0, "--duration", help="Simulated seconds."),
    log: Optional[str] = typer.Option(None, "--log", help="Write an MCAP log here."),
    graph: str = typer.Option("demo", "--graph", help="Graph to run (default the shipped demo)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Run the scripted driver, the truck and dead reckoning on the local bus (and log them)."""
    from forkpilot.bus.graph import load_graph
    from forkpilot.bus.local import run_graph

    if not (duration > 0 and math.isfinite(duration)) or duration > 3600:
        raise ConfigError(f"--duration must be in (0, 3600] s, got {duration}")
    g = load_graph(graph)
    counts: dict[str, int] = {}

    def count(topic, msg, t):
        counts[topic] = counts.get(topic, 0) + 1

    b = run_graph(g, int(round(duration * 1e9)), log=log, observers=[count])
    odo, truth = b.latest("vehicle/odometry"), b.latest("sim/truth")
    out: dict = {"graph": g.source, "duration_s": duration, "steps": b.steps, "published": b.published, "delivered": b.delivered, "counts": counts, "log": log}
    if odo is not None and truth is not None:
        err = math.hypot(odo.pose.x_m - truth.pose.x_m, odo.pose.y_m - truth.pose.y_m)
        out.update(
            odometry={"x_m": odo.pose.x_m, "y_m": odo.pose.y_m, "theta_rad": odo.pose.theta_rad, "distance_m": odo.distance_m},
            truth={"x_m": truth.pose.x_m, "y_m": truth.pose.y_m, "theta_rad": truth.pose.theta_rad},
            dead_reckoning_error_m=err,
        )
    if as_json:
        _echo_json(out)
        return
    typer.echo(f"{g.source}: {duration:g} s simulated, {b.steps} node steps, {b.published} messages")
    for t, n in sorted(counts.items()):
        typer.echo(f"  {t}: {n}")
    if "truth" in out:
        typer.echo(f"  truth     x={truth.pose.x_m:.3f} m y={truth.pose.y_m:.3f} m θ={truth.pose.theta_rad:.4f} rad")
        typer.echo(f"  odometry  x={odo.pose.x_m:.3f} m y={odo.pose.y_m:.3f} m θ={odo.pose.theta_rad:.4f} rad (error {out['dead_reckoning_error_m'] * 1000:.1f} mm)")
    if log:
        typer.echo(f"  log: {log}")


@bus_app.command("ping")
def bus_ping(
    count: int = typer.Option(1000, "--count", help="Round trips to measure."),
    size: int = typer.Option(1024, "--size", help="Payload size [bytes]."),
    mode: str = typer.Option("ours", "--mode", help="ours (codec + ZenohBus), bare (raw zenoh put/subscribe) or both."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Start an echo process and measure round trips over Zenoh on loopback (p50, p99, loss)."""
    from forkpilot.benchkit import percentile
    from forkpilot.bus.ping import EchoProcess, Pinger
    from forkpilot.bus.zenoh_bus import ZenohBus, tune_malloc_for_large_messages

    if not (1 <= count <= 1_000_000):
        raise ConfigError(f"--count must be in [1, 1000000], got {count}")
    if not (8 <= size <= 64 << 20):
        raise ConfigError(f"--size must be in [8, {64 << 20}] bytes, got {size}")
    modes = ("ours", "bare") if mode == "both" else (mode,)
    if any(m not in ("ours", "bare") for m in modes):
        raise ConfigError(f"--mode must be ours, bare or both, got {mode!r}")
    tune_malloc_for_large_messages()
    results = []
    with EchoProcess() as echo:
        zb = ZenohBus(echo.vehicle, listen=[], connect=[echo.endpoint])
        try:
            p = Pinger(zb)
            p.wait_ready()
            for m in modes:
                r = p.roundtrips(m, count, size)
                rtt = r["rtt_s"]
                results.append({
                    "mode": m,
                    "count": count,
                    "size_bytes": size,
                    "endpoint": echo.endpoint,
                    "p50_s": percentile(rtt, 50) if rtt else None,
                    "p99_s": percentile(rtt, 99) if rtt else None,
                    "max_s": max(rtt) if rtt else None,
                    "lost": r["lost"],
                    "loss": r["lost"] / count,
                    "corrupt": r["corrupt"],
                })
        finally:
            zb.close()
    if as_json:
        _echo_json(results[0] if len(results) == 1 else {"results": results})
        return
    for r in results:
        p50 = f"{r['p50_s'] * 1e6:.0f} µs" if r["p50_s"] is not None else "-"
        p99 = f"{r['p99_s'] * 1e6:.0f} µs" if r["p99_s"] is not None else "-"
        typer.echo(f"{r['mode']}: {count} round trips of {size} B over {r['endpoint']}: p50 {p50}, p99 {p99}, lost {r['lost']} ({100 * r['loss']:.2f} %)")


@bus_app.command("alive")
def bus_alive(
    connect: list[str] = typer.Option(..., "--connect", help="Zenoh endpoint of a running node (repeatable)."),
    vehicle: str = typer.Option("demo", "--vehicle", help="Vehicle key segment (the graph's 'vehicle')."),
    wait: float = typer.Option(1.0, "--wait", help="Seconds to wait for replies."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """List the nodes whose liveliness token is visible (forkpilot/<vehicle>/alive/<node>)."""
    import time

    from forkpilot.bus.zenoh_bus import ZenohBus

    if not (0 < wait <= 60):
        raise ConfigError(f"--wait must be in (0, 60] s, got {wait}")
    with ZenohBus(vehicle, listen=[], connect=connect) as zb:
        deadline = time.monotonic() + wait
        nodes: list[str] = []
        while time.monotonic() < deadline and not nodes:
            nodes = zb.alive_nodes(timeout_s=min(0.5, wait))
    if as_json:
        _echo_json({"vehicle": vehicle, "alive": nodes})
    else:
        typer.echo("\n".join(nodes) if nodes else f"no node of vehicle {vehicle!r} answered")


@bus_app.command("topics")
def bus_topics(as_json: bool = typer.Option(False, "--json", help="Print one JSON document.")) -> None:
    """List the topic registry: type, nominal rate, logged."""
    from forkpilot.bus.registry import TOPICS

    rows = [{"topic": t.name, "type": t.type.__name__, "rate_hz": t.rate_hz, "logged": t.logged} for t in TOPICS.values()]
    if as_json:
        _echo_json({"topics": rows})
        return
    for r in rows:
        typer.echo(f"{r['topic']:<28} {r['type']:<18} {r['rate_hz']:>7g} Hz  {'logged' if r['logged'] else 'not logged'}")


def register(root: typer.Typer) -> None:
    root.add_typer(graph_app, name="graph")
    root.add_typer(log_app, name="log")
    root.add_typer(bus_app, name="bus")
    root.command("node")(node_command)
    root.command("replay")(replay_command)
