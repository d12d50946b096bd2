"""The simulator's shortcuts give the answers of the direct computations they replace: array bounds
of many solids against the per-solid ones, the collision check's motion bound against a full check
at every step, the sonar noise bank against independent draws, and same seed -> same bytes."""

from __future__ import annotations

import hashlib
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_helpers import quiet_config, straight_scenario

from forkpilot.bus import schema as s
from forkpilot.bus.schema import Pose2D
from forkpilot.sim.camera import ImagingGeometry, box_rects, sphere_rects
from forkpilot.sim.scenario import load_scenario
from forkpilot.sim.truck import CollisionChecker, TruckModel
from forkpilot.sim.world import World
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
GEOM = ImagingGeometry(SPEC.sensors.camera)

coord = st.tuples(st.floats(-20.0, 60.0), st.floats(-30.0, 30.0), st.floats(-1.0, 10.0))


@settings(max_examples=40, deadline=None)
@given(centres=st.lists(coord, min_size=1, max_size=12), radii=st.lists(st.floats(0.1, 4.0), min_size=12, max_size=12))
def test_sphere_bounds_of_many_equal_the_single_closed_form(centres, radii):
    c = np.array(centres)
    r = np.array(radii[: len(c)])
    status, r0, r1, c0, c1 = sphere_rects(GEOM, c, r)
    for i in range(len(c)):
        one = GEOM.sphere_rect(*c[i], r[i])
        if one is False:
            assert status[i] == -1
        elif one is None:
            assert status[i] == 0
        else:
            assert status[i] == 1 and (r0[i], r1[i], c0[i], c1[i]) == one


@settings(max_examples=40, deadline=None)
@given(centres=st.lists(coord, min_size=1, max_size=10), size=st.floats(0.2, 6.0), yaw=st.floats(-3.2, 3.2))
def test_box_bounds_of_many_equal_the_per_solid_projection(centres, size, yaw):
    loc = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * size / 2
    c, sn = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    corners = np.array([np.asarray(p) + loc @ rot.T for p in centres])
    status, r0, r1, c0, c1 = box_rects(GEOM, corners)
    for i in range(len(corners)):
        one = GEOM.rect_of(corners[i])
        if status[i] == -1:
            continue  # straddles the near plane: the caller clips it with rect_of itself
        if one is None:
            assert status[i] == 0
        else:
            assert status[i] == 1 and (r0[i], r1[i], c0[i], c1[i]) == one


def test_collision_motion_bound_answers_like_a_full_check_at_every_step():
    # a walking person crossing the lane ahead and a box beside it: the checker that skips queries
    # under its motion bound must report what a fresh checker (no memory) reports at every step
    obstacles = [
        {"kind": "person", "at": {"x_m": 30.0, "y_m": -6.0}, "radius_m": 0.25, "height_m": 1.7, "speed_mps": 1.2, "waypoints": [{"x_m": 30.0, "y_m": 6.0}]},
        {"kind": "box", "at": {"x_m": 18.0, "y_m": 2.2}, "length_m": 1.0, "width_m": 1.0, "height_m": 1.0},
    ]
    world = World(straight_scenario(obstacles=obstacles), quiet_config())
    cached = CollisionChecker(world)
    truck = TruckModel(SPEC, quiet_config().truck, Pose2D(0.0, 0.0, 0.0), np.random.default_rng(0))
    skipped = seen_near = 0
    for i in range(2500):
        t = i * 0.01
        truck.step(0.01, 0.05 * math.sin(0.3 * t), 14.0)
        fp = truck.footprint_world()
        before = cached._free
        got = cached.check(fp, t)
        want = CollisionChecker(world).check(fp, t)
        assert got == want, (i, got, want)
        skipped += before is not None and cached._free is before
        seen_near += math.isfinite(want[1])
    assert skipped > 100 and seen_near > 100  # both regimes were exercised


