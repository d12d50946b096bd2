"""The vehicle commands print the reference numbers; bad input gives one line and exit 2."""

import json
import subprocess
import sys

import pytest


def fp(*args):
    return subprocess.run([sys.executable, "-m", "forkpilot", *args], capture_output=True, text=True)


def test_ik_fk_odom_json():
    r = fp("vehicle", "ik", "--speed", "2", "--yaw-rate", "0.3", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["steer_rad"] == pytest.approx(0.188968, abs=1e-6) and d["wheel_radps"] == pytest.approx(20.362481, abs=1e-6)
    d = json.loads(fp("vehicle", "fk", "--wheel", "10", "--steer", "0.2", "--json").stdout)
    assert (d["speed_mps"], d["yaw_rate_radps"], d["radius_m"]) == pytest.approx((0.980067, 0.155819, 6.289772), abs=1e-6)
    d = json.loads(fp("vehicle", "odom", "--wheel", "10", "--steer", "0.2", "--duration", "1", "--json").stdout)
    assert (d["x_m"], d["y_m"], d["theta_rad"]) == pytest.approx((0.976105, 0.076202, 0.155819), abs=1e-6)
    assert d["spec_encoders"]["position_error_m"] < 1e-3


def test_version_and_help():
    r = fp("--version")
    assert r.returncode == 0 and r.stdout.startswith("forkpilot ")
    r = fp("vehicle", "odom", "--help")
    assert r.returncode == 0 and "--duration" in r.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (("vehicle", "ik", "--speed", "nan", "--yaw-rate", "1"), "--speed must be a finite number"),
        (("vehicle", "ik", "--speed", "1"), "exactly one of --yaw-rate or --curvature"),
        (("vehicle", "show", "--spec", "/nonexistent.yaml"), "not found"),
        (("vehicle", "odom", "--wheel", "1", "--steer", "3", "--duration", "1"), "outside steering.max_angle_rad"),
    ],
)
def test_bad_input_one_line(args, needle):
    r = fp(*args)
    assert r.returncode == 2
    assert needle in r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
