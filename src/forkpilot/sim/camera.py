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
from forkpilot.sim.world import CYLINDER, SPHERE, Solid, World, hit_distance, hit_normals, intersect, remap_flat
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
        self.rays_planes = tuple(np.ascontiguousarray(self.rays[:, i].reshape(mount.height, mount.width).astype(np.float32)) for i in range(3))
        self.origin = np.array([mount.x_m, mount.y_m, mount.z_m])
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
    each frame. The buffer persists; only the rectangles drawn last time are reset."""

    def __init__(self):
        self.buf = np.ones((_DYN_H, _DYN_W), np.float32)
        self.dirty: list[tuple[int, int, int, int]] = []
        self.key = None
        self.max_x_m = -np.inf  # farthest reach (truck frame) of what was drawn

    def draw(self, world: World, pose: Pose2D, solids: list[Solid], spec: VehicleSpec | None, key=None) -> np.ndarray | None:
        if key is not None and key == self.key:
            return self.buf if self.dirty else None
        for r0, r1, c0, c1 in self.dirty:
            self.buf[r0:r1, c0:c1] = 1.0
        self.dirty = []
        self.key = key
        self.max_x_m = -np.inf
        polys = []
        if spec is not None:
            polys.append(truck_solid(spec, pose).shadow_polygon(world.sun_dir))
        for s in solids:
            polys.append(s.shadow_polygon(world.sun_dir))
        for p in polys:
            q = (world_to_truck(pose, p) - (_DYN_X0, _DYN_Y0)) / _DYN_RES
            c0, r0 = np.floor(q.min(axis=0)).astype(int) - 1
            c1, r1 = np.ceil(q.max(axis=0)).astype(int) + 2
            c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, _DYN_W), min(r1, _DYN_H)
            if c0 >= c1 or r0 >= r1:
                continue
            cv2.fillConvexPoly(self.buf, np.round(q * 16).astype(np.int32), 0.0, lineType=cv2.LINE_AA, shift=4)
            self.dirty.append((r0, r1, c0, c1))
            self.max_x_m = max(self.max_x_m, float(q[:, 0].max()) * _DYN_RES + _DYN_X0)
        return self.buf if self.dirty else None


def albedo_image(world: World, geom: ImagingGeometry, pose: Pose2D, moving: list[Solid], spec: VehicleSpec | None, t_s: float | None, infrared: bool):
    """Baked ground albedo (uint8, x ``World.ALBEDO_SCALE``; (H, W, 3) or (H, W) for infrared)
    and sun-lit fraction (H, W) float32 of one view. Only rows below the horizon are warped: rows
    that see ground farther than ``FAR_GROUND_M`` read the 1/8-resolution maps (each of their
    pixels covers decimetres to metres of ground), the nearer rows the full-resolution ones."""
    rgb, ir, res, far_rgb, far_ir = world.albedo_maps
    c_rgb, c_ir, c_res, c_lit, c_lit_res = world.albedo_maps_coarse
    h, w = geom.shape
    h_world = pose_matrix(pose) @ geom.h_img2truck
    ox, oy = world.raster_origin
    src, far = (ir, far_ir) if infrared else (rgb, far_rgb)
    csrc = c_ir if infrared else c_rgb
    alb = np.zeros((h, w) if infrared else (h, w, 3), np.uint8)
    lit = np.ones((h, w), np.float32)
    dyn = dynamic_shadow_window(world, pose, moving, spec, t_s)
    if dyn is not None and world.renderer(("shadow-window",), _ShadowWindow).max_x_m < geom.nearest_ground_x_m:
        dyn = None  # the moving shadows all fall short of what this camera sees
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    bands = ((geom.first_ground_row, geom.split_row, csrc, c_res, c_lit, c_lit_res), (geom.split_row, h, src, res, world.lit_field, world.fine_res))
    for r0, r1, a_src, a_res, l_src, l_res in bands:
        if r1 <= r0:
            continue
        shift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, float(r0)], [0.0, 0.0, 1.0]])
        m = h_world @ shift
        size = (w, r1 - r0)
        alb[r0:r1] = cv2.warpPerspective(a_src, raster_matrix(ox, oy, a_res) @ m, size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=far).reshape(alb[r0:r1].shape)
        lit[r0:r1] = cv2.warpPerspective(l_src, raster_matrix(ox, oy, l_res) @ m, size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
        if dyn is not None:
            lit[r0:r1] *= cv2.warpPerspective(dyn, raster_matrix(_DYN_X0, _DYN_Y0, _DYN_RES) @ geom.h_img2truck @ shift, size, flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
    return alb, lit


def dynamic_shadow_window(world: World, pose: Pose2D, solids: list[Solid], spec: VehicleSpec | None, t_s: float | None = None) -> np.ndarray | None:
    """Sun-lit fraction in the truck-frame window from the truck's own shadow and moving solids
    (None when nothing falls in it). Shared by the cameras of a world: one drawing per pose."""
    win = world.renderer(("shadow-window",), _ShadowWindow)
    key = None if t_s is None else (pose.x_m, pose.y_m, pose.theta_rad, t_s, id(spec))
    return win.draw(world, pose, solids, spec, key)


class ColourCamera:
    """Renders frames of one camera of one world. Keeps the auto-exposure state between frames."""

    def __init__(self, world: World, mount: CameraMount | None = None, spec: VehicleSpec | None = None):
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
        sky_l = world.sky_rgb.astype(np.float32) / np.float32(world.ALBEDO_SCALE)
        self._sky_light_ground = np.ascontiguousarray(self._ground_f[..., None] * sky_l[None, None, :]).astype(np.float32)
        self._sky_image_masked = np.ascontiguousarray(self.sky_image * (1.0 - self._ground_f)[..., None]).astype(np.float32)

    def radiance(self, pose: Pose2D, t_s: float, layers: bool = True) -> tuple[np.ndarray, dict]:
        """Linear radiance (H, W, 3) float32 and layers (H, W): ``depth_m`` (along the ray, inf for
        sky), ``lit`` (sun-lit fraction of the ground, 1 elsewhere), ``material`` (ground material id,
        -1 off the ground), ``solid`` (index into ``solids`` or -1); and ``solids``. Without
        ``layers`` the ground comes from the baked albedo map in one lookup (the running
        simulator's path) and only ``depth_m`` and ``solid`` are filled."""
        world, g = self.world, self.geom
        solids = world.solids_at(t_s)
        moving = solids[len(world.static_solids) :]
        sun = world.sun_rgb_at(t_s).astype(np.float32)
        sun_ground = sun * np.float32(world.sun_dir[2])
        sky = world.sky_rgb.astype(np.float32)
        gm = g.ground_mask
        if layers:
            mat, lit, tex = ground_layers_image(world, g, pose, moving, self.spec, t_s)
            # planar arithmetic (one channel at a time) is several times faster than (H, W, 3) broadcasts
            mat8 = mat.astype(np.uint8)
            planes = []
            for c in range(3):
                albedo = cv2.LUT(mat8, self._albedo_lut[c])
                planes.append((albedo * tex * (lit * sun_ground[c] + sky[c])) * self._ground_f + self._sky_planes[c])
            mat = np.where(gm, mat, -1).astype(np.int16)
            lit = np.where(gm, lit, 1.0).astype(np.float32)
        else:
            alb, lit = albedo_image(world, g, pose, moving, self.spec, t_s, infrared=False)
            k = 1.0 / world.ALBEDO_SCALE
            # 3-channel OpenCV arithmetic with per-channel scalars: light = lit x sun + sky on the
            # ground, then albedo x light, then the sky pixels
            lit3 = cv2.merge([lit, lit, lit])
            light = cv2.add(cv2.multiply(lit3, tuple(float(v) * k for v in sun_ground) + (0.0,)), self._sky_light_ground)
            out = cv2.add(cv2.multiply(alb, light, dtype=cv2.CV_32F), self._sky_image_masked)
            mat = np.full(g.shape, -1, np.int16)
        if layers:
            out = cv2.merge(planes)
        depth = self.ground_depth.copy()
        solid_idx = np.full(g.shape, -1, np.int32)
        draw_solids(world, g, pose, solids, sun, sky, out, depth, solid_idx, mat, infrared=False)
        layers = {"depth_m": depth, "lit": lit, "material": mat, "solid": solid_idx, "solids": solids}
        if g.distorted:
            mx, my = g.distort_map
            out = cv2.remap(out, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            for k in ("depth_m", "lit"):
                layers[k] = cv2.remap(layers[k].astype(np.float32), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
            for k in ("material", "solid"):
                layers[k] = cv2.remap(layers[k].astype(np.float32), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE).astype(np.int32)
        return out, layers

    def prime_noise(self, rng: np.random.Generator) -> None:
        """Draw the noise bank now (otherwise on the first frame)."""
        if self._bank is None and (self.cfg.noise_std > 0 or self.cfg.shot_noise > 0):
            h, w = self.geom.shape
            self._bank = rng.standard_normal((h + 16, w + 16, 3), dtype=np.float32)

    def expose(self, radiance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Radiance -> uint8 (H, W, 3) with exposure, noise and saturation; updates auto exposure."""
        cfg = self.cfg
        h, w = self.geom.shape
        dn = cv2.multiply(radiance, (float(self.gain),) * 3)
        if cfg.noise_std > 0 or cfg.shot_noise > 0:
            self.prime_noise(rng)
            oy, ox = rng.integers(0, 17, size=2)
            noise = self._bank[oy : oy + h, ox : ox + w]
            # std of read and photon noise, sqrt(read^2 + shot^2 DN), from the signal itself
            # (DN >= 0: radiance is never negative)
            sigma = cv2.sqrt(cv2.add(cv2.multiply(dn, (float(cfg.shot_noise) ** 2,) * 3), (float(cfg.noise_std) ** 2,) * 3))
            dn = cv2.max(cv2.add(dn, cv2.multiply(sigma, noise)), (0.0, 0.0, 0.0, 0.0))
        img = cv2.convertScaleAbs(dn)  # nearest code, saturated at 255 (dn >= 0, abs is a no-op)
        if cfg.exposure == "auto":
            m = float(np.mean(cv2.mean(radiance[h // 2 :])[:3])) * self.gain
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
        rad, lay = self.radiance(pose, t_s, layers=layers)
        img = self.expose(rad, rng)
        return (img, lay) if layers else img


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

    @staticmethod
    def concat(a: "SolidTable", b: "SolidTable") -> "SolidTable":
        out = SolidTable.__new__(SolidTable)
        for k in ("x", "y", "z0", "radius", "bound", "sphere", "corners"):
            setattr(out, k, np.concatenate([getattr(a, k), getattr(b, k)]))
        return out


def solid_table(world: World, solids: list[Solid]) -> SolidTable:
    """Table of ``solids``; the world's static solids (the head of ``solids_at``) come from a cache."""
    static = world.static_solids
    n = len(static)
    if n and len(solids) >= n and all(a is b for a, b in zip(solids, static)):
        head = world.renderer(("solid-table",), lambda: SolidTable(static))
        return head if len(solids) == n else SolidTable.concat(head, SolidTable(solids[n:]))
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
    h, w = g.shape
    fin = ~bad
    u0, u1, v0, v1 = (np.where(fin, a, 0.0) for a in (u0, u1, v0, v1))
    c0 = np.maximum(0, np.floor(u0).astype(np.int64) - margin_px)
    c1 = np.minimum(w, np.ceil(u1).astype(np.int64) + margin_px + 1)
    r0 = np.maximum(0, np.floor(v0).astype(np.int64) - margin_px)
    r1 = np.minimum(h, np.ceil(v1).astype(np.int64) + margin_px + 1)
    status = np.where(bad, -1, np.where((c0 >= c1) | (r0 >= r1), 0, 1))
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


def solid_rects(world: World, g: "ImagingGeometry", pose: Pose2D, solids: list[Solid], cam_w: np.ndarray, max_view: float, half_fov: float):
    """(index, r0, r1, c0, c1) of every solid that may be seen, in the order of ``solids``: those
    beyond ``max_view`` or outside a cone of ``half_fov`` around the optical axis are dropped, the
    others get their exact sphere bounds or the projection of their bounding corners."""
    if not solids:
        return []
    tab = solid_table(world, solids)
    dx, dy = tab.x - cam_w[0], tab.y - cam_w[1]
    dxy = np.hypot(dx, dy)
    keep = dxy - tab.bound <= max_view
    far = dxy > tab.bound + 0.5
    bearing = np.abs(np.remainder(np.arctan2(dy, dx) - pose.theta_rad - g.mount.yaw_rad + math.pi, 2 * math.pi) - math.pi)
    cone = np.arcsin(np.minimum(1.0, tab.bound / np.maximum(dxy, 1e-12)))
    keep &= ~far | (bearing - cone <= half_fov)
    cand = np.flatnonzero(keep)
    if not len(cand):
        return []
    c, s_ = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    n = len(cand)
    status = np.zeros(n, np.int64)
    rect = np.zeros((4, n), np.int64)
    sph = tab.sphere[cand]
    if sph.any():
        i = cand[sph]
        ex, ey = tab.x[i] - pose.x_m, tab.y[i] - pose.y_m
        ctr = np.stack([c * ex + s_ * ey, -s_ * ex + c * ey, tab.z0[i]], axis=1)
        st, *rr = sphere_rects(g, ctr, tab.radius[i])
        status[sph] = st
        rect[:, sph] = rr
    use_corners = ~sph | (status == -1)
    if use_corners.any():
        i = cand[use_corners]
        cw = tab.corners[i]
        ex, ey = cw[..., 0] - pose.x_m, cw[..., 1] - pose.y_m
        ct = np.stack([c * ex + s_ * ey, -s_ * ex + c * ey, cw[..., 2]], axis=-1)
        st, *rr = box_rects(g, ct)
        for j in np.flatnonzero(st == -1):
            r = g.rect_of(ct[j])
            st[j], rr[0][j], rr[1][j], rr[2][j], rr[3][j] = (0, 0, 0, 0, 0) if r is None else (1, *r)
        status[use_corners] = st
        rect[:, use_corners] = rr
    ok = np.flatnonzero(status == 1)
    return [(int(cand[j]), int(rect[0, j]), int(rect[1, j]), int(rect[2, j]), int(rect[3, j])) for j in ok]


def _dot3(v: np.ndarray, d) -> np.ndarray:
    """Rows of ``v`` (N, 3) dotted with one direction, without a BLAS call (whose worker threads
    spin on a shared core for such thin products)."""
    return v[:, 0] * d[0] + v[:, 1] * d[1] + v[:, 2] * d[2]


def draw_solids(world: World, g: ImagingGeometry, pose: Pose2D, solids: list[Solid], sun: np.ndarray, sky: np.ndarray, out: np.ndarray, depth: np.ndarray, solid_idx: np.ndarray, mat_full: np.ndarray, infrared: bool) -> None:
    """Ray-cast ``solids`` inside their projected bounding rectangles and shade the pixels they win
    in the depth test. ``out`` (H, W, C), ``depth``, ``solid_idx``, ``mat_full`` (H, W) are
    updated in place through views of each rectangle."""
    cam_w = np.concatenate([truck_to_world(pose, g.origin[:2]), [g.origin[2]]])
    c, s_ = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    max_view = min(world.config.world.max_view_m, g.max_ground_xy_m)
    half_fov = math.atan2(max(g.mount.cx, g.mount.width - g.mount.cx), g.mount.fx) + abs(g.mount.yaw_rad) + 0.2
    rx, ry, rz = g.rays_planes
    sun_dir = world.sun_dir.astype(np.float32)
    batch: list = []  # spheres and cylinders seen from below their top: one vectorised cast
    for k, r0, r1, c0, c1 in solid_rects(world, g, pose, solids, cam_w, max_view, half_fov):
        sol = solids[k]
        if sol.shape == SPHERE or (sol.shape == CYLINDER and cam_w[2] <= sol.z0_m + sol.height_m):
            batch.append((k, sol, r0, r1, c0, c1))
            continue
        brx, bry, brz = rx[r0:r1, c0:c1], ry[r0:r1, c0:c1], rz[r0:r1, c0:c1]
        dw = np.empty((brx.size, 3), np.float32)
        dw[:, 0] = (c * brx - s_ * bry).ravel()
        dw[:, 1] = (s_ * brx + c * bry).ravel()
        dw[:, 2] = brz.ravel()
        t = hit_distance(sol, cam_w, dw)
        dview = depth[r0:r1, c0:c1]
        t = t.reshape(dview.shape)
        hit = t < dview
        if not hit.any():
            continue
        nh = hit_normals(sol, cam_w, dw[hit.ravel()], t[hit]).astype(np.float32)
        cos_sun = np.maximum(_dot3(nh, sun_dir), 0.0)
        sky_f = 0.5 + 0.5 * nh[:, 2]
        albedo = np.array([sol.ir], np.float32) if infrared else sol.rgb.astype(np.float32)
        out[r0:r1, c0:c1][hit] = albedo * (cos_sun[:, None] * sun + sky_f[:, None] * sky)
        dview[hit] = t[hit]
        solid_idx[r0:r1, c0:c1][hit] = k
        mat_full[r0:r1, c0:c1][hit] = -1
    if batch:
        _draw_batch(world, g, pose, batch, cam_w, sun, sky, out, depth, solid_idx, mat_full, infrared)


def _draw_batch(world, g, pose, batch, cam_w, sun, sky, out, depth, solid_idx, mat_full, infrared) -> None:
    """Spheres and side-only cylinders in one vectorised ray cast: every (pixel, solid) pair of
    their rectangles, the nearest hit per pixel wins against the depth buffer."""
    h, w = g.shape
    c, s_ = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    idx_parts, owner_parts = [], []
    for j, (k, sol, r0, r1, c0, c1) in enumerate(batch):
        pix = (np.arange(r0, r1)[:, None] * w + np.arange(c0, c1)[None, :]).ravel()
        idx_parts.append(pix)
        owner_parts.append(np.full(len(pix), j, np.int32))
    idx = np.concatenate(idx_parts)
    own = np.concatenate(owner_parts)
    # per solid, in float64 (float32 loses millimetres to cancellation in b - sqrt(disc) at
    # 100 m): centre relative to the camera, the constant term |q|^2 - r^2 of the quadratic, the
    # weight of the vertical axis (spheres 1, cylinders 0) and the z range of a cylinder's side
    # (unbounded for spheres)
    fdt = np.float64
    cam_z = float(cam_w[2])
    is_sph = np.array([b[1].shape == SPHERE for b in batch])
    cx = (np.array([b[1].x_m for b in batch]) - float(cam_w[0])).astype(fdt)
    cy = (np.array([b[1].y_m for b in batch]) - float(cam_w[1])).astype(fdt)
    cz = (np.array([b[1].z0_m for b in batch]) - cam_z).astype(fdt)
    rad = np.array([b[1].radius_m for b in batch], fdt)
    wz = is_sph.astype(fdt)
    cc_s = cx * cx + cy * cy + wz * cz * cz - rad * rad
    z_lo = np.array([-np.inf if b[1].shape == SPHERE else b[1].z0_m for b in batch], fdt)
    z_hi = np.array([np.inf if b[1].shape == SPHERE else b[1].z0_m + b[1].height_m for b in batch], fdt)
    rx0, ry0, rz = g.rays_planes[0].ravel()[idx], g.rays_planes[1].ravel()[idx], g.rays_planes[2].ravel()[idx]
    dx = c * rx0 - s_ * ry0
    dy = s_ * rx0 + c * ry0
    wzp = wz[own]
    with np.errstate(invalid="ignore", divide="ignore"):
        # sphere: |t d - q|^2 = r^2; cylinder: the same in the horizontal plane
        a = dx * dx + dy * dy + wzp * rz * rz
        b = dx * cx[own] + dy * cy[own] + rz * (wzp * cz[own])
        disc = b * b - a * cc_s[own]
        t = (b - np.sqrt(disc)) / a
        zhit = cam_z + t * rz
        ok = (t > 1e-6) & (zhit >= z_lo[own]) & (zhit <= z_hi[own])
    dflat = depth.reshape(-1)
    ok &= t < dflat[idx]
    if not ok.any():
        return
    idx, own, t, dx, dy, rz = idx[ok], own[ok], t[ok], dx[ok], dy[ok], rz[ok]
    # nearest hit per pixel: an unbuffered minimum into the depth buffer (cheaper than sorting
    # the pairs); the pairs that equal it win (an exact tie keeps the later solid)
    np.minimum.at(dflat, idx, t)
    win = np.flatnonzero(t == dflat[idx])
    idx, own, t = idx[win], own[win], t[win]
    px = t * dx[win] - cx[own]
    py = t * dy[win] - cy[own]
    pz = t * rz[win] - cz[own]
    sphw = is_sph[own]
    inv = 1.0 / rad[own]
    nrm = np.stack([px * inv, py * inv, np.where(sphw, pz * inv, 0.0)], axis=1).astype(np.float32)
    cos_sun = np.maximum(_dot3(nrm, world.sun_dir.astype(np.float32)), 0.0)
    sky_f = 0.5 + 0.5 * nrm[:, 2]
    if infrared:
        albedo = np.array([[b[1].ir] for b in batch], np.float32)[own]
    else:
        albedo = np.array([b[1].rgb for b in batch], np.float32)[own]
    oflat = out.reshape(-1, out.shape[-1])
    oflat[idx] = albedo * (cos_sun[:, None] * sun + sky_f[:, None] * sky)
    dflat[idx] = t
    solid_idx.reshape(-1)[idx] = np.array([b[0] for b in batch], np.int32)[own]
    mat_full.reshape(-1)[idx] = -1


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
