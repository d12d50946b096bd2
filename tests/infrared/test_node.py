"""The infrared node on IR images rendered from the spec's mounts (as the simulator renders them)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forkpilot.bus.schema import Array, CommandProposal, LaserImage, Odometry, Points3D, Pose2D, Preeminence, VirtualObstacles
from forkpilot.infrared.node import InfraredNode
from forkpilot.infrared.triangulate import plane_camera_from_spec
from forkpilot.vehicle.mounts import laser_plane_truck
from forkpilot.vehicle.spec import default_spec
from forkpilot.infrared.synthetic import render_scene_truck

SPEC = default_spec()
MOUNT = SPEC.sensors.ir_camera
PLANE_T = laser_plane_truck(SPEC.sensors.laser)
X_GROUND = -PLANE_T[1] / PLANE_T[0][0]  # where the laser plane meets flat ground (z = 0, closed form)
FRONT = max(x for x, _ in SPEC.geometry.footprint)


def _laser(img, t_ns=1_000_000_000, on=True, valid=True):
    return LaserImage(t_ns=t_ns, valid=valid, image=Array.from_numpy(img), laser_on=on)


def _odo(x=0.0, y=0.0, th=0.0, t_ns=1_000_000_000):
    return Odometry(t_ns=t_ns, pose=Pose2D(x, y, th), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=x)


def _run(node, img, odo=None, t_ns=1_000_000_000, **kw):
    out = node.update(t_ns, {"sensors/laser": [_laser(img, t_ns, **kw)], "vehicle/odometry": odo})
    return {k: v[-1] for k, v in out.items()}


@pytest.fixture(scope="module")
def ground_img():
    return render_scene_truck(MOUNT, PLANE_T, [], rng=np.random.default_rng(1))


@pytest.fixture(scope="module")
def box_img():
    # a 0.6 m wide, 0.5 m tall box 1.5 m ahead of the truck's front
    return render_scene_truck(MOUNT, PLANE_T, [(FRONT + 1.5, -0.3, FRONT + 2.0, 0.3, 0.5)], rng=np.random.default_rng(2))


def test_flat_ground_points_and_clear_proposal(ground_img):
    node = InfraredNode()
    assert node.inputs == {"sensors/laser": "queue", "vehicle/odometry": "latest"}
    out = _run(node, ground_img, _odo())
    pts = out["ir/points"].points.to_numpy()
    assert isinstance(out["ir/points"], Points3D) and out["ir/points"].frame == "truck"
    assert len(pts) > 500
    assert np.max(np.abs(pts[:, 2])) < 0.01  # on the ground within 1 cm
    assert np.median(np.abs(pts[:, 0] - X_GROUND)) < 0.01
    obs = out["ir/obstacles"]
    assert isinstance(obs, VirtualObstacles) and obs.valid and not obs.obstacles and obs.nearest_m == np.inf
    prop = out["ir/proposal"]
    assert prop.valid and not prop.stop and prop.reason.startswith("clear")
    assert prop.preeminence == int(Preeminence.INFRARED)
    assert prop.curvature_1pm == pytest.approx(0.0)


def test_box_ahead_is_an_obstacle_and_is_avoided(box_img):
    node = InfraredNode()
    out = _run(node, box_img, _odo())
    obs = out["ir/obstacles"]
    assert len(obs.obstacles) == 1 and len(obs.grown) == 1
    assert obs.nearest_m == pytest.approx(1.5, abs=0.03)
    xs = np.array(obs.obstacles[0].xs)
    ys = np.array(obs.obstacles[0].ys)
    assert xs.min() == pytest.approx(FRONT + 1.5, abs=0.03)
    assert ys.min() == pytest.approx(-0.3, abs=0.03) and ys.max() == pytest.approx(0.3, abs=0.03)
    sec = obs.sectors.to_numpy()
    ahead = (sec[:, 0] <= 0.0) & (sec[:, 1] > 0.0)  # the sector straight ahead of the front edge
    assert sec[ahead, 2][0] == 1.0 and sec[ahead, 3][0] == pytest.approx(1.5, abs=0.03)
    assert (sec[:, 2] == 0.0).any()  # and the ground beside the box is vacant
    prop = out["ir/proposal"]
    assert prop.valid and not prop.stop and abs(prop.curvature_1pm) > 0.2
    assert prop.speed_mps == pytest.approx(node.config.node.slow_speed_mps)


def test_wall_ahead_means_stop():
    img = render_scene_truck(MOUNT, PLANE_T, [(FRONT + 0.8, -5.0, FRONT + 1.0, 5.0, 1.0)], rng=np.random.default_rng(3))
    out = _run(InfraredNode(), img, _odo())
    prop = out["ir/proposal"]
    assert prop.valid and prop.stop and prop.speed_mps == 0.0
    assert out["ir/obstacles"].nearest_m == pytest.approx(0.8, abs=0.03)


def test_no_stripe_is_invalid_not_a_crash():
    node = InfraredNode()
    for img in (np.zeros((480, 640), np.uint8), np.full((480, 640), 255, np.uint8)):
        out = _run(node, img)
        assert not out["ir/proposal"].valid and "stripe" in out["ir/proposal"].reason
        assert not out["ir/points"].valid and not out["ir/obstacles"].valid
    # a colour array and a driver-invalid frame: degraded, never raised
    out = _run(node, np.zeros((48, 64, 3), np.uint8))
    assert not out["ir/proposal"].valid
    out = _run(node, np.zeros((48, 64), np.uint8), valid=False)
    assert not out["ir/proposal"].valid
    out = _run(node, np.zeros((0, 640), np.uint8))
    assert not out["ir/proposal"].valid
    out = _run(node, np.zeros((240, 320), np.uint8))  # not the size of the camera model
    assert not out["ir/proposal"].valid and "320x240" in out["ir/proposal"].reason
    assert node.update(6, {"sensors/laser": [], "vehicle/odometry": None}) == {}


def test_laser_off_frame_is_subtracted(ground_img, rng):
    ambient = np.zeros((480, 640))
    ambient[300:303, :] = 200.0  # a bright shelf edge that is not the laser (the ground stripe is near row 147)
    off = np.clip(8 + ambient + rng.normal(0, 1.5, ambient.shape), 0, 255).astype(np.uint8)
    on = np.clip(ground_img.astype(float) + ambient, 0, 255).astype(np.uint8)
    naive = _run(InfraredNode(), on)
    node = InfraredNode()
    node.update(1, {"sensors/laser": [_laser(off, 1, on=False)], "vehicle/odometry": None})
    out = _run(node, on)
    pts = out["ir/points"].points.to_numpy()
    assert np.max(np.abs(pts[:, 2])) < 0.01
    naive_pts = naive["ir/points"].points.to_numpy()
    assert np.max(np.abs(naive_pts[:, 2])) > 0.1  # without the off frame the shelf edge is taken


def test_remembered_obstacle_follows_odometry(box_img, ground_img):
    node = InfraredNode()
    _run(node, box_img, _odo(0.0), t_ns=1_000_000_000)
    # 0.5 s later the truck has moved 0.5 m and the box is no longer under the stripe
    out = _run(node, ground_img, _odo(0.5, t_ns=1_500_000_000), t_ns=1_500_000_000)
    obs = out["ir/obstacles"]
    assert len(obs.obstacles) == 1
    assert obs.nearest_m == pytest.approx(1.0, abs=0.03)
    # beyond the memory horizon it is forgotten
    late = int(1e9 + node.config.node.memory_s * 1e9 + 2e8)
    out = _run(node, ground_img, _odo(0.5, t_ns=late), t_ns=late)
    assert not out["ir/obstacles"].obstacles


def test_node_from_laser_file_matches_spec_plane(tmp_path, box_img):
    path = tmp_path / "laser.json"
    path.write_text(json.dumps({"plane": list(plane_camera_from_spec(SPEC)), "rms_m": 0.0, "n_points": 0, "n_poses": 0}))
    a = _run(InfraredNode.from_files(laser_file=path), box_img)
    b = _run(InfraredNode(), box_img)
    np.testing.assert_allclose(a["ir/points"].points.to_numpy(), b["ir/points"].points.to_numpy(), atol=1e-6)


def test_latest_mode_and_proposal_expiry(ground_img):
    from forkpilot.infrared.config import default_config, with_overrides

    cfg = with_overrides(default_config(), "node", laser_mode="latest")
    node = InfraredNode(config=cfg)
    assert node.inputs["sensors/laser"] == "latest"
    out = node.update(7, {"sensors/laser": _laser(ground_img, 7), "vehicle/odometry": None})
    prop = out["ir/proposal"][0]
    assert isinstance(prop, CommandProposal)
    assert prop.expiry_ns == 7 + int(cfg.node.expiry_s * 1e9)


def test_graph_style_construction_from_paths(tmp_path, box_img):
    from forkpilot.infrared.config import default_config_text
    from forkpilot.vehicle.spec import default_spec_text

    (tmp_path / "truck.yaml").write_text(default_spec_text())
    (tmp_path / "ir.yaml").write_text(default_config_text().replace("safety_distance_m: 2.5", "safety_distance_m: 1.0"))
    laser = tmp_path / "laser.json"
    laser.write_text(json.dumps({"plane": list(plane_camera_from_spec(SPEC))}))
    node = InfraredNode(spec=str(tmp_path / "truck.yaml"), config=str(tmp_path / "ir.yaml"), laser_file=str(laser))
    out = _run(node, box_img)
    # the box 1.5 m ahead is outside a 1.0 m safety distance: clear
    assert out["ir/obstacles"].safety_distance_m == 1.0
    assert out["ir/proposal"].reason.startswith("clear")
    from forkpilot.errors import ConfigError

    with pytest.raises(ConfigError):
        InfraredNode(config=str(tmp_path / "missing.yaml"))


def test_obstacle_beside_the_course_leaves_road_following_in_charge():
    # 2.3 m ahead of the front and 0.4 m clear of its side: inside the safety distance, off the course
    img = render_scene_truck(MOUNT, PLANE_T, [(FRONT + 2.3, 0.95, FRONT + 2.7, 1.4, 0.5)], rng=np.random.default_rng(4))
    out = _run(InfraredNode(), img, _odo())
    obs = out["ir/obstacles"]
    assert len(obs.obstacles) == 1 and obs.nearest_m < obs.safety_distance_m
    prop = out["ir/proposal"]
    assert prop.valid and not prop.stop
    assert prop.reason.startswith("clear: present course free")
    assert prop.curvature_1pm == pytest.approx(0.0)


def test_simulator_frames_agree_with_the_spec_plane():
    # contract with the simulator: it renders the IR image from the same mounts and laser plane
    sim_ir = pytest.importorskip("forkpilot.sim.ir")
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.sim.world import World

    world = World(load_scenario("obstacles"))
    start = load_scenario("obstacles").road
    # 10 m along the first (straight) segment, in the right lane, nothing within 6 m ahead
    pose = Pose2D(start.start_x_m + 10.0, start.start_y_m - start.width_m / 4, np.radians(start.start_heading_deg))
    img = sim_ir.render_ir(world, pose, 0.0, np.random.default_rng(0))
    out = _run(InfraredNode(), img)
    pts = out["ir/points"].points.to_numpy()
    assert len(pts) > 400
    assert np.percentile(np.abs(pts[:, 2]), 95) < 0.01
    assert np.median(pts[:, 0]) == pytest.approx(X_GROUND, abs=0.02)
    assert out["ir/proposal"].reason.startswith("clear")


def test_approach_to_a_low_box_is_remembered_once_the_stripe_passes_over_it():
    # a 0.2 m box, face 4.0 m ahead of P; the truck drives 0.25 m per frame towards it. The stripe
    # clears the box once its far edge is nearer than 2.74 m (plane height 0.2 m there)
    node = InfraredNode()
    seen = []
    for i in range(9):
        x = 0.25 * i
        face = 4.0 - x
        img = render_scene_truck(MOUNT, PLANE_T, [(face, -0.3, face + 0.5, 0.3, 0.2)], rng=np.random.default_rng(10 + i))
        t_ns = 1_000_000_000 + i * 100_000_000
        out = _run(node, img, _odo(x, t_ns=t_ns), t_ns=t_ns)
        seen.append(out["ir/obstacles"].nearest_m)
    # the last frames see only ground under the stripe, yet the box stays where odometry puts it
    assert seen[-1] == pytest.approx(4.0 - 0.25 * 8 - FRONT, abs=0.05)
    assert all(b <= a + 0.02 for a, b in zip(seen, seen[1:]))  # it only gets nearer
    fresh = _run(InfraredNode(), img)  # the same last frame without the memory
    assert not fresh["ir/obstacles"].obstacles


def test_unexpected_failure_inside_a_frame_degrades_to_invalid(ground_img, monkeypatch):
    node = InfraredNode()

    def boom(*a, **k):
        raise RuntimeError("simulated fault")

    monkeypatch.setattr("forkpilot.infrared.node.build_virtual_space", boom)
    out = _run(node, ground_img, _odo())
    assert not out["ir/proposal"].valid and "simulated fault" in out["ir/proposal"].reason
    # steering at 90 degrees: the present course's curvature stays finite
    monkeypatch.undo()
    odo = Odometry(t_ns=1, pose=Pose2D(0, 0, 0), speed_mps=0.0, yaw_rate_radps=0.0, steer_rad=np.pi / 2, distance_m=0.0)
    out = _run(node, ground_img, odo)
    assert np.isfinite(out["ir/proposal"].curvature_1pm) and abs(out["ir/proposal"].curvature_1pm) <= 10.0
