"""``forkpilot ir`` end to end on rendered images written to disk, and its refusals of bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from forkpilot.infrared.triangulate import plane_normal_offset
from infrared.conftest import RIG_CAMERA, RIG_NORMAL, RIG_OFFSET


def ir(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "forkpilot", "ir", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def rig_files(rendered_rig, tmp_path_factory):
    import cv2

    root = tmp_path_factory.mktemp("rig")
    boards, lasers, extra = rendered_rig
    paths = {"board": [], "laser": [], "extra": []}
    for key, items in (("board", boards), ("laser", lasers), ("extra", extra)):
        for name, img in items:
            p = root / name
            cv2.imwrite(str(p), img)
            paths[key].append(str(p))
    return root, paths


def _refused(res: subprocess.CompletedProcess, *needles: str) -> None:
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith("error: "), res.stderr
    assert "Traceback" not in res.stderr
    for n in needles:
        assert n in res.stderr, res.stderr


def test_three_commands_end_to_end(rig_files):
    root, p = rig_files
    cam = root / "cam.json"
    res = ir("calibrate-camera", *p["board"], *p["extra"], "--board", "chessboard:9x6:0.03", "--out", str(cam), "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    data = json.loads(cam.read_text())
    for key in ("fx", "fy", "cx", "cy", "dist", "rms_px", "image_size"):
        assert key in data
    assert data["fx"] == pytest.approx(RIG_CAMERA.fx, rel=5e-3)
    assert summary["images_used"] == 10

    laser = root / "laser.json"
    res = ir(
        "calibrate-laser", "--camera", str(cam), "--board", "chessboard:9x6:0.03",
        "--board-images", *p["board"], "--laser-images", *p["laser"], "--out", str(laser), "--json",
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(laser.read_text())
    for key in ("plane", "rms_m", "n_points", "n_poses", "poses"):
        assert key in data
    n, d = plane_normal_offset(np.array(data["plane"]))
    assert np.degrees(np.arccos(min(1.0, abs(n @ RIG_NORMAL)))) < 0.3
    assert abs(d - abs(RIG_OFFSET)) < 2e-3

    csv = root / "points.csv"
    res = ir("points", "--camera", str(cam), "--laser", str(laser), *p["laser"], "--laser-off", *p["board"], "--out", str(csv), "--json")
    assert res.returncode == 0, res.stderr
    rows = csv.read_text().splitlines()
    assert rows[0] == "image,x_m,y_m,z_m,u_px,v_px"
    xyz = np.array([[float(v) for v in r.split(",")[1:4]] for r in rows[1:]])
    assert len(xyz) > 500
    np.testing.assert_allclose(xyz @ np.array(data["plane"]) + 1.0, 0.0, atol=5e-5)  # CSV holds micrometres
    assert 0.4 < np.median(xyz[:, 2]) < 0.9  # the boards stood 0.5-0.8 m away
    assert json.loads(res.stdout)["points"] == len(xyz)

    res = ir("stripe", p["laser"][0], "--json")
    assert res.returncode == 0
    assert json.loads(res.stdout)["orientation"] == "vertical"


def test_bad_inputs_are_refused_with_the_files_named(rig_files, tmp_path):
    import cv2

    root, p = rig_files
    cam = root / "cam_bad.json"
    assert ir("calibrate-camera", *p["board"], "--board", "chessboard:9x6:0.03", "--out", str(cam)).returncode == 0
    base = ["calibrate-laser", "--camera", str(cam), "--board", "chessboard:9x6:0.03", "--out", str(tmp_path / "l.json")]
    _refused(ir(*base, "--board-images", p["board"][0], "--laser-images", p["laser"][0]), "at least 2", "board0.png")
    _refused(ir(*base, "--board-images", *p["board"], "--laser-images", *p["laser"][:4]), "6 board images but 4 laser images")
    dark = []
    for i in range(3):
        f = tmp_path / f"dark{i}.png"
        cv2.imwrite(str(f), np.full((480, 640), 12, np.uint8))
        dark.append(str(f))
    _refused(ir(*base, "--board-images", *p["board"][:3], "--laser-images", *dark), "no laser stripe", "dark0.png")
    _refused(ir(*base, "--board-images", *dark, "--laser-images", *p["laser"][:3]), "not found in", "dark0.png")
    _refused(ir("calibrate-camera", *dark, "--board", "chessboard:9x6:0.03", "--out", str(tmp_path / "c.json")), "dark0.png")
    _refused(ir("calibrate-camera", str(tmp_path / "nothing.png"), "--board", "chessboard:9x6:0.03", "--out", str(tmp_path / "c.json")), "nothing.png")
    _refused(ir("calibrate-camera", *p["board"], "--board", "chessboard:9x6", "--out", str(tmp_path / "c.json")), "board spec")
    _refused(ir(*base, "--board-images", *p["board"], "--laser-imgs", *p["laser"]), "unknown option --laser-imgs")
    _refused(ir("points", "--camera", str(cam), "--laser", str(tmp_path / "none.json"), p["laser"][0], "--out", str(tmp_path / "p.csv")), "none.json")
