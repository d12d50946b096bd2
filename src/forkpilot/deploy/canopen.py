"""CANopen drive interface for traction and steering (CiA 301 communication, CiA 402 drive profile).

The paper's node a (motor control card) becomes two standard servo drives on a CAN bus: one for the
front drive wheel (profile velocity mode) and one for the steering (cyclic synchronous position mode).
This module is the master side:

- NMT: the master starts every drive that reports pre-operational / boot-up (command 0x01 on COB-ID 0);
- heartbeat consumer: a drive whose heartbeat (COB-ID 0x700 + id) has not been seen for
  ``heartbeat_timeout_s`` is *lost*; the master is itself a heartbeat producer so the drives can stop
  when the master dies;
- CiA 402 state machine: the statusword is decoded with the profile's masks and the controlword
  steps the drive to *Operation enabled* (shutdown -> switch on -> enable operation, fault reset on
  a rising edge of bit 7);
- SYNC every ``sync_period_s``: RPDOs go out before SYNC, the drives answer with TPDOs after it.

PDO mapping (written to each drive by SDO while it is pre-operational, :mod:`forkpilot.deploy.sdo`,
with ``canopen.configure_drives``; then the drive is started):

======== ============== ===========================================================================
PDO      COB-ID         content (little endian)
======== ============== ===========================================================================
RPDO1    0x200 + id     controlword 0x6040 (u16), target 0x60FF velocity or 0x607A position (i32),
                        modes of operation 0x6060 (i8)
TPDO1    0x180 + id     statusword 0x6041 (u16), position actual 0x6064 (i32)
TPDO2    0x280 + id     velocity actual 0x606C (i32)
======== ============== ===========================================================================

Units on the wire are encoder counts: the traction drive's position is the drive-wheel encoder
(``drive.encoder_counts_per_rev`` per wheel turn), its velocity counts/s; the steering drive's position
is the absolute steering encoder (``2**steering.encoder_bits`` per turn, 0 = straight ahead).

Interpretation: the paper says only that the motor card controls the drive and steering motors with
encoder feedback. We read "a user can replace the simulator with a real truck" as: the commonest
industrial servo interface (CiA 402 over CAN), driven synchronously at the paper's 10 ms period.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from enum import Enum, IntEnum

from forkpilot.bus import schema as s
from forkpilot.bus.node import NodeCore
from forkpilot.deploy.config import CanopenConfig, default_config
from forkpilot.deploy.events import EventLog
from forkpilot.vehicle.spec import VehicleSpec, default_spec

NMT_COB_ID = 0x000
SYNC_COB_ID = 0x080
TPDO1_BASE = 0x180
RPDO1_BASE = 0x200
TPDO2_BASE = 0x280
HEARTBEAT_BASE = 0x700

RPDO1 = struct.Struct("<Hib")
TPDO1 = struct.Struct("<Hi")
TPDO2 = struct.Struct("<i")

Frame = tuple[int, bytes]


class NmtCommand(IntEnum):
    START = 0x01
    STOP = 0x02
    PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(IntEnum):
    BOOTUP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class Mode(IntEnum):
    PROFILE_POSITION = 1
    PROFILE_VELOCITY = 3
    CYCLIC_SYNC_POSITION = 8


class DriveState(str, Enum):
    NOT_READY = "not_ready_to_switch_on"
    SWITCH_ON_DISABLED = "switch_on_disabled"
    READY_TO_SWITCH_ON = "ready_to_switch_on"
    SWITCHED_ON = "switched_on"
    OPERATION_ENABLED = "operation_enabled"
    QUICK_STOP_ACTIVE = "quick_stop_active"
    FAULT_REACTION_ACTIVE = "fault_reaction_active"
    FAULT = "fault"


# CiA 402 controlword commands (bits 0-3 and 7)
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_FAULT_RESET = 0x0080


def decode_statusword(statusword: int) -> DriveState:
    """The CiA 402 state encoded in a statusword (bits 0-3, 5, 6; other bits ignored)."""
    sw = statusword & 0xFFFF
    if sw & 0x4F == 0x00:
        return DriveState.NOT_READY
    if sw & 0x4F == 0x40:
        return DriveState.SWITCH_ON_DISABLED
    if sw & 0x4F == 0x0F:
        return DriveState.FAULT_REACTION_ACTIVE
    if sw & 0x4F == 0x08:
        return DriveState.FAULT
    masked = sw & 0x6F
    if masked == 0x21:
        return DriveState.READY_TO_SWITCH_ON
    if masked == 0x23:
        return DriveState.SWITCHED_ON
    if masked == 0x27:
        return DriveState.OPERATION_ENABLED
    if masked == 0x07:
        return DriveState.QUICK_STOP_ACTIVE
    # bit patterns the profile leaves undefined: treat as not ready (never as enabled)
    return DriveState.NOT_READY


def next_controlword(state: DriveState, previous_cw: int) -> int:
    """The controlword that moves a drive one step towards *Operation enabled*.

    A fault is reset by a rising edge of bit 7, so the word alternates 0x00 / 0x80 while the drive
    stays in fault. Quick stop active is left through *disable voltage* (transition 12), after which
    the normal enabling sequence runs again: a drive that stopped by itself restarts only through the
    full sequence, never by jumping back to motion."""
    if state == DriveState.FAULT:
        return CW_DISABLE_VOLTAGE if previous_cw & CW_FAULT_RESET else CW_FAULT_RESET
    if state == DriveState.SWITCH_ON_DISABLED:
        return CW_SHUTDOWN
    if state == DriveState.READY_TO_SWITCH_ON:
        return CW_SWITCH_ON
    if state in (DriveState.SWITCHED_ON, DriveState.OPERATION_ENABLED):
        return CW_ENABLE_OPERATION
    return CW_DISABLE_VOLTAGE  # not ready, fault reaction, quick stop active


def nmt_frame(command: NmtCommand, node_id: int) -> Frame:
    return (NMT_COB_ID, bytes((int(command), node_id)))


def heartbeat_frame(node_id: int, state: NmtState) -> Frame:
    return (HEARTBEAT_BASE + node_id, bytes((int(state),)))


def rpdo1_frame(node_id: int, controlword: int, target: int, mode: Mode) -> Frame:
    return (RPDO1_BASE + node_id, RPDO1.pack(controlword & 0xFFFF, _clamp_i32(target), int(mode)))


def _clamp_i32(v: int) -> int:
    return max(-(1 << 31), min((1 << 31) - 1, int(v)))


@dataclass
class DriveLink:
    """What the master knows of one drive."""

    role: str
    node_id: int
    mode: Mode
    nmt: NmtState | None = None
    last_heartbeat_ns: int | None = None
    statusword: int = 0
    position_count: int = 0
    velocity_count_s: int = 0
    position_unwrapped: int = 0
    last_tpdo1_ns: int | None = None
    last_tpdo2_ns: int | None = None
    controlword: int = CW_DISABLE_VOLTAGE
    last_nmt_start_ns: int | None = None
    lost: bool = True
    new_tpdo1: bool = False
    sdo: object | None = None  # the SdoClient configuring it (None: not begun)
    configured: bool = False
    config_error: str | None = None
    identity: dict = field(default_factory=dict)
    _raw_position: int | None = field(default=None, repr=False)

    @property
    def state(self) -> DriveState:
        return decode_statusword(self.statusword)


class Cia402Master:
    """Pure master protocol for the two drives: frames in (:meth:`on_frame`), frames out (:meth:`cycle`).

    Never touches a CAN interface or a clock, so it is tested frame by frame; :class:`CanDriveNode`
    wires it to python-can."""

    def __init__(self, config: CanopenConfig | None = None, log: EventLog | None = None):
        self.cfg = config or default_config().canopen
        self.log = log or EventLog("canopen")
        self.drives = {
            "traction": DriveLink("traction", self.cfg.traction_node_id, Mode.PROFILE_VELOCITY),
            "steering": DriveLink("steering", self.cfg.steering_node_id, Mode.CYCLIC_SYNC_POSITION),
        }
        self._by_id = {d.node_id: d for d in self.drives.values()}
        self._last_heartbeat_sent_ns: int | None = None
        self._hb_timeout_ns = int(self.cfg.heartbeat_timeout_s * 1e9)
        self._tpdo_timeout_ns = int(self.cfg.tpdo_timeout_s * 1e9)
        self.frames_ignored = 0
        self._pending: list[Frame] = []  # frames an answer calls for (an SDO abort), sent next cycle

    def _configuration(self, d: DriveLink):
        from forkpilot.deploy.sdo import SdoClient, drive_configuration

        target = 0x60FF if d.mode == Mode.PROFILE_VELOCITY else 0x607A
        plan = drive_configuration(d.node_id, target, int(d.mode), self.cfg.master_node_id, int(round(self.cfg.drive_heartbeat_period_s * 1e3)), int(round(self.cfg.drive_master_timeout_s * 1e3)))
        return SdoClient(d.node_id, plan, self.cfg.sdo_timeout_s)

    def _configure(self, t_ns: int, d: DriveLink) -> list[Frame]:
        """One step of a pre-operational drive's SDO configuration."""
        if d.sdo is None:
            d.sdo = self._configuration(d)
            self.log.record(t_ns, "drive_configuring", f"{d.role} (node {d.node_id}): {len(d.sdo.transfers)} SDO transfers", level=20)
        frames = d.sdo.poll(t_ns)
        if d.sdo.ok and not d.configured:
            d.configured = True
            d.identity = d.sdo.results()
            ident = ", ".join(f"{k} 0x{v:08X}" for k, v in d.identity.items() if k in ("device_type", "vendor_id", "product_code", "revision", "serial"))
            self.log.record(t_ns, "drive_configured", f"{d.role} (node {d.node_id}): PDO mapping and heartbeats written; {ident}", level=20)
        elif d.sdo.error is not None and d.config_error is None:
            d.config_error = d.sdo.error
            self.log.record(t_ns, "drive_config_failed", f"{d.role} (node {d.node_id}) not started: {d.sdo.error}")
        return frames

    def on_frame(self, t_ns: int, can_id: int, data: bytes) -> None:
        from forkpilot.deploy.sdo import SDO_TX_BASE

        base, node_id = can_id & 0x780, can_id & 0x7F
        drive = self._by_id.get(node_id)
        if drive is not None and base == SDO_TX_BASE and drive.sdo is not None:
            self._pending += drive.sdo.on_frame(t_ns, can_id, data)
            dt = drive.sdo.results().get("device_type")
            if dt is not None and dt & 0xFFFF != 402 and drive.sdo.error is None:
                # writing a servo drive's mapping into another kind of device would be nonsense
                drive.sdo.error = f"0x1000 device type 0x{dt:08X}: not a CiA 402 drive (low word {dt & 0xFFFF}, expected 402)"
            return
        if drive is None or base not in (HEARTBEAT_BASE, TPDO1_BASE, TPDO2_BASE):
            return
        if base == HEARTBEAT_BASE and len(data) == 1:
            try:
                state = NmtState(data[0] & 0x7F)
            except ValueError:
                self.frames_ignored += 1
                return
            if state == NmtState.BOOTUP and drive.nmt not in (None, NmtState.BOOTUP):
                self.log.record(t_ns, "drive_rebooted", f"{drive.role} (node {node_id}) sent boot-up")
            if state == NmtState.BOOTUP:
                # a rebooted drive has its manufacturer's mapping again: configure it anew
                drive.sdo, drive.configured, drive.config_error = None, False, None
            drive.nmt = state
            drive.last_heartbeat_ns = t_ns
            if drive.lost:
                drive.lost = False
                self.log.record(t_ns, "drive_found", f"{drive.role} (node {node_id}) heartbeat {state.name}")
        elif base == TPDO1_BASE and len(data) == TPDO1.size:
            drive.statusword, raw = TPDO1.unpack(data)
            if drive._raw_position is None:
                drive.position_unwrapped = raw
            else:
                # the int32 count wraps after ~330 km of travel; keep a cumulative int64
                delta = ((raw - drive._raw_position + (1 << 31)) % (1 << 32)) - (1 << 31)
                drive.position_unwrapped += delta
            drive._raw_position = raw
            drive.position_count = raw
            drive.last_tpdo1_ns = t_ns
            drive.new_tpdo1 = True
        elif base == TPDO2_BASE and len(data) == TPDO2.size:
            (drive.velocity_count_s,) = TPDO2.unpack(data)
            drive.last_tpdo2_ns = t_ns
        else:
            self.frames_ignored += 1

    def _check_heartbeats(self, t_ns: int) -> None:
        for d in self.drives.values():
            if d.lost:
                continue
            if d.last_heartbeat_ns is None or t_ns - d.last_heartbeat_ns > self._hb_timeout_ns:
                d.lost = True
                d.nmt = None
                self.log.record(t_ns, "drive_lost", f"{d.role} (node {d.node_id}): no heartbeat for {self.cfg.heartbeat_timeout_s} s")

    def drive_ok(self, t_ns: int, role: str) -> tuple[bool, str]:
        d = self.drives[role]
        if d.lost:
            return False, f"{role}: no heartbeat"
        if d.config_error is not None:
            return False, f"{role}: configuration failed ({d.config_error})"
        if d.nmt != NmtState.OPERATIONAL:
            return False, f"{role}: NMT {d.nmt.name if d.nmt is not None else 'unknown'}"
        if d.last_tpdo1_ns is None or t_ns - d.last_tpdo1_ns > self._tpdo_timeout_ns:
            return False, f"{role}: actual values stale"
        if d.state != DriveState.OPERATION_ENABLED:
            return False, f"{role}: {d.state.value}"
        return True, ""

    def cycle(self, t_ns: int, steer_target_count: int, velocity_target_count_s: int) -> list[Frame]:
        """Frames of one SYNC period, in bus order: NMT starts, heartbeat, RPDOs, SYNC."""
        self._check_heartbeats(t_ns)
        frames: list[Frame] = self._pending
        self._pending = []
        retry_ns = int(self.cfg.nmt_retry_s * 1e9)
        for d in self.drives.values():
            if d.nmt in (NmtState.PRE_OPERATIONAL, NmtState.BOOTUP, NmtState.STOPPED):
                if self.cfg.configure_drives and not d.configured:
                    if d.config_error is None:
                        frames += self._configure(t_ns, d)
                    if not d.configured:
                        continue  # never started with a mapping it may not have
                if d.last_nmt_start_ns is None or t_ns - d.last_nmt_start_ns >= retry_ns:
                    frames.append(nmt_frame(NmtCommand.START, d.node_id))
                    d.last_nmt_start_ns = t_ns
                    self.log.record(t_ns, "nmt_start", f"{d.role} (node {d.node_id}) was {d.nmt.name}", level=20)
        hb_ns = int(self.cfg.heartbeat_period_s * 1e9)
        if self._last_heartbeat_sent_ns is None or t_ns - self._last_heartbeat_sent_ns >= hb_ns:
            frames.append(heartbeat_frame(self.cfg.master_node_id, NmtState.OPERATIONAL))
            self._last_heartbeat_sent_ns = t_ns
        for d in self.drives.values():
            if d.lost or d.nmt != NmtState.OPERATIONAL:
                continue
            cw = next_controlword(d.state, d.controlword)
            if d.state == DriveState.FAULT and not (d.controlword & CW_FAULT_RESET):
                self.log.record(t_ns, "drive_fault_reset", f"{d.role} (node {d.node_id})")
            d.controlword = cw
            enabled = d.state == DriveState.OPERATION_ENABLED
            if d.role == "traction":
                target = velocity_target_count_s if enabled else 0
            else:
                # until enabled, the position target follows the actual position so that enabling never jumps
                target = steer_target_count if enabled else d.position_count
            frames.append(rpdo1_frame(d.node_id, cw, target, d.mode))
        frames.append((SYNC_COB_ID, b""))
        return frames


