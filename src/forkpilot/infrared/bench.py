"""``forkpilot bench ir``: the infrared module's frame budget.

- extraction + triangulation of a 640x480 IR frame (goal <= 2 ms median), against the naive
  per-column argmax (integer rows) + the same triangulation;
- the virtual-space update for 640 stripe points (goal <= 2 ms), against the same arc decisions
  made the direct way (shapely footprint polygons placed along every arc, intersected with every
  obstacle outline);
- one node update (image in, points + obstacles + proposal out) on the spec camera's view of flat
  ground and a box, for information.
"""

from __future__ import annotations

import numpy as np

from forkpilot.benchkit import BenchRow, median, percentile, time_call


def _frame(rng: np.random.Generator, width: int = 640, height: int = 480) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic IR frame: a stripe of sigma 1.5 px with a step (an obstacle), noise, 8 bits."""
    cols = np.arange(width)
    centre = 150.0 + 20.0 * np.sin(cols / 80.0)
    centre[260:380] += 90.0  # the stripe on an obstacle's face sits lower in the image
    v = np.arange(height)[:, None]
    img = 12.0 + 150.0 * np.exp(-0.5 * ((v - centre[None, :]) / 1.5) ** 2) + rng.normal(0.0, 2.0, (height, width))
    return np.clip(np.round(img), 0, 255).astype(np.uint8), centre


def _points(n: int = 640) -> np.ndarray:
    y = np.linspace(-2.0, 2.0, n)
    x = np.full(n, 4.4)
    z = np.zeros(n)
    m = np.abs(y) < 0.3
    x[m] = 3.0
    z[m] = 1.4 * np.tan(0.12)
    m2 = (y > 1.2) & (y < 1.6)
    x[m2] = 3.6
    z[m2] = 0.8 * np.tan(0.12)
    return np.stack([x, y, z], axis=1)


def _shapely_arcs(hulls: list[np.ndarray], footprint: np.ndarray, cfg, safety_m: float) -> list[bool]:
    import shapely

    from forkpilot.infrared.virtual_space import arc_poses, pad_footprint, rotate

    fp = pad_footprint(footprint, cfg.footprint_pad_m)
    obstacles = [shapely.Polygon(h) if len(h) >= 3 else shapely.LineString(h) for h in hulls]
    ks = np.linspace(-cfg.max_curvature_1pm, cfg.max_curvature_1pm, cfg.arc_count)
    free = []
    for k in ks:
        ok = True
        for x, y, th in arc_poses(float(k), safety_m, cfg.arc_step_m):
            placed = shapely.Polygon(rotate(fp, th) + [x, y])
            if any(placed.distance(o) < cfg.min_clearance_m for o in obstacles):
                ok = False
                break
        free.append(ok)
    return free


def _cpu_ms(fn, calls: int) -> float:
    """Median process CPU time per call [ms] over 5 batches: on a shared machine the wall clock
    also counts the time other processes hold the cores, the CPU time does not."""
    import time

    fn()
    out = []
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(calls):
            fn()
        out.append((time.process_time() - t0) / calls * 1e3)
    return float(np.median(out))


def run(quick: bool = False) -> list[BenchRow]:
    from forkpilot.bus.schema import Array, LaserImage
    from forkpilot.infrared.config import default_config
    from forkpilot.infrared.node import InfraredNode
    from forkpilot.infrared.stripe import argmax_baseline, extract_stripe
    from forkpilot.infrared.triangulate import CameraModel, camera_to_truck, plane_camera_from_spec, triangulate
    from forkpilot.infrared.virtual_space import build_virtual_space
    from forkpilot.vehicle.spec import default_spec

    repeat = 5 if quick else 25
    rng = np.random.default_rng(0)
    cfg = default_config()
    spec = default_spec()
    mount = spec.sensors.ir_camera
    cam = CameraModel.from_mount(mount)
    plane = plane_camera_from_spec(spec)
    img, centre = _frame(rng)

    def ours():
        s = extract_stripe(img, cfg.stripe)
        return camera_to_truck(mount, triangulate(cam, plane, s.uv))

    def base():
        cols, rows = argmax_baseline(img, cfg.stripe.min_intensity)
        return camera_to_truck(mount, triangulate(cam, plane, np.stack([cols.astype(float), rows], axis=1)))

    s = extract_stripe(img, cfg.stripe)
    err = float(np.std(s.across - centre[s.along]))
    bcols, brows = argmax_baseline(img, cfg.stripe.min_intensity)
    berr = float(np.std(brows - centre[bcols]))
    t_ours = time_call(ours, repeat=repeat)
    t_base = time_call(base, repeat=repeat)
    rows = [
        BenchRow(
            stage="ir",
            case="stripe extraction + triangulation, 640x480",
            median_s=median(t_ours),
            baseline="per-column argmax + triangulation",
            baseline_median_s=median(t_base),
            p99_s=percentile(t_ours, 99),
            goal="<= 2 ms median",
            goal_met=median(t_ours) <= 2e-3,
            extra={"points": len(s), "centre_error_std_px": err, "baseline_centre_error_std_px": berr, "cpu_ms": _cpu_ms(ours, 20 if quick else 100)},
        )
    ]

    pts = _points()
    footprint = np.array(spec.geometry.footprint)
    vs = build_virtual_space(pts, footprint, cfg.virtual_space)
    t_vs = time_call(lambda: build_virtual_space(pts, footprint, cfg.virtual_space), repeat=repeat)
    ref_free = _shapely_arcs(vs.obstacles, footprint, cfg.virtual_space, cfg.virtual_space.safety_distance_m)
    t_ref = time_call(lambda: _shapely_arcs(vs.obstacles, footprint, cfg.virtual_space, cfg.virtual_space.safety_distance_m), repeat=max(3, repeat // 5))
    agree = sum(a.free == b for a, b in zip(vs.arcs, ref_free))
    rows.append(
        BenchRow(
            stage="ir",
            case="virtual space update, 640 points",
            median_s=median(t_vs),
            baseline="shapely footprints along every arc",
            baseline_median_s=median(t_ref),
            p99_s=percentile(t_vs, 99),
            goal="<= 2 ms median",
            goal_met=median(t_vs) <= 2e-3,
            extra={
                "obstacles": len(vs.obstacles),
                "arcs": len(vs.arcs),
                "arc_decisions_agreeing_with_baseline": agree,
                "cpu_ms": _cpu_ms(lambda: build_virtual_space(pts, footprint, cfg.virtual_space), 20 if quick else 100),
            },
        )
    )

    from forkpilot.infrared.synthetic import render_scene_truck
    from forkpilot.vehicle.mounts import laser_plane_truck

    # the spec's IR camera over flat ground and a 0.6 m box 1.5 m ahead of the truck's front
    front = float(footprint[:, 0].max())
    scene = render_scene_truck(mount, laser_plane_truck(spec.sensors.laser), [(front + 1.5, -0.3, front + 2.0, 0.3, 0.5)], rng=rng)
    node = InfraredNode(spec, cfg)
    msg = LaserImage(t_ns=0, image=Array.from_numpy(scene))
    t_node = time_call(lambda: node.update(0, {"sensors/laser": [msg], "vehicle/odometry": None}), repeat=repeat)
    rows.append(
        BenchRow(
            stage="ir",
            case="node update (frame -> points, obstacles, proposal)",
            median_s=median(t_node),
            p99_s=percentile(t_node, 99),
            goal="<= 0.8 ms (0.008 s per simulated s at 10 frames/s)",
            goal_met=median(t_node) <= 0.8e-3,
            extra={"cpu_ms": _cpu_ms(lambda: node.update(0, {"sensors/laser": [msg], "vehicle/odometry": None}), 20 if quick else 100)},
        )
    )
    return rows
