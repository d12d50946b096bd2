"""Path generation against known geometry, and the guidance loop on an exact kinematic truck."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forkpilot.bus import schema as s
from forkpilot.guidance.config import default_config
from forkpilot.guidance.path import PathGenerationNode, local_quadratic_fit, path_points_from_verge
from forkpilot.vehicle.spec import default_spec

from guidance_harness import MS, circle_verge, run_loop, straight_verge, verge_estimate

SPEC = default_spec()
CFG = default_config()


def odo(t, x=0.0, y=0.0, th=0.0, dist=0.0):
    return s.Odometry(t_ns=t, pose=s.Pose2D(x, y, th), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=dist)


def test_offset_line_of_a_straight_verge():
    v = s.VergeEstimate(t_ns=0, side="right", confidence=1.0, lookahead_m=(4.0, 6.0), lateral_m=(-2.0, -2.0), heading_rad=(0.0, 0.0))
    np.testing.assert_allclose(path_points_from_verge(v, 1.5), [[4.0, -0.5], [6.0, -0.5]])
    # a verge turning left by 30°: the offset point moves along its normal
    v = s.VergeEstimate(t_ns=0, side="right", confidence=1.0, lookahead_m=(4.0,), lateral_m=(-2.0,), heading_rad=(math.pi / 6,))
    np.testing.assert_allclose(path_points_from_verge(v, 1.0), [[4.0 - 0.5, -2.0 + math.sqrt(3) / 2]])
    left = s.VergeEstimate(t_ns=0, side="left", confidence=1.0, lookahead_m=(4.0,), lateral_m=(2.0,), heading_rad=(0.0,))
    np.testing.assert_allclose(path_points_from_verge(left, 1.5), [[4.0, 0.5]])


def test_local_quadratic_fit_is_exact_on_a_quadratic(rng):
    x = rng.uniform(-2, 10, 60)
    y = 0.3 - 0.1 * x + 0.02 * x**2
    st = np.linspace(-1, 9, 11)
    yy, dy = local_quadratic_fit(x, y, rng.uniform(0.2, 1.0, 60), st, 2.0, ridge=0.0)
    np.testing.assert_allclose(yy, 0.3 - 0.1 * st + 0.02 * st**2, atol=1e-9)
    np.testing.assert_allclose(dy, -0.1 + 0.04 * st, atol=1e-9)


def test_path_is_the_offset_line_and_is_kept_in_the_world_frame():
    gen = PathGenerationNode(SPEC, CFG)
    verge = straight_verge(-2.0)
    for k in range(30):
        t = k * 100 * MS
        x = 0.1 * k  # the truck drives 1 m/s along +x, 0.3 m left of the path
        pose = (x, 0.3, 0.05)
        out = gen.update(t, {"vision/verge": verge_estimate(t, pose, verge), "vehicle/odometry": [odo(t, *pose, dist=x)], "ir/obstacles": None, "sonar/grid": None})["guidance/path"]
    ys = np.asarray(out.ys)
    xs = np.asarray(out.xs)
    assert out.valid and len(xs) > 20
    np.testing.assert_allclose(ys, -2.0 + CFG.path.verge_offset_m, atol=1e-6)
    assert xs[0] == pytest.approx(2.9 - SPEC.geometry.rear_overhang_m * math.cos(0.05), abs=0.05)
    assert xs[-1] - xs[0] > CFG.path.horizon_m - 0.5
    speeds = np.asarray(out.speeds_mps)
    assert speeds[0] == pytest.approx(CFG.path.cruise_speed_mps)
    assert speeds[-1] == pytest.approx(0.0)  # the profile stops at the end of what is known


def test_path_on_a_bend_follows_the_offset_circle():
    r = 15.0
    gen = PathGenerationNode(SPEC, CFG)
    verge = circle_verge(r + CFG.path.verge_offset_m, centre=(0.0, r))  # a left bend; path radius r
    for k in range(40):
        t = k * 100 * MS
        ang = 0.1 * k / r
        pose = (r * math.sin(ang), r - r * math.cos(ang), ang)
        out = gen.update(t, {"vision/verge": verge_estimate(t, pose, verge), "vehicle/odometry": [odo(t, *pose, dist=0.1 * k)], "ir/obstacles": None, "sonar/grid": None})["guidance/path"]
    radius = np.hypot(np.asarray(out.xs), np.asarray(out.ys) - r)
    assert np.max(np.abs(radius - r)) < 0.03


def test_lost_verge_shortens_the_path_then_stops():
    gen = PathGenerationNode(SPEC, CFG)
    verge = straight_verge(-2.0)
    lengths = []
    for k in range(120):
        t = k * 100 * MS
        pose = (0.1 * k, 0.0, 0.0)
        v = verge_estimate(t, pose, verge) if k < 20 else s.VergeEstimate(t_ns=t, valid=False, side="right", reason="lost")
        out = gen.update(t, {"vision/verge": v, "vehicle/odometry": [odo(t, *pose, dist=0.1 * k)], "ir/obstacles": None, "sonar/grid": None})["guidance/path"]
        lengths.append(len(out.xs))
    # while the remembered verge lasts, the path ends where memory ends (it shrinks as the truck drives)
    assert lengths[25] > lengths[45] > 0
    assert lengths[-1] == 0


def test_skirts_an_obstacle_with_clearance():
    gen = PathGenerationNode(SPEC, CFG)
    verge = straight_verge(-2.0)
    box = np.array([[6.0, -0.9], [6.8, -0.9], [6.8, -0.1], [6.0, -0.1]])  # on the road path (y = -0.5)
    for k in range(12):
        t = k * 100 * MS
        pose = (0.0, 0.0, 0.0)
        obs = s.VirtualObstacles(t_ns=t, obstacles=(s.Polygon(xs=tuple(box[:, 0]), ys=tuple(box[:, 1])),))
        out = gen.update(t, {"vision/verge": verge_estimate(t, pose, verge), "vehicle/odometry": [odo(t, *pose)], "ir/obstacles": obs, "sonar/grid": None})["guidance/path"]
    xy = np.stack([out.xs, out.ys], axis=1)
    from forkpilot.guidance.geometry import densify_polygon

    outline = densify_polygon(tuple(box[:, 0]), tuple(box[:, 1]), 0.05)
    assert gen.body_clearance(xy, outline).min() >= CFG.path.clearance_m - 0.05  # the memory is 0.1 m cells
    # it went round on the road's side (left): P passes at least half a width + clearance above the box
    assert np.max(xy[:, 1]) > -0.1 + SPEC.geometry.width_m / 2 + CFG.path.clearance_m - 0.05
    assert gen.last_status.startswith("skirting") and out.reason == gen.last_status


def test_blocked_road_stops_short_then_gives_no_path():
    verge = straight_verge(-2.0)

    def plan(wall_x):
        gen = PathGenerationNode(SPEC, CFG)
        wall = np.array([[wall_x, -3.0], [wall_x + 0.3, -3.0], [wall_x + 0.3, 4.0], [wall_x, 4.0]])  # across the road
        obs = s.VirtualObstacles(t_ns=0, obstacles=(s.Polygon(xs=tuple(wall[:, 0]), ys=tuple(wall[:, 1])),))
        out = gen.update(0, {"vision/verge": verge_estimate(0, (0, 0, 0), verge), "vehicle/odometry": [odo(0)], "ir/obstacles": obs, "sonar/grid": None})["guidance/path"]
        return gen, out

    gen, out = plan(4.0)
    assert gen.last_status == "blocked: stopping short"
    # the path ends where the front edge would come within the clearance of the wall, at zero speed
    front_end = out.xs[-1] + SPEC.geometry.front_m
    assert 4.0 - CFG.path.clearance_m - CFG.path.spacing_m <= front_end <= 4.0 - CFG.path.clearance_m + 0.1
    assert out.speeds_mps[-1] == 0.0
    gen, out = plan(2.5)  # too close to leave min_path_m
    assert out.valid and len(out.xs) == 0 and gen.last_status == "no free path"


def test_occupied_sonar_cells_are_obstacles():
    gen = PathGenerationNode(SPEC, CFG)
    verge = straight_verge(-2.0)
    cells = np.zeros((200, 200), dtype=np.float32)  # 0.1 m cells, origin (-10, -10)
    cells[94:99, 160:164] = 0.9  # x 6.0..6.4, y -0.6..-0.1: on the road path
    grid = s.OccupancyGrid(t_ns=0, origin_x_m=-10.0, origin_y_m=-10.0, resolution_m=0.1, cells=s.Array.from_numpy(cells))
    out = gen.update(0, {"vision/verge": verge_estimate(0, (0, 0, 0), verge), "vehicle/odometry": [odo(0)], "ir/obstacles": None, "sonar/grid": grid})["guidance/path"]
    assert gen.last_status.startswith("skirting")
    assert max(out.ys) > 0.3


@pytest.mark.parametrize("method", ["pure_pursuit", "stanley"])
def test_loop_converges_on_a_straight(method):
    verge = straight_verge(-2.0)
    ref = straight_verge(-0.5)
    rows, _, _ = run_loop(SPEC, CFG, verge, ref, 30.0, start=(0.0, 0.0, 0.0), method=method)
    cross = rows[:, 4]
    assert abs(cross[0]) == pytest.approx(0.5, abs=1e-3)
    assert np.max(np.abs(cross[-500:])) < 0.02  # converged within the last 5 s
    assert rows[-1, 5] == pytest.approx(CFG.path.cruise_speed_mps, abs=0.02)


@pytest.mark.parametrize("method", ["pure_pursuit", "stanley"])
def test_loop_on_a_bend(method):
    r = 15.0
    verge = circle_verge(r + CFG.path.verge_offset_m, centre=(0.0, r))
    ref = circle_verge(r, centre=(0.0, r))
    rows, _, _ = run_loop(SPEC, CFG, verge, ref, 40.0, method=method)
    cross = np.abs(rows[200:, 4])
    assert np.mean(cross) < 0.10 and np.max(cross) < 0.25


def test_loop_skirts_an_obstacle_and_returns():
    verge = straight_verge(-2.0)
    ref = straight_verge(-0.5)
    box = np.array([[15.0, -0.9], [15.8, -0.9], [15.8, -0.1], [15.0, -0.1]])
    rows, gen, _ = run_loop(SPEC, CFG, verge, ref, 40.0, obstacles=[box])
    assert rows[:, 6].min() >= 0.3  # footprint clearance [m]
    assert np.max(rows[:, 4]) > 0.8  # it moved out of the way
    assert np.max(np.abs(rows[-300:, 4])) < 0.05  # and back on the road path


def test_a_jumping_verge_is_gated_then_reacquired():
    gen = PathGenerationNode(SPEC, CFG)
    good, bad = straight_verge(-2.0), straight_verge(-0.5)  # the tracker jumps 1.5 m to a wrong edge
    k = 0

    def step(verge):
        nonlocal k
        t = k * 100 * MS
        pose = (0.1 * k, 0.0, 0.0)
        k += 1
        return gen.update(t, {"vision/verge": verge_estimate(t, pose, verge), "vehicle/odometry": [odo(t, *pose, dist=pose[0])], "ir/obstacles": None, "sonar/grid": None})["guidance/path"]

    for _ in range(20):
        step(good)
    n_jump = int(CFG.path.reacquire_s / 0.1)  # frames of the wrong edge before the memory may give way
    for _ in range(n_jump - 1):
        out = step(bad)
    assert gen.rejected_frames == n_jump - 1
    np.testing.assert_allclose(out.ys, -2.0 + CFG.path.verge_offset_m, atol=1e-6)  # the path did not move
    assert out.reason == "road"
    # the memory gives way only once the remembered road ahead has run short (last good frame saw
    # 8 m ahead; the truck drives 0.1 m per frame)
    limit = CFG.path.min_path_m + CFG.path.extrapolate_m + 2.0
    frames_until_short = int(math.ceil((8.0 - limit) / 0.1))
    for i in range(frames_until_short + 5):
        out = step(bad)
        if gen.reacquisitions:
            break
    assert gen.reacquisitions == 1
    assert frames_until_short - 2 <= i + n_jump - 1 <= frames_until_short + 3
    out = step(bad)
    assert np.asarray(out.ys)[-1] == pytest.approx(-0.5 + CFG.path.verge_offset_m, abs=1e-6)


def test_sonar_reflector_ahead_makes_the_path_skirt():
    from forkpilot.sonar.signal import point_poses

    gen = PathGenerationNode(SPEC, CFG)
    verge = straight_verge(-2.0)
    a = point_poses(SPEC)[2, 0]  # the forward sensor's end point A
    # a reflector 4.5 m ahead of A, on the road path (y = -0.5)
    th = math.atan2(-0.5 - a[1], 4.5) - a[2]
    r = 4.5 / math.cos(th)
    refl = s.Reflectors(t_ns=0, reflectors=(s.Reflector(sensor=2, r_a_m=r, r_b_m=math.inf, theta_a_rad=th),))
    out = gen.update(0, {"vision/verge": verge_estimate(0, (0, 0, 0), verge), "vehicle/odometry": [odo(0)], "ir/obstacles": None, "sonar/grid": None, "sonar/reflectors": [refl]})["guidance/path"]
    assert gen.last_status.startswith("skirting"), gen.last_status
    cell = np.array(next(iter(gen.obstacle_cells))) * 0.1 + 0.05
    assert cell == pytest.approx([a[0] + 4.5, -0.5], abs=0.08)
    assert max(out.ys) > -0.5 + 0.3


def _ir_step(gen, t, x, polys):
    """One frame with the truck at (x, 0, 0) on a straight road; ``polys`` world-frame IR outlines."""
    pose = (x, 0.0, 0.0)
    obs = tuple(s.Polygon(xs=tuple(float(v) - x for v in p[:, 0]), ys=tuple(float(v) for v in p[:, 1])) for p in polys)
    return gen.update(t, {"vision/verge": verge_estimate(t, pose, straight_verge(-2.0)), "vehicle/odometry": [odo(t, *pose, dist=x)], "ir/obstacles": s.VirtualObstacles(t_ns=t, obstacles=obs), "sonar/grid": None})


def _cells(gen):
    return np.array(sorted(gen.obstacle_cells), dtype=float).reshape(-1, 2) * 0.1 + 0.05


def test_an_obstacle_under_the_laser_plane_is_not_forgotten():
    """A low pallet is seen only where the laser plane runs near the ground (just short of where it
    meets it). Once the truck has driven on so that the pallet is under the plane, the stripe cannot
    see it: standing there for many times ir_forget_s with empty frames keeps it remembered."""
    laser = SPEC.sensors.laser
    x_ground = laser.x_m + laser.z_m / math.tan(laser.pitch_rad)
    pallet = np.array([[x_ground - 0.3, -0.7], [x_ground - 0.1, -0.7], [x_ground - 0.1, -0.3], [x_ground - 0.3, -0.3]])
    gen = PathGenerationNode(SPEC, CFG)
    _ir_step(gen, 0, 0.0, [pallet])
    n0 = len(gen.obstacle_cells)
    assert n0 > 0
    steps = int(3 * CFG.path.ir_forget_s / 0.1)
    for k in range(1, steps):
        _ir_step(gen, k * 100 * MS, min(1.5, 0.1 * k), [])  # drives 1.5 m closer, then stands
    kept = _cells(gen)
    assert len(kept) == n0 and kept[:, 0].min() >= x_ground - 0.35


def test_a_person_who_walked_away_is_forgotten_where_the_stripe_sees_again():
    """A tall obstacle met by the stripe 1.3 m closer than where the plane meets the ground walks
    1.2 m to the left (the truck stands). The cells where it stood are in the fan, no nearer than
    where it was met, so empty frames clear them one ir_forget_s after it was last met; its new
    place is kept. A cell of the old place hidden behind the person's new place would stay: here
    the bearings differ, so none is."""
    laser = SPEC.sensors.laser
    x_ground = laser.x_m + laser.z_m / math.tan(laser.pitch_rad)
    xp = x_ground - 1.3
    person = lambda y: np.array([[xp, y - 0.25], [xp + 0.5, y - 0.25], [xp + 0.5, y + 0.25], [xp, y + 0.25]])
    gen = PathGenerationNode(SPEC, CFG)
    for k in range(5):
        _ir_step(gen, k * 100 * MS, 0.0, [person(-0.6)])
    old = set(gen.obstacle_cells)
    forget_steps = int(round(CFG.path.ir_forget_s / 0.1))
    for k in range(5, 5 + forget_steps + 1):
        _ir_step(gen, k * 100 * MS, 0.0, [person(0.6)])
        t_since = (k - 4) * 0.1
        if t_since < CFG.path.ir_forget_s - 1e-9:
            assert old <= gen.obstacle_cells  # not yet forgotten
    cells = _cells(gen)
    assert len(cells) and (cells[:, 1] > 0.3).all()  # only the new place is left


def test_sonar_cells_are_cleared_by_empty_sweeps_and_kept_in_the_shadow():
    """A reflector placed 3 m ahead of the forward sensor; then sweeps whose first echo of that
    sensor is at 4.5 m (nothing nearer): after sonar_clear_sweeps of them the cell is gone, not
    before. With the first echo at 2.9 m instead (the cell in its shadow, within the margin) it stays."""
    from forkpilot.sonar.signal import point_poses

    a = point_poses(SPEC)[2, 0]
    mount = SPEC.sensors.sonar.mounts[2]

    def run(first_echo_m):
        gen = PathGenerationNode(SPEC, CFG)
        refl = s.Reflectors(t_ns=0, reflectors=(s.Reflector(sensor=2, r_a_m=3.0, r_b_m=math.inf, theta_a_rad=0.0),))
        base = {"vision/verge": verge_estimate(0, (0, 0, 0), straight_verge(-2.0)), "vehicle/odometry": [odo(0)], "ir/obstacles": None, "sonar/grid": None}
        gen.update(0, {**base, "sonar/reflectors": [refl]})
        cell = _cells(gen)[0]
        assert cell == pytest.approx([a[0] + 3.0, a[1]], abs=0.08)
        counts = []
        for k in range(1, CFG.path.sonar_clear_sweeps + 2):
            t = k * 100 * MS
            echoes = s.Echoes(t_ns=t, echoes=tuple(s.Echo(channel=8 + c, tof_s=0.0, range_m=first_echo_m, amplitude=1.0) for c in range(4)))
            gen.update(t, {**base, "vehicle/odometry": [odo(t)], "sonar/echoes": [echoes]})
            counts.append(len(gen.obstacle_cells))
        return counts, cell

    counts, cell = run(4.5)
    r_cell = math.hypot(cell[0] - mount.x_m, cell[1] - mount.y_m)
    assert r_cell < 4.5 - CFG.path.sonar_clear_margin_m
    n = CFG.path.sonar_clear_sweeps
    assert counts[: n - 1] == [1] * (n - 1) and counts[n - 1] == 0
    counts, _ = run(2.9)
    assert counts == [1] * len(counts)


def test_stale_verge_slows_then_stops_and_resumes():
    """Core level: the vision node stops publishing (a "latest" input keeps its last message). The
    path's speed is capped by the closed-form ramp of ``stale_speed_cap`` and reaches 0, and lifts
    again once a new verge arrives."""
    p = CFG.path
    gen = PathGenerationNode(SPEC, CFG)
    verge = straight_verge(-2.0)
    last = None
    caps = []
    for k in range(80):
        t = k * 100 * MS
        pose = (0.1 * k if k <= 30 else 3.0, 0.0, 0.0)  # drives 3 m, then (stopped) stands
        if k <= 20 or k >= 70:
            last = verge_estimate(t, pose, verge)
        out = gen.update(t, {"vision/verge": last, "vehicle/odometry": [odo(t, *pose, dist=pose[0])], "ir/obstacles": None, "sonar/grid": None})["guidance/path"]
        caps.append((k, max(out.speeds_mps) if out.speeds_mps else 0.0, out.reason))
    for k, vmax, reason in caps:
        age_s = (k - 20) * 0.1 if 20 < k < 70 else 0.0
        if age_s <= gen.verge_stale_s:
            assert "stale" not in reason
            continue
        driven = min(0.1 * k, 3.0) - 2.0
        ref = min(p.cruise_speed_mps * max(0.0, (p.verge_stop_s - age_s) / (p.verge_stop_s - gen.verge_stale_s)), math.sqrt(2 * p.decel_mps2 * max(0.0, p.verge_blind_m - driven)))
        assert vmax <= ref + 1e-9
        assert "verge stale" in reason
    first = next(k for k, _, reason in caps if "stale" in reason)
    assert first - 20 <= 3  # slowing within three verge periods of the last usable verge (issue 9)
    assert caps[20 + int(p.verge_stop_s / 0.1) + 1][1] == 0.0  # standing once the verge is verge_stop_s old
    assert caps[-1][1] == pytest.approx(p.cruise_speed_mps) and "stale" not in caps[-1][2]  # resumed


def test_loop_stops_when_the_vision_node_dies_and_resumes():
    """Closed loop: no new verge for 5 s at 1 m/s. Without the cap the remembered path carried the
    truck on at ~1 m/s for 4 s; now it stands within ``verge_blind_m`` of where the last verge was
    seen and drives on once the verge returns."""
    verge = straight_verge(-2.0)
    ref = straight_verge(-0.5)
    rows, _, _ = run_loop(SPEC, CFG, verge, ref, 16.0, start=(0.0, -0.5, 0.0), verge_drop_s=(5.0, 10.0))
    t, x, v = rows[:, 0], rows[:, 1], rows[:, 5]
    x_last = x[np.searchsorted(t, 5.0)]  # last verge frame at t < 5 s (10 Hz)
    during = (t > 5.0 + CFG.path.verge_stop_s + 0.5) & (t < 10.0)
    assert np.all(v[during] < 0.01)  # standing
    assert x[t < 10.0].max() - x_last <= CFG.path.verge_blind_m
    assert v[-1] == pytest.approx(CFG.path.cruise_speed_mps, abs=0.05)  # resumed
    assert np.max(np.abs(rows[:, 4])) < 0.05  # on the road path throughout


def _standing_before(gen, box, steps=15, verge_shift_after=None, k0=0):
    """The truck stands at the origin on the road path (y = -0.5 in the world); ``box`` a world
    outline given as an IR obstacle every frame. From step ``verge_shift_after`` on, the verge the
    vision reports is 1 m further left (a drifting estimate)."""
    out = None
    for k in range(k0, k0 + steps):
        t = k * 100 * MS
        pose = (0.0, -0.5, 0.0)
        shifted = verge_shift_after is not None and k >= verge_shift_after
        v = verge_estimate(t, pose, straight_verge(-1.0 if shifted else -2.0))
        poly = s.Polygon(xs=tuple(box[:, 0]), ys=tuple(box[:, 1] + 0.5))
        out = gen.update(t, {"vision/verge": v, "vehicle/odometry": [odo(t, *pose)], "ir/obstacles": s.VirtualObstacles(t_ns=t, obstacles=(poly,)), "sonar/grid": None})["guidance/path"]
    return out


def test_standing_truck_skirts_a_close_obstacle_with_a_tight_ramp():
    """A pallet 0.5 m ahead of the front edge (seen late, the truck stopped short): with the tight
    ramp offered at low speed the path gets round it, and the footprint placed along the published
    path (shapely, independent of the node's clearance code) keeps the clearance; without the
    tight ramp (tight_speed_mps = 0) there is no way round."""
    from shapely import affinity
    from shapely.geometry import Polygon, box as sbox

    g = SPEC.geometry
    front = g.length_m - g.rear_overhang_m
    pallet = np.array([[front + 0.5, -0.9], [front + 1.7, -0.9], [front + 1.7, -0.1], [front + 0.5, -0.1]])
    gen = PathGenerationNode(SPEC, CFG)
    out = _standing_before(gen, pallet)
    assert out.reason.startswith("skirting") and gen._ramp == pytest.approx(CFG.path.tight_ramp_m)
    assert max(out.speeds_mps) <= CFG.path.skirt_speed_mps + 1e-12  # skirts are driven slowly
    xy = np.stack([out.xs, out.ys], axis=1)
    heading = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
    body = sbox(-g.rear_overhang_m, -g.width_m / 2, front, g.width_m / 2)
    pal = Polygon(pallet)
    gaps = [affinity.translate(affinity.rotate(body, h, origin=(0, 0), use_radians=True), px, py).distance(pal) for (px, py), h in zip(xy, heading)]
    assert min(gaps) >= CFG.path.clearance_m - 0.05  # 0.25 m path samples: a few cm between them
    assert xy[-1, 1] - (-0.5) > 0.4 + 0.4 + g.width_m / 2  # it ends beside the pallet, on its left

    no_tight = PathGenerationNode(SPEC, CFG, overrides={"path": {"tight_speed_mps": 0.0}})
    assert not _standing_before(no_tight, pallet).reason.startswith("skirting")


def test_verge_is_not_used_while_skirting_and_the_skirt_is_distance_capped():
    """While skirting, a verge estimate that jumps 1 m (the camera looking across the road) leaves
    the remembered road path unchanged; the skirt speed cap is √(2·a·(skirt_blind_m − driven))."""
    pallet = np.array([[2.5, -0.9], [3.7, -0.9], [3.7, -0.1], [2.5, -0.1]])
    gen = PathGenerationNode(SPEC, CFG)
    _standing_before(gen, pallet, steps=10)
    assert gen.last_status.startswith("skirting")
    x = np.array([0.0, 2.0, 4.0])
    before = gen.road_fit(10 * 100 * MS, (0.0, -0.5, 0.0), x)[0]
    _standing_before(gen, pallet, steps=20, verge_shift_after=10, k0=10)
    after = gen.road_fit(10 * 100 * MS, (0.0, -0.5, 0.0), x)[0]
    np.testing.assert_allclose(after, before, atol=1e-9)
    np.testing.assert_allclose(before, 0.0, atol=0.02)  # the road path through the truck
    p = CFG.path
    seen_t, seen_d = gen._verge_seen
    cap, stale = gen.stale_speed_cap(seen_t + int(30e9), seen_d + 4.0)  # no time limit while skirting
    assert stale and cap == pytest.approx(math.sqrt(2 * p.decel_mps2 * (p.skirt_blind_m - 4.0)))
    assert gen.stale_speed_cap(seen_t + int(30e9), seen_d + p.skirt_blind_m)[0] == 0.0


def test_obstacle_close_ahead_is_not_forgotten_while_skirting():
    """A pallet 0.5 m ahead of the front edge, met by the stripe: the truck plans a skirt. Then the
    infrared frames come empty for 3 × ir_forget_s. Not skirting, the stripe's empty frames would
    clear it; skirting, no cell within skirt_keep_ahead_m of the front edge is forgotten (beside
    the truck the sensors do not cover it, and the ramp back must keep clear of it)."""
    g = SPEC.geometry
    front = g.front_m
    pallet = np.array([[front + 0.5, -0.9], [front + 1.2, -0.9], [front + 1.2, -0.1], [front + 0.5, -0.1]])
    gen = PathGenerationNode(SPEC, CFG)
    _standing_before(gen, pallet, steps=5)
    assert gen.last_status.startswith("skirting")
    near = {c for c in gen.obstacle_cells if (c[0] + 0.5) * 0.1 <= front + CFG.path.skirt_keep_ahead_m - 0.05}
    assert len(near) > 10
    steps = int(3 * CFG.path.ir_forget_s / 0.1)
    for k in range(5, 5 + steps):  # creeping on at 0.1 m/s (standing, what the sensors show empty is empty)
        t = k * 100 * MS
        x = 0.01 * (k - 5)
        gen.update(t, {"vision/verge": verge_estimate(t, (x, -0.5, 0.0), straight_verge(-2.0)), "vehicle/odometry": [odo(t, x, -0.5, 0.0, dist=x)], "ir/obstacles": s.VirtualObstacles(t_ns=t, obstacles=()), "sonar/grid": None})
    assert gen.last_status.startswith("skirting") and near <= gen.obstacle_cells
    # the same pallet, a truck that may not shift (so never skirting): the empty frames clear it
    still = PathGenerationNode(SPEC, CFG, overrides={"path": {"max_shift_left_m": 0.0, "max_shift_right_m": 0.0}})
    _standing_before(still, pallet, steps=5)
    assert not still._skirting() and len(still.obstacle_cells) > 0
    for k in range(5, 5 + steps):
        t = k * 100 * MS
        still.update(t, {"vision/verge": verge_estimate(t, (0.0, -0.5, 0.0), straight_verge(-2.0)), "vehicle/odometry": [odo(t, 0.0, -0.5, 0.0)], "ir/obstacles": s.VirtualObstacles(t_ns=t, obstacles=()), "sonar/grid": None})
    laser = SPEC.sensors.laser
    n_before = len(near)
    left = np.array(sorted(still.obstacle_cells), dtype=float).reshape(-1, 2) * 0.1 + 0.05 - np.array([0.0, -0.5])  # truck frame
    assert len(left) < n_before / 4
    # what is left lies outside the laser's fan, where the stripe never looked
    assert (np.abs(left[:, 1] - laser.y_m) > (left[:, 0] - laser.x_m) * math.tan(laser.fan_half_angle_rad) - 0.1).all()


def test_shift_is_held_while_something_alongside_is_closer_than_the_clearance():
    """Shifted 1 m left of the road path, a box 0.3 m beside the truck's rear right (inside the
    0.4 m clearance): ramping back would be "free" at the reduced clearance asked of a truck already
    too close (the ramp starts flat), but it turns the truck towards the box; the shift under way is
    held instead. With the box 1.6 m away (beyond clearance + slow band: nothing alongside) the
    truck ramps back to the road."""
    g = SPEC.geometry

    def status(gap_m):
        gen = PathGenerationNode(SPEC, CFG)
        y_truck = -0.5 + 1.0
        side = y_truck - g.width_m / 2
        box = s.Polygon(xs=(-0.2, 0.0, 0.0, -0.2), ys=(side - gap_m - 0.05 - y_truck,) * 2 + (side - gap_m - y_truck,) * 2)
        for k in range(6):
            t = k * 100 * MS
            pose = (0.0, y_truck, 0.0)
            if k == 5:  # as if a skirt had brought the truck there: the ramp under way is complete
                gen._target, gen._ramp, gen._ramp_start_m, gen._ramp_from, gen._offset_now = 1.0, CFG.path.ramp_m, -10.0, 1.0, 1.0
            ir = s.VirtualObstacles(t_ns=t, obstacles=(box,) if k == 5 else ())
            gen.update(t, {"vision/verge": verge_estimate(t, pose, straight_verge(-2.0)), "vehicle/odometry": [odo(t, *pose)], "ir/obstacles": ir, "sonar/grid": None})
        return gen.last_status

    assert status(0.3) == "skirting (shift +1.0 m)"
    assert status(1.6) == "skirting (shift +0.0 m)"  # ramping back to the road path


def test_a_walking_person_is_tracked_and_predicted_a_jittering_box_is_not(rng):
    """Infrared outlines at 10 Hz: a person (0.5 m square outline) walking across the road at
    0.6 m/s, and a box whose outline jitters by 3 cm per frame. The person's track has a velocity
    within 0.05 m/s of the true one and its outline is carried along it (predicted points reach
    0.6 × track_predict_s further on); the box makes no prediction. The planner then treats the
    person's way as blocked: with the person 3 m ahead walking towards the truck's lane the road
    path is not free."""
    p = CFG.path
    gen = PathGenerationNode(SPEC, CFG)
    sq = lambda cx, cy, h: np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])
    box0 = sq(6.0, 2.5, 0.4)
    for k in range(15):
        t = k * 100 * MS
        person = sq(3.0 + SPEC.geometry.front_m, -3.0 + 0.06 * k, 0.25)  # 0.6 m/s towards the lane (y = 0)
        box = box0 + rng.normal(0.0, 0.03, box0.shape)
        obs = tuple(s.Polygon(xs=tuple(q[:, 0]), ys=tuple(q[:, 1])) for q in (person, box))
        out = gen.update(t, {"vision/verge": verge_estimate(t, (0, 0, 0), straight_verge(-2.0)), "vehicle/odometry": [odo(t)], "ir/obstacles": s.VirtualObstacles(t_ns=t, obstacles=obs), "sonar/grid": None})["guidance/path"]
    t = 14 * 100 * MS
    moving = [tr for tr in gen._tracks if np.hypot(*tr["v"]) >= p.track_min_speed_mps]
    assert len(moving) == 1
    np.testing.assert_allclose(moving[0]["v"], [0.0, 0.6], atol=0.05)
    pred = gen.predicted_points(t)
    assert len(pred) and pred[:, 1].max() == pytest.approx(-3.0 + 0.06 * 14 + 0.25 + 0.6 * p.track_predict_s, abs=0.1)
    assert (np.abs(pred[:, 0] - (3.0 + SPEC.geometry.front_m)) <= 0.26).all()  # only the person's column
    assert not gen.last_status.startswith("road")  # its way across the lane is blocked


def _side_echoes(t, truck_x, truck_y, reflectors):
    """Sonar echoes of the default sensors for round reflectors (centre x, y, radius) in the world,
    the truck driving along +x: a sensor hears a reflector whose centre lies within its beam, at the
    range of the reflector's near surface (all four transducers alike)."""
    son = SPEC.sensors.sonar
    echoes = []
    for k, m in enumerate(son.mounts):
        ranges = []
        for cx, cy, rad in reflectors:
            dx, dy = cx - (truck_x + m.x_m), cy - (truck_y + m.y_m)
            off = math.atan2(math.sin(math.atan2(dy, dx) - m.yaw_rad), math.cos(math.atan2(dy, dx) - m.yaw_rad))
            r = math.hypot(dx, dy) - rad
            if abs(off) <= son.beam_half_angle_rad and son.min_range_m <= r <= son.max_range_m:
                ranges.append(r)
        if ranges:
            echoes += [s.Echo(channel=4 * k + c, tof_s=0.0, range_m=min(ranges), amplitude=1.0) for c in range(4)]
    return s.Echoes(t_ns=t, echoes=tuple(echoes))


