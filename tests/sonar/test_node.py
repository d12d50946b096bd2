"""The ultrasonic node: a pure core fed with simulated sweeps and odometry; bad inputs degrade to
valid=False with a reason, never a crash; the corridor map against ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.bus.registry import TOPICS
from forkpilot.sonar import corridor as cw
from forkpilot.sonar.config import default_config
from forkpilot.sonar.node import SonarNode, sectors_nearest
from forkpilot.sonar.signal import speed_of_sound_mps, synthesize_sweep
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
CFG = default_config()
C = speed_of_sound_mps(20.0)


def _sweep(world, pose, rng, t_ns, seq=0, with_pose=False):
    arr = cw.sweep_arrivals(world, pose, SPEC, C)
    wf = synthesize_sweep(arr, 20, 0.03, rng, CFG.signal)
    return s.SonarSweep(t_ns=t_ns, waveforms=s.Array.from_numpy(wf), fs_hz=CFG.signal.fs_hz, emitters=(0, 3), seq=seq, pose=s.Pose2D(*pose) if with_pose else None)


def _odom(pose, t_ns):
    return s.Odometry(t_ns=t_ns, pose=s.Pose2D(*pose), speed_mps=0.5, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.0)


def test_declared_contract_matches_the_registry():
    node = SonarNode()
    assert isinstance(node, NodeCore)
    assert node.inputs == {"sensors/sonar": "queue", "vehicle/odometry": "latest"}
    for topic in node.outputs:
        assert topic in TOPICS
    assert TOPICS["sonar/proposal"].type is s.CommandProposal


def test_obstacle_ahead_stop_and_avoid(rng):
    # a box straight ahead of the truck: front edge at x = 1.7 - 0.2 = 1.5 m
    for dist, stop in ((0.45, True), (1.4, False)):
        x0 = SPEC.geometry.front_m + dist
        world = cw.World(tuple(cw.corridor(30, 20, ((x0, -0.3, x0 + 0.6, 0.3),)).segments[3:]), tuple(cw.corridor(30, 20, ((x0, -0.3, x0 + 0.6, 0.3),)).edges))
        node = SonarNode()
        pose = (0.0, 0.0, 0.0)
        out = node.update(100_000_000, {"sensors/sonar": [_sweep(world, pose, rng, 100_000_000)], "vehicle/odometry": _odom(pose, 100_000_000)})
        p = out["sonar/proposal"]
        assert p.valid and p.preeminence == int(s.Preeminence.ULTRASONIC)
        assert p.stop == stop
        if not stop:
            assert p.speed_mps == pytest.approx(CFG.node.avoid_speed_mps)
            assert p.curvature_1pm != 0.0
        assert p.expiry_ns > 100_000_000
        # the nearest obstacle ahead matches the geometry within 2 cm
        centre = node.sectors[2]
        assert centre == pytest.approx(dist, abs=0.02)
        refl = out["sonar/reflectors"][0]
        assert refl.valid and any(r.sensor == 2 for r in refl.reflectors)
        # every echo names its emitter: R1 or R4 of the receiving channel's sensor
        echoes = out["sonar/echoes"][0].echoes
        assert echoes and all(e.emitter in (4 * (e.channel // 4), 4 * (e.channel // 4) + 3) for e in echoes)


def test_clear_road_gives_an_invalid_proposal(rng):
    node = SonarNode()
    pose = (0.0, 0.0, 0.0)
    out = node.update(1, {"sensors/sonar": [_sweep(cw.World((), ()), pose, rng, 1)], "vehicle/odometry": _odom(pose, 1)})
    assert not out["sonar/proposal"].valid and out["sonar/proposal"].reason == "clear"
    assert out["sonar/echoes"][0].echoes == ()


def test_bad_inputs_degrade_safely(rng):
    node = SonarNode()
    # wrong channel count
    bad = s.SonarSweep(t_ns=5, waveforms=s.Array.from_numpy(np.zeros((3, 100), np.float32)), fs_hz=500000.0)
    out = node.update(10, {"sensors/sonar": [bad], "vehicle/odometry": None})
    assert out["sonar/echoes"][0].valid is False
    assert out["sonar/proposal"].valid is False
    # a sampling rate too low for the carrier
    slow = s.SonarSweep(t_ns=6, waveforms=s.Array.from_numpy(np.zeros((20, 1000), np.float32)), fs_hz=50000.0)
    out = node.update(11, {"sensors/sonar": [slow], "vehicle/odometry": None})
    assert out["sonar/echoes"][0].valid is False
    # NaN samples on a channel: the other channels still measure
    sw = _sweep(cw.corridor(10, 4), (1.0, 0.0, 0.0), rng, 20)
    wf = sw.waveforms.to_numpy().copy()
    wf[7, 100:200] = np.nan
    sw2 = s.SonarSweep(t_ns=20, waveforms=s.Array.from_numpy(wf), fs_hz=sw.fs_hz)
    out = node.update(30, {"sensors/sonar": [sw2], "vehicle/odometry": _odom((1.0, 0.0, 0.0), 20)})
    assert out["sonar/echoes"][0].valid is False
    assert all(e.channel != 7 for e in out["sonar/echoes"][0].echoes)
    # no odometry: no map update, proposal invalid with the reason
    node2 = SonarNode()
    out = node2.update(40, {"sensors/sonar": [_sweep(cw.corridor(10, 4), (1.0, 0.0, 0.0), rng, 40)], "vehicle/odometry": None})
    assert not out["sonar/proposal"].valid and "odometry" in out["sonar/proposal"].reason
    assert node2.pipeline.grid.updates == 0


def test_node_is_deterministic(rng):
    world = cw.default_corridor()
    sweeps = [_sweep(world, (x, 0.0, 0.2), np.random.default_rng(int(x * 10)), int(x * 1e9), with_pose=True) for x in (2.0, 2.5)]

    def run():
        node = SonarNode()
        outs = [node.update(sw.t_ns, {"sensors/sonar": [sw], "vehicle/odometry": _odom((2.0, 0.0, 0.2), sw.t_ns)}) for sw in sweeps]
        return [(o["sonar/proposal"], o["sonar/reflectors"]) for o in outs], node.pipeline.grid.cv.copy()

    a, ga = run()
    b, gb = run()
    assert a == b and np.array_equal(ga, gb)


def test_sectors_nearest_closed_form():
    pts = np.array([[3.0, 0.0], [2.0, 2.0], [2.0, -1.0]])
    out = sectors_nearest(pts, 1.5, (-90, -45, -15, 15, 45, 90))
    assert out[2] == pytest.approx(1.5)
    assert out[4] == pytest.approx(math.hypot(0.5, 2.0))  # bearing 76° -> sector 45..90
    assert out[0] == pytest.approx(math.hypot(0.5, 1.0))  # bearing -63° -> sector -90..-45
    assert out[1] == out[3] == math.inf


@pytest.mark.slow
def test_corridor_map_against_ground_truth():
    """Whole chain along the weaving path: walls and boxes on the map where they are."""
    from forkpilot.sonar.evaluate import corridor_run

    pipe, world, m = corridor_run(np.random.default_rng(1), step_m=0.2)
    assert m["free_correct"] >= 0.95
    assert m["occupied_correct_within_1_cell"] >= 0.6
    assert m["occupied_median_dist_cells"] <= 1.0
    for b in m["boxes"]:
        assert b["occupied_cells_on_box"] >= 10


def test_published_grid_is_the_grid_at_publication(rng):
    """Every published grid holds the HAM grid's cells at that instant, whether they changed since
    the last publication (a reflector seen) or not (clear road, the cached copy), and a
    publication is never changed by later sweeps."""
    world = cw.default_corridor()
    node = SonarNode()
    published = []
    for k in range(12):
        t = (k + 1) * 300_000_000  # > grid_period_s / 2: a grid at most every other step
        clear = k % 6 < 4  # four steps of empty air, then two of corridor
        sw = _sweep(cw.World((), ()) if clear else world, (2.0 + 0.1 * k, 0.0, 0.2), rng, t, with_pose=True)
        out = node.update(t, {"sensors/sonar": [sw], "vehicle/odometry": _odom((2.0 + 0.1 * k, 0.0, 0.2), t)})
        if "sonar/grid" in out:
            g = out["sonar/grid"]
            assert g.cells.to_numpy().tobytes() == node.pipeline.grid.cv.tobytes()
            assert (g.origin_x_m, g.origin_y_m) == node.pipeline.grid.origin
            published.append((g, node.pipeline.grid.cv.copy()))
    assert len(published) >= 6
    # later sweeps wrote into the grid, never into what was already published
    assert all(np.array_equal(g.cells.to_numpy(), snap) for g, snap in published)
    assert not all(np.array_equal(published[0][1], snap) for _, snap in published[1:])
    # a grid untouched since the previous publication goes out as the same (immutable) cells
    assert any(a.cells is b.cells for (a, _), (b, _) in zip(published, published[1:]))
