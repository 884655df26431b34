"""fjm_control/core/cdr.py: JointState bytes, against the rosbags serialiser (an independent CDR
implementation) byte for byte, and every malformed input refused with its kind."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from fjm_control.core.cdr import (
    MAX_NAMES, SAMPLE_WRITER, HubWriter, JointStateWriter, decode_joint_state, pack_sample,
)
from fjm_control.core.messages import BadMessage, read_command, read_joint_sample, read_stamp

TYPE = "sensor_msgs/msg/JointState"


@pytest.fixture(scope="module")
def store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


def rosbags_joint_state(store, sec, nanosec, names, pos, vel, eff, frame_id=""):
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    JointState = store.types[TYPE]
    arr = lambda v: np.array(v, dtype=np.float64)  # noqa: E731
    return JointState(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id),
                      name=list(names), position=arr(pos), velocity=arr(vel), effort=arr(eff))


LAYOUTS = [
    ("", ("hub", "deflection"), (0.1, -0.2), (3.0, 4.5), (1.25, 0.0)),
    ("", ("hub",), (), (), (-12.5,)),
    ("", ("hub",), (0.87,), (), ()),
    ("base_link", ("wrist", "hub", "deflection"), (1.0, 2.0, 3.0), (), (7.0,)),
    ("ab", ("h",), (), (1.0,), ()),
    ("", (), (), (), ()),
    ("", ("défléxion",), (1e300,), (-0.0,), (5e-324,)),
    ("", ("hub",), tuple(0.5 * i for i in range(100)), (), (1.0, 2.0)),
]


@pytest.mark.parametrize("frame_id,names,pos,vel,eff", LAYOUTS)
def test_the_writer_gives_the_rosbags_bytes_and_the_reader_reads_them_back(store, frame_id, names, pos, vel, eff):
    w = JointStateWriter(names, len(pos), len(vel), len(eff), frame_id)
    data = w.pack(1_700_000_000, 999_999_999, pos, vel, eff)
    ref = store.serialize_cdr(rosbags_joint_state(store, 1_700_000_000, 999_999_999, names, pos, vel, eff,
                                                  frame_id), TYPE)
    assert data == bytes(ref)
    got = decode_joint_state(data)
    assert got.header.stamp == (1_700_000_000, 999_999_999) and got.header.frame_id == frame_id
    assert got.name == names and got.position == pos and got.velocity == vel and got.effort == eff


@pytest.mark.parametrize("frame_id,names,pos,vel,eff", LAYOUTS)
def test_big_endian_bytes_are_read_too(store, frame_id, names, pos, vel, eff):
    msg = rosbags_joint_state(store, 7, 8, names, pos, vel, eff, frame_id)
    got = decode_joint_state(bytes(store.serialize_cdr(msg, TYPE, little_endian=False)))
    assert got.header.stamp == (7, 8) and got.name == names
    assert (got.position, got.velocity, got.effort) == (pos, vel, eff)


def test_a_plant_sample_and_a_command_read_like_messages():
    data = pack_sample(12_000_000_345, (0.5, -0.01, 2.0, -3.0), 4.5)
    assert read_joint_sample(decode_joint_state(data)) == (0.5, -0.01, 2.0, -3.0, 4.5, 0.0)
    assert read_stamp(decode_joint_state(data).header.stamp) == 12_000_000_345
    cmd = decode_joint_state(HubWriter("effort").pack(3, 4, -7.25))
    assert read_command(cmd) == -7.25 and cmd.header.stamp == (3, 4)
    ref = decode_joint_state(HubWriter("position").pack(3, 4, 0.87))
    assert ref.position == (0.87,) and ref.effort == ()
    assert HubWriter("effort").pack(3, 4, 1.0) == JointStateWriter(("hub",), 0, 0, 1).pack(3, 4, effort=(1.0,))


def test_non_finite_values_pass_through_for_the_readers_to_refuse():
    got = decode_joint_state(SAMPLE_WRITER.pack(1, 0, (math.nan, 0.0), (math.inf, 0.0), (0.0, 0.0)))
    assert math.isnan(got.position[0]) and got.velocity[0] == math.inf
    with pytest.raises(BadMessage, match="non-finite values"):
        read_joint_sample(got)


def test_the_writer_refuses_what_the_message_cannot_hold():
    with pytest.raises(ValueError, match="array lengths"):
        JointStateWriter(("hub",), -1, 0, 0)
    with pytest.raises(ValueError, match="NUL"):
        JointStateWriter(("h\x00b",), 0, 0, 0)
    with pytest.raises(ValueError):
        SAMPLE_WRITER.pack(1, 0, (0.0,), (0.0, 0.0), (0.0, 0.0))
    with pytest.raises(ValueError):
        SAMPLE_WRITER.pack(2 ** 31, 0, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    with pytest.raises(ValueError):
        HubWriter("effort").pack(-1, 2 ** 32, 0.0)
    with pytest.raises(ValueError, match="field"):
        HubWriter("name")


def _with_count(data: bytes, offset: int, value: int) -> bytes:
    return data[:offset] + struct.pack("<I", value) + data[offset + 4:]


GOOD = pack_sample(5_000_000_000, (0.1, 0.2, 0.3, 0.4), 1.0)
NAMES_AT = 4 + 8 + 8
"""Offset of the name count in a sample with an empty frame_id (encapsulation, stamp, frame_id)."""


@pytest.mark.parametrize("data,kind", [
    (b"", "message encoding"),
    (b"\x00", "message encoding"),
    (b"\x00\x07\x00\x00" + GOOD[4:], "message encoding"),
    (b"\x01\x00" + GOOD[2:], "message encoding"),
    (GOOD[:10], "message layout"),
    (GOOD[:-1], "message layout"),
    (GOOD[:NAMES_AT + 4], "message layout"),
    (_with_count(GOOD, NAMES_AT, MAX_NAMES + 1), "message layout"),
    (_with_count(GOOD, NAMES_AT, 10 ** 9), "message layout"),
    (_with_count(GOOD, 12, 0), "message layout"),
    (_with_count(GOOD, 12, 5000), "message layout"),
    (GOOD[:NAMES_AT + 8] + b"h\xffb\x00" + GOOD[NAMES_AT + 12:], "message layout"),
    (GOOD[:NAMES_AT + 8] + b"hubX" + GOOD[NAMES_AT + 12:], "message layout"),
])
def test_bytes_that_hold_no_joint_state_are_refused_with_their_kind(data, kind):
    with pytest.raises(BadMessage) as exc:
        decode_joint_state(data)
    assert str(exc.value) == kind


def test_a_huge_array_count_is_refused_without_allocating_it():
    at = len(GOOD) - (4 + 4 + 16)
    assert struct.unpack_from("<I", GOOD, at)[0] == 2
    with pytest.raises(BadMessage, match="message layout"):
        decode_joint_state(_with_count(GOOD, at, 2 ** 31))


def test_bytes_after_the_message_are_ignored():
    """rclpy's serialize_message can hand over a buffer longer than the message it holds."""
    assert decode_joint_state(GOOD + b"\x01\x02\x03\x04\x05\x06\x07\x08") == decode_joint_state(GOOD)
