"""3D points from stripe pixels (paper §6.1): the camera ray of each undistorted pixel intersected
with the laser plane A·x + B·y + C·z + 1 = 0 (camera frame, metres), then moved to the truck frame
by the IR camera's mount.

The paper writes the camera model as two plane equations per pixel (the pixel's ray is their
intersection) and solves them with the laser plane: three linear equations in x, y, z. With the
normalised undistorted coordinates (x', y') the ray is s·(x', y', 1) and the solution is closed form,
s = −1 / (A·x' + B·y' + C), valid when s > 0 (in front of the camera).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forkpilot.errors import InputError
from forkpilot.vehicle.mounts import laser_plane_truck, rotation_camera2truck, transform_camera2truck
from forkpilot.vehicle.spec import CameraMount, VehicleSpec


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics [px] with OpenCV distortion coefficients (k1, k2, p1, p2[, k3...])."""

    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = ()
    image_size: tuple[int, int] = (0, 0)  # width, height [px]

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_array(self) -> np.ndarray:
        d = np.zeros(max(5, len(self.dist)))
        d[: len(self.dist)] = self.dist
        return d

    @property
    def distorted(self) -> bool:
        return any(abs(c) > 0 for c in self.dist)

    @classmethod
    def from_mount(cls, mount: CameraMount) -> "CameraModel":
        return cls(mount.fx, mount.fy, mount.cx, mount.cy, (), (mount.width, mount.height))


def normalized_coords(camera: CameraModel, uv: np.ndarray) -> np.ndarray:
    """Undistorted normalised image coordinates (N, 2) of pixels (N, 2)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if not camera.distorted:
        return np.stack([(uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy], axis=1)
    import cv2

    if uv.shape[0] == 0:
        return np.zeros((0, 2))
    # iterative solver: the default 5 iterations leave ~0.1 px at the corners of strong distortion
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    out = cv2.undistortPoints(uv.reshape(-1, 1, 2), camera.matrix, camera.dist_array, None, None, None, crit)
    return out.reshape(-1, 2)


def check_plane(plane: np.ndarray) -> np.ndarray:
    p = np.asarray(plane, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)) or not np.any(p != 0):
        raise InputError(f"a laser plane is three finite numbers [A, B, C] of Ax + By + Cz + 1 = 0, not all zero; got {plane!r}")
    return p


def triangulate(camera: CameraModel, plane: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Camera-frame points (N, 3) [m] where the rays of pixels ``uv`` meet the laser plane
    ``[A, B, C]``; rows are NaN where the ray is parallel to the plane or meets it behind the camera."""
    return triangulate_checked(camera, check_plane(plane), uv)


def triangulate_checked(camera: CameraModel, abc: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """:func:`triangulate` with a plane already through :func:`check_plane` (a node checks its
    plane once, not every frame)."""
    xy = normalized_coords(camera, uv)
    den = abc[0] * xy[:, 0] + abc[1] * xy[:, 1] + abc[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -1.0 / den
    s = np.where(np.isfinite(s) & (s > 0), s, np.nan)
    return np.stack([s * xy[:, 0], s * xy[:, 1], s], axis=1)


def plane_from_normal_offset(n: np.ndarray, d: float) -> np.ndarray:
    """[A, B, C] of A·x + B·y + C·z + 1 = 0 from n·X + d = 0; refused when the plane passes
    through the origin (the paper's form cannot hold it, and a camera in its own laser plane sees
    the stripe as a single line whatever the depth)."""
    n = np.asarray(n, dtype=np.float64)
    if abs(d) < 1e-9 * max(1.0, float(np.linalg.norm(n))):
        raise InputError("the laser plane passes through the camera centre: depth cannot be triangulated")
    return n / d


def plane_normal_offset(plane: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit normal n and offset d (n·X + d = 0, d > 0 is the distance of the origin)."""
    abc = check_plane(plane)
    k = float(np.linalg.norm(abc))
    return abc / k, 1.0 / k


def plane_camera_from_spec(spec: VehicleSpec) -> np.ndarray:
    """The laser plane of the spec's mounts in the IR camera frame, [A, B, C] of
    A·x + B·y + C·z + 1 = 0 [1/m]: the plane the simulator renders, in the paper's form."""
    n_t, d_t = laser_plane_truck(spec.sensors.laser)
    mount = spec.sensors.ir_camera
    r = rotation_camera2truck(mount)
    t = np.array([mount.x_m, mount.y_m, mount.z_m])
    # n_t·(R X_c + t) + d_t = 0  ->  (Rᵀ n_t)·X_c + (n_t·t + d_t) = 0
    return plane_from_normal_offset(r.T @ n_t, float(n_t @ t + d_t))


def camera_to_truck(mount: CameraMount, points_camera: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points to the truck frame by the mount extrinsics."""
    return apply_transform(transform_camera2truck(mount), points_camera)


def apply_transform(t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) points through the 4x4 rigid transform ``t`` (a node with a fixed mount builds it once)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p @ t[:3, :3].T + t[:3, 3]
