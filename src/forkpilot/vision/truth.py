"""Ground truth from road masks (255 road, 0 not road, 128 ignore), all in the 320x240 image.

- the mask is resized with nearest neighbour;
- ego road = the largest 4-connected road component inside rows 120..239;
- for each row, its outermost road pixel on the verge side; the boundary is at x + 0.5 (right) or
  x − 0.5 (left); the row is skipped when that boundary touches the image border or an ignore pixel;
- a window is road when ≥ 50 % of its non-ignore pixels are road, and skipped when over half of it is
  ignore.
"""

from __future__ import annotations

import numpy as np

from forkpilot.errors import InputError
from forkpilot.vision.pipeline import GRID_COLS, GRID_ROWS, HEIGHT, WIDTH, WIN, ZONE_TOP

ROAD_VALUE, IGNORE_VALUE = 255, 128


def working_mask(mask: np.ndarray) -> np.ndarray:
    import cv2

    if mask.ndim == 3:
        mask = mask[..., 0]
    if mask.dtype != np.uint8:
        if np.issubdtype(mask.dtype, np.floating) and not np.isfinite(mask).all():
            raise InputError("mask contains NaN or infinite values")
        mask = np.clip(np.round(mask), 0, 255).astype(np.uint8)
    if mask.shape != (HEIGHT, WIDTH):
        mask = cv2.resize(mask, (WIDTH, HEIGHT), interpolation=cv2.INTER_NEAREST)
    return mask


def ego_road(mask: np.ndarray) -> np.ndarray:
    """(120, 320) bool: the largest 4-connected road component of the active zone."""
    import cv2

    road = (mask[ZONE_TOP:] == ROAD_VALUE).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(road, connectivity=4)
    if n <= 1:
        return np.zeros(road.shape, dtype=bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == best


def verge_truth(mask: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Rows y (int) and verge boundary x [px] of the ego road, skipped rows left out."""
    ego = ego_road(mask)
    zone = mask[ZONE_TOP:]
    has = ego.any(axis=1)
    if side == "left":
        xo = ego.argmax(axis=1)
        neighbour = xo - 1
        boundary = xo - 0.5
        ok = has & (xo > 0)
    else:
        xo = WIDTH - 1 - ego[:, ::-1].argmax(axis=1)
        neighbour = xo + 1
        boundary = xo + 0.5
        ok = has & (xo < WIDTH - 1)
    rows = np.arange(zone.shape[0])
    nb = np.clip(neighbour, 0, WIDTH - 1)
    ok &= zone[rows, nb] != IGNORE_VALUE
    return rows[ok] + ZONE_TOP, boundary[ok].astype(float)


def window_truth(mask: np.ndarray) -> np.ndarray:
    """(12, 32) int8: 1 road, 0 non-road, −1 skipped (over half ignore)."""
    zone = mask[ZONE_TOP:].reshape(GRID_ROWS, WIN, GRID_COLS, WIN)
    road = (zone == ROAD_VALUE).sum(axis=(1, 3))
    ignore = (zone == IGNORE_VALUE).sum(axis=(1, 3))
    valid = WIN * WIN - ignore
    out = np.where(2 * road >= valid, 1, 0).astype(np.int8)
    out[2 * ignore > WIN * WIN] = -1
    return out
