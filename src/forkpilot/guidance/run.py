"""``forkpilot run``: the whole truck on the local bus against the simulator, scored from ground truth.

The graph is ``forkpilot/graphs/truck.yaml`` with the run's parameters written into the node
params (scenario, seed, speed, start pose, lane); the filled-in graph is what the MCAP log embeds,
so ``forkpilot replay LOG --node NAME`` rebuilds every node exactly as it ran.

Scoring uses only ``sim/truth`` (and the scenario's geometry for plots): perception is never fed
ground truth. Interpretation of the summary:

- ``completed``: the truck covered the route (a closed loop once round from its start, an open
  road to 5 m before its end) with no collision, and no latched emergency stop ended the run;
- ``mean_abs_cross_track_m`` / ``max_abs_cross_track_m``: |offset| of P from the lane centre (the
  simulator's reference path), averaged over time while the truck moves (speed > 0.05 m/s);
- ``collisions``: separate contacts of the footprint with an obstacle (rising edges);
- ``min_clearance_m``: least distance between the footprint and any obstacle over the run;
- ``off_road_m``: how far the footprint's outer side went past the road's edge at the worst moment
  (0 when the truck stayed on the road), from the cross-track, the lane's offset from the road's
  centre line and the truck's half width;
- ``emergency_stops``: latched emergency stops of the safety node;
- ``unanswered_hazards``: times a true obstacle stood inside the stopping distance on the arc being
  driven (checked every 0.1 s from ground truth) and the safety node had not demanded a stop within
  its response time — the "a stop whenever an obstacle appears closer than the stopping distance"
  target, which wants 0;
- ``mean_speed_mps``: distance / duration; ``real_time_factor``: simulated / wall-clock seconds.

Mission parameters the truck is given, not perceives: its start pose (dead reckoning starts
there, as a truck set down at a known dock) and the lane to keep, i.e. the offset from the verge
(a quarter of the road width: the lane centre in the scenario's traffic side) and how far it may
move off it round an obstacle: staying on the asphalt, and keeping the verge in the camera's view
8 m ahead, the far end of the active zone (a shift of 2.5 m on the campus put the right verge out of the image, the vision lost it
and the truck stopped beside the obstacle when its memory ran out).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from forkpilot.bus import schema as s
from forkpilot.errors import ConfigError

SENSORS = ("camera", "sonar", "ir")
EDGE_MARGIN_M = 0.25  # the footprint keeps this far inside the asphalt when shifting round an obstacle
VIEW_X_M = 8.0  # while skirting, the verge must stay in the camera's view this far ahead of P ...
VIEW_MARGIN_M = 0.3  # ... by this much inside the image edge


@dataclass
class RunOptions:
    scenario: str = "campus"
    seed: int = 0
    speed_mps: float | None = None
    duration_s: float | None = None
    log: str | None = None
    report: str | None = None
    sensors: tuple[str, ...] = SENSORS
    tracker: str | None = None
    spec: str | None = None
    config: str | None = None
    log_topics: str | None = None  # --log-topics: see log_selection(); None: DEFAULT_LOG_TOPICS


#: What ``forkpilot run --log`` keeps unless told otherwise: every logged topic but the raw sonar
#: waveforms (64 % of the raw bytes, nothing Foxglove can show), and the 800 x 800 float32 sonar grid
#: (raw + its Foxglove copy: the other half) at 0.5 Hz, the rate at which path generation takes it
#: (``path.grid_period_s``), so that replaying path generation on such a log stays exact.
DEFAULT_LOG_TOPICS = "*,!sensors/sonar,sonar/grid@0.5"


def log_selection(spec: str) -> dict[str, float]:
    """``--log-topics``: comma-separated globs over the registry's logged topics, applied in order:
    ``PATTERN`` logs the matching topics, ``!PATTERN`` drops them, ``PATTERN@HZ`` logs them at most
    HZ times a second (a message is kept when at least 1/HZ after the last kept one, by its own
    time). Returns {topic: minimum interval [s]} (0: every message). A pattern that matches no
    topic, or a bad rate, is an error naming it."""
    from fnmatch import fnmatchcase

    from forkpilot.bus.registry import TOPICS

    names = [n for n, t in TOPICS.items() if t.logged]
    keep: dict[str, float] = {}
    tokens = [t.strip() for t in spec.split(",") if t.strip()]
    if not tokens:
        raise ConfigError("--log-topics: empty (give globs such as 'vehicle/*,guidance/*', or '*' for every logged topic)")
    for tok in tokens:
        drop = tok.startswith("!")
        pat, _, rate = (tok[1:] if drop else tok).partition("@")
        interval = 0.0
        if rate:
            try:
                hz = float(rate)
            except ValueError:
                hz = -1.0
            if drop or not (0.0 < hz <= 1000.0) or not math.isfinite(hz):
                raise ConfigError(f"--log-topics: {tok!r}: a rate is '@HZ' with 0 < HZ <= 1000 on a pattern that logs")
            interval = 1.0 / hz
        hit = [n for n in names if fnmatchcase(n, pat)]
        if not hit:
            raise ConfigError(f"--log-topics: {pat!r} matches no logged topic (known: {', '.join(sorted(names))})")
        for n in hit:
            if drop:
                keep.pop(n, None)
            else:
                keep[n] = interval
    return keep


class ThinnedRecorder:
    """The recorder behind a topic selection: forwards a message of a kept topic when its own time
    is at least the topic's interval after the last one forwarded (every message at interval 0)."""

    def __init__(self, recorder, keep: dict[str, float]):
        self.recorder = recorder
        self.interval_ns = {t: int(round(v * 1e9)) for t, v in keep.items()}
        self._last: dict[str, int] = {}

    def write(self, topic, msg, log_time_ns=None, data=None):
        iv = self.interval_ns.get(topic)
        if iv is None:
            return
        if iv > 0:
            last = self._last.get(topic)
            if last is not None and msg.t_ns - last < iv:
                return
            self._last[topic] = msg.t_ns
        self.recorder.write(topic, msg, log_time_ns, data)


