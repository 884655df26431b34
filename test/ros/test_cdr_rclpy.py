"""fjm_control/core/cdr.py against rclpy's own serialisation (the rmw's type support): the bytes a
raw reader gets from a message publisher decode to that message, and the writer's bytes
deserialise to the message it meant."""

import math

import pytest

pytestmark = pytest.mark.ros

CASES = [
    ("", ["hub", "deflection"], [0.1, -0.2], [3.0, 4.5], [1.25, 0.0]),
    ("", ["hub"], [], [], [-12.5]),
    ("frame", ["wrist", "hub", "deflection"], [1.0, 2.0, 3.0], [], [7.0]),
    ("", [], [], [], []),
]


def _message(frame_id, names, pos, vel, eff):
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = 1_700_000_000, 123_456_789
    m.header.frame_id = frame_id
    m.name, m.position, m.velocity, m.effort = names, pos, vel, eff
    return m


@pytest.mark.parametrize("frame_id,names,pos,vel,eff", CASES)
def test_rclpy_bytes_decode_and_writer_bytes_deserialise(frame_id, names, pos, vel, eff):
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from fjm_control.core.cdr import JointStateWriter, decode_joint_state

    got = decode_joint_state(serialize_message(_message(frame_id, names, pos, vel, eff)))
    assert got.header.stamp == (1_700_000_000, 123_456_789) and got.header.frame_id == frame_id
    assert (list(got.name), list(got.position), list(got.velocity), list(got.effort)) == (names, pos, vel, eff)
    data = JointStateWriter(names, len(pos), len(vel), len(eff), frame_id).pack(
        1_700_000_000, 123_456_789, pos, vel, eff)
    assert deserialize_message(data, JointState) == _message(frame_id, names, pos, vel, eff)


def test_a_plant_sample_deserialises_like_fill_sample_makes_it():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from fjm_control.core.cdr import pack_sample
    from fjm_control.ros.messages import fill_sample, sample_message

    state, held = (0.5, -0.01, 2.0, -math.pi), 4.5
    want = fill_sample(sample_message(), 12_000_000_345, state, held)
    assert deserialize_message(pack_sample(12_000_000_345, state, held), JointState) == want
