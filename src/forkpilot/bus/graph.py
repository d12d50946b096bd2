"""Graph files: which nodes run, what each reads and writes, and how often.

A graph is YAML::

    graph: demo                     # a name
    vehicle: demo                   # key segment on Zenoh: forkpilot/<vehicle>/<topic>
    external: [sim/clock]           # topics published from outside the graph (drivers), optional
    nodes:
      - name: dead_reckoning        # unique; also the liveliness token and replay's --node
        class: forkpilot.bus.demo:DeadReckoningNode   # "package.module:ClassName", a NodeCore
        params: {}                  # keyword arguments of the constructor
        period_s: 0.01              # optional: overrides the class's period
        offset_s: 0.0               # optional phase of the schedule
        inputs:                     # topic: mode, or topic: {mode, min_rate_hz, type}
          sensors/encoders: queue
        outputs: [vehicle/odometry]

:func:`check_graph` reports, against the registry: unknown topics, unknown or broken classes, a
declaration that disagrees with the class, a topic nobody produces, a topic with two producers,
a type mismatch (the graph's or the class's declared type against the registry's) and a rate a
consumer cannot get (its ``min_rate_hz`` above what the producer delivers, or a producer stepping
slower than the registry's nominal rate).

Interpretation: a producer "delivers" ``min(1/period_s, registry rate)``; a node that steps at
100 Hz but publishes a topic registered at 2 Hz is taken to publish it at 2 Hz.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from forkpilot.bus.node import NodeCore
from forkpilot.bus.registry import TOPICS
from forkpilot.bus.schema import MESSAGE_TYPES
from forkpilot.errors import ConfigError, InputError

_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")
_CLASS = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


class InputSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mode: Literal["latest", "queue"] = "latest"
    min_rate_hz: float | None = Field(default=None, gt=0.0, le=1e6)
    type: str | None = None


class NodeSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)
    name: str
    class_path: str = Field(alias="class")
    params: dict[str, Any] = Field(default_factory=dict)
    period_s: float | None = Field(default=None, gt=0.0, le=3600.0)
    offset_s: float = Field(default=0.0, ge=0.0, le=3600.0)
    inputs: dict[str, InputSpec] = Field(default_factory=dict)
    outputs: list[str] = Field(default_factory=list)

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        if not _NAME.match(v):
            raise ValueError(f"node name {v!r} may only hold letters, digits, '_' and '-'")
        return v

    @field_validator("class_path")
    @classmethod
    def _class(cls, v: str) -> str:
        if not _CLASS.match(v):
            raise ValueError(f"class {v!r} must look like 'package.module:ClassName'")
        return v

    @field_validator("inputs", mode="before")
    @classmethod
    def _inputs(cls, v: Any) -> Any:
        if isinstance(v, dict):
            return {k: ({"mode": m} if isinstance(m, str) else m) for k, m in v.items()}
        return v


class GraphSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    graph: str = "graph"
    vehicle: str = "forkpilot"
    external: list[str] = Field(default_factory=list)
    nodes: list[NodeSpec] = Field(min_length=1)

    @field_validator("vehicle")
    @classmethod
    def _vehicle(cls, v: str) -> str:
        if not _NAME.match(v):
            raise ValueError(f"vehicle {v!r} may only hold letters, digits, '_' and '-' (it is a Zenoh key segment)")
        return v


@dataclass
class Graph:
    spec: GraphSpec
    source: str = "<graph>"
    text: str = ""

    @property
    def name(self) -> str:
        return self.spec.graph

    @property
    def vehicle(self) -> str:
        return self.spec.vehicle

    @property
    def nodes(self) -> list[NodeSpec]:
        return self.spec.nodes

    def node(self, name: str) -> NodeSpec:
        for n in self.spec.nodes:
            if n.name == name:
                return n
        raise ConfigError(f"graph {self.source} has no node {name!r}; nodes: {', '.join(n.name for n in self.spec.nodes)}")

    def producers(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for n in self.spec.nodes:
            for t in n.outputs:
                out.setdefault(t, []).append(n.name)
        return out


def _format(exc: ValidationError, source: str) -> str:
    e = exc.errors()[0]
    loc = ".".join(str(p) for p in e["loc"])
    return f"{source}: {loc}: {e['msg']}" + (f" ({len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else "")


def graph_from_text(text: str, source: str = "<graph>") -> Graph:
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InputError(f"{source}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a graph file is a mapping with a 'nodes' list")
    try:
        spec = GraphSpec.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format(exc, source)) from None
    names = [n.name for n in spec.nodes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{source}: nodes: repeated node name {dup[0]!r}")
    return Graph(spec=spec, source=source, text=text)


def load_graph(path: str | Path) -> Graph:
    """Read and validate a graph file; a bare name (``demo``) means a graph shipped in the package."""
    p = Path(path)
    if not p.exists() and p.suffix == "" and "/" not in str(path):
        p = Path(__file__).resolve().parents[1] / "graphs" / f"{path}.yaml"
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise InputError(f"graph file {path} does not exist") from None
    except OSError as exc:
        raise InputError(f"graph file {path} cannot be read: {exc.strerror}") from None
    return graph_from_text(text, str(path))


def import_class(path: str) -> type[NodeCore]:
    mod_name, _, cls_name = path.partition(":")
    try:
        module = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(f"class {path!r}: cannot import module {mod_name!r} ({exc})") from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise ConfigError(f"class {path!r}: module {mod_name!r} has no {cls_name!r}")
    if not (isinstance(cls, type) and issubclass(cls, NodeCore)):
        raise ConfigError(f"class {path!r} is not a NodeCore subclass")
    return cls


def build_node(spec: NodeSpec) -> NodeCore:
    """Construct one node of a graph: its class with ``params``, then the graph's name, period and
    phase; the class's declared inputs/outputs are checked against the graph's (or taken from it
    when the class declares none)."""
    cls = import_class(spec.class_path)
    try:
        node = cls(**spec.params)
    except ConfigError as exc:
        raise ConfigError(f"node {spec.name!r}: {exc}") from None
    except TypeError as exc:
        raise ConfigError(f"node {spec.name!r}: bad params for {spec.class_path}: {exc}") from None
    node.name = spec.name  # type: ignore[misc]
    if spec.period_s is not None:
        node.period_s = spec.period_s
    node.offset_ns = int(round(spec.offset_s * 1e9))  # type: ignore[attr-defined]
    g_in = {t: i.mode for t, i in spec.inputs.items()}
    c_in = dict(node.inputs)
    if spec.inputs and c_in and c_in != g_in:
        raise ConfigError(f"node {spec.name!r}: graph inputs {g_in} differ from what {spec.class_path} declares {c_in}")
    if spec.outputs and node.outputs and set(node.outputs) != set(spec.outputs):
        raise ConfigError(f"node {spec.name!r}: graph outputs {sorted(spec.outputs)} differ from what {spec.class_path} declares {sorted(node.outputs)}")
    if spec.inputs and not c_in:
        node.inputs = g_in
    if spec.outputs and not node.outputs:
        node.outputs = tuple(spec.outputs)
    return node


def build_nodes(graph: Graph) -> list[NodeCore]:
    return [build_node(n) for n in graph.nodes]


@dataclass
class Problem:
    severity: Literal["error", "warning"]
    kind: str
    message: str


@dataclass
class CheckReport:
    graph: str
    problems: list[Problem] = field(default_factory=list)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    @property
    def ok(self) -> bool:
        return not self.errors

    def add(self, severity: Literal["error", "warning"], kind: str, message: str) -> None:
        self.problems.append(Problem(severity, kind, message))


def check_graph(graph: Graph, instantiate: bool = True) -> CheckReport:
    """Check a graph against the registry (and, with ``instantiate``, against its node classes)."""
    rep = CheckReport(graph=graph.source)
    rates: dict[str, float] = {}  # node name -> step rate [Hz]
    declared_in: dict[str, dict[str, InputSpec]] = {}
    declared_out: dict[str, list[str]] = {}
    for spec in graph.nodes:
        node: NodeCore | None = None
        if instantiate:
            try:
                node = build_node(spec)
            except ConfigError as exc:
                rep.add("error", "class", str(exc))
        period = spec.period_s if spec.period_s is not None else (node.period_s if node is not None else None)
        if period is not None:
            rates[spec.name] = 1.0 / period
        ins = dict(spec.inputs) or ({t: InputSpec(mode=m) for t, m in node.inputs.items()} if node else {})
        outs = list(spec.outputs) or (list(node.outputs) if node else [])
        declared_in[spec.name], declared_out[spec.name] = ins, outs
        for t in list(ins) + outs:
            if t not in TOPICS:
                rep.add("error", "unknown_topic", f"node {spec.name!r}: topic {t!r} is not in the registry")
        for t, i in ins.items():
            if i.type is not None and t in TOPICS and i.type != TOPICS[t].type.__name__:
                rep.add("error", "type_mismatch", f"node {spec.name!r} expects {i.type} on {t!r}, the registry says {TOPICS[t].type.__name__}")
            if i.type is not None and i.type not in MESSAGE_TYPES:
                rep.add("error", "type_mismatch", f"node {spec.name!r}: {i.type!r} is not a message type")
        if node is not None:
            for attr in ("input_types", "output_types"):
                for t, typ in dict(getattr(node, attr, {}) or {}).items():
                    if t in TOPICS and typ is not TOPICS[t].type:
                        name = getattr(typ, "__name__", str(typ))
                        rep.add("error", "type_mismatch", f"node {spec.name!r} ({spec.class_path}) handles {name} on {t!r}, the registry says {TOPICS[t].type.__name__}")
    for t in graph.spec.external:
        if t not in TOPICS:
            rep.add("error", "unknown_topic", f"external topic {t!r} is not in the registry")
    producers: dict[str, list[str]] = {}
    for name, outs in declared_out.items():
        for t in outs:
            producers.setdefault(t, []).append(name)
    for t, who in producers.items():
        if len(who) > 1:
            rep.add("error", "two_producers", f"topic {t!r} is produced by {len(who)} nodes: {', '.join(who)}")
        if t in graph.spec.external:
            rep.add("error", "two_producers", f"topic {t!r} is produced by node {who[0]!r} and declared external")
    consumed: set[str] = set()
    for name, ins in declared_in.items():
        for t, i in ins.items():
            consumed.add(t)
            if t not in TOPICS:
                continue
            if t not in producers and t not in graph.spec.external:
                rep.add("error", "no_producer", f"node {name!r} reads {t!r}, which no node produces (and it is not declared external)")
                continue
            reg_rate = TOPICS[t].rate_hz
            supply = min(reg_rate, rates.get(producers[t][0], reg_rate)) if t in producers else reg_rate
            if i.min_rate_hz is not None and i.min_rate_hz > supply * (1 + 1e-9):
                src = f"node {producers[t][0]!r}" if t in producers else "its external source"
                rep.add("error", "rate", f"node {name!r} needs {t!r} at {i.min_rate_hz:g} Hz; {src} delivers {supply:g} Hz")
            # an arbiter stepping a few times faster than its proposals is normal; 10x is a smell
            if i.mode == "latest" and name in rates and rates[name] > supply * 10:
                rep.add("warning", "rate", f"node {name!r} steps at {rates[name]:g} Hz on {t!r} delivered at {supply:g} Hz (it reuses stale values)")
    for t, who in producers.items():
        if t in TOPICS and who[0] in rates and rates[who[0]] * (1 + 1e-9) < TOPICS[t].rate_hz:
            rep.add("error", "rate", f"node {who[0]!r} steps at {rates[who[0]]:g} Hz, below the registry rate {TOPICS[t].rate_hz:g} Hz of {t!r}")
        # sim/clock is read by every clock-paced node shell without being declared as an input
        if t in TOPICS and t not in consumed and not TOPICS[t].logged and t != "sim/clock":
            rep.add("warning", "unused", f"topic {t!r} is produced by {who[0]!r} but neither consumed nor logged")
    for t in consumed:
        if t in TOPICS and not TOPICS[t].logged:
            rep.add("warning", "replay", f"topic {t!r} is consumed but not logged: replay cannot feed it")
    return rep
