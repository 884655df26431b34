"""``sensor_msgs/msg/JointState`` as serialised bytes: what rmw hands a raw reader and takes from a
raw writer (``create_subscription(..., raw=True)``, ``Publisher.publish(bytes)``).

The loop's nodes read and write their samples and commands this way: no rclpy message object is
built or converted per sample. Pure Python (``struct``), no rclpy, no message type.

Sources of the layout:

* the message definitions: ``sensor_msgs/msg/JointState.msg`` (``std_msgs/Header header``,
  ``string[] name``, ``float64[] position``, ``float64[] velocity``, ``float64[] effort``),
  ``std_msgs/msg/Header.msg`` (``builtin_interfaces/Time stamp``, ``string frame_id``),
  ``builtin_interfaces/msg/Time.msg`` (``int32 sec``, ``uint32 nanosec``);
* the encoding, plain CDR as the ROS 2 rmw implementations write it (OMG DDS-XTypes 1.3, 7.4.3,
  "XCDR version 1"; the encapsulation header of the RTPS 2.3 specification, 10.5): four bytes of
  encapsulation (``00 01``: little-endian, ``00 00``: big-endian, then two option bytes), then
  the fields in order, each primitive aligned to its own size counted from the byte after the
  encapsulation; a string is a ``uint32`` length that counts its terminating NUL, then its bytes
  and the NUL; a sequence is a ``uint32`` element count, then the elements.

The writer zeroes every padding byte (rmw leaves them as it finds them), so its bytes equal those
of the ``rosbags`` serialiser (``test/core/test_cdr.py``).
"""

from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

from fjm_control.core.messages import BadMessage
from fjm_control.core.topics import JOINT_NAMES

ENCAPSULATION = {b"\x00\x01": "<", b"\x00\x00": ">"}
"""The two encapsulation identifiers of plain CDR and their byte order (``struct`` prefix)."""
LITTLE_ENDIAN_HEADER = b"\x00\x01\x00\x00"
"""The encapsulation header the writer puts first (plain CDR, little-endian, no options)."""
MAX_NAMES = 1024
"""A joint state with more names than this is refused ("message layout"); so is any count the
remaining bytes cannot hold."""

_U32 = {o: struct.Struct(o + "I") for o in "<>"}
_STAMP = {o: struct.Struct(o + "iI") for o in "<>"}
_DOUBLES: dict[tuple[str, int], struct.Struct] = {}
_CACHED_LENGTHS = 64
"""Array lengths up to this keep their ``struct`` format (a stream of odd lengths grows nothing)."""
_ONE = struct.Struct("<d")


class Stamp(NamedTuple):
    """``builtin_interfaces/Time``: whole seconds and nanoseconds."""

    sec: int
    nanosec: int


class Header(NamedTuple):
    """``std_msgs/Header``."""

    stamp: Stamp
    frame_id: str


class JointStateData(NamedTuple):
    """A decoded ``sensor_msgs/JointState``, with the field names of the message classes, so the
    readers of :mod:`fjm_control.core.messages` take it as they take a message (rad, rad/s, V)."""

    header: Header
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def cdr_header_stamp_ns(data: bytes) -> int | None:
    """The ``header.stamp`` (ns) of a serialised message that starts with a std_msgs/Header
    (JointState), read from its CDR bytes; None if they are too short."""
    if len(data) < 12:
        return None
    sec, nanosec = _STAMP["<" if data[1] & 1 else ">"].unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def _doubles(order: str, n: int) -> struct.Struct:
    s = _DOUBLES.get((order, n))
    if s is None:
        s = struct.Struct(f"{order}{n}d")
        if n <= _CACHED_LENGTHS:
            _DOUBLES[(order, n)] = s
    return s


def _string(data: bytes, pos: int, u32: struct.Struct) -> tuple[str, int]:
    pos += -(pos - 4) % 4
    (n,) = u32.unpack_from(data, pos)
    if n == 0 or pos + 4 + n > len(data) or data[pos + 3 + n] != 0:
        raise BadMessage("message layout")
    return data[pos + 4:pos + 3 + n].decode("utf-8"), pos + 4 + n


def decode_joint_state(data: bytes) -> JointStateData:
    """The JointState in ``data`` (serialised, with its encapsulation header); BadMessage
    ("message encoding") for an encapsulation other than plain CDR, ("message layout") for bytes
    that do not hold a whole JointState. Bytes after the message are ignored: rclpy's
    ``serialize_message`` hands over its buffer, which can be longer than the message."""
    order = ENCAPSULATION.get(data[0:2])
    if order is None:
        raise BadMessage("message encoding")
    u32 = _U32[order]
    try:
        sec, nanosec = _STAMP[order].unpack_from(data, 4)
        frame_id, pos = _string(data, 12, u32)
        pos += -(pos - 4) % 4
        (count,) = u32.unpack_from(data, pos)
        pos += 4
        if count > MAX_NAMES or pos + 5 * count > len(data):
            raise BadMessage("message layout")
        names = []
        for _ in range(count):
            name, pos = _string(data, pos, u32)
            names.append(name)
        arrays = []
        for _ in range(3):
            pos += -(pos - 4) % 4
            (n,) = u32.unpack_from(data, pos)
            pos += 4
            if n:
                pos += -(pos - 4) % 8
                if pos + 8 * n > len(data):
                    raise BadMessage("message layout")
                arrays.append(_doubles(order, n).unpack_from(data, pos))
                pos += 8 * n
            else:
                arrays.append(())
    except (struct.error, UnicodeDecodeError):
        raise BadMessage("message layout") from None
    return JointStateData(Header(Stamp(sec, nanosec), frame_id), tuple(names), *arrays)


