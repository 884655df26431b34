"""A streaming read of an MCAP file from its start, that keeps what is complete in a file cut short.

A recorder killed before it closes its bag leaves an MCAP file with no summary and no footer,
and perhaps a last record half written. Readers that seek (rosbags, the mcap library's
``make_reader``) need the footer; this reads the records in file order instead and stops at
the first one that is incomplete or unreadable, keeping every complete one before it. Record
layout: the MCAP specification, https://mcap.dev/spec (opcodes, little-endian integers, strings
and byte arrays with a ``uint32`` length, a chunk's records with a ``uint64`` one).

Standard library only; a chunk compressed with zstd or lz4 needs the module that rosbags reads
it with (``compression.zstd`` or ``backports.zstd``, ``lz4.frame``).
"""

from __future__ import annotations

import dataclasses
import pathlib
import struct
import zlib
from collections.abc import Callable

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_METADATA, OP_DATA_END = 0x0C, 0x0F
PRIVATE_OPS = 0x80
"""Opcodes from here up are private to an application: readers skip them."""
MAX_RECORD = 1 << 34
"""Bytes: a record longer than this is taken for garbage (rosbags closes its chunks at 1 MiB)."""


def known_op(op: int) -> bool:
    """An opcode of MCAP version 0 (0x01-0x0F) or a private one; any other byte where a record
    starts is not MCAP data."""
    return 0x01 <= op <= 0x0F or op >= PRIVATE_OPS


class McapStreamError(ValueError):
    """A file that is not MCAP at all (no magic at its start)."""


@dataclasses.dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclasses.dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclasses.dataclass(frozen=True)
class Message:
    channel_id: int
    sequence: int
    log_time: int
    """ns"""
    publish_time: int
    """ns"""
    data: bytes


@dataclasses.dataclass
class Scan:
    """Every complete record of one file, in file order (messages only when no ``on_message``
    took them, :func:`scan`)."""

    profile: str = ""
    library: str = ""
    schemas: dict[int, Schema] = dataclasses.field(default_factory=dict)
    channels: dict[int, Channel] = dataclasses.field(default_factory=dict)
    messages: list[Message] = dataclasses.field(default_factory=list)
    message_count: int = 0
    metadata: list[tuple[str, dict[str, str]]] = dataclasses.field(default_factory=list)
    complete_bytes: int = 0
    """Bytes from the file's start up to the end of the last complete record read."""
    size: int = 0
    """Bytes in the file."""
    closed: bool = False
    """The file ends with a footer and the closing magic."""
    stopped: str | None = None
    """Why the read stopped before the end (None: it read to the end)."""


