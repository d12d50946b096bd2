"""The colour camera: a pinhole (optionally radially distorted) on the truck, rendering the world.

Every pixel's ray is precomputed once per camera in the truck frame; the ground lies in the plane
z = 0 of the truck frame (the truck drives on flat ground), so image -> ground is a homography and a
frame reads the world's baked albedo and shadow maps with perspective warps (``cv2.warpPerspective``,
full resolution for the near rows, a 1/8 level beyond 12 m), then shades them — no Python loop per
pixel. Solid objects (boxes, cylinders, spheres) are ray-cast only inside their projected bounding
rectangle (clipped at the near plane), with a depth test. The ground-truth layers (material, lit
fraction) come from a second path that looks every field up separately (``layers=True``).

Shading (linear radiance, then exposure): ground and objects reflect albedo × (sun + sky) where the
sun term is ``sun.colour × irradiance × cos(incidence) × lit`` and the sky term ``sky.colour ×
irradiance`` (half of it on vertical faces). Interpretation: in a shadow only the blue sky light
remains, so a shadow darkens R and G more than B — the physics behind the paper's pre-processing
P = B/255 + B/(R+G+B), which keeps B/(R+G+B) up in the shadow while B/255 goes down.

Exposure: ``fixed`` (gain) or ``auto`` (the gain moves by ``auto_rate`` of its log error each frame
towards a mean of ``target_mean`` over the lower half of the frame). Noise: read noise plus photon
noise (std sqrt(read² + shot²·DN) of the signal), drawn from a bank of Gaussian samples generated once
from the caller's generator and sliced at random offsets each frame (the same statistics at a
fraction of the cost); codes are rounded to the nearest integer and saturate at 255.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.world import BOX, CYLINDER, SPHERE, Solid, World
from forkpilot.vehicle.mounts import intrinsic_matrix, project_truck_points, rotation_camera2truck
from forkpilot.vehicle.spec import CameraMount, VehicleSpec, default_spec

#: beyond this ground distance a camera reads the coarse albedo maps
FAR_GROUND_M = 12.0

_DYN_X0, _DYN_Y0, _DYN_RES, _DYN_W, _DYN_H = -4.0, -12.0, 0.05, 640, 480  # truck-frame window of moving shadows


def pixel_rays(mount: CameraMount, k1: float = 0.0, k2: float = 0.0) -> np.ndarray:
    """Unit rays (H·W, 3) in the truck frame through every pixel centre (row-major). With k1/k2
    the pixel positions are undistorted first (OpenCV radial model)."""
    v, u = np.mgrid[0 : mount.height, 0 : mount.width].astype(np.float64)
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    if k1 or k2:
        k = intrinsic_matrix(mount)
        norm = cv2.undistortPoints(uv.reshape(-1, 1, 2), k, np.array([k1, k2, 0.0, 0.0]), criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)).reshape(-1, 2)
    else:
        norm = np.stack([(uv[:, 0] - mount.cx) / mount.fx, (uv[:, 1] - mount.cy) / mount.fy], axis=1)
    d = np.concatenate([norm, np.ones((len(norm), 1))], axis=1) @ rotation_camera2truck(mount).T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def truck_to_world(pose: Pose2D, pts: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    x = pose.x_m + c * pts[..., 0] - s * pts[..., 1]
    y = pose.y_m + s * pts[..., 0] + c * pts[..., 1]
    return np.stack([x, y], axis=-1)


def world_to_truck(pose: Pose2D, pts: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    dx, dy = pts[..., 0] - pose.x_m, pts[..., 1] - pose.y_m
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def truck_solid(spec: VehicleSpec, pose: Pose2D) -> Solid:
    """The truck's body as a box (footprint × height), for its own shadow."""
    g = spec.geometry
    cx = (g.front_m - g.rear_overhang_m) / 2
    x, y = truck_to_world(pose, np.array([cx, 0.0]))
    return Solid("truck", 0, float(x), float(y), pose.theta_rad, g.length_m / 2, g.width_m / 2, 0.0, g.height_m, 0.0, np.zeros(3), 0.0, obstacle=False)


class ImagingGeometry:
    """What does not change from frame to frame for one mounted camera: pinhole rays, ground hits
    and the homography from image pixels to the truck's ground plane. With distortion, frames are
    rendered through the pinhole and resampled once (``distort_map``)."""

    def __init__(self, mount: CameraMount, k1: float = 0.0, k2: float = 0.0, max_ground_m: float = 3000.0):
        self.mount = mount
        self.shape = (mount.height, mount.width)
        self.rays = pixel_rays(mount)
        self.origin = np.array([mount.x_m, mount.y_m, mount.z_m])
        #: rows: ray x, y, z and x² + y² (float32) of every pixel (row-major), for ``take``
        rt = self.rays.astype(np.float32)
        self.ray_planes_flat = np.ascontiguousarray(np.concatenate([rt, (rt[:, :2] ** 2).sum(axis=1, keepdims=True)], axis=1).T)

        self._r_c2t = rotation_camera2truck(mount)
        dz = self.rays[:, 2]
        with np.errstate(divide="ignore"):
            tg = np.where(dz < -1e-9, -mount.z_m / dz, np.inf)
        tg = np.where(tg <= max_ground_m, tg, np.inf)
        self.ground_t = tg
        self.ground_mask = np.isfinite(tg).reshape(self.shape)
        gi = np.flatnonzero(np.isfinite(tg))
        #: nearest ground point seen, along the truck's x axis [m]
        self.nearest_ground_x_m = float((mount.x_m + tg[gi] * self.rays[gi, 0]).min()) if len(gi) else np.inf
        rows_with_ground = np.flatnonzero(self.ground_mask.any(axis=1))
        self.first_ground_row = int(rows_with_ground[0]) if len(rows_with_ground) else self.shape[0]
        # first row whose every ground pixel is nearer than FAR_GROUND_M (flat ground, no roll)
        far = np.where(self.ground_mask, tg.reshape(self.shape), 0.0).max(axis=1) > FAR_GROUND_M
        self.split_row = int(max(self.first_ground_row, np.flatnonzero(far)[-1] + 1 if far.any() else 0))
        self.sky_idx = np.flatnonzero(~np.isfinite(tg))
        #: per row, the farthest ground distance (along the ray) of that row and every row below
        #: (inf for rows with sky): a solid nearer than nothing in a row cannot win a pixel there
        row_far = np.where(self.ground_mask, tg.reshape(self.shape), np.inf).max(axis=1)
        self.row_far_m = np.maximum.accumulate(row_far[::-1])[::-1].copy()
        #: when every pixel sees the ground, the farthest ground point seen (horizontally, from the
        #: camera): nothing beyond it can be in front of the ground, so solids there are not drawn
        self.max_ground_xy_m = np.inf
        if len(gi) == len(tg):
            self.max_ground_xy_m = float((tg * np.hypot(self.rays[:, 0], self.rays[:, 1])).max())
        # ground point of pixel (u, v): [X w, Y w, w] = M R K^-1 [u, v, 1] with M = [[-z,0,ox],[0,-z,oy],[0,0,1]]
        m = np.array([[-mount.z_m, 0.0, mount.x_m], [0.0, -mount.z_m, mount.y_m], [0.0, 0.0, 1.0]])
        self.h_img2truck = m @ rotation_camera2truck(mount) @ np.linalg.inv(intrinsic_matrix(mount))
        self.distorted = bool(k1 or k2)
        self.distort_map = None
        if self.distorted:
            v, u = np.mgrid[0 : mount.height, 0 : mount.width].astype(np.float64)
            k = intrinsic_matrix(mount)
            norm = cv2.undistortPoints(
                np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2), k, np.array([k1, k2, 0.0, 0.0]),
                criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10),
            ).reshape(-1, 2)
            mx = (norm[:, 0] * mount.fx + mount.cx).reshape(self.shape).astype(np.float32)
            my = (norm[:, 1] * mount.fy + mount.cy).reshape(self.shape).astype(np.float32)
            self.distort_map = (mx, my)

    def sphere_rect(self, x_t: float, y_t: float, z_t: float, r: float, margin_px: int = 2):
        """Exact pixel bounds of a sphere (centre in the truck frame): the silhouette's extremes in
        u and v are where planes through the camera centre touch the sphere. None when outside the
        frame, False when the camera is too close for the closed form (use :meth:`rect_of`)."""
        m = self.mount
        pc = (np.array([x_t, y_t, z_t]) - self.origin) @ self._r_c2t
        X, Y, Z = float(pc[0]), float(pc[1]), float(pc[2])
        dxz, dyz = math.hypot(X, Z), math.hypot(Y, Z)
        if Z <= 0 or dxz <= 1.01 * r or dyz <= 1.01 * r:
            return False
        ax, ay = math.atan2(X, Z), math.atan2(Y, Z)
        bx, by = math.asin(r / dxz), math.asin(r / dyz)
        if ax + bx >= math.pi / 2 - 1e-3 or ax - bx <= -math.pi / 2 + 1e-3 or ay + by >= math.pi / 2 - 1e-3 or ay - by <= -math.pi / 2 + 1e-3:
            return False
        u0, u1 = m.cx + m.fx * math.tan(ax - bx), m.cx + m.fx * math.tan(ax + bx)
        v0, v1 = m.cy + m.fy * math.tan(ay - by), m.cy + m.fy * math.tan(ay + by)
        h, w = self.shape
        c0 = int(max(0, math.floor(u0) - margin_px))
        c1 = int(min(w, math.ceil(u1) + margin_px + 1))
        r0 = int(max(0, math.floor(v0) - margin_px))
        r1 = int(min(h, math.ceil(v1) + margin_px + 1))
        if c0 >= c1 or r0 >= r1:
            return None
        return r0, r1, c0, c1

    _PAIRS = np.array([(i, j) for i in range(8) for j in range(i + 1, 8)])
    _NEAR_M = 0.05

    def rect_of(self, corners_truck: np.ndarray, margin_px: int = 3) -> tuple[int, int, int, int] | None:
        """Pixel rectangle (r0, r1, c0, c1) covering the projection of a convex solid given by its
        8 bounding corners, None when it is behind the camera or outside the frame. A solid that
        straddles the camera's near plane is clipped there (segments between corners cut at the
        plane), so a tree beside the truck does not cost a full-frame ray cast."""
        m = self.mount
        pc = (corners_truck - self.origin) @ self._r_c2t
        z = pc[:, 2]
        near = self._NEAR_M
        front = z > near
        if not front.any():
            return None
        pts = pc[front]
        if not front.all():
            i, j = self._PAIRS[:, 0], self._PAIRS[:, 1]
            cut = front[i] != front[j]
            if cut.any():
                i, j = i[cut], j[cut]
                f = (near - z[i]) / (z[j] - z[i])
                pts = np.concatenate([pts, pc[i] + f[:, None] * (pc[j] - pc[i])])
        u = m.fx * pts[:, 0] / pts[:, 2] + m.cx
        v = m.fy * pts[:, 1] / pts[:, 2] + m.cy
        h, w = self.shape
        c0 = int(max(0, math.floor(u.min()) - margin_px))
        c1 = int(min(w, math.ceil(u.max()) + margin_px + 1))
        r0 = int(max(0, math.floor(v.min()) - margin_px))
        r1 = int(min(h, math.ceil(v.max()) + margin_px + 1))
        if c0 >= c1 or r0 >= r1:
            return None
        return r0, r1, c0, c1


