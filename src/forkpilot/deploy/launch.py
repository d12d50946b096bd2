"""``forkpilot launch``: one process per node over Zenoh on loopback, supervised.

Every node is a child process (:mod:`forkpilot.deploy.worker`); the processes (and the launcher
itself) are Zenoh peers in a full mesh on loopback: each listens on its own free port and connects
to every other one, with scouting off. The launcher:

1. loads the graph (default: the shipped truck graph) and, with ``--secure`` (default ``usrpwd``),
   makes the locked-down bus of :mod:`forkpilot.deploy.acl` for it: each process authenticates and
   may put only the topics the graph says it produces;
2. starts every node; the clock source (the simulator, i.e. the node producing ``sim/clock``, or a
   clock process the launcher adds when the graph has none) waits for every liveliness token, then
   runs simulated time ``--time-scale`` times faster than real time; every other node steps on
   the simulated clock;
3. watches health (liveliness tokens, ``system/status`` heartbeats, process exits) with
   :class:`~forkpilot.deploy.health.HealthMonitor`, restarts a node that dies (at most
   ``launch.max_restarts`` times, after ``launch.restart_backoff_s``), and can kill a node mid-run
   (``--kill NODE@SECONDS``) to exercise exactly that;
4. records ``sim/truth``, ``vehicle/actuator_command`` and ``safety/demand`` and prints a summary.

The summary's keys are those of ``forkpilot run`` (:func:`forkpilot.deploy.summary.summarise`) plus a
``launch`` section (processes, restarts, health events, reaction to killed nodes).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import typer

from forkpilot.errors import InputError

#: heartbeat period of every launched process [s]: the registry's rate of system/status (1 Hz)
HEARTBEAT_S = 1.0


@dataclass
class Child:
    name: str
    spec_path: Path
    log_path: Path
    period_s: float
    proc: subprocess.Popen | None = None
    restarts: int = 0
    exits: list[int] = field(default_factory=list)
    restart_at: float | None = None
    killed_at_sim_ns: list[int] = field(default_factory=list)
    stats: dict = field(default_factory=dict)


def default_graph_path() -> Path:
    from importlib import resources

    p = Path(str(resources.files("forkpilot.graphs").joinpath("truck.yaml")))
    if not p.is_file():
        raise InputError(f"the default truck graph {p} is not shipped in this build; pass a GRAPH file")
    return p


def _constructor_params(class_path: str) -> set[str]:
    import inspect

    from forkpilot.bus.graph import import_class

    try:
        return set(inspect.signature(import_class(class_path).__init__).parameters)
    except (TypeError, ValueError):
        return set()


def _parse_kills(kills: list[str], names: list[str]) -> list[tuple[str, float]]:
    out = []
    for k in kills:
        node, sep, t = k.partition("@")
        if not sep or node not in names:
            raise InputError(f"--kill {k!r}: expected NODE@SECONDS with NODE one of {', '.join(names)}")
        try:
            ts = float(t)
        except ValueError:
            raise InputError(f"--kill {k!r}: {t!r} is not a time in seconds") from None
        if not ts >= 0:
            raise InputError(f"--kill {k!r}: the time must be >= 0")
        out.append((node, ts))
    return out


class Supervisor:
    def __init__(self, graph_path: Path, *, sim: str | None, seed: int, duration_s: float, time_scale: float, secure: str, kills: list[tuple[str, float]], restart: bool, run_dir: Path, config=None, scoring=None, fault: str | None = None):
        from forkpilot.bus.graph import load_graph
        from forkpilot.deploy.config import default_config

        self.cfg = config or default_config()
        self.graph_path = graph_path
        self.graph = load_graph(graph_path)
        self.vehicle = self.graph.vehicle
        self.sim, self.seed = sim, seed
        self.duration_s, self.time_scale = duration_s, time_scale
        self.secure = secure
        self.kills = sorted(kills, key=lambda k: k[1])
        self.restart = restart
        self.run_dir = run_dir
        self.children: dict[str, Child] = {}
        self.lock = threading.Lock()
        self.truth: list = []
        self.commands: list = []
        self.demands: list = []
        self.drive_commands: list = []
        self.proposals: list = []  # path tracking's: it answers a vanished path generation
        self.clock_ns = 0
        self.wall_start = None
        # (RunOptions, Scorer, summarise) of forkpilot run when the truck graph is launched: the
        # distributed run is scored by the very code that scores the in-process one
        self.scoring = scoring
        self.fault_name = fault
        self.fault = None
        if fault is not None:
            from forkpilot.deploy.scenarios import get_scenario

            self.fault = get_scenario(fault)
        #: a scenario's kills: node -> simulated time it comes back (None: never), instead of the
        #: restart policy's back-off, so the live run follows the simulated scenario's window
        self.scheduled_restarts: dict[str, float | None] = {}

    # ------------------------------------------------------------------ setup
    def _node_params(self, node) -> dict:
        params = {}
        accepted = _constructor_params(node.class_path)
        if self.sim is not None and "scenario" in accepted:
            params["scenario"] = self.sim
        if "seed" in accepted:
            params["seed"] = self.seed
        return params

    def prepare(self) -> None:
        from forkpilot.bus.graph import build_node
        from forkpilot.bus.zenoh_bus import free_port
        from forkpilot.deploy.acl import make_bundle, producers_of
        from forkpilot.deploy.worker import plain_config

        names = [n.name for n in self.graph.nodes]
        producers = producers_of(self.graph)
        # the simulator publishes the clock: the node that produces sim/clock, else the one that
        # produces sim/truth; a graph without a simulator gets a clock process of its own
        self.clock_node = next((n.name for n in self.graph.nodes if "sim/clock" in n.outputs), None) or next((n.name for n in self.graph.nodes if "sim/truth" in n.outputs), None)
        periods = {}
        for n in self.graph.nodes:
            core = build_node(n)  # validates the node builds here, before any process starts
            periods[n.name] = float(core.period_s)
        if self.clock_node is None:
            names.append("clock")
            periods["clock"] = min(periods.values())
        forged = [f for f in (self.fault.faults if self.fault else ()) if f.get("kind") == "forge"]
        streamed = [f for f in (self.fault.faults if self.fault else ()) if f.get("kind") not in ("forge", "kill")]
        if forged:
            names.append("forger")  # a process of its own, authenticated but owning no topic
            periods["forger"] = min(f.get("period_s", 0.02) for f in forged)
        clock_name = self.clock_node or "clock"
        if clock_name not in producers.setdefault("sim/clock", []):
            producers["sim/clock"].append(clock_name)
        producers.setdefault("system/status", [])
        for n in names:
            if n not in producers["system/status"]:
                producers["system/status"].append(n)
        producers_by_node: dict[str, set[str]] = {}
        for topic, ps in producers.items():
            for p in ps:
                producers_by_node.setdefault(p, set()).add(topic)
        self.periods = periods
        self.bundle = None
        if self.secure != "none":
            self.bundle = make_bundle(self.run_dir / "security", self.vehicle, producers, extra=["launcher"] + (["forger"] if forged else []), mode=self.secure)
        scheme = self.bundle.scheme if self.bundle is not None else "tcp"
        # Topology. With mutual TLS (or no security) a full mesh of peers: each process listens on
        # its own port and connects to every other one, one hop per message, every receiver
        # enforcing the ACL. User/password authenticates only the side that opens a link, so in a
        # mesh half the links would carry unauthenticated identities that no ACL subject matches:
        # there every process is a client of the launcher's router, which authenticates them all
        # and enforces the ACL on everything (one more hop).
        self.topology = "star" if self.secure == "usrpwd" else "mesh"
        self.endpoints = {n: f"{scheme}/127.0.0.1:{free_port()}" for n in [*names, "launcher"]}
        self.hub = self.endpoints["launcher"]
        for name in names:
            if self.topology == "star":
                listen, connect = [], [self.hub]
            else:
                listen, connect = [self.endpoints[name]], [e for n, e in self.endpoints.items() if n != name]
            if self.bundle is not None:
                conf = self.bundle.session_config(name, listen=listen, connect=connect)
            else:
                conf = plain_config(listen, connect)
            if self.topology == "star":
                conf["mode"] = "client"
            conf_path = self.run_dir / f"{name}.zenoh.json"
            conf_path.write_text(json.dumps(conf))
            os.chmod(conf_path, 0o600)
            spec = {
                "graph": str(self.graph_path),
                "node": name,
                "vehicle": self.vehicle,
                "connect": connect,
                "zenoh_config": str(conf_path),
                "params": self._node_params(self.graph.node(name)) if name not in ("clock", "forger") else {},
                "clock_source": name == (self.clock_node or "clock"),
                "clock_period_s": periods.get("clock", 0.01),
                "time_scale": self.time_scale,
                "duration_s": self.duration_s,
                "startup_timeout_s": self.cfg.launch.startup_timeout_s,
                "heartbeat_s": HEARTBEAT_S,
                "all_nodes": [n for n in names if n != "forger"],
                "faults": forged if name == "forger" else [f for f in streamed if set(f.get("topics", ())) & set(producers_by_node.get(name, ()))],
                "fault_seed": self.seed,
            }
            spec_path = self.run_dir / f"{name}.spec.json"
            spec_path.write_text(json.dumps(spec))
            self.children[name] = Child(name, spec_path, self.run_dir / f"{name}.log", periods[name])

    def _open_hub(self):
        import zenoh

        from forkpilot.deploy.worker import plain_config

        connect = [] if self.topology == "star" else [e for n, e in self.endpoints.items() if n != "launcher"]
        if self.bundle is not None:
            conf = self.bundle.session_config("launcher", listen=[self.hub], connect=connect)
        else:
            conf = plain_config([self.hub], connect)
        if self.topology == "star":
            conf["mode"] = "router"
        return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))

    def _spawn(self, child: Child) -> None:
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        log = open(child.log_path, "ab")
        child.proc = subprocess.Popen([sys.executable, "-m", "forkpilot.deploy.worker", str(child.spec_path)], stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        log.close()

    # ------------------------------------------------------------------ run
    def run(self) -> dict:
        from forkpilot.bus import codec
        from forkpilot.bus import schema as s
        from forkpilot.bus.zenoh_bus import alive_key, topic_key
        from forkpilot.deploy.events import EventLog
        from forkpilot.deploy.health import HealthMonitor

        from forkpilot.deploy.scenarios import ReactionTracker, scenario_file

        self.prepare()
        log = EventLog("launch")
        reactions = ReactionTracker(scenario_file().thresholds.demand_markers)
        # heartbeats come once per heartbeat_s; a node is stale after stale_periods of the slower of
        # its own period and the heartbeat period (a vanished process is seen at once by its token)
        health = HealthMonitor({n: max(p, HEARTBEAT_S) for n, p in self.periods.items() if n != "forger"}, self.cfg.health.stale_periods, log)
        session = self._open_hub()
        subs = []

        def on_sample(topic, store):
            from forkpilot.bus.registry import TOPICS

            typ = TOPICS[topic].type

            def cb(sample):
                try:
                    msg = codec.decode(sample.payload.to_bytes(), typ)
                except codec.DecodeError:
                    return
                with self.lock:
                    for producer in self.output_stamps.get(topic, ()):
                        self.output_stamps[topic][producer].append(msg.t_ns)
                    if topic == "sim/clock":
                        self.clock_ns = max(self.clock_ns, msg.t_ns)
                    elif topic == "system/status":
                        health.heard(self.clock_ns, msg.node, msg)
                    elif store is not None:
                        store.append(msg)
                    # the reaction, logged as it happens: each change of the kind of slow-down or
                    # stop demand a node shows, stamped with the message's simulated time
                    ev = reactions.feed(topic, msg)
                    if ev is not None:
                        kind, source, detail = ev
                        log.record(msg.t_ns, kind, f"{source} {detail}", **({"level": 20} if kind == "reaction_end" else {}))
                    if self.scoring is not None and topic not in ("sim/clock", "system/status", "vehicle/drive_command"):
                        self.scoring[1](topic, msg, msg.t_ns)

            return cb

        watched = [("sim/truth", self.truth), ("vehicle/actuator_command", self.commands), ("safety/demand", self.demands), ("vehicle/drive_command", self.drive_commands), ("guidance/proposal", self.proposals), ("sim/clock", None), ("system/status", None)]
        if self.scoring is not None:
            watched += [(t, None) for t in ("vision/verge", "sonar/grid", "guidance/path")]
        # the outputs of every node to be killed: the simulated time of its last output tells when it
        # really vanished (its first missed output), whatever the launcher's own clock lags
        self.output_stamps: dict[str, dict[str, list[int]]] = {}
        for node in {k[0] for k in self.kills}:
            for topic in self.graph.node(node).outputs:
                if not topic.startswith("sensors/"):  # raw frames are heavy; a driver is no kill target
                    self.output_stamps.setdefault(topic, {})[node] = []
        watched += [(tp, None) for tp in self.output_stamps if tp not in {w[0] for w in watched}]
        for topic, store in watched:
            subs.append(session.declare_subscriber(topic_key(self.vehicle, topic), on_sample(topic, store)))
        prefix = alive_key(self.vehicle, "")

        def on_token(sample):
            name = str(sample.key_expr)[len(prefix):]
            with self.lock:
                health.liveliness(self.clock_ns, name, sample.kind == __import__("zenoh").SampleKind.PUT)

        subs.append(session.liveliness().declare_subscriber(prefix + "*", on_token, history=True))
        for c in self.children.values():
            self._spawn(c)
        self.wall_start = time.monotonic()
        wall_limit = time.monotonic() + self.cfg.launch.startup_timeout_s + self.duration_s / self.time_scale * 3 + 30
        if self.fault is not None:
            from forkpilot.deploy.faults import Kill, fault_from_dict

            for f in (fault_from_dict(d) for d in self.fault.faults):
                if isinstance(f, Kill):
                    if f.node not in self.children:
                        raise InputError(f"scenario {self.fault_name}: kill names {f.node!r}, not a node of {self.graph_path}")
                    self.kills = sorted([*self.kills, (f.node, f.start_s)], key=lambda k: k[1])
                    self.scheduled_restarts[f.node] = f.end_s
        pending_kills = list(self.kills)
        clock_name = self.clock_node or "clock"
        end_ns = int(self.duration_s * 1e9)
        interrupted = False
        end_wall = None
        fault_state = {"started": False, "ended": False}
        if self.fault is not None:
            from forkpilot.deploy.scenarios import _fault_window

            fault_window = _fault_window(self.fault)
        try:
            while time.monotonic() < wall_limit:
                time.sleep(0.02)
                with self.lock:
                    now_ns = self.clock_ns
                    health.check(now_ns)
                if self.fault is not None:
                    t0, t1 = fault_window
                    if not fault_state["started"] and now_ns >= t0 * 1e9:
                        fault_state["started"] = True
                        log.record(now_ns, "fault_start", f"scenario {self.fault_name}: {self.fault.description}")
                    if fault_state["started"] and not fault_state["ended"] and now_ns >= t1 * 1e9:
                        fault_state["ended"] = True
                        log.record(now_ns, "fault_end", f"scenario {self.fault_name}")
                while pending_kills and now_ns >= pending_kills[0][1] * 1e9 and now_ns > 0:
                    node, _ = pending_kills.pop(0)
                    c = self.children[node]
                    if c.proc is not None and c.proc.poll() is None:
                        os.killpg(c.proc.pid, signal.SIGKILL)
                        c.killed_at_sim_ns.append(now_ns)
                        log.record(now_ns, "node_killed", f"{node} killed (SIGKILL)" + (" by the scenario" if node in self.scheduled_restarts else " by --kill"))
                for c in self.children.values():
                    if c.proc is not None and c.proc.poll() is not None:
                        code = c.proc.returncode
                        c.exits.append(code)
                        c.proc = None
                        if c.name == clock_name and code == 0:
                            continue  # the clock source ends the run
                        log.record(now_ns, "process_exit", f"{c.name} exited with code {code}")
                        policy = "never" if (not self.restart or c.name == clock_name) else self.cfg.launch.policy(c.name)
                        if c.name in self.scheduled_restarts and c.killed_at_sim_ns:
                            back = self.scheduled_restarts[c.name]
                            log.record(now_ns, "node_left_down", f"{c.name} stays down " + ("(the scenario's kill: never back)" if back is None else f"until {back:g} s (the scenario's kill)"))
                        elif policy == "on-failure" and c.restarts < self.cfg.launch.max_restarts:
                            # the back-off is the truck's time (it must have stopped first): wall = simulated / scale
                            c.restart_at = time.monotonic() + self.cfg.launch.restart_backoff_s / self.time_scale
                        else:
                            why = f"policy {policy}" if policy == "never" else f"{c.restarts} restarts used"
                            log.record(now_ns, "node_left_down", f"{c.name} stays down ({why})")
                    back = self.scheduled_restarts.get(c.name)
                    if c.proc is None and c.killed_at_sim_ns and back is not None and now_ns >= back * 1e9 and c.restarts == 0:
                        c.restart_at = time.monotonic()  # the scenario's end: restart it now
                    if c.proc is None and c.restart_at is not None and time.monotonic() >= c.restart_at:
                        c.restart_at = None
                        c.restarts += 1
                        self._spawn(c)
                        log.record(now_ns, "node_restarted", f"{c.name} restart {c.restarts}/{self.cfg.launch.max_restarts}")
                clock_child = self.children[clock_name]
                if clock_child.proc is None and clock_child.exits and clock_child.restart_at is None:
                    break  # the clock source finished (or died for good): the run is over
                if self.scoring is not None and self.scoring[1].completed_route and end_wall is None:
                    log.record(now_ns, "route_completed", "the truck covered the route", level=20)
                    end_ns = now_ns
                if now_ns >= end_ns:
                    if self.scoring is not None:
                        break  # forkpilot run also ends at the route's end or the duration
                    if end_wall is None:
                        end_wall = time.monotonic() + 2.0  # let the clock source finish by itself
                    elif time.monotonic() > end_wall:
                        break
        except KeyboardInterrupt:
            interrupted = True
        finally:
            with self.lock:
                self.health_at_end = dict(health.check(self.clock_ns))
            log.record(self.clock_ns, "shutdown", "stopping every process", level=20)
            self._stop_all()
            for sub in subs:
                try:
                    sub.undeclare()
                except Exception:
                    pass
            session.close()
        for c in self.children.values():
            c.stats = _read_stats(c.log_path)
        return self._summary(log, health, interrupted, end_ns)

    def _stop_all(self) -> None:
        procs = [c.proc for c in self.children.values() if c.proc is not None and c.proc.poll() is None]
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + 5.0
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for c in self.children.values():
            if c.proc is not None:
                c.exits.append(c.proc.returncode)
                c.proc = None

    def _kill_reaction(self, c: Child, t_kill: int, log, truth: list, streams: list) -> dict:
        """How the truck answered the kill of ``c`` at simulated ``t_kill``: when the health monitor
        saw the liveliness token go, the first slow-down or stop demand of the central unit, the
        safety node or motor control (in ``c``'s periods from the kill and from the token loss),
        and when the truck stood still."""
        from forkpilot.deploy.scenarios import attributable, demand_text, scenario_file

        markers = scenario_file().thresholds.demand_markers
        down = next((e.t_ns for e in log.events if e.kind == "node_down" and e.detail.startswith(f"{c.name} ") and e.t_ns >= t_kill), None)
        outputs = set(self.graph.node(c.name).outputs)
        first = other = None
        for topic, msgs in streams:
            for m in msgs:
                if m.t_ns < t_kill or (first is not None and m.t_ns >= first[0]):
                    continue
                text = demand_text(topic, m, markers)
                if text is None:
                    continue
                if attributable(text, topic, outputs, self.graph):
                    first = (m.t_ns, f"{topic}: {text}")
                    break
                if other is None or m.t_ns < other[0]:
                    other = (m.t_ns, f"{topic}: {text}")
        stopped = next((m.t_ns for m in truth if m.t_ns >= t_kill and abs(m.speed_mps) <= scenario_file().thresholds.stop_speed_mps), None)
        period_ns = c.period_s * 1e9
        n = None if first is None else (first[0] - t_kill) / period_ns
        # its last output of the life that ended (a restart comes back after the back-off at the
        # earliest), and the first one that never came: the vanishing as the simulation defines it
        horizon = t_kill + self.cfg.launch.restart_backoff_s * 1e9
        stamps = [t for per in self.output_stamps.values() for t in per.get(c.name, ()) if t < horizon]
        missed = None if not stamps else max(stamps) + period_ns
        # judged from the first missed output when the node's outputs were heard, else from the kill
        judged = n if first is None or missed is None else (first[0] - missed) / period_ns
        return {
            "node": c.name,
            "period_s": c.period_s,
            "killed_at_s": t_kill / 1e9,
            # the launcher's health monitor hears the token go (the process's link closes at once)
            "token_lost_after_s": None if down is None else (down - t_kill) / 1e9,
            "reaction": None if first is None else first[1],
            # an earlier demand that answers something else (a late input of a loaded machine)
            "unrelated_demand": None if other is None or (first is not None and other[0] >= first[0]) else {"t_s": other[0] / 1e9, "demand": other[1]},
            "reaction_s": None if first is None else (first[0] - t_kill) / 1e9,
            "reaction_periods": n,
            "reaction_periods_from_token_loss": None if first is None or down is None else (first[0] - down) / period_ns,
            "last_output_s": None if missed is None else (missed - period_ns) / 1e9,
            "reaction_periods_from_missed_output": None if first is None or missed is None else (first[0] - missed) / period_ns,
            "within_three_periods": judged is not None and judged <= 3.0,
            "stopped_after_s": None if stopped is None else (stopped - t_kill) / 1e9,
        }

    def _summary(self, log, health, interrupted: bool, end_ns: int) -> dict:
        from forkpilot.deploy.summary import summarise

        with self.lock:
            truth = sorted(self.truth, key=lambda m: m.t_ns)
            commands = sorted(self.commands, key=lambda m: m.t_ns)
            clock_ns = self.clock_ns
        if self.scoring is not None:
            opts, scorer, run_summarise = self.scoring
            with self.lock:
                summary = {k: v for k, v in run_summarise(opts, scorer, max(clock_ns, 1) / 1e9, time.monotonic() - (self.wall_start or time.monotonic())).items() if not k.startswith("_")}
        else:
            summary = summarise(truth, commands, clock_ns / 1e9)
        with self.lock:
            drive = sorted(self.drive_commands, key=lambda m: m.t_ns)
        with self.lock:
            demands = sorted(self.demands, key=lambda m: m.t_ns)
            proposals = sorted(self.proposals, key=lambda m: m.t_ns)
        streams = [("vehicle/actuator_command", commands), ("vehicle/drive_command", drive), ("safety/demand", demands), ("guidance/proposal", proposals)]
        reactions = [self._kill_reaction(c, t_kill, log, truth, streams) for c in self.children.values() for t_kill in c.killed_at_sim_ns]
        summary["launch"] = {
            "graph": str(self.graph_path),
            "bus": "zenoh",
            "hub": self.hub,
            "topology": self.topology,
            "secure": self.secure,
            "time_scale": self.time_scale,
            "simulated_s": clock_ns / 1e9,
            "completed": clock_ns >= end_ns and not interrupted,
            "processes": {c.name: {"restarts": c.restarts, "restart_policy": self.cfg.launch.policy(c.name) if self.restart else "never", "exit_codes": c.exits, **c.stats} for c in self.children.values()},
            "health": self.health_at_end,
            "kill_reactions": reactions,
            "events": [e.__dict__ for e in log.events],
            "run_dir": str(self.run_dir),
        }
        if self.fault is not None:
            from forkpilot.deploy.scenarios import evaluate

            with self.lock:
                rec = [(m.t_ns, "sim/truth", m) for m in truth] + [(m.t_ns, "vehicle/actuator_command", m) for m in commands] + [(m.t_ns, "vehicle/drive_command", m) for m in drive] + [(m.t_ns, "safety/demand", m) for m in self.demands] + [(m.t_ns, "guidance/proposal", m) for m in self.proposals]
            rec.sort(key=lambda r: r[0])
            sc = self.fault
            locked = self.secure != "none" and sc.expect_locked is not None
            if locked:
                sc = sc.model_copy(update={"expect": sc.expect_locked})
            from types import SimpleNamespace

            from forkpilot.deploy.scenarios import faulted_period

            built = [SimpleNamespace(name=n.name, period_s=self.periods[n.name], outputs=tuple(n.outputs)) for n in self.graph.nodes]
            verdict = evaluate(self.fault_name, sc, rec, list(log.events), faulted=faulted_period(sc, built))
            checks = [c.__dict__ for c in verdict.checks]
            passed = verdict.passed
            if locked:
                # the forged commands must not have reached any node: the motor gate never saw one
                n = sum(1 for m in drive if any(l.startswith("refused") for l in m.limits))
                checks.append({"name": "forged_never_delivered", "passed": n == 0, "value": float(n), "limit": 0.0, "detail": "drive commands showing a refusal"})
                passed = passed and n == 0
            summary["launch"]["fault"] = {"scenario": self.fault_name, "bus": "locked" if locked else "open", "passed": passed, "checks": checks}
        return summary


def _read_stats(path: Path) -> dict:
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        return {}
    stats: dict = {}
    for line in lines:
        if line.startswith('{"worker_stats"'):
            try:
                stats = json.loads(line)["worker_stats"]
            except (ValueError, KeyError):
                pass
    stats.pop("node", None)
    return stats


def truck_graph_like_run(scenario: str, seed: int, duration_s: float | None, run_dir: Path):
    """The shipped truck graph filled in exactly as ``forkpilot run`` fills it (scenario, seed, start
    pose, lane), its duration rule, and its scorer: (graph path, duration [s], scoring)."""
    default_graph_path()  # a clear error when the graph is not shipped
    try:
        from forkpilot.guidance import run as run_mod
        from forkpilot.guidance.config import resolve_spec
        from forkpilot.sim.scenario import load_scenario
    except ImportError as exc:
        raise InputError(f"the truck graph needs forkpilot run's graph builder, which this build lacks ({exc})") from None
    opts = run_mod.RunOptions(scenario=scenario, seed=seed, duration_s=duration_s)
    mission = run_mod.mission_for(load_scenario(scenario), resolve_spec(None))
    text = run_mod.build_graph_text(opts, mission)
    path = run_dir / "truck.yaml"
    path.write_text(text)
    if duration_s is None:
        duration_s = run_mod.default_duration_s(mission.route_m, run_mod._default_speed(opts))
    opts.duration_s = duration_s
    scorer = run_mod.Scorer(route_m=mission.route_m, closed=mission.closed)
    return path, duration_s, (opts, scorer, run_mod.summarise)


def launch(graph: Path | None = None, *, sim: str | None = None, seed: int = 0, duration_s: float | None = None, time_scale: float = 1.0, secure: str = "usrpwd", kills: list[str] = (), restart: bool = True, run_dir: Path | None = None, fault: str | None = None) -> dict:
    """Run a graph distributed and return the summary (see the module docstring)."""
    if not (0 < time_scale <= 1000):
        raise InputError(f"--time-scale must be in (0, 1000], got {time_scale}")
    if secure not in ("none", "usrpwd", "tls"):
        raise InputError(f"--secure must be none, usrpwd or tls, got {secure!r}")
    rd = Path(run_dir) if run_dir is not None else Path(tempfile.mkdtemp(prefix="forkpilot-launch-"))
    rd.mkdir(parents=True, exist_ok=True)
    scoring = None
    scenario_graph = None
    if fault is not None:
        from forkpilot.deploy.scenarios import get_scenario, graph_path

        sc = get_scenario(fault)
        duration_s = sc.duration_s if duration_s is None else duration_s
        scenario_graph = sc.graph
        if graph is None and sc.graph != "truck":
            graph = graph_path(sc.graph)
        sim = sim or sc.sim
    if graph is None:
        gpath, duration_s, scoring = truck_graph_like_run(sim or "campus", seed, duration_s, rd)
    else:
        gpath = Path(graph)
        if not gpath.is_file():
            raise InputError(f"graph file {gpath} not found")
        if duration_s is None:
            duration_s = 30.0
    if not (0 < duration_s <= 24 * 3600):
        raise InputError(f"--duration must be in (0, 86400] s, got {duration_s}")
    sup = Supervisor(gpath, sim=sim, seed=seed, duration_s=duration_s, time_scale=time_scale, secure=secure, kills=[], restart=restart, run_dir=rd, scoring=scoring, fault=fault)
    sup.kills = _parse_kills(list(kills), [n.name for n in sup.graph.nodes])
    return sup.run()


def launch_command(
    graph: Path = typer.Argument(None, help="Graph YAML (default: the shipped truck graph)."),
    sim: str = typer.Option(None, "--sim", help="Simulator scenario (e.g. campus), passed to the simulator node."),
    seed: int = typer.Option(0, "--seed", help="Seed passed to every node that takes one."),
    duration: float = typer.Option(None, "--duration", help="Simulated time to run, in seconds (default: as forkpilot run, the route at two thirds of the cruise speed + 60 s; 30 s for a GRAPH file)."),
    time_scale: float = typer.Option(1.0, "--time-scale", help="Run K times faster than real time (when the machine keeps up)."),
    secure: str = typer.Option("usrpwd", "--secure", help="Locked-down bus: usrpwd, tls (needs openssl) or none."),
    kill: list[str] = typer.Option([], "--kill", help="Kill NODE at simulated SECONDS (NODE@SECONDS, repeatable)."),
    no_restart: bool = typer.Option(False, "--no-restart", help="Leave a dead node down instead of restarting it."),
    run_dir: Path = typer.Option(None, "--run-dir", help="Where process logs and configs go (default: a new temp dir)."),
    fault: str = typer.Option(None, "--fault", help="Inject a named fault scenario live (forkpilot fault list) and check its reaction."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON document."),
) -> None:
    """Run the graph with one process per node over Zenoh on loopback, supervised, and summarise."""
    summary = launch(graph, sim=sim, seed=seed, duration_s=duration, time_scale=time_scale, secure=secure, kills=kill, restart=not no_restart, run_dir=run_dir, fault=fault)
    if as_json:
        from forkpilot.deploy.cli import _clean

        typer.echo(json.dumps(_clean(summary), default=str, allow_nan=False))
        return
    la = summary["launch"]
    typer.echo(f"launch {'completed' if la['completed'] else 'INCOMPLETE'}: {la['simulated_s']:.1f} s simulated, secure={la['secure']}, logs in {la['run_dir']}")
    for k, v in summary.items():
        if k != "launch":
            typer.echo(f"  {k}: {v}")
    for name, p in la["processes"].items():
        typer.echo(f"  process {name}: restarts {p['restarts']}, exits {p['exit_codes']}, steps {p.get('steps', '-')}, overruns {p.get('overruns', '-')}")
    for r in la["kill_reactions"]:
        lost = "-" if r["token_lost_after_s"] is None else f"{r['token_lost_after_s'] * 1e3:.0f} ms"
        missed = r["reaction_periods_from_missed_output"]
        n = "none" if r["reaction_periods"] is None else (
            f"{r['reaction_periods']:.1f} of its {r['period_s'] * 1e3:g} ms periods after the kill"
            + ("" if missed is None else f", {missed:.1f} after its first missed output")
            + f" ({r['reaction']})"
        )
        stopped = "-" if r["stopped_after_s"] is None else f"{r['stopped_after_s']:.2f} s"
        typer.echo(f"  killed {r['node']} at {r['killed_at_s']:.2f} s: token lost after {lost}, reaction after {n}, stopped after {stopped}")