def _walk_in_from_the_side(overrides=None):
    """The truck drives along its lane (y = -0.5) at 0.5 m/s; a person (radius 0.25 m) 2.1 m to the
    right of its centre line, 5 m ahead, walks across towards it at 0.6 m/s for 4 s, then back,
    outside the stripe's fan (no infrared), heard by the side sonars only; a post stands still
    2.5 m to the left. Returns per step (person y, movers {sensor: speed}, path y at the person's x
    or None when the path ends before them)."""
    gen = PathGenerationNode(SPEC, CFG, overrides=overrides)
    px, py0, rad = 5.0, -0.5 - 2.1, 0.25
    post = (4.0, -0.5 + 2.5, 0.1)
    g = SPEC.geometry
    steps = []
    for k in range(60):
        t = k * 100 * MS
        x = 0.05 * k
        py = py0 + 0.06 * k if k < 40 else py0 + 0.06 * 40 - 0.06 * (k - 40)
        echoes = _side_echoes(t, x, -0.5, [(px, py, rad), post])
        out = gen.update(t, {"vision/verge": verge_estimate(t, (x, -0.5, 0.0), straight_verge(-2.0)), "vehicle/odometry": [odo(t, x, -0.5, 0.0, x)], "ir/obstacles": None, "sonar/grid": None, "sonar/echoes": [echoes]})["guidance/path"]
        xs, ys = np.asarray(out.xs), np.asarray(out.ys)
        reaches = len(xs) > 0 and xs.max() + g.front_m > px - rad
        steps.append((py, {k_: m["speed"] for k_, m in gen._sonar_movers.items()}, float(np.interp(px, xs, ys)) if reaches else None))
    return steps


