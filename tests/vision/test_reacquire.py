"""The vision node's verge memory: a re-initialised verge must lie where the verge was seen.

The failure reproduced here is the one that took random:25, random:30 and random:47 off the road
(docs/vision.md, "Why three whole random roads left the road"): the truck, back from a skirt, faces
the right verge at 35°; the road-edge check drops the true verge as it comes under the truck, the
re-initialisation from the bottom-centre road prior (which then straddles the verge) finds an edge
out in the grass 2-3 m right of the true verge, and the node reports it valid. The reference is the
simulator's road geometry (the true verge in the truck frame at 4 m ahead of P).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus.schema import Array, CameraFrame, Odometry, Pose2D
from forkpilot.vision.config import RoadCheckConfig, default_config
from forkpilot.vision.node import CAMERA, ODOMETRY, VERGE, VisionNode
from forkpilot.vision.roadcheck import VergeMemory

# the memory's shipped setting (``road_check.memory_m``, docs/vision.md)
MEMORY_M = 20.0

# ---------------------------------------------------------------- the memory against closed forms

XS = np.arange(4.0, 8.01, 0.5)
ORIGIN = Pose2D(0.0, 0.0, 0.0)


def _verge(y: float) -> np.ndarray:
    """A straight verge parallel to the truck, ``y`` to its side, sampled like the node does."""
    return np.stack([XS, np.full(len(XS), y)], axis=1)


def _memory(**cfg) -> VergeMemory:
    return VergeMemory(RoadCheckConfig(**{"memory_m": MEMORY_M, **cfg}), (4.0, 8.0))


def test_offsets_are_distances_within_the_stretch_seen():
    mem = _memory()
    assert mem.add(0.0, _verge(-2.0), ORIGIN)
    q = np.array([[5.0, -1.7], [6.0, -4.0], [7.0, 3.0], [9.0, -2.0], [3.0, -2.0]])
    d = mem.offsets_m(q)
    assert d[:3] == pytest.approx([0.3, 2.0, 5.0])
    assert np.isnan(d[3:]).all()  # beyond the stretch the frame saw: not judged


def test_offset_is_the_median_of_the_older_half():
    """Four remembered frames at -2.0, -2.1, -2.2, -2.3 m: a point on -2.0 m is judged by the two
    oldest (median of 0 and 0.1 m)."""
    mem = _memory()
    for k, y in enumerate((-2.0, -2.1, -2.2, -2.3)):
        assert mem.add(0.1 * k, _verge(y), ORIGIN)
    assert mem.offsets_m(np.array([[6.0, -2.0]]))[0] == pytest.approx(0.05)


def test_a_verge_that_jumps_is_not_remembered_nor_its_track():
    mem = _memory(memory_tol_m=0.5)
    assert mem.add(0.0, _verge(-2.0), ORIGIN)
    assert not mem.add(0.1, _verge(-0.9), ORIGIN)  # 1.1 m off: an obstacle's flank, a shadow
    assert not mem.add(0.2, _verge(-2.0), ORIGIN)  # the rest of that track neither
    mem.resume()  # a re-initialisation agreed with the memory
    assert mem.add(0.3, _verge(-2.0), ORIGIN)
    assert len(mem) == 2


def test_memory_forgets_by_travel_and_by_count():
    mem = _memory(memory_m=5.0, memory_frames=3)
    mem.add(0.0, _verge(-2.0), ORIGIN)
    far = Pose2D(100.0, 0.0, 0.0)  # a stretch the first frame never saw
    mem.add(6.0, _verge(-2.0), far)
    assert len(mem) == 1
    for k in range(5):
        mem.add(6.0, _verge(-2.0), far)
    assert len(mem) == 3
    mem.add(0.0, _verge(-1.0), far)  # strays: the track is no longer remembered
    mem.prune(20.0)
    assert len(mem) == 0 and mem.add(20.0, _verge(-1.0), far)  # an empty memory trusts again
    assert _memory(memory_m=0.0).enabled is False


def test_contradiction_needs_coverage_and_one_far_point():
    mem = _memory(reacquire_tol_m=1.0, reacquire_inward_m=2.0, reacquire_points=3)
    assert mem.contradiction(VergeMemory.world_points(_verge(3.0), ORIGIN)) is None  # nothing remembered
    mem.add(0.0, _verge(-2.0), ORIGIN)
    assert mem.contradiction(VergeMemory.world_points(_verge(-2.9), ORIGIN)) is None
    assert "1.2 m outside" in mem.contradiction(VergeMemory.world_points(_verge(-3.2), ORIGIN))
    # inside the remembered verge (towards the road) the path stays on the road: not refused
    assert mem.contradiction(VergeMemory.world_points(_verge(-0.8), ORIGIN)) is None
    # ... unless farther inside than reacquire_inward_m (2 m): across the road
    assert "2.5 m inside" in mem.contradiction(VergeMemory.world_points(_verge(0.5), ORIGIN))
    # a left verge's outer side is its left
    left = VergeMemory(RoadCheckConfig(memory_m=MEMORY_M, reacquire_inward_m=2.0), (4.0, 8.0), "left")
    left.add(0.0, _verge(2.0), ORIGIN)
    assert left.contradiction(VergeMemory.world_points(_verge(3.2), ORIGIN)) is not None
    assert left.contradiction(VergeMemory.world_points(_verge(0.8), ORIGIN)) is None
    assert left.offsets_m(np.array([[6.0, 3.0], [6.0, 1.5]]), signed=True) == pytest.approx([1.0, -0.5])
    # only two points inside the stretch seen: too little evidence to refuse
    assert mem.contradiction(np.array([[7.5, 1.0], [8.0, 1.0], [9.0, 1.0], [10.0, 1.0]])) is None
    # the near end alone far off (a quadratic swinging away at 4 m) is enough
    bent = _verge(-2.0)
    bent[0, 1] = -3.5
    assert mem.contradiction(VergeMemory.world_points(bent, ORIGIN)) is not None


def _skirt_memory() -> VergeMemory:
    """A straight right verge at y = -2.75 m (world), seen from the truck driving 1.25 m inside it
    along the x axis from x = 0 to 10 m (a frame every 0.1 m): the memory before a skirt."""
    mem = _memory()
    for k in range(101):
        pose = Pose2D(0.1 * k, 0.0, 0.0)
        assert mem.add(0.1 * k, _verge(-2.75 - pose.y_m), pose)
    return mem


def test_an_obstacles_flank_is_followed_but_not_remembered():
    """The failure of ``obstacles`` at its first skirt, at the core level (docs/vision.md): a box on
    the lane near the right verge, its left flank 1.3 m inside the verge, re-acquired from a pose
    whose look-ahead the memory covers only at its near end (2 samples, below ``reacquire_points``),
    so it cannot be refused. Accepting it as the verge (the former rule: any accepted
    re-initialisation resumes remembering) puts the flank into the memory, and the true verge found
    again beside it is then refused as 1.3 m outside; with the confirmation rule the flank is
    followed but not remembered, and the true verge is accepted."""
    flank_pose = Pose2D(13.5, 0.3, 0.0)  # swerved 0.3 m left: the flank's samples at x = 17.5-21.5 m
    flank = _verge(-1.45 - flank_pose.y_m)  # world y = -1.45: 1.3 m inside the verge
    true_pose = Pose2D(14.5, 0.3, 0.0)
    true_pts = VergeMemory.world_points(_verge(-2.75 - true_pose.y_m), true_pose)
    # the reference: distances to the remembered straight verge, by hand
    mem = _skirt_memory()
    wf = VergeMemory.world_points(flank, flank_pose)
    d = mem.offsets_m(wf, signed=True)
    assert np.isfinite(d).sum() == 2 and d[np.isfinite(d)] == pytest.approx([-1.3, -1.3])
    # the former rule: accepted (too little coverage to judge), remembered, then the true verge refused
    old = _skirt_memory()
    assert old.contradiction(wf) is None
    old.resume()
    for k in range(10):  # the flank's track, 1 m of travel
        p = Pose2D(flank_pose.x_m + 0.1 * k, flank_pose.y_m, 0.0)
        assert old.add(10.0 + 3.5 + 0.1 * k, _verge(-1.45 - p.y_m), p)
    assert "1.3 m outside" in old.contradiction(true_pts)
    # the confirmation rule: the flank is accepted, not confirmed, and its track not remembered
    problem, confirmed = mem.judge(wf)
    assert problem is None and not confirmed
    mem.suspend()
    n = len(mem)
    for k in range(10):
        p = Pose2D(flank_pose.x_m + 0.1 * k, flank_pose.y_m, 0.0)
        assert not mem.add(13.5 + 0.1 * k, _verge(-1.45 - p.y_m), p)
    assert len(mem) == n
    problem, _ = mem.judge(true_pts)
    assert problem is None
    # a re-initialisation the memory covers and confirms resumes remembering
    back = Pose2D(9.0, 0.0, 0.0)
    problem, confirmed = mem.judge(VergeMemory.world_points(_verge(-2.6), back))
    assert problem is None and confirmed
    # ... but not one 0.8 m inside (accepted: below reacquire_inward_m; not confirmed: above memory_tol_m)
    assert mem.judge(VergeMemory.world_points(_verge(-1.95), back)) == (None, False)
    # an edge in the grass 1.5 m outside is refused, as before
    problem, confirmed = mem.judge(VergeMemory.world_points(_verge(-4.25), back))
    assert "1.5 m outside" in problem and not confirmed
    # ground the memory never saw (nothing covered) and an empty memory: trusted
    assert mem.judge(VergeMemory.world_points(_verge(-1.45), Pose2D(30.0, 0.0, 0.0))) == (None, True)
    assert _memory().judge(wf) == (None, True)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi),
    st.floats(4.05, 7.95), st.floats(-3.0, 3.0), st.floats(-4.0, 4.0),
)
def test_world_points_and_offsets_are_frame_free(x, y, th, ahead, side, verge_y):
    """The same truck-frame geometry seen from any pose gives the same offset (rigid motion), and
    world_points is the pose's rotation + translation (second method: complex numbers)."""
    pose = Pose2D(x, y, th)
    w = VergeMemory.world_points(np.array([[ahead, side]]), pose)
    z = complex(x, y) + complex(ahead, side) * complex(math.cos(th), math.sin(th))
    assert w[0] == pytest.approx([z.real, z.imag], abs=1e-9)
    mem = _memory()
    mem.add(0.0, _verge(verge_y), pose)
    assert mem.offsets_m(w)[0] == pytest.approx(abs(side - verge_y), abs=1e-9)


