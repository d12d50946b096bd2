"""Issue 9's health target over Zenoh: worker processes of the whole truck SIGKILLed mid-run.

One `forkpilot launch` of the truck graph (10 processes on loopback, locked-down bus) kills vision,
then the central unit, then dead reckoning, far enough apart for the truck to be back at cruise
speed before each kill. The health monitor must see each token go at once and log it; the first
slow-down or stop demand is measured in the killed node's periods from its first missed output
(the simulated instant its next message was due: the same origin as the simulated scenarios).

The run goes at half real time (``time_scale=0.5``): on the 2 cores this project shares, a machine
loaded by other jobs delivers a command one or two 10 ms motor steps late at real time, and motor
control counts its three periods from the step at which it *received* the last command, which
moved its reaction to a killed central unit from 2.5 (quiet) to 3.0-3.5 periods (load 10-12). The
target is the system's, not the neighbours' load; docs/deploy.md gives the real-time figures."""

from __future__ import annotations

import pytest

from forkpilot.deploy.launch import launch
from forkpilot.deploy.scenarios import get_scenario
from forkpilot.errors import InputError

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

KILLS = {"vision": 3.5, "central_unit": 9.0, "dead_reckoning": 14.5}

#: kills whose reaction is not yet within three periods, and why
WAITING: dict[str, str] = {}


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    pytest.importorskip("forkpilot.guidance.run", reason="forkpilot run's graph builder is not in this build")
    from forkpilot.deploy.launch import default_graph_path

    try:
        default_graph_path()
    except InputError as exc:
        pytest.skip(str(exc))
    res = launch(None, sim="campus", seed=0, duration_s=16.0, time_scale=0.5, secure="usrpwd", kills=[f"{n}@{t}" for n, t in KILLS.items()], run_dir=tmp_path_factory.mktemp("kills"))
    return res["launch"], {r["node"]: r for r in res["launch"]["kill_reactions"]}


def test_the_health_monitor_sees_every_vanished_process_at_once_and_logs_it(killed_run):
    la, reactions = killed_run
    assert la["completed"], la["events"][-5:]
    assert set(reactions) == set(KILLS)
    for node, t_kill in KILLS.items():
        r = reactions[node]
        assert r["killed_at_s"] == pytest.approx(t_kill, abs=0.1)
        # the SIGKILLed process's link closes, the router drops its liveliness token: no heartbeat
        # timeout involved (that would be 3 s: three 1 s heartbeats)
        assert r["token_lost_after_s"] is not None and r["token_lost_after_s"] <= 0.05, r
        down = [e for e in la["events"] if e["kind"] == "node_down" and e["detail"].startswith(node + " ")]
        assert any(t_kill <= e["t_ns"] / 1e9 <= t_kill + 0.05 for e in down), down
    kinds = {(e["kind"], e["detail"].split()[0]) for e in la["events"]}
    assert ("node_restarted", "vision") in kinds and ("node_restarted", "central_unit") in kinds
    assert ("node_left_down", "dead_reckoning") in kinds  # restart policy never
    assert la["processes"]["dead_reckoning"]["restarts"] == 0


def _params():
    for node in KILLS:
        marks = [pytest.mark.xfail(strict=True, reason=WAITING[node])] if node in WAITING else []
        yield pytest.param(node, marks=marks, id=node)


@pytest.mark.parametrize("node", list(_params()))
def test_a_killed_process_is_answered_within_three_of_its_periods(killed_run, node):
    la, reactions = killed_run
    r = reactions[node]
    assert r["reaction"] is not None, "no slow-down or stop demand after the kill"
    assert r["reaction_periods_from_missed_output"] is not None
    # the reaction is logged as it happens
    assert any(e["kind"] == "reaction" and e["t_ns"] / 1e9 >= r["killed_at_s"] for e in la["events"])
    assert r["reaction_periods_from_missed_output"] <= 3.0, r


def test_the_truck_stands_still_after_the_central_unit_or_dead_reckoning_is_killed(killed_run):
    _, reactions = killed_run
    for node, scenario in (("central_unit", "truck-kill-central-unit"), ("dead_reckoning", "truck-kill-dead-reckoning")):
        bound = get_scenario(scenario).expect.stop_within_s  # the bound the simulated scenario asserts
        assert reactions[node]["stopped_after_s"] is not None and reactions[node]["stopped_after_s"] <= bound, reactions[node]
