"""The classic OpenCV lane-finding baseline: grey, Gaussian blur, Canny, Hough segments in the active
zone, and the verge as the length-weighted mean line of the segments leaning the verge's way."""

from __future__ import annotations

import numpy as np

from forkpilot.vision.pipeline import ZONE_TOP


def hough_verge(rgb: np.ndarray, side: str = "right") -> tuple[float, float, float] | None:
    """(a, b, c) of x = a·y² + b·y + c (a = 0: a straight line) in the 320x240 image, or None."""
    import cv2

    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    blur = cv2.GaussianBlur(gray, (5, 5), 0)
    edges = cv2.Canny(blur, 50, 150)
    edges[:ZONE_TOP] = 0
    lines = cv2.HoughLinesP(edges, 1, np.pi / 180, 20, minLineLength=20, maxLineGap=10)
    if lines is None:
        return None
    seg = lines.reshape(-1, 4).astype(float)
    dx = seg[:, 2] - seg[:, 0]
    dy = seg[:, 3] - seg[:, 1]
    ok = np.abs(dy) > 1e-6
    slope = np.where(ok, dx / np.where(ok, dy, 1.0), 0.0)  # dx/dy: a right verge leans right going down
    keep = ok & ((slope > 0.3) if side == "right" else (slope < -0.3))
    if not keep.any():
        return None
    length = np.hypot(dx, dy)[keep]
    b = float(np.average(slope[keep], weights=length))
    mid_x = 0.5 * (seg[keep, 0] + seg[keep, 2])
    mid_y = 0.5 * (seg[keep, 1] + seg[keep, 3])
    c = float(np.average(mid_x - b * mid_y, weights=length))
    return 0.0, b, c
