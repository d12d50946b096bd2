"""Path tracking for the front-wheel-drive tricycle: pure pursuit and Stanley, with the speed taken
from the path's speed profile (which carries the curvature and obstacle-proximity caps).

Pure pursuit works at P (the rear-axle midpoint, the point whose path the kinematics makes a
circle): the target point lies one look-ahead ``L_d = max(L_min, k_v·v)`` along the path from P's
projection, and the arc through P and the target, tangent to the heading, has curvature
κ = 2·y_t / (x_t² + y_t²) with (x_t, y_t) the target in the truck frame.

Stanley works at the front (drive-and-steer) wheel F = P + L·(cos θ, sin θ): the steering angle is
φ = ψ_e − atan(k·e_F / (v + v_soft)), with ψ_e the path heading minus the truck heading at F's
projection and e_F the signed (left positive) offset of F from the path; κ = tan φ / L. On the
tricycle the front wheel's velocity points along φ, so this is Stanley's own geometry (Thrun et
al. 2006, front-axle reference), not an approximation.

Which one tracks better on the simulator is measured by ``forkpilot campaign --tracker`` and
recorded in docs/guidance.md; the default is the winner (``tracking.method``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.guidance.config import resolve, resolve_spec, GuidanceConfig, TrackingConfig, default_config
from forkpilot.guidance.geometry import polyline_lengths, project_on_polyline, truck_from_world, wrap_angle
from forkpilot.vehicle.spec import VehicleSpec, default_spec


def pure_pursuit_curvature(x_t: float, y_t: float) -> float:
    """Curvature [1/m] of the arc from P (heading +x) through the truck-frame target (x_t, y_t)."""
    d2 = x_t * x_t + y_t * y_t
    if d2 < 1e-12:
        return 0.0
    return 2.0 * y_t / d2


def stanley_steer(heading_error_rad: float, cross_track_front_m: float, speed_mps: float, gain: float, soft_mps: float) -> float:
    """Stanley's steering law [rad]; cross-track positive when the front wheel is left of the path."""
    return heading_error_rad - math.atan(gain * cross_track_front_m / (abs(speed_mps) + soft_mps))


def point_along(xy: np.ndarray, s_cum: np.ndarray, s_query: float) -> tuple[float, float]:
    """Point at arc length ``s_query`` of a polyline, extended straight past its last vertex."""
    if s_query <= s_cum[-1] or len(xy) < 2:
        return float(np.interp(s_query, s_cum, xy[:, 0])), float(np.interp(s_query, s_cum, xy[:, 1]))
    d = xy[-1] - xy[-2]
    n = math.hypot(*d) or 1.0
    extra = s_query - s_cum[-1]
    return float(xy[-1, 0] + d[0] / n * extra), float(xy[-1, 1] + d[1] / n * extra)


@dataclass(frozen=True)
class TrackCommand:
    curvature_1pm: float
    speed_mps: float
    cross_track_m: float  # signed offset of P from the path, left positive
    remaining_m: float  # path length left ahead of P's projection


class PathTracker:
    """Stateless tracker: (pose, speed, path) -> (curvature, speed)."""

    def __init__(self, spec: VehicleSpec, cfg: TrackingConfig, method: str | None = None):
        self.spec = spec
        self.cfg = cfg
        self.method = method or cfg.method
        if self.method not in ("pure_pursuit", "stanley"):
            from forkpilot.errors import ConfigError

            raise ConfigError(f"tracking.method must be pure_pursuit or stanley, got {self.method!r}")

    def command(self, pose: tuple[float, float, float], speed_mps: float, xy: np.ndarray, speeds: np.ndarray | None) -> TrackCommand:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(xy) < 2:
            return TrackCommand(0.0, 0.0, 0.0, 0.0)
        s_cum = polyline_lengths(xy)
        s0, e_p, _, _ = project_on_polyline(xy, (pose[0], pose[1]))
        remaining = float(s_cum[-1] - s0)
        L = self.spec.geometry.wheelbase_m
        if self.method == "pure_pursuit":
            ld = max(self.cfg.lookahead_min_m, self.cfg.lookahead_gain_s * abs(speed_mps))
            tx, ty = point_along(xy, s_cum, s0 + ld)
            t = truck_from_world(pose, np.array([[tx, ty]]))[0]
            kappa = pure_pursuit_curvature(float(t[0]), float(t[1]))
        else:
            fx = pose[0] + L * math.cos(pose[2])
            fy = pose[1] + L * math.sin(pose[2])
            _, e_f, heading, _ = project_on_polyline(xy, (fx, fy))
            psi = float(wrap_angle(heading - pose[2]))
            phi = stanley_steer(psi, e_f, speed_mps, self.cfg.stanley_gain, self.cfg.stanley_soft_mps)
            phi = max(-self.spec.steering.max_angle_rad + 1e-3, min(self.spec.steering.max_angle_rad - 1e-3, phi))
            kappa = math.tan(phi) / L
        if speeds is not None and len(speeds) == len(xy):
            v = float(np.interp(s0, s_cum, speeds))
        else:
            v = 0.0
        if v < self.cfg.min_speed_mps:
            v = 0.0
        return TrackCommand(kappa, v, e_p, remaining)


