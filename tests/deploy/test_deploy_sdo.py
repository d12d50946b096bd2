"""SDO client (CiA 301 expedited transfers, aborts) and the drive configuration it makes, against the
simulated drive's own object dictionary and SDO server on python-can's virtual bus."""

from __future__ import annotations

import struct
import uuid

import can
import pytest
from hypothesis import given
from hypothesis import strategies as st

from deploy_simdrive import SimDrive
from forkpilot.deploy.canopen import CanDriveNode
from forkpilot.deploy.config import default_config
from forkpilot.deploy.sdo import ABORT_CODES, SdoClient, Transfer, download_request, upload_request
from forkpilot.vehicle.spec import default_spec

SPEC = default_spec()
CFG = default_config().canopen
PERIOD_NS = int(CFG.sync_period_s * 1e9)


def test_request_bytes_are_those_of_the_standard():
    # CiA 301 §7.2.4.3.3: ccs=1, n=4-len, e=1, s=1; index LE, subindex, data LE padded
    assert download_request(0x6060, 0, b"\x03") == bytes([0x2F, 0x60, 0x60, 0x00, 0x03, 0, 0, 0])
    assert download_request(0x1017, 0, struct.pack("<H", 100)) == bytes([0x2B, 0x17, 0x10, 0x00, 100, 0, 0, 0])
    assert download_request(0x1400, 1, struct.pack("<I", 0x80000202)) == bytes([0x23, 0x00, 0x14, 0x01, 0x02, 0x02, 0x00, 0x80])
    assert upload_request(0x1018, 4) == bytes([0x40, 0x18, 0x10, 0x04, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="1 to 4 bytes"):
        download_request(0x1008, 0, b"too long")


@given(st.sampled_from(["u8", "i8", "u16", "u32", "i32"]), st.integers(0, 0xFFFF), st.integers(0, 0xFF), st.data())
def test_an_answer_is_decoded_into_the_value_the_server_encoded(dtype, index, sub, data):
    lo, hi = {"u8": (0, 255), "i8": (-128, 127), "u16": (0, 65535), "u32": (0, 2**32 - 1), "i32": (-(2**31), 2**31 - 1)}[dtype]
    value = data.draw(st.integers(lo, hi))
    fmt = {"u8": "<B", "i8": "<b", "u16": "<H", "u32": "<I", "i32": "<i"}[dtype]
    raw = struct.pack(fmt, value)
    # the server side written from the standard: scs=2, n = 4 - size, e=1, s=1
    answer = bytes([0x43 | ((4 - len(raw)) << 2)]) + struct.pack("<HB", index, sub) + raw.ljust(4, b"\0")
    client = SdoClient(5, [Transfer(index, sub, dtype)], timeout_s=0.1)
    ((cob, req),) = client.poll(0)
    assert cob == 0x605 and req[0] == 0x40 and struct.unpack_from("<HB", req, 1) == (index, sub)
    assert client.on_frame(1, 0x585, answer) == []
    assert client.ok and client.done[0].result == value


class Rig:
    def __init__(self, drive_cls=SimDrive, config=CFG, **drive_kw):
        channel = f"fp-sdo-{uuid.uuid4().hex}"
        self.master_bus = can.Bus(interface="virtual", channel=channel)
        self.node = CanDriveNode(self.master_bus, SPEC, config)
        self.traction = drive_cls(channel, CFG.traction_node_id, velocity_mode=True, master_id=CFG.master_node_id, **drive_kw)
        self.steering = SimDrive(channel, CFG.steering_node_id, velocity_mode=False, master_id=CFG.master_node_id)
        self.t_ns = 0

    def run(self, seconds: float) -> dict:
        out = {}
        for _ in range(int(round(seconds / CFG.sync_period_s))):
            self.t_ns += PERIOD_NS
            out = self.node.update(self.t_ns, {"vehicle/drive_command": None})
            self.traction.step(self.t_ns)
            self.steering.step(self.t_ns)
        return out

    def close(self):
        for b in (self.master_bus, self.traction.bus, self.steering.bus):
            b.shutdown()


@pytest.fixture
def make_rig():
    rigs = []

    def make(*a, **kw):
        rigs.append(Rig(*a, **kw))
        return rigs[-1]

    yield make
    for r in rigs:
        r.close()


def test_the_master_writes_its_pdo_layout_and_reads_the_identity(make_rig):
    rig = make_rig()
    out = rig.run(0.6)
    assert out["vehicle/wheel_state"].valid
    for drive, link, target in ((rig.traction, rig.node.master.drives["traction"], 0x60FF), (rig.steering, rig.node.master.drives["steering"], 0x607A)):
        od = {k: e.value for k, e in drive.od.items()}
        n = drive.node_id
        # the drive's own dictionary now holds the layout the master decodes (canopen module table)
        assert [od[(0x1600, k)] for k in range(od[(0x1600, 0)] + 1)] == [3, 0x60400010, (target << 16) | 0x20, 0x60600008]
        assert [od[(0x1A00, k)] for k in range(od[(0x1A00, 0)] + 1)] == [2, 0x60410010, 0x60640020]
        assert [od[(0x1A01, k)] for k in range(od[(0x1A01, 0)] + 1)] == [1, 0x606C0020]
        assert (od[(0x1400, 1)], od[(0x1800, 1)], od[(0x1801, 1)]) == (0x200 + n, 0x180 + n, 0x280 + n)  # enabled again
        assert od[(0x1016, 1)] == (CFG.master_node_id << 16) | round(CFG.drive_master_timeout_s * 1e3)
        assert od[(0x1017, 0)] == round(CFG.drive_heartbeat_period_s * 1e3)
        # the identity the master read is the drive's
        assert link.identity["vendor_id"] == od[(0x1018, 1)] and link.identity["serial"] == od[(0x1018, 4)]
        assert link.identity["device_type"] & 0xFFFF == 402
        # the sequence of CiA 301 §7.4.2: disable the PDO, clear the count, entries, count, enable
        writes = [(i, s) for kind, i, s, _ in drive.sdo_log if kind == "download" and i in (0x1800, 0x1A00)]
        assert writes == [(0x1800, 1), (0x1A00, 0), (0x1A00, 1), (0x1A00, 2), (0x1A00, 0), (0x1800, 2), (0x1800, 1)]
        assert not any(kind == "abort" for kind, *_ in drive.sdo_log)
    assert rig.node.log.count("drive_configured") == 2


def test_without_the_configuration_the_factory_mapping_is_unusable(make_rig):
    """The drive's factory TPDO1 carries the statusword only: a master that skipped the SDO
    configuration never gets an actual position, so the configuration is what makes the drive work."""
    rig = make_rig(config=CFG.model_copy(update={"configure_drives": False}))
    out = rig.run(1.0)
    assert rig.traction.nmt == 0x05  # started, but ...
    assert not out["vehicle/wheel_state"].valid  # ... never any usable actual values
    assert rig.node.master.drives["traction"].last_tpdo1_ns is None


class NoVelocityObject(SimDrive):
    """A drive without profile velocity mode: 0x60FF is absent from its dictionary."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        del self.od[(0x60FF, 0)]


class MuteSdo(SimDrive):
    """A drive whose SDO server never answers."""

    def _sdo(self, data):
        self.sdo_log.append(("ignored", *struct.unpack_from("<HB", data, 1), data[0]))


def test_an_abort_from_the_drive_names_the_object_and_the_code_and_the_drive_stays_stopped(make_rig):
    rig = make_rig(NoVelocityObject)
    out = rig.run(1.0)
    link = rig.node.master.drives["traction"]
    assert link.config_error is not None and "0x1600:02" in link.config_error
    assert "0x06020000" in link.config_error and ABORT_CODES[0x06020000] in link.config_error
    (ev,) = [e for e in rig.node.log.events if e.kind == "drive_config_failed"]
    assert "traction" in ev.detail
    assert rig.traction.nmt == 0x7F  # never started: pre-operational
    assert not out["vehicle/wheel_state"].valid
    ok, why = rig.node.master.drive_ok(rig.t_ns, "traction")
    assert not ok and "configuration failed" in why
    assert rig.node.master.drives["steering"].configured  # the other drive is unaffected


def test_a_silent_sdo_server_is_aborted_after_the_timeout(make_rig):
    rig = make_rig(MuteSdo)
    rig.run(0.5)
    link = rig.node.master.drives["traction"]
    assert "0x05040000" in link.config_error and "SDO protocol timed out" in link.config_error
    fail = next(e for e in rig.node.log.events if e.kind == "drive_config_failed")
    start = next(e for e in rig.node.log.events if e.kind == "drive_configuring" and "traction" in e.detail)
    # the first request went out at configuration start; the abort the first poll past the timeout
    assert CFG.sdo_timeout_s < (fail.t_ns - start.t_ns) / 1e9 <= CFG.sdo_timeout_s + 2 * CFG.sync_period_s
    # the client told the server so: an abort frame with the timeout code (seen by the drive's server)
    assert ("ignored", 0x1000, 0, 0x80) in rig.traction.sdo_log
    assert rig.traction.nmt == 0x7F


def test_a_device_that_is_not_a_cia402_drive_is_not_configured(make_rig):
    rig = make_rig(device_type=0x00000191)  # 401: generic I/O module
    rig.run(0.5)
    link = rig.node.master.drives["traction"]
    assert "not a CiA 402 drive" in link.config_error
    assert not any(kind == "download" for kind, *_ in rig.traction.sdo_log)  # nothing written to it
