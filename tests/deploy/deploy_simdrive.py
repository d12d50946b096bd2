"""A simulated CiA 402 servo drive on a python-can bus, written from the profiles (CiA 301, CiA 402),
independent of the master in forkpilot.deploy.canopen: it encodes statuswords, answers NMT and SDO
(expedited transfers on its object dictionary, with the standard's abort codes), maps its PDOs from
the dictionary (0x1400/0x1600 RPDO1, 0x1800/0x1A00 TPDO1, 0x1801/0x1A01 TPDO2), consumes the master's
heartbeat as configured in 0x1016 (quick stop when the master goes silent), applies RPDOs and
answers SYNC with TPDOs.

Its manufacturer defaults are *not* the master's layout (RPDO1 maps the controlword only, TPDO1 the
statusword only, TPDO2 is disabled, no heartbeat consumer), as on a real drive out of the box: a
master that does not configure it by SDO never sees a usable actual value."""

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
FMT = {"u8": "<B", "i8": "<b", "u16": "<H", "u32": "<I", "i32": "<i"}
DEVICE_TYPE_CIA402 = 0x00020192  # 402 in the low word: a servo drive (CiA 402)


class Entry:
    def __init__(self, dtype: str, value: int, access: str = "rw", mappable: bool = False):
        self.dtype, self.value, self.access, self.mappable = dtype, value, access, mappable