def template_text() -> str:
    from importlib import resources

    return resources.files("forkpilot.graphs").joinpath("truck.yaml").read_text()


@dataclass
class Mission:
    """What the run gives the truck (see module docstring), derived from the scenario."""

    side: str
    verge_offset_m: float
    max_shift_interior_m: float
    max_shift_verge_m: float
    start: tuple[float, float, float]
    route_m: float
    closed: bool
    start_s_m: float


def mission_for(scenario, spec) -> Mission:
    from forkpilot.sim.road import Road

    rs = scenario.road
    road = Road.from_segments(rs.start_x_m, rs.start_y_m, math.radians(rs.start_heading_deg), [(g.length_m, g.curvature_1pm) for g in rs.segments], closed=rs.closed)
    side = "right" if rs.traffic == "right" else "left"
    sgn = -1.0 if side == "right" else 1.0
    lane = sgn * rs.width_m / 4.0
    st = scenario.start
    # the simulator places the truck at arc length s of the lane (not of the centre line: in a bend
    # they differ by the lane offset x the angle turned), so dead reckoning starts from the same pose
    x, y, h = road.offset(lane).point_at(st.s_m, st.lateral_offset_m)
    half = spec.geometry.width_m / 2.0
    verge_off = rs.width_m / 4.0
    route = road.length_m if rs.closed else max(0.0, road.length_m - st.s_m - 5.0)
    cam = spec.sensors.camera
    edge_px = cam.cx if side == "right" else cam.width - cam.cx  # columns from the centre to the verge's image edge
    in_view = (VIEW_X_M - cam.x_m) * edge_px / cam.fx - VIEW_MARGIN_M
    interior = min(rs.width_m - verge_off - half - EDGE_MARGIN_M, in_view - verge_off)
    return Mission(
        side=side,
        verge_offset_m=verge_off,
        max_shift_interior_m=max(0.0, interior),
        max_shift_verge_m=max(0.0, verge_off - half - EDGE_MARGIN_M),
        start=(x, y, h + math.radians(st.heading_error_deg)),
        route_m=route,
        closed=rs.closed,
        start_s_m=st.s_m,
    )