def test_the_memory_ships_on_at_its_measured_setting():
    """The closed-loop figures of docs/vision.md were measured with the memory at 20 m; the tests
    of this file judge it there."""
    assert default_config().road_check.memory_m == MEMORY_M


def test_memory_parameters_are_validated():
    from forkpilot.errors import ConfigError
    from forkpilot.vision.config import parse_config

    base = default_config().model_dump()
    base["road_check"]["reacquire_tol_m"] = 0.0
    with pytest.raises(ConfigError, match="reacquire_tol_m"):
        parse_config(base)


# ---------------------------------------------------------------- the failure, in the simulator


def _steep_approach(inside_m: float = 3.0, turn: bool = True):
    """random:30 (asphalt, dry grass both sides) from s = 320 m: 8 m straight 3.0 m inside the right
    verge (where a skirt leaves the truck), then turning right at 0.6° per 0.1 m to face the verge at
    35°, on until the truck's side is 0.6 m from the verge. Frames every 0.1 m, the odometry exact.
    Yields (camera frame, odometry, true verge y at 4 m ahead)."""
    from forkpilot.sim.camera import render_camera, world_to_truck
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.sim.world import World

    world = World(load_scenario("random:30"))
    road, hw = world.road, world.half_width_m
    traj, s, lat, h = [], 320.0, -hw + inside_m, 0.0
    for _ in range(80):
        traj.append((s, lat, h))
        s += 0.1
    while turn and h > -math.radians(35.0):
        h -= math.radians(35.0) / 60
        s, lat = s + 0.1 * math.cos(h), lat + 0.1 * math.sin(h)
        traj.append((s, lat, h))
    while turn and lat > -hw + 0.6:
        s, lat = s + 0.1 * math.cos(h), lat + 0.1 * math.sin(h)
        traj.append((s, lat, h))
    rng = np.random.default_rng(5)
    out, dist, prev = [], 0.0, None
    for k, (s, lat, h) in enumerate(traj):
        x, y, hr = (v[0] for v in road.pose_at(np.array([s])))
        pose = Pose2D(x - lat * math.sin(hr), y + lat * math.cos(hr), hr + h)
        if prev is not None:
            dist += math.hypot(pose.x_m - prev.x_m, pose.y_m - prev.y_m)
        prev = pose
        t_ns = int(1e8 * (k + 1))
        img = render_camera(world, pose, t_s=0.1 * k, rng=rng, settle=(k == 0))
        frame = CameraFrame(t_ns=t_ns, valid=True, seq=k, encoding="rgb8", image=Array.from_numpy(img))
        odom = Odometry(t_ns=t_ns, valid=True, pose=pose, speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=dist)
        sv = s + np.arange(-3.0, 25.0, 0.05)
        xv, yv, hv = road.pose_at(sv)
        pt = world_to_truck(pose, np.stack([xv + hw * np.sin(hv), yv - hw * np.cos(hv)], axis=1))
        order = np.argsort(pt[:, 0])
        out.append((frame, odom, float(np.interp(4.0, pt[order, 0], pt[order, 1]))))
    return out


