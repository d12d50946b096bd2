"""``forkpilot ir evaluate``: the synthetic accuracy figures of ``docs/infrared.md``.

- sub-pixel stripe centre error of the three estimators (gauss, cog, steger) against stripes with
  known centres, over stripe widths and noise levels;
- 3D error against range on a bench rig (emitter 0.2 m below the camera, plane crossing the optical
  axis at 2.5 m) and on the spec's IR camera and laser at 1 m;
- the laser plane recovered from 6 rendered board poses (known camera, poses and plane).
"""

from __future__ import annotations

import numpy as np

from forkpilot.infrared.config import InfraredConfig, with_overrides
from forkpilot.infrared.stripe import extract_stripe
from forkpilot.infrared.synthetic import gaussian_stripe_image, project, render_board, wall_stripe_truth
from forkpilot.infrared.triangulate import CameraModel, plane_from_normal_offset, plane_normal_offset, triangulate


def subpixel_errors(cfg: InfraredConfig, rng: np.random.Generator, frames: int = 4) -> list[dict]:
    rows = []
    for sigma in (1.0, 1.5, 2.5):
        scfg = with_overrides(cfg, "stripe", line_sigma_px=sigma).stripe
        for noise in (1.0, 2.0, 4.0):
            imgs = []
            for _ in range(frames):
                true = 240.0 + 60.0 * np.sin(np.arange(640) / 90.0 + rng.uniform(0, 6.3)) + rng.uniform(-0.5, 0.5)
                imgs.append((true, gaussian_stripe_image(true, 480, sigma, 120.0, 15.0, noise, rng)))
            for method in ("gauss", "cog", "steger"):
                errs = []
                for true, img in imgs:
                    s = extract_stripe(img, scfg, method=method)
                    errs.append(s.across - true[s.along])
                e = np.concatenate(errs)
                rows.append({"sigma_px": sigma, "noise": noise, "method": method, "bias_px": float(e.mean()), "std_px": float(e.std()), "points": int(e.size)})
    return rows


def wall_error(cfg: InfraredConfig, cam: CameraModel, plane: np.ndarray, range_m: float, rng: np.random.Generator, noise: float = 2.0) -> dict:
    truth = wall_stripe_truth(cam, plane, np.array([0.0, 0.0, 1.0]), -range_m, np.arange(cam.image_size[0]))
    rows = project(cam, truth)[:, 1]
    inside = (rows > 20) & (rows < cam.image_size[1] - 20)
    img = gaussian_stripe_image(rows, cam.image_size[1], 1.5, 120.0, 15.0, noise, rng)
    s = extract_stripe(img, cfg.stripe)
    keep = inside[s.along]
    pts = triangulate(cam, plane, s.uv[keep])
    err = np.linalg.norm(pts - truth[s.along[keep]], axis=1)
    rms = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    return {"range_m": range_m, "rms_mm": rms * 1000.0, "percent_of_range": 100.0 * rms / range_m, "points": int(err.size)}


def bench_rig() -> tuple[CameraModel, np.ndarray]:
    cam = CameraModel(600.0, 600.0, 320.0, 240.0, (), (640, 480))
    n = np.cross([1.0, 0.0, 0.0], [0.0, -0.2, 2.5])
    n /= np.linalg.norm(n)
    return cam, plane_from_normal_offset(n, float(-n @ np.array([0.0, 0.2, 0.0])))


def plane_recovery(cfg: InfraredConfig, rng: np.random.Generator, poses: int = 6) -> dict:
    from forkpilot.infrared.calibration import BoardSpec, calibrate_laser

    cam = CameraModel(600.0, 600.0, 320.0, 240.0, (-0.12, 0.03, 0.0005, -0.0003, 0.0), (640, 480))
    n0 = np.array([0.65, 0.03, 0.15])
    n0 /= np.linalg.norm(n0)
    plane = plane_from_normal_offset(n0, float(-n0 @ np.array([0.15, 0.0, 0.0])))
    boards, lasers = [], []
    for i in range(poses):
        rvec = np.array([rng.uniform(-0.45, 0.45), rng.uniform(-0.45, 0.45), rng.uniform(-0.15, 0.15)])
        tvec = np.array([-0.12 + rng.uniform(-0.03, 0.03), -0.075 + rng.uniform(-0.03, 0.03), rng.uniform(0.5, 0.8)])
        boards.append((f"board{i}", render_board(cam, rvec, tvec, 9, 6, 0.03, rng=rng)))
        lasers.append((f"laser{i}", render_board(cam, rvec, tvec, 9, 6, 0.03, laser_plane=plane, ambient=0.3, rng=rng)))
    cal = calibrate_laser(cam, BoardSpec.parse("chessboard:9x6:0.03"), boards, lasers, cfg.calibration, cfg.stripe)
    n, d = plane_normal_offset(np.array(cal.plane))
    _, d0 = plane_normal_offset(plane)
    return {
        "poses": cal.n_poses,
        "points": cal.n_points,
        "angle_error_deg": float(np.degrees(np.arccos(min(1.0, abs(float(n @ n0)))))),
        "offset_error_mm": abs(d - d0) * 1000.0,
        "rms_mm": cal.rms_m * 1000.0,
    }


def run_all(cfg: InfraredConfig, seed: int = 0, quick: bool = False) -> dict:
    from forkpilot.infrared.triangulate import plane_camera_from_spec
    from forkpilot.vehicle.spec import default_spec

    rng = np.random.default_rng(seed)
    cam, plane = bench_rig()
    spec = default_spec()
    spec_cam = CameraModel.from_mount(spec.sensors.ir_camera)
    out = {
        "subpixel": subpixel_errors(cfg, rng, frames=1 if quick else 4),
        "range_bench_rig": [wall_error(cfg, cam, plane, r, rng) for r in (1.0, 2.0, 3.0, 4.0)],
        "range_spec_rig": [wall_error(cfg, spec_cam, plane_camera_from_spec(spec), 1.0, rng)],
    }
    if not quick:
        out["plane_6_poses"] = plane_recovery(cfg, rng)
    return out
