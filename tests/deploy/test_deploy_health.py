"""Health monitor: detection bounds in the node's own periods, transitions logged."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus import schema as s
from forkpilot.deploy.health import HealthMonitor, reaction_periods

MS = 1_000_000


@given(st.sampled_from([0.01, 0.02, 0.1, 0.5]), st.integers(1, 200))
@settings(max_examples=40, deadline=None)
def test_silent_node_is_stale_after_exactly_three_periods(period_s, beats):
    h = HealthMonitor({"n": period_s}, stale_periods=3)
    p = int(round(period_s * 1e9))
    h.liveliness(0, "n", True)
    for k in range(beats):
        h.heard(k * p, "n")
    last = (beats - 1) * p
    # checked every millisecond: up while the silence is <= 3 periods, stale the first instant after
    assert h.check(last + 3 * p)["n"] == "up"
    assert h.check(last + 3 * p + 1)["n"] == "stale"
    ev = [e for e in h.log.events if e.kind == "node_stale"]
    assert len(ev) == 1 and ev[0].t_ns == last + 3 * p + 1


def test_token_loss_is_down_at_once_and_return_is_logged():
    h = HealthMonitor({"vision": 0.1, "sonar": 0.1}, stale_periods=3)
    for n in ("vision", "sonar"):
        h.liveliness(0, n, True)
    assert h.all_up()
    h.liveliness(250 * MS, "vision", False)
    # sonar has been silent for 250 ms, below 3 x 100 ms: still up; vision lost its token: down at once
    assert h.check(250 * MS) == {"vision": "down", "sonar": "up"}
    assert h.check(301 * MS)["sonar"] == "stale"
    h.liveliness(900 * MS, "vision", True)
    assert h.check(900 * MS)["vision"] == "up"
    kinds = [(e.kind, e.detail.split()[0]) for e in h.log.events]
    assert kinds == [("node_up", "vision"), ("node_up", "sonar"), ("node_down", "vision"), ("node_stale", "sonar"), ("node_up", "vision")]
    st_msgs = {m.node: m.state for m in h.status_messages(900 * MS)}
    assert st_msgs == {"vision": "ok", "sonar": "degraded"}


def test_unknown_nodes_are_reported_not_tracked():
    h = HealthMonitor({"vision": 0.1}, stale_periods=3)
    h.liveliness(5, "intruder", True)
    assert list(h.nodes) == ["vision"] and h.log.kinds() == ["unknown_node"]


def test_reaction_time_in_periods_of_the_vanished_node():
    cmds = [
        s.ActuatorCommand(t_ns=k * 20 * MS, steer_rad=0.0, wheel_radps=5.0, limits=("safety_stop",) if k >= 13 else ())
        for k in range(20)
    ]
    # node vanished at 200 ms; the first stop command is at 260 ms: 0.6 of a 100 ms period
    assert reaction_periods(200 * MS, 0.1, cmds, ("safety_", "odometry_")) == 0.6
    assert reaction_periods(200 * MS, 0.1, cmds, ("no_such",)) is None


def test_restart_policies_and_config_errors_name_the_key(tmp_path):
    import pytest
    import yaml

    from forkpilot.deploy.config import config_from_dict, default_config, default_config_text
    from forkpilot.errors import ConfigError

    cfg = default_config().launch
    assert cfg.policy("vision") == "on-failure"
    # restarting these would lose state that keeps the truck safe (pose, latched e-stop, the world)
    assert {n: cfg.policy(n) for n in ("simulator", "dead_reckoning", "safety")} == {"simulator": "never", "dead_reckoning": "never", "safety": "never"}
    data = yaml.safe_load(default_config_text())
    data["canopen"]["heartbeat_timeout_s"] = -1
    with pytest.raises(ConfigError, match=r"canopen\.heartbeat_timeout_s.*> 0"):
        config_from_dict(data)
    data = yaml.safe_load(default_config_text())
    data["launch"]["restart"] = "always"
    with pytest.raises(ConfigError, match=r"launch\.restart"):
        config_from_dict(data)