def build_graph_text(opts: RunOptions, mission: Mission) -> str:
    """The truck graph with this run's parameters in its node params."""
    data = yaml.safe_load(template_text())
    nodes = {n["name"]: n for n in data["nodes"]}
    unknown = [x for x in opts.sensors if x not in SENSORS]
    if unknown:
        raise ConfigError(f"--sensors: unknown sensor {unknown[0]!r} (choose from {', '.join(SENSORS)})")
    if "camera" not in opts.sensors:
        raise ConfigError("--sensors: the camera is required (the vision node's verge is the road reference)")
    sim = nodes["simulator"]
    sim["params"] = {"scenario": opts.scenario, "seed": int(opts.seed)}
    if opts.log and "sensors/camera" in log_selection(opts.log_topics if opts.log_topics is not None else DEFAULT_LOG_TOPICS):
        # a logged camera is looked at in Foxglove: whole frames (the road tracker's rows are the same bytes)
        sim["params"]["whole_frames"] = True
    x, y, th = mission.start
    nodes["dead_reckoning"]["params"] = {"x_m": float(x), "y_m": float(y), "theta_rad": float(th)}
    nodes["vision"]["params"] = {"side": mission.side}
    over: dict = {"path": {"verge_side": mission.side, "verge_offset_m": float(mission.verge_offset_m)}}
    if mission.side == "right":
        over["path"].update(max_shift_left_m=float(mission.max_shift_interior_m), max_shift_right_m=float(mission.max_shift_verge_m))
    else:
        over["path"].update(max_shift_left_m=float(mission.max_shift_verge_m), max_shift_right_m=float(mission.max_shift_interior_m))
    if opts.speed_mps is not None:
        over["path"]["cruise_speed_mps"] = float(opts.speed_mps)
    if opts.tracker:
        over["tracking"] = {"method": opts.tracker}
    required = ["vehicle/odometry"] + (["sonar/echoes"] if "sonar" in opts.sensors else []) + (["ir/obstacles"] if "ir" in opts.sensors else [])
    over["safety"] = {"required_inputs": required}
    proposals = ["guidance/proposal"] + (["ir/proposal"] if "ir" in opts.sensors else []) + (["sonar/proposal"] if "sonar" in opts.sensors else []) + ["vision/proposal"]
    # A sensor left out takes its proposal with it: the central unit's slow-down watch must not name
    # a topic that no node of this graph publishes (the config refuses that).
    from forkpilot.guidance.config import resolve

    watched = {"vehicle/odometry", "safety/demand", *proposals}
    central_slow = {t: n for t, n in resolve(opts.config).central.slow_after_periods.items() if t in watched}
    over["central"] = {"proposal_topics": proposals, "slow_after_periods": central_slow}
    for name in ("path_generation", "path_tracking", "safety", "central_unit"):
        p = {"overrides": over}
        if opts.spec:
            p["spec"] = opts.spec
        if opts.config:
            p["config"] = opts.config
        nodes[name]["params"] = p
    cu_inputs = {t: "latest" for t in proposals}
    cu_inputs.update({"safety/demand": "latest", "vehicle/odometry": "latest"})
    nodes["central_unit"]["inputs"] = cu_inputs
    keep = []
    for n in data["nodes"]:
        if n["name"] == "sonar" and "sonar" not in opts.sensors:
            continue
        if n["name"] == "infrared" and "ir" not in opts.sensors:
            continue
        keep.append(n)
    data["nodes"] = keep
    return yaml.safe_dump(data, sort_keys=False)


