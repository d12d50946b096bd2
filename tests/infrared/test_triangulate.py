"""Triangulation: ray ∩ laser plane, the spec's plane in the paper's form, and the 3D error targets."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.errors import InputError
from forkpilot.infrared.config import default_config
from forkpilot.infrared.stripe import extract_stripe
from forkpilot.infrared.triangulate import (
    CameraModel,
    camera_to_truck,
    plane_camera_from_spec,
    plane_from_normal_offset,
    plane_normal_offset,
    triangulate,
)
from forkpilot.vehicle.mounts import laser_plane_truck, project_truck_points, transform_camera2truck
from forkpilot.vehicle.spec import default_spec
from forkpilot.infrared.synthetic import gaussian_stripe_image, project, wall_stripe_truth

SPEC = default_spec()
CAM = CameraModel.from_mount(SPEC.sensors.ir_camera)


def test_spec_plane_holds_the_truck_frame_laser_plane(rng):
    n_t, d_t = laser_plane_truck(SPEC.sensors.laser)
    # points of the truck-frame laser plane, moved into the camera frame independently (4x4 inverse)
    a = np.cross(n_t, [0.0, 1.0, 0.0])
    b = np.array([0.0, 1.0, 0.0])
    base = -d_t * n_t
    pts_t = base + rng.uniform(-3, 3, (50, 1)) * a + rng.uniform(-2, 2, (50, 1)) * b
    t_c2t = transform_camera2truck(SPEC.sensors.ir_camera)
    t_t2c = np.linalg.inv(t_c2t)
    pts_c = pts_t @ t_t2c[:3, :3].T + t_t2c[:3, 3]
    abc = plane_camera_from_spec(SPEC)
    np.testing.assert_allclose(pts_c @ abc + 1.0, 0.0, atol=1e-12)


def test_flat_ground_stripe_lands_where_the_plane_meets_the_ground():
    n_t, d_t = laser_plane_truck(SPEC.sensors.laser)
    x_ground = -d_t / n_t[0]  # z = 0, y free: closed form of the plane's trace on the ground
    ys = np.linspace(-1.0, 1.0, 21)
    pts = np.stack([np.full_like(ys, x_ground), ys, np.zeros_like(ys)], axis=1)
    uv, depth = project_truck_points(SPEC.sensors.ir_camera, pts)
    assert np.all(depth > 0)
    back = camera_to_truck(SPEC.sensors.ir_camera, triangulate(CAM, plane_camera_from_spec(SPEC), uv))
    np.testing.assert_allclose(back, pts, atol=1e-9)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    u=st.floats(5, 635), v=st.floats(5, 475), k1=st.floats(-0.3, 0.1), p1=st.floats(-0.002, 0.002)
)
def test_round_trip_through_distortion(u, v, k1, p1):
    import cv2

    cam = CameraModel(520.0, 530.0, 318.0, 244.0, (k1, 0.05, p1, -0.001, 0.0), (640, 480))
    plane = plane_from_normal_offset(np.array([0.0, -0.8, -0.6]), 0.3)
    # a point on the plane along the undistorted ray of (u, v), projected with OpenCV's own model
    x = ((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy)
    ray = np.array([x[0], x[1], 1.0])
    s = -1.0 / (plane @ ray)
    if s <= 0 or s > 50:
        return
    p = s * ray
    uv, _ = cv2.projectPoints(p.reshape(1, 3), np.zeros(3), np.zeros(3), cam.matrix, cam.dist_array)
    back = triangulate(cam, plane, uv.reshape(1, 2))[0]
    np.testing.assert_allclose(back, p, rtol=1e-6, atol=1e-7)


def test_plane_behind_camera_gives_nan():
    plane = plane_from_normal_offset(np.array([0.0, 0.0, 1.0]), 1.0)  # z = -1: behind the camera
    out = triangulate(CAM, plane, np.array([[320.0, 240.0]]))
    assert np.all(np.isnan(out))


def test_normal_offset_round_trip_and_bad_planes():
    n = np.array([0.3, -0.4, 0.866])
    n /= np.linalg.norm(n)
    n2, d2 = plane_normal_offset(plane_from_normal_offset(n, 0.25))
    np.testing.assert_allclose(n2, n, atol=1e-12)
    assert d2 == pytest.approx(0.25)
    with pytest.raises(InputError, match="camera centre"):
        plane_from_normal_offset(n, 0.0)
    with pytest.raises(InputError):
        triangulate(CAM, [0.0, 0.0, 0.0], np.zeros((1, 2)))


def _rig_error(cam, plane, wall_range_m, rng, noise=2.0):
    """3D error [m] of stripe points on a fronto-parallel wall at ``wall_range_m``: synthetic
    image from the exact stripe, extraction, triangulation, against the exact intersection."""
    wall_n, wall_d = np.array([0.0, 0.0, 1.0]), -wall_range_m
    cols = np.arange(cam.image_size[0])
    truth = wall_stripe_truth(cam, plane, wall_n, wall_d, cols)
    rows = project(cam, truth)[:, 1]
    inside = (rows > 20) & (rows < cam.image_size[1] - 20)
    assert inside.sum() > 300
    img = gaussian_stripe_image(rows, cam.image_size[1], 1.5, 120.0, 15.0, noise, rng)
    s = extract_stripe(img, default_config().stripe)
    s_ok = inside[s.along]
    pts = triangulate(cam, plane, s.uv[s_ok])
    err = np.linalg.norm(pts - truth[s.along[s_ok]], axis=1)
    return err


def test_3d_error_at_one_metre_on_the_spec_rig(rng):
    # the spec's camera and laser, a wall 1 m in front of the camera along its optical axis
    err = _rig_error(CAM, plane_camera_from_spec(SPEC), 1.0, rng)
    assert np.sqrt(np.mean(err**2)) <= 1e-3


@pytest.mark.parametrize("range_m", [1.0, 2.0, 3.0, 4.0])
def test_3d_error_within_one_percent_to_four_metres(range_m, rng):
    # a bench rig: the emitter 0.2 m below the camera, its plane crossing the optical axis at 2.5 m
    cam = CameraModel(600.0, 600.0, 320.0, 240.0, (), (640, 480))
    origin = np.array([0.0, 0.2, 0.0])
    d1 = np.array([1.0, 0.0, 0.0])
    d2 = np.array([0.0, -0.2, 2.5])
    n = np.cross(d1, d2)
    n /= np.linalg.norm(n)
    plane = plane_from_normal_offset(n, float(-n @ origin))
    err = _rig_error(cam, plane, range_m, rng)
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms <= 0.01 * range_m
    if range_m == 1.0:
        assert rms <= 1e-3