def _drive(frames, memory_m: float):
    cfg = default_config()
    cfg = cfg.model_copy(update={"road_check": cfg.road_check.model_copy(update={"memory_m": memory_m})})
    node = VisionNode(cfg)
    rows = []
    for frame, odom, true4 in frames:
        v = node.update(frame.t_ns, {CAMERA: frame, ODOMETRY: odom})[VERGE]
        rows.append((v.valid, v.lateral_m[0] - true4 if v.valid else math.nan, v.reason or ""))
    return rows


@pytest.fixture(scope="module")
def steep():
    frames = _steep_approach()
    return _drive(frames, 0.0), _drive(frames, MEMORY_M)


def test_without_memory_a_wrong_reinitialisation_is_reported(steep):
    """The code before the memory: after the drop, verges 2-4 m right of the true one are reported
    valid (the path 1.5 m inside them runs off the road)."""
    old, _ = steep
    err = np.array([e for ok, e, _ in old[20:] if ok])
    assert np.nanmax(np.abs(err)) > 2.0


def test_with_memory_no_reported_verge_leaves_the_true_one(steep):
    """With the memory the same frames give no valid verge more than 1 m from the true verge at
    4 m (after the first 2 m, where the track starts from the prior with nothing remembered); the
    wrong re-initialisations are refused with the reason, and the approach is tracked as before
    until the verge comes under the truck."""
    old, new = steep
    err = np.array([e for ok, e, _ in new[20:] if ok])
    assert np.nanmax(np.abs(err)) <= 1.0, f"max error {np.nanmax(np.abs(err)):.2f} m"
    assert any("re-acquired verge lies" in r for _, _, r in new)
    # the straight and the turn up to the first drop: identical outputs (the memory only judges
    # re-initialisations)
    first_drop = next(k for k, (ok, _, r) in enumerate(old) if not ok and k >= 20)
    assert [ok for ok, _, _ in new[20:first_drop]] == [ok for ok, _, _ in old[20:first_drop]]
    assert all(ok for ok, _, _ in new[20:80])


