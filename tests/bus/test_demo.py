"""Demo nodes against closed forms, and the demo and node commands end to end."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from forkpilot.bus import schema as s
from forkpilot.bus.demo import ScriptedDriver, TruckPlant
from forkpilot.bus.local import LocalBus
from forkpilot.errors import ConfigError
from forkpilot.vehicle.spec import default_spec


def _drive(phi: float, wheel_radps: float, seconds: float, **kw) -> list[s.GroundTruth]:
    truck = TruckPlant(command_topic="vehicle/actuator_command", **kw)
    truths: list[s.GroundTruth] = []
    bus = LocalBus([truck], observers=[lambda t, m, _: truths.append(m) if t == "sim/truth" else None])
    n = int(round(seconds * 100))
    for _ in range(n):
        bus.publish("vehicle/actuator_command", s.ActuatorCommand(t_ns=bus.now_ns, steer_rad=phi, wheel_radps=wheel_radps))
        bus.step()
    return truths


@pytest.mark.parametrize("phi", [0.3, -0.5, 1.0])
def test_truck_turns_on_the_tricycle_circle(phi):
    """Once the steering has settled, P moves on a circle of radius L / tan φ (paper §3): every
    pose's centre of curvature, pose + R (−sin θ, cos θ), is the same point."""
    spec = default_spec()
    truths = _drive(phi, 8.0, 6.0)
    late = truths[300:]  # after 3 s: lag 0.05 s and rate limit have long settled
    r = spec.geometry.wheelbase_m / math.tan(phi)
    centres = np.array([[m.pose.x_m - r * math.sin(m.pose.theta_rad), m.pose.y_m + r * math.cos(m.pose.theta_rad)] for m in late])
    assert np.ptp(centres, axis=0).max() < 1e-6 * abs(r)
    # speed of P = ωR cos φ at steady state (drive time constant 0.15 s: settled after 3 s)
    assert late[-1].speed_mps == pytest.approx(8.0 * spec.geometry.wheel_radius_m * math.cos(phi), rel=1e-6)


def test_wheel_slip_is_seeded():
    a, b, c = (_drive(0.2, 8.0, 2.0, slip_std=0.05, seed=k)[-1].pose for k in (1, 1, 2))
    assert a == b and a != c
    clean = _drive(0.2, 8.0, 2.0)[-1].pose
    assert abs(a.x_m - clean.x_m) < 0.05 and a != clean


def test_stale_command_stops_the_truck():
    truck = TruckPlant(command_topic="vehicle/actuator_command")
    bus = LocalBus([truck])
    bus.publish("vehicle/actuator_command", s.ActuatorCommand(t_ns=0, steer_rad=0.0, wheel_radps=10.0))
    bus.run(3_000_000_000)  # the single command expires after 0.2 s
    assert abs(bus.latest("sim/truth").speed_mps) < 1e-6


def test_driver_script_and_bad_segments():
    d = ScriptedDriver(segments=[[1.0, 1.0, 0.2], [1.0, 0.5, 0.0]])
    assert d.command_at(5_000_000) == (1.0, 0.2)  # first call fixes the script's start
    assert d.command_at(1_005_000_000) == (0.5, 0.0)
    assert d.command_at(3_000_000_000) == (0.0, 0.0)
    for bad in ([[0.0, 1.0, 0.0]], [[1.0, 9.0, 0.0]], [[1.0, 1.0, 2.0]], [[1.0, 1.0]]):
        with pytest.raises(ConfigError, match="segments"):
            ScriptedDriver(segments=bad)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "forkpilot", *args], capture_output=True, text=True)


def test_bus_demo_json_and_log(tmp_path):
    log = tmp_path / "demo.mcap"
    res = cli("bus", "demo", "--duration", "5", "--log", str(log), "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["counts"]["sensors/encoders"] == 501 and doc["counts"]["vehicle/actuator_command"] == 251
    # 2 % slip over ~5 m: dead reckoning stays within a few cm of the truth, but not exactly on it
    assert 1e-4 < doc["dead_reckoning_error_m"] < 0.05
    assert log.stat().st_size > 0
    assert cli("bus", "demo", "--duration", "-1").returncode == 2


def test_node_command_on_local_bus():
    res = cli("node", "driver", "--graph", "demo", "--bus", "local", "--duration", "1", "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert (doc["steps"], doc["published"]) == (51, 51)  # 50 Hz, t = 0 .. 1 s inclusive
    bad = cli("node", "nobody", "--graph", "demo", "--bus", "local")
    assert bad.returncode == 2 and "no node 'nobody'" in bad.stderr
