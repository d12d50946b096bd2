"""Synthetic laser-stripe imagery with exact ground truth, for tests and ``forkpilot ir evaluate``:
a chessboard at a known pose with the laser stripe on it, Gaussian stripes with known centres, and
the IR image of a mounted camera over ground and boxes. Everything is computed per pixel from the
ray geometry, so the truth is exact."""

from __future__ import annotations

import numpy as np
from scipy.special import erf

from forkpilot.infrared.triangulate import CameraModel, normalized_coords


def rodrigues(rvec: np.ndarray) -> np.ndarray:
    import cv2

    r, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))
    return r


def pixel_rays(camera: CameraModel, width: int, height: int, ss: int = 1) -> np.ndarray:
    """Rays (H·ss, W·ss, 3) through sub-pixel sample points (undistorted, z = 1)."""
    off = (np.arange(ss) + 0.5) / ss - 0.5
    u = (np.arange(width)[:, None] + off[None, :]).ravel()
    v = (np.arange(height)[:, None] + off[None, :]).ravel()
    uu, vv = np.meshgrid(u, v)
    xy = normalized_coords(camera, np.stack([uu.ravel(), vv.ravel()], axis=1))
    return np.concatenate([xy, np.ones((len(xy), 1))], axis=1).reshape(len(v), len(u), 3)


