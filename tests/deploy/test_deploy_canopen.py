"""CANopen master against simulated CiA 402 drives on python-can's virtual bus (simulated time)."""

from __future__ import annotations

import math
import uuid

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from deploy_simdrive import SimDrive
from forkpilot.bus import schema as s
from forkpilot.deploy.canopen import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    CanDriveNode,
    DriveState,
    decode_statusword,
    next_controlword,
)
from forkpilot.deploy.config import default_config
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
CFG = default_config().canopen
PERIOD_NS = int(CFG.sync_period_s * 1e9)

# statuswords of CiA 402 Table "state coding" (bits 0-3, 5, 6)
CANONICAL = {
    0x0000: DriveState.NOT_READY,
    0x0040: DriveState.SWITCH_ON_DISABLED,
    0x0021: DriveState.READY_TO_SWITCH_ON,
    0x0023: DriveState.SWITCHED_ON,
    0x0027: DriveState.OPERATION_ENABLED,
    0x0007: DriveState.QUICK_STOP_ACTIVE,
    0x000F: DriveState.FAULT_REACTION_ACTIVE,
    0x0008: DriveState.FAULT,
}


@given(st.sampled_from(sorted(CANONICAL)), st.integers(0, 0xFFFF))
def test_statusword_decoding_ignores_bits_outside_the_state_mask(sw, noise):
    # bits 4 (voltage enabled), 7 (warning), 8-15 (manufacturer, target reached, ...) never change the state;
    # bit 5 is part of the state only when bit 6 is clear and the low nibble is not a fault/not-ready code
    relevant = 0x6F if CANONICAL[sw] in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON, DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE) else 0x4F
    word = (sw & relevant) | (noise & ~relevant & 0xFFFF)
    assert decode_statusword(word) == CANONICAL[sw]


def test_enabling_sequence_and_fault_reset_edge():
    assert next_controlword(DriveState.SWITCH_ON_DISABLED, 0) == CW_SHUTDOWN
    assert next_controlword(DriveState.READY_TO_SWITCH_ON, CW_SHUTDOWN) == CW_SWITCH_ON
    assert next_controlword(DriveState.SWITCHED_ON, CW_SWITCH_ON) == CW_ENABLE_OPERATION
    assert next_controlword(DriveState.OPERATION_ENABLED, CW_ENABLE_OPERATION) == CW_ENABLE_OPERATION
    # a fault is reset by a rising edge of bit 7: the word must alternate while the fault persists
    first = next_controlword(DriveState.FAULT, CW_ENABLE_OPERATION)
    second = next_controlword(DriveState.FAULT, first)
    assert first == CW_FAULT_RESET and second == CW_DISABLE_VOLTAGE
    assert next_controlword(DriveState.QUICK_STOP_ACTIVE, CW_ENABLE_OPERATION) == CW_DISABLE_VOLTAGE


class Rig:
    """Master node plus two simulated drives, stepped in simulated time (no sleeps)."""

    def __init__(self):
        channel = f"fp-{uuid.uuid4().hex}"
        self.master_bus = can.Bus(interface="virtual", channel=channel)
        self.node = CanDriveNode(self.master_bus, SPEC, CFG)
        self.traction = SimDrive(channel, CFG.traction_node_id, velocity_mode=True, master_id=CFG.master_node_id)
        self.steering = SimDrive(channel, CFG.steering_node_id, velocity_mode=False, master_id=CFG.master_node_id)
        self.t_ns = 0
        self.alive = {"traction": True, "steering": True, "master": True}
        self.outputs: list[dict] = []

    def run(self, seconds: float, cmd_fn=None) -> dict:
        out = {}
        for _ in range(int(round(seconds / CFG.sync_period_s))):
            self.t_ns += PERIOD_NS
            if self.alive["master"]:
                cmd = cmd_fn(self.t_ns) if cmd_fn else None
                out = self.node.update(self.t_ns, {"vehicle/drive_command": cmd})
                self.outputs.append(out)
            if self.alive["traction"]:
                self.traction.step(self.t_ns)
            if self.alive["steering"]:
                self.steering.step(self.t_ns)
        return out

    def close(self):
        for b in (self.master_bus, self.traction.bus, self.steering.bus):
            b.shutdown()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def command(t_ns, steer_rad, wheel_radps, **kw):
    return s.ActuatorCommand(t_ns=t_ns, steer_rad=steer_rad, wheel_radps=wheel_radps, source="test", **kw)


def test_bring_up_reaches_operation_enabled_and_valid_wheel_state(rig):
    out = rig.run(0.5)
    assert rig.traction.nmt == 0x05 and rig.steering.nmt == 0x05
    assert rig.traction.state == "enabled" and rig.steering.state == "enabled"
    assert out["vehicle/wheel_state"].valid
    assert "drives_ready" in rig.node.log.kinds()
    assert rig.node.log.count("nmt_start") == 2