class PathTrackingNode(NodeCore):
    """``guidance/path`` + odometry -> ``guidance/proposal``.

    Interpretation: the proposal's pre-eminence is ``tracking.preeminence``. Following the path that
    path generation made from the tracked verge *is* road following, so by default it ranks as
    vision; the central unit lists ``guidance/proposal`` before ``vision/proposal``, so the vision
    node's own verge-pursuit proposal drives only when path tracking proposes nothing valid (no
    odometry, no path yet); an invalid path (no road) is a stop request. ``mission`` ranks it below
    vision, for graphs where the vision node's proposal should lead.

    Interpretation (skirting): while path generation is moving the path round an obstacle it saw
    in the infrared virtual obstacles (or the sonar grid), or stopping short of one (``PathMsg.reason``
    "skirting ..." / "blocked ..." / no free path), the proposal ranks as infrared: it is the infrared node's obstacle
    avoidance, planned together with the road. Listed first, it wins the tie against the infrared
    node's own reactive arc, which would otherwise turn the truck off the road; a stop request of
    the infrared node still wins (stops win ties at the central unit)."""

    name = "path_tracking"

    def __init__(self, spec: VehicleSpec | str | None = None, config: GuidanceConfig | str | None = None, overrides: dict | None = None, method: str | None = None):
        self.spec = resolve_spec(spec)
        self.cfg = resolve(config, overrides).tracking
        self.period_s = self.cfg.period_s
        self.tracker = PathTracker(self.spec, self.cfg, method)
        self.inputs = {"guidance/path": "latest", "vehicle/odometry": "latest"}
        self.outputs = ("guidance/proposal",)
        self.preeminence = int(s.Preeminence.VISION if self.cfg.preeminence == "vision" else s.Preeminence.MISSION)
        self.skirting_preeminence = int(s.Preeminence.INFRARED)
        from forkpilot.guidance.health import LateInputs

        self.late = LateInputs({"guidance/path": self.cfg.path_slow_after_periods}, self.spec.drive.max_decel_mps2)
        self._last_pre = self.preeminence

    def update(self, t_ns, inputs):
        return {"guidance/proposal": self._proposal(t_ns, inputs)}

    def _reverse_proposal(self, t_ns: int, odom, pose, xy: np.ndarray, speeds, expiry: int, late_cap: float | None) -> s.CommandProposal:
        """Backing along the path of path generation's reverse manoeuvre (the truck's own track):
        once moving backwards, pure pursuit at P on a target ``reverse_lookahead_m`` further back,
        κ = 2·y_t/(x_t² + y_t²) (the arc through P tangent to its axis, x_t < 0); from standing, the
        wheel set straight (a stop until it is within ``reverse_steer_rad`` of it) and backed
        straight; the speed is the path's at P, negative.

        Interpretation: ranked as infrared (the obstacle avoidance it is part of), like a skirt;
        P (the rear axle) leads when backing, and at a crawl the arc through the target holds the
        track (the front wheel trails)."""
        s_cum = polyline_lengths(xy)
        s0, _, _, _ = project_on_polyline(xy, (pose[0], pose[1]))
        v = float(np.interp(s0, s_cum, speeds)) if speeds is not None and len(speeds) == len(xy) else 0.0
        if late_cap is not None:
            v = min(v, late_cap)
        if odom.speed_mps < -0.05:
            tx, ty = point_along(xy, s_cum, s0 + self.cfg.reverse_lookahead_m)
            tgt = truck_from_world(pose, np.array([[tx, ty]]))[0]
            kappa = pure_pursuit_curvature(float(tgt[0]), float(tgt[1]))
        else:
            # standing: the wheel set straight first (the safety node's field of a standing truck
            # lies along the steering's arc forwards; straight, an obstacle beside the front corner
            # is outside it) and the first centimetres backed straight
            kappa = 0.0
        steer = math.atan(kappa * self.spec.geometry.wheelbase_m)
        aligned = odom.speed_mps < -0.05 or abs(odom.steer_rad - steer) <= self.cfg.reverse_steer_rad
        if v < self.cfg.min_speed_mps or not aligned:
            v = 0.0
        self._last_pre = self.skirting_preeminence
        return s.CommandProposal(
            t_ns=t_ns, valid=True, source=self.tracker.method, preeminence=self.skirting_preeminence,
            curvature_1pm=kappa, speed_mps=-v, expiry_ns=expiry, stop=v <= 0.0,
            reason="reversing" if aligned else "reversing: setting the wheel",
        )

    def _invalid(self, t_ns: int, reason: str) -> s.CommandProposal:
        return s.CommandProposal(
            t_ns=t_ns, valid=False, source=self.tracker.method, preeminence=self.preeminence,
            curvature_1pm=0.0, speed_mps=0.0, expiry_ns=t_ns, stop=True, reason=reason,
        )

    def _proposal(self, t_ns: int, inputs) -> s.CommandProposal:
        path = inputs.get("guidance/path")
        odom = inputs.get("vehicle/odometry")
        if odom is None or not odom.valid:
            return self._invalid(t_ns, "no valid odometry")
        if path is None:
            return self._invalid(t_ns, "no path yet")
        expiry = t_ns + int(self.cfg.proposal_lifetime_s * 1e9)
        late_cap, late = self.late.check(t_ns, {"guidance/path": path}, odom.speed_mps)
        if t_ns - path.t_ns > self.cfg.path_timeout_s * 1e9:
            # path generation has gone (its last path aged out): a stop request at the rank it last
            # drove at, which wins the tie against the vision node's own proposal; an invalid
            # proposal here handed the truck to that proposal at full speed
            return s.CommandProposal(
                t_ns=t_ns, valid=True, source=self.tracker.method, preeminence=self._last_pre,
                curvature_1pm=0.0, speed_mps=0.0, expiry_ns=expiry, stop=True, reason=f"path stale ({(t_ns - path.t_ns) * 1e-6:.0f} ms): stopped",
            )
        if not path.valid:
            # path generation alive but without a road (verge lost, implausible, not yet seen): a
            # stop request at the rank it last drove at. Interpretation: the vision node's own
            # verge pursuit has no gate, no memory and no obstacles; as the fallback here it drove
            # `random:9` 8 m off the road on a wrong edge that path generation had refused
            return s.CommandProposal(
                t_ns=t_ns, valid=True, source=self.tracker.method, preeminence=self._last_pre,
                curvature_1pm=0.0, speed_mps=0.0, expiry_ns=expiry, stop=True, reason=f"path generation has no road ({path.reason or 'invalid'}): stopped",
            )
        if len(path.xs) < 2:
            # a valid but empty path is path generation saying "no way through": a stop request,
            # ranked as obstacle avoidance so that no reactive arc of equal rank drives on
            return s.CommandProposal(
                t_ns=t_ns, valid=True, source=self.tracker.method, preeminence=self.skirting_preeminence,
                curvature_1pm=0.0, speed_mps=0.0, expiry_ns=expiry, stop=True, reason="path generation: no free path",
            )
        xy = np.stack([np.asarray(path.xs), np.asarray(path.ys)], axis=1)
        speeds = np.asarray(path.speeds_mps) if path.speeds_mps else None
        pose = (odom.pose.x_m, odom.pose.y_m, odom.pose.theta_rad)
        if path.reason.startswith("reversing"):
            return self._reverse_proposal(t_ns, odom, pose, xy, speeds, expiry, late_cap if late else None)
        cmd = self.tracker.command(pose, odom.speed_mps, xy, speeds)
        skirting = path.reason.startswith(("skirting", "blocked"))
        pre = self.skirting_preeminence if skirting else self.preeminence
        self._last_pre = pre
        speed, reason = cmd.speed_mps, "" if cmd.speed_mps > 0 else "end of path"
        if late:
            # path generation late by path_slow_after_periods: slow down on the last path
            speed = min(speed, late_cap)
            if speed < self.cfg.min_speed_mps:
                speed = 0.0
            reason = f"path late ({late[0][1] * 1e3:.0f} ms): slowing"
        return s.CommandProposal(
            t_ns=t_ns, valid=True, source=self.tracker.method, preeminence=pre,
            curvature_1pm=cmd.curvature_1pm, speed_mps=speed, expiry_ns=expiry,
            stop=speed <= 0.0, reason=reason,
        )
