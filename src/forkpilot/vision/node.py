"""The vision node (paper §2 g): camera frames in, the tracked verge and a road-following proposal
out.

Inputs: ``sensors/camera`` (CameraFrame, rgb8 or bgr8, any size; scaled to 320x240) and
``vehicle/odometry`` (Odometry, optional: it keeps the verge memory of the road-edge check and can
move the held verge with the truck, see :mod:`forkpilot.vision.motion`).
Outputs: ``vision/verge`` (VergeEstimate) and ``vision/proposal`` (CommandProposal, pre-eminence
VISION).

Interpretation (proposal): the path to follow runs parallel to the verge at ``offset_m`` towards the
road (left of a right verge, right of a left verge); the proposal is the pure-pursuit curvature to
that path's point ``pursuit_lookahead_m`` ahead of P, and a speed between ``min_speed_mps`` and
``speed_mps`` proportional to the verge confidence. A lost verge, an unusable or stale frame give
``valid=False`` and speed 0 with the reason; the node never raises on bad input. The same frame seen
again yields the same outputs (not reprocessed).

Interpretation (road-edge check): every valid verge passes :func:`forkpilot.vision.roadcheck.road_edge_problem`
before it is reported; a verge that fails it is reported invalid with the reason and the track is
dropped, so the truck stops rather than follow an edge that is not the road's. With odometry, a
re-initialised verge must also lie where the verge was seen (:class:`forkpilot.vision.roadcheck.VergeMemory`):
one that contradicts the dead-reckoned memory of the measured verges is refused the same way, and
one it accepts without confirming it (an obstacle's flank) is followed but not remembered
(:meth:`forkpilot.vision.roadcheck.VergeMemory.judge`).
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.bus.node import Inputs, NodeCore, Outputs
from forkpilot.bus.schema import Array, CameraFrame, CommandProposal, Odometry, Preeminence, VergeEstimate
from forkpilot.vehicle.spec import CameraMount, default_spec
from forkpilot.vision.config import VisionConfig, default_config
from forkpilot.vision.ground import lateral_heading, pursuit_curvature, verge_polyline
from forkpilot.vision.motion import held_warp, relative_pose
from forkpilot.vision.pipeline import HEIGHT, WIDTH, VergeTracker
from forkpilot.vision.roadcheck import PREDICTED_REASONS, VergeMemory, road_edge_problem

CAMERA = "sensors/camera"
VERGE = "vision/verge"
PROPOSAL = "vision/proposal"
ODOMETRY = "vehicle/odometry"


class VisionNode(NodeCore):
    name = "vision"
    period_s = 0.1
    inputs = {CAMERA: "latest", ODOMETRY: "latest"}
    outputs = (VERGE, PROPOSAL)

    def __init__(self, config: VisionConfig | None = None, mount: CameraMount | None = None, side: str | None = None, method: str | None = None) -> None:
        self.config = config or default_config()
        n = self.config.node
        self.side = side or n.side
        self.mount = mount or default_spec().sensors.camera
        self.method = method or n.method
        self.tracker = VergeTracker(self.side, self.method, self._tracker_config())
        self._last_frame: tuple[int, int] | None = None
        self._last_out: Outputs | None = None
        self._odom: Odometry | None = None  # odometry at the previous processed frame
        self._hold_kappa: float | None = None  # path curvature of the bend held beyond the border
        # where the remembered and the re-acquired verges are sampled: the span path generation uses
        self._memory_x_m = tuple(np.arange(min(n.lookahead_m), max(n.lookahead_m) + 1e-9, 0.5))
        self.memory = VergeMemory(self.config.road_check, (min(n.lookahead_m), max(n.lookahead_m)), self.side)

    def _tracker_config(self) -> VisionConfig:
        """The configuration the node's tracker runs with: ``node.beyond_border`` (when set)
        overrides the method's border rules, which the node guards with its road-edge check and
        the odometry motion of the held verge (``detect`` / ``eval`` keep the method's setting)."""
        bb = self.config.node.beyond_border
        m = self.config.method(self.method)
        if bb is None or bb == m.beyond_border:
            return self.config
        methods = {**self.config.methods, self.method: m.model_copy(update={"beyond_border": bb})}
        return self.config.model_copy(update={"methods": methods})

    def _invalid(self, t_ns: int, reason: str) -> Outputs:
        n = self.config.node
        verge = VergeEstimate(t_ns=t_ns, valid=False, side=self.side, lookahead_m=n.lookahead_m, reason=reason)
        prop = CommandProposal(
            t_ns=t_ns, valid=False, source=self.name, preeminence=int(Preeminence.VISION), curvature_1pm=0.0,
            speed_mps=0.0, expiry_ns=t_ns + int(n.expiry_s * 1e9), reason=reason,
        )
        return {VERGE: verge, PROPOSAL: prop}

    @staticmethod
    def _rgb(frame: CameraFrame) -> tuple[np.ndarray | None, str | None]:
        try:
            img = frame.image.to_numpy()
        except (ValueError, TypeError) as exc:
            return None, f"camera frame unreadable: {exc}"
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            return None, f"camera frame must be uint8 (H, W, 3), got {img.dtype} {tuple(img.shape)}"
        if img.shape[0] < 24 or img.shape[1] < 32:
            return None, f"camera frame too small ({img.shape[1]}x{img.shape[0]})"
        if frame.encoding == "bgr8":
            img = img[..., ::-1]
        elif frame.encoding != "rgb8":
            return None, f"camera encoding {frame.encoding!r} not supported (rgb8, bgr8)"
        return np.ascontiguousarray(img), None

    def update(self, t_ns: int, inputs: Inputs) -> Outputs:
        frame = inputs.get(CAMERA)
        n = self.config.node
        if frame is None:
            return self._invalid(t_ns, "no camera frame yet")
        if not frame.valid:
            return self._invalid(t_ns, "camera frame flagged invalid")
        if t_ns - frame.t_ns > n.stale_s * 1e9:
            return self._invalid(t_ns, f"camera frame stale ({(t_ns - frame.t_ns) / 1e9:.2f} s old)")
        key = (frame.t_ns, frame.seq)
        if key == self._last_frame and self._last_out is not None:
            # the same frame again: the same estimate (its expiry is tied to the frame, so
            # re-publishing never extends a proposal's life)
            return dict(self._last_out)
        self._last_frame = key
        odom = inputs.get(ODOMETRY)
        if odom is not None and not (isinstance(odom, Odometry) and odom.valid):
            odom = None
        self._move_held(odom)
        self._odom = odom
        out = self._process(t_ns, frame)
        self._last_out = out
        return out

    def _move_held(self, odom: Odometry | None) -> None:
        """Move a held prediction with the truck's motion since the previous frame
        (:mod:`forkpilot.vision.motion`); without odometry, or across a jump longer than
        ``motion.max_step_m``, it stays fixed in the truck frame."""
        mc = self.config.motion
        if not (mc.enabled and self.tracker.holding and self._hold_kappa is not None and odom is not None and self._odom is not None):
            return
        delta = relative_pose(self._odom.pose, odom.pose)
        ds = math.hypot(delta[0], delta[1])
        if not (math.isfinite(ds) and ds <= mc.max_step_m and math.isfinite(delta[2])):
            return
        ds = math.copysign(ds, delta[0])  # reversing moves the follower backwards too
        self.tracker.warp_prediction(held_warp(self.mount, delta, self._hold_kappa, ds))

    def _pursuit(self, coeffs: tuple[float, float, float], polyline: np.ndarray | None = None) -> float:
        """The proposal's pure-pursuit curvature for a verge (NaN when the verge does not reach the
        pursuit look-ahead)."""
        n = self.config.node
        (gl,), (gh,) = lateral_heading(coeffs, self.mount, (n.pursuit_lookahead_m,), polyline)
        if not (math.isfinite(gl) and math.isfinite(gh)):
            return math.nan
        towards_road = 1.0 if self.side == "right" else -1.0
        goal_y = gl + towards_road * n.offset_m / max(math.cos(gh), 0.2)
        return float(np.clip(pursuit_curvature(n.pursuit_lookahead_m, goal_y), -n.max_curvature_1pm, n.max_curvature_1pm))

    def _process(self, t_ns: int, frame: CameraFrame) -> Outputs:
        n = self.config.node
        rgb, problem = self._rgb(frame)
        if problem is not None:
            return self._invalid(t_ns, problem)
        result = self.tracker.process_scaled(rgb)
        if result.verge is None:
            self._hold_kappa = None
            return self._invalid(t_ns, f"verge lost: {result.reason}")
        v = result.verge
        poly = verge_polyline(v.coeffs, self.mount)  # the verge on the ground, asked four times below
        predicted = result.reason is not None and result.reason.startswith(PREDICTED_REASONS)
        if self.tracker.holding:
            if self._hold_kappa is None:
                # the bend as the verge showed it when the hold began; kept through the hold
                k = self._pursuit(v.coeffs, poly)
                self._hold_kappa = k if math.isfinite(k) else None
        else:
            self._hold_kappa = None
        rc = self.config.road_check
        if rc.enabled:
            problem = road_edge_problem(v.coeffs, result.windows, self.side, self.mount, rc, predicted, poly)
            if problem is not None:
                self.tracker.drop()
                self._hold_kappa = None
                return self._invalid(t_ns, f"verge is not the road's edge: {problem}")
            odom = self._odom
            if odom is not None and self.memory.enabled:
                self.memory.prune(odom.distance_m)
                lat, _ = lateral_heading(v.coeffs, self.mount, self._memory_x_m, poly)
                ground = np.stack([self._memory_x_m, lat], axis=1)
                if result.reinitialised:
                    problem, confirmed = self.memory.judge(self.memory.world_points(ground, odom.pose))
                    if problem is not None:
                        self.tracker.drop()
                        self._hold_kappa = None
                        return self._invalid(t_ns, f"verge is not the road's edge: {problem}")
                    if confirmed:
                        self.memory.resume()
                    else:
                        self.memory.suspend()
                if not predicted:
                    self.memory.add(odom.distance_m, ground, odom.pose)
        lat, head = lateral_heading(v.coeffs, self.mount, n.lookahead_m, poly)
        verge = VergeEstimate(
            t_ns=frame.t_ns, valid=True, side=self.side, coeffs=v.coeffs, rows=v.rows,
            points=Array.from_numpy(v.points.astype(np.float32)), confidence=v.confidence,
            lookahead_m=n.lookahead_m, lateral_m=lat, heading_rad=head,
        )
        kappa = self._pursuit(v.coeffs, poly)
        if not math.isfinite(kappa):
            prop = CommandProposal(
                t_ns=t_ns, valid=False, source=self.name, preeminence=int(Preeminence.VISION), curvature_1pm=0.0,
                speed_mps=0.0, expiry_ns=t_ns + int(n.expiry_s * 1e9), reason="verge does not reach the pursuit look-ahead",
            )
            return {VERGE: verge, PROPOSAL: prop}
        speed = n.min_speed_mps + (n.speed_mps - n.min_speed_mps) * v.confidence
        prop = CommandProposal(
            t_ns=t_ns, valid=True, source=self.name, preeminence=int(Preeminence.VISION), curvature_1pm=kappa,
            speed_mps=float(speed), expiry_ns=frame.t_ns + int(n.expiry_s * 1e9),
        )
        return {VERGE: verge, PROPOSAL: prop}