def test_a_person_walking_in_from_the_side_heard_by_the_sonar_shifts_or_stops_the_path():
    """Told from the still post (its range shrinks no faster than the truck's motion explains, so
    sensors 0 and 1 never flag it), the person is flagged on the right sensors within 1 s of being
    heard, their speed within 0.25 m/s of the true 0.6 m/s (range only: the bearing is not known).
    From then on, while they walk in, the path no longer runs through their crossing: it ends before
    it or passes it with the footprint's right side 0.3 m beyond where they will turn (y = -0.2 +
    their radius). Without the sonar tracking (control), the same path drives straight through
    (y = -0.5 at their crossing). 3 s after last heard approaching, the mover is let go."""
    g = SPEC.geometry
    steps = _walk_in_from_the_side()
    control = _walk_in_from_the_side({"path": {"sonar_track_sensors": []}})
    flagged = [k for k, (_, mv, _) in enumerate(steps) if set(mv) & {3, 4}]
    assert flagged and flagged[0] <= 10
    assert all(not set(mv) & {0, 1} for _, mv, _ in steps)
    first = steps[flagged[0]][1]
    assert max(first.values()) == pytest.approx(0.6, abs=0.25)
    turn_y = -0.2 + 0.25
    for k in range(flagged[0], 36):
        y_path = steps[k][2]
        assert y_path is None or y_path - g.width_m / 2 >= turn_y + 0.3, k
    assert all(c[2] is not None and c[2] == pytest.approx(-0.5, abs=0.05) for c in control[flagged[0]:36])
    assert not set(steps[-1][1]) & {3, 4}


