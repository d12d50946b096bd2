"""The verge on the ground: from the image curve x = a·y² + b·y + c (320x240 working image) to the
truck frame (origin P, x forward, y left) through the camera mount, assuming flat ground z = 0.

Interpretation: the curve is sampled densely from just below the horizon to twice the image height
(the model extrapolated below the image reaches the nearer look-ahead distances), each sample is
back-projected with :func:`forkpilot.vehicle.mounts.pixel_to_ground`, and the ground polyline is
interpolated at truck-frame x = look-ahead: lateral offset y [m] (left positive) and heading
atan2(dy, dx) [rad] relative to the truck's x axis. A distance the polyline does not reach is NaN.
"""

from __future__ import annotations

import numpy as np

from forkpilot.vehicle.mounts import horizon_row, pixel_to_ground
from forkpilot.vehicle.spec import CameraMount
from forkpilot.vision.pipeline import HEIGHT, WIDTH


def working_mount(mount: CameraMount) -> CameraMount:
    """The mount with intrinsics rescaled to the 320x240 working image."""
    if (mount.width, mount.height) == (WIDTH, HEIGHT):
        return mount
    sx, sy = WIDTH / mount.width, HEIGHT / mount.height
    return mount.model_copy(update={"width": WIDTH, "height": HEIGHT, "fx": mount.fx * sx, "fy": mount.fy * sy, "cx": mount.cx * sx, "cy": mount.cy * sy})


def verge_polyline(coeffs: tuple[float, float, float], mount: CameraMount, step_px: float = 1.0) -> np.ndarray:
    """Ground points (N, 2) [m] of the verge, ordered by decreasing distance ahead."""
    m = working_mount(mount)
    y0 = max(horizon_row(m) + 2.0, 0.0)
    ys = np.arange(np.ceil(y0), 2 * HEIGHT, step_px)
    a, b, c = coeffs
    xs = a * ys * ys + b * ys + c
    g = pixel_to_ground(m, np.stack([xs, ys], axis=1))
    return g[np.isfinite(g).all(axis=1)]


def lateral_heading(
    coeffs: tuple[float, float, float], mount: CameraMount, lookahead_m: tuple[float, ...], polyline: np.ndarray | None = None
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(lateral_m, heading_rad) of the verge at each truck-frame look-ahead distance x [m].
    ``polyline``: ``verge_polyline(coeffs, mount)`` when the caller already has it (the node asks
    four questions of one verge a frame; each distance is read off the same polyline)."""
    g = verge_polyline(coeffs, mount) if polyline is None else polyline
    lat, head = [], []
    if len(g) < 2:
        return tuple(float("nan") for _ in lookahead_m), tuple(float("nan") for _ in lookahead_m)
    order = np.argsort(g[:, 0])
    gx, gy = g[order, 0], g[order, 1]
    keep = np.concatenate([[True], np.diff(gx) > 1e-9])
    gx, gy = gx[keep], gy[keep]
    for d in lookahead_m:
        if len(gx) < 2 or d < gx[0] or d > gx[-1]:
            lat.append(float("nan"))
            head.append(float("nan"))
            continue
        k = int(np.clip(np.searchsorted(gx, d), 1, len(gx) - 1))
        t = (d - gx[k - 1]) / (gx[k] - gx[k - 1])
        lat.append(float(gy[k - 1] + t * (gy[k] - gy[k - 1])))
        head.append(float(np.arctan2(gy[k] - gy[k - 1], gx[k] - gx[k - 1])))
    return tuple(lat), tuple(head)


def pursuit_curvature(goal_x_m: float, goal_y_m: float) -> float:
    """Pure-pursuit curvature [1/m] of the circle through P, tangent to the truck's x axis, that
    reaches the goal point (truck frame): κ = 2·y / (x² + y²)."""
    d2 = goal_x_m * goal_x_m + goal_y_m * goal_y_m
    return 2.0 * goal_y_m / d2 if d2 > 0 else 0.0
