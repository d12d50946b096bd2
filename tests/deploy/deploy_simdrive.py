"""A simulated CiA 402 servo drive on a python-can bus, written from the profile, independent of the
master in forkpilot.deploy.canopen: it encodes statuswords, answers NMT, consumes the master's
heartbeat (quick stop when the master goes silent), applies RPDOs on SYNC and answers with TPDOs."""

from __future__ import annotations

import struct

import can

SW = {
    "not_ready": 0x0000,
    "switch_on_disabled": 0x0040,
    "ready": 0x0021,
    "switched_on": 0x0023,
    "enabled": 0x0027,
    "quick_stop": 0x0007,
    "fault": 0x0008,
}
VOLTAGE_ENABLED_BIT = 0x0010  # bit 4: set on a powered drive, ignored by the state decoding


class SimDrive:
    def __init__(self, channel: str, node_id: int, *, velocity_mode: bool, master_id: int = 1,
                 heartbeat_period_ns: int = 100_000_000, master_timeout_ns: int = 350_000_000,
                 accel_count_s2: float = 50_000.0, max_rate_count_s: float = 4000.0, position0: int = 0):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.node_id = node_id
        self.velocity_mode = velocity_mode
        self.master_id = master_id
        self.hb_ns = heartbeat_period_ns
        self.master_timeout_ns = master_timeout_ns
        self.accel = accel_count_s2
        self.max_rate = max_rate_count_s
        self.nmt = 0x00  # boot-up
        self.state = "switch_on_disabled"
        self.position = float(position0)
        self.velocity = 0.0
        self.target = 0
        self.controlword = 0
        self.mode = 0
        self.last_step_ns: int | None = None
        self.last_hb_sent_ns: int | None = None
        self.last_master_hb_ns: int | None = None
        self.received_targets: list[tuple[int, int]] = []  # (t_ns, target) of applied RPDOs
        self.quick_stops = 0
        self.booted = False

    def inject_fault(self) -> None:
        self.state = "fault"

    def close(self) -> None:
        self.bus.shutdown()

    def _send(self, can_id: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def _apply_controlword(self, cw: int) -> None:
        prev = self.controlword
        self.controlword = cw
        st = self.state
        if st == "fault":
            if cw & 0x80 and not prev & 0x80:
                self.state = "switch_on_disabled"
            return
        if cw & 0x02 == 0:  # disable voltage (bit 1 clear)
            self.state = "switch_on_disabled"
        elif cw & 0x06 == 0x02 and st in ("enabled", "switched_on", "ready"):  # quick stop: bit 2 clear
            self.state = "quick_stop" if st == "enabled" else "switch_on_disabled"
        elif cw & 0x0F == 0x06 and st in ("switch_on_disabled", "switched_on", "enabled"):
            self.state = "ready"
        elif cw & 0x0F == 0x07 and st in ("ready", "enabled"):
            self.state = "switched_on"
        elif cw & 0x0F == 0x0F and st in ("switched_on", "ready"):
            self.state = "enabled"

    def step(self, t_ns: int) -> None:
        if not self.booted:
            self.booted = True
            self._send(0x700 + self.node_id, bytes((0x00,)))
            self.nmt = 0x7F
            self.last_hb_sent_ns = t_ns
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            cid, data = msg.arbitration_id, bytes(msg.data)
            if cid == 0x000 and len(data) == 2 and data[1] in (0, self.node_id):
                if data[0] == 0x01:
                    self.nmt = 0x05
                elif data[0] == 0x02:
                    self.nmt = 0x04
                elif data[0] == 0x80:
                    self.nmt = 0x7F
            elif cid == 0x700 + self.master_id:
                self.last_master_hb_ns = t_ns
            elif cid == 0x200 + self.node_id and len(data) == 7 and self.nmt == 0x05:
                cw, target, mode = struct.unpack("<Hib", data)
                self._apply_controlword(cw)
                self.target, self.mode = target, mode
                self.received_targets.append((t_ns, target))
            elif cid == 0x080 and self.nmt == 0x05:
                self._on_sync(t_ns)
        self._advance(t_ns)
        if self.state == "enabled" and self.last_master_hb_ns is not None and t_ns - self.last_master_hb_ns > self.master_timeout_ns:
            self.state = "quick_stop"
            self.quick_stops += 1
        if t_ns - self.last_hb_sent_ns >= self.hb_ns:
            self._send(0x700 + self.node_id, bytes((self.nmt,)))
            self.last_hb_sent_ns = t_ns

    def _advance(self, t_ns: int) -> None:
        """Motion on the drive's own clock: a drive keeps braking when the SYNC master is gone."""
        dt = 0.0 if self.last_step_ns is None else (t_ns - self.last_step_ns) / 1e9
        self.last_step_ns = t_ns
        if self.velocity_mode:
            goal = float(self.target) if self.state == "enabled" else 0.0
            dv = goal - self.velocity
            lim = self.accel * dt
            self.velocity += max(-lim, min(lim, dv))
            self.position += self.velocity * dt
        elif self.state == "enabled":
            err = self.target - self.position
            lim = self.max_rate * dt
            step = max(-lim, min(lim, err))
            self.velocity = step / dt if dt > 0 else 0.0
            self.position += step
        else:
            self.velocity = 0.0

    def _on_sync(self, t_ns: int) -> None:
        sw = SW[self.state] | VOLTAGE_ENABLED_BIT
        self._send(0x180 + self.node_id, struct.pack("<Hi", sw, int(round(self.position))))
        self._send(0x280 + self.node_id, struct.pack("<i", int(round(self.velocity))))