def test_verge_near_the_truck_is_the_tangent_at_the_first_lookahead():
    """Followed back from the 4 m look-ahead along its heading: exact on a straight verge at any
    angle; on verge circles (R 9 m left, R 10 m right: the narrow lane's bends) it is the circle's
    tangent at 4 m (closed form), outside the verge in a left bend, < 0.4 m inside in a right one."""
    from forkpilot.guidance.path import verge_lateral_near

    front = SPEC.geometry.front_m
    line = np.stack([np.arange(-5.0, 20.0, 0.1), -1.2 + 0.2 * np.arange(-5.0, 20.0, 0.1)], axis=1)
    v = verge_estimate(0, (0.0, 0.0, 0.0), line)
    np.testing.assert_allclose(verge_lateral_near(v, np.array([0.0, front])), -1.2 + 0.2 * np.array([0.0, front]), atol=1e-3)
    for r, sign in ((9.0, 1.0), (10.0, -1.0)):
        y0 = -1.0
        centre_y = y0 + sign * r
        if sign > 0:
            verge = circle_verge(r, centre=(0.0, centre_y), start=-math.pi / 2, arc=math.pi / 2, step_m=0.02)
        else:
            verge = circle_verge(r, centre=(0.0, centre_y), start=0.0, arc=math.pi / 2, step_m=0.02)[::-1]
        v = verge_estimate(0, (0.0, 0.0, 0.0), verge)
        x1 = v.lookahead_m[0]
        # the tangent of the circle at x1, evaluated at the front edge (closed form)
        y1 = centre_y - sign * math.sqrt(r * r - x1 * x1)
        slope = sign * x1 / math.sqrt(r * r - x1 * x1)
        est = float(verge_lateral_near(v, np.array([front]))[0])
        assert est == pytest.approx(y1 + slope * (front - x1), abs=0.02)
        exact = centre_y - sign * math.sqrt(r * r - front * front)
        if sign > 0:  # bending away from a right verge: the tangent puts it further out (safe side)
            assert est < exact
        else:  # bending towards it: nearer the truck, by about (4 − x)²/2R
            assert 0.0 < est - exact < 0.4


