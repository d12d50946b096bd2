"""CANopen SDO client (CiA 301 §7.2.4): expedited download and upload, aborts, and the transfers
that configure a CiA 402 drive for :mod:`forkpilot.deploy.canopen`.

A transfer is one request (COB-ID 0x600 + node id) and one answer (0x580 + node id), 8 data bytes:

========================= ============================================================
request / answer          byte 0 (command specifier), bytes 1-2 index (LE), 3 subindex, 4-7 data
========================= ============================================================
expedited download        0x23 / 0x27 / 0x2B / 0x2F: 4 / 3 / 2 / 1 data bytes; answer 0x60
upload                    0x40; answer 0x43 / 0x47 / 0x4B / 0x4F (expedited, 4..1 bytes), or 0x42
                          (expedited, size not indicated), or 0x41 (segmented: refused here)
abort (either side)       0x80, bytes 4-7 the abort code (u32 LE)
========================= ============================================================

:class:`SdoClient` is pure like the CiA 402 master: :meth:`SdoClient.poll` gives the frame to send
(the next request, or an abort after ``timeout_s`` without an answer), :meth:`SdoClient.on_frame`
takes the server's answer. Transfers run one at a time, in order; the first abort (the server's or
a timeout) ends the sequence, and :attr:`SdoClient.error` names the object and the abort code's
meaning from the standard's table.

Interpretation: the issue asks for a drive "a user can put in place of the simulator"; a real drive
comes with its manufacturer's PDO mapping, so the master writes the mapping it needs (RPDO1, TPDO1,
TPDO2 of the canopen module, synchronous), the heartbeats (the drive's producer time and its
consumer of the master, so the drive quick-stops when the master goes silent) and reads the
identity object (0x1018) and device type (0x1000, whose low 16 bits must say CiA 402) while the
drive is pre-operational, before starting it. Segmented transfers (objects longer than 4 bytes:
device name strings) are not needed for that and are aborted with 0x05040001.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

SDO_TX_BASE = 0x580  # server -> client
SDO_RX_BASE = 0x600  # client -> server

#: CiA 301 table 22: SDO abort codes
ABORT_CODES: dict[int, str] = {
    0x05030000: "toggle bit not alternated",
    0x05040000: "SDO protocol timed out",
    0x05040001: "client/server command specifier not valid or unknown",
    0x05040002: "invalid block size",
    0x05040003: "invalid sequence number",
    0x05040004: "CRC error",
    0x05040005: "out of memory",
    0x06010000: "unsupported access to an object",
    0x06010001: "attempt to read a write only object",
    0x06010002: "attempt to write a read only object",
    0x06020000: "object does not exist in the object dictionary",
    0x06040041: "object cannot be mapped to the PDO",
    0x06040042: "the number and length of the objects to be mapped would exceed the PDO length",
    0x06040043: "general parameter incompatibility",
    0x06040047: "general internal incompatibility in the device",
    0x06060000: "access failed due to a hardware error",
    0x06070010: "data type does not match, length of service parameter does not match",
    0x06070012: "data type does not match, length of service parameter too high",
    0x06070013: "data type does not match, length of service parameter too low",
    0x06090011: "sub-index does not exist",
    0x06090030: "invalid value for parameter (download only)",
    0x06090031: "value of parameter written too high (download only)",
    0x06090032: "value of parameter written too low (download only)",
    0x06090036: "maximum value is less than minimum value",
    0x060A0023: "resource not available: SDO connection",
    0x08000000: "general error",
    0x08000020: "data cannot be transferred or stored to the application",
    0x08000021: "data cannot be transferred or stored to the application because of local control",
    0x08000022: "data cannot be transferred or stored to the application because of the present device state",
    0x08000023: "object dictionary dynamic generation fails or no object dictionary is present",
    0x08000024: "no data available",
}

ABORT_TIMEOUT = 0x05040000
ABORT_BAD_COMMAND = 0x05040001

#: struct formats of the data types used here (little endian)
FORMATS = {"u8": "<B", "i8": "<b", "u16": "<H", "i16": "<h", "u32": "<I", "i32": "<i"}


def abort_text(code: int) -> str:
    return f"0x{code:08X} ({ABORT_CODES.get(code, 'manufacturer-specific or unknown abort code')})"


def download_request(index: int, sub: int, data: bytes) -> bytes:
    """Expedited download of 1-4 bytes: ccs 1, n = 4 - len, e = 1, s = 1."""
    if not 1 <= len(data) <= 4:
        raise ValueError(f"an expedited download carries 1 to 4 bytes, got {len(data)}")
    return bytes((0x20 | ((4 - len(data)) << 2) | 0x03,)) + struct.pack("<HB", index, sub) + data.ljust(4, b"\0")


def upload_request(index: int, sub: int) -> bytes:
    return bytes((0x40,)) + struct.pack("<HB", index, sub) + b"\0\0\0\0"


def abort_frame_data(index: int, sub: int, code: int) -> bytes:
    return bytes((0x80,)) + struct.pack("<HBI", index, sub, code)


@dataclass
class Transfer:
    """One SDO transfer: a download of ``value`` as ``dtype``, or an upload (``value`` None) whose
    answer is decoded as ``dtype``. ``name`` is what the logs call it."""

    index: int
    sub: int
    dtype: str
    value: int | None = None
    name: str = ""
    result: int | None = None

    @property
    def is_download(self) -> bool:
        return self.value is not None

    def request(self) -> bytes:
        if self.is_download:
            return download_request(self.index, self.sub, struct.pack(FORMATS[self.dtype], self.value))
        return upload_request(self.index, self.sub)

    def label(self) -> str:
        return f"0x{self.index:04X}:{self.sub:02X}" + (f" {self.name}" if self.name else "")


@dataclass
class SdoClient:
    """Runs ``transfers`` in order against server ``node_id`` (pure: frames in, frames out)."""

    node_id: int
    transfers: list[Transfer]
    timeout_s: float
    done: list[Transfer] = field(default_factory=list)
    error: str | None = None
    _sent_ns: int | None = None

    @property
    def finished(self) -> bool:
        return self.error is not None or not self.transfers

    @property
    def ok(self) -> bool:
        return self.error is None and not self.transfers

    def poll(self, t_ns: int) -> list[tuple[int, bytes]]:
        """The frames to send now: the next request, or an abort when the answer is overdue."""
        if self.finished:
            return []
        cur = self.transfers[0]
        if self._sent_ns is None:
            self._sent_ns = t_ns
            return [(SDO_RX_BASE + self.node_id, cur.request())]
        if t_ns - self._sent_ns > self.timeout_s * 1e9:
            self._fail(cur, ABORT_TIMEOUT, "no answer within " + f"{self.timeout_s:g} s")
            return [(SDO_RX_BASE + self.node_id, abort_frame_data(cur.index, cur.sub, ABORT_TIMEOUT))]
        return []

    def _fail(self, cur: Transfer, code: int, why: str = "") -> None:
        self.error = f"{cur.label()}: {'upload' if not cur.is_download else 'download'} aborted {abort_text(code)}" + (f": {why}" if why else "")

    def on_frame(self, t_ns: int, can_id: int, data: bytes) -> list[tuple[int, bytes]]:
        """Take a frame from the bus; returns the frames to send at once (an abort of a reply we
        cannot take)."""
        if can_id != SDO_TX_BASE + self.node_id or self.finished or self._sent_ns is None or len(data) != 8:
            return []
        cur = self.transfers[0]
        cmd = data[0]
        index, sub = struct.unpack_from("<HB", data, 1)
        if (index, sub) != (cur.index, cur.sub):
            return []  # an answer to someone else's transfer (another client on the bus)
        if cmd == 0x80:
            (code,) = struct.unpack_from("<I", data, 4)
            self._fail(cur, code, "refused by the drive")
            return []
        if cur.is_download:
            if cmd != 0x60:
                self._fail(cur, ABORT_BAD_COMMAND, f"answer 0x{cmd:02X} to a download")
                return [(SDO_RX_BASE + self.node_id, abort_frame_data(index, sub, ABORT_BAD_COMMAND))]
            cur.result = cur.value
        else:
            if cmd & 0xE0 != 0x40 or not cmd & 0x02:
                why = "segmented upload (object longer than 4 bytes) not supported" if cmd & 0xE3 == 0x41 else f"answer 0x{cmd:02X} to an upload"
                self._fail(cur, ABORT_BAD_COMMAND, why)
                return [(SDO_RX_BASE + self.node_id, abort_frame_data(index, sub, ABORT_BAD_COMMAND))]
            size = struct.calcsize(FORMATS[cur.dtype])
            n = 4 - ((cmd >> 2) & 0x03) if cmd & 0x01 else 4
            if cmd & 0x01 and n != size:
                self._fail(cur, 0x06070010, f"{n} bytes for a {cur.dtype}")
                return [(SDO_RX_BASE + self.node_id, abort_frame_data(index, sub, 0x06070010))]
            (cur.result,) = struct.unpack_from(FORMATS[cur.dtype], data, 4)
        self.done.append(self.transfers.pop(0))
        self._sent_ns = None
        return []

    def results(self) -> dict[str, int]:
        return {t.name or t.label(): t.result for t in self.done if t.result is not None}


# ---------------------------------------------------------------------- CiA 402 drive configuration


def _mapping(index: int, sub: int, bits: int) -> int:
    return (index << 16) | (sub << 8) | bits


def drive_configuration(node_id: int, target_object: int, mode: int, master_id: int, heartbeat_ms: int, master_timeout_ms: int) -> list[Transfer]:
    """The transfers that give a drive the canopen module's PDO layout, synchronous, with the heartbeats,
    then read its device type and identity. CiA 301 §7.4.2: a PDO is disabled (COB-ID bit 31) and
    its mapping count set to 0 before the entries are written, then the count and COB-ID restored."""
    disabled = 0x80000000
    t: list[Transfer] = [
        Transfer(0x1000, 0, "u32", name="device_type"),
        Transfer(0x1017, 0, "u16", heartbeat_ms, "producer_heartbeat_ms"),  # first: the master must keep hearing it
    ]
    for comm, mapidx, cob, entries in (
        (0x1400, 0x1600, 0x200 + node_id, [(0x6040, 0, 16), (target_object, 0, 32), (0x6060, 0, 8)]),  # RPDO1
        (0x1800, 0x1A00, 0x180 + node_id, [(0x6041, 0, 16), (0x6064, 0, 32)]),  # TPDO1
        (0x1801, 0x1A01, 0x280 + node_id, [(0x606C, 0, 32)]),  # TPDO2
    ):
        kind = "rpdo" if comm < 0x1800 else "tpdo"
        t.append(Transfer(comm, 1, "u32", disabled | cob, f"{kind} 0x{comm:04X} disable"))
        t.append(Transfer(mapidx, 0, "u8", 0, f"{kind} 0x{mapidx:04X} clear"))
        for k, (idx, sub, bits) in enumerate(entries, start=1):
            t.append(Transfer(mapidx, k, "u32", _mapping(idx, sub, bits), f"{kind} 0x{mapidx:04X} entry {k}: 0x{idx:04X}"))
        t.append(Transfer(mapidx, 0, "u8", len(entries), f"{kind} 0x{mapidx:04X} count"))
        t.append(Transfer(comm, 2, "u8", 1, f"{kind} 0x{comm:04X} synchronous"))  # RPDO: act on the next SYNC; TPDO: every SYNC
        t.append(Transfer(comm, 1, "u32", cob, f"{kind} 0x{comm:04X} enable"))
    t += [
        Transfer(0x6060, 0, "i8", mode, "modes_of_operation"),
        Transfer(0x1016, 1, "u32", (master_id << 16) | master_timeout_ms, "consumer_heartbeat_of_master"),
        Transfer(0x1018, 1, "u32", name="vendor_id"),
        Transfer(0x1018, 2, "u32", name="product_code"),
        Transfer(0x1018, 3, "u32", name="revision"),
        Transfer(0x1018, 4, "u32", name="serial"),
    ]
    return t
