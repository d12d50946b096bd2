"""The safety node (paper §2 b): protective fields sized from the speed, fed by near-range sonar and
the infrared virtual obstacles, with a watchdog over its inputs and a latched emergency stop.

Fields (the distance P may still drive along the arc it is driving before the footprint, widened by
``corridor_margin_m`` each side, would touch the obstacle: on a straight, the gap ahead of the front edge):

- stopping distance  d_stop(v)  = v²/(2·a_service) + v·t_response + margin, never below ``min_field_m``;
- emergency field    d_estop(v) = v²/(2·a_emergency) + v·t_response + ``estop_margin_m``;
- slow-down field    d_slow(v)  = ``slow_zone_factor`` · d_stop(v).

An obstacle point whose gap is g gives: g < d_estop -> ``estop`` (latched: no automatic restart, only
:meth:`SafetyNode.reset`); g < d_stop -> ``stop`` (a controlled stop that resumes after the field
has been clear for ``clear_hold_s``); g < d_slow -> ``slow`` with the speed cap v_max(g) that still
stops within the gap (the inverse of d_stop, closed form below), never below ``slow_speed_mps``.

Interpretation: the paper says only that the safety sensors "come into operation in extreme
conditions when there is a risk of collision". We read "risk" as "an obstacle inside the distance
the truck needs to stop", the protective-field practice of industrial trucks (ISO 3691-4), with a
service-braking stop and an emergency stop that an operator must clear.

Interpretation of the sensors: a sonar echo gives a range, not a bearing; the reflector may lie
anywhere on the arc of the beam (mount yaw ± beam half-angle) at that range from the sensor, so the
arc is sampled and every sample tested (conservative: the nearest sample in the corridor counts).
The four transducers of a sensor are treated as one point at the mount (their 0.15 m span is below
the corridor margin). Both the echoes and the IR outlines are aged: their gap is reduced by
speed × age, since the truck has driven towards them since they were measured.

The watchdog: every required input must have arrived, be valid and be younger than its timeout;
otherwise the demand is ``stop`` with the reason (not latched: the truck resumes when the input
returns). Sooner, an input older than ``slow_after_periods`` of its own period gives ``slow`` with a
cap that ramps down at the service deceleration (:mod:`forkpilot.guidance.health`: within three
periods of a node that vanished), lifted when the input is fresh again. The safety node never reads ground truth.
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.guidance.config import resolve, resolve_spec, GuidanceConfig, SafetyConfig, default_config
from forkpilot.guidance.geometry import densify_polygon, swept_gap_m
from forkpilot.vehicle.spec import VehicleSpec, default_spec


def stopping_distance_m(speed_mps: float, decel_mps2: float, response_time_s: float, margin_m: float) -> float:
    """Distance covered from the moment a hazard appears to standstill, plus a margin:
    d = v²/(2a) + v·t_r + margin [m]."""
    v = abs(speed_mps)
    return v * v / (2.0 * decel_mps2) + v * response_time_s + margin_m


def speed_for_gap_mps(gap_m: float, decel_mps2: float, response_time_s: float, margin_m: float) -> float:
    """Largest speed whose stopping distance fits in ``gap_m``: the positive root of
    v²/(2a) + v·t_r + margin = gap, v = a·(−t_r + √(t_r² + 2(gap − margin)/a)); 0 when gap <= margin."""
    room = gap_m - margin_m
    if room <= 0.0:
        return 0.0
    a, t = decel_mps2, response_time_s
    # the same root written without the cancellation of −t + √(t² + ...) at small gaps
    return 2.0 * room / (t + math.sqrt(t * t + 2.0 * room / a))


class SafetyNode(NodeCore):
    """Protective fields and watchdog -> ``safety/demand``."""

    name = "safety"

    def __init__(self, spec: VehicleSpec | str | None = None, config: GuidanceConfig | str | None = None, overrides: dict | None = None, required_inputs: tuple[str, ...] | None = None):
        self.spec = resolve_spec(spec)
        self.cfg: SafetyConfig = resolve(config, overrides).safety
        self.period_s = self.cfg.period_s
        self.required = tuple(required_inputs) if required_inputs is not None else self.cfg.required_inputs
        for topic in self.required:
            if topic not in self.cfg.watchdog_timeout_s:
                from forkpilot.errors import ConfigError

                raise ConfigError(f"safety.watchdog_timeout_s has no timeout for required input {topic!r}")
        self.inputs = {"vehicle/odometry": "latest", "sonar/echoes": "latest", "ir/obstacles": "latest"}
        self.outputs = ("safety/demand",)
        self.latched: str | None = None  # reason of the emergency stop, until reset()
        self.emergency_stops = 0
        self._stop_since_ns: int | None = None
        self._last_blocked_ns: int | None = None
        g = self.spec.geometry
        self._half_width = g.width_m / 2.0 + self.cfg.corridor_margin_m
        self._front = g.front_m
        self._rear = -g.rear_overhang_m
        son = self.spec.sensors.sonar
        k = self.cfg.sonar_arc_samples
        offs = np.linspace(-son.beam_half_angle_rad, son.beam_half_angle_rad, k) if k > 1 else np.zeros(1)
        self._sonar_dirs = [
            (m.x_m, m.y_m, np.cos(m.yaw_rad + offs), np.sin(m.yaw_rad + offs)) for m in son.mounts
        ]
        self.last_fields: dict[str, float] = {}
        from forkpilot.guidance.health import LateInputs

        self.late = LateInputs({t: n for t, n in self.cfg.slow_after_periods.items() if t in self.required}, self.spec.drive.max_decel_mps2)

    # ------------------------------------------------------------------ fields
    def fields(self, speed_mps: float) -> tuple[float, float, float]:
        """(d_estop, d_stop, d_slow) [m] ahead of the front edge for a speed."""
        sp, dr = self.spec.safety, self.spec.drive
        d_stop = max(self.cfg.min_field_m, stopping_distance_m(speed_mps, dr.max_decel_mps2, sp.response_time_s, sp.margin_m))
        d_estop = stopping_distance_m(speed_mps, dr.emergency_decel_mps2, sp.response_time_s, self.cfg.estop_margin_m)
        return d_estop, d_stop, sp.slow_zone_factor * d_stop

    def obstacle_points(self, echoes: s.Echoes | None, obstacles: s.VirtualObstacles | None, corroborated: bool = False) -> list[tuple[np.ndarray, int]]:
        """Candidate obstacle points in the truck frame with the time they were measured. With
        ``corroborated``, only echoes that another transducer of the same sensor also heard within
        ``estop_corroborate_m`` of the same range (the paper's grouping across transducers)."""
        out: list[tuple[np.ndarray, int]] = []
        son = self.spec.sensors.sonar
        if echoes is not None and echoes.valid:
            pts = []
            usable = [e for e in echoes.echoes if math.isfinite(e.range_m) and son.min_range_m <= e.range_m <= son.max_range_m and 0 <= e.channel // 4 < len(self._sonar_dirs)]
            for e in usable:
                sensor = e.channel // 4
                if corroborated and not any(o.channel != e.channel and o.channel // 4 == sensor and abs(o.range_m - e.range_m) <= self.cfg.estop_corroborate_m for o in usable):
                    continue
                mx, my, cx, cy = self._sonar_dirs[sensor]
                pts.append(np.stack([mx + e.range_m * cx, my + e.range_m * cy], axis=1))
            if pts:
                out.append((np.concatenate(pts), echoes.t_ns))
        if obstacles is not None and obstacles.valid:
            pts = [densify_polygon(p.xs, p.ys, 0.1) for p in obstacles.obstacles if len(p.xs) == len(p.ys) and len(p.xs) > 0]
            pts = [p for p in pts if len(p) and np.isfinite(p).all()]
            if pts:
                out.append((np.concatenate(pts), obstacles.t_ns))
        return out

    def nearest_gap_m(self, t_ns: int, speed_mps: float, curvature_1pm: float, sources: list[tuple[np.ndarray, int]], reach_m: float | None = None, reverse: bool = False) -> float:
        """Smallest gap [m]: how far P may drive on along the current arc before the footprint,
        widened by ``corridor_margin_m`` each side, touches an obstacle point
        (:func:`~forkpilot.guidance.geometry.swept_gap_m`); ``inf`` when nothing is touched within
        ``reach_m`` (default: the slow field plus what the oldest input may have aged). A point
        already inside the widened footprint has gap 0; ageing (speed × age) may make it negative.

        Interpretation: the field is the area the footprint sweeps, not a band round P's arc. On a
        straight or a gentle bend the two agree (the gap is the distance from the front edge); on
        the tight ramps of a skirt at a crawl (R ≈ 0.6 m) a band of the footprint's half-width round
        P's arc holds the centre of the turn, where nothing moves, and counted a box beside the
        truck as "ahead" (the one unanswered hazard of `obstacles`, docs/guidance.md).

        ``reverse``: the truck moves backwards (along the same arc of steering curvature κ): the
        footprint sweeps towards its rear, tested as the mirror image (x → −x, the rear edge in
        front) of driving forwards; the gap is then how far P may back before touching."""
        if reach_m is None:
            reach_m = self.fields(speed_mps)[2] + abs(speed_mps) * 1.0 + 0.5
        best = math.inf
        rear, front = (-self._front, -self._rear) if reverse else (self._rear, self._front)
        for pts, t_meas in sources:
            age_s = max(0.0, (t_ns - t_meas) * 1e-9)
            aged = abs(speed_mps) * age_s
            p = np.asarray(pts, dtype=float).reshape(-1, 2)
            if reverse:
                p = p * np.array([-1.0, 1.0])
            gap = swept_gap_m(p, curvature_1pm, rear, front, self._half_width, reach_m + aged) - aged
            best = min(best, gap)
        return best

    # ------------------------------------------------------------------ watchdog
    def _watchdog(self, t_ns: int, inputs) -> str | None:
        for topic in self.required:
            msg = inputs.get(topic)
            if msg is None:
                return f"watchdog: no {topic} yet"
            if not msg.valid:
                why = getattr(msg, "reason", None)
                return f"watchdog: {topic} invalid" + (f" ({why})" if why else "")
            age_s = (t_ns - msg.t_ns) * 1e-9
            if age_s > self.cfg.watchdog_timeout_s[topic]:
                return f"watchdog: {topic} stale ({age_s * 1e3:.0f} ms)"
        return None

    def reset(self) -> None:
        """Operator reset of a latched emergency stop."""
        self.latched = None
        self._stop_since_ns = None

    def update(self, t_ns, inputs):
        demand = self._decide(t_ns, inputs)
        return {"safety/demand": demand}

    def _decide(self, t_ns: int, inputs) -> s.SafetyDemand:
        vmax = self.spec.drive.max_speed_mps
        odom = inputs.get("vehicle/odometry")
        speed = abs(odom.speed_mps) if (odom is not None and odom.valid) else vmax
        if odom is not None and odom.valid and abs(odom.speed_mps) > 0.05:
            curvature = odom.yaw_rate_radps / odom.speed_mps
        elif odom is not None and odom.valid:
            curvature = math.tan(max(-1.5, min(1.5, odom.steer_rad))) / self.spec.geometry.wheelbase_m
        else:
            curvature = 0.0
        d_estop, d_stop, d_slow = self.fields(speed)
        echoes, ir = inputs.get("sonar/echoes"), inputs.get("ir/obstacles")
        # Interpretation: the fields lie in the direction of travel. Backing off (path generation's
        # reverse manoeuvre) the footprint sweeps backwards: the forward sensors' points are tested
        # against that sweep too (they lie ahead, so they do not hold a truck moving away from them)
        reverse = odom is not None and odom.valid and odom.speed_mps < -0.05
        gap = self.nearest_gap_m(t_ns, speed, curvature, self.obstacle_points(echoes, ir), reverse=reverse)
        self.last_fields = {"gap_m": gap, "estop_m": d_estop, "stop_m": d_stop, "slow_m": d_slow, "speed_mps": speed}
        if self.latched is None and gap < d_estop and speed > 0.05:
            # Interpretation: a latched emergency stop (operator reset) wants the obstacle heard by two
            # transducers of a sensor or seen by the stripe; one transducer's lone echo (a campus run at
            # 2 m/s was stopped for good by one at 1.5 m, on an empty road) gets the controlled stop
            sure = self.nearest_gap_m(t_ns, speed, curvature, self.obstacle_points(echoes, ir, corroborated=True), reverse=reverse)
            if sure < d_estop:
                self.latched = f"obstacle {sure:.2f} m ahead inside the emergency field {d_estop:.2f} m at {speed:.2f} m/s"
                self.emergency_stops += 1
        if self.latched is not None:
            return s.SafetyDemand(t_ns=t_ns, level="estop", speed_limit_mps=0.0, reason=f"emergency stop (latched): {self.latched}")
        why = self._watchdog(t_ns, inputs)
        if why is not None:
            return s.SafetyDemand(t_ns=t_ns, level="stop", speed_limit_mps=0.0, reason=why)
        late_cap, late = self.late.check(t_ns, inputs, speed)
        if gap < d_stop:
            self._last_blocked_ns = t_ns
            return s.SafetyDemand(t_ns=t_ns, level="stop", speed_limit_mps=0.0, reason=f"obstacle {gap:.2f} m ahead inside the stop field {d_stop:.2f} m")
        hold_ns = int(self.cfg.clear_hold_s * 1e9)
        if self._last_blocked_ns is not None and t_ns - self._last_blocked_ns < hold_ns:
            return s.SafetyDemand(t_ns=t_ns, level="stop", speed_limit_mps=0.0, reason="stop field clearing (hold)")
        late_why = "; ".join(f"watchdog: {tp} late ({age * 1e3:.0f} ms): slowing" for tp, age in late)
        if gap < d_slow:
            sp = self.spec.safety
            cap = speed_for_gap_mps(gap, self.spec.drive.max_decel_mps2, sp.response_time_s, sp.margin_m)
            cap = min(vmax, max(self.cfg.slow_speed_mps, cap), late_cap)
            why = f"obstacle {gap:.2f} m ahead inside the slow field {d_slow:.2f} m"
            return s.SafetyDemand(t_ns=t_ns, level="slow", speed_limit_mps=cap, reason=f"{why}; {late_why}" if late else why)
        if late:
            return s.SafetyDemand(t_ns=t_ns, level="slow", speed_limit_mps=min(vmax, late_cap), reason=late_why)
        return s.SafetyDemand(t_ns=t_ns, level="clear", speed_limit_mps=vmax)
