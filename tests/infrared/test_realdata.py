"""Real images (../shared/data, skipped when absent): OpenCV's chessboard samples against their
published intrinsics, and a real green laser stripe over a chessboard."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from forkpilot.infrared.calibration import BoardSpec, best_stripe, calibrate_camera, calibrate_laser, find_board, load_camera, read_image
from forkpilot.infrared.config import default_config

pytestmark = pytest.mark.realdata
CFG = default_config()


def _images(folder: Path, pattern: str):
    files = sorted(folder.glob(pattern))
    assert files, f"no {pattern} in {folder}"
    return [(f.name, read_image(f)) for f in files]


def test_opencv_chessboard_reproduces_published_intrinsics(shared_data):
    folder = shared_data / "opencv-chessboard"
    ref = load_camera(folder / "left_intrinsics.yml")  # OpenCV's own result, read as a camera file
    cal = calibrate_camera(_images(folder, "left*.jpg"), BoardSpec.parse("chessboard:9x6:0.025"))
    assert len(cal.images_used) == 13
    assert cal.fx == pytest.approx(ref.fx, rel=5e-3)
    assert cal.fy == pytest.approx(ref.fy, rel=5e-3)
    assert cal.cx == pytest.approx(ref.cx, abs=3.0)
    assert cal.cy == pytest.approx(ref.cy, abs=3.0)
    assert cal.rms_px <= 0.45


def _stripe_reference_ok(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Second method, per point: on the green-excess image smoothed across the stripe, is the
    point within 1.5 px of a local maximum that stands out of its row?"""
    a = img.astype(np.float64)
    ex = np.maximum(a[..., 1] - 0.5 * (a[..., 0] + a[..., 2]), 0.0)
    ex = (np.roll(ex, 1, axis=1) + ex + np.roll(ex, -1, axis=1)) / 3.0
    ok = np.zeros(len(uv), dtype=bool)
    for i, (u, v) in enumerate(uv):
        r = int(round(v))
        c = int(round(u))
        lo, hi = max(c - 4, 0), min(c + 5, ex.shape[1])
        seg = ex[r, lo:hi]
        peak = lo + int(np.argmax(seg))
        ok[i] = abs(peak - u) <= 1.5 and seg.max() - np.median(ex[r, max(c - 30, 0) : c + 30]) >= 3.0
    return ok


def test_real_vertical_stripe_one_point_per_row_none_off_it(shared_data):
    images = _images(shared_data / "laser-stripe-vertical" / "images", "*.jpg")
    board = BoardSpec.parse("chessboard:8x6:0.04")
    for name, img in images:
        reading, stripe, uv = best_stripe(img, CFG.stripe, orientation="auto", channel="auto")
        assert reading == "green vertical", name
        rows = stripe.along
        assert len(np.unique(rows)) == len(rows), name  # one point per row
        assert len(rows) >= 0.85 * img.shape[0], name  # the stripe crosses the whole frame
        # every row over the board's height holds a point
        corners = find_board(img, board)
        top, bottom = int(corners[:, 1].min()), int(corners[:, 1].max())
        on_board = (rows >= top) & (rows <= bottom)
        assert on_board.sum() >= 0.98 * (bottom - top + 1), name
        # none off it: each point on a bright ridge by a second method, and the stripe continuous
        ok = _stripe_reference_ok(img, uv)
        assert ok.mean() >= 0.98, (name, np.flatnonzero(~ok))
        jumps = np.abs(np.diff(stripe.across)) > 2.0
        assert jumps.sum() <= 4, name  # the wall / board / floor steps only


def test_real_laser_plane_is_consistent(shared_data):
    images = _images(shared_data / "laser-stripe-vertical" / "images", "*.jpg")
    board = BoardSpec.parse("chessboard:8x6:0.04")
    cam = calibrate_camera(images, board).model
    cal = calibrate_laser(cam, board, images, images, CFG.calibration, CFG.stripe)
    assert cal.n_poses == 6 and not cal.skipped
    assert cal.rms_m < 1e-3
    assert cal.n_points >= 0.95 * cal.n_points_total
    # the emitter sits a few centimetres beside the camera, its plane almost along the optical
    # axis (a vertical stripe that barely moves across the image with depth)
    assert 0.01 < cal.distance_m < 0.2
    assert abs(cal.normal[0]) > 0.99
