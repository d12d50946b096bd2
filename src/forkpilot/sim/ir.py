"""The infrared camera behind its band-pass filter, looking at the laser stripe (paper §6).

The emitter fans a laser sheet in the plane of :func:`forkpilot.vehicle.mounts.laser_plane_truck`;
``fan_samples`` rays across the fan are traced to their first hit on the ground or an obstacle (so
an obstacle casts a laser shadow behind it), each lit point is kept when the IR camera sees it (no
solid between, surface facing the camera) and projected. Between neighbouring fan samples that are
continuous in the image and in space, the stripe is drawn column by column as a Gaussian profile
across the rows. The laser, the camera and the ground are rigid with the truck, so on bare flat
ground (no solid's footprint box meets the fan's rays or the lit points' view) the stripe comes from
a truck-frame table traced once and only the albedo under it is looked up per frame.

Interpretation (stripe width): the sheet has a Gaussian thickness ``sheet_sigma_m + divergence_rad
· range``; its footprint on a surface is the distance along the surface (perpendicular to the
stripe) that leaves the plane by one thickness, and its image is that footprint projected, never
thinner than the optics blur ``min_sigma_px``. Peak brightness ∝ NIR albedo × cos(incidence) /
range (a fan spreads in one dimension), with fully developed speckle (gamma-distributed, contrast
1/√looks) per column.

Interpretation (sunlight): the band-pass filter lets a little sunlight through: the background is
NIR albedo × (sun on lit ground + faint sky), rendered at 1/``background_scale`` resolution and
upsampled (a low-level smooth signal; the stripe itself is drawn at full resolution).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.camera import (
    ImagingGeometry,
    albedo_image,
    draw_solids,
    ground_layers_image,
    truck_to_world,
    world_to_truck,
)
from forkpilot.sim.world import World, remap_flat
from forkpilot.vehicle.mounts import laser_plane_truck, project_truck_points
from forkpilot.vehicle.spec import CameraMount, VehicleSpec, default_spec


def _in_box(world: World, solids, lo, hi, z_max: float) -> list:
    """The solids whose footprint box overlaps the world box [lo, hi] and that reach below
    ``z_max`` (see :func:`forkpilot.sim.camera.solids_in_box`), in their order."""
    from forkpilot.sim.camera import solid_table, solids_in_box

    if not solids:
        return []
    keep = solids_in_box(solid_table(world, solids), lo, hi, z_max)
    return [solids[i] for i in np.flatnonzero(keep)]


def scaled_mount(mount: CameraMount, scale: int) -> CameraMount:
    """The same camera binned by ``scale`` (pixel centres kept consistent)."""
    return mount.model_copy(
        update={
            "width": mount.width // scale,
            "height": mount.height // scale,
            "fx": mount.fx / scale,
            "fy": mount.fy / scale,
            "cx": (mount.cx + 0.5) / scale - 0.5,
            "cy": (mount.cy + 0.5) / scale - 0.5,
        }
    )


def _columns_to_world(pose: Pose2D, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """truck_to_world's arithmetic on separate x and y columns (contiguous, made once per table):
    the same world coordinates, as 1-D arrays that reduce faster than the columns of an (N, 2)."""
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    return pose.x_m + c * x - s * y, pose.y_m + s * x + c * y


class IrCamera:
    """Renders laser-stripe frames for one world and truck."""

    def __init__(self, world: World, spec: VehicleSpec | None = None):
        self.world = world
        self.spec = spec or default_spec()
        self.mount = self.spec.sensors.ir_camera
        self.cfg = world.config.ir
        cfg = self.cfg
        self.bg_geom = ImagingGeometry(scaled_mount(self.mount, cfg.background_scale))
        laser = self.spec.sensors.laser
        self.plane_n, self.plane_d = laser_plane_truck(laser)
        self.laser_origin = np.array([laser.x_m, laser.y_m, laser.z_m])
        p = laser.pitch_rad
        beta = np.linspace(-laser.fan_half_angle_rad, laser.fan_half_angle_rad, cfg.fan_samples)
        f = np.array([math.cos(p), 0.0, -math.sin(p)])
        self.fan_truck = np.cos(beta)[:, None] * f + np.sin(beta)[:, None] * np.array([0.0, 1.0, 0.0])
        self.cam_origin = np.array([self.mount.x_m, self.mount.y_m, self.mount.z_m])
        self._bank: tuple | None = None
        self._ground_f = self.bg_geom.ground_mask.astype(np.float32)
        # horizontal reach of the fan (to the ground or max_range_m): no solid farther than this
        # from the emitter (plus its bound) can meet a laser ray
        f = self.fan_truck
        with np.errstate(divide="ignore"):
            tg = np.where(f[:, 2] < -1e-9, -self.laser_origin[2] / f[:, 2], np.inf)
        self.reach_m = float((np.minimum(tg, cfg.max_range_m) * np.hypot(f[:, 0], f[:, 1])).max())
        self.fan_top_m = float(self.laser_origin[2] if np.all(f[:, 2] < 0) else self.laser_origin[2] + cfg.max_range_m)
        self._flat = None
        self._flat = self._flat_table()
        self.last_stripe_flat = False  # whether the last stripe came from the flat-ground table

    # ------------------------------------------------------------------ stripe

    def stripe(self, pose: Pose2D, t_s: float, solids=None) -> dict:
        """Where the laser lights the scene and the IR camera sees it, per fan sample: ``u``, ``v``
        [px], ``sigma_px``, ``peak`` (before speckle), ``points_truck`` (N, 3), ``ok`` (visible and
        in the image), and the rasterised per-column stripe (``cols``, ``rows``, ``col_peak``,
        ``col_sigma``, ``col_points``) — the ground truth of the stripe."""
        world, cfg = self.world, self.cfg
        solids = world.solids_at(t_s) if solids is None else solids
        flat = self._flat_stripe(pose, solids)
        self.last_stripe_flat = flat is not None
        if flat is not None:
            return flat
        return self._traced_stripe(pose, solids)

    def _traced_stripe(self, pose: Pose2D, solids, unit_albedo: bool = False) -> dict:
        """:meth:`stripe` by tracing every fan ray against the ground and ``solids``."""
        world, cfg = self.world, self.cfg
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        o_w = np.concatenate([truck_to_world(pose, self.laser_origin[:2]), [self.laser_origin[2]]])
        f = self.fan_truck
        d_w = np.stack([c * f[:, 0] - s * f[:, 1], s * f[:, 0] + c * f[:, 1], f[:, 2]], axis=1)
        with np.errstate(divide="ignore"):
            t_ground = np.where(d_w[:, 2] < -1e-9, -o_w[2] / d_w[:, 2], np.inf)
        t_max = np.minimum(t_ground, cfg.max_range_m)
        # a fan that only descends never reaches above the emitter: solids wholly higher (tree
        # crowns) cannot be lit
        top = o_w[2] if np.all(d_w[:, 2] < 0) else o_w[2] + cfg.max_range_m
        # solids whose footprint box meets the box of the fan's rays (emitter to their ends)
        ends = o_w[:2] + t_max[:, None] * d_w[:, :2]
        near = _in_box(world, solids, np.minimum(ends.min(axis=0), o_w[:2]), np.maximum(ends.max(axis=0), o_w[:2]), top)
        t_hit, idx, nrm = world.raycast(o_w, d_w, near, t_max)
        lit_pt = np.isfinite(t_hit) & ((idx >= 0) | (t_ground <= cfg.max_range_m))
        on_ground = idx < 0
        nrm[on_ground] = (0.0, 0.0, 1.0)
        t_hit = np.where(lit_pt, t_hit, 0.0)
        pts = o_w + t_hit[:, None] * d_w
        # camera visibility: nothing between the camera and the point, surface facing the camera
        cam_w = np.concatenate([truck_to_world(pose, self.cam_origin[:2]), [self.cam_origin[2]]])
        to_cam = cam_w - pts
        facing = np.einsum("ij,ij->i", nrm, to_cam) > 0
        # occluders must reach into the box spanned by the points and the camera
        lo = np.minimum(pts.min(axis=0), cam_w)
        hi = np.maximum(pts.max(axis=0), cam_w)
        occluders = _in_box(world, solids, lo[:2], hi[:2], hi[2])
        t_occ, _, _ = world.raycast(pts, to_cam, occluders, 1.0)
        visible = lit_pt & facing & (t_occ >= 1.0 - 1e-6)
        pts_t = np.concatenate([world_to_truck(pose, pts[:, :2]), pts[:, 2:3]], axis=1)
        uv, zc = project_truck_points(self.mount, pts_t)
        w, h = self.mount.width, self.mount.height
        ok = visible & (zc > 0.05) & (uv[:, 0] > -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < h - 0.5)
        # brightness: albedo (ground material or solid), incidence, 1/range of a fan
        albedo = np.zeros(len(pts))
        if unit_albedo:
            albedo[on_ground & ok] = 1.0
        elif np.any(on_ground & ok):
            gi = np.flatnonzero(on_ground & ok)
            _, ir_map, res, _, far_ir = world.albedo_maps
            ox, oy = world.raster_origin
            mx = ((pts[gi, 0] - ox) / res).astype(np.float32)
            my = ((pts[gi, 1] - oy) / res).astype(np.float32)
            albedo[gi] = remap_flat(ir_map, mx, my, cv2.INTER_LINEAR, cv2.BORDER_CONSTANT, far_ir)[:, 0].astype(float) / world.ALBEDO_SCALE
        for k in np.unique(idx[(idx >= 0) & ok]):
            albedo[idx == k] = near[k].ir
        cos_inc = np.abs(np.einsum("ij,ij->i", nrm, d_w))
        rng_m = np.maximum(t_hit, 0.05)
        peak = cfg.laser_peak * albedo * cos_inc / rng_m
        # stripe width in the image
        n_w = self.plane_n @ rot.T
        # sd = n_w x nrm (along the stripe), g = nrm x sd (across it, in the surface), by
        # components: np.cross costs more than the arithmetic for (N, 3) rows
        nx, ny, nz = nrm[:, 0], nrm[:, 1], nrm[:, 2]
        sx, sy, sz = n_w[1] * nz - n_w[2] * ny, n_w[2] * nx - n_w[0] * nz, n_w[0] * ny - n_w[1] * nx
        g = np.stack([ny * sz - nz * sy, nz * sx - nx * sz, nx * sy - ny * sx], axis=1)
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        thick = cfg.sheet_sigma_m + cfg.divergence_rad * rng_m
        delta = thick / np.maximum(np.abs(g[:, 0] * n_w[0] + g[:, 1] * n_w[1] + g[:, 2] * n_w[2]), 1e-3)
        p2 = pts + delta[:, None] * g
        p2_t = np.concatenate([world_to_truck(pose, p2[:, :2]), p2[:, 2:3]], axis=1)
        uv2, _ = project_truck_points(self.mount, p2_t)
        foot = np.hypot(*(uv2 - uv).T)
        sigma = np.sqrt(np.nan_to_num(foot, nan=0.0, posinf=0.0) ** 2 + cfg.min_sigma_px**2)
        out = {"u": uv[:, 0], "v": uv[:, 1], "sigma_px": sigma, "peak": peak, "points_truck": pts_t, "ok": ok}
        out.update(self._columns(uv, sigma, peak, pts_t, ok))
        return out

    def _columns(self, uv, sigma, peak, pts_t, ok) -> dict:
        """Resample the fan samples at integer image columns between continuous neighbours."""
        u, v = uv[:, 0], uv[:, 1]
        a, b = np.arange(len(u) - 1), np.arange(1, len(u))
        cont = ok[a] & ok[b] & (np.abs(u[b] - u[a]) < 4.0) & (np.abs(v[b] - v[a]) < 4.0)
        cont &= np.linalg.norm(pts_t[b] - pts_t[a], axis=1) < 0.1
        a, b = a[cont], b[cont]
        lo = np.minimum(u[a], u[b])
        hi = np.maximum(u[a], u[b])
        first = np.floor(lo).astype(np.int64) + 1
        count = np.floor(hi).astype(np.int64) - first + 1
        keep = count > 0
        a, b, first, count = a[keep], b[keep], first[keep], count[keep]
        rep = np.repeat(np.arange(len(a)), count)
        offs = np.arange(len(rep)) - np.repeat(np.cumsum(count) - count, count)
        cols = first[rep] + offs
        ia, ib = a[rep], b[rep]
        du = u[ib] - u[ia]
        f = np.where(np.abs(du) > 1e-12, (cols - u[ia]) / np.where(np.abs(du) > 1e-12, du, 1.0), 0.0)
        lerp = lambda x: x[ia] + f * (x[ib] - x[ia])  # noqa: E731
        rows = lerp(v)
        pts = pts_t[ia] + f[:, None] * (pts_t[ib] - pts_t[ia])
        self._lerp = (ia, ib, f)
        return {"cols": cols, "rows": rows, "col_peak": lerp(peak), "col_sigma": lerp(sigma), "col_points": pts}

    def _flat_table(self) -> dict:
        """The stripe on bare flat ground in the truck frame (the laser, the camera and the ground
        are rigid with the truck, so without solids nearby only the albedo under the stripe
        changes from frame to frame): the traced stripe at the origin pose with unit albedo,
        with its column interpolation (the peak is linear in the albedo)."""
        st = self._traced_stripe(Pose2D(0.0, 0.0, 0.0), [], unit_albedo=True)
        ia, ib, f = self._lerp
        for v in st.values():
            v.setflags(write=False)  # shared by every frame's stripe dictionary
        gi = np.flatnonzero(st["ok"] & (st["peak"] > 0))
        # the fan's horizontal extent: the emitter and every ray's end (ground or max range)
        fo = self.fan_truck
        with np.errstate(divide="ignore"):
            tg = np.where(fo[:, 2] < -1e-9, -self.laser_origin[2] / fo[:, 2], np.inf)
        ends = self.laser_origin[:2] + np.minimum(tg, self.cfg.max_range_m)[:, None] * fo[:, :2]
        fan_xy = np.concatenate([ends, self.laser_origin[None, :2]])
        pts_t = st["points_truck"]
        return {
            "stripe": st,
            "k": st["peak"],
            "ground": gi,
            "lerp": (ia, ib, f),
            "pts_x": np.ascontiguousarray(pts_t[:, 0]),
            "pts_y": np.ascontiguousarray(pts_t[:, 1]),
            "fan_x": np.ascontiguousarray(fan_xy[:, 0]),
            "fan_y": np.ascontiguousarray(fan_xy[:, 1]),
            "z_max": float(pts_t[:, 2].max()),
        }

    def _flat_stripe(self, pose: Pose2D, solids) -> dict | None:
        """The stripe from the flat-ground table when no solid can meet a laser ray or hide a
        lit point from the camera (the tests of the traced path: within the fan's reach of the
        emitter, inside the box of the lit points and the camera), else None."""
        fl = self._flat
        if fl is None:
            return None
        world = self.world
        wx, wy = _columns_to_world(pose, fl["pts_x"], fl["pts_y"])
        if solids:
            from forkpilot.sim.camera import solid_table, solids_in_box

            tab = solid_table(world, solids)
            fan_x, fan_y = _columns_to_world(pose, fl["fan_x"], fl["fan_y"])
            if solids_in_box(tab, (fan_x.min(), fan_y.min()), (fan_x.max(), fan_y.max()), self.fan_top_m).any():
                return None
            cam = truck_to_world(pose, self.cam_origin[:2])
            z_hi = max(fl["z_max"], float(self.cam_origin[2]))
            lo = (min(wx.min(), cam[0]), min(wy.min(), cam[1]))
            hi = (max(wx.max(), cam[0]), max(wy.max(), cam[1]))
            if solids_in_box(tab, lo, hi, z_hi).any():
                return None
        _, ir_map, res, _, far_ir = world.albedo_maps
        ox, oy = world.raster_origin
        gi = fl["ground"]
        albedo = np.zeros(len(fl["k"]))
        if len(gi):
            mx = ((wx.take(gi) - ox) / res).astype(np.float32)
            my = ((wy.take(gi) - oy) / res).astype(np.float32)
            albedo[gi] = remap_flat(ir_map, mx, my, cv2.INTER_LINEAR, cv2.BORDER_CONSTANT, far_ir)[:, 0].astype(float) / world.ALBEDO_SCALE
        peak = fl["k"] * albedo
        ia, ib, f = fl["lerp"]
        out = dict(fl["stripe"])
        out["peak"] = peak
        out["col_peak"] = peak[ia] + f * (peak[ib] - peak[ia])
        return out

    # ------------------------------------------------------------------ frame

    def background(self, pose: Pose2D, t_s: float, solids) -> np.ndarray:
        world, g = self.world, self.bg_geom
        moving = solids[len(world.static_solids) :]
        alb = albedo_image(world, g, pose, moving, self.spec, t_s, infrared=True)
        sun = np.float32(self.cfg.sun_gain * world.cloud_factor(t_s) * world.scenario.sun.irradiance)
        sky = np.float32(self.cfg.sun_gain * 0.1 * world.scenario.sky.irradiance)
        # the light of a ground pixel from its 8-bit lit code: a 256-entry table
        lut = ((np.arange(256) / 255.0) * float(sun * world.sun_dir[2]) + float(sky)) / world.ALBEDO_SCALE
        light = cv2.LUT(cv2.extractChannel(alb, 1), lut.astype(np.float32).reshape(1, 256))
        bg = cv2.multiply(cv2.extractChannel(alb, 0), cv2.multiply(light, self._ground_f), dtype=cv2.CV_32F)
        depth = np.where(g.ground_mask, g.ground_t.reshape(g.shape), np.inf)
        draw_solids(world, g, pose, solids, np.array([sun]), np.array([sky]), bg[..., None], depth, np.full(g.shape, -1, np.int32), np.zeros(g.shape, np.int16), infrared=True)
        return bg

    def prime_noise(self, rng: np.random.Generator) -> None:
        """Draw the read-noise bank now (otherwise on the first frame)."""
        if self._bank is None and self.cfg.noise_std > 0:
            h, w = self.mount.height, self.mount.width
            # read noise in whole codes, split into its positive and negative parts so it is
            # applied with two saturating 8-bit operations; 4 frames of samples, each frame reads
            # one contiguous window at a random offset
            n = np.rint(rng.standard_normal(4 * h * w, dtype=np.float32) * np.float32(self.cfg.noise_std))
            self._bank = (np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8))

    def render(self, pose: Pose2D, t_s: float, rng: np.random.Generator, truth: bool = False):
        """uint8 (H, W) frame; with ``truth`` also the stripe dictionary of :meth:`stripe`."""
        world, cfg = self.world, self.cfg
        h, w = self.mount.height, self.mount.width
        solids = world.solids_at(t_s)
        # the dim, smooth background is upsampled as 8-bit codes; the stripe band is added to them in float
        bg = self.background(pose, t_s, solids)
        frame = cv2.resize(cv2.convertScaleAbs(bg), (w, h), interpolation=cv2.INTER_LINEAR)
        st = self.stripe(pose, t_s, solids)
        cols = st["cols"]
        if len(cols):
            speck = rng.gamma(cfg.speckle_looks, 1.0 / cfg.speckle_looks, size=len(cols)) if cfg.speckle_looks < 1e4 else 1.0
            amp = st["col_peak"] * speck
            prof = self._profile_flat if self.last_stripe_flat else None
            if prof is None:
                prof = self._profile(st["rows"], cols, st["col_sigma"])
                if self.last_stripe_flat:
                    self._profile_flat = prof
            r_lo, r_hi, flat, gauss = prof
            if r_hi > r_lo:
                # accumulate in the band of rows the stripe spans, not the whole frame
                band = np.bincount(flat, weights=(amp[:, None] * gauss).ravel(), minlength=(r_hi - r_lo) * w).reshape(r_hi - r_lo, w)
                # the band adds to the upsampled background codes (not a second float upsampling)
                frame[r_lo:r_hi] = cv2.convertScaleAbs(cv2.add(frame[r_lo:r_hi], band.astype(np.float32), dtype=cv2.CV_32F))
        if cfg.noise_std > 0:
            self.prime_noise(rng)
            pos, neg = self._bank
            n = h * w
            off = int(rng.integers(0, len(pos) - n + 1))
            frame = cv2.subtract(cv2.add(frame, pos[off : off + n].reshape(h, w)), neg[off : off + n].reshape(h, w))
        return (frame, st) if truth else frame

    _profile_flat = None

    def _profile(self, rows: np.ndarray, cols: np.ndarray, sig: np.ndarray):
        """The stripe's Gaussian profile across the rows of each column: (first row, end row,
        flat index into that band of rows, profile value) with the rows outside the image given
        zero weight. On bare flat ground the stripe's rows and widths are those of the table, so
        this is computed once and only the amplitudes change."""
        h, w = self.mount.height, self.mount.width
        k = int(min(12, math.ceil(4 * float(sig.max()))))
        r = np.floor(rows).astype(np.int64)[:, None] + np.arange(-k, k + 2)[None, :]
        gauss = np.exp(-0.5 * ((r - rows[:, None]) / sig[:, None]) ** 2)
        inside = (r >= 0) & (r < h)
        if not inside.any():
            return 0, 0, None, None
        r_lo, r_hi = int(r[inside].min()), int(r[inside].max()) + 1
        flat = np.where(inside, (np.clip(r, r_lo, r_hi - 1) - r_lo) * w + cols[:, None], 0).ravel()
        return r_lo, r_hi, flat, np.where(inside, gauss, 0.0)


def render_ir(world: World, pose: Pose2D | tuple, t_s: float = 0.0, rng: np.random.Generator | None = None, spec: VehicleSpec | None = None, truth: bool = False):
    """One frame of the laser-stripe camera at ``pose``: uint8 (H, W). Cached per world."""
    pose = pose if isinstance(pose, Pose2D) else Pose2D(*map(float, pose))
    spec = spec or default_spec()
    cam = world.renderer(("ir", id(spec)), lambda: IrCamera(world, spec))
    return cam.render(pose, t_s, rng if rng is not None else np.random.default_rng(0), truth=truth)
