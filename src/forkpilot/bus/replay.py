"""Process replay: feed one node the inputs recorded in a log and diff its outputs against the log's.

The node is built from the graph stored in the log (or one given), stepped at the same instants as
in the recorded run (``start_ns + offset + k·period``), and at each step given exactly what the local
bus gave it (see :mod:`forkpilot.bus.local`): a recorded message is visible at the node's step at
time t when it was published before that step, i.e. when its (log time, producer rank) is below
(t, the node's rank), the rank being the producer's position in the graph's node order.

Interpretation: messages published by a driver (topics with no producer in the graph) count as
published after every node at their log time, except those logged at the start time before any
node message, which a driver published before the first step.

Outputs are compared in order per topic, field by field: integers, strings and flags exactly;
floats and arrays within a tolerance (absolute plus relative; ``replay`` in ``bus.yaml``, 1e-9 each). ``tolerances``
maps a field pattern (``fnmatch`` on ``topic:field.path`` or on ``field.path``, e.g. ``pose.*`` or
``vehicle/odometry:speed_mps``) to an absolute tolerance.
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import numpy as np

from forkpilot.bus.codec import DecodeError, encode
from forkpilot.bus.graph import Graph, build_node, graph_from_text
from forkpilot.bus.registry import TOPICS
from forkpilot.bus.logread import iter_raw, metadata
from forkpilot.bus.schema import Array, Message
from forkpilot.errors import InputError


@dataclass
class Mismatch:
    topic: str
    index: int
    t_ns: int | None
    field: str
    recorded: object
    replayed: object

    def to_dict(self) -> dict:
        def short(v):
            r = repr(v)
            return r if len(r) <= 120 else r[:117] + "..."

        return {"topic": self.topic, "index": self.index, "t_ns": self.t_ns, "field": self.field, "recorded": short(self.recorded), "replayed": short(self.replayed)}


@dataclass
class ReplayReport:
    node: str
    steps: int = 0
    inputs_fed: int = 0
    compared: int = 0
    identical: int = 0  # outputs byte-identical to the recorded ones
    recorded_outputs: dict[str, int] = field(default_factory=dict)
    replayed_outputs: dict[str, int] = field(default_factory=dict)
    mismatches: list[Mismatch] = field(default_factory=list)
    mismatch_count: int = 0
    undecodable: int = 0
    unlogged_inputs: list[str] = field(default_factory=list)
    truncated: bool = False  # the log was cut short; its last instant was left out
    unlogged_outputs: list[str] = field(default_factory=list)  # outputs the log cannot hold: not compared
    error: str | None = None  # the node raised: replay stopped there

    @property
    def ok(self) -> bool:
        return self.error is None and self.mismatch_count == 0 and self.recorded_outputs == self.replayed_outputs

    def to_dict(self) -> dict:
        return {
            "node": self.node,
            "ok": self.ok,
            "steps": self.steps,
            "inputs_fed": self.inputs_fed,
            "compared": self.compared,
            "identical": self.identical,
            "recorded_outputs": self.recorded_outputs,
            "replayed_outputs": self.replayed_outputs,
            "mismatch_count": self.mismatch_count,
            "mismatches": [m.to_dict() for m in self.mismatches],
            "undecodable": self.undecodable,
            "unlogged_inputs": self.unlogged_inputs,
            "truncated": self.truncated,
            "unlogged_outputs": self.unlogged_outputs,
            "error": self.error,
        }


class Differ:
    def __init__(self, tolerances: dict[str, float] | None = None, abs_tol: float | None = None, rel_tol: float | None = None):
        from forkpilot.bus.config import bus_config

        cfg = bus_config().replay
        abs_tol = cfg.abs_tol if abs_tol is None else abs_tol
        rel_tol = cfg.rel_tol if rel_tol is None else rel_tol
        self.tolerances = dict(tolerances or {})
        for k, v in self.tolerances.items():
            if not (v >= 0 and math.isfinite(v)):
                raise InputError(f"tolerance {k}={v}: must be a finite number >= 0")
        self.abs_tol = abs_tol
        self.rel_tol = rel_tol

    def _tol(self, topic: str, path: str) -> float:
        bare = "".join(part.split("[")[0] for part in path.split("]"))  # drop indices: covariance[3] -> covariance
        for pat, tol in self.tolerances.items():
            if fnmatch.fnmatchcase(f"{topic}:{bare}", pat) or fnmatch.fnmatchcase(bare, pat):
                return tol
        return self.abs_tol

    def diff(self, topic: str, a: object, b: object, path: str = "") -> list[tuple[str, object, object]]:
        out: list[tuple[str, object, object]] = []
        self._diff(topic, a, b, path, out)
        return out

    def _diff(self, topic, a, b, path, out) -> None:
        if type(a) is not type(b):
            if not (isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) and not isinstance(b, bool)):
                out.append((path or "<type>", type(a).__name__, type(b).__name__))
                return
        if isinstance(a, Array):
            if a.dtype != b.dtype or a.shape != b.shape:
                out.append((path, f"{a.dtype}{a.shape}", f"{b.dtype}{b.shape}"))
                return
            if a.data == b.data:
                return
            x, y = a.to_numpy(), b.to_numpy()
            if x.dtype.kind in "fc":
                tol = self._tol(topic, path)
                bad = ~np.isclose(x, y, atol=tol, rtol=self.rel_tol, equal_nan=True)
            else:
                bad = x != y
            if bad.any():
                err = np.abs(x.astype(np.float64) - y.astype(np.float64))
                out.append((path, f"{int(bad.sum())} of {x.size} elements differ", f"max |diff| {float(np.nanmax(err)):.3g}"))
            return
        if isinstance(a, msgspec.Struct):
            for f in a.__struct_fields__:
                self._diff(topic, getattr(a, f), getattr(b, f), f"{path}.{f}" if path else f, out)
            return
        if isinstance(a, (tuple, list)):
            if len(a) != len(b):
                out.append((f"{path}.len", len(a), len(b)))
                return
            for i, (x, y) in enumerate(zip(a, b)):
                self._diff(topic, x, y, f"{path}[{i}]", out)
            return
        if isinstance(a, float) or isinstance(b, float):
            fa, fb = float(a), float(b)
            if math.isnan(fa) and math.isnan(fb):
                return
            if fa == fb or math.isclose(fa, fb, rel_tol=self.rel_tol, abs_tol=self._tol(topic, path)):
                return
            out.append((path, a, b))
            return
        if a != b:
            out.append((path, a, b))


def replay(path: str | Path, node: str, graph: Graph | None = None, tolerances: dict[str, float] | None = None, abs_tol: float | None = None, max_reported: int | None = None) -> ReplayReport:
    """Replay ``node`` of the log at ``path``; defaults of the tolerances and report size: ``bus.yaml``."""
    from forkpilot.bus.config import bus_config

    if max_reported is None:
        max_reported = bus_config().replay.max_reported
    meta = metadata(path)
    gmeta = meta.get("forkpilot.graph", {})
    if graph is None:
        if "graph" not in gmeta:
            raise InputError(f"log {path} holds no graph; pass one with --graph")
        graph = graph_from_text(gmeta["graph"], f"{path} (embedded graph)")
    order = gmeta.get("node_order", "").split(",") if gmeta.get("node_order") else [n.name for n in graph.nodes]
    start_ns = int(gmeta.get("start_ns", 0))
    spec = graph.node(node)
    core = build_node(spec)
    rank = {name: i for i, name in enumerate(order)}
    if node not in rank:
        raise InputError(f"node {node!r} is not in the log's node order {order}")
    producer_rank: dict[str, int] = {}
    for n in graph.nodes:
        for t in n.outputs:
            if n.name in rank:
                producer_rank[t] = rank[n.name]
    me = rank[node]
    in_topics = set(core.inputs)
    report = ReplayReport(node=node)
    # topics the registry does not log (sim/clock) cannot be compared: say so, do not fail on them
    report.unlogged_outputs = sorted(t for t in core.outputs if t in TOPICS and not TOPICS[t].logged)
    out_topics = set(core.outputs) - set(report.unlogged_outputs)

    records = list(iter_raw(path))
    logged = {r.topic for r in records}
    report.unlogged_inputs = sorted(in_topics - logged)
    first_node_at_start = min((r.index for r in records if r.log_time_ns == start_ns and r.topic in producer_rank), default=math.inf)
    if "forkpilot.end" in meta:
        end_ns = int(meta["forkpilot.end"]["end_ns"])
    else:
        # a log cut short: its last instant may hold only part of what was published then
        end_ns = max((r.log_time_ns for r in records), default=start_ns) - 1
        report.truncated = True

    feed: list[tuple[tuple[int, float], int, str, Message]] = []
    recorded: dict[str, list[tuple[bytes, Message]]] = {t: [] for t in out_topics}
    for r in records:
        if r.topic not in in_topics and r.topic not in out_topics:
            continue
        try:
            msg = r.decode()
        except DecodeError:
            report.undecodable += 1
            continue
        if r.topic in out_topics and r.log_time_ns <= end_ns:
            recorded[r.topic].append((r.data, msg))
        if r.topic in in_topics:
            pr = producer_rank.get(r.topic)
            if pr is None:
                pr = -1 if (r.log_time_ns == start_ns and r.index < first_node_at_start) else math.inf
            feed.append(((r.log_time_ns, pr), r.index, r.topic, msg))
    feed.sort(key=lambda x: (x[0], x[1]))

    period = core.period_ns
    t = start_ns + int(getattr(core, "offset_ns", 0))
    k = 0
    latest: dict[str, Message] = {}
    queues: dict[str, list[Message]] = {tp: [] for tp, m in core.inputs.items() if m == "queue"}
    replayed: dict[str, list[tuple[int, Message]]] = {tp: [] for tp in out_topics}
    while t <= end_ns:
        while k < len(feed) and feed[k][0] < (t, me):
            _, _, tp, msg = feed[k]
            latest[tp] = msg
            if tp in queues:
                queues[tp].append(msg)
            k += 1
            report.inputs_fed += 1
        inputs: dict[str, object] = {}
        for tp, mode in core.inputs.items():
            if mode == "latest":
                inputs[tp] = latest.get(tp)
            else:
                inputs[tp] = queues[tp]
                queues[tp] = []
        try:
            out = core.update(t, inputs) or {}
        except Exception as exc:  # a node that raises on its recorded inputs is a regression to report
            report.error = f"node {node!r} raised at t={t} ns: {type(exc).__name__}: {exc}"
            break
        for tp, value in out.items():
            if tp not in out_topics or value is None:
                continue
            for m in value if isinstance(value, (list, tuple)) else [value]:
                replayed[tp].append((t, m))
        report.steps += 1
        t += period

    differ = Differ(tolerances, abs_tol=abs_tol)
    for tp in sorted(out_topics):
        rec, rep = recorded[tp], replayed[tp]
        report.recorded_outputs[tp] = len(rec)
        report.replayed_outputs[tp] = len(rep)
        if len(rec) != len(rep):
            report.mismatch_count += 1
            if len(report.mismatches) < max_reported:
                report.mismatches.append(Mismatch(tp, min(len(rec), len(rep)), None, "<count>", len(rec), len(rep)))
        for i, ((data, a), (t_step, b)) in enumerate(zip(rec, rep)):
            report.compared += 1
            if encode(b) == data:
                report.identical += 1
                continue
            for fpath, va, vb in differ.diff(tp, a, b):
                report.mismatch_count += 1
                if len(report.mismatches) < max_reported:
                    report.mismatches.append(Mismatch(tp, i, a.t_ns, fpath, va, vb))
    return report