def test_true_verge_found_again_is_accepted():
    """A drop on the straight, 1.5 m inside the verge (the track ended by hand, as a road-edge
    failure would): the next frame re-initialises onto the true verge, which agrees with the memory
    and is reported."""
    frames = _steep_approach(1.5, turn=False)[:60]
    cfg = default_config()
    node = VisionNode(cfg.model_copy(update={"road_check": cfg.road_check.model_copy(update={"memory_m": MEMORY_M})}))
    out = []
    for k, (frame, odom, true4) in enumerate(frames):
        if k == 40:
            node.tracker.drop()
        v = node.update(frame.t_ns, {CAMERA: frame, ODOMETRY: odom})[VERGE]
        out.append((v.valid, v.lateral_m[0] - true4 if v.valid else math.nan))
    assert len(node.memory) > 0
    assert all(ok for ok, _ in out[20:])
    assert max(abs(e) for _, e in out[40:]) <= 0.3


# ---------------------------------------------------------------- the obstacles failure, in the simulator

# (t [s], s [m], lateral of P [m], heading relative to the road [deg]) of the truck in ``forkpilot run
# --scenario obstacles`` from t = 12 s: the lane, the skirt round the pallet (s = 25 m) and the box
# (s = 27 m) standing on it near the right verge, the ramp back at up to 40° towards the verge, and
# the stop facing it at 13° (keyframes of the closed-loop run with the memory on, 3d3dad7)
OBSTACLES_SKIRT = (
    (12.0, 13.11, -1.40, 0.0), (19.0, 20.14, -1.40, 0.0), (19.5, 20.56, -1.39, 4.4), (20.0, 20.84, -1.35, 15.8),
    (20.5, 21.08, -1.26, 21.1), (21.5, 21.54, -1.06, 25.0), (22.5, 22.0, -0.84, 28.5), (23.5, 22.44, -0.59, 28.7),
    (24.5, 22.88, -0.38, 21.3), (25.5, 23.36, -0.23, 14.4), (26.5, 23.75, -0.14, 10.4), (28.0, 24.36, -0.05, 6.4),
    (30.0, 25.28, 0.02, 2.9), (32.0, 26.2, 0.05, 1.0), (34.0, 27.1, 0.06, -0.2), (35.5, 27.8, 0.05, -1.5),
    (36.0, 28.11, 0.02, -9.8), (36.5, 28.37, -0.07, -29.4), (37.0, 28.59, -0.22, -38.6), (37.5, 28.78, -0.39, -40.2),
    (38.5, 29.18, -0.70, -35.3), (39.5, 29.6, -0.95, -27.0), (40.5, 30.06, -1.14, -16.3), (41.0, 30.21, -1.18, -13.3),
    (44.0, 30.21, -1.18, -13.3),
)


