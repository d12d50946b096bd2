"""The central unit (paper §2 d): proposals from every node, picked by pre-eminence, turned into the
low-level command (steering angle, drive-wheel speed) through the truck's inverse kinematics.

Each step:

1. the safety demand and the odometry must be present, valid and fresh (``central.safety_timeout_s``,
   ``central.odometry_timeout_s``); otherwise the truck stops (controlled) and ``limits`` says why.
   Before that, any of them or of the proposals (once arrived) older than
   ``central.slow_after_periods`` of its own period slows the truck: the speed cap ramps down at the
   service deceleration from the speed of that moment (:mod:`forkpilot.guidance.health`), limit
   ``stale_slow:<topic>``, lifted when the input is fresh again;
2. a proposal is a candidate when it is valid, unexpired (``expiry_ns > t``) and not older than
   ``proposal_max_age_s``, and does not merely report that all is clear (``advisory_reasons``);
   the candidate with the highest pre-eminence wins (safety > infrared >
   ultrasonic > vision > mission, :class:`~forkpilot.bus.schema.Preeminence`); at equal
   pre-eminence a stop request wins, then the topic listed first in ``central.proposal_topics``;
3. the winner's speed is capped by the safety demand (``slow``: its limit; ``stop``: 0 at service
   deceleration; ``estop``: 0 at once, the drive brakes at its emergency deceleration), by the
   vehicle's maximum speed, and by what the drive wheel can give at that steering angle
   (|ω|R <= v_max, since the front wheel runs faster than P in a bend);
4. jerk, acceleration and deceleration limits (the vehicle room's :class:`TractionLimiter`);
5. (v, κ) -> (φ, ω) by :func:`forkpilot.vehicle.kinematics.inverse_curvature`, φ clamped to the
   steering range.

The published :class:`~forkpilot.bus.schema.ActuatorCommand` names the winning proposal in
``source`` (``"<topic>:<proposal source>"``, or ``"none"``) and every limit that fired in ``limits``.

Interpretation: pre-eminence selects one proposal whole (curvature and speed), as the paper's
"according to the pre-eminence of each one" reads; a lower-ranked node cannot raise the speed
of a higher-ranked one. Safety is not a proposal but a demand that caps whichever proposal won,
so a safety stop keeps the winner's steering: the wheel is set while the truck stands still, which
lets the truck turn away from an obstacle before it moves again. An emergency stop freezes the
steering at its last command.
"""

from __future__ import annotations

import math

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.guidance.config import resolve, resolve_spec, CentralConfig, GuidanceConfig, default_config
from forkpilot.vehicle.kinematics import TractionLimiter, inverse_curvature
from forkpilot.vehicle.spec import VehicleSpec, default_spec


def pick_proposal(t_ns: int, proposals: list[tuple[str, s.CommandProposal | None]], max_age_ns: int, advisory: tuple[str, ...] = ()) -> tuple[str, s.CommandProposal] | None:
    """The winning (topic, proposal) among valid, unexpired, fresh ones; at equal pre-eminence a stop
    request wins, then the earlier topic.
    A proposal whose reason starts with one of ``advisory`` (e.g. the infrared node's "clear: ...",
    which only keeps the present curvature) is not a candidate: it asks nothing."""
    best = None
    for order, (topic, p) in enumerate(proposals):
        if p is None or not p.valid or p.expiry_ns <= t_ns or t_ns - p.t_ns > max_age_ns:
            continue
        if advisory and not p.stop and p.reason.startswith(advisory):
            continue
        if not (math.isfinite(p.curvature_1pm) and math.isfinite(p.speed_mps)):
            continue
        key = (p.preeminence, bool(p.stop), -order)  # at equal pre-eminence a stop request wins
        if best is None or key > best[0]:
            best = (key, topic, p)
    return None if best is None else (best[1], best[2])


