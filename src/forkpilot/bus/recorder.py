"""MCAP logs: every logged topic in its exact wire encoding, plus Foxglove visualisation channels.

Raw channels carry the topic's name, ``message_encoding = "x-forkpilot"`` (the :mod:`codec` envelope
+ msgpack, byte for byte what the bus carries) and a schema named ``forkpilot.<Type>`` whose data is
the message's JSON Schema (documentation; the envelope is self-describing). Replay reads these.

Visualisation channels (``viz/...``) carry protobuf messages in Foxglove's well-known schemas, so a
log opens in Foxglove with poses, images, grids, point clouds and scene entities:

========================  ==============================  =============================
topic                     channel                         schema
========================  ==============================  =============================
vehicle/odometry          viz/vehicle/odometry            foxglove.PoseInFrame
vehicle/odometry          viz/tf                          foxglove.FrameTransform (world -> truck)
sim/truth                 viz/sim/truth                   foxglove.PoseInFrame
sensors/camera            viz/sensors/camera              foxglove.CompressedImage (jpeg)
sensors/laser             viz/sensors/laser               foxglove.CompressedImage (jpeg)
sonar/grid                viz/sonar/grid                  foxglove.Grid (float32 field "cv")
ir/points                 viz/ir/points                   foxglove.PointCloud (x, y, z float32)
ir/obstacles              viz/ir/obstacles                foxglove.SceneUpdate (line loops)
guidance/path             viz/guidance/path               foxglove.SceneUpdate (line strip)
========================  ==============================  =============================

Determinism: nothing in the file comes from a wall clock. ``log_time`` is the bus time at which the
message was published and ``publish_time`` the message's own ``t_ns``; channels and schemas are
registered in first-use order, which the local bus fixes. Interpretation: the lead's "log time =
message t_ns" is kept as ``publish_time``; ``log_time`` is the bus time because replay needs the
delivery instant (a sonar sweep is stamped at its emission, earlier than its publication).

The graph text, node order and start time are stored as MCAP metadata ``forkpilot.graph`` so that
``forkpilot replay`` needs nothing but the log.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import IO, Callable

import msgspec

from forkpilot.bus import codec
from forkpilot.bus import schema as s
from forkpilot.bus.registry import TOPICS
from forkpilot.errors import InputError

RAW_ENCODING = "x-forkpilot"
RAW_SCHEMA_ENCODING = "jsonschema"
PROFILE = "forkpilot"
LIBRARY = "forkpilot"  # fixed: the mcap default embeds the mcap version, which would change bytes across installs


def _ts(t_ns: int):
    import foxglove.messages as fm

    return fm.Timestamp(sec=int(t_ns // 1_000_000_000), nsec=int(t_ns % 1_000_000_000))


def _quat_z(theta: float):
    import foxglove.messages as fm

    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2.0), w=math.cos(theta / 2.0))


def _pose(p: s.Pose2D, z: float = 0.0):
    import foxglove.messages as fm

    return fm.Pose(position=fm.Vector3(x=p.x_m, y=p.y_m, z=z), orientation=_quat_z(p.theta_rad))


def _viz_odometry(msg: s.Odometry):
    import foxglove.messages as fm

    yield "viz/vehicle/odometry", fm.PoseInFrame(timestamp=_ts(msg.t_ns), frame_id="world", pose=_pose(msg.pose))
    yield "viz/tf", fm.FrameTransform(
        timestamp=_ts(msg.t_ns),
        parent_frame_id="world",
        child_frame_id="truck",
        translation=fm.Vector3(x=msg.pose.x_m, y=msg.pose.y_m, z=0.0),
        rotation=_quat_z(msg.pose.theta_rad),
    )


def _viz_truth(msg: s.GroundTruth):
    import foxglove.messages as fm

    yield "viz/sim/truth", fm.PoseInFrame(timestamp=_ts(msg.t_ns), frame_id="world", pose=_pose(msg.pose))


def _raw_image(t_ns: int, a: s.Array, encoding: str, frame: str):
    import foxglove.messages as fm

    shape = a.shape
    h, w = int(shape[0]), int(shape[1]) if len(shape) > 1 else 1
    step = len(a.data) // h if h else 0
    return fm.RawImage(timestamp=_ts(t_ns), frame_id=frame, width=w, height=h, encoding=encoding, step=step, data=a.data)


def _compressed_image(t_ns: int, image, fmt: str, frame: str):
    """Viewing copies are JPEG: the raw channel already holds the exact pixels for replay, and raw
    copies would double a log's size (a PNG of the laser image's noisy background is 9x a JPEG)."""
    import cv2
    import foxglove.messages as fm

    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    else:
        ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        return None
    return fm.CompressedImage(timestamp=_ts(t_ns), frame_id=frame, data=buf.tobytes(), format=fmt)


def _viz_camera(msg: s.CameraFrame):
    if msg.image.dtype != "|u1" or len(msg.image.shape) != 3 or msg.image.shape[2] != 3:
        return
    img = msg.image.to_numpy()
    bgr = img[:, :, ::-1] if msg.encoding != "bgr8" else img  # OpenCV encodes BGR
    out = _compressed_image(msg.t_ns, bgr, "jpeg", msg.camera)
    if out is not None:
        yield "viz/sensors/camera", out


def _viz_laser(msg: s.LaserImage):
    if msg.image.dtype != "|u1" or len(msg.image.shape) != 2:
        return
    out = _compressed_image(msg.t_ns, msg.image.to_numpy(), "jpeg", "ir_camera")
    if out is not None:
        yield "viz/sensors/laser", out


def _viz_grid(msg: s.OccupancyGrid):
    import foxglove.messages as fm

    cells = msg.cells
    if cells.dtype != "<f4" or len(cells.shape) != 2:
        return
    rows, cols = cells.shape
    yield "viz/sonar/grid", fm.Grid(
        timestamp=_ts(msg.t_ns),
        frame_id="world",
        pose=fm.Pose(position=fm.Vector3(x=msg.origin_x_m, y=msg.origin_y_m, z=0.0), orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        column_count=int(cols),
        cell_size=fm.Vector2(x=msg.resolution_m, y=msg.resolution_m),
        row_stride=int(cols) * 4,
        cell_stride=4,
        fields=[fm.PackedElementField(name="cv", offset=0, type=fm.PackedElementFieldNumericType.Float32)],
        data=cells.data,
    )


def _viz_points(msg: s.Points3D):
    import foxglove.messages as fm

    p = msg.points
    if p.dtype != "<f4" or len(p.shape) != 2 or p.shape[1] != 3:
        return
    f32 = fm.PackedElementFieldNumericType.Float32
    yield "viz/ir/points", fm.PointCloud(
        timestamp=_ts(msg.t_ns),
        frame_id=msg.frame,
        pose=fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0), orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        point_stride=12,
        fields=[fm.PackedElementField(name=n, offset=4 * k, type=f32) for k, n in enumerate("xyz")],
        data=p.data,
    )


def _lines(points: list[tuple[float, float]], loop: bool, rgba: tuple[float, float, float, float]):
    import foxglove.messages as fm

    kind = fm.LinePrimitiveLineType.LineLoop if loop else fm.LinePrimitiveLineType.LineStrip
    return fm.LinePrimitive(
        type=kind,
        pose=fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0), orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        thickness=0.03,
        scale_invariant=False,
        points=[fm.Point3(x=x, y=y, z=0.05) for x, y in points],
        color=fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
    )


def _viz_obstacles(msg: s.VirtualObstacles):
    import foxglove.messages as fm

    lines = [_lines(list(zip(p.xs, p.ys)), True, (1.0, 0.2, 0.2, 1.0)) for p in msg.obstacles if p.xs]
    lines += [_lines(list(zip(p.xs, p.ys)), True, (1.0, 0.7, 0.2, 0.8)) for p in msg.grown if p.xs]
    ent = fm.SceneEntity(timestamp=_ts(msg.t_ns), frame_id="truck", id="ir_obstacles", lifetime=fm.Duration(sec=0, nsec=0), frame_locked=True, lines=lines)
    yield "viz/ir/obstacles", fm.SceneUpdate(entities=[ent])


def _viz_path(msg: s.PathMsg):
    import foxglove.messages as fm

    lines = [_lines(list(zip(msg.xs, msg.ys)), False, (0.2, 0.8, 0.2, 1.0))] if msg.xs else []
    ent = fm.SceneEntity(timestamp=_ts(msg.t_ns), frame_id=msg.frame, id="path", lifetime=fm.Duration(sec=0, nsec=0), frame_locked=False, lines=lines)
    yield "viz/guidance/path", fm.SceneUpdate(entities=[ent])


#: message type -> generator of (viz channel, foxglove message)
VIZ: dict[type, Callable] = {
    s.Odometry: _viz_odometry,
    s.GroundTruth: _viz_truth,
    s.CameraFrame: _viz_camera,
    s.LaserImage: _viz_laser,
    s.OccupancyGrid: _viz_grid,
    s.Points3D: _viz_points,
    s.VirtualObstacles: _viz_obstacles,
    s.PathMsg: _viz_path,
}


class Recorder:
    """Write an MCAP log. Use as a context manager: the file is finished (summary, index) on close
    and also when the block raises, so a crashed run still leaves a readable log.

    ``topics``: the topics to keep (default: every registry topic with ``logged=True``).
    ``viz``: also write the Foxglove channels. ``chunk_size``: bytes per compressed chunk; a
    killed process loses at most the chunk being filled. Defaults of both: ``bus.yaml``."""

    def __init__(self, output: str | os.PathLike | IO[bytes], *, topics: set[str] | None = None, viz: bool | None = None, graph_text: str | None = None, node_order: list[str] | None = None, start_ns: int = 0, chunk_size: int | None = None):
        from mcap.writer import CompressionType, Writer

        from forkpilot.bus.config import bus_config

        cfg = bus_config().recorder
        viz = cfg.foxglove if viz is None else viz
        chunk_size = cfg.chunk_size_bytes if chunk_size is None else chunk_size
        compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[cfg.compression]

        self._own = not hasattr(output, "write")
        if self._own:
            try:
                self._stream: IO[bytes] = open(Path(output), "wb")
            except OSError as exc:
                raise InputError(f"cannot write log {output}: {exc.strerror}") from None
        else:
            self._stream = output  # type: ignore[assignment]
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=compression)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self.topics = topics if topics is not None else {n for n, t in TOPICS.items() if t.logged}
        self.viz = viz
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.counts: dict[str, int] = {}
        self.viz_errors = 0
        #: bus time the run ended at [ns], set by the runner; stored on close so replay steps as far
        self.end_ns: int | None = None
        self._closed = False
        meta = {"schema_version": str(s.SCHEMA_VERSION), "start_ns": str(int(start_ns))}
        if graph_text is not None:
            meta["graph"] = graph_text
        if node_order is not None:
            meta["node_order"] = ",".join(node_order)
        self._writer.add_metadata("forkpilot.graph", meta)

    # -------------------------------------------------------------- channels

    def _raw_channel(self, topic: str, cls: type) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            name = f"forkpilot.{cls.__name__}"
            sid = self._schemas.get(name)
            if sid is None:
                data = msgspec.json.encode(msgspec.json.schema(cls))
                sid = self._schemas[name] = self._writer.register_schema(name, RAW_SCHEMA_ENCODING, data)
            meta = {"type": cls.__name__, "schema_version": str(s.SCHEMA_VERSION)}
            ch = self._channels[topic] = self._writer.register_channel(topic, RAW_ENCODING, sid, meta)
        return ch

    def _viz_channel(self, topic: str, fox) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            schema = type(fox).get_schema()
            sid = self._schemas.get(schema.name)
            if sid is None:
                sid = self._schemas[schema.name] = self._writer.register_schema(schema.name, schema.encoding, bytes(schema.data))
            ch = self._channels[topic] = self._writer.register_channel(topic, "protobuf", sid, {})
        return ch

    def _add(self, ch: int, log_time_ns: int, data: bytes, publish_ns: int) -> None:
        seq = self._seq.get(ch, 0)
        self._seq[ch] = seq + 1
        self._writer.add_message(ch, log_time=int(log_time_ns), data=data, publish_time=int(publish_ns), sequence=seq)

    # -------------------------------------------------------------- writing

    def write(self, topic: str, msg: s.Message, log_time_ns: int | None = None, data: bytes | None = None) -> None:
        """Log ``msg`` on ``topic`` (if kept) at ``log_time_ns`` (default its ``t_ns``); ``data`` is its
        encoding when the caller already has it (a Zenoh sample)."""
        if self._closed or topic not in self.topics:
            return
        t_log = msg.t_ns if log_time_ns is None else log_time_ns
        # clamp: MCAP times are uint64 and a message may carry a negative/odd stamp
        t_pub = max(0, int(msg.t_ns))
        t_log = max(0, int(t_log))
        ch = self._raw_channel(topic, type(msg))
        self._add(ch, t_log, data if data is not None else codec.encode(msg), t_pub)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self.viz:
            make = VIZ.get(type(msg))
            if make is not None:
                try:
                    for vtopic, fox in make(msg):
                        self._add(self._viz_channel(vtopic, fox), t_log, fox.encode(), t_pub)
                except (ValueError, TypeError, OverflowError):
                    self.viz_errors += 1  # a message Foxglove cannot show must not stop the log

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.end_ns is not None:
            self._writer.add_metadata("forkpilot.end", {"end_ns": str(int(self.end_ns))})
        self._writer.finish()
        if self._own:
            self._stream.close()
        else:
            self._stream.flush()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