@dataclass
class GateDecision:
    accepted: bool
    reason: str = ""


class CommandGate:
    """Refuses drive commands outside the vehicle's limits, whatever their source.

    Checks, in order: present, ``valid``, fresh (``command_timeout_s``), finite, |φ| <= max angle,
    steering rate between consecutive commands <= max rate × (1 + tolerance) (the time between them
    counted at most ``command_timeout_s``), wheel surface speed
    within [−max reverse, max forward]. Refusals are counted per reason and logged once per run of
    identical refusals. A refused command is never executed: the drives are told to stop."""

    def __init__(self, spec: VehicleSpec, config: CanopenConfig, log: EventLog):
        self.spec, self.cfg, self.log = spec, config, log
        self.timeout_ns = int(config.command_timeout_s * 1e9)
        self.refused: dict[str, int] = {}
        self._last_t_ns: int | None = None
        self._last_decision = GateDecision(False, "missing")
        self._accepted: s.ActuatorCommand | None = None

    def _judge(self, cmd: s.ActuatorCommand, measured_steer_rad: float | None) -> str:
        st, d = self.spec.steering, self.spec.drive
        if not cmd.valid:
            return "invalid"
        if not (math.isfinite(cmd.steer_rad) and math.isfinite(cmd.wheel_radps)):
            return "non_finite"
        if abs(cmd.steer_rad) > st.max_angle_rad + 1e-9:
            return "steer_angle"
        speed_mps = cmd.wheel_radps * self.spec.geometry.wheel_radius_m
        if speed_mps > d.max_speed_mps + 1e-9:
            return "speed_forward"
        if speed_mps < -d.max_reverse_mps - 1e-9:
            return "speed_reverse"
        ref = self._accepted
        slack = 1.0 + self.cfg.steer_rate_tolerance
        if ref is not None and cmd.t_ns > ref.t_ns:
            # capped at the command timeout: a forged far-away angle must not become acceptable by waiting
            dt_s = min(cmd.t_ns - ref.t_ns, self.timeout_ns) / 1e9
            if abs(cmd.steer_rad - ref.steer_rad) > st.max_rate_radps * dt_s * slack + 1e-9:
                return "steer_rate"
        elif ref is None and measured_steer_rad is not None:
            # first command: it must start where the wheel is (one period of travel allowed)
            if abs(cmd.steer_rad - measured_steer_rad) > st.max_rate_radps * self.cfg.sync_period_s * slack + 1e-3:
                return "steer_rate"
        return ""

    def check(self, t_ns: int, cmd: s.ActuatorCommand | None, measured_steer_rad: float | None = None) -> GateDecision:
        if cmd is None:
            return GateDecision(False, "missing")
        if cmd.t_ns != self._last_t_ns:
            self._last_t_ns = cmd.t_ns
            why = self._judge(cmd, measured_steer_rad)
            if why:
                self.refused[why] = self.refused.get(why, 0) + 1
                if self._last_decision.reason != why:
                    self.log.record(t_ns, "command_refused", f"{why}: steer {cmd.steer_rad:.4g} rad, wheel {cmd.wheel_radps:.4g} rad/s, source {cmd.source!r}")
                self._last_decision = GateDecision(False, why)
            else:
                self._accepted = cmd
                self._last_decision = GateDecision(True)
        if self._last_decision.accepted and t_ns - cmd.t_ns > self.timeout_ns:
            return GateDecision(False, "stale")
        return self._last_decision

    @property
    def accepted(self) -> s.ActuatorCommand | None:
        """The last command that passed every check (the one the drives may execute)."""
        return self._accepted

    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())


