"""The ultrasonic node (paper §2 e, §5): waveforms and odometry in; echoes, reflectors, the HAM grid
and an avoidance proposal out.

:class:`SonarPipeline` is the whole chain for one sweep (echo processing → Table 2 readings → HAM
update) and is shared by the node, ``forkpilot sonar map`` and the corridor evaluation.
:class:`SonarNode` wraps it as a pure :class:`~forkpilot.bus.node.NodeCore`.

Interpretation (nearest obstacles and the proposal): the readings of the last 8 sweeps (the paper's
micro-controller keeps the last 8 complete sweeps) are placed in the world with the odometry pose
of their emission, brought into the current truck frame, and binned by bearing from the truck's
front centre into ``sector_edges_deg``. Nearer than ``stop_distance_m`` in the central sector the
node asks to stop; nearer than ``avoid_distance_m`` it proposes to slow to ``avoid_speed_mps`` and
turn toward the side sector with more clearance, with a curvature growing as the obstacle nears;
otherwise its proposal is ``valid=False`` ("clear") so lower pre-eminences (vision) drive. Stale or
missing odometry or sweeps also give ``valid=False`` with the reason.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.bus.node import Inputs, NodeCore, Outputs
from forkpilot.sonar.config import SonarConfig, default_config, load_config
from forkpilot.sonar.echoes import DetectedEchoes, as_float32, processor_for
from forkpilot.sonar.ham import HamGrid, HamTemplates
from forkpilot.sonar.sensor import SensorProcessor, SensorReading
from forkpilot.sonar.signal import TRANSDUCERS_PER_SENSOR, code_index, point_poses, speed_of_sound_mps

SWEEP_MEMORY = 8


@dataclass(frozen=True)
class SweepResult:
    echoes: DetectedEchoes
    readings: list[SensorReading]
    speed_of_sound_mps: float
    points_world: np.ndarray  # (k, 2) reflector points placed with the pose (empty without a pose)
    reason: str | None = None


class SonarPipeline:
    """Echo processing, Table 2 and HAM for sweeps of one vehicle spec and sonar config."""

    def __init__(self, spec=None, config: SonarConfig | None = None):
        from forkpilot.vehicle.spec import default_spec

        self.spec = spec or default_spec()
        self.cfg = config or default_config()
        sonar = self.spec.sensors.sonar
        self.n_sensors = len(sonar.mounts)
        self.n_channels = self.n_sensors * TRANSDUCERS_PER_SENSOR
        self.sensor = SensorProcessor(sonar.transducer_spacing_m, sonar.beam_half_angle_rad, self.cfg.signal, self.cfg.sensor)
        self.templates = HamTemplates(self.cfg.ham, sonar.min_range_m, sonar.max_range_m, sonar.beam_half_angle_rad)
        self.grid = HamGrid(self.cfg.ham, self.templates)
        self.ends = point_poses(self.spec)  # (sensors, 2, 3) truck frame
        sig = self.cfg.signal
        #: (sensor, code) -> the emitting channel of that sensor sending the code
        self.emitter_of_code = {(e // TRANSDUCERS_PER_SENSOR, code_index(e, sig)): e for e in range(self.n_channels) if e % TRANSDUCERS_PER_SENSOR in sig.emitter_slots}
        self.codes_per_channel = []
        for ch in range(self.n_channels):
            base = (ch // TRANSDUCERS_PER_SENSOR) * TRANSDUCERS_PER_SENSOR
            self.codes_per_channel.append(tuple(sorted({code_index(base + k, sig) for k in sig.emitter_slots})))

    def process(self, waveforms: np.ndarray, fs_hz: float, temperature_c: float, pose: s.Pose2D | None, update_map: bool = True) -> SweepResult:
        if waveforms.ndim != 2 or waveforms.shape[0] != self.n_channels:
            raise ValueError(f"sweep of shape {waveforms.shape}, expected ({self.n_channels}, samples)")
        if not (math.isfinite(fs_hz) and 2.5 * self.cfg.signal.carrier_hz <= fs_hz <= 10e6):
            raise ValueError(f"sampling rate {fs_hz} Hz unusable for a {self.cfg.signal.carrier_hz:g} Hz carrier (needs 2.5 × carrier .. 10 MHz)")
        sig = self.cfg.signal if fs_hz == self.cfg.signal.fs_hz else self.cfg.signal.model_copy(update={"fs_hz": float(fs_hz)})
        proc = processor_for(sig, self.cfg.processing, int(waveforms.shape[1]))
        c = speed_of_sound_mps(temperature_c)
        min_tof = 2.0 * self.spec.sensors.sonar.min_range_m / c
        det = proc.process(waveforms, min_tof_s=min_tof, codes_per_channel=self.codes_per_channel)
        readings = self.sensor.readings(det, c, self.n_sensors)
        pts = np.zeros((0, 2))
        reason = det.reasons[0] if det.reasons else None
        if pose is not None:
            pts = self._place(readings, pose)
            if update_map:
                if self.cfg.ham.follow_truck:
                    # keep every beam of this sweep inside the grid
                    self.grid.follow(pose.x_m, pose.y_m, self.spec.sensors.sonar.max_range_m + self.spec.geometry.length_m + 1.0)
                self._update_map(readings, pose)
        elif update_map:
            reason = "no odometry pose at emission: map not updated"
        return SweepResult(det, readings, c, pts, reason)

    def _end_world(self, sensor: int, end: int, pose: s.Pose2D) -> tuple[float, float, float]:
        ex, ey, eyaw = self.ends[sensor, end]
        ct, st = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        return pose.x_m + ct * ex - st * ey, pose.y_m + st * ex + ct * ey, pose.theta_rad + eyaw

    def _place(self, readings: list[SensorReading], pose: s.Pose2D) -> np.ndarray:
        pts = []
        for r in readings:
            for j, e in ((0, r.a), (1, r.b)):
                if e is None or not math.isfinite(e.range_m):
                    continue
                x, y, h = self._end_world(r.sensor, j, pose)
                a = h + (e.theta_rad or 0.0)
                pts.append((x + e.range_m * math.cos(a), y + e.range_m * math.sin(a)))
        return np.array(pts).reshape(-1, 2)

    def _update_map(self, readings: list[SensorReading], pose: s.Pose2D) -> None:
        first = set()
        for r in readings:  # nearest first: only the first echo of each end clears space before it
            for j, e in ((0, r.a), (1, r.b)):
                if e is None:
                    continue
                x, y, h = self._end_world(r.sensor, j, pose)
                key = (r.sensor, j)
                self.grid.update_end(x, y, h, e.range_m, e.theta_rad, r.kind, vacant=key not in first)
                first.add(key)


def sectors_nearest(points_truck: np.ndarray, front_x_m: float, edges_deg: tuple[float, ...]) -> list[float]:
    """Nearest distance [m] from the truck's front centre in each bearing sector (inf when empty)."""
    out = [math.inf] * (len(edges_deg) - 1)
    if points_truck.size == 0:
        return out
    dx = points_truck[:, 0] - front_x_m
    dy = points_truck[:, 1]
    dist = np.hypot(dx, dy)
    bearing = np.degrees(np.arctan2(dy, dx))
    for i in range(len(out)):
        m = (bearing >= edges_deg[i]) & (bearing < edges_deg[i + 1])
        if m.any():
            out[i] = float(dist[m].min())
    return out