@dataclass
class Scorer:
    """Bus observer: keeps what the summary and the report need, nothing per frame beyond that."""

    route_m: float
    closed: bool
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)
    y: list = field(default_factory=list)
    th: list = field(default_factory=list)
    cross: list = field(default_factory=list)
    speed: list = field(default_factory=list)
    route_s: list = field(default_factory=list)
    clearance: list = field(default_factory=list)
    progress_m: float = 0.0
    collisions: int = 0
    emergency_stops: int = 0
    collision_points: list = field(default_factory=list)
    verges: list = field(default_factory=list)  # (t_ns, valid, lookahead, lateral)
    last_grid: s.OccupancyGrid | None = None
    wins: Counter = field(default_factory=Counter)
    limits: Counter = field(default_factory=Counter)
    levels: Counter = field(default_factory=Counter)
    stops: list = field(default_factory=list)  # (t_s, cause)
    paths: list = field(default_factory=list)
    hazard: object = None  # callable(t_s, pose, speed, yaw_rate) -> (gap_m, stop_m) from the true obstacles
    hazard_events: int = 0  # obstacle inside the stopping distance, not answered by a stop in time
    hazard_checks: int = 0
    response_s: float = 0.3
    lane_m: float = 0.0  # the lane centre's offset from the road's centre line (left +)
    road_half_m: float = math.inf  # half the road's width
    truck_half_m: float = 0.0  # half the truck's width
    off_road_m: float = 0.0
    reversals: int = 0  # path generation's back-offs, counted where its path turns to "reversing"
    _hazard_since: float | None = None
    _prev_th: float | None = None
    _in_collision: bool = False
    _estop: bool = False
    _last_s: float | None = None
    _moving: bool = False
    _last_cmd: s.ActuatorCommand | None = None
    _last_demand: s.SafetyDemand | None = None
    _verge_invalid_since: float | None = None
    _path_state: str = "none"
    _path_reason: str = ""

    def __call__(self, topic: str, msg, t_ns: int) -> None:
        if topic == "sim/truth":
            self._truth(msg)
        elif topic == "vehicle/actuator_command":
            self._last_cmd = msg
            self.wins[msg.source.split(":")[0]] += 1
            for lim in msg.limits:
                self.limits[lim] += 1
        elif topic == "safety/demand":
            self._last_demand = msg
            self.levels[msg.level] += 1
            if msg.level == "estop" and not self._estop:
                self.emergency_stops += 1
            self._estop = msg.level == "estop"
        elif topic == "vision/verge":
            self.verges.append((msg.t_ns, bool(msg.valid), tuple(msg.lookahead_m), tuple(msg.lateral_m)))
            if msg.valid:
                self._verge_invalid_since = None
            elif self._verge_invalid_since is None:
                self._verge_invalid_since = msg.t_ns * 1e-9
        elif topic == "sonar/grid":
            self.last_grid = msg
        elif topic == "guidance/path":
            self._path_state = "invalid" if not msg.valid else ("empty" if not msg.xs else "ok")
            reason = msg.reason or ""
            if reason.startswith("reversing") and not self._path_reason.startswith("reversing"):
                self.reversals += 1
            self._path_reason = reason
            if msg.valid and msg.xs and (not self.paths or msg.t_ns - self.paths[-1][0] >= 2_000_000_000):
                self.paths.append((msg.t_ns, msg.xs, msg.ys))

    def _truth(self, g: s.GroundTruth) -> None:
        ts = g.t_ns * 1e-9
        self.t.append(ts)
        self.x.append(g.pose.x_m)
        self.y.append(g.pose.y_m)
        self.th.append(g.pose.theta_rad)
        self.cross.append(g.cross_track_m)
        self.off_road_m = max(self.off_road_m, abs(self.lane_m + g.cross_track_m) + self.truck_half_m - self.road_half_m)
        self.speed.append(g.speed_mps)
        self.clearance.append(g.min_clearance_m)
        if self._last_s is not None:
            ds = g.route_s_m - self._last_s
            if self.closed and self.route_m > 0:
                ds = math.remainder(ds, self.route_m)
            if abs(ds) < 5.0:  # a jump means a re-projection onto another part of the route
                self.progress_m += ds
        self._last_s = g.route_s_m
        self.route_s.append(self.progress_m)
        if g.collision and not self._in_collision:
            self.collisions += 1
            self.collision_points.append((g.pose.x_m, g.pose.y_m))
        self._in_collision = bool(g.collision)
        if self.hazard is not None and len(self.t) % 10 == 0 and self._prev_th is not None:
            self._check_hazard(ts, g)
        self._prev_th = g.pose.theta_rad
        moving = abs(g.speed_mps) > 0.2
        if self._moving and abs(g.speed_mps) < 0.05:
            self.stops.append((ts, self._stop_cause(ts)))
            self._moving = False
        elif moving:
            self._moving = True

    def _check_hazard(self, ts: float, g: s.GroundTruth) -> None:
        """Every 0.1 s: is a true obstacle inside the stopping distance on the arc being driven?
        If so, the safety node must demand a stop (or an emergency stop) within its response time."""
        yaw_rate = math.remainder(g.pose.theta_rad - self._prev_th, 2 * math.pi) / 0.01
        gap, d_stop = self.hazard(ts, g.pose, g.speed_mps, yaw_rate)
        self.hazard_checks += 1
        answered = self._last_demand is not None and self._last_demand.level in ("stop", "estop")
        if gap < d_stop and abs(g.speed_mps) > 0.1 and not answered:
            if self._hazard_since is None:
                self._hazard_since = ts
            elif ts - self._hazard_since > self.response_s and self._hazard_since >= 0:
                self.hazard_events += 1
                self._hazard_since = -1.0  # counted; wait for the hazard to clear
        else:
            self._hazard_since = None

    def _stop_cause(self, ts: float) -> str:
        cmd, dem = self._last_cmd, self._last_demand
        if dem is not None and dem.level == "estop":
            return "estop"
        if dem is not None and dem.level == "stop":
            return "safety: " + (dem.reason.split(" (")[0].split(":")[0] if dem.reason else "stop")
        vision_lost = self._verge_invalid_since is not None and ts - self._verge_invalid_since > 0.5
        if self._path_state == "invalid" or (vision_lost and self._path_state != "empty"):
            return "vision lost"
        if self._path_state in ("empty", "ok") and self._path_reason.startswith("yielding"):
            return "yielding to a mover"
        if self._path_state == "empty":
            return "no free path"
        if cmd is not None and cmd.source:
            return f"proposal: {cmd.source}"
        return "other"

    @property
    def completed_route(self) -> bool:
        return self.progress_m >= self.route_m - 1.0


