"""Camera geometry against closed forms: a world point's pixel, the horizon row, a straight verge."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.camera import ColourCamera, render_camera, verge_in_image
from forkpilot.sim.world import World
from forkpilot.vehicle.spec import default_spec

from sim_helpers import quiet_config, straight_scenario


def closed_form_pixel(mount, p_truck):
    """Pinhole projection written out from the mount's pitch (no shared code with mounts.py):
    optical axis (cos p, 0, -sin p), image-down (-sin p, 0, -cos p), image-right (0, -1, 0)."""
    p = mount.pitch_rad
    v = np.asarray(p_truck, float) - (mount.x_m, mount.y_m, mount.z_m)
    zc = v[0] * math.cos(p) - v[2] * math.sin(p)
    yc = -v[0] * math.sin(p) - v[2] * math.cos(p)
    xc = -v[1]
    return mount.cx + mount.fx * xc / zc, mount.cy + mount.fy * yc / zc


def test_known_world_point_projects_to_the_right_pixel():
    # a thin post 9 m ahead and 1.2 m to the left; its pixels' centroid is the pixel of its centre
    x_w, y_w, h = 9.0, 1.2, 0.30
    sc = straight_scenario(obstacles=[{"kind": "post", "at": {"x_m": x_w, "y_m": y_w}, "radius_m": 0.03, "height_m": h}])
    world = World(sc, quiet_config())
    pose = Pose2D(-2.0, 0.5, 0.0)
    img, lay = render_camera(world, pose, 0.0, layers=True, settle=False)
    mask = lay["solid"] >= 0
    assert mask.sum() > 10
    rows, cols = np.nonzero(mask)
    mount = default_spec().sensors.camera
    u, v = closed_form_pixel(mount, (x_w - pose.x_m, y_w - pose.y_m, h / 2))
    assert abs(cols.mean() - u) < 0.5
    assert abs(rows.mean() - v) < 0.5
    # and the post looks like a post, not like the road around it
    assert img[mask].astype(float).mean() > 0


@settings(max_examples=8, deadline=None)
@given(pitch=st.floats(0.05, 0.35), height=st.floats(0.8, 3.0))
def test_horizon_row_matches_closed_form(pitch, height):
    spec = default_spec()
    mount = spec.sensors.camera.model_copy(update={"pitch_rad": pitch, "z_m": height})
    world = World(straight_scenario(), quiet_config())
    cam = ColourCamera(world, mount, spec)
    _, lay = cam.radiance(Pose2D(0.0, 0.0, 0.0), 0.0)
    v_h = mount.cy - mount.fy * math.tan(pitch)
    ground_rows = np.flatnonzero(np.isfinite(lay["depth_m"][:, 160]))
    # ground is kept to 3 km along the ray: depression asin(h / 3000) below the horizon
    v_cut = mount.cy - mount.fy * math.tan(pitch - math.asin(height / 3000.0))
    assert v_h < v_cut < v_h + 0.5
    assert ground_rows[0] == math.floor(v_cut) + 1


def test_straight_verge_projects_to_the_expected_line():
    world = World(straight_scenario(), quiet_config())
    mount = default_spec().sensors.camera
    pose = Pose2D(0.0, -1.2, 0.0)  # truck 1.2 m right of the centre-line, parallel to the road
    img, lay = render_camera(world, pose, 0.0, layers=True, settle=False)
    y_edge = -world.half_width_m - pose.y_m  # right verge in the truck frame (left positive)
    v_h = mount.cy - mount.fy * math.tan(mount.pitch_rad)
    rows = np.arange(120, 240)
    # image of the line y = y_edge on the ground: u = cx + (fx/fy)(-y_edge cos p / h)(v - v_h)
    expected = mount.cx + (mount.fx / mount.fy) * (-y_edge * math.cos(mount.pitch_rad) / mount.z_m) * (rows - v_h)
    # ground truth of the verge in the image follows it
    r_t, c_t = verge_in_image(world, pose, mount, "right")
    assert np.nanmax(np.abs(c_t[rows] - expected)) < 1e-6
    # the rendered frame: last road pixel of the row, from the material layer and from the colours
    asphalt = lay["material"] == 0
    g_minus_b = img[..., 1].astype(int) - img[..., 2].astype(int)
    err_layer, err_rgb = [], []
    for r, u in zip(rows, expected):
        if not 165 <= u < 312:
            continue
        road_cols = np.flatnonzero(asphalt[r, 160:]) + 160
        err_layer.append(road_cols.max() + 0.5 - u)
        grass_cols = np.flatnonzero(g_minus_b[r, 160:] > 20) + 160
        err_rgb.append(grass_cols.min() - 0.5 - u)
    assert len(err_layer) > 50
    assert np.max(np.abs(err_layer)) <= 1.0
    assert np.median(np.abs(err_rgb)) <= 1.0


def test_distortion_moves_pixels_radially():
    # OpenCV's model: a distorted pixel at radius r_d comes from r_u with r_d = r_u (1 + k1 r_u^2)
    world_plain = World(straight_scenario(obstacles=[{"kind": "post", "at": {"x_m": 9.0, "y_m": 2.5}, "radius_m": 0.03, "height_m": 0.3}]), quiet_config())
    world_dist = World(world_plain.scenario, quiet_config(camera={"k1": -0.2}))
    pose = Pose2D(-2.0, 0.0, 0.0)
    _, lay0 = render_camera(world_plain, pose, 0.0, layers=True, settle=False)
    _, lay1 = render_camera(world_dist, pose, 0.0, layers=True, settle=False)
    m = default_spec().sensors.camera
    r0, c0 = np.nonzero(lay0["solid"] >= 0)
    r1, c1 = np.nonzero(lay1["solid"] >= 0)
    xu, yu = (c0.mean() - m.cx) / m.fx, (r0.mean() - m.cy) / m.fy
    k = 1 - 0.2 * (xu * xu + yu * yu)
    assert abs(c1.mean() - (m.cx + m.fx * xu * k)) < 0.7
    assert abs(r1.mean() - (m.cy + m.fy * yu * k)) < 0.7


def test_obstacle_occludes_the_road_behind_it():
    world = World(straight_scenario(obstacles=[{"kind": "box", "at": {"x_m": 8.0, "y_m": 0.0}, "length_m": 1.0, "width_m": 1.0, "height_m": 1.0}]), quiet_config())
    _, lay = render_camera(world, Pose2D(0.0, 0.0, 0.0), 0.0, layers=True, settle=False)
    box = lay["solid"] >= 0
    # its depth is that of its front face (x = 7.5 m ahead of P, camera at 1.35 m) or more
    assert np.nanmin(lay["depth_m"][box]) >= 7.5 - 1.35 - 1e-6
    assert np.all(lay["material"][box] == -1)


@settings(max_examples=25, deadline=None)
@given(x=st.floats(3.0, 40.0), y=st.floats(-15.0, 15.0), z=st.floats(0.5, 8.0), r=st.floats(0.3, 3.0))
def test_sphere_bounds_hold_every_pixel_that_sees_the_sphere(x, y, z, r):
    # brute force: every pixel ray of the frame against the sphere, by the quadratic
    from forkpilot.sim.camera import ImagingGeometry

    g = ImagingGeometry(default_spec().sensors.camera)
    rays = g.rays
    p = g.origin - (x, y, z)
    b = rays @ p
    disc = b * b - (p @ p - r * r)
    hit = (disc >= 0) & (-b - np.sqrt(np.maximum(disc, 0)) > 0)
    rect = g.sphere_rect(x, y, z, r)
    if rect is False:
        return  # too close for the closed form: rect_of is used instead
    rows, cols = np.divmod(np.flatnonzero(hit), g.shape[1])
    if rect is None:
        assert len(rows) == 0
        return
    r0, r1, c0, c1 = rect
    assert np.all((rows >= r0) & (rows < r1) & (cols >= c0) & (cols < c1))
    h, w = g.shape
    if len(rows) and r0 > 0 and c0 > 0 and r1 < h and c1 < w:
        # and, when the silhouette is wholly in the frame, tight: r0 = floor(v0) - 2 and the first
        # pixel centre inside can be one row past ceil(v0) (a grazing row whose chord holds no
        # centre), so at most 4 rows above the pixels seen; r1 = ceil(v1) + 3 (exclusive): 5 below
        assert rows.min() - r0 <= 4 and r1 - rows.max() <= 5 and cols.min() - c0 <= 4 and c1 - cols.max() <= 5
