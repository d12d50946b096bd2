"""The deploy room's commands: one JSON document with --json, one-line errors with exit 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def forkpilot(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "forkpilot", *args], capture_output=True, text=True, timeout=timeout)


def test_fault_list_and_run_print_one_json_document():
    r = forkpilot("fault", "list", "--json")
    assert r.returncode == 0
    names = [s["name"] for s in json.loads(r.stdout)["scenarios"]]
    assert "kill-central-unit" in names and "forged-overspeed" in names
    r = forkpilot("fault", "run", "kill-central-unit", "forged-overspeed", "--seed", "3", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["passed"] and [x["scenario"] for x in doc["results"]] == ["kill-central-unit", "forged-overspeed"]


def test_fault_run_prints_the_reaction_table():
    r = forkpilot("fault", "run", "kill-central-unit")
    assert r.returncode == 0, r.stderr
    for column in ("node / fault", "period", "reaction", "periods to react", "stop after", "recovered after"):
        assert column in r.stdout
    # the central unit's 20 ms period comes from the drive-loop graph; motor control's "late" answers its loss
    row = next(line for line in r.stdout.splitlines() if "kill-central-unit" in line)
    assert "20 ms" in row and "vehicle/drive_command" in row
    doc = json.loads(forkpilot("fault", "run", "kill-central-unit", "--json").stdout)
    o = doc["results"][0]["outcome"]
    assert o["period_s"] == pytest.approx(0.02) and o["reaction_periods"] == pytest.approx(o["reaction_s"] / 0.02)


@pytest.mark.parametrize(
    "args, message",
    [
        (("drivers", "camera", "--video", "/nonexistent/clip.avi"), "not found"),
        (("drivers", "camera"), "exactly one"),
        (("fault", "run", "no-such-scenario"), "unknown fault scenario"),
        (("launch", "--time-scale", "0"), "--time-scale"),
        (("launch", "/nonexistent/graph.yaml"), "not found"),
        (("drivers", "canopen", "--interface", "nosuchbus"), "cannot open CAN interface"),
    ],
)
def test_user_mistakes_are_one_line_errors(args, message):
    r = forkpilot(*args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert r.stderr.startswith("error: ") and message in r.stderr
    assert "Traceback" not in r.stderr


def test_canopen_without_drives_reports_them_missing():
    r = forkpilot("drivers", "canopen", "--interface", "virtual", "--channel", "fp-cli-empty", "--duration", "0.5", "--json")
    assert r.returncode == 1
    doc = json.loads(r.stdout)
    assert doc["ready"] is False and all(d["lost"] for d in doc["drives"].values())


def test_security_generate_writes_configs_for_every_node(tmp_path):
    from forkpilot.deploy.scenarios import graph_path

    out = tmp_path / "sec"
    r = forkpilot("security", "generate", str(graph_path("drive-loop")), "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert set(doc["principals"]) == {"central_unit", "motor_control", "truck", "launcher"}
    conf = json.loads((out / "truck.json5").read_text())
    assert conf["transport"]["auth"]["usrpwd"]["user"] == "truck"
    assert conf["access_control"]["enabled"] is True
    assert (out / "users.txt").stat().st_mode & 0o077 == 0
