"""Synthetic road frames rendered through the camera mount, with their exact road masks.

A flat world in the truck frame: a road of ``width_m`` whose centre line is y = offset + ½·κ·x²
(a constant-curvature bend to second order), asphalt-coloured with texture noise, bordered by grass,
an optional shadow band across the road and sky above the horizon. Every ground pixel is
back-projected with :func:`forkpilot.vehicle.mounts.pixel_to_ground`, so the verge in the image is
exactly the projection of the road edge. Used by the tests, the bench and the README overlay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forkpilot.vehicle.mounts import pixel_to_ground
from forkpilot.vehicle.spec import CameraMount, default_spec
from forkpilot.vision.ground import working_mount
from forkpilot.vision.pipeline import HEIGHT, WIDTH


@dataclass(frozen=True)
class RoadScene:
    width_m: float = 4.0
    offset_m: float = 0.0  # road centre y at x = 0 [m], left positive
    curvature_1pm: float = 0.0
    road_rgb: tuple[int, int, int] = (105, 105, 115)
    grass_rgb: tuple[int, int, int] = (70, 120, 45)
    sky_rgb: tuple[int, int, int] = (170, 200, 235)
    noise: float = 8.0  # std of the per-pixel texture [levels]
    shadow: tuple[float, float] | None = None  # x range [m] of a shadow band across the scene
    shadow_gain: float = 0.45


def render(scene: RoadScene, rng: np.random.Generator, mount: CameraMount | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(rgb uint8 (240, 320, 3), mask uint8 (240, 320): 255 road, 0 not road)."""
    m = working_mount(mount or default_spec().sensors.camera)
    vv, uu = np.mgrid[0:HEIGHT, 0:WIDTH]
    g = pixel_to_ground(m, np.stack([uu.ravel(), vv.ravel()], axis=1).astype(float)).reshape(HEIGHT, WIDTH, 2)
    gx, gy = g[..., 0], g[..., 1]
    ground = np.isfinite(gx) & (gx < 200.0)
    centre = scene.offset_m + 0.5 * scene.curvature_1pm * np.where(ground, gx, 0.0) ** 2
    road = ground & (np.abs(np.where(ground, gy, 0.0) - centre) <= scene.width_m / 2)
    img = np.empty((HEIGHT, WIDTH, 3), dtype=float)
    img[:] = scene.sky_rgb
    img[ground] = scene.grass_rgb
    img[road] = scene.road_rgb
    img[ground] += rng.normal(0.0, scene.noise, size=(int(ground.sum()), 3))
    if scene.shadow is not None:
        band = ground & (gx >= scene.shadow[0]) & (gx <= scene.shadow[1])
        img[band] *= scene.shadow_gain
        img[band, 2] += 12.0  # skylight: shadows are bluish, which P = B/255 + B/(R+G+B) exploits
    mask = np.where(road, 255, 0).astype(np.uint8)
    return np.clip(img, 0, 255).astype(np.uint8), mask
