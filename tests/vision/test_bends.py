"""The paper tracker through a tight bend towards the verge it follows (simulator frames).

With the vehicle's camera the inner verge of an R 12 m road bend leaves the image for most of
the bend; the tracker holds its prediction while the road reaches the image border where the
prediction lies (``VergeTracker._beyond_border``). The reference is the simulator's own road
geometry: the true verge in the truck frame at 4 m and 6 m ahead of P.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from forkpilot.bus.schema import Pose2D
from forkpilot.vehicle.spec import default_spec
from forkpilot.vision.config import default_config
from forkpilot.vision.ground import lateral_heading
from forkpilot.vision.pipeline import VergeTracker

BEND = {
    "name": "bend12",
    "description": "straight, R 12 m right bend of 90 deg, straight",
    "road": {
        "width_m": 5.5, "closed": False, "surface": "asphalt", "verge_left": "grass", "verge_right": "grass",
        "traffic": "right", "segments": [{"straight_m": 30.0}, {"radius_m": 12.0, "angle_deg": -90.0}, {"straight_m": 30.0}],
    },
    "sun": {"azimuth_deg": 120.0, "elevation_deg": 50.0, "irradiance": 1.0},
    "sky": {"irradiance": 0.25},
    "start": {"s_m": 2.0},
    "texture_seed": 3,
}


def _border_config():
    """The shipped configuration with the paper method's border rules on (they ship off: in the
    random-road campaign they kept runs going that then left the road, see docs/vision.md)."""
    base = default_config()
    paper = base.methods["paper"].model_copy(update={"beyond_border": True})
    return base.model_copy(update={"methods": {**base.methods, "paper": paper}})


def _drive(offset_m: float = 1.5, s0: float = 20.0, s1: float = 60.0, step_m: float = 0.1):
    return _drive_with(_border_config(), offset_m, s0, s1, step_m)


def _drive_with(config, offset_m: float = 1.5, s0: float = 20.0, s1: float = 60.0, step_m: float = 0.1):
    """Frames every ``step_m`` (1 m/s at the camera's 10 Hz) along the line ``offset_m`` inside the
    right verge, heading along the road; per frame: valid, |error| of the verge at 4 and 6 m."""
    from forkpilot.sim.camera import render_camera, world_to_truck
    from forkpilot.sim.scenario import scenario_from_dict
    from forkpilot.sim.world import World

    world = World(scenario_from_dict(BEND, "bend12"))
    mount = default_spec().sensors.camera
    tracker = VergeTracker("right", "paper", config)
    rng = np.random.default_rng(5)
    lat = -world.half_width_m + offset_m
    out = []
    for k, s in enumerate(np.arange(s0, s1, step_m)):
        x, y, h = (v[0] for v in world.road.pose_at(np.array([s])))
        pose = Pose2D(x - lat * math.sin(h), y + lat * math.cos(h), h)
        res = tracker.process(render_camera(world, pose, t_s=0.1 * k, rng=rng, settle=(k == 0)))
        sv = s + np.arange(-2.0, 20.0, 0.05)
        xv, yv, hv = world.road.pose_at(sv)
        lv = -world.half_width_m
        pt = world_to_truck(pose, np.stack([xv - lv * np.sin(hv), yv + lv * np.cos(hv)], axis=1))
        order = np.argsort(pt[:, 0])
        truth = np.interp([4.0, 6.0], pt[order, 0], pt[order, 1])
        if res.verge is None:
            out.append((False, math.nan, math.nan))
        else:
            est, _ = lateral_heading(res.verge.coeffs, mount, (4.0, 6.0))
            out.append((True, abs(est[0] - truth[0]), abs(est[1] - truth[1])))
    return np.array(out, dtype=float)


@pytest.fixture(scope="module")
def bend_run():
    return _drive()


def test_bend_keeps_a_valid_verge(bend_run):
    """Through the whole bend (s = 30 .. 48.8 m) and the straights either side the verge stays
    valid on at least 97 % of the frames (the code before the border rule lost it for ~4 m)."""
    valid = bend_run[:, 0].astype(bool)
    assert valid.mean() >= 0.97, f"valid on {100 * valid.mean():.1f} % of frames"


def test_bend_verge_error_bounded(bend_run):
    """The verge reported (measured or held beyond the border) stays within 1.2 m of the true
    verge at 4 m and 6 m ahead, 0.7 m on average: the path kept 1.5 m inside it stays on the road."""
    e = bend_run[bend_run[:, 0].astype(bool)][:, 1:]
    assert np.nanmax(e) <= 1.2, f"max error {np.nanmax(e, axis=0)} m"
    assert np.nanmean(e) <= 0.7, f"mean error {np.nanmean(e, axis=0)} m"
    assert np.isfinite(e).all()


def test_straight_after_bend_measured_again(bend_run):
    """Back on the straight (the last 5 m) the verge is measured again to 0.2 m."""
    tail = bend_run[-50:]
    assert tail[:, 0].all()
    assert np.nanmax(tail[:, 1:]) <= 0.2


def test_without_the_border_rule_the_bend_is_lost(bend_run):
    """Second run with ``beyond_border`` off (the paper method as it was): the same frames give a
    verge that leaves the true one by several metres, so the bound above is not trivially met."""
    base = default_config()
    paper = base.methods["paper"].model_copy(update={"beyond_border": False, "adapt_clear_px": 0.0})
    run_off = _drive_with(base.model_copy(update={"methods": {**base.methods, "paper": paper}}))
    e = run_off[run_off[:, 0].astype(bool)][:, 1:]
    assert np.nanmax(e) > 2.0
    assert np.nanmax(bend_run[bend_run[:, 0].astype(bool)][:, 1:]) < np.nanmax(e)


def test_border_config_is_validated():
    from forkpilot.errors import ConfigError
    from forkpilot.vision.config import parse_config

    data = default_config().model_dump(mode="json")
    data["tracker"]["beyond_border_rows"] = 0
    with pytest.raises(ConfigError, match="tracker.beyond_border_rows"):
        parse_config(data)
    data = default_config().model_dump(mode="json")
    data["methods"]["paper"]["adapt_clear_px"] = -1.0
    with pytest.raises(ConfigError, match="methods.paper.adapt_clear_px"):
        parse_config(data)


def test_standing_still_after_a_loss_reacquires():
    """A truck stopped on the straight after the bend, facing the road, with a track that was
    lost (fresh tracker): the prior re-initialisation finds the verge in the first frame, and the
    repeated frames of the standing truck keep it within 0.2 m of the true verge at 4 m."""
    from forkpilot.sim.camera import render_camera, world_to_truck
    from forkpilot.sim.scenario import scenario_from_dict
    from forkpilot.sim.world import World

    world = World(scenario_from_dict(BEND, "bend12"))
    mount = default_spec().sensors.camera
    tracker = VergeTracker("right", "paper", _border_config())
    rng = np.random.default_rng(9)
    s = 55.0
    lat = -world.half_width_m + 1.5
    x, y, h = (v[0] for v in world.road.pose_at(np.array([s])))
    pose = Pose2D(x - lat * math.sin(h), y + lat * math.cos(h), h)
    truth = world_to_truck(pose, np.array([[x + world.half_width_m * math.sin(h) + 4.0 * math.cos(h), y - world.half_width_m * math.cos(h) + 4.0 * math.sin(h)]]))[0]
    for k in range(5):
        res = tracker.process(render_camera(world, pose, t_s=0.1 * k, rng=rng, settle=(k == 0)))
        assert res.verge is not None, res.reason
        (est,), _ = lateral_heading(res.verge.coeffs, mount, (float(truth[0]),))
        assert abs(est - truth[1]) <= 0.2


# ------------------------------------------------------------------ the node: road-edge check


def _node_drive(world, config, poses, rng):
    """The vision node over simulator frames at ``poses`` (10 Hz), with the odometry of those poses;
    per frame: the VergeEstimate."""
    from forkpilot.bus.schema import Array, CameraFrame, Odometry
    from forkpilot.sim.camera import render_camera
    from forkpilot.vision.node import VisionNode

    node = VisionNode(config)
    out, dist = [], 0.0
    for k, pose in enumerate(poses):
        if k:
            dist += math.hypot(pose.x_m - poses[k - 1].x_m, pose.y_m - poses[k - 1].y_m)
        t_ns = k * 100_000_000
        img = render_camera(world, pose, t_s=0.1 * k, rng=rng, settle=(k == 0))
        odo = Odometry(t_ns=t_ns, pose=pose, speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=dist)
        res = node.update(t_ns, {"sensors/camera": CameraFrame(t_ns=t_ns, image=Array.from_numpy(img), seq=k), "vehicle/odometry": odo})
        out.append(res["vision/verge"])
    return out


def _line_poses(world, s_values, offset_m=1.5):
    lat = -world.half_width_m + offset_m
    x, y, h = world.road.pose_at(np.asarray(s_values, dtype=float))
    return [Pose2D(float(xi - lat * math.sin(hi)), float(yi + lat * math.cos(hi)), float(hi)) for xi, yi, hi in zip(x, y, h)]


def _true_right_verge(world, pose, s, at_m=(4.0, 6.0)):
    from forkpilot.sim.camera import world_to_truck

    sv = s + np.arange(-2.0, 20.0, 0.05)
    xv, yv, hv = world.road.pose_at(sv)
    lv = -world.half_width_m
    pt = world_to_truck(pose, np.stack([xv - lv * np.sin(hv), yv + lv * np.cos(hv)], axis=1))
    order = np.argsort(pt[:, 0])
    return np.interp(at_m, pt[order, 0], pt[order, 1])


# the verge memory's measured setting (docs/vision.md), used where a test judges the memory
MEMORY_M = 20.0


def _node_config(check: bool = True, memory_m: float | None = None):
    """The shipped configuration with the node's border rules on (``node.beyond_border``), with or
    without the road-edge check, and with the verge memory at ``memory_m`` when given (else as
    shipped, docs/vision.md)."""
    base = default_config()
    rc = {"enabled": check} if memory_m is None else {"enabled": check, "memory_m": memory_m}
    return base.model_copy(update={
        "node": base.node.model_copy(update={"beyond_border": True}),
        "road_check": base.road_check.model_copy(update=rc),
    })


def test_node_keeps_the_true_inner_verge_through_the_r12_bend():
    """The node with its border rules on and the road-edge check through the R 12 m right bend: the
    true inner verge, held beyond the border for most of the bend, is never rejected by the check,
    stays valid on at least 97 % of the frames and within 1.2 m (0.7 m on average) of the true
    verge at 4 and 6 m ahead."""
    from forkpilot.sim.scenario import scenario_from_dict
    from forkpilot.sim.world import World

    assert default_config().road_check.enabled
    world = World(scenario_from_dict(BEND, "bend12"))
    s_values = np.arange(20.0, 60.0, 0.1)
    poses = _line_poses(world, s_values)
    est = _node_drive(world, _node_config(), poses, np.random.default_rng(5))
    assert not [v.reason for v in est if v.reason and "road's edge" in v.reason]
    valid = np.array([v.valid for v in est])
    assert valid.mean() >= 0.97, f"valid on {100 * valid.mean():.1f} % of frames"
    err = np.array([np.abs(np.array(v.lateral_m[:2]) - _true_right_verge(world, p, s)) for v, p, s in zip(est, poses, s_values) if v.valid])
    assert np.isfinite(err).all()
    assert err.max() <= 1.2 and err.mean() <= 0.7, (err.max(axis=0), err.mean(axis=0))


@pytest.mark.slow
def test_node_drops_a_shadow_edge_that_crosses_under_the_truck():
    """random:31 (a generated road with an earth verge and a tree shadow across it), frames along
    the line 1.5 m inside the right verge from s = 24 to 38 m. The paper classifier adapts to the
    shadowed asphalt as road, and the tracked verge slides from the earth verge onto the shadow's
    boundary, which sweeps across the road: without the check the node reports it valid until it
    runs 0.3 m beside the truck's axis at 4 m, where the true verge is 1.8 m to the right (in the
    closed loop this drove the truck off the road). The node runs with its border rules on, as in
    that run; the same frames without them lock onto the same edge. With the check, no verge that near is
    reported, the track is dropped with the reason, and the node is back on the true verge
    once the truck has driven past the stretch where it followed the shadow's boundary: the verge
    memory (``road_check.memory_m``) remembers that boundary, a static edge in the world like a
    verge, and refuses the true verge found again beside it until s = 41.4 m (with the memory
    off the node took it back at s = 36.9 m); meanwhile no wrong verge is reported."""
    from forkpilot.sim.scenario import load_scenario
    from forkpilot.sim.world import World

    world = World(load_scenario("random:31"))
    s_values = np.arange(24.0, 44.0, 0.1)
    poses = _line_poses(world, s_values)
    truth = np.array([_true_right_verge(world, p, s) for p, s in zip(poses, s_values)])
    assert (truth[:, 0] < -1.7).all()  # the true verge stays well beside the truck on this line
    old = _node_drive(world, _node_config(check=False), poses, np.random.default_rng(5))
    new = _node_drive(world, _node_config(memory_m=MEMORY_M), poses, np.random.default_rng(5))
    e_old = np.array([v.lateral_m[0] if v.valid else np.nan for v in old])
    assert np.nanmax(e_old) > -0.3  # the old node followed the shadow's edge under the truck
    dropped = [k for k, v in enumerate(new) if not v.valid and v.reason and "runs under the truck" in v.reason]
    assert dropped, "the check never fired"
    e_new = np.array([v.lateral_m[0] for v in new if v.valid])
    assert (e_new <= -default_config().road_check.clearance_m).all()
    assert any(34.0 <= s_values[k] <= 37.0 for k in dropped)
    # before the shadow the old node also took a re-initialisation across the road for the verge
    # (s = 29.4-30.8: 1.4 m off at 4 m, 3.6 m at 6 m), which the memory refuses
    early = (s_values >= 28.0) & (s_values < 31.0)

    def e6(run):
        return np.array([abs(v.lateral_m[1] - t[1]) for v, t, k in zip(run, truth, early) if k and v.valid])

    assert e6(old).max() > 3.0
    assert e6(new).max() <= 0.6, e6(new).max()
    tail = [(v, t) for v, t, s in zip(new, truth, s_values) if s >= 42.0]
    assert tail and all(v.valid and abs(v.lateral_m[0] - t[0]) <= 0.2 for v, t in tail)


def test_warp_moves_only_a_held_prediction():
    """VergeTracker.warp_prediction: a shift of every image point by +20 px moves the held
    prediction's curve by exactly 20 px (least squares of a shifted quadratic is that quadratic
    shifted); an identity warp leaves it unchanged, and a tracker that is not holding is not
    moved."""
    from forkpilot.sim.camera import render_camera
    from forkpilot.sim.scenario import scenario_from_dict
    from forkpilot.sim.world import World

    world = World(scenario_from_dict(BEND, "bend12"))
    tracker = VergeTracker("right", "paper", _border_config())
    rng = np.random.default_rng(5)
    poses = _line_poses(world, np.arange(25.0, 36.0, 0.1))
    assert not tracker.warp_prediction(lambda uv: uv)  # nothing tracked yet
    for k, pose in enumerate(poses):
        tracker.process(render_camera(world, pose, t_s=0.1 * k, rng=rng, settle=(k == 0)))
        if tracker.holding:
            break
    assert tracker.holding, "no frame was held beyond the border in the bend"
    theta = tracker.rls.theta.copy()
    ys = np.arange(120.0, 240.0, 7.0)
    before = tracker.rls.predict(ys)
    assert tracker.warp_prediction(lambda uv: uv)
    assert np.allclose(tracker.rls.theta, theta, atol=1e-6 * (1 + np.abs(theta)))
    assert tracker.warp_prediction(lambda uv: uv + np.array([20.0, 0.0]))
    assert np.allclose(tracker.rls.predict(ys), before - 20.0, atol=1e-6)  # mirrored: +20 px in the image is −20 in the tracker
    tracker.drop()
    assert not tracker.holding and not tracker.warp_prediction(lambda uv: uv + 5.0)


def test_node_drops_a_hold_that_the_frame_contradicts():
    """A truck that does not turn into the R 12 m right bend (it drives straight on from s = 20 m,
    as with a steering fault): the held verge, frozen in the truck frame, says the road goes on as
    when the hold began, while the truck heads for the outer verge. Without the check the node
    keeps reporting it valid until the true verge at 4 m ahead is more than 3 m from it. With the
    check the frame contradicts it: the road left of the held verge narrows below
    ``min_road_width_m``; the hold is dropped while the truck is still more than 1.5 m inside the
    outer verge, before the held verge is 2 m off."""
    from forkpilot.sim.scenario import scenario_from_dict
    from forkpilot.sim.world import World

    world = World(scenario_from_dict(BEND, "bend12"))
    lat0 = -world.half_width_m + 1.5
    x0, y0, h0 = (v[0] for v in world.road.pose_at(np.array([20.0])))
    d = np.arange(0.0, 17.0, 0.1)
    poses = [Pose2D(x0 + di * math.cos(h0) - lat0 * math.sin(h0), y0 + di * math.sin(h0) + lat0 * math.cos(h0), h0) for di in d]
    s, lat = world.road.project(np.array([p.x_m for p in poses]), np.array([p.y_m for p in poses]))
    truth4 = np.array([_true_right_verge(world, p, float(si))[0] for p, si in zip(poses, s)])

    def held_errors(est):
        return np.array([abs(v.lateral_m[0] - t) if v.valid and v.points is not None and len(v.points.to_numpy()) == 0 else np.nan for v, t in zip(est, truth4)])

    old = _node_drive(world, _node_config(check=False), poses, np.random.default_rng(5))
    assert np.nanmax(held_errors(old)) > 3.0
    new = _node_drive(world, _node_config(), poses, np.random.default_rng(5))
    drops = [k for k, v in enumerate(new) if not v.valid and v.reason and "held verge implies a road" in v.reason]
    assert drops, "the hold was never dropped"
    k = drops[0]
    assert world.half_width_m - (lat[k] + default_spec().geometry.width_m / 2) > 1.5
    assert np.nanmax(held_errors(new[:k])) < 2.0
    assert np.nanmax(held_errors(old[: k + 30])) > np.nanmax(held_errors(new[:k])) + 1.0  # the old hold went on drifting
