"""Codec: round trips, refusals (counted, never a crash), fuzzing of the decoder."""

from __future__ import annotations

import struct

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.bus import codec
from forkpilot.bus import schema as s

A = s.Array.from_numpy


def sample_messages(rng: np.random.Generator) -> list[s.Message]:
    """One instance of every message type, with non-default values."""
    pose = s.Pose2D(1.5, -2.25, 0.75)
    out = [
        s.CameraFrame(t_ns=1, image=A(rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)), seq=3),
        s.LaserImage(t_ns=2, image=A(rng.integers(0, 256, (48, 64), dtype=np.uint8))),
        s.SonarSweep(t_ns=3, waveforms=A(rng.standard_normal((20, 100)).astype(np.float32)), fs_hz=500e3, emitters=(0, 5), pose=pose),
        s.EncoderTicks(t_ns=4, drive_count=-(1 << 40), steer_count=-17, seq=9),
        s.WheelState(t_ns=5, steer_rad=-0.3, wheel_radps=10.0),
        s.Odometry(t_ns=6, pose=pose, speed_mps=1.0, yaw_rate_radps=0.1, steer_rad=0.2, distance_m=3.0, covariance=tuple(float(x) for x in range(9))),
        s.ActuatorCommand(t_ns=7, steer_rad=0.1, wheel_radps=5.0, source="vision", limits=("jerk",)),
        s.VergeEstimate(t_ns=8, side="left", coeffs=(1e-3, 0.2, 100.0), points=A(np.ones((5, 2), np.float32)), lookahead_m=(2.0, 4.0), lateral_m=(1.0, 1.1), heading_rad=(0.0, 0.01)),
        s.Echoes(t_ns=9, echoes=(s.Echo(1, 0.01, 1.7, 0.5),)),
        s.Reflectors(t_ns=10, reflectors=(s.Reflector(2, 1.0, 1.1, 0.1, None, "wall"),), pose=pose),
        s.OccupancyGrid(t_ns=11, origin_x_m=-5.0, origin_y_m=-5.0, resolution_m=0.1, cells=A(rng.uniform(-1, 1, (10, 12)).astype(np.float32))),
        s.Points3D(t_ns=12, points=A(rng.standard_normal((7, 3)).astype(np.float32))),
        s.VirtualObstacles(t_ns=13, obstacles=(s.Polygon((0.0, 1.0, 1.0), (0.0, 0.0, 1.0)),), nearest_m=float("inf")),
        s.CommandProposal(t_ns=14, source="sonar", preeminence=int(s.Preeminence.ULTRASONIC), curvature_1pm=0.2, speed_mps=0.5, expiry_ns=10**9, stop=True),
        s.SafetyDemand(t_ns=15, level="slow", speed_limit_mps=0.5, reason="near"),
        s.PathMsg(t_ns=16, xs=(0.0, 1.0), ys=(0.0, 0.5), speeds_mps=(1.0, 1.0)),
        s.NodeStatus(t_ns=17, node="x", state="ok", heartbeat=4),
        s.Clock(t_ns=18),
        s.GroundTruth(t_ns=19, valid=False, pose=pose, speed_mps=1.0, cross_track_m=0.1, route_s_m=5.0),
        s.BusProbe(t_ns=20, seq=1, sent_ns=2, payload=b"\x00\xff" * 10),
    ]
    return out


def test_every_message_type_round_trips(rng):
    msgs = sample_messages(rng)
    assert {type(m) for m in msgs} == set(s.MESSAGE_TYPES.values())
    for m in msgs:
        data = codec.encode(m)
        assert data[:2] == b"FP"
        assert struct.unpack_from("<H", data, 2)[0] == s.SCHEMA_VERSION
        back = codec.decode(data, type(m))
        assert back == m
        assert codec.decode(data) == m
        assert codec.encode(back) == data  # deterministic bytes


def test_array_round_trip_is_exact(rng):
    img = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    back = codec.decode(codec.encode(s.CameraFrame(t_ns=0, image=A(img))), s.CameraFrame)
    np.testing.assert_array_equal(back.image.to_numpy(), img)
    # a camera frame costs its pixels plus a bounded envelope, not a JSON list
    assert len(codec.encode(s.CameraFrame(t_ns=0, image=A(img)))) < img.nbytes + 200


def test_encode_into_matches_encode(rng):
    buf = bytearray(b"junk" * 100)
    for m in sample_messages(rng):
        n = codec.encode_into(m, buf)
        assert bytes(buf[:n]) == codec.encode(m)


@pytest.fixture
def counted():
    codec.reset_rejections()
    yield
    codec.reset_rejections()