class SonarNode(NodeCore):
    """Pure core of the ultrasonic node."""

    name = "sonar"
    inputs = {"sensors/sonar": "queue", "vehicle/odometry": "latest"}
    outputs = ("sonar/echoes", "sonar/reflectors", "sonar/grid", "sonar/proposal")

    def __init__(self, spec=None, config: SonarConfig | str | None = None):
        cfg = load_config(config) if isinstance(config, str) or config is None else config
        self.pipeline = SonarPipeline(spec, cfg)
        self.cfg = cfg
        self.period_s = cfg.node.period_s
        self.memory: deque[np.ndarray] = deque(maxlen=SWEEP_MEMORY)  # world points per sweep
        self.last_sweep_ns: int | None = None
        self.last_grid_ns: int | None = None
        self._grid_cells: tuple | None = None  # (grid state key, the published cells)
        self.seq = 0
        self.sectors: list[float] = []

    def _pose_for(self, sweep: s.SonarSweep, odom: s.Odometry | None, t_ns: int) -> tuple[s.Pose2D | None, str | None]:
        if sweep.pose is not None:
            return sweep.pose, None
        if odom is None or not odom.valid:
            return None, "no valid odometry"
        if abs(sweep.t_ns - odom.t_ns) > self.cfg.node.odometry_timeout_s * 1e9:
            return None, "odometry older than the sweep by more than odometry_timeout_s"
        return odom.pose, None

    def update(self, t_ns: int, inputs: Inputs) -> Outputs:
        sweeps = inputs.get("sensors/sonar") or []
        odom = inputs.get("vehicle/odometry")
        out: dict[str, list] = {"sonar/echoes": [], "sonar/reflectors": []}
        reason = None
        for sw in sweeps:
            self.seq += 1
            pose, why = self._pose_for(sw, odom, t_ns)
            try:
                wf = as_float32(sw.waveforms.to_numpy())
                res = self.pipeline.process(wf, sw.fs_hz, sw.temperature_c, pose)
            except (ValueError, ArithmeticError) as exc:  # a malformed sweep: report, never crash
                reason = f"sweep {sw.seq} rejected: {exc}"
                out["sonar/echoes"].append(s.Echoes(t_ns=sw.t_ns, valid=False, echoes=(), pose=pose, seq=self.seq))
                continue
            reason = why or res.reason
            det = res.echoes
            c = res.speed_of_sound_mps
            emitter_of_code = self.pipeline.emitter_of_code
            echoes = tuple(
                s.Echo(channel=int(ch), tof_s=float(t), range_m=float(0.5 * c * t), amplitude=float(a), emitter=emitter_of_code.get((int(ch) // TRANSDUCERS_PER_SENSOR, int(k)), -1))
                for ch, k, t, a in zip(det.channel, det.code, det.tof_s, det.amplitude)
            )
            out["sonar/echoes"].append(s.Echoes(t_ns=sw.t_ns, valid=not det.reasons, echoes=echoes, pose=pose, seq=self.seq))
            refl = tuple(
                s.Reflector(
                    sensor=r.sensor,
                    r_a_m=float(r.r_a_m),
                    r_b_m=float(r.r_b_m),
                    theta_a_rad=r.a.theta_rad if r.a else None,
                    theta_b_rad=r.b.theta_rad if r.b else None,
                    kind=r.kind,
                )
                for r in res.readings
            )
            out["sonar/reflectors"].append(s.Reflectors(t_ns=sw.t_ns, valid=True, reflectors=refl, pose=pose, seq=self.seq))
            if pose is not None:
                self.memory.append(res.points_world)
                self.last_sweep_ns = sw.t_ns
        outputs: Outputs = {k: v for k, v in out.items() if v}
        ncfg = self.cfg.node
        if self.last_grid_ns is None or t_ns - self.last_grid_ns >= ncfg.grid_period_s * 1e9:
            g = self.pipeline.grid
            # the cells travel as an immutable copy (2.5 MB for 800 x 800); while no reading has
            # touched the grid and it has not scrolled, the previous copy is the same bytes
            key = (g.updates, g.origin, id(g.cv))
            if self._grid_cells is None or self._grid_cells[0] != key:
                self._grid_cells = (key, s.Array.from_numpy(g.cv))
            outputs["sonar/grid"] = s.OccupancyGrid(t_ns=t_ns, origin_x_m=g.origin[0], origin_y_m=g.origin[1], resolution_m=g.res, cells=self._grid_cells[1])
            self.last_grid_ns = t_ns
        outputs["sonar/proposal"] = self._proposal(t_ns, odom, reason)
        return outputs

    def _proposal(self, t_ns: int, odom: s.Odometry | None, reason: str | None) -> s.CommandProposal:
        ncfg = self.cfg.node
        expiry = t_ns + int(ncfg.proposal_ttl_s * 1e9)

        def invalid(why: str) -> s.CommandProposal:
            return s.CommandProposal(t_ns=t_ns, valid=False, source=self.name, preeminence=int(s.Preeminence.ULTRASONIC), curvature_1pm=0.0, speed_mps=0.0, expiry_ns=expiry, reason=why)

        if odom is None or not odom.valid:
            return invalid("no valid odometry")
        if self.last_sweep_ns is None or t_ns - self.last_sweep_ns > ncfg.odometry_timeout_s * 1e9:
            return invalid(reason or "no recent sonar sweep")
        pts = np.concatenate(list(self.memory)) if self.memory else np.zeros((0, 2))
        p = odom.pose
        ct, st = math.cos(p.theta_rad), math.sin(p.theta_rad)
        d = pts - (p.x_m, p.y_m)
        truck = np.stack([ct * d[:, 0] + st * d[:, 1], -st * d[:, 0] + ct * d[:, 1]], axis=1) if pts.size else pts
        front = self.pipeline.spec.geometry.front_m
        edges = ncfg.sector_edges_deg
        self.sectors = sectors_nearest(truck, front, edges)
        centre = next((i for i in range(len(edges) - 1) if edges[i] <= 0.0 < edges[i + 1]), len(edges) // 2 - 1)
        d0 = self.sectors[centre]
        if d0 < ncfg.stop_distance_m:
            return s.CommandProposal(t_ns=t_ns, source=self.name, preeminence=int(s.Preeminence.ULTRASONIC), curvature_1pm=0.0, speed_mps=0.0, expiry_ns=expiry, stop=True, reason=f"obstacle {d0:.2f} m ahead")
        if d0 < ncfg.avoid_distance_m:
            left = min(self.sectors[centre + 1 :], default=math.inf)
            right = min(self.sectors[:centre], default=math.inf)
            side = 1.0 if left >= right else -1.0
            urgency = 1.0 - (d0 - ncfg.stop_distance_m) / (ncfg.avoid_distance_m - ncfg.stop_distance_m)
            return s.CommandProposal(
                t_ns=t_ns,
                source=self.name,
                preeminence=int(s.Preeminence.ULTRASONIC),
                curvature_1pm=side * ncfg.max_curvature_1pm * urgency,
                speed_mps=ncfg.avoid_speed_mps,
                expiry_ns=expiry,
                reason=f"obstacle {d0:.2f} m ahead, turning {'left' if side > 0 else 'right'}",
            )
        return invalid("clear")