@pytest.fixture(scope="module")
def obstacles_skirt():
    """Simulator frames every 0.1 s along OBSTACLES_SKIRT (interpolated), exact odometry, and the true
    right verge at 4 m ahead: (t, frame, odometry, true y)."""
    from forkpilot.sim.camera import render_camera, world_to_truck
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.sim.world import World

    world = World(load_scenario("obstacles"))
    road, hw = world.road, world.half_width_m
    key = np.array(OBSTACLES_SKIRT)
    rng = np.random.default_rng(5)
    out, dist, prev = [], 0.0, None
    for k, t in enumerate(np.arange(12.0, 44.0, 0.1)):
        s, lat, hd = (float(np.interp(t, key[:, 0], key[:, j])) for j in (1, 2, 3))
        x, y, hr = (v[0] for v in road.pose_at(np.array([s])))
        pose = Pose2D(x - lat * math.sin(hr), y + lat * math.cos(hr), hr + math.radians(hd))
        if prev is not None:
            dist += math.hypot(pose.x_m - prev.x_m, pose.y_m - prev.y_m)
        prev = pose
        t_ns = int(round(t * 1e9))
        img = render_camera(world, pose, t_s=float(t), rng=rng, settle=(k == 0))
        frame = CameraFrame(t_ns=t_ns, valid=True, seq=k, encoding="rgb8", image=Array.from_numpy(img))
        odom = Odometry(t_ns=t_ns, valid=True, pose=pose, speed_mps=0.5, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=dist)
        sv = s + np.arange(-3.0, 25.0, 0.05)
        xv, yv, hv = road.pose_at(sv)
        pt = world_to_truck(pose, np.stack([xv + hw * np.sin(hv), yv - hw * np.cos(hv)], axis=1))
        order = np.argsort(pt[:, 0])
        out.append((float(t), frame, odom, float(np.interp(4.0, pt[order, 0], pt[order, 1]))))
    return out


def _drive_obstacles(frames, memory_m: float, former_rule: bool = False):
    cfg = default_config()
    node = VisionNode(cfg.model_copy(update={"road_check": cfg.road_check.model_copy(update={"memory_m": memory_m})}))
    if former_rule:
        # before the confirmation rule: every accepted re-initialisation resumed remembering
        mem = node.memory
        mem.judge = lambda w: (mem.contradiction(w), mem.contradiction(w) is None)
    rows = []
    for t, frame, odom, true4 in frames:
        v = node.update(frame.t_ns, {CAMERA: frame, ODOMETRY: odom})[VERGE]
        rows.append((t, v.valid, v.lateral_m[0] - true4 if v.valid else math.nan, v.reason or ""))
    return rows


