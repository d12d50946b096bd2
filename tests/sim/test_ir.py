"""The laser stripe against the plane equation; occlusion by an obstacle."""

from __future__ import annotations

import math

import numpy as np
from sim_helpers import quiet_config, straight_scenario

from forkpilot.bus.schema import Pose2D
from forkpilot.sim.ir import IrCamera
from forkpilot.sim.world import World
from forkpilot.vehicle.mounts import laser_plane_truck, project_truck_points
from forkpilot.vehicle.spec import default_spec


def plane_ground_rows(spec, cols):
    """Rows where the laser plane n·X + d = 0 meets the ground z = 0, for image columns: the
    line x = -d / n_x in the truck frame (n_y = 0), projected."""
    n, d = laser_plane_truck(spec.sensors.laser)
    x0 = -d / n[0]
    y = np.linspace(-6, 6, 20001)
    uv, z = project_truck_points(spec.sensors.ir_camera, np.stack([np.full_like(y, x0), y, np.zeros_like(y)], 1))
    order = np.argsort(uv[:, 0])
    return np.interp(cols, uv[order, 0], uv[order, 1]), x0


def column_centroids(img, half=6):
    f = img.astype(float)
    peak = f.argmax(axis=0)
    rows = np.arange(f.shape[0])[:, None]
    win = np.abs(rows - peak[None, :]) <= half
    w = np.where(win, f, 0.0)
    return (w * rows).sum(0) / np.maximum(w.sum(0), 1e-9), f.max(axis=0)


def test_stripe_on_flat_ground_lies_where_the_plane_says():
    spec = default_spec()
    world = World(straight_scenario(), quiet_config())
    cam = IrCamera(world, spec)
    img, st = cam.render(Pose2D(0.0, 0.0, 0.0), 0.0, np.random.default_rng(1), truth=True)
    cols = np.arange(img.shape[1])
    expected, x0 = plane_ground_rows(spec, cols)
    # the true stripe (ground truth) is the projected line
    assert np.max(np.abs(st["rows"] - np.interp(st["cols"], cols, expected))) < 1e-3
    assert np.allclose(st["col_points"][:, 0], x0, atol=1e-9) and np.allclose(st["col_points"][:, 2], 0.0, atol=1e-9)
    # the rendered stripe: intensity centroid per column
    cen, peak = column_centroids(img, half=int(4 * st["col_sigma"].max()) + 2)
    lit = peak > 20
    assert lit.sum() > 500  # the fan covers the image width
    assert np.max(np.abs(cen[lit] - expected[lit])) < 0.1


def test_stripe_with_noise_speckle_and_sunlight_stays_within_a_third_of_a_pixel():
    spec = default_spec()
    world = World(straight_scenario(), quiet_config(ir={"noise_std": 2.0, "sun_gain": 60.0, "speckle_looks": 6.0}))
    img = IrCamera(world, spec).render(Pose2D(0.0, 0.0, 0.0), 0.0, np.random.default_rng(2))
    cols = np.arange(img.shape[1])
    expected, _ = plane_ground_rows(spec, cols)
    cen, peak = column_centroids(img, half=3)
    lit = peak > 60
    assert lit.sum() > 300
    assert np.median(np.abs(cen[lit] - expected[lit])) < 0.33


def test_box_occludes_the_laser_and_carries_the_stripe():
    spec = default_spec()
    n, d = laser_plane_truck(spec.sensors.laser)
    x_ground = -d / n[0]  # ~4.4 m ahead of P
    # a box whose front face stands 1 m before the ground stripe: the plane cuts its face at
    # z = -(d + n_x x_face) / n_z
    x_face = x_ground - 1.0
    sc = straight_scenario(obstacles=[{"kind": "box", "at": {"x_m": x_face + 0.3, "y_m": 0.0}, "length_m": 0.6, "width_m": 1.0, "height_m": 1.0}])
    world = World(sc, quiet_config())
    img, st = IrCamera(world, spec).render(Pose2D(0.0, 0.0, 0.0), 0.0, np.random.default_rng(3), truth=True)
    pts = st["col_points"]
    on_box = np.abs(pts[:, 1]) < 0.5 - 1e-6
    z_face = -(d + n[0] * x_face) / n[2]
    assert on_box.sum() > 20
    assert np.allclose(pts[on_box, 0], x_face, atol=1e-6)
    assert np.allclose(pts[on_box, 2], z_face, atol=1e-6)
    # no stripe on the ground behind the box (laser shadow): no ground point within |y| < 0.4
    ground = np.abs(pts[:, 2]) < 1e-9
    assert not np.any(ground & (np.abs(pts[:, 1]) < 0.4))
    # the box's stripe is above the ground stripe in the image (nearer and higher)
    cols = np.arange(img.shape[1])
    expected, _ = plane_ground_rows(spec, cols)
    box_cols = st["cols"][on_box]
    assert np.all(st["rows"][on_box] > np.interp(box_cols, cols, expected))


def test_stripe_width_grows_when_the_sheet_is_thicker():
    spec = default_spec()
    pose = Pose2D(0.0, 0.0, 0.0)
    thin = IrCamera(World(straight_scenario(), quiet_config(ir={"sheet_sigma_m": 0.002})), spec).stripe(pose, 0.0)
    thick = IrCamera(World(straight_scenario(), quiet_config(ir={"sheet_sigma_m": 0.02})), spec).stripe(pose, 0.0)
    # on the ground the footprint is thickness / sin(angle between sheet and ground): ~ linear
    r = np.median(thick["col_sigma"]) / np.median(thin["col_sigma"])
    assert 4.0 < r < 10.5
    assert math.isclose(np.median(thin["rows"]), np.median(thick["rows"]), abs_tol=1e-9)