class SimDrive:
    def __init__(self, channel: str, node_id: int, *, velocity_mode: bool, master_id: int = 1,
                 heartbeat_period_ns: int = 100_000_000,
                 accel_count_s2: float = 50_000.0, max_rate_count_s: float = 4000.0, position0: int = 0,
                 device_type: int = DEVICE_TYPE_CIA402, serial: int = 0x5EB1A1):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.node_id = node_id
        self.velocity_mode = velocity_mode
        self.master_id = master_id
        n = node_id
        self.od: dict[tuple[int, int], Entry] = {
            (0x1000, 0): Entry("u32", device_type, "ro"),
            (0x1016, 0): Entry("u8", 1, "ro"),
            (0x1016, 1): Entry("u32", 0),  # heartbeat consumer: off until configured
            (0x1017, 0): Entry("u16", heartbeat_period_ns // 1_000_000),
            (0x1018, 0): Entry("u8", 4, "ro"),
            (0x1018, 1): Entry("u32", 0x000004D2, "ro"),
            (0x1018, 2): Entry("u32", 0x00402001 + (0 if velocity_mode else 1), "ro"),
            (0x1018, 3): Entry("u32", 0x00010003, "ro"),
            (0x1018, 4): Entry("u32", serial + n, "ro"),
            (0x1400, 1): Entry("u32", 0x200 + n), (0x1400, 2): Entry("u8", 255),
            (0x1800, 1): Entry("u32", 0x180 + n), (0x1800, 2): Entry("u8", 255),
            (0x1801, 1): Entry("u32", 0x80000280 + n), (0x1801, 2): Entry("u8", 255),
            (0x6040, 0): Entry("u16", 0, "rw", True),
            (0x6041, 0): Entry("u16", 0, "ro", True),
            (0x6060, 0): Entry("i8", 0, "rw", True),
            (0x6064, 0): Entry("i32", 0, "ro", True),
            (0x606C, 0): Entry("i32", 0, "ro", True),
            (0x607A, 0): Entry("i32", 0, "rw", True),
            (0x60FF, 0): Entry("i32", 0, "rw", True),
        }
        for mapidx, default in ((0x1600, [0x60400010]), (0x1A00, [0x60410010]), (0x1A01, [0x60640020])):
            self.od[(mapidx, 0)] = Entry("u8", len(default))
            for k in range(1, 9):
                self.od[(mapidx, k)] = Entry("u32", default[k - 1] if k <= len(default) else 0)
        self.sdo_log: list[tuple[str, int, int, int]] = []  # (download|upload|abort, index, sub, value or code)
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
            elif cid == 0x600 + self.node_id and len(data) == 8 and self.nmt in (0x7F, 0x05):
                self._sdo(data)
            elif self._pdo_valid(0x1400) and cid == self.od[(0x1400, 1)].value & 0x7FF and self.nmt == 0x05:
                if self._unpack_rpdo(data):
                    self._apply_controlword(self.od[(0x6040, 0)].value)
                    self.target = self.od[(0x60FF if self.velocity_mode else 0x607A, 0)].value
                    self.mode = self.od[(0x6060, 0)].value
                    self.received_targets.append((t_ns, self.target))
            elif cid == 0x080 and self.nmt == 0x05:
                self._on_sync(t_ns)
        self._advance(t_ns)
        consumer = self.od[(0x1016, 1)].value
        timeout_ns = (consumer & 0xFFFF) * 1_000_000
        watched = (consumer >> 16) & 0x7F == self.master_id and timeout_ns > 0
        if watched and self.state == "enabled" and self.last_master_hb_ns is not None and t_ns - self.last_master_hb_ns > timeout_ns:
            self.state = "quick_stop"
            self.quick_stops += 1
        hb_ns = self.od[(0x1017, 0)].value * 1_000_000
        if hb_ns > 0 and t_ns - self.last_hb_sent_ns >= hb_ns:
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

    # ------------------------------------------------------------------ PDOs from the dictionary
    def _pdo_valid(self, comm: int) -> bool:
        return not self.od[(comm, 1)].value & 0x80000000

    def _mapped(self, mapidx: int) -> list[tuple[int, int, int]]:
        out = []
        for k in range(1, self.od[(mapidx, 0)].value + 1):
            v = self.od[(mapidx, k)].value
            out.append((v >> 16, (v >> 8) & 0xFF, v & 0xFF))
        return out

    def _unpack_rpdo(self, data: bytes) -> bool:
        entries = self._mapped(0x1600)
        if sum(bits for _, _, bits in entries) // 8 != len(data):
            return False  # a PDO of the wrong length is ignored (the drive would emit an EMCY)
        off = 0
        for idx, sub, bits in entries:
            e = self.od[(idx, sub)]
            (e.value,) = struct.unpack_from(FMT[e.dtype], data, off)
            off += bits // 8
        return True

    def _on_sync(self, t_ns: int) -> None:
        self.od[(0x6041, 0)].value = SW[self.state] | VOLTAGE_ENABLED_BIT
        self.od[(0x6064, 0)].value = int(round(self.position))
        self.od[(0x606C, 0)].value = int(round(self.velocity))
        for comm, mapidx in ((0x1800, 0x1A00), (0x1801, 0x1A01)):
            if self._pdo_valid(comm):
                data = b"".join(struct.pack(FMT[self.od[(i, s)].dtype], self.od[(i, s)].value) for i, s, _ in self._mapped(mapidx))
                self._send(self.od[(comm, 1)].value & 0x7FF, data)

    # ------------------------------------------------------------------ SDO server (expedited only)
    def _abort(self, index: int, sub: int, code: int) -> None:
        self.sdo_log.append(("abort", index, sub, code))
        self._send(0x580 + self.node_id, bytes((0x80,)) + struct.pack("<HBI", index, sub, code))

    def _sdo(self, data: bytes) -> None:
        cmd = data[0]
        index, sub = struct.unpack_from("<HB", data, 1)
        ccs = cmd >> 5
        if ccs == 4:  # the client aborted
            return
        if ccs == 2:  # upload
            e = self.od.get((index, sub))
            if e is None:
                return self._abort(index, sub, 0x06090011 if any(i == index for i, _ in self.od) else 0x06020000)
            raw = struct.pack(FMT[e.dtype], e.value)
            self.sdo_log.append(("upload", index, sub, e.value))
            self._send(0x580 + self.node_id, bytes((0x43 | ((4 - len(raw)) << 2),)) + struct.pack("<HB", index, sub) + raw.ljust(4, b"\0"))
            return
        if ccs != 1 or not cmd & 0x02:  # only expedited downloads
            return self._abort(index, sub, 0x05040001)
        e = self.od.get((index, sub))
        if e is None:
            return self._abort(index, sub, 0x06090011 if any(i == index for i, _ in self.od) else 0x06020000)
        if e.access == "ro":
            return self._abort(index, sub, 0x06010002)
        n = 4 - ((cmd >> 2) & 0x03) if cmd & 0x01 else 4
        if n != struct.calcsize(FMT[e.dtype]):
            return self._abort(index, sub, 0x06070010)
        (value,) = struct.unpack_from(FMT[e.dtype], data, 4)
        if index in (0x1600, 0x1A00, 0x1A01):
            comm = {0x1600: 0x1400, 0x1A00: 0x1800, 0x1A01: 0x1801}[index]
            if self._pdo_valid(comm):
                return self._abort(index, sub, 0x06010000)  # mapping changes need the PDO disabled first
            if sub > 0:
                if self.od[(index, 0)].value != 0:
                    return self._abort(index, sub, 0x06010000)
                target = self.od.get((value >> 16, (value >> 8) & 0xFF))
                if target is None:
                    return self._abort(index, sub, 0x06020000)
                if not target.mappable or (value & 0xFF) != 8 * struct.calcsize(FMT[target.dtype]):
                    return self._abort(index, sub, 0x06040041)
            elif value > 8 or sum(self.od[(index, k)].value & 0xFF for k in range(1, value + 1)) > 64:
                return self._abort(index, sub, 0x06040042)
        e.value = value
        self.sdo_log.append(("download", index, sub, value))
        self._send(0x580 + self.node_id, bytes((0x60,)) + struct.pack("<HB", index, sub) + b"\0\0\0\0")