def test_sonar_noise_is_uncorrelated_from_sweep_to_sweep():
    from forkpilot.sim.ultrasonic import SweepSynthesizer
    from forkpilot.sonar.config import SonarSignalConfig

    cfg = SonarSignalConfig.default().model_copy(update={"clip_level": None})
    syn = SweepSynthesizer(20, 0.032, config=cfg, noise_rms=1.0)
    rng = np.random.default_rng(5)
    sweeps = [syn.synthesize([], rng) - syn.ringing for _ in range(6)]
    n = sweeps[0].shape[1]
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    worst = 0.0
    for a, b in zip(sweeps[:-1], sweeps[1:]):
        # each channel against itself in the next sweep, at every lag (a shifted copy of the same
        # noise, what a bank sliced at nearby offsets gives, would reach the overlap fraction)
        xc = np.fft.irfft(np.fft.rfft(a, nfft, axis=1) * np.conj(np.fft.rfft(b, nfft, axis=1)), nfft, axis=1)
        xc /= (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))[:, None]
        worst = max(worst, float(np.abs(xc).max()))
    # independent Gaussian noise: the largest of 5 x 20 x 32768 correlations of std 1/sqrt(n)
    # stays below ~5.5/sqrt(n) (the old 5-row bank shifted by < 4097 samples reached ~0.7)
    assert worst < 6.0 / math.sqrt(n)
    # channels of one sweep are independent too (zero lag), and the noise keeps its level
    for w in sweeps:
        c = np.corrcoef(w)
        assert np.abs(c[~np.eye(20, dtype=bool)]).max() < 6.0 / math.sqrt(n)
    assert abs(float(np.std(np.concatenate(sweeps))) - 1.0) < 0.01


def _digest(seed: int) -> str:
    from forkpilot.sim.nodes import SimulatorNode

    node = SimulatorNode(load_scenario("obstacles"), seed=seed)
    cmd = s.ActuatorCommand(t_ns=0, steer_rad=0.01, wheel_radps=12.0)
    h = hashlib.sha1()
    for i in range(40):
        out = node.update(i * node.period_ns, {"vehicle/drive_command": cmd})
        for k in sorted(out):
            m = out[k]
            arr = getattr(m, "image", None) or getattr(m, "waveforms", None)
            h.update(k.encode())
            h.update(arr.to_numpy().tobytes() if arr is not None else repr(m).encode())
    return h.hexdigest()


def test_same_seed_gives_the_same_bytes_and_another_seed_does_not():
    a, b, c = _digest(7), _digest(7), _digest(8)
    assert a == b
    assert a != c


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_box_hit_distance_equals_the_general_intersection(seed):
    from forkpilot.sim.world import BOX, Solid, hit_distance, intersect

    rng = np.random.default_rng(seed)
    box = Solid("box", BOX, rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3.2, 3.2), rng.uniform(0.2, 3), rng.uniform(0.2, 3), 0.0, rng.uniform(0.3, 4), 0.0, np.zeros(3), 0.5)
    o = np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(0.1, 3)])
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    want, _ = intersect(box, o, d)
    got = hit_distance(box, o, d)
    assert np.array_equal(np.isfinite(got), np.isfinite(want))
    hit = np.isfinite(want)
    np.testing.assert_allclose(got[hit], want[hit], rtol=0, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), rows=st.integers(1, 25), cols=st.integers(1, 3000))
def test_float16_conversion_equals_numpy_bit_for_bit(seed, rows, cols):
    from forkpilot.sim.nodes import to_float16

    rng = np.random.default_rng(seed)
    # every float32 bit pattern that is finite: normals, subnormals, halfway cases, overflow
    bits = rng.integers(0, 2**32, size=(rows, cols), dtype=np.uint64).astype(np.uint32)
    a = bits.view(np.float32)
    a = np.where(np.isfinite(a), a, np.float32(1.0))
    a[0, 0] = np.float32(65520.0)  # halfway to the next half: rounds to inf
    if cols > 1:
        a[0, 1] = np.float32(2.0**-25)  # halfway to the smallest subnormal: rounds to 0 (even)
    with np.errstate(over="ignore"):
        want = a.astype(np.float16)
    got = to_float16(a)
    assert got.dtype == np.float16 and got.shape == a.shape
    assert np.array_equal(got.view(np.uint16), want.view(np.uint16))