class _Cursor:
    """Little-endian fields of one record's bytes; EOFError past their end."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise EOFError
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return struct.unpack("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        return bytes(self.take(self.u32())).decode("utf-8")

    def string_map(self) -> dict[str, str]:
        sub = _Cursor(self.take(self.u32()))
        out = {}
        while sub.pos < len(sub.data):
            key = sub.string()
            out[key] = sub.string()
        return out

    @property
    def left(self) -> int:
        return len(self.data) - self.pos


def _decompress(kind: str, data: bytes) -> bytes:
    if kind == "":
        return data
    if kind == "zstd":
        try:
            from compression import zstd
        except ImportError:
            from backports import zstd
        return zstd.decompress(data)
    if kind == "lz4":
        from lz4.frame import decompress

        return decompress(data)
    raise ValueError(f"chunk compression {kind!r} is not supported")


def _inner_records(data: bytes):
    """(opcode, body) of each record of a chunk's decompressed bytes; ValueError or EOFError at
    one that is not whole."""
    cur = _Cursor(data)
    while cur.left:
        op = cur.take(1)[0]
        if not known_op(op):
            raise ValueError(f"byte 0x{op:02x} where a record starts")
        yield op, cur.take(cur.u64())


def _read_record(scan: Scan, op: int, body: memoryview, in_chunk: bool, messages: list[Message]) -> None:
    c = _Cursor(body)
    if op == OP_SCHEMA:
        sid = c.u16()
        name, encoding = c.string(), c.string()
        scan.schemas[sid] = Schema(sid, name, encoding, bytes(c.take(c.u32())))
    elif op == OP_CHANNEL:
        cid, sid = c.u16(), c.u16()
        topic, enc = c.string(), c.string()
        scan.channels[cid] = Channel(cid, sid, topic, enc, c.string_map())
    elif op == OP_MESSAGE:
        cid, seq, log_time, pub_time = c.u16(), c.u32(), c.u64(), c.u64()
        messages.append(Message(cid, seq, log_time, pub_time, bytes(c.take(c.left))))
    elif op == OP_METADATA and not in_chunk:
        name = c.string()
        scan.metadata.append((name, c.string_map()))
    elif op == OP_HEADER and not in_chunk:
        scan.profile, scan.library = c.string(), c.string()


def _read_chunk(scan: Scan, body: memoryview, messages: list[Message]) -> None:
    """The records of a chunk into ``scan`` and ``messages``, all or none: any failure (bytes
    that do not decompress or do not hold whole records) raises and leaves both as they were."""
    c = _Cursor(body)
    c.u64(), c.u64()
    size, crc = c.u64(), c.u32()
    kind = c.string()
    data = bytes(c.take(c.u64()))
    try:
        raw = _decompress(kind, data)
    except Exception as exc:
        raise ValueError(f"{kind} chunk does not decompress: {type(exc).__name__}: {exc}") from None
    if len(raw) != size:
        raise ValueError(f"chunk of {len(raw)} bytes, {size} announced")
    if crc and zlib.crc32(raw) != crc:
        raise ValueError("chunk CRC mismatch")
    part = Scan(schemas=dict(scan.schemas), channels=dict(scan.channels))
    found: list[Message] = []
    for op, rec in _inner_records(raw):
        _read_record(part, op, rec, True, found)
    scan.schemas, scan.channels = part.schemas, part.channels
    messages += found


def scan(path: str | pathlib.Path, on_message: Callable[[Scan, Message], None] | None = None) -> Scan:
    """Read ``path`` from its start (module docstring); :class:`McapStreamError` if it does not
    start as an MCAP file. The read stops, keeping what came before, at a record cut short, a byte
    that starts no record, a chunk that does not decode, or the footer. Each message goes to
    ``on_message(scan, message)`` as it is read (the channels and schemas read so far in
    ``scan``), or else into ``Scan.messages``; a chunk's messages once the whole chunk is read.
    The file is read one record at a time."""
    path = pathlib.Path(path)
    out = Scan(size=path.stat().st_size)
    with open(path, "rb") as f:
        if f.read(8) != MAGIC:
            raise McapStreamError(f"{path}: not an MCAP file (no magic at its start)")
        out.complete_bytes = 8
        while True:
            start = out.complete_bytes
            head = f.read(9)
            if not head:
                return out
            if not known_op(head[0]):
                out.stopped = f"byte 0x{head[0]:02x} where a record starts at byte {start}"
                return out
            if len(head) < 9:
                out.stopped = f"record cut short at byte {start} of {out.size}"
                return out
            op, length = head[0], struct.unpack("<Q", head[1:])[0]
            if length > MAX_RECORD or start + 9 + length > out.size:
                out.stopped = (f"record length {length} at byte {start}" if length > MAX_RECORD
                               else f"record cut short at byte {start} of {out.size}")
                return out
            body = memoryview(f.read(length))
            if op == OP_FOOTER:
                out.closed = f.read(8) == MAGIC
                out.complete_bytes = start + 9 + length
                return out
            found: list[Message] = []
            try:
                if op == OP_CHUNK:
                    _read_chunk(out, body, found)
                elif op < PRIVATE_OPS:
                    _read_record(out, op, body, False, found)
            except (EOFError, ValueError, UnicodeDecodeError, struct.error) as exc:
                out.stopped = f"unreadable record (opcode 0x{op:02x}) at byte {start}: {exc or 'cut short'}"
                return out
            out.complete_bytes = start + 9 + length
            out.message_count += len(found)
            if on_message is None:
                out.messages += found
            else:
                for m in found:
                    on_message(out, m)


def _string_bytes(text: str) -> bytes:
    raw = text.encode("utf-8")
    return struct.pack("<I", len(raw)) + raw


def metadata_record(name: str, entries: dict[str, str]) -> bytes:
    """A complete MCAP Metadata record (opcode 0x0C): ``name`` and its string map, for writing
    between the records of a file's data section."""
    pairs = b"".join(_string_bytes(k) + _string_bytes(v) for k, v in entries.items())
    body = _string_bytes(name) + struct.pack("<I", len(pairs)) + pairs
    return bytes([OP_METADATA]) + struct.pack("<Q", len(body)) + body
