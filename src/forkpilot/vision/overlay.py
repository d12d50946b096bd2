"""Overlay drawing: the active zone, window classes, verge points and the fitted curve."""

from __future__ import annotations

import numpy as np

from forkpilot.vision.pipeline import GRID_COLS, GRID_ROWS, HEIGHT, WIDTH, WIN, ZONE_TOP, FrameResult


def draw_overlay(rgb: np.ndarray, result: FrameResult, truth: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """RGB uint8 320x240 image: road windows tinted green, non-road red, the active zone framed in
    yellow, verge points as white dots and the fitted curve in cyan (ground truth in magenta)."""
    import cv2

    out = rgb.copy()
    zone = out[ZONE_TOP:].astype(np.float32)
    tint = np.where(np.repeat(np.repeat(result.windows, WIN, 0), WIN, 1)[..., None], np.array([0, 200, 0], np.float32), np.array([200, 0, 0], np.float32))
    out[ZONE_TOP:] = np.clip(0.7 * zone + 0.3 * tint, 0, 255).astype(np.uint8)
    for i in range(1, GRID_ROWS):
        out[ZONE_TOP + WIN * i, :: 2] = (out[ZONE_TOP + WIN * i, :: 2] * 0.6).astype(np.uint8)
    for j in range(1, GRID_COLS):
        out[ZONE_TOP :: 2, WIN * j] = (out[ZONE_TOP :: 2, WIN * j] * 0.6).astype(np.uint8)
    cv2.rectangle(out, (0, ZONE_TOP), (WIDTH - 1, HEIGHT - 1), (255, 220, 0), 1)
    if truth is not None:
        for y, x in zip(*truth):
            if 0 <= x < WIDTH:
                out[int(y), int(round(x))] = (255, 0, 255)
    v = result.verge
    if v is not None:
        ys = np.arange(v.rows[0], v.rows[1] + 1, dtype=float)
        xs = v.x_at(ys)
        pts = np.stack([xs, ys], axis=1)
        pts = pts[(pts[:, 0] > -1000) & (pts[:, 0] < 1000)]
        cv2.polylines(out, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], False, (0, 255, 255), 2, cv2.LINE_AA)
        for x, y in v.points:
            cv2.circle(out, (int(round(x)), int(round(y))), 3, (255, 255, 255), -1, cv2.LINE_AA)
            cv2.circle(out, (int(round(x)), int(round(y))), 3, (0, 0, 0), 1, cv2.LINE_AA)
        label = f"conf {v.confidence:.2f}"
    else:
        label = f"lost: {result.reason}"
    cv2.putText(out, label[:48], (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out