def test_tracks_speed_and_steering_and_counts_encoder_ticks(rig):
    rig.run(0.3)
    steer_goal, wheel_goal = 0.2, 6.0  # 0.6 m/s
    start = rig.t_ns
    ramp = lambda t: command(t, steer_goal * min(1.0, (t - start) / 0.5e9), wheel_goal)  # within max rate 1.2 rad/s
    counts0 = rig.traction.position
    out = rig.run(2.0, ramp)
    ws = out["vehicle/wheel_state"]
    assert ws.valid
    assert ws.steer_rad == pytest.approx(steer_goal, abs=2 * SPEC.steer_rad_per_count)
    assert ws.wheel_radps == pytest.approx(wheel_goal, abs=SPEC.drive_rad_per_count * 2)
    # encoder counts reported = the drive's own integrated position (independent bookkeeping)
    enc = [o["sensors/encoders"] for o in rig.outputs if "sensors/encoders" in o]
    assert enc[-1].drive_count == pytest.approx(rig.traction.position, abs=1 + 6.0 / SPEC.drive_rad_per_count * 0.02)
    travelled_rad = (rig.traction.position - counts0) * SPEC.drive_rad_per_count
    # closed form: 2 s at 6 rad/s minus the acceleration ramp (accel 50000 counts/s^2)
    accel_rad_s2 = 50_000.0 * SPEC.drive_rad_per_count
    expected = wheel_goal * 2.0 - wheel_goal**2 / (2 * accel_rad_s2)
    assert travelled_rad == pytest.approx(expected, rel=0.02)
    assert [e.seq for e in enc] == list(range(1, len(enc) + 1))


@pytest.mark.parametrize(
    "steer, wheel, reason",
    [
        (1.8, 1.0, "steer_angle"),  # beyond ±90°
        (0.0, 25.0, "speed_forward"),  # 2.5 m/s > 2 m/s
        (0.0, -12.0, "speed_reverse"),  # -1.2 m/s < -1 m/s
        (math.nan, 1.0, "non_finite"),
        (0.0, math.inf, "non_finite"),
        (0.5, 1.0, "steer_rate"),  # a 0.5 rad jump in 10 ms is 50 rad/s > 1.2 rad/s
    ],
)
def test_out_of_limit_commands_are_refused_and_the_truck_stops(rig, steer, wheel, reason):
    rig.run(0.3)
    rig.run(1.0, lambda t: command(t, 0.0, 8.0))
    assert rig.traction.velocity > 0.9 * 8.0 / SPEC.drive_rad_per_count
    n_before = len(rig.traction.received_targets)
    rig.run(1.0, lambda t: command(t, steer, wheel))
    assert rig.node.gate.refused.get(reason, 0) == 100  # one refusal per distinct command, 100 commands
    # every target sent after the forged stream began is zero speed: never the forged one
    after = [tgt for _, tgt in rig.traction.received_targets[n_before + 1:]]
    assert after and all(t == 0 for t in after)
    assert abs(rig.traction.velocity) < 1.0
    assert rig.node.log.count("command_refused") == 1  # logged once for the run of identical refusals
    assert abs(rig.steering.position) <= 2  # steering held where it was (straight)


def test_invalid_flag_and_stale_command_stop_the_truck(rig):
    rig.run(0.3)
    rig.run(0.5, lambda t: command(t, 0.0, 5.0))
    frozen = command(rig.t_ns, 0.0, 5.0)
    t_frozen = rig.t_ns
    rig.run(0.5, lambda t: frozen)  # the central unit went quiet: the same message stays the "latest"
    stale_targets = [(t, v) for t, v in rig.traction.received_targets if t > t_frozen]
    first_zero = next(t for t, v in stale_targets if v == 0)
    assert (first_zero - t_frozen) / 1e9 <= CFG.command_timeout_s + 2 * CFG.sync_period_s
    assert abs(rig.traction.velocity) < 1.0
    rig.run(0.2, lambda t: command(t, 0.0, 5.0, valid=False))
    assert rig.node.gate.refused["invalid"] == 20


def test_drive_heartbeat_loss_invalidates_wheel_state_and_recovery(rig):
    rig.run(0.5)
    rig.alive["steering"] = False
    t_lost = rig.t_ns
    rig.run(0.6, lambda t: command(t, 0.0, 3.0))
    lost = [e for e in rig.node.log.events if e.kind == "drive_lost"]
    assert len(lost) == 1 and "steering" in lost[0].detail
    assert (lost[0].t_ns - t_lost) / 1e9 <= CFG.heartbeat_timeout_s + 2 * CFG.sync_period_s
    # actual values go stale first: wheel_state invalid within tpdo_timeout
    first_invalid = next(o["vehicle/wheel_state"].t_ns for o in rig.outputs if not o["vehicle/wheel_state"].valid and o["vehicle/wheel_state"].t_ns > t_lost)
    assert (first_invalid - t_lost) / 1e9 <= CFG.tpdo_timeout_s + 2 * CFG.sync_period_s
    rig.alive["steering"] = True
    out = rig.run(0.6, lambda t: command(t, 0.0, 3.0))
    assert out["vehicle/wheel_state"].valid
    assert rig.node.log.count("drive_found") >= 3  # two at start-up, one on return


def test_drive_fault_is_reset_and_master_loss_quick_stops_the_drive(rig):
    rig.run(0.5)
    rig.traction.inject_fault()
    rig.run(0.3, lambda t: command(t, 0.0, 2.0))
    assert "drive_fault_reset" in rig.node.log.kinds()
    assert rig.traction.state == "enabled"
    rig.run(1.0, lambda t: command(t, 0.0, 5.0))
    assert rig.traction.velocity > 0.9 * 5.0 / SPEC.drive_rad_per_count
    rig.alive["master"] = False  # the master process died: its heartbeat stops
    rig.run(1.0)
    assert rig.traction.quick_stops == 1 and rig.traction.state == "quick_stop"
    assert rig.traction.velocity == 0.0
