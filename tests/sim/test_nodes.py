"""The simulator node: what it publishes, at which rates, deterministic, safe on bad commands."""

from __future__ import annotations

import math
import subprocess
import sys
import json

import numpy as np
import pytest

from forkpilot.bus import schema as s
from forkpilot.bus.registry import TOPICS
from forkpilot.sim.nodes import SimulatorNode

from sim_helpers import quiet_config, straight_scenario


def run(node, steps, cmd=None):
    outs = []
    for k in range(steps):
        outs.append(node.update(k * 10_000_000, {"vehicle/drive_command": cmd}))
    return outs


@pytest.fixture(scope="module")
def short_run():
    node = SimulatorNode("obstacles", seed=3)
    cmd = s.ActuatorCommand(t_ns=0, steer_rad=0.0, wheel_radps=8.0)
    return node, run(node, 25, cmd)


def test_topics_types_and_rates(short_run):
    node, outs = short_run
    for topic in node.outputs:
        assert topic in TOPICS
    counts = {t: sum(1 for o in outs if t in o) for t in node.outputs}
    assert counts["sensors/encoders"] == 25 and counts["sim/truth"] == 25 and counts["sim/clock"] == 25
    # 10 Hz sensors over 0.25 s at phases 0 / 30 / 60 ms: frames at 0, 100, 200 ms (+30, +60)
    assert counts["sensors/camera"] == 3 and counts["sensors/laser"] == 3 and counts["sensors/sonar"] == 2
    for o in outs:
        for t, m in o.items():
            assert isinstance(m, TOPICS[t].type)
    cam = next(o["sensors/camera"] for o in outs if "sensors/camera" in o)
    assert cam.image.to_numpy().shape == (240, 320, 3) and cam.image.dtype == "|u1" and cam.encoding == "rgb8"
    las = next(o["sensors/laser"] for o in outs if "sensors/laser" in o)
    assert las.image.to_numpy().shape == (480, 640)
    son = next(o["sensors/sonar"] for o in outs if "sensors/sonar" in o)
    wf = son.waveforms.to_numpy()
    assert wf.shape[0] == 20 and wf.dtype == np.float16 and son.fs_hz == 500000.0
    assert son.emitters and all(e % 4 in (0, 3) for e in son.emitters)


def test_encoders_count_the_distance_driven(short_run):
    node, outs = short_run
    spec = node.spec
    enc = [o["sensors/encoders"] for o in outs]
    truth = [o["sim/truth"] for o in outs]
    rolled = (enc[-1].drive_count - enc[0].drive_count) * spec.drive_rad_per_count * spec.geometry.wheel_radius_m
    moved = math.hypot(truth[-1].pose.x_m - truth[0].pose.x_m, truth[-1].pose.y_m - truth[0].pose.y_m)
    slip_margin = 0.05 * moved + 2 * spec.drive_rad_per_count * spec.geometry.wheel_radius_m
    assert abs(rolled - moved) <= slip_margin
    assert all(e.steer_count == 0 for e in enc)


def test_truth_cross_track_and_route(short_run):
    node, outs = short_run
    t0 = outs[0]["sim/truth"]
    assert abs(t0.cross_track_m) < 1e-6  # starts on the lane centre
    assert t0.route_s_m == pytest.approx(node.world.scenario.start.s_m, abs=0.05)
    assert outs[-1]["sim/truth"].route_s_m > t0.route_s_m


def test_same_seed_same_bytes_and_other_seed_differs():
    cmd = s.ActuatorCommand(t_ns=0, steer_rad=0.1, wheel_radps=5.0)
    a = run(SimulatorNode("campus", seed=11), 11, cmd)
    b = run(SimulatorNode("campus", seed=11), 11, cmd)
    c = run(SimulatorNode("campus", seed=12), 11, cmd)
    for topic in ("sensors/camera", "sensors/laser"):
        fa = [o[topic].image.data for o in a if topic in o]
        fb = [o[topic].image.data for o in b if topic in o]
        fc = [o[topic].image.data for o in c if topic in o]
        assert fa == fb and fa != fc
    assert a[-1]["sim/truth"].pose == b[-1]["sim/truth"].pose


@pytest.mark.parametrize(
    "cmd",
    [None, s.ActuatorCommand(t_ns=0, valid=False, steer_rad=0.0, wheel_radps=10.0), s.ActuatorCommand(t_ns=0, steer_rad=float("nan"), wheel_radps=float("inf"))],
)
def test_missing_invalid_or_non_finite_commands_stop_the_truck(cmd):
    cfg = quiet_config(rates={"camera": False, "ir": False, "sonar": False})
    node = SimulatorNode(straight_scenario(), seed=0, config=cfg)
    go = s.ActuatorCommand(t_ns=0, steer_rad=0.0, wheel_radps=10.0)
    run(node, 200, go)
    assert node.truck.speed_mps() > 0.9
    outs = [node.update((200 + k) * 10_000_000, {"vehicle/drive_command": cmd}) for k in range(300)]
    assert abs(outs[-1]["sim/truth"].speed_mps) < 1e-3
    assert all(set(o) >= {"sensors/encoders", "sim/truth"} for o in outs)
    assert not any("sensors/camera" in o for o in outs)  # disabled sensors publish nothing


def test_driving_into_a_box_is_a_collision():
    cfg = quiet_config(rates={"camera": False, "ir": False, "sonar": False})
    sc = straight_scenario(obstacles=[{"kind": "box", "at": {"s_m": 8.0, "lateral_m": -1.375}, "length_m": 1.0, "width_m": 1.0, "height_m": 1.0}])
    node = SimulatorNode(sc, seed=0, config=cfg)
    go = s.ActuatorCommand(t_ns=0, steer_rad=0.0, wheel_radps=10.0)
    outs = run(node, 800, go)
    hits = [o["sim/truth"].collision for o in outs]
    assert hits[0] is False and any(hits)
    first = hits.index(True)
    before = outs[first - 1]["sim/truth"]
    assert 0.0 < before.min_clearance_m < 0.02  # 1 m/s x 10 ms


def cli(*args):
    return subprocess.run([sys.executable, "-m", "forkpilot", *args], capture_output=True, text=True, timeout=300)


def test_cli_scenarios_json_and_render(tmp_path):
    r = cli("scenarios", "--json")
    assert r.returncode == 0
    names = [row["name"] for row in json.loads(r.stdout)]
    assert names[:5] == ["campus", "shadows", "obstacles", "narrow", "dusk"]
    out = tmp_path / "cam.png"
    r = cli("sim", "render", "--scenario", "campus", "--pose", "-30,-11.4,0", "--sensor", "camera", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    import cv2

    assert cv2.imread(str(out)).shape == (240, 320, 3)
    assert json.loads(r.stdout)["shape"] == [240, 320, 3]


def test_cli_refuses_bad_input_in_one_line(tmp_path):
    for args, word in (
        (("sim", "render", "--scenario", "moon", "--out", str(tmp_path / "a.png")), "unknown scenario"),
        (("sim", "render", "--pose", "1,2", "--out", str(tmp_path / "a.png")), "--pose"),
        (("sim", "render", "--sensor", "radar", "--out", str(tmp_path / "a.png")), "--sensor"),
        (("sim", "render", "--out", str(tmp_path / "a.txt")), "--out"),
    ):
        r = cli(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert word in r.stderr and "Traceback" not in r.stderr
