"""The simulated world: road frame, surfaces, light, solid objects, shadows, occupancy.

Built once from a :class:`~forkpilot.sim.scenario.Scenario` and the simulator config. Renderers
query it with arrays of world points (``ground_layers``) and rays (``raycast``), so every sensor
is vectorised: no Python loop per pixel.

Surfaces: the material of a ground point follows from its signed lateral offset from the road
centre-line (road surface inside ±width/2, kerb bands, verges outside), overridden by surface
patches. The offset is stored as a bilinear field (``offset_raster_m``): bilinear interpolation of a
signed distance is exact on straights and within millimetres on the bends, so the verge stays sharp
at any camera resolution.

Light: a point is lit by the sun (colour ``sun.colour``, irradiance ``sun.irradiance`` times the
cosine of incidence, times 1 − cover·c(t) for clouds) unless a caster hides the sun, and always by
the sky (``sky.colour``, ``sky.irradiance``). Interpretation: shadowed areas are lit by blue sky light
only — exactly the physics that the paper's pre-processing P = B/255 + B/(R+G+B) relies on.
Static shadows (trees, buildings, parked things) are baked in a map with a penumbra blur; the
shadows of moving things and of the truck itself are drawn per frame by the renderers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from forkpilot.sim.config import SimConfig, default_config
from forkpilot.sim.road import Road
from forkpilot.sim.scenario import Material, Placement, Scenario

MATERIALS: tuple[str, ...] = Material.__args__
MATERIAL_ID = {m: i for i, m in enumerate(MATERIALS)}

# kinds of solids: boxes (oriented, from the ground up), vertical cylinders, spheres
BOX, CYLINDER, SPHERE = 0, 1, 2


@dataclass
class Solid:
    """A solid object. Boxes: centre (x, y), half length along ``yaw``, half width, z from ``z0_m``
    to ``z0_m + height_m``. Cylinders: centre, ``radius_m``, same z range. Spheres: centre at
    ``z0_m`` with ``radius_m``. Moving solids follow ``path`` (world points, back and forth)."""

    kind: str
    shape: int
    x_m: float
    y_m: float
    yaw_rad: float
    half_length_m: float
    half_width_m: float
    z0_m: float
    height_m: float
    radius_m: float
    rgb: np.ndarray
    ir: float
    path: np.ndarray | None = None  # (K, 2) waypoints
    speed_mps: float = 0.0
    obstacle: bool = True  # counts for collisions, occupancy and sonar
    _cum: np.ndarray | None = field(default=None, repr=False)

    @property
    def moving(self) -> bool:
        return self.path is not None and self.speed_mps > 0 and len(self.path) >= 2

    def at(self, t_s: float) -> "Solid":
        """This solid at time t (itself when static): ping-pong along the waypoints."""
        if not self.moving:
            return self
        if self._cum is None:
            seg = np.hypot(*np.diff(self.path, axis=0).T)
            self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(self._cum[-1])
        if total <= 0:
            return self
        d = (self.speed_mps * t_s) % (2 * total)
        d = d if d <= total else 2 * total - d
        x = float(np.interp(d, self._cum, self.path[:, 0]))
        y = float(np.interp(d, self._cum, self.path[:, 1]))
        out = Solid(**{k: getattr(self, k) for k in self.__dataclass_fields__ if k != "_cum"})
        out.x_m, out.y_m, out.path, out.speed_mps = x, y, None, 0.0
        return out

    @property
    def top_m(self) -> float:
        return self.z0_m + (self.radius_m if self.shape == SPHERE else self.height_m)

    @property
    def bottom_m(self) -> float:
        return self.z0_m - (self.radius_m if self.shape == SPHERE else 0.0)

    @property
    def bound_radius_m(self) -> float:
        if self.shape == BOX:
            return math.hypot(self.half_length_m, self.half_width_m)
        return self.radius_m

    def footprint(self, n: int = 16) -> np.ndarray:
        """(K, 2) outline on the ground, counter-clockwise."""
        if self.shape == BOX:
            c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
            loc = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * (self.half_length_m, self.half_width_m)
            return np.stack([self.x_m + c * loc[:, 0] - s * loc[:, 1], self.y_m + s * loc[:, 0] + c * loc[:, 1]], axis=1)
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return np.stack([self.x_m + self.radius_m * np.cos(a), self.y_m + self.radius_m * np.sin(a)], axis=1)

    def corners_cached(self) -> np.ndarray:
        c = self.__dict__.get("_corners")
        if c is None:
            c = self.__dict__["_corners"] = self.corners_3d()
        return c

    def corners_3d(self) -> np.ndarray:
        """(8, 3) corners of a bounding box in the world frame (boxes: their own corners)."""
        z0, z1 = self.bottom_m, self.top_m
        if self.shape == BOX:
            fp = self.footprint()
            return np.array([[x, y, z] for (x, y) in fp for z in (z0, z1)])
        fp = self.footprint(8)
        lo, hi = fp.min(axis=0), fp.max(axis=0)
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (z0, z1)])

    def shadow_polygon(self, sun_dir: np.ndarray) -> np.ndarray:
        """(K, 2) convex outline of this solid's shadow on the ground for sun direction ``sun_dir``."""
        shift = -sun_dir[:2] / sun_dir[2]  # ground displacement per metre of height
        if self.shape == SPHERE:
            a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
            # silhouette circle perpendicular to the sun, projected along it
            u = np.array([-sun_dir[1], sun_dir[0], 0.0])
            u = u / (np.linalg.norm(u) + 1e-12)
            w = np.cross(sun_dir, u)
            c = np.array([self.x_m, self.y_m, self.z0_m])
            pts = c + self.radius_m * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * w)
            pts = pts[:, :2] + pts[:, 2:3] * shift
        else:
            base = self.footprint(16)
            pts = np.concatenate([base + self.z0_m * shift, base + (self.z0_m + self.height_m) * shift])
        hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2)
        return hull.astype(float)