def pose_matrix(pose: Pose2D) -> np.ndarray:
    """3x3 homogeneous truck -> world transform of the ground plane."""
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    return np.array([[c, -s, pose.x_m], [s, c, pose.y_m], [0.0, 0.0, 1.0]])


def raster_matrix(x0: float, y0: float, res: float) -> np.ndarray:
    return np.array([[1.0 / res, 0.0, -x0 / res], [0.0, 1.0 / res, -y0 / res], [0.0, 0.0, 1.0]])


def warp_field(field: np.ndarray, h_img2field: np.ndarray, shape: tuple[int, int], border: float, nearest: bool = False) -> np.ndarray:
    flags = (cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR) | cv2.WARP_INVERSE_MAP
    return cv2.warpPerspective(field, h_img2field, (shape[1], shape[0]), flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=border)


def ground_layers_image(world: World, geom: ImagingGeometry, pose: Pose2D, moving: list[Solid], spec: VehicleSpec | None, t_s: float | None = None):
    """Per-pixel ground layers for one view (H, W): material id (int16), sun-lit fraction and
    texture factor (float32). Every lookup is one perspective warp of a world raster."""
    shape = geom.shape
    h_world = pose_matrix(pose) @ geom.h_img2truck
    ox, oy = world.raster_origin
    off = warp_field(world.offset_field, raster_matrix(ox, oy, world.offset_res) @ h_world, shape, 1e3)
    mat = world.material_from_offset(off)
    if world.scenario.patches:
        pid = warp_field(world.patch_field, raster_matrix(ox, oy, world.fine_res) @ h_world, shape, 0, nearest=True).astype(np.int16)
        mat = np.where(pid > 0, pid - 1, mat)
    lit = warp_field(world.lit_field, raster_matrix(ox, oy, world.fine_res) @ h_world, shape, 1.0)
    dyn = dynamic_shadow_window(world, pose, moving, spec, t_s)
    if dyn is not None:
        lit = lit * warp_field(dyn, raster_matrix(_DYN_X0, _DYN_Y0, _DYN_RES) @ geom.h_img2truck, shape, 1.0)
    tex = world.texture_image(h_world, shape)
    amp = cv2.LUT(mat.astype(np.uint8), world.texture_lut)
    tex = 1.0 + amp * tex
    return mat, lit, np.clip(tex, 0.2, 3.0)


class _ShadowWindow:
    """The truck-frame window where the truck's own shadow and those of moving things are drawn
    each frame. The buffer persists; only the rectangles drawn last time are reset.

    The outlines of a pose are computed first (:meth:`prepare`, which also gives ``max_x_m``) and
    drawn only when a camera that sees that far asks for the buffer (:meth:`buffer`): the colour
    camera's ground starts beyond the truck's own shadow on most headings, so its frames skip the
    fill and the reset. The buffer a camera gets is the same either way (every drawn rectangle is
    reset before the next drawing)."""

    def __init__(self):
        self.buf = np.ones((_DYN_H, _DYN_W), np.float32)
        self.dirty: list[tuple[int, int, int, int]] = []
        self.key = None
        self.max_x_m = -np.inf  # farthest reach (truck frame) of what is to be drawn
        self._pending: list[tuple[np.ndarray, tuple[int, int, int, int]]] = []
        self._drawn = True

    def prepare(self, world: World, pose: Pose2D, solids: list[Solid], spec: VehicleSpec | None, key=None) -> None:
        if key is not None and key == self.key:
            return
        self.key = key
        self.max_x_m = -np.inf
        polys = []
        if spec is not None:
            polys.append(truck_solid(spec, pose).shadow_polygon(world.sun_dir))
        for s in solids:
            polys.append(s.shadow_polygon(world.sun_dir))
        pending = []
        for p in polys:
            q = (world_to_truck(pose, p) - (_DYN_X0, _DYN_Y0)) / _DYN_RES
            c0, r0 = np.floor(q.min(axis=0)).astype(int) - 1
            c1, r1 = np.ceil(q.max(axis=0)).astype(int) + 2
            c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, _DYN_W), min(r1, _DYN_H)
            if c0 >= c1 or r0 >= r1:
                continue
            pending.append((np.round(q * 16).astype(np.int32), (r0, r1, c0, c1)))
            self.max_x_m = max(self.max_x_m, float(q[:, 0].max()) * _DYN_RES + _DYN_X0)
        self._pending = pending
        self._drawn = False

    def buffer(self) -> np.ndarray | None:
        """The window with the prepared outlines drawn (None when none falls in it)."""
        if not self._drawn:
            for r0, r1, c0, c1 in self.dirty:
                self.buf[r0:r1, c0:c1] = 1.0
            self.dirty = []
            for pts, rect in self._pending:
                cv2.fillConvexPoly(self.buf, pts, 0.0, lineType=cv2.LINE_AA, shift=4)
                self.dirty.append(rect)
            self._drawn = True
        return self.buf if self.dirty else None

    def draw(self, world: World, pose: Pose2D, solids: list[Solid], spec: VehicleSpec | None, key=None) -> np.ndarray | None:
        self.prepare(world, pose, solids, spec, key)
        return self.buffer()


