"""A rendered calibration rig shared by the calibration and CLI tests (rendering takes seconds)."""

from __future__ import annotations

import numpy as np
import pytest

from forkpilot.infrared.calibration import BoardSpec
from forkpilot.infrared.triangulate import CameraModel, plane_from_normal_offset
from forkpilot.infrared.synthetic import render_board

RIG_CAMERA = CameraModel(600.0, 600.0, 320.0, 240.0, (-0.12, 0.03, 0.0005, -0.0003, 0.0), (640, 480))
RIG_BOARD = BoardSpec.parse("chessboard:9x6:0.03")
# the emitter 0.15 m right of the camera, its plane crossing the optical axis at 0.65 m
_N = np.array([0.65, 0.03, 0.15])
RIG_NORMAL = _N / np.linalg.norm(_N)
RIG_OFFSET = float(-RIG_NORMAL @ np.array([0.15, 0.0, 0.0]))
RIG_PLANE = plane_from_normal_offset(RIG_NORMAL, RIG_OFFSET)


def rig_poses(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for _ in range(n):
        rvec = np.array([rng.uniform(-0.45, 0.45), rng.uniform(-0.45, 0.45), rng.uniform(-0.15, 0.15)])
        tvec = np.array([-0.12 + rng.uniform(-0.03, 0.03), -0.075 + rng.uniform(-0.03, 0.03), rng.uniform(0.5, 0.8)])
        out.append((rvec, tvec))
    return out


@pytest.fixture(scope="session")
def rendered_rig():
    """(board images, laser images, extra board images): 6 poses of board + laser, 4 more boards."""
    rng = np.random.default_rng(2024)
    boards, lasers = [], []
    for i, (rvec, tvec) in enumerate(rig_poses(rng, 6)):
        boards.append((f"board{i}.png", render_board(RIG_CAMERA, rvec, tvec, 9, 6, 0.03, rng=rng)))
        lasers.append((f"laser{i}.png", render_board(RIG_CAMERA, rvec, tvec, 9, 6, 0.03, laser_plane=RIG_PLANE, ambient=0.3, rng=rng)))
    rng2 = np.random.default_rng(7)
    extra = [(f"extra{i}.png", render_board(RIG_CAMERA, r, t, 9, 6, 0.03, rng=rng2)) for i, (r, t) in enumerate(rig_poses(rng2, 4))]
    return boards, lasers, extra