def test_flat_ground_stripe_table_equals_the_traced_stripe():
    # the laser, the IR camera and the ground are rigid with the truck: away from solids the
    # stripe comes from a table made once; it must be what tracing every fan ray gives, and
    # near solids (the obstacles' pallets, boxes, the walking person) the traced path is used
    from forkpilot.sim.bench import _poses
    from forkpilot.sim.ir import IrCamera

    world = World(load_scenario("obstacles"))
    ir = IrCamera(world)
    used = {True: 0, False: 0}
    for i, pose in enumerate(_poses(world, 80)):
        solids = world.solids_at(0.5 * i)
        got = ir.stripe(pose, 0.5 * i, solids)
        used[ir.last_stripe_flat] += 1
        want = ir._traced_stripe(pose, solids)
        assert np.array_equal(got["cols"], want["cols"]) and np.array_equal(got["ok"], want["ok"])
        np.testing.assert_allclose(got["rows"], want["rows"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(got["col_points"], want["col_points"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(got["col_peak"], want["col_peak"], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(got["col_sigma"], want["col_sigma"], rtol=1e-9)
    assert used[True] > 40 and used[False] > 3  # both paths exercised


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_vectorised_solid_cast_equals_per_pixel_general_intersection(seed):
    # trees (canopy spheres, trunks), boxes at random yaw, people and posts shorter than the
    # camera (their tops seen from above) against the general per-solid intersection of every
    # pixel's float64 ray: the same nearest solid and depth everywhere but on the few pixels
    # whose ray grazes a silhouette
    from forkpilot.sim.camera import ColourCamera, truck_to_world
    from forkpilot.sim.world import intersect

    rng = np.random.default_rng(seed)
    obstacles = []
    for _ in range(4):
        obstacles.append({"kind": "box", "at": {"x_m": float(rng.uniform(6, 30)), "y_m": float(rng.uniform(-6, 6))}, "length_m": float(rng.uniform(0.5, 3)), "width_m": float(rng.uniform(0.5, 2)), "height_m": float(rng.uniform(0.3, 3)), "yaw_deg": float(rng.uniform(-90, 90))})
    for kind in ("person", "post", "person"):
        obstacles.append({"kind": kind, "at": {"x_m": float(rng.uniform(5, 25)), "y_m": float(rng.uniform(-5, 5))}, "radius_m": float(rng.uniform(0.1, 0.4)), "height_m": float(rng.uniform(0.8, 1.7))})
    trees = [{"at": {"x_m": float(rng.uniform(8, 60)), "y_m": float(rng.choice([-1, 1]) * rng.uniform(4, 9))}} for _ in range(5)]
    world = World(straight_scenario(obstacles=obstacles, trees=trees, length_m=130.0), quiet_config())
    pose = Pose2D(0.0, float(rng.uniform(-1, 1)), float(rng.uniform(-0.2, 0.2)))
    cam = ColourCamera(world)
    _, lay = cam.radiance(pose, 0.0, layers=False)
    g = cam.geom
    c, s_ = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    d = np.stack([c * g.rays[:, 0] - s_ * g.rays[:, 1], s_ * g.rays[:, 0] + c * g.rays[:, 1], g.rays[:, 2]], axis=1)
    o = np.array([*truck_to_world(pose, g.origin[:2]), g.origin[2]])
    best = cam.ground_depth.ravel().copy()
    who = np.full(len(d), -1)
    for k, sol in enumerate(lay["solids"]):
        t, _ = intersect(sol, o, d)
        win = t < best
        best[win], who[win] = t[win], k
    got_who, got_t = lay["solid"].ravel(), lay["depth_m"].ravel()
    assert (who >= 0).sum() > 500  # the solids are in view
    differ = got_who != who
    assert differ.sum() <= 0.0005 * (who >= 0).sum() + 2
    same = ~differ & (who >= 0)
    rel = np.abs(got_t[same] / best[same] - 1.0)
    # float32 rays: ~5e-8 typically, up to ~1e-5 where a ray grazes a surface
    assert np.median(rel) < 1e-6 and rel.max() < 1e-4



def test_camera_scratch_buffers_give_the_frames_of_fresh_buffers():
    # the running camera resets its depth and solid buffers only where solids were drawn in the
    # previous frame; a sequence past trees, a building and moving people must give the bytes
    # of frames rendered with fresh buffers
    from forkpilot.sim.bench import _poses
    from forkpilot.sim.camera import ColourCamera

    world = World(load_scenario("obstacles"))
    a, b = ColourCamera(world), ColourCamera(world)
    ra, rb = np.random.default_rng(3), np.random.default_rng(3)
    drawn = 0
    for i, pose in enumerate(_poses(world, 40)):
        img_a = a.render(pose, 0.3 * i, ra)
        dn, lay = b._signal(pose, 0.3 * i, b.gain)
        img_b = b._expose_signal(dn, rb)
        assert np.array_equal(img_a, img_b), i
        drawn += int((lay["solid"] >= 0).sum() > 0)
    assert drawn > 10


def test_lazy_shadow_window_gives_the_frames_of_an_eager_one():
    # the truck-frame shadow window is drawn only when a camera sees as far as its outlines reach;
    # colour and IR frames past a walking person (a moving shadow) and with the truck's own shadow
    # must be the bytes of a window drawn at every pose
    from forkpilot.sim.bench import _poses
    from forkpilot.sim.camera import ColourCamera, _ShadowWindow
    from forkpilot.sim.ir import IrCamera

    class Eager(_ShadowWindow):
        def prepare(self, *args, **kw):
            super().prepare(*args, **kw)
            self.buffer()

    lazy_w, eager_w = World(load_scenario("obstacles")), World(load_scenario("obstacles"))
    eager_w._renderers[("shadow-window",)] = Eager()
    cams = [(ColourCamera(w), IrCamera(w), np.random.default_rng(5)) for w in (lazy_w, eager_w)]
    win = lazy_w.renderer(("shadow-window",), _ShadowWindow)
    skipped = used = 0
    for i, pose in enumerate(_poses(lazy_w, 30)):
        frames = []
        for cam, ir, rng in cams:
            frames.append((cam.render(pose, 0.4 * i, rng), ir.render(pose, 0.4 * i + 0.03, rng)))
        assert np.array_equal(frames[0][0], frames[1][0]) and np.array_equal(frames[0][1], frames[1][1]), i
        skipped += int(win.max_x_m < cams[0][0].geom.nearest_ground_x_m)
        used += int(win.max_x_m >= cams[0][1].bg_geom.nearest_ground_x_m)
    assert skipped > 5 and used > 5


def test_light_from_three_one_channel_lookups_equals_the_three_channel_table(rng):
    # the camera's ground light: three one-channel lookups of the lit code, merged, against the
    # lookup of a three-channel table in the lit code made RGB
    import cv2

    lit = rng.integers(0, 256, (97, 131)).astype(np.uint8)
    lut = rng.random((256, 3)).astype(np.float32)
    merged = cv2.merge([cv2.LUT(lit, np.ascontiguousarray(lut[:, c]).reshape(1, 256)) for c in range(3)])
    ref = cv2.LUT(cv2.cvtColor(lit, cv2.COLOR_GRAY2RGB), lut.reshape(1, 256, 3))
    assert merged.dtype == ref.dtype and np.array_equal(merged.view(np.uint32), ref.view(np.uint32))


def _solid_rects_reference(world, g, pose, solids, cam_w, max_view, half_fov):
    """solid_rects as it was before the early cull of solids nearer than nothing in the frame."""
    from forkpilot.sim.camera import candidate_rects, cone_candidates, solid_table

    if not solids:
        return []
    tab = solid_table(world, solids)
    cand, dxy = cone_candidates(g, tab, pose, cam_w, max_view, half_fov)
    if not len(cand):
        return []
    status, rect = candidate_rects(g, tab, cand, pose)
    dz = tab.zc[cand] - cam_w[2]
    near = np.maximum(np.hypot(dxy[cand], dz) - tab.r3[cand], dxy[cand] - tab.bound[cand])
    rows_kept = np.searchsorted(-g.row_far_m, -near, side="right")
    rect[1] = np.minimum(rect[1], rows_kept)
    ok = np.flatnonzero((status == 1) & (rect[1] > rect[0]))
    return [(int(cand[j]), int(rect[0, j]), int(rect[1, j]), int(rect[2, j]), int(rect[3, j])) for j in ok]


def test_solid_bounds_with_the_early_cull_equal_the_reference():
    # the colour camera (sky in view: no early cull) and the IR camera's background (ground only:
    # solids nearer than nothing in its frame dropped before their bounds), along two scenarios
    from forkpilot.sim.bench import _poses
    from forkpilot.sim.camera import ColourCamera, solid_rects, truck_to_world
    from forkpilot.sim.ir import IrCamera

    seen = {"camera": 0, "ir": 0}
    for name in ("obstacles", "shadows"):
        world = World(load_scenario(name))
        for label, g in (("camera", ColourCamera(world).geom), ("ir", IrCamera(world).bg_geom)):
            max_view = min(world.config.world.max_view_m, g.max_ground_xy_m)
            half_fov = math.atan2(max(g.mount.cx, g.mount.width - g.mount.cx), g.mount.fx) + abs(g.mount.yaw_rad) + 0.2
            for i, pose in enumerate(_poses(world, 40)):
                solids = world.solids_at(0.5 * i)
                cam_w = np.concatenate([truck_to_world(pose, g.origin[:2]), [g.origin[2]]])
                got = solid_rects(world, g, pose, solids, cam_w, max_view, half_fov)
                assert got == _solid_rects_reference(world, g, pose, solids, cam_w, max_view, half_fov), (name, label, i)
                seen[label] += len(got)
    assert seen["camera"] > 50 and seen["ir"] > 0


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 16), scale=st.floats(-3.0, 3.0), x0=st.floats(-1e4, 1e4), y0=st.floats(-1e4, 1e4))
def test_footprint_centre_is_numpy_mean_bit_for_bit(seed, n, scale, x0, y0):
    from forkpilot.sim.truck import footprint_centre

    f = np.random.default_rng(seed).normal(0.0, 10.0**scale, (n, 2)) + (x0, y0)
    assert np.array_equal(footprint_centre(f), f.mean(axis=0))


def test_camera_rows_from_the_active_zone_are_the_bytes_of_the_whole_frame():
    # render_from_row_fraction 0.5 renders only the road tracker's active zone (the lower half):
    # past trees, a building, pallets and a walking person those rows must be the bytes of the
    # whole frame's (same noise, same auto exposure), and the rows above are black
    from forkpilot.sim.bench import _poses
    from forkpilot.sim.camera import ColourCamera
    whole_w, zone_w = World(load_scenario("obstacles")), World(load_scenario("obstacles"))
    whole, zone = ColourCamera(whole_w), ColourCamera(zone_w, first_row_fraction=0.5)
    assert zone.first_row == whole.geom.shape[0] // 2 and whole.first_row == 0
    ra, rb = np.random.default_rng(7), np.random.default_rng(7)
    solid_rows = 0
    for i, pose in enumerate(_poses(whole_w, 40)):
        a = whole.render(pose, 0.3 * i, ra)
        b = zone.render(pose, 0.3 * i, rb)
        r = zone.first_row
        assert np.array_equal(a[r:], b[r:]), i
        assert whole.gain == zone.gain
        assert not b[:r].any() and a[:r].mean() > 20.0  # black, against a lit scene
        solid_rows += int((whole._scratch[1][r:] >= 0).any())
    assert solid_rows >= 1  # solids were drawn inside the zone too (2 of these 40 frames)


def test_camera_row_fraction_is_validated():
    import pytest

    from forkpilot.errors import ConfigError
    from forkpilot.sim.config import default_config, with_overrides

    with pytest.raises(ConfigError, match="render_from_row_fraction"):
        with_overrides(default_config(), camera={"render_from_row_fraction": 0.95})


def test_simulator_node_publishes_the_configured_rows():
    # the node's frames: the active zone by default (sim.yaml), whole frames with 0.0; the rows
    # both render are the same bytes
    from forkpilot.bus import schema as sch
    from forkpilot.sim.config import default_config, with_overrides
    from forkpilot.sim.nodes import SimulatorNode

    assert default_config().camera.render_from_row_fraction == 0.5
    frames = []
    # the third run: the default config with whole_frames (what a run logging the camera asks for)
    for frac, whole_frames in ((0.5, False), (0.0, False), (0.5, True)):
        node = SimulatorNode("campus", seed=4, sensors=["camera"], config=with_overrides(default_config(), camera={"render_from_row_fraction": frac}), whole_frames=whole_frames)
        cmd = sch.ActuatorCommand(t_ns=0, steer_rad=0.0, wheel_radps=10.0, source="test", limits=())
        got = []
        for k in range(31):
            out = node.update(k * 10_000_000, {"vehicle/drive_command": cmd})
            if "sensors/camera" in out:
                got.append(out["sensors/camera"].image.to_numpy())
        frames.append(got)
    assert len(frames[0]) == 4
    for zone, whole, asked in zip(*frames):
        assert zone.shape == whole.shape == (240, 320, 3)
        assert np.array_equal(zone[120:], whole[120:]) and not zone[:120].any() and whole[:120].mean() > 20
        assert np.array_equal(asked, whole)


class _Sun:
    """What the shadow window and the reach bound read of a world: the sun and a renderer cache."""

    def __init__(self, azimuth_rad: float, elevation_rad: float):
        el = elevation_rad
        self.sun_dir = np.array([math.cos(el) * math.cos(azimuth_rad), math.cos(el) * math.sin(azimuth_rad), math.sin(el)])
        self._cache: dict = {}

    def renderer(self, key, factory):
        return self._cache.setdefault(key, factory())


@settings(max_examples=80, deadline=None)
@given(heading=st.floats(-math.pi, math.pi), x=st.floats(-50.0, 50.0), y=st.floats(-50.0, 50.0), az=st.floats(-math.pi, math.pi), el=st.floats(0.1, 1.5))
def test_truck_shadow_reach_bounds_the_drawn_outline(heading, x, y, az, el):
    # the colour camera skips the shadow window when only the truck's shadow could fall in it and
    # the bound on its reach is short of the nearest ground it sees: the bound must hold at every
    # heading, for high and low suns from anywhere
    from forkpilot.sim.camera import _ShadowWindow, truck_shadow_reach_m

    world = _Sun(az, el)
    win = _ShadowWindow()
    win.prepare(world, Pose2D(x, y, heading), [], SPEC)
    reach = truck_shadow_reach_m(world, SPEC)
    assert win.max_x_m <= reach < win.max_x_m + 2.0 + SPEC.geometry.height_m / math.tan(el)


def test_skipped_shadow_window_gives_the_frames_of_a_drawn_one(monkeypatch):
    # campus has no moving solids and a sun high enough for the truck's shadow to fall short of
    # the colour camera's ground: with the skip, the frames are the bytes of frames whose window
    # is prepared every time
    import forkpilot.sim.camera as cam_mod
    from forkpilot.sim.bench import _poses
    from forkpilot.sim.camera import ColourCamera, truck_shadow_reach_m

    world = World(load_scenario("campus"))
    cam = ColourCamera(world, first_row_fraction=0.5)
    assert truck_shadow_reach_m(world, SPEC) < cam.geom.nearest_ground_x_m  # the skip is taken
    poses = _poses(world, 20)
    rng = np.random.default_rng(11)
    skipped = [cam.render(p, 0.1 * i, rng) for i, p in enumerate(poses)]
    monkeypatch.setattr(cam_mod, "truck_shadow_reach_m", lambda w, s: math.inf)
    ref_cam = ColourCamera(World(load_scenario("campus")), first_row_fraction=0.5)
    rng = np.random.default_rng(11)
    for i, p in enumerate(poses):
        assert np.array_equal(skipped[i], ref_cam.render(p, 0.1 * i, rng)), i
