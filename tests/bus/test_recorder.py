"""MCAP recorder: read back with the mcap reader, raw channels byte-exact, Foxglove schemas named."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from mcap.reader import make_reader

from forkpilot.bus import codec
from forkpilot.bus import schema as s
from forkpilot.bus.logread import log_info
from forkpilot.bus.recorder import RAW_ENCODING, Recorder

from .test_codec import sample_messages

TOPIC_OF = {
    s.CameraFrame: "sensors/camera",
    s.LaserImage: "sensors/laser",
    s.SonarSweep: "sensors/sonar",
    s.EncoderTicks: "sensors/encoders",
    s.WheelState: "vehicle/wheel_state",
    s.Odometry: "vehicle/odometry",
    s.ActuatorCommand: "vehicle/actuator_command",
    s.VergeEstimate: "vision/verge",
    s.Echoes: "sonar/echoes",
    s.Reflectors: "sonar/reflectors",
    s.OccupancyGrid: "sonar/grid",
    s.Points3D: "ir/points",
    s.VirtualObstacles: "ir/obstacles",
    s.CommandProposal: "vision/proposal",
    s.SafetyDemand: "safety/demand",
    s.PathMsg: "guidance/path",
    s.NodeStatus: "system/status",
    s.GroundTruth: "sim/truth",
}

EXPECTED_VIZ = {
    "viz/vehicle/odometry": "foxglove.PoseInFrame",
    "viz/tf": "foxglove.FrameTransform",
    "viz/sim/truth": "foxglove.PoseInFrame",
    "viz/sensors/camera": "foxglove.CompressedImage",
    "viz/sensors/laser": "foxglove.CompressedImage",
    "viz/sonar/grid": "foxglove.Grid",
    "viz/ir/points": "foxglove.PointCloud",
    "viz/ir/obstacles": "foxglove.SceneUpdate",
    "viz/guidance/path": "foxglove.SceneUpdate",
}


def pb_fields(data: bytes) -> list[tuple[int, int, object]]:
    """Minimal protobuf wire-format reader: (field number, wire type, value) of the top level."""
    out, i = [], 0

    def varint(i):
        shift = v = 0
        while True:
            b = data[i]
            v |= (b & 0x7F) << shift
            i += 1
            if b < 0x80:
                return v, i
            shift += 7

    while i < len(data):
        key, i = varint(i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, i = varint(i)
        elif wt == 1:
            v = data[i : i + 8]
            i += 8
        elif wt == 2:
            n, i = varint(i)
            v = data[i : i + n]
            i += n
        elif wt == 5:
            v = data[i : i + 4]
            i += 4
        else:
            raise ValueError(f"wire type {wt}")
        out.append((num, wt, v))
    return out


@pytest.fixture
def log(tmp_path, rng):
    path = tmp_path / "all.mcap"
    msgs = [m for m in sample_messages(rng) if type(m) in TOPIC_OF]
    with Recorder(str(path), start_ns=0) as rec:
        for k, m in enumerate(msgs):
            rec.write(TOPIC_OF[type(m)], m, log_time_ns=1000 + k)
    return path, msgs


def test_raw_channels_hold_exact_encoding(log):
    path, msgs = log
    with open(path, "rb") as f:
        reader = make_reader(f)
        raw = [(ch.topic, sc.name, m) for sc, ch, m in reader.iter_messages(log_time_order=False) if ch.message_encoding == RAW_ENCODING]
    assert [t for t, _, _ in raw] == [TOPIC_OF[type(m)] for m in msgs]
    for (topic, schema, rec), m in zip(raw, msgs):
        assert schema == f"forkpilot.{type(m).__name__}"
        assert rec.data == codec.encode(m)
        assert codec.decode(rec.data) == m
        assert rec.publish_time == m.t_ns


def test_every_foxglove_channel_has_its_well_known_schema(log):
    path, _ = log
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    viz = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values() if ch.topic.startswith("viz/")}
    assert {t: sc.name for t, sc in viz.items()} == EXPECTED_VIZ
    for sc in viz.values():
        assert sc.encoding == "protobuf" and len(sc.data) > 100  # a FileDescriptorSet
    for ch in summary.channels.values():
        if ch.topic.startswith("viz/"):
            assert ch.message_encoding == "protobuf"
            assert summary.statistics.channel_message_counts[ch.id] == 1


def test_foxglove_payloads_carry_the_values(log):
    path, msgs = log
    odo = next(m for m in msgs if isinstance(m, s.Odometry))
    cam = next(m for m in msgs if isinstance(m, s.CameraFrame))
    with open(path, "rb") as f:
        got = {ch.topic: m.data for _, ch, m in make_reader(f).iter_messages(log_time_order=False) if ch.topic.startswith("viz/")}
    # PoseInFrame: pose (3) -> position (1) -> x (1), y (2) as doubles; orientation a z-rotation
    pose = dict((n, v) for n, _, v in pb_fields(got["viz/vehicle/odometry"]))[3]
    position, orientation = (dict((n, v) for n, _, v in pb_fields(pose))[k] for k in (1, 2))
    xyz = {n: struct.unpack("<d", v)[0] for n, _, v in pb_fields(position)}
    assert (xyz[1], xyz[2]) == (odo.pose.x_m, odo.pose.y_m)
    q = {n: struct.unpack("<d", v)[0] for n, _, v in pb_fields(orientation)}
    assert q[3] == pytest.approx(np.sin(odo.pose.theta_rad / 2)) and q[4] == pytest.approx(np.cos(odo.pose.theta_rad / 2))
    # CompressedImage: a JPEG that decodes to the frame. JPEG keeps each 8x8 block's mean (its DC
    # term) nearly exactly even for this noise image, so block means are compared
    import cv2

    fields = pb_fields(got["viz/sensors/camera"])
    assert any(wt == 2 and v == b"jpeg" for _, wt, v in fields)
    jpeg = next(v for _, wt, v in fields if wt == 2 and v[:2] == b"\xff\xd8")
    decoded = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
    original = cam.image.to_numpy()
    assert decoded.shape == original.shape == (240, 320, 3)
    def block_means(im):
        return im.astype(float).reshape(30, 8, 40, 8, 3).mean(axis=(1, 3))

    assert np.abs(block_means(decoded) - block_means(original)).mean() < 4.0


def test_log_info_counts_and_rates(tmp_path):
    path = tmp_path / "r.mcap"
    with Recorder(str(path)) as rec:
        for k in range(51):  # 50 intervals of 20 ms
            rec.write("system/status", s.NodeStatus(t_ns=k * 20_000_000, node="n", state="ok", heartbeat=k))
        rec.end_ns = 1_000_000_000
    info = log_info(path)
    ch = {c.topic: c for c in info.channels}["system/status"]
    assert ch.count == 51 and ch.rate_hz == pytest.approx(50.0)
    assert info.duration_s == pytest.approx(1.0)


def test_unlogged_topics_are_not_written(tmp_path):
    path = tmp_path / "u.mcap"
    with Recorder(str(path)) as rec:
        rec.write("sim/clock", s.Clock(t_ns=1))
        rec.write("system/status", s.NodeStatus(t_ns=1, node="n", state="ok", heartbeat=1))
    assert [c.topic for c in log_info(path).channels] == ["system/status"]


def test_log_finished_even_when_the_run_crashes(tmp_path):
    path = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError):
        with Recorder(str(path)) as rec:
            for k in range(10):
                rec.write("system/status", s.NodeStatus(t_ns=k, node="n", state="ok", heartbeat=k))
            raise RuntimeError("node blew up")
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()  # the footer and summary exist
    assert summary is not None and summary.statistics.message_count == 10


def test_bad_log_files_are_refused(tmp_path):
    from forkpilot.errors import InputError

    p = tmp_path / "x.mcap"
    p.write_bytes(b"not an mcap file at all")
    with pytest.raises(InputError, match="not an MCAP"):
        log_info(p)
    with pytest.raises(InputError, match="does not exist"):
        log_info(tmp_path / "missing.mcap")