def test_a_verge_under_the_truck_is_never_used_even_when_memory_runs_out():
    """The tracker jumps to an edge under the truck's centre line (y = +0.3 m, the footprint's side
    is at −0.55 m). Such a frame is not used: the path stays on the remembered road, and when
    that runs out the truck is stopped (no path) instead of the memory giving way to the wrong
    edge (`random:9`: the path was moved 4 m and the truck left the road). A wrong edge outside
    the footprint (−1.0 m) is still taken after ``reacquire_s`` (the gate's own rule)."""
    def drive(bad_y, frames=120):
        gen = PathGenerationNode(SPEC, CFG)
        good, bad = straight_verge(-2.0), straight_verge(bad_y)
        outs = []
        for k in range(20 + frames):
            t = k * 100 * MS
            pose = (0.1 * k, 0.0, 0.0)
            v = verge_estimate(t, pose, good if k < 20 else bad)
            outs.append(gen.update(t, {"vision/verge": v, "vehicle/odometry": [odo(t, *pose, dist=pose[0])], "ir/obstacles": None, "sonar/grid": None})["guidance/path"])
        return gen, outs

    gen, outs = drive(0.3)
    assert gen.implausible_frames == 120 and gen.reacquisitions == 0
    ys = np.concatenate([np.asarray(o.ys) for o in outs if o.ys])
    assert ys.max() < -0.5 + 0.05  # never moved towards the wrong edge
    assert not outs[-1].xs  # memory ran out: no path, the truck stops
    # the truck stands at the end: the stale-verge cap is 0 by then
    assert max(outs[-1].speeds_mps, default=0.0) == 0.0
    gen, outs = drive(-1.0)
    assert gen.implausible_frames == 0 and gen.reacquisitions == 1
    assert np.asarray(outs[-1].ys)[-1] == pytest.approx(-1.0 + CFG.path.verge_offset_m, abs=1e-6)


