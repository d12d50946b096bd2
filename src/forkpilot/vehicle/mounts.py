"""Sensor mounts: transforms between the truck frame and a mounted pinhole camera.

Frames: truck (origin P, x forward, y left, z up); camera (OpenCV: x right, y down, z along the
optical axis). ``pitch_rad`` tilts the optical axis down (positive), ``yaw_rad`` turns it left.
Shared by the simulator (which renders through it) and the perception rooms (which invert it).
"""

from __future__ import annotations

import numpy as np

from forkpilot.vehicle.spec import CameraMount

# camera axes expressed in the truck frame at zero pitch and yaw: columns = cam x, cam y, cam z
_CAM_AXES_IN_TRUCK = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rotation_camera2truck(mount: CameraMount) -> np.ndarray:
    """3x3 rotation taking camera-frame vectors to the truck frame."""
    cp, sp = np.cos(mount.pitch_rad), np.sin(mount.pitch_rad)
    cy, sy = np.cos(mount.yaw_rad), np.sin(mount.yaw_rad)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ _CAM_AXES_IN_TRUCK


def transform_camera2truck(mount: CameraMount) -> np.ndarray:
    """4x4 homogeneous transform camera -> truck."""
    t = np.eye(4)
    t[:3, :3] = rotation_camera2truck(mount)
    t[:3, 3] = (mount.x_m, mount.y_m, mount.z_m)
    return t


def intrinsic_matrix(mount: CameraMount) -> np.ndarray:
    return np.array([[mount.fx, 0.0, mount.cx], [0.0, mount.fy, mount.cy], [0.0, 0.0, 1.0]])


def project_truck_points(mount: CameraMount, points_truck: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) truck-frame points to pixels (N, 2) [u, v]; also returns depth z_cam (N,)
    (points with z_cam <= 0 are behind the camera and their pixels meaningless)."""
    pts = np.atleast_2d(np.asarray(points_truck, dtype=float))
    r = rotation_camera2truck(mount)
    pc = (pts - np.array([mount.x_m, mount.y_m, mount.z_m])) @ r  # = R^T (p - t)
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = mount.fx * pc[:, 0] / z + mount.cx
        v = mount.fy * pc[:, 1] / z + mount.cy
    return np.stack([u, v], axis=1), z


def pixel_rays_truck(mount: CameraMount, uv: np.ndarray) -> np.ndarray:
    """Unit ray directions (N, 3) in the truck frame through pixels (N, 2) (no distortion)."""
    uv = np.atleast_2d(np.asarray(uv, dtype=float))
    d = np.stack([(uv[:, 0] - mount.cx) / mount.fx, (uv[:, 1] - mount.cy) / mount.fy, np.ones(len(uv))], axis=1)
    d = d @ rotation_camera2truck(mount).T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def pixel_to_ground(mount: CameraMount, uv: np.ndarray) -> np.ndarray:
    """Intersect pixel rays with the ground plane z = 0: (N, 2) truck-frame x, y [m]; NaN for pixels
    at or above the horizon."""
    rays = pixel_rays_truck(mount, uv)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -mount.z_m / rays[:, 2]
    s = np.where(rays[:, 2] < -1e-9, s, np.nan)
    return np.stack([mount.x_m + s * rays[:, 0], mount.y_m + s * rays[:, 1]], axis=1)


def horizon_row(mount: CameraMount) -> float:
    """Image row of the horizon for zero yaw/roll: v = cy - fy·tan(pitch)."""
    return mount.cy - mount.fy * np.tan(mount.pitch_rad)


def laser_plane_truck(laser) -> tuple[np.ndarray, float]:
    """The laser plane in the truck frame as (unit normal n, offset d) with n·X + d = 0.

    The emitter fans its beam in the plane that holds the truck's lateral axis y and the forward
    direction tilted down by ``pitch_rad``: f = (cos p, 0, −sin p), so n = (sin p, 0, cos p)."""
    p = laser.pitch_rad
    n = np.array([np.sin(p), 0.0, np.cos(p)])
    origin = np.array([laser.x_m, laser.y_m, laser.z_m])
    return n, float(-n @ origin)