def _place(road: Road, p: Placement) -> tuple[float, float, float]:
    """World x, y and the local road heading (0 for world placements)."""
    if p.x_m is not None:
        return p.x_m, p.y_m, 0.0
    return road.point_at(p.s_m, p.lateral_m)


class World:
    """A scenario made concrete: road frames, rasters, solids, light."""

    def __init__(self, scenario: Scenario, config: SimConfig | None = None):
        self.scenario = scenario
        self.config = config or default_config()
        rs = scenario.road
        self.road = Road.from_segments(
            rs.start_x_m, rs.start_y_m, math.radians(rs.start_heading_deg), [(s.length_m, s.curvature_1pm) for s in rs.segments], rs.closed
        )
        self.half_width_m = rs.width_m / 2
        self.kerb_width_m = rs.kerb.width_m if rs.kerb else 0.0
        side = -1.0 if rs.traffic == "right" else 1.0
        #: signed offset of the lane centre from the road centre-line (left positive)
        self.lane_offset_m = side * rs.width_m / 4
        self.lane = self.road.offset(self.lane_offset_m)
        self.verge_side = rs.traffic  # the verge the truck follows: the near one
        self._build_light()
        self._build_solids()
        self._build_rasters()
        self._renderers: dict = {}

    # ------------------------------------------------------------------ light

    def _build_light(self) -> None:
        sun = self.scenario.sun
        az, el = math.radians(sun.azimuth_deg), math.radians(sun.elevation_deg)
        #: unit vector towards the sun, world frame
        self.sun_dir = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        self.sun_rgb = np.array(sun.colour) * sun.irradiance
        sky = self.scenario.sky
        self.sky_rgb = np.array(sky.colour) * sky.irradiance
        cl = self.scenario.clouds
        r = np.random.default_rng(cl.seed)
        self._cloud_phase = r.uniform(0, 2 * np.pi, 3)
        self._cloud_freq = np.array([1.0, 2.3, 4.1]) / cl.period_s

    def cloud_factor(self, t_s: float) -> float:
        """Fraction of the sun's irradiance that gets through the clouds at time t [s]."""
        cl = self.scenario.clouds
        if cl.cover <= 0:
            return 1.0
        c = np.sin(2 * np.pi * self._cloud_freq * t_s + self._cloud_phase) @ np.array([0.6, 0.3, 0.1])
        c = float(np.clip(0.5 + 0.5 * c / 0.6 * 1.2, 0.0, 1.0))  # 0 = clear, 1 = sun fully behind clouds
        return 1.0 - cl.cover * c

    def sun_rgb_at(self, t_s: float) -> np.ndarray:
        return self.sun_rgb * self.cloud_factor(t_s)

    # ------------------------------------------------------------------ solids

    def _build_solids(self) -> None:
        cfg = self.config
        road = self.road
        sc = self.scenario
        solids: list[Solid] = []
        rng = np.random.default_rng(sc.texture_seed + 7)

        def tree(x: float, y: float, trunk: float, canopy: float, height: float) -> None:
            o = cfg.objects
            solids.append(Solid("trunk", CYLINDER, x, y, 0.0, 0, 0, 0.0, max(0.5, height - 0.6 * canopy), trunk, np.array(o["trunk"].rgb), o["trunk"].ir))
            solids.append(Solid("canopy", SPHERE, x, y, 0.0, 0, 0, height, 0, canopy, np.array(o["canopy"].rgb) * rng.uniform(0.8, 1.2), o["canopy"].ir, obstacle=False))

        for t in sc.trees:
            x, y, _ = _place(road, t.at)
            tree(x, y, t.trunk_radius_m, t.canopy_radius_m, t.canopy_height_m)
        for row in sc.tree_rows:
            s = row.s_from_m
            while s <= row.s_to_m + 1e-9:
                x, y, _ = road.point_at(s, row.lateral_m)
                tree(x, y, row.trunk_radius_m, row.canopy_radius_m * rng.uniform(0.85, 1.15), row.canopy_height_m * rng.uniform(0.9, 1.1))
                s += row.spacing_m
        for ob in sc.obstacles:
            x, y, h = _place(road, ob.at)
            oc = cfg.objects[ob.kind]
            rgb = np.array(ob.colour if ob.colour is not None else oc.rgb)
            path = None
            if ob.waypoints:
                path = np.array([[x, y]] + [list(_place(road, w)[:2]) for w in ob.waypoints])
            yaw = h + math.radians(ob.yaw_deg)
            if ob.kind in ("person", "post"):
                solids.append(Solid(ob.kind, CYLINDER, x, y, 0.0, 0, 0, 0.0, ob.height_m, ob.radius_m, rgb, oc.ir, path, ob.speed_mps))
            else:
                solids.append(Solid(ob.kind, BOX, x, y, yaw, ob.length_m / 2, ob.width_m / 2, 0.0, ob.height_m, 0.0, rgb, oc.ir, path, ob.speed_mps))
        self.solids = solids
        self.static_solids = [s for s in solids if not s.moving]
        self.moving_solids = [s for s in solids if s.moving]

    def solids_at(self, t_s: float) -> list[Solid]:
        return self.static_solids + [s.at(t_s) for s in self.moving_solids]

    def obstacle_polygons(self, t_s: float = 0.0) -> list[np.ndarray]:
        """Ground outlines (K, 2) of everything a truck can hit, at time t."""
        return [s.footprint() for s in self.solids_at(t_s) if s.obstacle]

    def obstacle_geometries(self, t_s: float = 0.0):
        import shapely

        return [shapely.Polygon(p) for p in self.obstacle_polygons(t_s)]

    def occupancy(self, t_s: float = 0.0, resolution_m: float | None = None, bounds: tuple[float, float, float, float] | None = None):
        """True occupancy grid: uint8 (rows = y, cols = x), 1 where an obstacle stands; returns
        (grid, origin_x_m, origin_y_m, resolution_m). Cell (0, 0) has its corner at the origin."""
        res = resolution_m or self.config.world.occupancy_resolution_m
        x0, y0, x1, y1 = bounds or self.road.bounds(self.config.world.margin_m)
        w, h = int(math.ceil((x1 - x0) / res)), int(math.ceil((y1 - y0) / res))
        grid = np.zeros((h, w), np.uint8)
        from matplotlib.path import Path as _Path

        for poly in self.obstacle_polygons(t_s):
            # cells whose centre lies inside the outline
            c0 = max(0, int(math.floor((poly[:, 0].min() - x0) / res)))
            c1 = min(w, int(math.ceil((poly[:, 0].max() - x0) / res)) + 1)
            r0 = max(0, int(math.floor((poly[:, 1].min() - y0) / res)))
            r1 = min(h, int(math.ceil((poly[:, 1].max() - y0) / res)) + 1)
            if c0 >= c1 or r0 >= r1:
                continue
            cx, cy = np.meshgrid(x0 + (np.arange(c0, c1) + 0.5) * res, y0 + (np.arange(r0, r1) + 0.5) * res)
            inside = _Path(poly).contains_points(np.stack([cx.ravel(), cy.ravel()], axis=1)).reshape(cx.shape)
            grid[r0:r1, c0:c1] |= inside.astype(np.uint8)
        return grid, x0, y0, res

    # ------------------------------------------------------------------ ground rasters

    def _build_rasters(self) -> None:
        wc = self.config.world
        x0, y0, x1, y1 = self.road.bounds(wc.margin_m)
        self.raster_origin = (x0, y0)
        # lateral offset field (bilinear); far from the road it saturates, which is grass anyway
        r = wc.offset_raster_m
        nx, ny = int(math.ceil((x1 - x0) / r)) + 1, int(math.ceil((y1 - y0) / r)) + 1
        gx, gy = np.meshgrid(x0 + r * np.arange(nx), y0 + r * np.arange(ny))
        _, lat = self.road.project(gx.ravel(), gy.ravel())
        self.offset_field = lat.reshape(ny, nx).astype(np.float32)
        self.offset_res = r
        # patch ids (nearest) and shadows (bilinear), at the finer resolution
        rs = wc.shadow_raster_m
        nx2, ny2 = int(math.ceil((x1 - x0) / rs)) + 1, int(math.ceil((y1 - y0) / rs)) + 1
        self.fine_res = rs
        patch = np.zeros((ny2, nx2), np.uint8)
        for p in self.scenario.patches:
            poly = self._road_rect(p.s_m, p.lateral_m, p.length_m, p.width_m)
            pts = np.round((poly - (x0, y0)) / rs * 16).astype(np.int32)
            cv2.fillPoly(patch, [pts], MATERIAL_ID[p.material] + 1, lineType=cv2.LINE_8, shift=4)
        self.patch_field = patch
        shadow = np.zeros((ny2, nx2), np.float32)
        for s in self.static_solids:
            poly = s.shadow_polygon(self.sun_dir)
            pts = np.round((poly - (x0, y0)) / rs * 16).astype(np.int32)
            cv2.fillConvexPoly(shadow, pts, 1.0, lineType=cv2.LINE_AA, shift=4)
        sig = wc.penumbra_m / rs
        if sig > 0.3:
            shadow = cv2.GaussianBlur(shadow, (0, 0), sig)
        self.lit_field = (1.0 - np.clip(shadow, 0.0, 1.0)).astype(np.float32)
        # surface texture: fine grain tile (wraps) and a coarse tile for large-scale wear
        tr = np.random.default_rng(self.scenario.texture_seed)
        from scipy.ndimage import gaussian_filter

        fine = gaussian_filter(tr.standard_normal((1024, 1024)), 1.0, mode="wrap").astype(np.float32)
        self.coarse_res = 0.5
        cn = (int(math.ceil((y1 - y0) / self.coarse_res)) + 1, int(math.ceil((x1 - x0) / self.coarse_res)) + 1)
        coarse = gaussian_filter(tr.standard_normal(cn), 3.0).astype(np.float32)
        coarse = coarse / coarse.std()
        self.texture_fine = (fine / fine.std()).astype(np.float32)
        self.texture_coarse = coarse.astype(np.float32)
        m = self.config.materials
        self.material_rgb = np.array([m[k].rgb for k in MATERIALS], np.float32)
        self.material_ir = np.array([m[k].ir for k in MATERIALS], np.float32)
        self.material_texture = np.array([m[k].texture for k in MATERIALS], np.float32)
        self.texture_lut = np.zeros((1, 256), np.float32)
        self.texture_lut[0, : len(MATERIALS)] = self.material_texture
        self._albedo_bounds = (x0, y0, x1, y1)
        self._albedo: tuple | None = None

    @property
    def albedo_maps(self) -> tuple:
        """(albedo RGB + lit uint8 (H, W, 4), albedo IR + lit uint8 (H, W, 2), resolution [m],
        far RGB + lit, far IR + lit): albedo x ``ALBEDO_SCALE``, the static shadows' sun-lit
        fraction x 255 as the last channel; built on first use."""
        if self._albedo is None:
            self._build_albedo(*self._albedo_bounds)
        return self._albedo

    #: albedo maps store albedo x ALBEDO_SCALE as uint8 (albedo up to 0.6375 in steps of 0.0025)
    ALBEDO_SCALE = 400.0

    def _build_albedo(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Bake material albedo x texture into uint8 maps (RGB and near infrared, each with the
        static sun-lit fraction as a last channel) so a camera reads the ground's reflectance and
        light with one perspective warp. Same rules as :meth:`ground_layers`; the fine grain is
        drawn at the map's own resolution."""
        wc = self.config.world
        res = wc.albedo_raster_m
        while math.ceil((x1 - x0) / res + 1) * math.ceil((y1 - y0) / res + 1) > wc.albedo_max_cells:
            res *= 1.25
        nx, ny = int(math.ceil((x1 - x0) / res)) + 1, int(math.ceil((y1 - y0) / res)) + 1
        k = res / self.offset_res
        off = cv2.warpAffine(self.offset_field, np.array([[k, 0, 0], [0, k, 0]], np.float64), (nx, ny), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        mat = self.material_from_offset(off)
        del off
        if self.scenario.patches:
            kp = res / self.fine_res
            pid = cv2.warpAffine(self.patch_field, np.array([[kp, 0, 0], [0, kp, 0]], np.float64), (nx, ny), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP).astype(np.int16)
            mat = np.where(pid > 0, pid - 1, mat)
            del pid
        tr = np.random.default_rng(self.scenario.texture_seed + 1)
        grain = cv2.GaussianBlur(tr.standard_normal((ny, nx), dtype=np.float32), (0, 0), max(0.5, self.config.world.texture_cell_m / res))
        grain /= max(float(grain.std()), 1e-6)
        kc = res / self.coarse_res
        coarse = cv2.warpAffine(self.texture_coarse, np.array([[kc, 0, 0], [0, kc, 0]], np.float64), (nx, ny), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        mat8 = mat.astype(np.uint8)
        del mat
        tex = 1.0 + cv2.LUT(mat8, self.texture_lut) * (0.6 * grain + 0.8 * coarse)
        del grain, coarse
        np.clip(tex, 0.2, 3.0, out=tex)
        s = np.float32(self.ALBEDO_SCALE)
        planes = []
        for c in range(3):
            lut = np.zeros((1, 256), np.float32)
            lut[0, : len(MATERIALS)] = self.material_rgb[:, c]
            planes.append(np.clip(cv2.LUT(mat8, lut) * tex * s + 0.5, 0, 255).astype(np.uint8))
        lut = np.zeros((1, 256), np.float32)
        lut[0, : len(MATERIALS)] = self.material_ir
        ir = np.clip(cv2.LUT(mat8, lut) * tex * s + 0.5, 0, 255).astype(np.uint8)
        del mat8, tex
        # the sun-lit fraction of the static shadows as a last 8-bit channel (steps of 1/255, far
        # finer than the 6 cm penumbra's gradient), so a camera reads albedo and light in one warp
        kl = res / self.fine_res
        lit8 = cv2.warpAffine(self.lit_field, np.array([[kl, 0, 0], [0, kl, 0]], np.float64), (nx, ny), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        lit8 = cv2.convertScaleAbs(lit8, alpha=255.0)
        rgbl = cv2.merge(planes + [lit8])
        del planes
        irl = cv2.merge([ir, lit8])
        del ir, lit8
        # beyond the maps (far away): the right verge's material without texture, in the sun
        far = MATERIAL_ID[self.scenario.road.verge_right]
        far_rgb = tuple(float(np.clip(v * s, 0, 255)) for v in self.material_rgb[far]) + (255.0,)
        far_ir = (float(np.clip(self.material_ir[far] * s, 0, 255)), 255.0)
        self._albedo = (rgbl, irl, res, far_rgb, far_ir)
        # a coarse level for the far ground: fewer, nearer texels (cache) and less aliasing
        f = 8
        cw, ch = max(1, rgbl.shape[1] // f), max(1, rgbl.shape[0] // f)
        self._albedo_coarse = (
            cv2.resize(rgbl, (cw, ch), interpolation=cv2.INTER_AREA),
            cv2.resize(irl, (cw, ch), interpolation=cv2.INTER_AREA),
            res * rgbl.shape[1] / cw,
        )

    @property
    def albedo_maps_coarse(self) -> tuple:
        """(albedo RGB + lit, albedo IR + lit, their cell [m]) at 1/8 resolution, area-averaged;
        for ground seen from afar."""
        self.albedo_maps
        return self._albedo_coarse

    def _road_rect(self, s: float, lateral: float, length: float, width: float) -> np.ndarray:
        ss = np.linspace(s, s + length, max(2, int(length / 0.5) + 1))
        left = np.array([self.road.point_at(v, lateral + width / 2)[:2] for v in ss])
        right = np.array([self.road.point_at(v, lateral - width / 2)[:2] for v in ss])
        return np.concatenate([left, right[::-1]])

    def _remap(self, field: np.ndarray, res: float, x: np.ndarray, y: np.ndarray, border: float, nearest: bool = False) -> np.ndarray:
        mx = ((x - self.raster_origin[0]) / res).astype(np.float32)
        my = ((y - self.raster_origin[1]) / res).astype(np.float32)
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        return remap_flat(field, mx, my, interp, cv2.BORDER_CONSTANT, border)

    def lateral_offset(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Signed offset from the road centre-line [m] (left positive), from the bilinear field."""
        return self._remap(self.offset_field, self.offset_res, np.asarray(x), np.asarray(y), 1e3)

    def material_from_offset(self, off: np.ndarray) -> np.ndarray:
        """Material id of ground points from their lateral offset (road, kerbs, verges)."""
        rs = self.scenario.road
        a = np.abs(off)
        hw, kw = self.half_width_m, self.kerb_width_m
        left = off > 0
        verge = np.where(left, MATERIAL_ID[rs.verge_left], MATERIAL_ID[rs.verge_right]).astype(np.int16)
        mat = np.where(a <= hw, np.int16(MATERIAL_ID[rs.surface]), verge)
        if rs.kerb is not None:
            kerb_side = (left & rs.kerb.left) | (~left & rs.kerb.right)
            mat = np.where((a > hw) & (a <= hw + kw) & kerb_side, np.int16(MATERIAL_ID["concrete"]), mat)
        return mat

    def texture_image(self, h_img2world: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """Zero-mean texture (fine grain + large-scale wear) of the ground seen through a
        homography image -> world. The fine tile is re-centred on the view in whole periods (so the
        pattern is fixed to the world) and fades out beyond its extent, where a pixel averages
        many grains anyway."""
        from forkpilot.sim.camera import raster_matrix, warp_field

        tc = self.config.world.texture_cell_m
        n = self.texture_fine.shape[0]
        period = n * tc
        # where the image centre-bottom looks: keep that inside the tile
        p = h_img2world @ np.array([shape[1] / 2, shape[0] * 0.75, 1.0])
        cx, cy = p[0] / p[2], p[1] / p[2]
        bx = period * math.floor(cx / period + 0.5) - period / 2
        by = period * math.floor(cy / period + 0.5) - period / 2
        fine = warp_field(self.texture_fine, raster_matrix(bx, by, tc) @ h_img2world, shape, 0.0)
        ox, oy = self.raster_origin
        coarse = warp_field(self.texture_coarse, raster_matrix(ox, oy, self.coarse_res) @ h_img2world, shape, 0.0)
        return 0.6 * fine + 0.8 * coarse

    def ground_layers(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Material id (int), baked sun-lit fraction in [0, 1] and texture factor of ground points."""
        x = np.asarray(x, np.float32).ravel()
        y = np.asarray(y, np.float32).ravel()
        off = self.lateral_offset(x, y)
        mat = self.material_from_offset(off)
        if self.scenario.patches:
            pid = self._remap(self.patch_field, self.fine_res, x, y, 0, nearest=True).astype(np.int16)
            mat = np.where(pid > 0, pid - 1, mat)
        lit = self._remap(self.lit_field, self.fine_res, x, y, 1.0)
        tc = self.config.world.texture_cell_m
        n = self.texture_fine.shape[0]
        fx = np.mod(x / tc, n).astype(np.float32)
        fy = np.mod(y / tc, n).astype(np.float32)
        fine = remap_flat(self.texture_fine, fx, fy, cv2.INTER_LINEAR, cv2.BORDER_WRAP, 0.0)
        coarse = self._remap(self.texture_coarse, self.coarse_res, x, y, 0.0)
        tex = 1.0 + self.material_texture[mat] * (0.6 * fine + 0.8 * coarse)
        return mat.astype(np.int16), lit, np.clip(tex, 0.2, 3.0).astype(np.float32)

    # ------------------------------------------------------------------ rays

    def raycast(self, origin: np.ndarray, dirs: np.ndarray, solids: list[Solid], t_max: np.ndarray | float = np.inf):
        """First hit of rays ``origin + t·dirs`` (dirs (N, 3), origin (3,) or (N, 3)) with
        ``solids``: returns (t, index of solid or -1, normal (N, 3))."""
        n = len(dirs)
        best = np.full(n, np.inf) if np.isscalar(t_max) else np.asarray(t_max, float).copy()
        if np.isscalar(t_max):
            best[:] = t_max
        idx = np.full(n, -1, np.int32)
        normal = np.zeros((n, 3))
        o = np.asarray(origin, float)
        for k, s in enumerate(solids):
            t, nrm = intersect(s, o, dirs)
            hit = t < best
            if np.any(hit):
                best = np.where(hit, t, best)
                idx[hit] = k
                normal[hit] = nrm[hit]
        return best, idx, normal

    def renderer(self, key, factory):
        r = self._renderers.get(key)
        if r is None:
            r = self._renderers[key] = factory()
        return r


def remap_flat(field: np.ndarray, mx: np.ndarray, my: np.ndarray, interp: int, border_mode: int, border: float) -> np.ndarray:
    """cv2.remap for a flat list of sample points (OpenCV maps are limited to 32767 columns, so
    the list is folded into rows of 1024)."""
    n = mx.size
    w = 1024
    rows = max(1, -(-n // w))
    pad = rows * w - n
    if pad:
        mx = np.concatenate([mx.ravel(), np.zeros(pad, np.float32)])
        my = np.concatenate([my.ravel(), np.zeros(pad, np.float32)])
    out = cv2.remap(field, mx.reshape(rows, w), my.reshape(rows, w), interp, borderMode=border_mode, borderValue=border)
    if field.ndim == 3:  # several channels: (n, C)
        return out.reshape(rows * w, -1)[:n]
    return out.reshape(-1)[:n]


def intersect(s: Solid, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ray-solid intersection: distance t (inf when missed) and outward unit normal (N, 3), for
    rays o + t·d with o (3,) or (N, 3) and d (N, 3)."""
    n = len(d)
    o = np.asarray(o, dtype=float)
    ox, oy, oz = (o[0], o[1], o[2]) if o.ndim == 1 else (o[:, 0], o[:, 1], o[:, 2])
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    nrm = np.zeros((n, 3))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if s.shape == BOX:
            c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
            px, py = ox - s.x_m, oy - s.y_m
            lx, ly = c * px + sn * py, -sn * px + c * py
            ldx, ldy = c * dx + sn * dy, -sn * dx + c * dy
            tn = np.full(n, -np.inf)
            tf = np.full(n, np.inf)
            axis = np.zeros(n, np.int8)
            sign = np.zeros(n)
            for ax, (pos, dd, half_lo, half_hi) in enumerate(
                ((lx, ldx, -s.half_length_m, s.half_length_m), (ly, ldy, -s.half_width_m, s.half_width_m), (oz, dz, s.z0_m, s.z0_m + s.height_m))
            ):
                inv = 1.0 / dd
                t1 = (half_lo - pos) * inv
                t2 = (half_hi - pos) * inv
                lo = np.minimum(t1, t2)
                hi = np.maximum(t1, t2)
                lo = np.where(np.isnan(lo), -np.inf, lo)
                hi = np.where(np.isnan(hi), np.inf, hi)
                better = lo > tn
                tn = np.where(better, lo, tn)
                axis = np.where(better, ax, axis)
                sign = np.where(better, -np.sign(dd), sign)
                tf = np.minimum(tf, hi)
            hit = (tn <= tf) & (tn > 1e-6)
            lnx = np.where(axis == 0, sign, 0.0)
            lny = np.where(axis == 1, sign, 0.0)
            nrm[:, 0] = c * lnx - sn * lny
            nrm[:, 1] = sn * lnx + c * lny
            nrm[:, 2] = np.where(axis == 2, sign, 0.0)
            return np.where(hit, tn, np.inf), nrm
        if s.shape == CYLINDER:
            px, py = ox - s.x_m, oy - s.y_m
            a = dx * dx + dy * dy
            b = px * dx + py * dy
            cc = px * px + py * py - s.radius_m**2
            disc = b * b - a * cc
            t = (-b - np.sqrt(disc)) / a
            z = oz + t * dz
            side = (disc >= 0) & (t > 1e-6) & (z >= s.z0_m) & (z <= s.z0_m + s.height_m)
            t_side = np.where(side, t, np.inf)
            if np.ndim(oz) == 0 and oz <= s.z0_m + s.height_m:
                # seen from below its top: the cap cannot be hit
                nrm[:, 0] = (px + t * dx) / s.radius_m
                nrm[:, 1] = (py + t * dy) / s.radius_m
                return t_side, nrm
            tt = (s.z0_m + s.height_m - oz) / dz
            qx, qy = px + tt * dx, py + tt * dy
            top = (tt > 1e-6) & (qx * qx + qy * qy <= s.radius_m**2) & (dz < 0)
            t_top = np.where(top, tt, np.inf)
            use_top = t_top < t_side
            nrm[:, 0] = np.where(use_top, 0.0, (px + t * dx) / s.radius_m)
            nrm[:, 1] = np.where(use_top, 0.0, (py + t * dy) / s.radius_m)
            nrm[:, 2] = np.where(use_top, 1.0, 0.0)
            return np.minimum(t_side, t_top), nrm
        px, py, pz = ox - s.x_m, oy - s.y_m, oz - s.z0_m
        a = dx * dx + dy * dy + dz * dz
        b = px * dx + py * dy + pz * dz
        cc = px * px + py * py + pz * pz - s.radius_m**2
        disc = b * b - a * cc
        t = (-b - np.sqrt(disc)) / a
        hit = (disc >= 0) & (t > 1e-6)
        inv_r = 1.0 / s.radius_m
        nrm[:, 0] = (px + t * dx) * inv_r
        nrm[:, 1] = (py + t * dy) * inv_r
        nrm[:, 2] = (pz + t * dz) * inv_r
        return np.where(hit, t, np.inf), nrm


def hit_distance(s: Solid, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance along unit rays ``d`` (N, 3) from one origin ``o`` (3,) to ``s`` (inf when missed).
    The cameras' fast path: the terms that depend only on the origin are scalars and normals are
    left to :func:`hit_normals` for the rays that win the depth test."""
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if s.shape == SPHERE:
            px, py, pz = o[0] - s.x_m, o[1] - s.y_m, o[2] - s.z0_m
            b = px * dx + py * dy + pz * dz
            disc = b * b - (px * px + py * py + pz * pz - s.radius_m**2)
            t = -b - np.sqrt(disc)
            return np.where(t > 1e-6, t, np.inf)  # NaN (missed) compares False
        if s.shape == CYLINDER and o[2] <= s.z0_m + s.height_m:
            px, py = o[0] - s.x_m, o[1] - s.y_m
            a = dx * dx + dy * dy
            b = px * dx + py * dy
            disc = b * b - a * (px * px + py * py - s.radius_m**2)
            t = (-b - np.sqrt(disc)) / a
            z = o[2] + t * dz
            return np.where((t > 1e-6) & (z >= s.z0_m) & (z <= s.z0_m + s.height_m), t, np.inf)
        if s.shape == BOX:
            # slab test in the box frame with the origin's terms as scalars; fmin/fmax skip the
            # NaN of a ray parallel to a face through the origin (as intersect's -inf/inf do)
            c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
            px, py = float(o[0]) - s.x_m, float(o[1]) - s.y_m
            lx, ly, lz = c * px + sn * py, -sn * px + c * py, float(o[2])
            tn = tf = None
            for pos, dd, lo, hi in (
                (lx, c * dx + sn * dy, -s.half_length_m, s.half_length_m),
                (ly, -sn * dx + c * dy, -s.half_width_m, s.half_width_m),
                (lz, dz, s.z0_m, s.z0_m + s.height_m),
            ):
                inv = 1.0 / dd
                t1, t2 = (lo - pos) * inv, (hi - pos) * inv
                a, b = np.fmin(t1, t2), np.fmax(t1, t2)
                tn, tf = (a, b) if tn is None else (np.fmax(tn, a), np.fmin(tf, b))
            return np.where((tn <= tf) & (tn > 1e-6), tn, np.inf)
    t, _ = intersect(s, o, d)
    return t


def hit_normals(s: Solid, o: np.ndarray, d: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Outward unit normals (N, 3) at the hits o + t·d of rays known to hit ``s``."""
    p = o[None, :] + t[:, None] * d
    if s.shape == SPHERE:
        return (p - (s.x_m, s.y_m, s.z0_m)) / s.radius_m
    if s.shape == CYLINDER:
        n = np.zeros_like(p)
        top = p[:, 2] >= s.z0_m + s.height_m - 1e-6
        n[:, 0] = np.where(top, 0.0, (p[:, 0] - s.x_m) / s.radius_m)
        n[:, 1] = np.where(top, 0.0, (p[:, 1] - s.y_m) / s.radius_m)
        n[:, 2] = np.where(top, 1.0, 0.0)
        return n
    _, n = intersect(s, o, d)
    return n