def test_shift_is_held_while_something_is_beside_the_front_on_the_road_side():
    """Shifted 1 m left, a box beside the truck's front right, 0.5 m from its side (outside the
    0.4 m clearance, so a ramp back is "free" on paper): ramping back would turn the front into
    it, so the shift is held and no candidate moving right is taken. With the box 1.6 m away
    (beyond clearance + slow band) or behind the rear edge, the truck ramps back to the road."""
    g = SPEC.geometry

    def status(gap_m, x0, x1):
        gen = PathGenerationNode(SPEC, CFG)
        y_truck = -0.5 + 1.0
        side = y_truck - g.width_m / 2
        box = s.Polygon(xs=(x0, x1, x1, x0), ys=(side - gap_m - 0.3 - y_truck,) * 2 + (side - gap_m - y_truck,) * 2)
        for k in range(6):
            t = k * 100 * MS
            pose = (0.0, y_truck, 0.0)
            if k == 5:
                gen._target, gen._ramp, gen._ramp_start_m, gen._ramp_from, gen._offset_now = 1.0, CFG.path.ramp_m, -10.0, 1.0, 1.0
            ir = s.VirtualObstacles(t_ns=t, obstacles=(box,) if k == 5 else ())
            out = gen.update(t, {"vision/verge": verge_estimate(t, pose, straight_verge(-2.0)), "vehicle/odometry": [odo(t, *pose)], "ir/obstacles": ir, "sonar/grid": None})["guidance/path"]
        return gen.last_status, out

    front = g.length_m - g.rear_overhang_m
    st, out = status(0.52, front - 0.4, front - 0.1)
    assert st == "skirting (shift +1.0 m)"
    np.testing.assert_allclose(out.ys, 0.5, atol=1e-6)  # the path stays on the shifted line
    assert status(1.6, front - 0.4, front - 0.1)[0] == "skirting (shift +0.0 m)"
    assert status(0.52, -0.6, -0.3)[0] == "skirting (shift +0.0 m)"  # passed (behind the rear edge): ramp back
    assert status(0.52, -0.15, 0.1)[0] == "skirting (shift +1.0 m)"  # beside P: still held


