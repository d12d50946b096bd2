"""Reading forkpilot MCAP logs: a summary (``forkpilot log info``) and the raw messages in file order."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from forkpilot.bus import codec
from forkpilot.bus.recorder import RAW_ENCODING
from forkpilot.bus.schema import Message
from forkpilot.errors import InputError


@dataclass
class ChannelInfo:
    topic: str
    schema: str
    encoding: str
    count: int
    first_ns: int | None
    last_ns: int | None

    @property
    def rate_hz(self) -> float | None:
        """Mean rate over the channel's own span: (count - 1) / (last - first)."""
        if self.count < 2 or self.first_ns is None or self.last_ns is None or self.last_ns <= self.first_ns:
            return None
        return (self.count - 1) / ((self.last_ns - self.first_ns) * 1e-9)


@dataclass
class LogInfo:
    path: str
    start_ns: int | None
    end_ns: int | None
    messages: int
    channels: list[ChannelInfo]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) * 1e-9

    def to_dict(self) -> dict:
        meta = {k: {kk: vv for kk, vv in v.items() if kk != "graph"} for k, v in self.metadata.items()}
        return {
            "path": self.path,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": self.duration_s,
            "messages": self.messages,
            "metadata": meta,
            "channels": [
                {"topic": c.topic, "schema": c.schema, "encoding": c.encoding, "count": c.count, "rate_hz": c.rate_hz, "first_ns": c.first_ns, "last_ns": c.last_ns}
                for c in self.channels
            ],
        }


def _open(path: str | Path):
    p = Path(path)
    if not p.is_file():
        raise InputError(f"log {path} does not exist")
    try:
        f = open(p, "rb")
    except OSError as exc:
        raise InputError(f"log {path} cannot be read: {exc.strerror}") from None
    if f.read(8) != b"\x89MCAP0\r\n":
        f.close()
        raise InputError(f"{path} is not an MCAP file (bad magic)")
    f.seek(0)
    return f


def _records(path: str | Path, state: dict | None = None):
    """(schema name, channel, message) of every message record, in file order. A log cut short (a
    killed process) yields what precedes the cut and sets ``state["truncated"]``; a file that is not
    an MCAP or breaks before its first message raises :class:`InputError`."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message as McapMessage, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, str] = {}
    channels: dict[int, Channel] = {}
    n = 0
    with _open(path) as f:
        try:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, McapMessage):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    n += 1
                    yield schemas.get(ch.schema_id, ""), ch, rec
        except (McapError, EOFError, ValueError, OSError, struct.error, IndexError) as exc:
            if n == 0 and state is None:
                raise InputError(f"log {path} is damaged before its first message ({type(exc).__name__}: {exc})") from None
            if state is not None:
                state["truncated"] = True
                state["error"] = f"{type(exc).__name__}: {exc}"


def log_info(path: str | Path) -> LogInfo:
    """Summarise a log by reading every record (works on logs whose summary was never written)."""
    stats: dict[int, list] = {}
    chans: dict[int, tuple[str, str, str]] = {}
    n = 0
    t0 = t1 = None
    state: dict = {}
    for schema, channel, msg in _records(path, state):
        if channel.id not in chans:
            chans[channel.id] = (channel.topic, schema, channel.message_encoding)
        st = stats.setdefault(channel.id, [0, None, None])
        st[0] += 1
        st[1] = msg.log_time if st[1] is None else min(st[1], msg.log_time)
        st[2] = msg.log_time if st[2] is None else max(st[2], msg.log_time)
        n += 1
        t0 = msg.log_time if t0 is None else min(t0, msg.log_time)
        t1 = msg.log_time if t1 is None else max(t1, msg.log_time)
    meta = _metadata(path)
    if state.get("truncated"):
        meta["forkpilot.read"] = {"truncated": "true", "error": state.get("error", "")}
    channels = [ChannelInfo(chans[c][0], chans[c][1], chans[c][2], st[0], st[1], st[2]) for c, st in stats.items()]
    channels.sort(key=lambda c: c.topic)
    g = meta.get("forkpilot.graph", {})
    start = int(g["start_ns"]) if "start_ns" in g else t0
    end = int(meta["forkpilot.end"]["end_ns"]) if "forkpilot.end" in meta else t1
    return LogInfo(str(path), start, end, n, channels, meta)


def _metadata(path: str | Path) -> dict[str, dict[str, str]]:
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader
    from mcap.records import Metadata

    out: dict[str, dict[str, str]] = {}
    with _open(path) as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Metadata):
                    out[rec.name] = dict(rec.metadata)
        except (McapError, EOFError, ValueError, OSError, struct.error, IndexError):
            pass  # a log cut short still yields the metadata read so far
    return out


@dataclass
class RawRecord:
    index: int  # position in the file
    topic: str
    log_time_ns: int
    data: bytes

    def decode(self) -> Message:
        return codec.decode(self.data)


def iter_raw(path: str | Path, topics: set[str] | None = None, state: dict | None = None) -> Iterator[RawRecord]:
    """Raw (replayable) messages in file order, i.e. publish order on the local bus."""
    i = 0
    for _schema, channel, msg in _records(path, state):
        if channel.message_encoding != RAW_ENCODING:
            continue
        i += 1
        if topics is not None and channel.topic not in topics:
            continue
        yield RawRecord(i - 1, channel.topic, msg.log_time, msg.data)


def metadata(path: str | Path) -> dict[str, dict[str, str]]:
    _open(path).close()
    return _metadata(path)