def render_board(
    camera: CameraModel,
    rvec: np.ndarray,
    tvec: np.ndarray,
    cols: int,
    rows: int,
    square_m: float,
    laser_plane: np.ndarray | None = None,
    stripe_sigma_px: float = 1.5,
    stripe_amp: float = 200.0,
    ambient: float = 1.0,
    noise: float = 1.0,
    rng: np.random.Generator | None = None,
    ss: int = 2,
) -> np.ndarray:
    """uint8 grey image of a chessboard with ``cols`` x ``rows`` inner corners (origin at the first
    inner corner, OpenCV's object points), a white margin of one square, on a mid-grey background;
    with ``laser_plane`` [A, B, C] the stripe where the plane meets the board is added."""
    w, h = camera.image_size
    r = rodrigues(rvec)
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    n = r[:, 2]
    rays = pixel_rays(camera, w, h, ss)
    s = (n @ t) / (rays @ n)
    pts = rays * s[..., None]
    local = (pts - t) @ r  # board coordinates
    bx, by = local[..., 0] / square_m, local[..., 1] / square_m
    on_squares = (bx > -1) & (bx < cols) & (by > -1) & (by < rows)
    on_board = (bx > -2) & (bx < cols + 1) & (by > -2) & (by < rows + 1) & (s > 0)
    parity = (np.floor(bx).astype(int) + np.floor(by).astype(int)) % 2 == 0
    val = np.where(on_board, 230.0, 110.0)
    val = np.where(on_squares & parity, 25.0, val)
    img = val.reshape(h, ss, w, ss).mean(axis=(1, 3)) * ambient
    if laser_plane is not None:
        img = img + stripe_on_points(pts[ss // 2 :: ss, ss // 2 :: ss], laser_plane, stripe_sigma_px, stripe_amp, on_board[ss // 2 :: ss, ss // 2 :: ss])
    if rng is not None and noise > 0:
        img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def stripe_on_points(pts: np.ndarray, plane: np.ndarray, sigma_px: float, amp: float, mask: np.ndarray) -> np.ndarray:
    """Stripe intensity per pixel from the hit points (H, W, 3): a Gaussian of the pixel distance to
    where the laser plane meets the surface (metric distance over its image gradient)."""
    abc = np.asarray(plane, dtype=np.float64)
    k = np.linalg.norm(abc)
    d = (pts @ abc + 1.0) / k
    gy, gx = np.gradient(d)
    g = np.hypot(gx, gy)
    with np.errstate(divide="ignore", invalid="ignore"):
        dpx = d / g
    out = amp * np.exp(-0.5 * (dpx / sigma_px) ** 2)
    return np.where(mask & np.isfinite(out), out, 0.0)


def gaussian_stripe_image(
    centre_rows: np.ndarray,
    height: int,
    sigma_px: float,
    amp: float,
    background: float,
    noise: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """uint8 image (height, len(centre_rows)): one pixel-integrated Gaussian stripe per column at
    the given sub-pixel rows, background, Gaussian noise, 8-bit quantisation."""
    v = np.arange(height, dtype=np.float64)[:, None]
    c = np.asarray(centre_rows, dtype=np.float64)[None, :]
    a = (v + 0.5 - c) / (np.sqrt(2.0) * sigma_px)
    b = (v - 0.5 - c) / (np.sqrt(2.0) * sigma_px)
    prof = 0.5 * (erf(a) - erf(b)) * np.sqrt(2.0 * np.pi) * sigma_px  # peak ~1 for a wide stripe
    img = background + amp * prof + rng.normal(0.0, noise, (height, c.shape[1]))
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def wall_stripe_truth(camera: CameraModel, plane: np.ndarray, wall_n: np.ndarray, wall_d: float, cols: np.ndarray) -> np.ndarray:
    """Exact 3D points (len(cols), 3), camera frame, where the laser plane, the wall n·X + d = 0 and
    the plane of image column u (through the camera centre) meet."""
    out = np.empty((len(cols), 3))
    for i, u in enumerate(cols):
        m = np.array([np.asarray(plane, dtype=np.float64), wall_n, [camera.fx, 0.0, -(u - camera.cx)]])
        rhs = np.array([-1.0, -wall_d, 0.0])
        out[i] = np.linalg.solve(m, rhs)
    return out


def project(camera: CameraModel, pts: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of camera-frame points (no distortion)."""
    return np.stack([camera.fx * pts[:, 0] / pts[:, 2] + camera.cx, camera.fy * pts[:, 1] / pts[:, 2] + camera.cy], axis=1)


def render_scene_truck(mount, plane_truck: tuple[np.ndarray, float], boxes: list[tuple[float, float, float, float, float]], sigma_px: float = 1.5, amp: float = 180.0, background: float = 8.0, noise: float = 1.5, rng: np.random.Generator | None = None) -> np.ndarray:
    """IR image (uint8) of the spec camera ``mount`` over flat ground z = 0 and boxes
    (xmin, ymin, xmax, ymax, height) in the truck frame, lit by the laser plane (n, d) (truck frame)."""
    from forkpilot.vehicle.mounts import pixel_rays_truck

    w, h = mount.width, mount.height
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = pixel_rays_truck(mount, np.stack([uu.ravel(), vv.ravel()], axis=1))
    o = np.array([mount.x_m, mount.y_m, mount.z_m])
    with np.errstate(divide="ignore", invalid="ignore"):
        t_best = np.where(rays[:, 2] < -1e-9, -o[2] / rays[:, 2], np.inf)
        for xmin, ymin, xmax, ymax, top in boxes:
            lo = np.array([xmin, ymin, 0.0])
            hi = np.array([xmax, ymax, top])
            t1 = (lo - o) / rays
            t2 = (hi - o) / rays
            tn = np.nanmax(np.minimum(t1, t2), axis=1)
            tf = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (tn <= tf) & (tf > 0) & (tn > 0)
            t_best = np.where(hit & (tn < t_best), tn, t_best)
    pts = o + rays * np.where(np.isfinite(t_best), t_best, np.nan)[:, None]
    n, d = plane_truck
    dist = (pts @ n + d).reshape(h, w)
    gy, gx = np.gradient(dist)
    g = np.hypot(gx, gy)
    with np.errstate(divide="ignore", invalid="ignore"):
        dpx = dist / g
        stripe = amp * np.exp(-0.5 * (dpx / sigma_px) ** 2)
    # a depth edge makes the gradient huge and d/g tiny: no stripe across a discontinuity
    stripe = np.where(np.isfinite(stripe) & (g < 0.05), stripe, 0.0)
    img = background + stripe
    if rng is not None:
        img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def render_circles(
    camera: CameraModel,
    rvec: np.ndarray,
    tvec: np.ndarray,
    cols: int,
    rows: int,
    spacing_m: float,
    radius_m: float,
    noise: float = 1.0,
    rng: np.random.Generator | None = None,
    ss: int = 2,
) -> np.ndarray:
    """uint8 grey image of a symmetric grid of dark circles (centres at OpenCV's object points,
    ``spacing_m`` apart) on a white board with a margin of one spacing, on a mid-grey background."""
    w, h = camera.image_size
    r = rodrigues(rvec)
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    n = r[:, 2]
    rays = pixel_rays(camera, w, h, ss)
    s = (n @ t) / (rays @ n)
    local = (rays * s[..., None] - t) @ r
    bx, by = local[..., 0] / spacing_m, local[..., 1] / spacing_m
    on_board = (bx > -1) & (bx < cols) & (by > -1) & (by < rows) & (s > 0)
    gx = np.clip(np.round(bx), 0, cols - 1)
    gy = np.clip(np.round(by), 0, rows - 1)
    in_circle = np.hypot(bx - gx, by - gy) * spacing_m < radius_m
    val = np.where(on_board, 230.0, 110.0)
    val = np.where(on_board & in_circle, 25.0, val)
    img = val.reshape(h, ss, w, ss).mean(axis=(1, 3))
    if rng is not None and noise > 0:
        img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)
