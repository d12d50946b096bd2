"""The paper's pre-processing P = B/255 + B/(R+G+B) flattens shadows on rendered asphalt because
shadows are lit by blue sky light only; with a white sky it would not."""

from __future__ import annotations

import numpy as np
from sim_helpers import quiet_config, straight_scenario

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.camera import preprocess_p, render_camera
from forkpilot.sim.scenario import load_scenario
from forkpilot.sim.world import MATERIAL_ID, World


def edge_contrast(img, lay):
    """Michelson contrast across shadow edges on asphalt: mean of sunlit vs shadowed pixels
    within 6 px of an edge, in RGB luminance (R+G+B) and in P."""
    asphalt = lay["material"] == MATERIAL_ID["asphalt"]
    lit = lay["lit"] > 0.95
    shade = lay["lit"] < 0.05
    import cv2

    near = cv2.dilate((lit & asphalt).astype(np.uint8), np.ones((13, 13), np.uint8)) & cv2.dilate((shade & asphalt).astype(np.uint8), np.ones((13, 13), np.uint8))
    near = near.astype(bool) & asphalt
    a, b = near & lit, near & shade
    assert a.sum() > 100 and b.sum() > 100, "the view must hold a shadow edge on asphalt"
    lum = img.astype(float).sum(axis=2)
    p = preprocess_p(img)
    c = lambda x: abs(x[a].mean() - x[b].mean()) / (x[a].mean() + x[b].mean())  # noqa: E731
    return c(lum), c(p)


def shadow_world(sky_colour):
    sc = straight_scenario(
        sun={"azimuth_deg": 90.0, "elevation_deg": 35.0, "irradiance": 1.0},
        sky={"irradiance": 0.25, "colour": sky_colour},
        obstacles=[{"kind": "building", "at": {"x_m": 12.0, "y_m": 8.0}, "length_m": 4.0, "width_m": 6.0, "height_m": 8.0}],
    )
    return World(sc, quiet_config(camera={"noise_std": 1.5, "shot_noise": 0.08, "exposure": "auto"}))


def test_p_flattens_the_shadow_edge_on_rendered_asphalt():
    world = shadow_world([0.65, 0.8, 1.2])
    img, lay = render_camera(world, Pose2D(0.0, -1.4, 0.0), 0.0, np.random.default_rng(1), layers=True)
    c_rgb, c_p = edge_contrast(img, lay)
    assert c_rgb > 0.4  # a strong shadow in the colour image
    assert c_p < 0.35 * c_rgb


def test_with_a_white_sky_p_does_not_flatten_the_shadow():
    # control: the same scene lit by a grey sky loses the blue shift that P relies on
    blue = shadow_world([0.65, 0.8, 1.2])
    grey = shadow_world([0.95, 0.9, 0.85])
    pose = Pose2D(0.0, -1.4, 0.0)
    _, c_blue = edge_contrast(*render_camera(blue, pose, 0.0, np.random.default_rng(1), layers=True))
    c_rgb, c_grey = edge_contrast(*render_camera(grey, pose, 0.0, np.random.default_rng(1), layers=True))
    assert c_grey > 2.0 * c_blue
    assert c_grey > 0.35 * c_rgb  # what the blue-sky case stays under


def test_shadows_scenario_frames_keep_p_flat():
    world = World(load_scenario("shadows"))
    ratios = []
    for s in (20.0, 40.0, 60.0):
        x, y, h = world.lane.point_at(s)
        img, lay = render_camera(world, Pose2D(x, y, h), 0.0, np.random.default_rng(2), layers=True)
        c_rgb, c_p = edge_contrast(img, lay)
        ratios.append(c_p / c_rgb)
    assert max(ratios) < 0.4
