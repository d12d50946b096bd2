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