class CentralUnitNode(NodeCore):
    """Proposals + safety demand + odometry -> ``vehicle/actuator_command``."""

    name = "central_unit"

    def __init__(self, spec: VehicleSpec | str | None = None, config: GuidanceConfig | str | None = None, overrides: dict | None = None, proposal_topics: tuple[str, ...] | None = None):
        self.spec = resolve_spec(spec)
        self.cfg: CentralConfig = resolve(config, overrides).central
        self.period_s = self.cfg.period_s
        self.proposal_topics = tuple(proposal_topics) if proposal_topics is not None else self.cfg.proposal_topics
        self.inputs = {t: "latest" for t in self.proposal_topics}
        self.inputs.update({"safety/demand": "latest", "vehicle/odometry": "latest"})
        self.outputs = ("vehicle/actuator_command",)
        d = self.spec.drive
        self.limiter = TractionLimiter(
            max_velocity=d.max_speed_mps,
            max_acceleration=d.max_accel_mps2,
            max_deceleration=self.cfg.stop_decel_mps2,
            max_jerk=d.max_jerk_mps3,
        )
        # braking must not wait for the jerk limit to build up the deceleration: jerk shapes speeding up only
        self.stop_limiter = TractionLimiter(max_velocity=d.max_speed_mps, max_acceleration=d.max_accel_mps2, max_deceleration=self.cfg.stop_decel_mps2)
        from forkpilot.guidance.health import LateInputs

        watched = {t: n for t, n in self.cfg.slow_after_periods.items() if t in self.inputs}
        self.late = LateInputs(watched, d.max_decel_mps2)
        self._v0 = 0.0
        self._v1 = 0.0
        self._steer = 0.0
        self.wins: dict[str, int] = {}

    def update(self, t_ns, inputs):
        return {"vehicle/actuator_command": self._command(t_ns, inputs)}

    def _command(self, t_ns: int, inputs) -> s.ActuatorCommand:
        limits: list[str] = []
        spec = self.spec
        stop = False
        estop = False
        cap = spec.drive.max_speed_mps

        demand = inputs.get("safety/demand")
        if demand is None:
            stop = True
            limits.append("safety_missing")
        elif not demand.valid or t_ns - demand.t_ns > self.cfg.safety_timeout_s * 1e9:
            stop = True
            limits.append("safety_stale" if demand.valid else "safety_invalid")
        elif demand.level == "estop":
            estop = True
            limits.append("safety_estop")
        elif demand.level == "stop":
            stop = True
            limits.append("safety_stop")
        elif demand.level == "slow":
            cap = min(cap, max(0.0, demand.speed_limit_mps))
        elif demand.level != "clear":
            stop = True
            limits.append("safety_unknown_level")

        odom = inputs.get("vehicle/odometry")
        if odom is None or not odom.valid or t_ns - odom.t_ns > self.cfg.odometry_timeout_s * 1e9:
            stop = True
            limits.append("odometry_stale" if odom is not None and odom.valid else "odometry_missing" if odom is None else "odometry_invalid")

        won = pick_proposal(t_ns, [(t, inputs.get(t)) for t in self.proposal_topics], int(self.cfg.proposal_max_age_s * 1e9), self.cfg.advisory_reasons)
        if won is None:
            source = "none"
            curvature = math.tan(self._steer) / spec.geometry.wheelbase_m
            speed = 0.0
            limits.append("no_proposal")
        else:
            topic, p = won
            source = f"{topic}:{p.source}" if p.source else topic
            curvature = p.curvature_1pm
            speed = 0.0 if p.stop else p.speed_mps
            if p.stop:
                limits.append("proposal_stop")
        self.wins[source] = self.wins.get(source, 0) + 1

        if estop:
            # brake at once (the drive applies its emergency deceleration); keep the wheel where it is
            self._v1 = self._v0 = 0.0
            return s.ActuatorCommand(t_ns=t_ns, steer_rad=self._steer, wheel_radps=0.0, source=source, limits=tuple(limits))

        late_cap, late = self.late.check(t_ns, inputs, self._v0)
        for topic, _age in late:
            limits.append(f"stale_slow:{topic}")
        cap = min(cap, late_cap)
        if stop:
            speed = 0.0
        if speed > cap:
            speed = cap
            limits.append("safety_slow")
        steer_max = spec.steering.max_angle_rad
        steer = math.atan(curvature * spec.geometry.wheelbase_m)
        if abs(steer) > steer_max:
            steer = math.copysign(steer_max, steer)
            curvature = math.tan(steer) / spec.geometry.wheelbase_m
            limits.append("steer_limit")
        # the front wheel runs at v / cos φ: keep it within the drive's maximum
        wheel_cap = spec.drive.max_speed_mps * math.cos(steer)
        if speed > wheel_cap:
            speed = wheel_cap
            limits.append("wheel_speed")
        if speed < -spec.drive.max_reverse_mps:
            speed = -spec.drive.max_reverse_mps
            limits.append("reverse_speed")
        # to a standstill, or slower: the jerk limit would overshoot below zero and back (seen at a cap of 0)
        limiter = self.stop_limiter if (stop or speed == 0.0 or abs(speed) < abs(self._v0)) else self.limiter
        v, fired = limiter.limit(speed, self._v0, self._v1, self.period_s)
        limits.extend(fired)
        if abs(v) > wheel_cap:
            # a physical limit of the drive, not a comfort one: it holds even while braking towards it
            v = math.copysign(wheel_cap, v)
            if "wheel_speed" not in limits:
                limits.append("wheel_speed")
        if abs(v) < 1e-9:
            v = 0.0
        self._v1, self._v0 = self._v0, v
        steer, wheel = inverse_curvature(v, curvature, spec.geometry.wheelbase_m, spec.geometry.wheel_radius_m)
        self._steer = steer
        return s.ActuatorCommand(t_ns=t_ns, steer_rad=steer, wheel_radps=wheel, source=source, limits=tuple(limits))
