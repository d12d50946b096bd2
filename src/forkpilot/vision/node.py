"""The vision node (paper §2 g): camera frames in, the tracked verge and a road-following proposal
out.

Inputs: ``sensors/camera`` (CameraFrame, rgb8 or bgr8, any size; scaled to 320x240).
Outputs: ``vision/verge`` (VergeEstimate) and ``vision/proposal`` (CommandProposal, pre-eminence
VISION).

Interpretation (proposal): the path to follow runs parallel to the verge at ``offset_m`` towards the
road (left of a right verge, right of a left verge); the proposal is the pure-pursuit curvature to
that path's point ``pursuit_lookahead_m`` ahead of P, and a speed between ``min_speed_mps`` and
``speed_mps`` proportional to the verge confidence. A lost verge, an unusable or stale frame give
``valid=False`` and speed 0 with the reason; the node never raises on bad input. The same frame seen
again yields the same outputs (not reprocessed).
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.bus.node import Inputs, NodeCore, Outputs
from forkpilot.bus.schema import Array, CameraFrame, CommandProposal, Preeminence, VergeEstimate
from forkpilot.vehicle.spec import CameraMount, default_spec
from forkpilot.vision.config import VisionConfig, default_config
from forkpilot.vision.ground import lateral_heading, pursuit_curvature
from forkpilot.vision.pipeline import HEIGHT, WIDTH, VergeTracker

CAMERA = "sensors/camera"
VERGE = "vision/verge"
PROPOSAL = "vision/proposal"


class VisionNode(NodeCore):
    name = "vision"
    period_s = 0.1
    inputs = {CAMERA: "latest"}
    outputs = (VERGE, PROPOSAL)

    def __init__(self, config: VisionConfig | None = None, mount: CameraMount | None = None, side: str | None = None, method: str | None = None) -> None:
        self.config = config or default_config()
        n = self.config.node
        self.side = side or n.side
        self.mount = mount or default_spec().sensors.camera
        self.tracker = VergeTracker(self.side, method or n.method, self.config)
        self._last_frame: tuple[int, int] | None = None
        self._last_out: Outputs | None = None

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
        out = self._process(t_ns, frame)
        self._last_out = out
        return out

    def _process(self, t_ns: int, frame: CameraFrame) -> Outputs:
        n = self.config.node
        rgb, problem = self._rgb(frame)
        if problem is not None:
            return self._invalid(t_ns, problem)
        result = self.tracker.process_scaled(rgb)
        if result.verge is None:
            return self._invalid(t_ns, f"verge lost: {result.reason}")
        v = result.verge
        lat, head = lateral_heading(v.coeffs, self.mount, n.lookahead_m)
        verge = VergeEstimate(
            t_ns=frame.t_ns, valid=True, side=self.side, coeffs=v.coeffs, rows=v.rows,
            points=Array.from_numpy(v.points.astype(np.float32)), confidence=v.confidence,
            lookahead_m=n.lookahead_m, lateral_m=lat, heading_rad=head,
        )
        (gl,), (gh,) = lateral_heading(v.coeffs, self.mount, (n.pursuit_lookahead_m,))
        if not (math.isfinite(gl) and math.isfinite(gh)):
            prop = CommandProposal(
                t_ns=t_ns, valid=False, source=self.name, preeminence=int(Preeminence.VISION), curvature_1pm=0.0,
                speed_mps=0.0, expiry_ns=t_ns + int(n.expiry_s * 1e9), reason="verge does not reach the pursuit look-ahead",
            )
            return {VERGE: verge, PROPOSAL: prop}
        towards_road = 1.0 if self.side == "right" else -1.0
        goal_y = gl + towards_road * n.offset_m / max(math.cos(gh), 0.2)
        kappa = float(np.clip(pursuit_curvature(n.pursuit_lookahead_m, goal_y), -n.max_curvature_1pm, n.max_curvature_1pm))
        speed = n.min_speed_mps + (n.speed_mps - n.min_speed_mps) * v.confidence
        prop = CommandProposal(
            t_ns=t_ns, valid=True, source=self.name, preeminence=int(Preeminence.VISION), curvature_1pm=kappa,
            speed_mps=float(speed), expiry_ns=frame.t_ns + int(n.expiry_s * 1e9),
        )
        return {VERGE: verge, PROPOSAL: prop}
