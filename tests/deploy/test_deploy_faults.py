"""Fault injection: each fault against its closed form, live == on logs, shipped scenarios' reactions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus import codec
from forkpilot.bus import schema as s
from forkpilot.deploy import scenarios as sc_mod
from forkpilot.deploy.faults import (
    Corrupt,
    Delay,
    Drop,
    FaultInjector,
    FaultyPublish,
    Forge,
    Item,
    Loss,
    Spikes,
    fault_from_dict,
)
from forkpilot.errors import ConfigError

PERIOD_NS = 10_000_000


def odometry_stream(n: int, topic: str = "vehicle/odometry") -> list[Item]:
    return [
        Item(k * PERIOD_NS, topic, s.Odometry(t_ns=k * PERIOD_NS, pose=s.Pose2D(0.01 * k, 0.0, 0.0), speed_mps=1.0, yaw_rate_radps=0.0, steer_rad=0.0, distance_m=0.01 * k))
        for k in range(n)
    ]


def test_drop_removes_exactly_the_window_and_logs_start_and_end():
    items = odometry_stream(1000) + odometry_stream(1000, "vehicle/wheel_state")[:0]
    inj = FaultInjector([Drop(topics=("vehicle/odometry",), start_s=2.0, end_s=5.0)], np.random.default_rng(0))
    out = inj.apply(items)
    kept = [it.t_ns for it in out]
    assert len(out) == 1000 - 300  # 2.00 .. 4.99 s at 100 Hz
    assert all(t < 2_000_000_000 or t >= 5_000_000_000 for t in kept)
    assert [e.kind for e in inj.log.events] == ["fault_start", "fault_end"]
    assert inj.log.events[0].t_ns == 2_000_000_000 and inj.log.events[1].t_ns == 5_000_000_000


@given(st.floats(0.05, 0.95), st.integers(0, 2**32 - 1))
@settings(max_examples=20, deadline=None)
def test_loss_share_is_binomial(share, seed):
    n = 4000
    out = FaultInjector([Loss(topics=("vehicle/odometry",), share=share)], np.random.default_rng(seed)).apply(odometry_stream(n))
    lost = n - len(out)
    sigma = math.sqrt(n * share * (1 - share))
    assert abs(lost - n * share) <= 5 * sigma


def test_same_seed_same_faults_other_seed_other_faults():
    def run(seed):
        return [it.t_ns for it in FaultInjector([Loss(topics=("vehicle/odometry",), share=0.5)], np.random.default_rng(seed)).apply(odometry_stream(500))]

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_delay_and_jitter_bounds_order_and_mean():
    delay, jitter = 0.05, 0.03
    items = odometry_stream(3000)
    out = FaultInjector([Delay(topics=("vehicle/odometry",), delay_s=delay, jitter_s=jitter, keep_order=False)], np.random.default_rng(3)).apply(items)
    by_src = {it.payload.t_ns: it.t_ns for it in out}
    lags = np.array([by_src[t] - t for t in by_src]) / 1e9
    assert len(out) == 3000
    assert lags.min() >= delay - 1e-9 and lags.max() <= delay + jitter + 1e-9
    assert lags.mean() == pytest.approx(delay + jitter / 2, abs=4 * jitter / math.sqrt(12 * 3000))
    # without keep_order, a 30 ms jitter on a 10 ms stream reorders messages ...
    src_order = [it.payload.t_ns for it in out]
    assert src_order != sorted(src_order)
    # ... with keep_order (a TCP-like link) never
    out2 = FaultInjector([Delay(topics=("vehicle/odometry",), delay_s=delay, jitter_s=jitter, keep_order=True)], np.random.default_rng(3)).apply(items)
    src2 = [it.payload.t_ns for it in out2]
    assert src2 == sorted(src2)


def test_spikes_change_only_the_field_by_exactly_the_magnitude():
    out = FaultInjector([Spikes(topics=("vehicle/odometry",), field="pose.x_m", magnitude=2.5, probability=0.2)], np.random.default_rng(11)).apply(odometry_stream(2000))
    diffs = np.array([it.payload.pose.x_m - 0.01 * (it.t_ns // PERIOD_NS) for it in out])
    spiked = np.abs(diffs) > 1e-9
    assert np.allclose(np.abs(diffs[spiked]), 2.5)
    assert abs(spiked.mean() - 0.2) < 5 * math.sqrt(0.2 * 0.8 / 2000)
    assert all(it.payload.pose.y_m == 0.0 and it.payload.speed_mps == 1.0 for it in out)


def test_spikes_on_an_array_touch_one_element():
    img = np.full((4, 5, 3), 100, np.uint8)
    items = [Item(k, "sensors/camera", s.CameraFrame(t_ns=k, image=s.Array.from_numpy(img))) for k in range(50)]
    out = FaultInjector([Spikes(topics=("sensors/camera",), field="image", magnitude=200, probability=1.0)], np.random.default_rng(0)).apply(items)
    for it in out:
        changed = it.payload.image.to_numpy() != img
        assert changed.sum() == 1
        assert set(np.unique(it.payload.image.to_numpy()[changed])) <= {0, 255}  # saturated, as uint8 pixels do


def test_corruption_flips_bits_and_receivers_refuse_or_decode():
    items = odometry_stream(500)
    out = FaultInjector([Corrupt(topics=("vehicle/odometry",), share=1.0, n_bits=3)], np.random.default_rng(5)).apply(items)
    refused = 0
    for src, it in zip(items, out):
        assert isinstance(it.payload, bytes)
        a = np.frombuffer(codec.encode(src.payload), np.uint8)
        b = np.frombuffer(it.payload, np.uint8)
        flipped = int(np.unpackbits(a ^ b).sum())
        assert flipped <= 3 and flipped % 2 == 1  # three draws; a repeated position cancels in pairs
        try:
            codec.decode(it.payload, s.Odometry)
        except codec.DecodeError:
            refused += 1
    assert 0 < refused < 500


def test_forge_injects_at_its_period_and_the_live_shim_matches_the_log_form():
    forged = Forge(topics=("vehicle/actuator_command",), start_s=1.0, end_s=2.0, period_s=0.02, fields={"steer_rad": 0.0, "wheel_radps": 50.0, "source": "forged"})
    inj = FaultInjector([forged], np.random.default_rng(0))
    out = inj.apply(odometry_stream(300))
    fakes = [it for it in out if it.topic == "vehicle/actuator_command"]
    assert len(fakes) == 50 and fakes[0].t_ns == 1_000_000_000 and all(f.payload.source == "forged" for f in fakes)

    # the live shim: publish as a node would, pump once per period; same seed -> the same deliveries
    def faults():
        return [Delay(topics=("vehicle/odometry",), delay_s=0.03, jitter_s=0.02), Loss(topics=("vehicle/odometry",), share=0.3), Corrupt(topics=("vehicle/odometry",), share=0.2, n_bits=2)]

    items = odometry_stream(400)
    offline = FaultInjector(faults(), np.random.default_rng(42)).apply(items)
    got: list[tuple[str, object]] = []
    shim = FaultyPublish(FaultInjector(faults(), np.random.default_rng(42)), publish=lambda t, m: got.append((t, m)), publish_bytes=lambda t, b: got.append((t, b)))
    for it in items:
        shim.publish(it.t_ns, it.topic, it.payload)
        shim.pump(it.t_ns)
    shim.pump(items[-1].t_ns + 1_000_000_000)
    assert [p for _, p in got] == [it.payload for it in offline]


def test_bad_fault_definitions_name_the_problem():
    with pytest.raises(ConfigError, match="unknown topic"):
        Drop(topics=("sensors/nope",))
    with pytest.raises(ConfigError, match="share"):
        Loss(topics=("vehicle/odometry",), share=1.5)
    with pytest.raises(ConfigError, match="no field 'speed'"):
        Spikes(topics=("vehicle/odometry",), field="speed", magnitude=1.0)
    with pytest.raises(ConfigError, match="kind 'melt' unknown"):
        fault_from_dict({"kind": "melt", "topics": ["vehicle/odometry"]})
    with pytest.raises(ConfigError, match="end_s"):
        Drop(topics=("vehicle/odometry",), start_s=3.0, end_s=1.0)


DRIVE_LOOP = [n for n in sc_mod.scenario_names() if sc_mod.get_scenario(n).graph == "drive-loop"]


@pytest.mark.parametrize("name", DRIVE_LOOP)
def test_every_shipped_actuation_scenario_shows_its_expected_reaction(name):
    res = sc_mod.run_scenario(name, seed=2)
    failed = [(c.name, c.value, c.limit) for c in res.checks if not c.passed]
    assert res.passed, failed
    kinds = [e.kind for e in res.events]
    assert "fault_start" in kinds  # the log records the fault ...
    exp = sc_mod.get_scenario(name).expect
    if exp.stop_within_s or exp.reaction:
        assert "reaction" in kinds  # ... and the reaction


def test_scenario_runs_are_deterministic_per_seed():
    a = sc_mod.run_scenario("corrupt-commands", seed=9).to_dict()
    b = sc_mod.run_scenario("corrupt-commands", seed=9).to_dict()
    assert a == b


def test_checks_fail_when_the_expected_reaction_is_absent():
    """The verdict is not a rubber stamp: judge a fault-free run against a stop scenario."""
    from forkpilot.bus.graph import build_nodes, load_graph
    from forkpilot.bus.local import LocalBus

    nodes = build_nodes(load_graph(sc_mod.graph_path("drive-loop")))
    log = []
    LocalBus(nodes, observers=[lambda tp, m, t: log.append((t, tp, m))]).run(14_000_000_000)
    res = sc_mod.evaluate("kill-central-unit", sc_mod.get_scenario("kill-central-unit"), log, events=[])
    verdict = {c.name: c.passed for c in res.checks}
    assert verdict["stop_within_s"] is False and verdict["reaction"] is False and verdict["fault_logged"] is False
    assert verdict["no_collision"] and verdict["max_speed"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["truck-forged-commands"])  # the kills: test_deploy_node_faults.py
def test_whole_truck_scenarios_show_their_reaction(name):
    pytest.importorskip("forkpilot.guidance.run", reason="forkpilot run's graph builder is not in this build")
    try:
        sc_mod.graph_path("truck")
    except Exception as exc:  # the truck graph is not shipped in this build
        pytest.skip(str(exc))
    res = sc_mod.run_scenario(name, seed=0)
    assert res.passed, [(c.name, c.value, c.limit) for c in res.checks if not c.passed]
    reaction = next(c for c in res.checks if c.name == "reaction")
    assert reaction.value is not None and reaction.value < 0.5


def _record_drive_loop(path, duration_s: float) -> None:
    from forkpilot.bus.graph import build_nodes, load_graph
    from forkpilot.bus.local import LocalBus, node_name
    from forkpilot.bus.recorder import Recorder

    gpath = sc_mod.graph_path("drive-loop")
    nodes = build_nodes(load_graph(gpath))
    with Recorder(path, viz=False, graph_text=gpath.read_text(), node_order=[node_name(n) for n in nodes]) as rec:
        bus = LocalBus(nodes, recorder=rec)
        bus.run(int(duration_s * 1e9))
        rec.end_ns = bus.now_ns


def test_faults_on_a_recorded_log_and_replay_of_the_faulty_log(tmp_path):
    """On logs: drop the central unit's commands from a recorded run, then replay the faulty log
    through motor control: its outputs depart from the recording exactly when the command goes stale."""
    from forkpilot.bus.logread import iter_raw
    from forkpilot.bus.replay import replay
    from forkpilot.deploy.faults import apply_to_log

    src, out = tmp_path / "run.mcap", tmp_path / "faulty.mcap"
    _record_drive_loop(src, 7.0)
    sc = sc_mod.get_scenario("kill-central-unit")  # drop vehicle/actuator_command from 5 s to 9 s
    counts = apply_to_log(src, out, [fault_from_dict(f) for f in sc.faults], np.random.default_rng(0))
    before = [r.log_time_ns for r in iter_raw(src, {"vehicle/actuator_command"})]
    after = [r.log_time_ns for r in iter_raw(out, {"vehicle/actuator_command"})]
    in_window = [t for t in before if 5_000_000_000 <= t < 9_000_000_000]
    assert len(after) == len(before) - len(in_window) and in_window
    assert counts["read"] - counts["written"] == len(in_window)
    rep = replay(out, "motor_control")
    assert rep.error is None and rep.mismatch_count > 0
    first = min(m.t_ns for m in rep.mismatches if m.t_ns is not None)
    # the last command before the gap is at 4.98 s; motor control starts slowing three central-unit
    # periods (0.06 s) after it, at its next 10 ms step
    assert 5.04e9 < first <= 5.06e9


def test_corrupted_log_records_are_refused_on_replay(tmp_path):
    from forkpilot.bus.logread import iter_raw
    from forkpilot.deploy.faults import apply_to_log

    src, out = tmp_path / "run.mcap", tmp_path / "corrupt.mcap"
    _record_drive_loop(src, 6.0)
    sc = sc_mod.get_scenario("corrupt-commands")
    counts = apply_to_log(src, out, [fault_from_dict(f) for f in sc.faults], np.random.default_rng(1))
    assert counts["corrupted"] > 0 and counts["written"] == counts["read"]
    bad = 0
    for r in iter_raw(out, {"vehicle/actuator_command"}):
        try:
            r.decode()
        except codec.DecodeError:
            bad += 1
    assert 0 < bad <= counts["corrupted"]


def test_a_kill_on_a_log_removes_the_nodes_outputs_for_its_window(tmp_path):
    """On a log there is no process to stop: a kill of the central unit is its commands gone, the
    same deliveries as the drop scenario (kill-central-unit) over the same window."""
    from forkpilot.bus.logread import iter_raw
    from forkpilot.deploy.faults import Drop, Kill, apply_to_log

    src = tmp_path / "run.mcap"
    _record_drive_loop(src, 7.0)
    killed, dropped = tmp_path / "killed.mcap", tmp_path / "dropped.mcap"
    apply_to_log(src, killed, [Kill(topics=(), node="central_unit", start_s=5.0, end_s=6.0)], np.random.default_rng(0))
    apply_to_log(src, dropped, [Drop(topics=("vehicle/actuator_command",), start_s=5.0, end_s=6.0)], np.random.default_rng(0))
    times = lambda p: [r.log_time_ns for r in iter_raw(p, {"vehicle/actuator_command"})]  # noqa: E731
    assert times(killed) == times(dropped) and len(times(killed)) == len(times(src)) - 50  # 1 s at 50 Hz
    with pytest.raises(ConfigError, match="not a node of the log's graph"):
        apply_to_log(src, tmp_path / "x.mcap", [Kill(topics=(), node="vision", start_s=5.0, end_s=6.0)], np.random.default_rng(0))