def albedo_image(world: World, geom: ImagingGeometry, pose: Pose2D, moving: list[Solid], spec: VehicleSpec | None, t_s: float | None, infrared: bool, first_row: int = 0) -> np.ndarray:
    """Baked ground albedo and light of one view: uint8 (H, W, 4) RGB + lit, or (H, W, 2) IR +
    lit for infrared; albedo x ``World.ALBEDO_SCALE``, the sun-lit fraction x 255 (static
    shadows, times the moving ones and the truck's). Rows above the first ground row are 0.
    One warp per band of rows: rows that see ground farther than ``FAR_GROUND_M`` read the
    1/8-resolution maps (each of their pixels covers decimetres to metres of ground), the nearer
    rows the full-resolution ones. The array is the geometry's buffer, valid until its next call.
    ``first_row``: rows above it are left as they are (not rendered)."""
    rgbl, irl, res, far_rgb, far_ir = world.albedo_maps
    c_rgbl, c_irl, c_res = world.albedo_maps_coarse
    h, w = geom.shape
    h_world = pose_matrix(pose) @ geom.h_img2truck
    ox, oy = world.raster_origin
    src, far, csrc = (irl, far_ir, c_irl) if infrared else (rgbl, far_rgb, c_rgbl)
    bufs = geom.__dict__.setdefault("_albedo_buffers", {})
    alb = bufs.get(infrared)
    if alb is None:
        alb = bufs[infrared] = np.zeros((h, w, src.shape[2]), np.uint8)
    dyn = dynamic_shadow_window(world, pose, moving, spec, t_s, geom.nearest_ground_x_m)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    fg, sp = max(geom.first_ground_row, first_row), max(geom.split_row, first_row)
    for r0, r1, a_src, a_res in ((fg, sp, csrc, c_res), (sp, h, src, res)):
        if r1 <= r0:
            continue
        shift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, float(r0)], [0.0, 0.0, 1.0]])
        m = h_world @ shift
        size = (w, r1 - r0)
        cv2.warpPerspective(a_src, raster_matrix(ox, oy, a_res) @ m, size, dst=alb[r0:r1], flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=far)
        if dyn is not None:
            d = cv2.warpPerspective(dyn, raster_matrix(_DYN_X0, _DYN_Y0, _DYN_RES) @ geom.h_img2truck @ shift, size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
            lit = cv2.extractChannel(alb[r0:r1], alb.shape[2] - 1)
            alb[r0:r1, :, -1] = cv2.multiply(lit, d, dtype=cv2.CV_8U)
    return alb


def truck_shadow_reach_m(world: World, spec: VehicleSpec) -> float:
    """Farthest truck-frame x [m] the truck's own shadow can reach at any heading: the front of
    its box plus the box's top times the horizontal sun shift (the sun is fixed in the world, so
    turning the truck only turns the shift), plus 1 mm for rounding."""

    def reach() -> float:
        body = truck_solid(spec, Pose2D(0.0, 0.0, 0.0))
        sd = world.sun_dir
        shift = math.hypot(float(sd[0]), float(sd[1])) / float(sd[2])
        return body.x_m + body.half_length_m + (body.z0_m + body.height_m) * shift + 1e-3

    return world.renderer(("truck-shadow-reach", id(spec)), reach)


def dynamic_shadow_window(world: World, pose: Pose2D, solids: list[Solid], spec: VehicleSpec | None, t_s: float | None = None, nearest_x_m: float = -np.inf) -> np.ndarray | None:
    """Sun-lit fraction in the truck-frame window from the truck's own shadow and moving solids
    (None when nothing falls in it, or when it all falls short of ``nearest_x_m``, the nearest
    ground a camera sees, truck x). Shared by the cameras of a world: one drawing per pose."""
    if not solids and (spec is None or truck_shadow_reach_m(world, spec) < nearest_x_m):
        return None  # only the truck's own shadow, and it falls short whatever the heading
    win = world.renderer(("shadow-window",), _ShadowWindow)
    key = None if t_s is None else (pose.x_m, pose.y_m, pose.theta_rad, t_s, id(spec))
    win.prepare(world, pose, solids, spec, key)
    if win.max_x_m < nearest_x_m:
        return None  # the moving shadows all fall short of what this camera sees
    return win.buffer()


class ColourCamera:
    """Renders frames of one camera of one world. Keeps the auto-exposure state between frames.
    ``first_row_fraction``: :meth:`render` renders only the rows from this fraction of the height
    on (rows above are 0; the others are the bytes of the whole frame); the simulator node sets
    it from ``camera.render_from_row_fraction``."""

    def __init__(self, world: World, mount: CameraMount | None = None, spec: VehicleSpec | None = None, first_row_fraction: float = 0.0):
        self.world = world
        self.spec = spec or default_spec()
        self.mount = mount or self.spec.sensors.camera
        cfg = world.config.camera
        self.cfg = cfg
        self.geom = ImagingGeometry(self.mount, cfg.k1, cfg.k2)
        self.gain = cfg.gain
        self._bank: np.ndarray | None = None
        g = self.geom
        h, w = g.shape
        el = np.arcsin(np.clip(g.rays[:, 2], 0.0, 1.0))
        sky = world.scenario.sky
        wgt = np.sqrt(np.clip(np.sin(el), 0.0, 1.0))[:, None]
        self.sky_image = (((1 - wgt) * np.array(sky.horizon_colour) + wgt * np.array(sky.zenith_colour)) * sky.irradiance).astype(np.float32).reshape(h, w, 3)
        self.ground_depth = np.where(g.ground_mask, g.ground_t.reshape(h, w), np.inf)
        self._ground_f = g.ground_mask.astype(np.float32)
        self._sky_planes = [np.ascontiguousarray(self.sky_image[..., c] * (1.0 - self._ground_f)) for c in range(3)]
        lut = np.zeros((3, 1, 256), np.float32)
        lut[:, 0, : len(world.material_rgb)] = world.material_rgb.T
        self._albedo_lut = lut
        # sky pixels in the rows that also see ground (near the horizon, where the ground beyond
        # 3 km is cut): the fast path fills them from the sky image after shading the ground rows
        fg = g.first_ground_row
        sky_px = np.flatnonzero(~g.ground_mask[fg:].ravel())
        self._mixed_sky = (sky_px + fg * w, np.ascontiguousarray(self.sky_image[fg:].reshape(-1, 3)[sky_px]))
        # std of read and photon noise, sqrt(read^2 + shot^2 DN), at each output code
        codes = np.arange(256, dtype=np.float64)
        self._sigma_lut = np.sqrt(cfg.noise_std**2 + cfg.shot_noise**2 * codes).astype(np.float32).reshape(1, 256)
        self._scratch: tuple | None = None
        #: first row :meth:`render` renders; with distortion every row, because a distorted row
        #: mixes pinhole rows from above and below it
        self.first_row = 0 if g.distorted else min(h, int(round(float(first_row_fraction) * h)))
        r = self.first_row
        keep = sky_px + fg * w >= r * w
        self._mixed_sky_from = (sky_px[keep] + fg * w, self._mixed_sky[1][keep]) if r > fg else self._mixed_sky

    def radiance(self, pose: Pose2D, t_s: float, layers: bool = True) -> tuple[np.ndarray, dict]:
        """Linear radiance (H, W, 3) float32 and layers (H, W): ``depth_m`` (along the ray, inf for
        sky), ``lit`` (sun-lit fraction of the ground, 1 elsewhere), ``material`` (ground material id,
        -1 off the ground), ``solid`` (index into ``solids`` or -1); and ``solids``. Without
        ``layers`` the ground comes from the baked albedo + lit map in one lookup (the running
        simulator's path) and only ``depth_m`` and ``solid`` are filled."""
        if not layers:
            return self._signal(pose, t_s, 1.0)
        world, g = self.world, self.geom
        solids = world.solids_at(t_s)
        moving = solids[len(world.static_solids) :]
        sun = world.sun_rgb_at(t_s).astype(np.float32)
        sun_ground = sun * np.float32(world.sun_dir[2])
        sky = world.sky_rgb.astype(np.float32)
        gm = g.ground_mask
        mat, lit, tex = ground_layers_image(world, g, pose, moving, self.spec, t_s)
        # planar arithmetic (one channel at a time) is several times faster than (H, W, 3) broadcasts
        mat8 = mat.astype(np.uint8)
        planes = []
        for c in range(3):
            albedo = cv2.LUT(mat8, self._albedo_lut[c])
            planes.append((albedo * tex * (lit * sun_ground[c] + sky[c])) * self._ground_f + self._sky_planes[c])
        mat = np.where(gm, mat, -1).astype(np.int16)
        lit = np.where(gm, lit, 1.0).astype(np.float32)
        out = cv2.merge(planes)
        depth = self.ground_depth.copy()
        solid_idx = np.full(g.shape, -1, np.int32)
        draw_solids(world, g, pose, solids, sun, sky, out, depth, solid_idx, mat, infrared=False)
        return self._distort(out, {"depth_m": depth, "lit": lit, "material": mat, "solid": solid_idx, "solids": solids})

    def _distort(self, out: np.ndarray, layers: dict) -> tuple[np.ndarray, dict]:
        g = self.geom
        if g.distorted:
            mx, my = g.distort_map
            out = cv2.remap(out, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            for k in ("depth_m", "lit"):
                layers[k] = cv2.remap(layers[k].astype(np.float32), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
            for k in ("material", "solid"):
                layers[k] = cv2.remap(layers[k].astype(np.float32), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE).astype(np.int32)
        return out, layers

    def _signal(self, pose: Pose2D, t_s: float, gain: float, scratch: bool = False, first_row: int = 0) -> tuple[np.ndarray, dict]:
        """Radiance x ``gain`` (H, W, 3) float32 — the exposed signal before noise, or the radiance
        itself with gain 1 — from the baked albedo + lit maps, and the layers (``depth_m``,
        ``solid``; ``lit`` 1 and ``material`` -1 everywhere). The light of a ground pixel is a
        function of its 8-bit lit code only, so it comes from a 256-entry table (sun x lit + sky,
        times the gain) and the ground costs one warp, one table lookup and one product; the
        gain is folded into the table, the sky and the solids' light instead of a pass of its own.
        With ``scratch`` the layers are the camera's buffers (valid until its next frame), reset
        only where solids were drawn last time instead of copied whole. Rows above ``first_row``
        are 0 (not rendered); the rows from it on are those of the whole frame, byte for byte."""
        world, g = self.world, self.geom
        h, w = g.shape
        solids = world.solids_at(t_s)
        moving = solids[len(world.static_solids) :]
        sun = world.sun_rgb_at(t_s) * gain
        sky = world.sky_rgb * gain
        out = np.empty((h, w, 3), np.float32)
        if first_row:
            out[:first_row] = 0.0
        fg = max(g.first_ground_row, first_row)
        if fg > first_row:
            cv2.multiply(self.sky_image[first_row:fg], (float(gain),) * 3, dst=out[first_row:fg])
        if fg < h:
            alb = albedo_image(world, g, pose, moving, self.spec, t_s, infrared=False, first_row=first_row)[fg:]
            k = 1.0 / world.ALBEDO_SCALE
            lut = (((np.arange(256) / 255.0)[:, None] * (sun * world.sun_dir[2])[None, :] + sky[None, :]) * k).astype(np.float32)
            # three one-channel lookups of the lit code, merged: the same values as one lookup of
            # a three-channel table in the lit code made RGB, at two thirds of the cost
            lit = cv2.extractChannel(alb, 3)
            light = cv2.merge([cv2.LUT(lit, np.ascontiguousarray(lut[:, c]).reshape(1, 256)) for c in range(3)])
            cv2.multiply(cv2.cvtColor(alb, cv2.COLOR_RGBA2RGB), light, dst=out[fg:], dtype=cv2.CV_32F)
            idx, val = self._mixed_sky_from if first_row == self.first_row else self._mixed_sky
            if first_row and first_row != self.first_row:
                keep = idx >= first_row * w
                idx, val = idx[keep], val[keep]
            if len(idx):
                out.reshape(-1, 3)[idx] = val * np.float32(gain)
        if scratch:
            if self._scratch is None:
                self._scratch = (self.ground_depth.copy(), np.full(g.shape, -1, np.int32), np.full(g.shape, -1, np.int16), np.ones(g.shape, np.float32), _NO_PIXELS)
            depth, solid_idx, mat, lit, last = self._scratch
            np.put(depth.reshape(-1), last, self.ground_depth.reshape(-1).take(last))
            np.put(solid_idx.reshape(-1), last, -1)
        else:
            depth = self.ground_depth.copy()
            solid_idx = np.full(g.shape, -1, np.int32)
            mat = np.full(g.shape, -1, np.int16)
            lit = np.ones(g.shape, np.float32)
        won = draw_solids(world, g, pose, solids, sun.astype(np.float32), sky.astype(np.float32), out, depth, solid_idx, mat, infrared=False, first_row=first_row)
        if scratch:
            self._scratch = (depth, solid_idx, mat, lit, won)
        return self._distort(out, {"depth_m": depth, "lit": lit, "material": mat, "solid": solid_idx, "solids": solids})

    def prime_noise(self, rng: np.random.Generator) -> None:
        """Draw the noise bank now (otherwise on the first frame): 4 frames of Gaussian samples;
        each frame reads one contiguous frame-sized window at a random offset."""
        if self._bank is None and (self.cfg.noise_std > 0 or self.cfg.shot_noise > 0):
            h, w = self.geom.shape
            self._bank = rng.standard_normal(4 * h * w * 3, dtype=np.float32)

    def expose(self, radiance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Radiance -> uint8 (H, W, 3) with exposure, noise and saturation; updates auto exposure."""
        return self._expose_signal(cv2.multiply(radiance, (float(self.gain),) * 3), rng)

    def _expose_signal(self, dn: np.ndarray, rng: np.random.Generator, first_row: int = 0) -> np.ndarray:
        """Exposed signal (DN, float32 (H, W, 3), >= 0) -> uint8 with read and photon noise,
        rounding to the nearest code and saturation; updates the auto exposure. Interpretation:
        the noise std sqrt(read² + shot²·DN) is that of the nearest code (a table of 256), at most
        half a code from DN: the std changes by < 0.1 % over half a code. Rows above
        ``first_row`` (not rendered) are 0; the others are those of the whole frame, whose noise
        window they read at the same places."""
        cfg = self.cfg
        h, w = self.geom.shape
        r = first_row
        img = np.zeros((h, w, 3), np.uint8) if r else None
        if cfg.noise_std > 0 or cfg.shot_noise > 0:
            self.prime_noise(rng)
            n = h * w * 3
            off = int(rng.integers(0, len(self._bank) - n + 1))
            noise = self._bank[off + r * w * 3 : off + n].reshape(h - r, w, 3)
            sigma = cv2.LUT(cv2.convertScaleAbs(dn[r:]), self._sigma_lut)
            # the sum rounded to the nearest code and saturated to [0, 255] in one operation
            low = cv2.add(dn[r:], cv2.multiply(sigma, noise), dst=None if img is None else img[r:], dtype=cv2.CV_8U)
        else:
            low = cv2.convertScaleAbs(dn[r:], dst=None if img is None else img[r:])  # nearest code, saturated at 255 (dn >= 0)
        if img is None:
            img = low
        if cfg.exposure == "auto":
            m = float(np.mean(cv2.mean(dn[h // 2 :])[:3]))
            if m > 1e-6:
                err = math.log(cfg.target_mean / m)
                self.gain = float(np.clip(self.gain * math.exp(cfg.auto_rate * err), cfg.min_gain, cfg.max_gain))
        return img

    def settle_exposure(self, pose: Pose2D, t_s: float) -> None:
        """Put the auto exposure where it would be after many frames at this pose."""
        if self.cfg.exposure != "auto":
            return
        rad, _ = self.radiance(pose, t_s, layers=False)
        h, w = self.geom.shape
        m = float(rad[h // 2 :].mean())
        if m > 1e-9:
            self.gain = float(np.clip(self.cfg.target_mean / m, self.cfg.min_gain, self.cfg.max_gain))

    def render(self, pose: Pose2D, t_s: float, rng: np.random.Generator, layers: bool = False):
        if layers:
            rad, lay = self.radiance(pose, t_s, layers=True)
            return self.expose(rad, rng), lay
        dn, _ = self._signal(pose, t_s, self.gain, scratch=True, first_row=self.first_row)
        return self._expose_signal(dn, rng, self.first_row)


class SolidTable:
    """The fields of a list of solids as arrays, for the per-frame culling and bounds of every
    solid in a few array operations instead of a Python loop (the static solids of a world are
    tabulated once; moving ones at each frame)."""

    def __init__(self, solids: list[Solid]):
        n = len(solids)
        self.x = np.array([s.x_m for s in solids], float).reshape(n)
        self.y = np.array([s.y_m for s in solids], float).reshape(n)
        self.z0 = np.array([s.z0_m for s in solids], float).reshape(n)
        self.radius = np.array([s.radius_m for s in solids], float).reshape(n)
        self.bound = np.array([s.bound_radius_m for s in solids], float).reshape(n)
        self.sphere = np.array([s.shape == SPHERE for s in solids], bool).reshape(n)
        self.corners = np.array([s.corners_cached() for s in solids], float).reshape(n, 8, 3)
        # a sphere round each solid (centre height, radius): the nearest any of its points can be
        bot = np.array([s.bottom_m for s in solids], float).reshape(n)
        top = np.array([s.top_m for s in solids], float).reshape(n)
        self.bottom = bot
        self.zc = (bot + top) / 2
        # the footprint's axis-aligned box (world x, y)
        xy = self.corners[..., :2]
        self.xy_lo = xy.min(axis=1).reshape(n, 2)
        self.xy_hi = xy.max(axis=1).reshape(n, 2)
        self.r3 = np.hypot(self.bound, (top - bot) / 2)

    @staticmethod
    def concat(a: "SolidTable", b: "SolidTable") -> "SolidTable":
        out = SolidTable.__new__(SolidTable)
        for k in ("x", "y", "z0", "radius", "bound", "sphere", "corners", "bottom", "zc", "r3", "xy_lo", "xy_hi"):
            setattr(out, k, np.concatenate([getattr(a, k), getattr(b, k)]))
        return out


def solids_in_box(tab: SolidTable, lo, hi, z_max: float) -> np.ndarray:
    """Which solids (bool per row of ``tab``) reach below ``z_max`` with a footprint whose box
    overlaps the world box [lo, hi] (x, y): nothing else can meet a segment inside that box
    below that height."""
    return (tab.bottom < z_max) & (tab.xy_hi[:, 0] > lo[0]) & (tab.xy_lo[:, 0] < hi[0]) & (tab.xy_hi[:, 1] > lo[1]) & (tab.xy_lo[:, 1] < hi[1])


def solid_table(world: World, solids: list[Solid]) -> SolidTable:
    """Table of ``solids``; the world's static solids (the head of ``solids_at``) come from a cache."""
    static = world.static_solids
    n = len(static)
    if n and len(solids) >= n and all(a is b for a, b in zip(solids, static)):
        head = world.renderer(("solid-table",), lambda: SolidTable(static))
        if len(solids) == n:
            return head
        # the moving solids at one time are fresh objects for each sensor: the whole table of the
        # last positions is kept, keyed by what defines them
        key = tuple((q.kind, q.x_m, q.y_m, q.yaw_rad) for q in solids[n:])
        memo = world.renderer(("solid-table-moving",), dict)
        if memo.get("key") != key:
            memo["key"], memo["table"] = key, SolidTable.concat(head, SolidTable(solids[n:]))
        return memo["table"]
    return SolidTable(solids)


def sphere_rects(g: "ImagingGeometry", centres_truck: np.ndarray, radius: np.ndarray, margin_px: int = 2):
    """:meth:`ImagingGeometry.sphere_rect` for many spheres at once: (status, r0, r1, c0, c1) with
    status 1 (a rectangle), 0 (outside the frame) or -1 (too close for the closed form)."""
    m = g.mount
    pc = (centres_truck - g.origin) @ g._r_c2t
    X, Y, Z = pc[:, 0], pc[:, 1], pc[:, 2]
    dxz, dyz = np.hypot(X, Z), np.hypot(Y, Z)
    close = (Z <= 0) | (dxz <= 1.01 * radius) | (dyz <= 1.01 * radius)
    with np.errstate(invalid="ignore", divide="ignore"):
        ax, ay = np.arctan2(X, Z), np.arctan2(Y, Z)
        bx = np.arcsin(np.where(close, 0.0, radius / np.where(close, 1.0, dxz)))
        by = np.arcsin(np.where(close, 0.0, radius / np.where(close, 1.0, dyz)))
        lim = math.pi / 2 - 1e-3
        close |= (ax + bx >= lim) | (ax - bx <= -lim) | (ay + by >= lim) | (ay - by <= -lim)
        u0, u1 = m.cx + m.fx * np.tan(ax - bx), m.cx + m.fx * np.tan(ax + bx)
        v0, v1 = m.cy + m.fy * np.tan(ay - by), m.cy + m.fy * np.tan(ay + by)
    return _rect_arrays(g, close, u0, u1, v0, v1, margin_px)


def _rect_arrays(g, bad, u0, u1, v0, v1, margin_px):
    # the four bounds as the rows of one array: the operations of the per-bound form, a few
    # calls instead of twenty on arrays of a few solids
    h, w = g.shape
    b = np.where(bad, 0.0, np.array([u0, v0, u1, v1], dtype=np.float64))
    lo = np.maximum(0, np.floor(b[:2]).astype(np.int64) - margin_px)
    hi = np.minimum(np.array([[w], [h]]), np.ceil(b[2:]).astype(np.int64) + margin_px + 1)
    c0, r0 = lo
    c1, r1 = hi
    status = np.where(bad, -1, np.where((lo >= hi).any(axis=0), 0, 1))
    return status, r0, r1, c0, c1


def box_rects(g: "ImagingGeometry", corners_truck: np.ndarray, margin_px: int = 3):
    """:meth:`ImagingGeometry.rect_of` for many solids' corners (M, 8, 3) at once: (status, r0,
    r1, c0, c1), status 1 (a rectangle), 0 (behind the camera or outside the frame) or -1 (it
    straddles the near plane: use :meth:`ImagingGeometry.rect_of`, which clips it)."""
    m = g.mount
    pc = (corners_truck - g.origin) @ g._r_c2t
    z = pc[..., 2]
    front = z > g._NEAR_M
    all_front, any_front = front.all(axis=1), front.any(axis=1)
    zs = np.where(front, z, 1.0)
    u = m.fx * pc[..., 0] / zs + m.cx
    v = m.fy * pc[..., 1] / zs + m.cy
    status, r0, r1, c0, c1 = _rect_arrays(g, ~all_front, u.min(axis=1), u.max(axis=1), v.min(axis=1), v.max(axis=1), margin_px)
    status = np.where(any_front, status, 0)
    return status, r0, r1, c0, c1


#: pixels added round a solid's exact projected bounds: a ray through a pixel centre outside
#: [floor(u_min), ceil(u_max)] cannot meet the solid; one more pixel absorbs rounding
_RECT_MARGIN_PX = 1


def candidate_rects(g: "ImagingGeometry", tab, cand: np.ndarray, pose: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    """Status (1 seen, 0 not, -1 undecided) and pixel rectangle (4, n) of the solids ``cand`` of the
    table ``tab``: spheres by their outline, the rest (and undecided spheres) by their corners."""
    c, s_ = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    n = len(cand)
    status = np.zeros(n, np.int64)
    rect = np.zeros((4, n), np.int64)
    sph = tab.sphere[cand]
    if sph.any():
        i = cand[sph]
        ex, ey = tab.x[i] - pose.x_m, tab.y[i] - pose.y_m
        ctr = np.stack([c * ex + s_ * ey, -s_ * ex + c * ey, tab.z0[i]], axis=1)
        st, *rr = sphere_rects(g, ctr, tab.radius[i], margin_px=_RECT_MARGIN_PX)
        status[sph] = st
        rect[:, sph] = rr
    use_corners = ~sph | (status == -1)
    if use_corners.any():
        i = cand[use_corners]
        cw = tab.corners[i]
        ex, ey = cw[..., 0] - pose.x_m, cw[..., 1] - pose.y_m
        ct = np.stack([c * ex + s_ * ey, -s_ * ex + c * ey, cw[..., 2]], axis=-1)
        st, *rr = box_rects(g, ct, margin_px=_RECT_MARGIN_PX)
        for j in np.flatnonzero(st == -1):
            r = g.rect_of(ct[j], margin_px=_RECT_MARGIN_PX)
            st[j], rr[0][j], rr[1][j], rr[2][j], rr[3][j] = (0, 0, 0, 0, 0) if r is None else (1, *r)
        status[use_corners] = st
        rect[:, use_corners] = rr
    return status, rect


def cone_candidates(g: "ImagingGeometry", tab, pose: Pose2D, cam_w: np.ndarray, max_view: float, half_fov: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices into ``tab`` of the solids within ``max_view`` of the camera and inside a cone of
    ``half_fov`` round its axis (a solid that reaches the camera is always kept), and every
    solid's horizontal distance from the camera."""
    dx, dy = tab.x - cam_w[0], tab.y - cam_w[1]
    dxy = np.hypot(dx, dy)
    keep = dxy - tab.bound <= max_view
    far = dxy > tab.bound + 0.5
    bearing = np.abs(np.remainder(np.arctan2(dy, dx) - pose.theta_rad - g.mount.yaw_rad + math.pi, 2 * math.pi) - math.pi)
    cone = np.arcsin(np.minimum(1.0, tab.bound / np.maximum(dxy, 1e-12)))
    keep &= ~far | (bearing - cone <= half_fov)
    cand = np.flatnonzero(keep)
    return cand, dxy


def solid_rects(world: World, g: "ImagingGeometry", pose: Pose2D, solids: list[Solid], cam_w: np.ndarray, max_view: float, half_fov: float, first_row: int = 0):
    """(index, r0, r1, c0, c1) of every solid that may be seen, in the order of ``solids``: those
    beyond ``max_view`` or outside a cone of ``half_fov`` around the optical axis are dropped, the
    others get their exact sphere bounds or the projection of their bounding corners, cut to the
    rows from ``first_row`` on."""
    if not solids:
        return []
    tab = solid_table(world, solids)
    cand, dxy = cone_candidates(g, tab, pose, cam_w, max_view, half_fov)
    if not len(cand):
        return []
    # exact cull: the rows at the bottom whose every ground point is nearer than the nearest
    # point of the solid's bounding sphere (or of its footprint's circle) are dropped; a solid
    # nearer than nothing in the whole frame (a camera that sees only ground) loses every row,
    # so it is dropped before its bounds are computed
    dz = tab.zc[cand] - cam_w[2]
    near = np.maximum(np.hypot(dxy[cand], dz) - tab.r3[cand], dxy[cand] - tab.bound[cand])
    # (the rows from first_row on: a solid beyond every ground point they see is hidden in them)
    reach = g.row_far_m[min(first_row, len(g.row_far_m) - 1)]
    if reach < np.inf:
        seen = near <= reach
        if not seen.all():
            cand, near = cand[seen], near[seen]
            if not len(cand):
                return []
    status, rect = candidate_rects(g, tab, cand, pose)
    rows_kept = np.searchsorted(-g.row_far_m, -near, side="right")
    rect[1] = np.minimum(rect[1], rows_kept)
    if first_row:
        rect[0] = np.maximum(rect[0], first_row)
    ok = np.flatnonzero((status == 1) & (rect[1] > rect[0]))
    return [(int(cand[j]), int(rect[0, j]), int(rect[1, j]), int(rect[2, j]), int(rect[3, j])) for j in ok]


def draw_solids(world: World, g: ImagingGeometry, pose: Pose2D, solids: list[Solid], sun: np.ndarray, sky: np.ndarray, out: np.ndarray, depth: np.ndarray, solid_idx: np.ndarray, mat_full: np.ndarray, infrared: bool, first_row: int = 0) -> None:
    """Ray-cast ``solids`` inside their projected bounding rectangles and shade the pixels they win
    in the depth test. ``out`` (H, W, C), ``depth``, ``solid_idx``, ``mat_full`` (H, W) are
    updated in place (rows from ``first_row`` on); returns the flat indices of the pixels the
    solids won."""
    cam_w = np.concatenate([truck_to_world(pose, g.origin[:2]), [g.origin[2]]])
    max_view = min(world.config.world.max_view_m, g.max_ground_xy_m)
    half_fov = math.atan2(max(g.mount.cx, g.mount.width - g.mount.cx), g.mount.fx) + abs(g.mount.yaw_rad) + 0.2
    batch = [(k, solids[k], r0, r1, c0, c1) for k, r0, r1, c0, c1 in solid_rects(world, g, pose, solids, cam_w, max_view, half_fov, first_row)]
    if batch:
        return _draw_batch(world, g, pose, batch, cam_w, sun, sky, out, depth, solid_idx, mat_full, infrared)
    return _NO_PIXELS


def _rect_pixels(w: int, r0: np.ndarray, r1: np.ndarray, c0: np.ndarray, c1: np.ndarray) -> np.ndarray:
    """Flat pixel indices (row-major, width ``w``) of every pixel of the rectangles
    [r0, r1) x [c0, c1), rectangle after rectangle, row after row: built from the runs of
    whole rows with a few array operations instead of one slice per rectangle."""
    nr, nc = r1 - r0, c1 - c0
    run_rect = np.repeat(np.arange(len(r0)), nr)
    first_run = np.cumsum(nr) - nr
    run_row = r0[run_rect] + (np.arange(len(run_rect)) - first_run[run_rect])
    run_len = nc[run_rect]
    run_start = run_row * w + c0[run_rect]
    first_pix = np.cumsum(run_len) - run_len
    return np.repeat(run_start - first_pix, run_len) + np.arange(int(run_len.sum()))


_PIX12 = np.dtype((np.void, 12))
_NO_PIXELS = np.zeros(0, np.int64)
_KIND_ORDER = {SPHERE: 0, CYLINDER: 1, BOX: 2}


def _draw_batch(world, g, pose, batch, cam_w, sun, sky, out, depth, solid_idx, mat_full, infrared) -> None:
    """Every solid of a frame in one vectorised ray cast: every (pixel, solid) pair of their
    rectangles, the nearest hit per pixel wins against the depth buffer. Pairs are grouped by
    kind (spheres, cylinders, boxes), each kind one contiguous run.

    Worked in the truck frame (the camera's rays are constant there, so only each solid's centre
    and axes are turned by the pose) in float32. Spheres and cylinder sides: the discriminant
    b² − a·c from Lagrange's identity as a·r² − |q × d|² and the near root as
    t = c / (b + √disc), both free of the cancellation that makes (b − √(b² − a·c)) / a wrong by
    millimetres at 100 m and, at the silhouette, even in float64 (it drew pixels whose exact rays
    miss). Cylinder caps when the camera is above the top; boxes by the slab test in the box's
    frame. Per-solid terms are repeated over the runs of their pairs (``np.repeat``), per-pixel
    terms gathered and scattered with ``take`` / ``put`` (numpy's fancy indexing costs several
    times more on these arrays)."""
    c, s_ = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    batch = sorted(batch, key=lambda b: _KIND_ORDER[b[1].shape])
    sols = [b[1] for b in batch]
    r0, r1, c0, c1 = (np.array([b[j] for b in batch], np.int64) for j in (2, 3, 4, 5))
    counts = (r1 - r0) * (c1 - c0)
    idx = _rect_pixels(g.shape[1], r0, r1, c0, c1)
    n = len(idx)
    shape = np.array([q.shape for q in sols])
    bounds = np.cumsum([0] + [int(counts[shape == k].sum()) for k in (SPHERE, CYLINDER, BOX)])
    seg_s, seg_c, seg_b = (slice(int(bounds[i]), int(bounds[i + 1])) for i in range(3))
    # per solid, in float64: centre relative to the camera in the truck frame (z of a sphere's
    # centre), c = |q|^2 - r^2 (horizontal for cylinders), z ranges relative to the camera
    cam_z = float(cam_w[2])
    is_sph = shape == SPHERE
    ex = np.array([q.x_m for q in sols]) - float(cam_w[0])
    ey = np.array([q.y_m for q in sols]) - float(cam_w[1])
    qx, qy = c * ex + s_ * ey, -s_ * ex + c * ey
    z0 = np.array([q.z0_m for q in sols]) - cam_z
    z1 = z0 + np.array([q.height_m for q in sols])
    qz = np.where(is_sph, z0, 0.0)
    rad = np.array([q.radius_m for q in sols])
    cc = qx * qx + qy * qy + qz * qz - rad * rad

    # the solids of each kind are contiguous in the batch (sorted by kind), so a per-solid term
    # needed over one kind's pairs repeats that kind's solids only: the values np.repeat over
    # every pair would give on that run, without the others
    ks = np.cumsum([0] + [int((shape == k).sum()) for k in (SPHERE, CYLINDER, BOX)])
    sol_of = {(seg_s.start, seg_s.stop): slice(int(ks[0]), int(ks[1])), (seg_c.start, seg_c.stop): slice(int(ks[1]), int(ks[2]))}
    sol_of[(seg_b.start, seg_b.stop)] = slice(int(ks[2]), int(ks[3]))
    sol_of[(seg_s.start, seg_c.stop)] = slice(int(ks[0]), int(ks[2]))

    def rep(a, seg=None):
        a = np.asarray(a, np.float32)
        if seg is None:
            return np.repeat(a, counts)
        k = sol_of[(seg.start, seg.stop)]
        return np.repeat(a[k], counts[k])

    ray = g.ray_planes_flat
    rx, ry, rz = ray[:3].take(idx, axis=1)
    fx, fy, fz = np.repeat(np.array([qx, qy, qz], np.float32), counts, axis=1)
    t = np.full(n, np.nan, np.float32)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if seg_s.stop > seg_s.start or seg_c.stop > seg_c.start:
            sc = slice(seg_s.start, seg_c.stop)
            ax, ay, az, bx, by, bz = fx[sc], fy[sc], fz[sc], rx[sc], ry[sc], rz[sc]
            cz = ax * by - ay * bx
            r2 = rep(rad * rad, sc)
            disc = np.empty_like(cz)
            ns = seg_s.stop
            cxs = ay[:ns] * bz[:ns] - az[:ns] * by[:ns]
            cys = az[:ns] * bx[:ns] - ax[:ns] * bz[:ns]
            disc[:ns] = r2[:ns] - (cxs * cxs + cys * cys + cz[:ns] * cz[:ns])
            disc[ns:] = r2[ns:] * ray[3].take(idx[seg_c]) - cz[ns:] * cz[ns:]
            tq = rep(cc, sc) / (bx * ax + by * ay + bz * az + np.sqrt(disc))  # NaN where missed
            t[sc] = np.where(tq > 1e-6, tq, np.nan)
        if seg_c.stop > seg_c.start:
            tc, dzc = t[seg_c], rz[seg_c]
            zhit = tc * dzc
            side_ok = (zhit >= rep(z0, seg_c)) & (zhit <= rep(z1, seg_c))
            tc = np.where(side_ok, tc, np.nan)
            capped = np.array([q.shape == CYLINDER and cam_z > q.z0_m + q.height_m for q in sols])
            if capped.any():
                # the top disc, seen from above: z1 < 0 relative to the camera, rays going down
                top = rep(z1, seg_c)
                tt = top / dzc
                hx, hy = tt * rx[seg_c] - fx[seg_c], tt * ry[seg_c] - fy[seg_c]
                cap = (rep(capped, seg_c) > 0) & (dzc < 0) & (tt > 1e-6) & (hx * hx + hy * hy <= rep(rad * rad, seg_c))
                tc = np.where(cap & ~(tc <= tt), tt, tc)
            t[seg_c] = tc
        if seg_b.stop > seg_b.start:
            # slab test in each box's frame: axes turned by yaw - theta, the camera as origin
            yaw = np.array([q.yaw_rad for q in sols]) - pose.theta_rad
            cb, sb = np.cos(yaw), np.sin(yaw)
            lx, ly = -(cb * qx + sb * qy), -(-sb * qx + cb * qy)
            hl = np.array([q.half_length_m for q in sols])
            hw = np.array([q.half_width_m for q in sols])
            bx, by, bz = rx[seg_b], ry[seg_b], rz[seg_b]
            cbr, sbr = rep(cb, seg_b), rep(sb, seg_b)
            tn = tf = None
            for dd, lo, hi in ((cbr * bx + sbr * by, -hl - lx, hl - lx), (cbr * by - sbr * bx, -hw - ly, hw - ly), (bz, z0, z1)):
                inv = 1.0 / dd
                t1, t2 = rep(lo, seg_b) * inv, rep(hi, seg_b) * inv
                a_, b_ = np.fmin(t1, t2), np.fmax(t1, t2)
                tn, tf = (a_, b_) if tn is None else (np.fmax(tn, a_), np.fmin(tf, b_))
            t[seg_b] = np.where((tn <= tf) & (tn > 1e-6), tn, np.nan)
    dflat = depth.reshape(-1)
    sel = np.flatnonzero(t < dflat.take(idx))  # NaN (missed) compares False
    if not len(sel):
        return _NO_PIXELS
    pix = idx.take(sel)
    t = t.take(sel).astype(dflat.dtype)  # ufunc.at of mixed types takes a path ~30x slower
    # nearest hit per pixel: an unbuffered minimum into the depth buffer (cheaper than sorting
    # the pairs); the pairs that equal it win (an exact tie keeps the later solid)
    np.minimum.at(dflat, pix, t)
    win = np.flatnonzero(t == dflat.take(pix))
    pair = sel.take(win)
    pix, t = pix.take(win), t.take(win).astype(np.float32)
    own = np.repeat(np.arange(len(batch), dtype=np.int64), counts).take(pair)
    kind = shape.take(own)
    # outward normal in the truck frame: sphere (p - q) / r; cylinder side its horizontal part,
    # its cap +z; box the face of the entering slab
    wx, wy, wz = rx.take(pair), ry.take(pair), rz.take(pair)
    inv_r = np.where(rad > 0, 1.0 / np.where(rad > 0, rad, 1.0), 0.0).astype(np.float32).take(own)
    nx = (t * wx - fx.take(pair)) * inv_r
    ny = (t * wy - fy.take(pair)) * inv_r
    nz = np.where(kind == SPHERE, (t * wz - fz.take(pair)) * inv_r, np.float32(0.0))
    on_cap = (kind == CYLINDER) & (t * wz >= z1.astype(np.float32).take(own) - 1e-4)
    if on_cap.any():
        nx, ny, nz = np.where(on_cap, 0.0, nx), np.where(on_cap, 0.0, ny), np.where(on_cap, 1.0, nz)
    boxes = np.flatnonzero(kind == BOX)
    if len(boxes):
        ob = own.take(boxes)
        cbo, sbo = cb.take(ob), sb.take(ob)
        tb, bx, by, bz = t.take(boxes), wx.take(boxes), wy.take(boxes), wz.take(boxes)
        # the hit point in the box frame: the face it lies on (the largest normalised coordinate)
        px = (lx.take(ob) + tb * (cbo * bx + sbo * by)) / hl.take(ob)
        py = (ly.take(ob) + tb * (cbo * by - sbo * bx)) / hw.take(ob)
        h_half = (z1 - z0).take(ob) / 2
        pz = (tb * bz - (z0.take(ob) + h_half)) / h_half
        ax_, ay_, az_ = np.abs(px), np.abs(py), np.abs(pz)
        on_x = (ax_ >= ay_) & (ax_ >= az_)
        on_y = ~on_x & (ay_ >= az_)
        lnx = np.where(on_x, np.sign(px), 0.0)
        lny = np.where(on_y, np.sign(py), 0.0)
        np.put(nx, boxes, cbo * lnx - sbo * lny)
        np.put(ny, boxes, sbo * lnx + cbo * lny)
        np.put(nz, boxes, np.where(on_x | on_y, 0.0, np.sign(pz)))
    sd = world.sun_dir
    cos_sun = np.maximum(nx * np.float32(c * sd[0] + s_ * sd[1]) + ny * np.float32(-s_ * sd[0] + c * sd[1]) + nz * np.float32(sd[2]), np.float32(0.0)).astype(np.float32)
    sky_f = (0.5 + 0.5 * nz).astype(np.float32)
    # radiance albedo x (cos_sun x sun + sky_f x sky) channel by channel (1-D arrays: numpy's
    # broadcasts over an inner axis of 3 are several times slower)
    albedo = np.array([[q.ir] if infrared else q.rgb for q in sols], np.float64)
    sun_a = (albedo * np.asarray(sun, np.float64)).astype(np.float32)
    sky_a = (albedo * np.asarray(sky, np.float64)).astype(np.float32)
    nch = out.shape[-1]
    val = np.empty((len(pix), nch), np.float32)
    for k in range(nch):
        val[:, k] = cos_sun * sun_a[:, k].take(own) + sky_f * sky_a[:, k].take(own)
    if nch == 3 and out.dtype == np.float32 and out.flags.c_contiguous:
        np.put(out.reshape(-1).view(_PIX12), pix, val.reshape(-1).view(_PIX12))
    else:
        out.reshape(-1, nch)[pix] = val
    np.put(dflat, pix, t)
    np.put(solid_idx.reshape(-1), pix, np.array([b[0] for b in batch], np.int32).take(own))
    np.put(mat_full.reshape(-1), pix, -1)
    return pix


def render_camera(world: World, pose: Pose2D | tuple, t_s: float = 0.0, rng: np.random.Generator | None = None, spec: VehicleSpec | None = None, layers: bool = False, settle: bool = True):
    """One frame of the truck's colour camera at ``pose`` (world frame) and time ``t_s``: uint8
    (H, W, 3) RGB. The camera of a world is cached, so repeated calls cost one frame each. With
    ``settle`` the auto exposure is first settled for this view (a still frame, not a sequence)."""
    pose = pose if isinstance(pose, Pose2D) else Pose2D(*map(float, pose))
    spec = spec or default_spec()
    cam = world.renderer(("camera", id(spec)), lambda: ColourCamera(world, spec.sensors.camera, spec))
    if settle:
        cam.settle_exposure(pose, t_s)
    return cam.render(pose, t_s, rng if rng is not None else np.random.default_rng(0), layers=layers)


def preprocess_p(img: np.ndarray) -> np.ndarray:
    """The paper's pre-processing P = B/255 + B/(R+G+B) (float, in [0, 2])."""
    f = img.astype(np.float32)
    s = f.sum(axis=2)
    return f[..., 2] / 255.0 + np.where(s > 0, f[..., 2] / np.maximum(s, 1e-6), 0.0)


def verge_in_image(world: World, pose: Pose2D | tuple, mount: CameraMount | None = None, side: str | None = None, ahead_m: float = 80.0, step_m: float = 0.05):
    """Ground truth of the road verge in the image: for every image row, the column where the road
    surface meets the verge (``side`` "right" or "left"; default the near side of the traffic),
    NaN where the verge is not in view. Returns (rows (H,), cols (H,)). Occlusion by objects is
    not considered. Undistorted pinhole model."""
    pose = pose if isinstance(pose, Pose2D) else Pose2D(*map(float, pose))
    mount = mount or default_spec().sensors.camera
    side = side or world.verge_side
    lat = -world.half_width_m if side == "right" else world.half_width_m
    s0, _ = world.road.project(np.array([pose.x_m]), np.array([pose.y_m]))
    s = s0[0] + np.arange(-5.0, ahead_m, step_m)
    if not world.road.closed:
        s = s[(s >= 0) & (s <= world.road.length_m)]
    x, y, h = world.road.pose_at(s)
    pts = np.stack([x - lat * np.sin(h), y + lat * np.cos(h)], axis=1)
    pt = world_to_truck(pose, pts)
    p3 = np.concatenate([pt, np.zeros((len(pt), 1))], axis=1)
    uv, z = project_truck_points(mount, p3)
    keep = z > 0.1
    uv = uv[keep]
    rows = np.arange(mount.height, dtype=float)
    cols = np.full(mount.height, np.nan)
    if len(uv) < 2:
        return rows, cols
    # the verge climbs the image as s grows: keep the run from the first visible point while it
    # keeps climbing (beyond a bend it may come back down or leave the frame)
    v = uv[:, 1]
    inside = (v >= -0.5) & (v <= mount.height - 0.5) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= mount.width - 0.5)
    first = np.flatnonzero(inside)
    if len(first) < 2:
        return rows, cols
    i0 = first[0]
    dv = np.diff(v[i0:])
    stop = np.flatnonzero((dv > 0) | ~inside[i0 + 1 :])
    i1 = i0 + (stop[0] + 1 if len(stop) else len(v) - i0)
    vv, uu = v[i0:i1], uv[i0:i1, 0]
    if len(vv) < 2:
        return rows, cols
    ok = (rows >= vv.min()) & (rows <= vv.max())
    cols[ok] = np.interp(rows[ok], vv[::-1], uu[::-1])
    return rows, cols
    vv, uu = vv[inside], uu[inside]
    ok = (rows >= vv.min()) & (rows <= vv.max())
    cols[ok] = np.interp(rows[ok], vv[::-1], uu[::-1])
    return rows, cols


def shadow_edge_contrast(img: np.ndarray, layers: dict, material: str = "asphalt", band_px: int = 6) -> dict | None:
    """Michelson contrast across the shadow edges on one surface of a rendered frame: mean of the
    sunlit (lit > 0.95) against the shadowed (lit < 0.05) pixels of ``material`` within
    ``band_px`` of an edge, in RGB luminance (R+G+B) and in the paper's P. None when the frame
    holds no such edge (fewer than 100 pixels on a side)."""
    from forkpilot.sim.world import MATERIAL_ID

    surf = layers["material"] == MATERIAL_ID[material]
    lit = (layers["lit"] > 0.95) & surf
    shade = (layers["lit"] < 0.05) & surf
    k = np.ones((2 * band_px + 1, 2 * band_px + 1), np.uint8)
    near = (cv2.dilate(lit.astype(np.uint8), k) & cv2.dilate(shade.astype(np.uint8), k)).astype(bool)
    a, b = near & lit, near & shade
    if a.sum() < 100 or b.sum() < 100:
        return None
    lum = img.astype(np.float64).sum(axis=2)
    p = preprocess_p(img).astype(np.float64)

    def michelson(x):
        return float(abs(x[a].mean() - x[b].mean()) / (x[a].mean() + x[b].mean()))

    return {"rgb": michelson(lum), "p": michelson(p), "lit_px": int(a.sum()), "shadow_px": int(b.sum())}