def _stamped(template: bytes, sec: int, nanosec: int) -> bytearray:
    """A copy of a writer's ``template`` with the stamp written in; ValueError for a stamp outside
    ``builtin_interfaces/Time``."""
    buf = bytearray(template)
    try:
        _STAMP["<"].pack_into(buf, 4, sec, nanosec)
    except struct.error as exc:
        raise ValueError(f"stamp ({sec}, {nanosec}): {exc}") from None
    return buf


class JointStateWriter:
    """Serialised JointStates of one layout: the names and each array's length fixed at
    construction, the stamp and the values given per message (:meth:`pack`)."""

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int, n_effort: int,
                 frame_id: str = "") -> None:
        sizes = (n_position, n_velocity, n_effort)
        if any(type(n) is not int or n < 0 for n in sizes):
            raise ValueError(f"array lengths must be integers >= 0, got {sizes}")
        self.names = tuple(names)
        self.sizes = sizes
        buf = bytearray(LITTLE_ENDIAN_HEADER) + bytes(8)

        def pad(n: int) -> None:
            buf.extend(bytes(-(len(buf) - 4) % n))

        def string(s: str) -> None:
            raw = s.encode("utf-8")
            if b"\x00" in raw:
                raise ValueError(f"a string must not hold a NUL character: {s!r}")
            pad(4)
            buf.extend(_U32["<"].pack(len(raw) + 1) + raw + b"\x00")

        string(frame_id)
        pad(4)
        buf.extend(_U32["<"].pack(len(self.names)))
        for s in self.names:
            string(s)
        self._arrays: list[tuple[int, struct.Struct]] = []
        for n in sizes:
            pad(4)
            buf.extend(_U32["<"].pack(n))
            if n:
                pad(8)
            self._arrays.append((len(buf), _doubles("<", n)))
            buf.extend(bytes(8 * n))
        self._template = bytes(buf)

    def pack(self, sec: int, nanosec: int, position: Sequence[float] = (), velocity: Sequence[float] = (),
             effort: Sequence[float] = ()) -> bytes:
        """The message stamped ``sec``, ``nanosec`` with these values; ValueError for a stamp outside
        ``builtin_interfaces/Time`` or an array of another length than the layout's."""
        buf = _stamped(self._template, sec, nanosec)
        try:
            for (at, s), values in zip(self._arrays, (position, velocity, effort)):
                s.pack_into(buf, at, *values)
        except struct.error as exc:
            raise ValueError(f"JointState {self.names}, arrays {self.sizes}: {exc}") from None
        return bytes(buf)


class HubWriter:
    """Serialised one-joint (``hub``) messages with one value in ``field`` (``position``: a
    reference, rad; ``effort``: a voltage, V) and the other arrays empty."""

    FIELDS = ("position", "velocity", "effort")

    def __init__(self, field: str) -> None:
        if field not in self.FIELDS:
            raise ValueError(f"field must be one of {', '.join(self.FIELDS)}, got {field!r}")
        self.field = field
        layout = JointStateWriter(("hub",), *(1 if f == field else 0 for f in self.FIELDS))
        self._template = layout._template
        self._at = layout._arrays[self.FIELDS.index(field)][0]

    def pack(self, sec: int, nanosec: int, value: float) -> bytes:
        """The message stamped ``sec``, ``nanosec`` carrying ``value``; ValueError for a stamp
        outside ``builtin_interfaces/Time``."""
        buf = _stamped(self._template, sec, nanosec)
        _ONE.pack_into(buf, self._at, value)
        return bytes(buf)


SAMPLE_WRITER = JointStateWriter(JOINT_NAMES, 2, 2, 2)
"""The layout of a plant sample: names ``hub``, ``deflection``, two positions, rates and efforts."""


def pack_sample(ns: int, state: Sequence[float], held: float) -> bytes:
    """A plant sample stamped ``ns`` (ns): ``state`` (theta, alpha: rad; their rates: rad/s) and
    ``effort = [held, 0]`` (V, applied during the period that ended at the stamp)."""
    th, al, thd, ald = state
    sec, nanosec = divmod(ns, 1_000_000_000)
    return SAMPLE_WRITER.pack(sec, nanosec, (th, al), (thd, ald), (held, 0.0))
