"""forkpilot launch on the actuation loop: one process per node over Zenoh, locked down, on loopback."""

from __future__ import annotations

import pytest

from forkpilot.bus.graph import build_nodes, load_graph
from forkpilot.bus.local import LocalBus
from forkpilot.deploy.launch import launch
from forkpilot.deploy.scenarios import get_scenario, graph_path

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def _in_process_distance(duration_s: float) -> float:
    truth = []
    bus = LocalBus(build_nodes(load_graph(graph_path("drive-loop"))), observers=[lambda tp, m, t: truth.append(m) if tp == "sim/truth" else None])
    bus.run(int(duration_s * 1e9))
    return truth[-1].route_s_m - truth[0].route_s_m


def test_distributed_run_matches_the_in_process_run(tmp_path):
    res = launch(graph_path("drive-loop"), duration_s=4.0, time_scale=1.5, secure="usrpwd", run_dir=tmp_path)
    la = res["launch"]
    assert la["completed"], la["events"]
    assert la["secure"] == "usrpwd"
    for name, p in la["processes"].items():
        assert p["exit_codes"] == [0], (name, p)  # every process ended cleanly at the end of the run
        assert p["restarts"] == 0
    # the same nodes in one process: the distributed truck drives the same distance but for its
    # start-up (the first commands reach the truck once every subscription has propagated: 0.02 m
    # short on a quiet machine, up to ~0.5 s late when the 2 cores are heavily oversubscribed),
    # and reaches the same cruise speed
    ref = _in_process_distance(4.0)
    assert ref - 0.6 <= res["distance_m"] <= ref + 0.02, (res["distance_m"], ref, la["processes"])
    assert res["final_speed_mps"] == pytest.approx(1.0, abs=0.02)
    assert res["collisions"] == 0
    assert la["health"]["central_unit"] == "up" and la["health"]["motor_control"] == "up"


def test_killed_node_stops_the_truck_is_restarted_and_the_truck_resumes(tmp_path):
    res = launch(graph_path("drive-loop"), duration_s=8.0, time_scale=1.0, secure="usrpwd", kills=["central_unit@2.0"], run_dir=tmp_path)
    la = res["launch"]
    p = la["processes"]["central_unit"]
    assert p["restarts"] == 1 and p["exit_codes"][0] == -9
    kinds = [e["kind"] for e in la["events"]]
    for k in ("node_killed", "node_down", "process_exit", "node_restarted"):
        assert k in kinds
    (r,) = la["kill_reactions"]
    # motor control refuses stale commands after its 0.2 s timeout (10 of the central unit's 20 ms periods)
    assert r["reaction_s"] is not None and r["reaction_s"] <= 0.2 + 0.05
    # and the truck stands still within the bound the kill-central-unit scenario asserts in simulation
    assert r["stopped_after_s"] is not None and r["stopped_after_s"] <= get_scenario("kill-central-unit").expect.stop_within_s
    assert la["health"]["central_unit"] == "up"  # it came back ...
    # ... and the truck drove again (a restart takes 1 s of back-off plus a process start-up of
    # 1-3 s on a loaded machine; the truck is back near its 1 m/s well before the end)
    assert res["final_speed_mps"] > 0.8


def test_truck_graph_launch_scores_like_forkpilot_run(tmp_path):
    """The issue's target on a short stretch of campus (10 s): same summary keys, cross-track within 20 %."""
    run_mod = pytest.importorskip("forkpilot.guidance.run", reason="forkpilot run is not in this build")
    from forkpilot.deploy.launch import default_graph_path
    from forkpilot.errors import InputError

    try:
        default_graph_path()
    except InputError as exc:
        pytest.skip(str(exc))
    ref = run_mod.public(run_mod.run(run_mod.RunOptions(scenario="campus", seed=0, duration_s=10.0)))
    res = launch(None, sim="campus", seed=0, duration_s=10.0, time_scale=1.0, secure="usrpwd", run_dir=tmp_path)
    assert set(ref) <= set(res)
    assert res["launch"]["completed"]
    assert res["collisions"] == 0 and ref["collisions"] == 0
    # 20 % (the target), and never tighter than 1 cm: in the first seconds the cross-track is a
    # few centimetres, where a 20 % band is below what the start-up phase of the processes moves
    assert res["mean_abs_cross_track_m"] == pytest.approx(ref["mean_abs_cross_track_m"], rel=0.2, abs=0.01)
    assert res["distance_m"] == pytest.approx(ref["distance_m"], rel=0.2)


def test_live_forged_commands_never_reach_the_motors_on_the_locked_bus(tmp_path):
    """forged-overspeed launched live: a rogue process (authenticated, owning no topic) floods
    5 m/s commands; the router drops every one, so the truck drives on undisturbed."""
    res = launch(None, fault="forged-overspeed", secure="usrpwd", run_dir=tmp_path)
    la = res["launch"]
    assert la["processes"]["forger"]["published"] >= 300  # the attack really ran (400 at 100 Hz for 4 s)
    verdict = {c["name"]: c for c in la["fault"]["checks"]}
    assert la["fault"]["bus"] == "locked" and la["fault"]["passed"], verdict
    assert verdict["forged_never_delivered"]["value"] == 0.0
    assert verdict["keep_moving_mps"]["value"] > 0.9


def test_a_kill_scenario_runs_live_and_the_node_returns_at_the_scenarios_end(tmp_path):
    """truck-kill-path-tracking launched live (half real time, see test_deploy_launch_kills): the
    launcher SIGKILLs path tracking at the scenario's 5 s, keeps it down until 8 s instead of its
    restart back-off, and the simulated scenario's own checks judge the record."""
    pytest.importorskip("forkpilot.guidance.run", reason="forkpilot run is not in this build")
    res = launch(None, fault="truck-kill-path-tracking", time_scale=0.5, secure="usrpwd", run_dir=tmp_path)
    la = res["launch"]
    verdict = {c["name"]: c for c in la["fault"]["checks"]}
    assert la["fault"]["passed"], verdict
    assert verdict["react_within_periods"]["value"] <= 3.0 and verdict["reaction_logged"]["passed"]
    ev = {e["kind"]: e for e in la["events"] if e["detail"].startswith("path_tracking")}
    assert 5.0 <= ev["node_killed"]["t_ns"] / 1e9 < 5.1
    assert "until 8 s" in ev["node_left_down"]["detail"]
    assert 8.0 <= ev["node_restarted"]["t_ns"] / 1e9 < 8.1  # not after the 1 s back-off
    (r,) = la["kill_reactions"]
    assert r["node"] == "path_tracking" and r["token_lost_after_s"] <= 0.05
    assert la["processes"]["path_tracking"]["restarts"] == 1
