"""The held verge moved with the truck's odometry between frames.

While the verge is out of view (held beyond the image border) the tracker reports a prediction.
Without odometry that prediction is fixed in the truck frame, which is right only while the truck
drives the bend exactly as the held verge implies; a truck that turns less (or more) sees the same
held verge and is never told. With odometry the prediction is kept consistent with the motion.

Interpretation (motion model): the held verge is taken to continue as it was seen when the hold
began. An *ideal follower* drives, from that moment, the circle the vision node then proposed: the
pure-pursuit circle through P, tangent to the truck, that meets the path ``offset_m`` inside the held
verge at ``pursuit_lookahead_m`` (for a truck on a circular path, that path's own curvature).
Relative to that follower the verge does not move. Between two frames the truck moved by the
odometry's relative pose ``delta_actual`` (old truck frame) while the follower would have moved
along its arc by the same distance, ``delta_ideal``; a ground point of the held verge, fixed to the
follower, is therefore at ``delta_actual⁻¹ ∘ delta_ideal (p)`` in the new truck frame. When the
truck drives the proposed circle the two moves agree and the prediction is unchanged (the
behaviour without odometry, right on a steady bend); when the truck turns less (or more) the
prediction turns with the truck, towards the bend (or out of it).

The ground-plane curvature of the held verge itself (the circle through its points at 4, 6 and
8 m) was tried as the follower's curvature and not kept: at the start of a hold the fitted quadratic
is bent by the rows held beyond the border, and it gave R 4-8 m for verges of R 9-13 m, so the
prediction turned too far into the bend (random:16, random:43: 0.8-1.2 m at 4 m ahead within
5 m of travel, docs/vision.md).
"""

from __future__ import annotations

import math

import numpy as np

from forkpilot.bus.schema import Pose2D
from forkpilot.vehicle.mounts import pixel_to_ground, project_truck_points
from forkpilot.vehicle.odometry import arc_step
from forkpilot.vehicle.spec import CameraMount
from forkpilot.vision.ground import working_mount


def relative_pose(p0: Pose2D, p1: Pose2D) -> tuple[float, float, float]:
    """Pose p1 in the frame of p0: (x forward, y left, Δθ)."""
    dx, dy = p1.x_m - p0.x_m, p1.y_m - p0.y_m
    c, s = math.cos(p0.theta_rad), math.sin(p0.theta_rad)
    dth = math.remainder(p1.theta_rad - p0.theta_rad, math.tau)
    return c * dx + s * dy, -s * dx + c * dy, dth


def arc_pose(kappa_1pm: float, ds_m: float) -> tuple[float, float, float]:
    """Pose reached from the origin along a circle of curvature kappa (left positive) after ds:
    the dead reckoning's exact arc step."""
    return arc_step(0.0, 0.0, 0.0, ds_m, kappa_1pm * ds_m)


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """The pose b given in frame a, expressed in a's parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]


def invert(a: tuple[float, float, float]) -> tuple[float, float, float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    return -(c * a[0] + s * a[1]), s * a[0] - c * a[1], -a[2]


def apply(a: tuple[float, float, float], pts: np.ndarray) -> np.ndarray:
    """(N, 2) points given in frame a, expressed in a's parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.stack([a[0] + c * pts[:, 0] - s * pts[:, 1], a[1] + s * pts[:, 0] + c * pts[:, 1]], axis=1)


def held_warp(mount: CameraMount, delta_actual: tuple[float, float, float], kappa_path_1pm: float, ds_m: float):
    """The map of 320x240 image points of the held verge from the previous truck frame to the
    current one (module docstring); points that leave the ground or fall behind the camera are
    NaN."""
    m = working_mount(mount)
    move = compose(invert(delta_actual), arc_pose(kappa_path_1pm, ds_m))

    def warp(uv: np.ndarray) -> np.ndarray:
        g = pixel_to_ground(m, uv)
        g2 = apply(move, g)
        pts = np.concatenate([g2, np.zeros((len(g2), 1))], axis=1)
        px, z = project_truck_points(m, pts)
        px[~(z > 0) | ~np.isfinite(g).all(axis=1)] = np.nan
        return px

    return warp