def test_a_held_shift_in_a_bend_keeps_a_free_path_from_the_truck_as_it_stands():
    """`obstacles`, the person at s = 100 m: in an R 15 m left bend, a person revealed late beside
    the truck's front right, the truck yawed 0.45 rad left of the road, its ramp out cut short at a
    planned offset of 0.4 m (a "no free path" holds the offset reached). Every candidate of the planned offset starts parallel to the
    road, so the truck would swing its front right into the person (checked below on the node's own
    candidates); the path leaves from the truck along its heading instead, the shift is not given
    back (the hold), and the footprint along the published path (shapely, independent of the
    node's clearance code) keeps the clearance."""
    from shapely import affinity
    from shapely.geometry import Polygon, box as sbox

    g = SPEC.geometry
    front = g.length_m - g.rear_overhang_m
    r = 15.0
    verge = circle_verge(r + CFG.path.verge_offset_m, centre=(0.0, r))  # path: the circle of radius r
    gen = PathGenerationNode(SPEC, CFG, overrides={"path": {"from_truck_candidates": True}})
    for k in range(30):  # drive 3 m along the road path: the bend in memory
        t = k * 100 * MS
        ang = 0.1 * k / r
        pose = (r * math.sin(ang), r - r * math.cos(ang), ang)
        gen.update(t, {"vision/verge": verge_estimate(t, pose, verge), "vehicle/odometry": [odo(t, *pose, dist=0.1 * k)], "ir/obstacles": None, "sonar/grid": None})
    ang = 3.0 / r
    normal = np.array([-math.sin(ang), math.cos(ang)])
    p = np.array([r * math.sin(ang), r - r * math.cos(ang)]) + 0.4 * normal
    pose = (float(p[0]), float(p[1]), ang + 0.45)
    person_truck = np.array([[1.5, -1.1], [2.0, -1.1], [2.0, -1.6], [1.5, -1.6]])  # front right
    poly = s.Polygon(xs=tuple(person_truck[:, 0]), ys=tuple(person_truck[:, 1]))  # IR outlines: truck frame
    gen._target, gen._ramp, gen._ramp_start_m, gen._ramp_from, gen._offset_now = 0.4, CFG.path.ramp_m, 2.2, 0.4, 0.4
    t = 30 * 100 * MS
    odometry = [odo(t, *pose, dist=3.0)]
    out = gen.update(t, {"vision/verge": verge_estimate(t, pose, verge), "vehicle/odometry": odometry, "ir/obstacles": s.VirtualObstacles(t_ns=t, obstacles=(poly,)), "sonar/grid": None})["guidance/path"]
    assert out.valid and out.reason.startswith("skirting"), out.reason
    assert gen._target >= 0.4 - 0.05  # held: no shift back towards the person's side

    xy = truck_from_world_pts(pose, np.stack([out.xs, out.ys], axis=1))
    assert abs(xy[np.argmin(np.abs(xy[:, 0]))][1]) < 0.05  # the path passes through P ...
    ahead = xy[(xy[:, 0] > 0.0) & (xy[:, 0] < 0.6)]
    assert np.all(np.abs(np.arctan2(np.diff(ahead[:, 1]), np.diff(ahead[:, 0]))) < 0.15)  # ... along the truck's heading
    heading = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
    body = sbox(-g.rear_overhang_m, -g.width_m / 2, front, g.width_m / 2)
    pers = Polygon(person_truck)
    gaps = [affinity.translate(affinity.rotate(body, h, origin=(0, 0), use_radians=True), px, py).distance(pers) for (px, py), h in zip(xy, heading)]
    assert min(gaps) >= CFG.path.clearance_m - 0.05

    # the planned-offset candidates (parallel to the road at P) all bring the body within the clearance
    x = np.arange(-g.rear_overhang_m, CFG.path.horizon_m + 1e-9, CFG.path.spacing_m)
    probe = PathGenerationNode(SPEC, CFG)
    probe.__dict__.update({k: v for k, v in gen.__dict__.items() if k not in ("_target", "_ramp", "_ramp_start_m", "_ramp_from", "_offset_now")})
    probe._target, probe._ramp, probe._ramp_start_m, probe._ramp_from, probe._offset_now = 0.4, CFG.path.ramp_m, 2.2, 0.4, 0.4
    yroad, dyroad, _ = probe.road_fit(t, pose, x)
    for d in np.arange(0.4, CFG.path.max_shift_left_m + 1e-9, 0.2):
        for ramp in (CFG.path.ramp_m, 0.6 * CFG.path.ramp_m):
            cand = probe._candidate(x, yroad, dyroad, float(d), ramp, 3.0)
            assert probe.body_clearance(cand, person_truck).min() < CFG.path.clearance_m


def truck_from_world_pts(pose, pts):
    from forkpilot.guidance.geometry import truck_from_world

    return truck_from_world(pose, pts)


def _crossing_person(x_m=12.0, y0_m=-3.5, t0_s=5.0, speed_mps=0.6, radius_m=0.25):
    """A person (16-gon of ``radius_m``) standing at (x, y0) until t0, then walking across the road
    (+y) at ``speed_mps``; returns the outline function and the centre's y at time t."""
    a = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
    ring = np.stack([radius_m * np.cos(a), radius_m * np.sin(a)], axis=1)
    centre_y = lambda t: y0_m + speed_mps * max(0.0, t - t0_s)
    return (lambda t: ring + np.array([x_m, centre_y(t)])), centre_y