class CanDriveNode(NodeCore):
    """Drive commands -> CANopen drives; TPDO actual values -> wheel state and encoder ticks.

    The hardware edge of the motor-control path: ``update`` drains the CAN interface, gates the
    latest ``vehicle/drive_command`` (:class:`CommandGate`), runs one SYNC cycle of
    :class:`Cia402Master` and publishes what the drives measured. A refused, stale or missing command
    commands zero wheel speed with the steering held where it is. ``vehicle/wheel_state`` is
    ``valid=False`` whenever a drive is lost, not operational, not enabled or its actual values are
    stale; ``sensors/encoders`` is published only when the traction drive sent fresh actual values,
    so dead reckoning sees a silent drive as missing ticks, never as a standing truck."""

    name = "can_drive"
    inputs = {"vehicle/drive_command": "latest"}
    outputs = ("vehicle/wheel_state", "sensors/encoders")

    def __init__(self, can_bus=None, spec: VehicleSpec | None = None, config: CanopenConfig | None = None, interface: str | None = None, channel: str | None = None):
        import can

        from forkpilot.errors import ConfigError

        self._can = can
        if can_bus is None:
            # from a graph file: params {interface: socketcan, channel: can0}
            if not interface or not channel:
                raise ConfigError("CanDriveNode needs a python-can bus or the params interface and channel (e.g. socketcan, can0)")
            try:
                can_bus = can.Bus(interface=interface, channel=channel)
            except (can.CanError, OSError, ValueError, ImportError) as exc:
                raise ConfigError(f"CanDriveNode: cannot open CAN interface {interface!r} channel {channel!r}: {exc}") from None
        self.bus = can_bus
        self.spec = spec or default_spec()
        self.cfg = config or default_config().canopen
        self.period_s = self.cfg.sync_period_s
        self.log = EventLog(self.name)
        self.master = Cia402Master(self.cfg, self.log)
        self.gate = CommandGate(self.spec, self.cfg, self.log)
        self._was_ok: bool | None = None
        self._steer_hold_count = 0
        self.seq = 0
        self.send_errors = 0

    def _drain(self, t_ns: int) -> None:
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            self.master.on_frame(t_ns, msg.arbitration_id, bytes(msg.data))

    def _send(self, t_ns: int, frames: list[Frame]) -> None:
        for can_id, data in frames:
            try:
                self.bus.send(self._can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
            except self._can.CanError as exc:
                self.send_errors += 1
                self.log.record(t_ns, "can_send_error", str(exc))

    def update(self, t_ns, inputs):
        self._drain(t_ns)
        steer_drive = self.master.drives["steering"]
        traction = self.master.drives["traction"]
        measured_steer = steer_drive.position_count * self.spec.steer_rad_per_count if steer_drive.last_tpdo1_ns is not None else None
        decision = self.gate.check(t_ns, inputs.get("vehicle/drive_command"), measured_steer)
        if decision.accepted:
            cmd = self.gate.accepted
            steer_count = int(round(cmd.steer_rad / self.spec.steer_rad_per_count))
            vel_count_s = int(round(cmd.wheel_radps / self.spec.drive_rad_per_count))
            self._steer_hold_count = steer_count
        else:
            steer_count = self._steer_hold_count if self.gate.accepted is not None else steer_drive.position_count
            vel_count_s = 0
        self._send(t_ns, self.master.cycle(t_ns, steer_count, vel_count_s))

        ok_t, why_t = self.master.drive_ok(t_ns, "traction")
        ok_s, why_s = self.master.drive_ok(t_ns, "steering")
        ok = ok_t and ok_s
        if ok != self._was_ok:
            if ok:
                self.log.record(t_ns, "drives_ready", "both drives operation enabled", level=20)
            elif self._was_ok is not None:
                self.log.record(t_ns, "drives_not_ready", "; ".join(w for w in (why_t, why_s) if w))
            self._was_ok = ok
        out: dict = {
            "vehicle/wheel_state": s.WheelState(
                t_ns=t_ns,
                valid=ok,
                steer_rad=steer_drive.position_count * self.spec.steer_rad_per_count,
                wheel_radps=traction.velocity_count_s * self.spec.drive_rad_per_count,
            )
        }
        if traction.new_tpdo1 and steer_drive.last_tpdo1_ns is not None:
            traction.new_tpdo1 = False
            self.seq += 1
            out["sensors/encoders"] = s.EncoderTicks(
                t_ns=t_ns,
                valid=ok_t and steer_drive.last_tpdo1_ns is not None and not steer_drive.lost,
                drive_count=traction.position_unwrapped,
                steer_count=steer_drive.position_count,
                seq=self.seq,
            )
        return out
