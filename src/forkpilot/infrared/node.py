"""The infrared node (paper §2 f, §6): laser images and odometry in; 3D stripe points, virtual
obstacles and a command proposal out.

Interpretation: a ``LaserImage`` with ``laser_on=False`` is the laser-off frame of the paper's
"keep the bright laser points" step; the node keeps the newest one and subtracts it from the next
laser-on frames of the same size. Obstacle points of earlier frames are kept for ``memory_s`` in
the world frame (by odometry) and moved into the current truck frame, because a low obstacle
slips under the stripe as the truck approaches it and would otherwise vanish just when it matters.
Without odometry only the current frame is used.

The proposal (pre-eminence INFRARED) follows the safest free arc when the truck's present course
(the arc of its present steering) is blocked within the safety distance; ``stop=True`` when no
candidate arc is free; ``valid=False`` (never driving the truck) when the image holds no usable
stripe. While the present course is free (no obstacle inside the safety distance, or obstacles
beside the course) its reason starts with ``clear`` and it keeps the present curvature, so an
arbiter lets a lower pre-eminence (road following) steer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from forkpilot.bus.node import Inputs, NodeCore, Outputs
from forkpilot.bus.schema import Array, CommandProposal, LaserImage, Odometry, Points3D, Polygon, Preeminence, VirtualObstacles
from forkpilot.infrared.config import InfraredConfig, default_config
from forkpilot.infrared.stripe import extract_stripe
from forkpilot.infrared.triangulate import CameraModel, apply_transform, check_plane, plane_camera_from_spec, triangulate_checked
from forkpilot.infrared.virtual_space import build_virtual_space
from forkpilot.vehicle.spec import VehicleSpec, default_spec


def _polygon(vertices: np.ndarray) -> Polygon:
    v = np.asarray(vertices, dtype=np.float64)
    return Polygon(xs=tuple(v[:, 0].tolist()), ys=tuple(v[:, 1].tolist()))


def _sectors(sectors) -> Array | None:
    if not sectors:
        return None
    rows = [(x.start_rad, x.end_rad, 1.0 if x.state == "obstructed" else 0.0, x.nearest_m) for x in sectors]
    return Array.from_numpy(np.array(rows, dtype=np.float32))


class InfraredNode(NodeCore):
    """Pure core of the infrared node. ``plane``: [A, B, C] of the laser plane in the IR camera frame
    (default: from the spec's mounts, :func:`plane_camera_from_spec`); ``camera``: intrinsics and
    distortion (default: the spec's ``ir_camera``, no distortion)."""

    name = "infrared"
    outputs = ("ir/points", "ir/obstacles", "ir/proposal")

    def __init__(
        self,
        spec: VehicleSpec | str | Path | None = None,
        config: InfraredConfig | str | Path | None = None,
        plane: np.ndarray | list[float] | None = None,
        camera: CameraModel | None = None,
        laser_file: str | Path | None = None,
        camera_file: str | Path | None = None,
    ) -> None:
        """``spec`` / ``config`` may be given as YAML paths (graph files do); ``laser_file`` /
        ``camera_file`` (from ``forkpilot ir calibrate-laser`` / ``calibrate-camera``) replace the
        plane and the intrinsics of the mounts."""
        from forkpilot.infrared.calibration import load_camera, load_laser
        from forkpilot.infrared.config import load_config
        from forkpilot.vehicle.spec import load_spec

        self.spec = spec if isinstance(spec, VehicleSpec) else (load_spec(spec) if spec is not None else default_spec())
        self.config = config if isinstance(config, InfraredConfig) else (load_config(config) if config is not None else default_config())
        if laser_file is not None:
            plane = load_laser(laser_file)
        if camera_file is not None:
            camera = load_camera(camera_file)
        self.mount = self.spec.sensors.ir_camera
        self.camera = camera or CameraModel.from_mount(self.mount)
        self.plane = check_plane(plane if plane is not None else plane_camera_from_spec(self.spec))
        self.period_s = self.config.node.period_s
        self.inputs = {"sensors/laser": self.config.node.laser_mode, "vehicle/odometry": "latest"}
        self.footprint = np.array(self.spec.geometry.footprint, dtype=np.float64)
        self.camera_origin = np.array([self.mount.x_m, self.mount.y_m, self.mount.z_m])
        from forkpilot.vehicle.mounts import transform_camera2truck

        # the mount is fixed: its camera -> truck transform once (camera_to_truck builds it per call)
        self._c2t = transform_camera2truck(self.mount)
        self._laser_off: np.ndarray | None = None
        self._memory: list[tuple[int, np.ndarray]] = []  # (t_ns, obstacle xy in the world frame)

    @classmethod
    def from_files(
        cls,
        spec: VehicleSpec | None = None,
        config: InfraredConfig | None = None,
        laser_file: str | Path | None = None,
        camera_file: str | Path | None = None,
    ) -> "InfraredNode":
        """A node using a laser calibration file (and optionally a camera file) instead of the mounts."""
        return cls(spec, config, laser_file=laser_file, camera_file=camera_file)

    # ------------------------------------------------------------ update

    def update(self, t_ns: int, inputs: Inputs) -> Outputs:
        raw = inputs.get("sensors/laser")
        msgs = raw if isinstance(raw, list) else ([raw] if raw is not None else [])
        odo = inputs.get("vehicle/odometry")
        odo = odo if isinstance(odo, Odometry) else None
        out: dict[str, list] = {k: [] for k in self.outputs}
        for msg in msgs:
            if not isinstance(msg, LaserImage):
                continue
            if not msg.laser_on:
                img = self._image(msg)
                if img is not None:
                    self._laser_off = img
                continue
            try:
                result = self._process(msg, odo)
            except Exception as exc:  # a running node degrades, never dies mid-sequence
                result = self._invalid(msg.t_ns, f"frame not processed: {type(exc).__name__}: {exc}")
            for k, v in result.items():
                out[k].append(v)
        return {k: v for k, v in out.items() if v}

    def _image(self, msg: LaserImage) -> np.ndarray | None:
        try:
            img = msg.image.to_numpy()
        except (ValueError, TypeError):
            return None
        if img.ndim != 2 or img.size == 0 or not np.issubdtype(img.dtype, np.number):
            return None
        return img

    def _invalid(self, t_ns: int, reason: str) -> dict:
        cfg = self.config.node
        empty = Array.from_numpy(np.zeros((0, 3), dtype=np.float32))
        return {
            "ir/points": Points3D(t_ns=t_ns, valid=False, points=empty, frame="truck"),
            "ir/obstacles": VirtualObstacles(t_ns=t_ns, valid=False, obstacles=(), safety_distance_m=self.config.virtual_space.safety_distance_m),
            "ir/proposal": CommandProposal(
                t_ns=t_ns,
                valid=False,
                source=self.name,
                preeminence=int(Preeminence.INFRARED),
                curvature_1pm=0.0,
                speed_mps=0.0,
                expiry_ns=t_ns + int(cfg.expiry_s * 1e9),
                stop=False,
                reason=reason,
            ),
        }

    def _process(self, msg: LaserImage, odo: Odometry | None) -> dict:
        t_ns = msg.t_ns
        if not msg.valid:
            return self._invalid(t_ns, "laser image marked invalid by its driver")
        img = self._image(msg)
        if img is None:
            return self._invalid(t_ns, "laser image is not a single-channel numeric array")
        w, h = self.camera.image_size
        if w and h and img.shape != (h, w):
            return self._invalid(t_ns, f"laser image is {img.shape[1]}x{img.shape[0]}, the IR camera model is {w}x{h}")
        off = self._laser_off if self._laser_off is not None and self._laser_off.shape == img.shape else None
        stripe = extract_stripe(img, self.config.stripe, laser_off=off)
        if len(stripe) < self.config.stripe.min_segment_px:
            return self._invalid(t_ns, f"no usable laser stripe: {stripe.reason or 'too few points'}")
        pts_cam = triangulate_checked(self.camera, self.plane, stripe.uv)
        pts = apply_transform(self._c2t, pts_cam)
        finite = np.all(np.isfinite(pts), axis=1)
        if finite.sum() < self.config.stripe.min_segment_px:
            return self._invalid(t_ns, "no usable laser stripe: its rays miss the laser plane")

        vs_cfg = self.config.virtual_space
        pref_k = 0.0
        remembered = None
        if odo is not None and odo.valid:
            # curvature of P's path for the present steering angle, tan(φ)/L (capped: φ = 90° turns on the spot)
            pref_k = float(np.clip(np.tan(odo.steer_rad) / self.spec.geometry.wheelbase_m, -10.0, 10.0))
            remembered = self._recall(t_ns, odo)
        vs = build_virtual_space(pts, self.footprint, vs_cfg, pref_k, self.camera_origin, remembered)
        if odo is not None and odo.valid:
            n_old = 0 if remembered is None else len(remembered)
            self._remember(t_ns, odo, vs.obstacle_points[: len(vs.obstacle_points) - n_old])

        ncfg = self.config.node
        safety = vs_cfg.safety_distance_m
        if vs.chosen is None:
            best = max(vs.arcs, key=lambda a: a.free_length_m)
            curv, speed, stop = best.curvature_1pm, 0.0, True
            reason = f"no free arc: nearest obstacle {vs.nearest_m:.2f} m inside the safety distance {safety:.2f} m"
        elif vs.nearest_m > safety:
            curv, speed, stop = pref_k, ncfg.cruise_speed_mps, False
            reason = f"clear: no obstacle within {safety:.2f} m"
        elif vs.current is not None and vs.current.free:
            curv, speed, stop = pref_k, ncfg.slow_speed_mps, False
            reason = f"clear: present course free, nearest obstacle {vs.nearest_m:.2f} m, clearance {vs.current.clearance_m:.2f} m"
        else:
            curv, speed, stop = vs.chosen.curvature_1pm, ncfg.slow_speed_mps, False
            reason = f"avoiding: obstacle at {vs.nearest_m:.2f} m, arc clearance {vs.chosen.clearance_m:.2f} m"
        return {
            "ir/points": Points3D(t_ns=t_ns, points=Array.from_numpy(pts[finite].astype(np.float32)), frame="truck"),
            "ir/obstacles": VirtualObstacles(
                t_ns=t_ns,
                obstacles=tuple(_polygon(h) for h in vs.obstacles),
                grown=tuple(_polygon(g) for g in vs.grown),
                safety_distance_m=safety,
                nearest_m=float(vs.nearest_m),
                sectors=_sectors(vs.sectors),
            ),
            "ir/proposal": CommandProposal(
                t_ns=t_ns,
                source=self.name,
                preeminence=int(Preeminence.INFRARED),
                curvature_1pm=float(curv),
                speed_mps=float(speed),
                expiry_ns=t_ns + int(ncfg.expiry_s * 1e9),
                stop=stop,
                reason=reason,
            ),
        }

    # ------------------------------------------------------------ obstacle memory (odometry)

    def _recall(self, t_ns: int, odo: Odometry) -> np.ndarray | None:
        horizon = int(self.config.node.memory_s * 1e9)
        self._memory = [(t, xy) for t, xy in self._memory if t_ns - t <= horizon and t <= t_ns]
        if not self._memory:
            return None
        w = np.vstack([xy for _, xy in self._memory])
        c, s = np.cos(odo.pose.theta_rad), np.sin(odo.pose.theta_rad)
        d = w - np.array([odo.pose.x_m, odo.pose.y_m])
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        # behind the truck's rear edge the stripe never looks again; forget them there
        return local[local[:, 0] >= float(self.footprint[:, 0].min()) - 1.0]

    def _remember(self, t_ns: int, odo: Odometry, xy_truck: np.ndarray) -> None:
        if self.config.node.memory_s <= 0 or len(xy_truck) == 0:
            return
        cap = 128
        if len(xy_truck) > cap:
            # a frame's obstacle points are a dense curve: keep every k-th (and the last), which
            # still links neighbours within merge_gap_m, so the memory stays small at 10 frames/s
            step = int(np.ceil(len(xy_truck) / cap))
            xy_truck = np.vstack([xy_truck[::step], xy_truck[-1:]])
        c, s = np.cos(odo.pose.theta_rad), np.sin(odo.pose.theta_rad)
        w = np.stack(
            [odo.pose.x_m + c * xy_truck[:, 0] - s * xy_truck[:, 1], odo.pose.y_m + s * xy_truck[:, 0] + c * xy_truck[:, 1]], axis=1
        )
        self._memory.append((t_ns, w))