def _refused(data, expected=None) -> str:
    with pytest.raises(codec.DecodeError) as ei:
        codec.decode(data, expected)
    return ei.value.reason


def test_truncated_payloads_rejected_and_counted(counted, rng):
    data = codec.encode(sample_messages(rng)[5])  # Odometry
    cuts = [0, 1, 3, 5, 10, len(data) // 2, len(data) - 1]
    reasons = [_refused(data[:k]) for k in cuts]
    assert all(r == "truncated" for r in reasons), reasons
    assert codec.rejections()["truncated"] == len(cuts)


def test_wrong_version_magic_type_rejected_and_counted(counted, rng):
    data = bytearray(codec.encode(s.Clock(t_ns=5)))
    other = bytearray(data)
    struct.pack_into("<H", other, 2, s.SCHEMA_VERSION + 1)
    assert _refused(bytes(other)) == "wrong_version"
    bad = bytearray(data)
    bad[0:2] = b"XX"
    assert _refused(bytes(bad)) == "bad_magic"
    assert _refused(data, s.Odometry) == "wrong_type"
    unknown = b"FP" + struct.pack("<HB", s.SCHEMA_VERSION, 5) + b"Bogus" + b"\x80"
    assert _refused(unknown) == "unknown_type"
    r = codec.rejections()
    assert (r["wrong_version"], r["bad_magic"], r["wrong_type"], r["unknown_type"]) == (1, 1, 1, 1)


def test_body_of_wrong_shape_is_invalid(counted):
    # a valid envelope around an Odometry body that lacks required fields
    head = codec.encode(s.Clock(t_ns=0))[: 5 + len("Clock")]
    odo_head = head[:4] + bytes([len("Odometry")]) + b"Odometry"
    body = msgspec.msgpack.encode({"type": "Odometry", "t_ns": 1})
    assert _refused(odo_head + body) == "invalid"
    assert codec.rejections()["invalid"] == 1


def test_array_size_mismatch_refused_on_decode(counted):
    good = codec.encode(s.Points3D(t_ns=0, points=A(np.zeros((4, 3), np.float32))))
    # shrink the shape in place: the same bytes now claim 3x3 floats but carry 4x3
    body = msgspec.msgpack.decode(good[5 + len("Points3D") :])
    body["points"]["shape"] = [3, 3]
    hacked = good[: 5 + len("Points3D")] + msgspec.msgpack.encode(body)
    assert _refused(hacked) == "invalid"
    with pytest.raises(ValueError):
        s.Array(dtype="<f4", shape=(2,), data=b"\x00" * 4)
    with pytest.raises(ValueError):
        s.Array(dtype="O", shape=(1,), data=b"\x00" * 8)


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=300))
def test_fuzz_random_bytes_never_crash(data):
    before = sum(codec.rejections().values())
    try:
        msg = codec.decode(data)
    except codec.DecodeError as exc:
        assert exc.reason in codec.REASONS
        assert sum(codec.rejections().values()) == before + 1
    else:
        assert isinstance(msg, s.Message)


_VALID = [codec.encode(m) for m in sample_messages(np.random.default_rng(7)) if not isinstance(m, s.CameraFrame)]


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(_VALID), st.data())
def test_fuzz_mutated_payloads_never_crash(data, draw):
    buf = bytearray(data)
    for _ in range(draw.draw(st.integers(1, 6))):
        i = draw.draw(st.integers(0, len(buf) - 1))
        buf[i] = draw.draw(st.integers(0, 255))
    if draw.draw(st.booleans()):
        buf = buf[: draw.draw(st.integers(0, len(buf)))]
    try:
        msg = codec.decode(bytes(buf))
    except codec.DecodeError as exc:
        assert exc.reason in codec.REASONS
    else:
        # whatever decodes is a well-formed message whose arrays are consistent
        assert isinstance(msg, s.Message)
        for f in msg.__struct_fields__:
            v = getattr(msg, f)
            if isinstance(v, s.Array):
                v.to_numpy()


@settings(max_examples=200, deadline=None)
@given(
    st.integers(-(1 << 62), 1 << 62),
    st.floats(allow_nan=False),
    st.floats(allow_nan=False),
    st.floats(allow_nan=False, allow_infinity=False),
    st.booleans(),
)
def test_odometry_round_trip_property(t_ns, x, y, th, valid):
    m = s.Odometry(t_ns=t_ns, valid=valid, pose=s.Pose2D(x, y, th), speed_mps=x, yaw_rate_radps=y, steer_rad=th, distance_m=0.0)
    assert codec.decode(codec.encode(m), s.Odometry) == m
