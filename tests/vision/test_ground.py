"""Ground-plane conversion against closed forms: straight verges projected through the mount."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vehicle.mounts import project_truck_points
from forkpilot.vehicle.spec import default_spec
from forkpilot.vision.ground import lateral_heading, pursuit_curvature, working_mount

MOUNT = default_spec().sensors.camera


def _image_line(y0, psi, mount=MOUNT):
    """Fit x(y) through the image of the ground line y = y0 + x·tan ψ (a line stays a line)."""
    xs = np.linspace(3.0, 12.0, 60)
    pts = np.stack([xs, y0 + math.tan(psi) * xs, np.zeros_like(xs)], axis=1)
    uv, z = project_truck_points(working_mount(mount), pts)
    assert (z > 0).all()
    return tuple(np.polyfit(uv[:, 1], uv[:, 0], 2))


@settings(max_examples=40, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-0.4, 0.4))
def test_straight_verge_lateral_and_heading(y0, psi):
    coeffs = _image_line(y0, psi)
    assert abs(coeffs[0]) < 1e-9  # the image of a ground line is a line
    d = (4.0, 6.0, 8.0)
    lat, head = lateral_heading(coeffs, MOUNT, d)
    assert np.allclose(lat, [y0 + math.tan(psi) * x for x in d], atol=1e-6)
    assert np.allclose(head, psi, atol=1e-6)


def test_mount_of_another_resolution_is_rescaled():
    big = MOUNT.model_copy(update={"width": 640, "height": 480, "fx": 2 * MOUNT.fx, "fy": 2 * MOUNT.fy, "cx": 2 * MOUNT.cx, "cy": 2 * MOUNT.cy})
    coeffs = _image_line(-1.2, 0.05)
    assert np.allclose(lateral_heading(coeffs, big, (5.0,))[0], lateral_heading(coeffs, MOUNT, (5.0,))[0])


def test_lookahead_beyond_the_horizon_is_nan():
    lat, head = lateral_heading(_image_line(-1.0, 0.0), MOUNT, (1000.0,))
    assert math.isnan(lat[0]) and math.isnan(head[0])


def test_pursuit_curvature_reaches_the_goal_on_a_circle():
    for gx, gy in [(5.0, 1.0), (4.0, -0.5), (6.0, 2.5)]:
        k = pursuit_curvature(gx, gy)
        r = 1.0 / k
        # the circle through P tangent to x has its centre at (0, r)
        assert math.isclose(gx**2 + (gy - r) ** 2, r**2, rel_tol=1e-12)