def run(opts: RunOptions, progress=None) -> dict:
    """Run one scenario; returns the summary (the JSON keys of ``forkpilot run --json``) plus, under
    ``"_scorer"`` and ``"_mission"``, what the report needs."""
    from forkpilot.bus.graph import build_nodes, graph_from_text
    from forkpilot.bus.local import LocalBus, node_name
    from forkpilot.guidance.config import resolve, resolve_spec
    from forkpilot.sim.scenario import load_scenario

    spec = resolve_spec(opts.spec)
    scenario = load_scenario(opts.scenario)
    mission = mission_for(scenario, spec)
    speed = opts.speed_mps if opts.speed_mps is not None else None
    if speed is not None and not (0.0 < speed <= spec.drive.max_speed_mps):
        raise ConfigError(f"--speed {speed} out of range (allowed: > 0 and <= {spec.drive.max_speed_mps}, the truck's maximum)")
    cruise = speed if speed is not None else _default_speed(opts)
    duration = opts.duration_s if opts.duration_s is not None else default_duration_s(mission.route_m, cruise)
    if duration <= 0:
        raise ConfigError(f"--duration {duration} must be > 0")
    text = build_graph_text(opts, mission)
    graph = graph_from_text(text, "truck graph (filled in by forkpilot run)")
    nodes = build_nodes(graph)
    scorer = Scorer(
        route_m=mission.route_m,
        closed=mission.closed,
        response_s=spec.safety.response_time_s,
        lane_m=(-1.0 if mission.side == "right" else 1.0) * scenario.road.width_m / 4.0,
        road_half_m=scenario.road.width_m / 2.0,
        truck_half_m=spec.geometry.width_m / 2.0,
    )
    sim_node = next((n for n in nodes if hasattr(n, "world")), None)
    if sim_node is not None:
        scorer.hazard = _hazard_probe(sim_node.world, spec, resolve(opts.config))
    until_ns = int(round(duration * 1e9))
    rec = None
    keep = log_selection(opts.log_topics if opts.log_topics is not None else DEFAULT_LOG_TOPICS)
    if opts.log:
        from forkpilot.bus.recorder import Recorder

        Path(opts.log).parent.mkdir(parents=True, exist_ok=True)
        rec = Recorder(opts.log, topics=set(keep), graph_text=text, node_order=[node_name(n) for n in nodes], start_ns=0)
        rec.__enter__()
    bus = LocalBus(nodes, recorder=ThinnedRecorder(rec, keep) if rec is not None else None, observers=[scorer])
    wall0 = time.perf_counter()
    chunk_ns = 1_000_000_000
    t_ns = 0
    estop_since = None
    try:
        while t_ns < until_ns:
            t_ns = min(until_ns, t_ns + chunk_ns)
            bus.run(t_ns)
            if progress is not None:
                progress(t_ns * 1e-9, duration, scorer.progress_m, mission.route_m)
            if scorer.completed_route:
                break
            if scorer._estop:
                estop_since = t_ns if estop_since is None else estop_since
                if t_ns - estop_since >= 2_000_000_000 and abs(scorer.speed[-1] if scorer.speed else 0.0) < 0.01:
                    break  # latched: nothing restarts the truck
    finally:
        if rec is not None:
            rec.end_ns = bus.now_ns
            rec.__exit__(None, None, None)
    wall = time.perf_counter() - wall0
    summary = summarise(opts, scorer, bus.now_ns * 1e-9, wall)
    summary["_scorer"] = scorer
    summary["_mission"] = mission
    summary["_scenario"] = scenario
    if opts.report:
        from forkpilot.guidance.report import write_report

        summary["report_files"] = write_report(opts.report, summary, spec)
    return summary