@pytest.mark.slow
def test_obstacles_flank_no_longer_blinds_the_memory(obstacles_skirt):
    """The stop of ``obstacles`` at 28.2 m with the memory on (docs/vision.md, "What stopped
    obstacles"), the node fed the frames of that skirt. With the former rule the memory takes in the
    obstacles' flanks, and once the truck stands facing the verge (t >= 41 s) the true verge found
    there is refused on every frame as lying outside where the verge was seen; without the memory
    it is reported. With the confirmation rule it is reported too, within 0.2 m of the true verge,
    and no verge reported after the skirt begins lies more than 1 m outside the true one (the
    departure case the memory is for)."""
    frames = obstacles_skirt
    tail = [k for k, (t, *_) in enumerate(frames) if t >= 41.0]
    former = _drive_obstacles(frames, MEMORY_M, former_rule=True)
    assert not any(former[k][1] for k in tail)
    assert all("re-acquired verge lies" in former[k][3] and "outside" in former[k][3] for k in tail)
    off = _drive_obstacles(frames, 0.0)
    assert all(off[k][1] for k in tail)
    new = _drive_obstacles(frames, MEMORY_M)
    assert all(new[k][1] for k in tail), [new[k][3] for k in tail if not new[k][1]][:3]
    assert max(abs(new[k][2]) for k in tail) <= 0.2
    outside = [e for t, ok, e, _ in new if ok and t >= 19.0 and e < -1.0]
    assert not outside, outside[:5]


def _offsets_frame_by_frame(mem: VergeMemory, world_pts: np.ndarray, signed: bool = False) -> np.ndarray:
    """The memory's offsets one remembered frame at a time (the form before the padded arrays):
    the reference the all-frames form must equal bit for bit."""
    q = np.asarray(world_pts, dtype=float).reshape(-1, 2)
    out = np.full(len(q), np.nan)
    lo, hi = mem.span_m
    per_frame = np.full((len(mem._frames), len(q)), np.nan)
    for f, (_, (x0, y0, th), g) in enumerate(mem._frames):
        c, s = math.cos(th), math.sin(th)
        dx, dy = q[:, 0] - x0, q[:, 1] - y0
        xq, yq = c * dx + s * dy, -s * dx + c * dy
        seen = (xq >= lo) & (xq <= hi)
        if not seen.any():
            continue
        a, ab = g[:-1], g[1:] - g[:-1]
        L2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
        pq = np.stack([xq[seen], yq[seen]], axis=1)
        t = np.clip(((pq[:, None, :] - a[None]) * ab[None]).sum(axis=2) / L2[None], 0.0, 1.0)
        near = a[None] + t[..., None] * ab[None]
        dist = np.sqrt(((pq[:, None, :] - near) ** 2).sum(axis=2))
        k = dist.argmin(axis=1)
        best = dist[np.arange(len(pq)), k]
        if signed:
            aq = pq - a[k]
            cross = ab[k, 0] * aq[:, 1] - ab[k, 1] * aq[:, 0]
            best = np.where(cross * mem._outward >= 0.0, best, -best)
        per_frame[f, seen] = best
    for i in np.nonzero(np.isfinite(per_frame).any(axis=0))[0]:
        d = per_frame[:, i]
        d = d[np.isfinite(d)]
        out[i] = float(np.median(d[: (len(d) + 1) // 2]))
    return out


@pytest.mark.parametrize("samples", [None, 9])
def test_all_frames_at_once_equals_frame_by_frame(rng, samples):
    """A memory of frames with 2-12 samples each (``samples`` None: the padded arrays) or 9 each
    (the node's usual whole span: stacked as they are) along a wandering verge, seen from a truck
    driving and turning, queried at points around it: the all-frames offsets (plain and signed)
    equal the frame-at-a-time reference bit for bit, also after frames are forgotten."""
    mem = _memory(memory_m=6.0, memory_frames=40, memory_tol_m=10.0)
    x = y = th = dist = 0.0
    checked = 0
    for step in range(120):
        th += rng.normal(0.0, 0.03)
        x, y, dist = x + 0.1 * math.cos(th), y + 0.1 * math.sin(th), dist + 0.1
        n = int(rng.integers(2, 13)) if samples is None else samples
        xs = np.sort(rng.uniform(4.0, 8.0, n))
        g = np.stack([xs, -2.0 + 0.3 * np.sin(xs + step * 0.05) + rng.normal(0.0, 0.05, n)], axis=1)
        pose = Pose2D(x, y, th)
        assert mem.add(dist, g, pose)
        if step % 7 == 0:
            q = VergeMemory.world_points(np.stack([rng.uniform(2.0, 10.0, 15), rng.uniform(-5.0, 1.0, 15)], axis=1), pose)
            for signed in (False, True):
                got, ref = mem.offsets_m(q, signed=signed), _offsets_frame_by_frame(mem, q, signed=signed)
                assert np.array_equal(got, ref, equal_nan=True)
                checked += int(np.isfinite(ref).sum())
    assert len(mem) < 120 and checked > 100  # frames were forgotten, and many points judged
