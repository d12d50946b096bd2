"""Wire encoding of every message: a small fixed envelope followed by msgpack.

Layout (little-endian)::

    offset 0  2 bytes  magic b"FP"
    offset 2  2 bytes  schema version (uint16) = :data:`forkpilot.bus.schema.SCHEMA_VERSION`
    offset 4  1 byte   length n of the type tag (the message class name, ASCII)
    offset 5  n bytes  type tag
    offset 5+n ...     msgspec msgpack of the struct (arrays as msgpack ``bin``: one memcpy)

The tag sits outside the msgpack so a decoder can refuse a wrong type or version before it parses
anything, and so a log reader can tell the type of a payload without a schema. Decoding never raises
anything but :class:`DecodeError` (whose ``reason`` is one of :data:`REASONS`), and every refusal is
counted per process (:func:`rejections`), so a node can report a misbehaving peer instead of crashing.
"""

from __future__ import annotations

import struct
import threading
from collections import Counter

import msgspec

from forkpilot.bus.schema import MESSAGE_TYPES, SCHEMA_VERSION, Message

MAGIC = b"FP"
_HEAD = struct.Struct("<2sHB")

#: every reason a payload can be refused
REASONS = ("truncated", "bad_magic", "wrong_version", "unknown_type", "wrong_type", "invalid")


class DecodeError(ValueError):
    """A payload was refused; ``reason`` says why (one of :data:`REASONS`)."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


_rejections: Counter[str] = Counter()
_lock = threading.Lock()

_encoder = msgspec.msgpack.Encoder()
_decoders: dict[type, msgspec.msgpack.Decoder] = {}
_headers: dict[type, bytes] = {}
_known: dict[bytes, tuple[type, msgspec.msgpack.Decoder]] = {}  # valid envelope -> (type, decoder)
_scratch = threading.local()
_SCRATCH_KEEP = 1 << 20  # keep up to 1 MiB of scratch per thread between calls


def _header(cls: type) -> bytes:
    h = _headers.get(cls)
    if h is None:
        tag = cls.__name__.encode("ascii")
        if MESSAGE_TYPES.get(cls.__name__) is not cls:
            raise TypeError(f"{cls.__name__} is not a message type of forkpilot.bus.schema")
        h = _HEAD.pack(MAGIC, SCHEMA_VERSION, len(tag)) + tag
        _headers[cls] = h
    return h


def encode(msg: Message) -> bytes:
    """Envelope + msgpack of ``msg``. Deterministic: the same message always gives the same bytes."""
    head = _header(type(msg))
    # A per-thread scratch buffer, reused: growing a fresh 230 KB bytearray costs ~40x more (page
    # faults and reallocs) than encoding into warm memory and taking one copy out.
    buf = getattr(_scratch, "buf", None)
    if buf is None:
        buf = _scratch.buf = bytearray(1 << 16)
    n = len(head)
    buf[:n] = head
    _encoder.encode_into(msg, buf, n)
    out = bytes(buf)
    if len(buf) > _SCRATCH_KEEP:
        del buf[_SCRATCH_KEEP:]
    return out


def encode_into(msg: Message, buf: bytearray) -> int:
    """Encode ``msg`` into ``buf`` (resized as needed, reusable across calls); returns the length.
    The zero-copy path for publishers that send the buffer right away."""
    head = _header(type(msg))
    n = len(head)
    buf[:n] = head
    _encoder.encode_into(msg, buf, n)
    return len(buf)


def _reject(reason: str, detail: str) -> DecodeError:
    with _lock:
        _rejections[reason] += 1
    return DecodeError(reason, detail)


def peek_type(data: bytes | bytearray | memoryview) -> type[Message]:
    """The message type named by a payload's envelope (checks magic, version, tag; not the body)."""
    mv = memoryview(data)
    if len(mv) < _HEAD.size:
        raise _reject("truncated", f"payload of {len(mv)} bytes is shorter than the {_HEAD.size}-byte envelope")
    magic, version, n = _HEAD.unpack_from(mv, 0)
    if magic != MAGIC:
        raise _reject("bad_magic", f"payload starts with {bytes(magic)!r}, expected {MAGIC!r}")
    if version != SCHEMA_VERSION:
        raise _reject("wrong_version", f"schema version {version}, this build speaks {SCHEMA_VERSION}")
    if len(mv) < _HEAD.size + n:
        raise _reject("truncated", "payload ends inside the type tag")
    try:
        tag = bytes(mv[_HEAD.size : _HEAD.size + n]).decode("ascii")
    except UnicodeDecodeError:
        raise _reject("unknown_type", "type tag is not ASCII") from None
    cls = MESSAGE_TYPES.get(tag)
    if cls is None:
        raise _reject("unknown_type", f"unknown message type {tag!r}")
    return cls


def decode(data: bytes | bytearray | memoryview, expected_type: type[Message] | None = None) -> Message:
    """Parse a payload made by :func:`encode`. Raises :class:`DecodeError` (and counts it) for a
    truncated or corrupt payload, another schema version, an unknown type, or a type other than
    ``expected_type``."""
    # fast path: the whole envelope (magic, version, tag) of a known type is one dict key
    try:
        k = _HEAD.size + data[4]
    except IndexError:
        k = 0
    entry = _known.get(bytes(data[:k])) if k else None
    if entry is None:
        cls = peek_type(data)  # raises, with the reason, for anything but a valid envelope
        dec = _decoders.get(cls)
        if dec is None:
            dec = _decoders[cls] = msgspec.msgpack.Decoder(cls)
        entry = _known[_header(cls)] = (cls, dec)
    cls, dec = entry
    if expected_type is not None and cls is not expected_type:
        raise _reject("wrong_type", f"got {cls.__name__}, expected {expected_type.__name__}")
    try:
        return dec.decode(memoryview(data)[k:])
    except msgspec.DecodeError as exc:
        text = str(exc)
        reason = "truncated" if "truncated" in text.lower() else "invalid"
        raise _reject(reason, f"{cls.__name__}: {text}") from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:  # defensive: never escape
        raise _reject("invalid", f"{cls.__name__}: {exc}") from None


def rejections() -> dict[str, int]:
    """Payloads refused by this process since start (or the last :func:`reset_rejections`), by reason."""
    with _lock:
        return {r: _rejections.get(r, 0) for r in REASONS}


def reset_rejections() -> None:
    with _lock:
        _rejections.clear()