def test_a_person_crossing_ahead_is_waited_for_not_skirted():
    """The lane's path at y = -0.5, the truck at 1 m/s; a person walks across it at x = 12 m at
    0.6 m/s, timed to meet the truck (their centre on the path at t = 10 s, when the truck's front
    would be there). Seen by the stripe only inside its fan and reach, they are tracked; the truck
    stops short of their way (front edge at least the clearance short of their near side, standing
    on the lane: no skirt), resumes only once their body has crossed the truck's side line and
    passes with the clearance (shapely, from the true outline). Control: with mover_yield off (the
    person's way and trail treated as obstacles to skirt) the truck stops before them too, but
    for good: their earlier outlines and their zone, outside the stripe's fan from where it stands,
    leave no free path after they have gone."""
    g = SPEC.geometry
    verge, ref = straight_verge(-2.0), straight_verge(-0.5)
    person, centre_y = _crossing_person()
    rows, gen, _ = run_loop(SPEC, CFG, verge, ref, 25.0, start=(0.0, -0.5, 0.0), movers=[person])
    t, x, cross, v, clr = rows[:, 0], rows[:, 1], rows[:, 4], rows[:, 5], rows[:, 6]
    assert gen.yields >= 1
    standing = np.nonzero((t > 6.0) & (np.abs(v) < 0.02))[0]
    assert len(standing)
    first_stand = standing[0]
    assert x[first_stand] + g.front_m <= 12.0 - 0.25 - CFG.path.clearance_m  # stopped short of their way
    assert np.abs(cross[: first_stand + 1]).max() < 0.25  # on the lane: not skirted (that would take a shift > 1 m)
    resume = first_stand + np.nonzero(v[first_stand:] > 0.1)[0][0]
    assert centre_y(t[resume]) - 0.25 > -0.5 + g.width_m / 2  # drives on once they have crossed its side
    assert clr.min() >= 0.3
    assert x[-1] - g.rear_overhang_m > 12.0 + 0.25 and v[-1] > 0.4  # past their way, on its way again

    rows_c, gen_c, _ = run_loop(SPEC, CFG, verge, ref, 25.0, start=(0.0, -0.5, 0.0), movers=[person], overrides={"path": {"mover_yield": False}})
    assert gen_c.yields == 0 and gen_c.last_status == "no free path"  # control: standing for good ...
    assert rows_c[-1, 1] + g.front_m < 12.0 - 0.25 and abs(rows_c[-1, 5]) < 0.02  # ... short of their way


def test_a_person_turning_round_in_front_of_a_waiting_truck_is_still_waited_for():
    """The crossing person of the test above turns round 0.5 m short of the lane's path (y = -1.0)
    and walks back, to and fro over 3.1 m at 0.6 m/s. At the turn their speed over the last second
    falls under the mover bar; the truck standing before them must not take them for a standing
    obstacle then (and skirt them): every path update from 0.5 s before to 1 s after their first
    turn still yields, and the clearance (shapely, true outline) stays >= 0.3 m over 22 s (later
    the truck passes the zone of their walk shifted away from it)."""
    a = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
    ring = np.stack([0.25 * np.cos(a), 0.25 * np.sin(a)], axis=1)
    y_far, y_near, t0, v = -4.1, -1.0, 5.0, 0.6  # first turn at t = 10.2 s, the truck waiting from ~9 s
    leg = (y_near - y_far) / v

    def centre_y(t):
        u = max(0.0, t - t0) % (2 * leg)
        return y_far + v * (u if u <= leg else 2 * leg - u)

    person = lambda t: ring + np.array([12.0, centre_y(t)])
    statuses = []
    rows, gen, _ = run_loop(SPEC, CFG, straight_verge(-2.0), straight_verge(-0.5), 22.0, start=(0.0, -0.5, 0.0), movers=[person], statuses=statuses)
    assert gen.yields >= 1 and rows[:, 6].min() >= 0.3
    turn = t0 + leg  # at y_near, in front of the truck
    first_yield = next(t for t, st in statuses if st.startswith("yielding"))
    assert first_yield < turn - 0.5
    window = [st for t, st in statuses if turn - 0.5 <= t <= turn + 1.0]
    assert window and all(st.startswith("yielding") for st in window), window


def test_a_coast_longer_than_the_track_is_kept_is_refused():
    from forkpilot.errors import ConfigError
    from forkpilot.guidance.config import with_overrides

    with pytest.raises(ConfigError, match="track_coast_s"):
        with_overrides(CFG, path={"track_coast_s": CFG.path.track_forget_s + 0.5})
    assert with_overrides(CFG, path={"track_coast_s": CFG.path.track_forget_s}).path.track_coast_s == CFG.path.track_forget_s


def _gap_node(absence_s: float, walker_xy=(5.0, -1.5)):
    """A node standing at the world origin (heading +x, the road along x) that lost a walking person
    (a 16-gon of 0.25 m at ``walker_xy``, walking away to the right) just now, after seeing them
    stay out of view ``absence_s`` once; returns the node and the straight course ahead."""
    gen = PathGenerationNode(SPEC, CFG)
    a = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
    ring = np.stack([0.25 * np.cos(a), 0.25 * np.sin(a)], axis=1) + np.asarray(walker_xy)
    gen._lost_walkers.append({"t": 0, "c": np.asarray(walker_xy, dtype=float), "way": np.array([0.0, -1.0]), "pts": ring, "vmax": 0.6})
    gen._walker_absences.append(absence_s)
    x = np.arange(-SPEC.geometry.rear_overhang_m, 12.0 + 1e-9, 0.05)
    return gen, np.stack([x, np.zeros_like(x)], axis=1), x


def test_gap_acceptance_against_the_closed_form_crossing():
    """The crossing of a standing truck past a lost walker's line, from rest at gap_accel_mps2 up to
    gap_speed_mps after gap_delay_s, ends where the rear edge is clearance_m past their outline
    (x = 5 + 0.25 + overhang + clearance); its time is the closed form of that motion. The walker,
    predicted out of view for gap_return_fraction of their absence and then walking back at 0.6 m/s
    (0.3 m of walking leaves their near side 0.4 m from the truck's side), allows it only when that
    return comes after the crossing: absence 12 s (back at 9 s) yes; 8 s (back at 6 s, 1.7 m walked
    back by the end) no."""
    p, g = CFG.path, SPEC.geometry
    gen, course, x = _gap_node(12.0)
    got = gen.gap_crossing(0, (0.0, 0.0, 0.0), course, x, np.zeros_like(x))
    assert got is not None
    passed_m, cross_s = got
    end_m = 5.0 + 0.25 + g.rear_overhang_m + p.clearance_m
    assert passed_m == pytest.approx(end_m, abs=0.06)
    s_acc = p.gap_speed_mps**2 / (2 * p.gap_accel_mps2)
    t_ref = p.gap_delay_s + p.gap_speed_mps / p.gap_accel_mps2 + (passed_m - s_acc) / p.gap_speed_mps
    assert cross_s == pytest.approx(t_ref, rel=1e-6)
    assert p.gap_return_fraction * 12.0 > cross_s  # the reference judgement: back only after it
    gen_short, course, x = _gap_node(8.0)
    assert p.gap_return_fraction * 8.0 + 0.3 / 0.6 < cross_s  # back, and 0.3 m on, before it ends
    assert gen_short.gap_crossing(0, (0.0, 0.0, 0.0), course, x, np.zeros_like(x)) is None


def test_no_gap_is_judged_before_an_absence_was_seen_or_while_the_walker_is_in_view():
    gen, course, x = _gap_node(12.0)
    gen._walker_absences.clear()  # one crossing seen: their walk is not known
    assert gen.gap_crossing(0, (0.0, 0.0, 0.0), course, x, np.zeros_like(x)) is None
    gen, course, x = _gap_node(12.0)
    gen._tracks.append({"walker": True, "t": 0})  # seen now: the yield watches them
    assert gen.gap_crossing(0, (0.0, 0.0, 0.0), course, x, np.zeros_like(x)) is None