def _hazard_probe(world, spec, cfg):
    """Scoring only: the gap from the footprint's front edge to the nearest *true* obstacle inside
    the corridor of the arc being driven, and the stopping distance at the true speed (the same
    fields the safety node uses, fed with ground truth instead of perception)."""
    from forkpilot.guidance.geometry import densify_polygon, truck_from_world
    from forkpilot.guidance.safety import SafetyNode

    probe = SafetyNode(spec, cfg)

    def hazard(t_s, pose, speed, yaw_rate):
        pts = []
        for solid in world.solids_at(t_s):
            if not solid.obstacle:
                continue
            fp = solid.footprint()
            c = fp.mean(axis=0)
            if math.hypot(c[0] - pose.x_m, c[1] - pose.y_m) > 12.0 + solid.bound_radius_m:
                continue
            pts.append(truck_from_world((pose.x_m, pose.y_m, pose.theta_rad), densify_polygon(tuple(fp[:, 0]), tuple(fp[:, 1]), 0.1)))
        if not pts:
            return math.inf, 0.0
        k = yaw_rate / speed if abs(speed) > 0.05 else 0.0
        d_stop = probe.fields(abs(speed))[1]
        gap = probe.nearest_gap_m(0, speed, k, [(np.concatenate(pts), 0)], reach_m=d_stop + 0.5, reverse=speed < -0.05)
        return gap, d_stop

    return hazard


def default_duration_s(route_m: float, cruise_mps: float) -> float:
    """The simulated time a run gets when no ``--duration`` is given.

    Interpretation: the budget is a time-out, not a target: a run that completes ends there. A
    route with things on it is not driven at cruise speed all the way: skirts and ramps at reduced
    speed, waits for a walker's gap, stops that clear and a reverse beside an obstacle. The budget
    is the route at two thirds of the cruise speed plus a minute; ``obstacles`` (427 m at 1 m/s,
    700 s) completes in about 540 s (docs/guidance.md), which the former route-at-cruise + 60 s
    (487 s) cut short 51 m before the end.
    """
    return route_m / (cruise_mps * 2.0 / 3.0) + 60.0


def _default_speed(opts: RunOptions) -> float:
    from forkpilot.guidance.config import resolve

    return resolve(opts.config).path.cruise_speed_mps


def summarise(opts: RunOptions, sc: Scorer, duration_s: float, wall_s: float) -> dict:
    speed = np.abs(np.asarray(sc.speed))
    cross = np.abs(np.asarray(sc.cross))
    moving = speed > 0.05
    sel = cross[moving] if moving.any() else cross
    clearance = np.asarray(sc.clearance)
    finite = clearance[np.isfinite(clearance)]
    distance = float(sc.progress_m)
    stops = Counter(c for _, c in sc.stops)
    return {
        "scenario": opts.scenario,
        "seed": int(opts.seed),
        "completed": bool(sc.completed_route and sc.collisions == 0 and sc.emergency_stops == 0),
        "distance_m": round(distance, 3),
        "duration_s": round(duration_s, 3),
        "mean_abs_cross_track_m": round(float(sel.mean()), 4) if len(sel) else None,
        "max_abs_cross_track_m": round(float(sel.max()), 4) if len(sel) else None,
        "collisions": int(sc.collisions),
        "min_clearance_m": round(float(finite.min()), 3) if len(finite) else None,
        "off_road_m": round(max(0.0, float(sc.off_road_m)), 3),
        "emergency_stops": int(sc.emergency_stops),
        "mean_speed_mps": round(distance / duration_s, 3) if duration_s > 0 else 0.0,
        "real_time_factor": round(duration_s / wall_s, 2) if wall_s > 0 else None,
        "route_m": round(sc.route_m, 3),
        "unanswered_hazards": int(sc.hazard_events),
        "stops": int(len(sc.stops)),
        "vision_loss_stops": int(stops.get("vision lost", 0)),
        "stop_causes": dict(stops),
        "command_sources": dict(sc.wins),
        "speed_mps": opts.speed_mps,
        "tracker": opts.tracker,
        "sensors": list(opts.sensors),
        "reversals": int(sc.reversals),  # path generation's back-offs
    }


def public(summary: dict) -> dict:
    """The summary without the private objects the report uses."""
    return {k: v for k, v in summary.items() if not k.startswith("_")}
