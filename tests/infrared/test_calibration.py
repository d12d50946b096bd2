"""Camera and laser-plane calibration on rendered boards with a known camera, poses and plane."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forkpilot.errors import InputError
from forkpilot.infrared.calibration import (
    BoardSpec,
    calibrate_camera,
    calibrate_laser,
    fit_plane_lsq,
    fit_plane_ransac,
    load_camera,
    load_laser,
    save_json,
)
from forkpilot.infrared.config import default_config
from forkpilot.infrared.triangulate import plane_normal_offset
from infrared.conftest import RIG_BOARD, RIG_CAMERA, RIG_PLANE

CFG = default_config()
CAM = RIG_CAMERA
BOARD = RIG_BOARD
TRUE_PLANE = RIG_PLANE


@pytest.fixture(scope="module")
def rendered(rendered_rig):
    boards, lasers, _ = rendered_rig
    return boards, lasers


def _plane_errors(plane):
    n, d = plane_normal_offset(np.asarray(plane))
    n0, d0 = plane_normal_offset(TRUE_PLANE)
    angle_deg = float(np.degrees(np.arccos(min(1.0, abs(float(n @ n0))))))
    return angle_deg, abs(d - d0)


def test_board_spec_parsing():
    b = BoardSpec.parse("chessboard:9x6:0.025")
    assert (b.kind, b.cols, b.rows, b.pitch_m) == ("chessboard", 9, 6, 0.025)
    assert BoardSpec.parse("circles:7x7:0.0375").kind == "circles"
    assert b.object_points().shape == (54, 3)
    assert b.object_points()[1, 0] == pytest.approx(0.025)  # columns vary fastest, as OpenCV detects
    for bad in ("chessboard:9x6", "hexagons:9x6:0.02", "chessboard:9by6:0.02", "chessboard:1x6:0.02", "chessboard:9x6:-1"):
        with pytest.raises(InputError, match="board spec"):
            BoardSpec.parse(bad)


def test_camera_calibration_recovers_the_rendering_camera(rendered_rig):
    boards, _, more = rendered_rig
    cal = calibrate_camera(boards + more, BOARD)
    assert cal.fx == pytest.approx(CAM.fx, rel=3e-3)
    assert cal.fy == pytest.approx(CAM.fy, rel=3e-3)
    assert cal.cx == pytest.approx(CAM.cx, abs=2.0)
    assert cal.cy == pytest.approx(CAM.cy, abs=2.0)
    assert cal.dist[0] == pytest.approx(CAM.dist[0], abs=0.02)
    assert cal.rms_px < 0.3
    assert len(cal.per_image_rms_px) == 10


def test_laser_plane_from_six_poses(rendered):
    boards, lasers = rendered
    cal = calibrate_laser(CAM, BOARD, boards, lasers, CFG.calibration, CFG.stripe)
    angle_deg, dd = _plane_errors(cal.plane)
    assert cal.n_poses == 6 and not cal.skipped
    assert angle_deg <= 0.1
    assert dd <= 1e-3
    assert cal.rms_m < 1e-3
    # the stripe points of every pose lie on the plane in the paper's form
    assert all(p.inliers > 0.9 * p.n_points for p in cal.poses)


def test_laser_plane_when_the_laser_image_is_the_board_image(rendered):
    # the common real protocol (one image per pose, laser over a visible board)
    _, lasers = rendered
    bright = [(n, np.clip(img.astype(int) * 3, 0, 255).astype(np.uint8)) for n, img in lasers]
    cal = calibrate_laser(CAM, BOARD, bright, bright, CFG.calibration, CFG.stripe)
    angle_deg, dd = _plane_errors(cal.plane)
    assert angle_deg <= 0.2 and dd <= 2e-3


def test_single_pose_is_refused(rendered):
    boards, lasers = rendered
    with pytest.raises(InputError, match="at least 2 board poses.*board0.png"):
        calibrate_laser(CAM, BOARD, boards[:1], lasers[:1], CFG.calibration, CFG.stripe)


def test_mismatched_counts_name_the_files(rendered):
    boards, lasers = rendered
    with pytest.raises(InputError, match="6 board images but 5 laser images.*board0.png.*laser0.png"):
        calibrate_laser(CAM, BOARD, boards, lasers[:5], CFG.calibration, CFG.stripe)


def test_laser_images_without_stripe_are_named(rendered):
    boards, _ = rendered
    dark = [(f"dark{i}.png", np.full((480, 640), 12, np.uint8)) for i in range(len(boards))]
    with pytest.raises(InputError, match="no laser stripe on the board in dark0.png"):
        calibrate_laser(CAM, BOARD, boards, dark, CFG.calibration, CFG.stripe)
    # strict: one bad pose among good ones is an error naming it
    _, lasers = rendered
    mixed = lasers[:5] + [dark[5]]
    with pytest.raises(InputError, match="dark5.png"):
        calibrate_laser(CAM, BOARD, boards, mixed, CFG.calibration, CFG.stripe, strict=True)
    cal = calibrate_laser(CAM, BOARD, boards, mixed, CFG.calibration, CFG.stripe)
    assert cal.n_poses == 5 and cal.skipped[0]["laser_image"] == "dark5.png"


def test_boards_not_found_are_named(rendered):
    _, lasers = rendered
    blank = [(f"blank{i}.png", np.full((480, 640), 128, np.uint8)) for i in range(3)]
    with pytest.raises(InputError, match="not found in blank0.png"):
        calibrate_laser(CAM, BOARD, blank, lasers[:3], CFG.calibration, CFG.stripe)
    with pytest.raises(InputError, match="found in 0 of 3 images.*blank0.png, blank1.png, blank2.png"):
        calibrate_camera(blank, BOARD)


def test_repeated_pose_is_degenerate(rendered):
    boards, lasers = rendered
    with pytest.raises(InputError, match="collinear"):
        calibrate_laser(CAM, BOARD, [boards[0], boards[0]], [lasers[0], lasers[0]], CFG.calibration, CFG.stripe)


def test_ransac_ignores_outliers(rng):
    n = np.array([0.2, -0.3, 0.93])
    n /= np.linalg.norm(n)
    a = np.cross(n, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    pts = 0.5 * n + rng.uniform(-0.2, 0.2, (300, 1)) * a + rng.uniform(-0.2, 0.2, (300, 1)) * b
    pts += rng.normal(0, 2e-4, pts.shape)
    out = rng.uniform(-0.5, 0.5, (60, 3)) + 0.5 * n
    allp = np.vstack([pts, out])
    mask = fit_plane_ransac(allp, 2e-3, 200, np.random.default_rng(0))
    n2, d2, _ = fit_plane_lsq(allp[mask])
    assert abs(abs(n2 @ n) - 1.0) < 1e-5
    assert abs(abs(d2) - 0.5) < 1e-4
    assert mask[:300].mean() > 0.99


def test_files_round_trip(tmp_path, rendered):
    boards, lasers = rendered
    cam = calibrate_camera(boards, BOARD)
    cam_path = tmp_path / "cam.json"
    save_json(cam_path, cam.to_dict())
    data = json.loads(cam_path.read_text())
    for key in ("fx", "fy", "cx", "cy", "dist", "rms_px", "image_size"):
        assert key in data
    model = load_camera(cam_path)
    assert model.fx == cam.fx and model.dist == tuple(cam.dist)
    las = calibrate_laser(CAM, BOARD, boards, lasers, CFG.calibration, CFG.stripe)
    las_path = tmp_path / "laser.json"
    save_json(las_path, las.to_dict())
    data = json.loads(las_path.read_text())
    for key in ("plane", "rms_m", "n_points", "n_poses", "poses"):
        assert key in data
    np.testing.assert_allclose(load_laser(las_path), las.plane)
    (tmp_path / "bad.json").write_text('{"plane": [0, 0]}')
    with pytest.raises(InputError, match="plane"):
        load_laser(tmp_path / "bad.json")


def test_red_laser_over_a_lit_board_in_colour_images(rendered):
    # one colour image per pose: the board fully lit and a red line across it (an ordinary camera)
    boards, lasers = rendered
    colour = []
    for (name, b), (_, l) in zip(boards, lasers):
        stripe = np.clip(l.astype(float) - 0.3 * b.astype(float), 0, None)
        base = b.astype(float)
        img = np.stack([base, base + 0.15 * stripe, base + 1.0 * stripe], axis=2)  # BGR
        colour.append((name.replace("board", "colour"), np.clip(np.round(img), 0, 255).astype(np.uint8)))
    cal = calibrate_laser(CAM, BOARD, colour, colour, CFG.calibration, CFG.stripe)
    assert cal.n_poses == 6
    assert all(p.stripe.endswith("red vertical") for p in cal.poses)
    angle_deg, dd = _plane_errors(cal.plane)
    # the red channel clips on the white squares: without the saturation rule the error was 0.25 deg
    assert angle_deg <= 0.1 and dd <= 1e-3
