"""loop_reader: the loop readers' QoS, and rclpy's ``qos_overrides`` parameters that change it."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import JointState

from fjm_control.core.topics import JOINT_STATES
from fjm_control.ros.qos import LOOP_QOS, LOOP_READER_QOS, loop_reader

PREFIX = f"qos_overrides.{JOINT_STATES}.subscription."


@pytest.fixture
def make_node():
    contexts = []

    def make(**overrides):
        ctx = Context()
        rclpy.init(context=ctx)
        contexts.append(ctx)
        params = [Parameter(PREFIX + k, value=v) for k, v in overrides.items()]
        return Node("qos_probe", context=ctx, parameter_overrides=params)

    yield make
    for ctx in contexts:
        rclpy.try_shutdown(context=ctx)


def test_without_overrides_a_loop_reader_is_reliable_and_keeps_the_newest_sample_only(make_node):
    sub = loop_reader(make_node(), JointState, JOINT_STATES, lambda msg: None)
    assert sub.qos_profile.reliability == LOOP_READER_QOS.reliability == LOOP_QOS.reliability
    assert sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert sub.qos_profile.durability == LOOP_QOS.durability and sub.qos_profile.history == LOOP_QOS.history
    assert sub.qos_profile.depth == LOOP_READER_QOS.depth == 1


def test_a_parameter_file_makes_it_best_effort_and_sets_its_depth(make_node):
    node = make_node(reliability="best_effort", depth=3)
    sub = loop_reader(node, JointState, JOINT_STATES, lambda msg: None)
    assert (sub.qos_profile.reliability, sub.qos_profile.depth) == (ReliabilityPolicy.BEST_EFFORT, 3)
    assert node.get_parameter(PREFIX + "reliability").value == "best_effort"
    assert LOOP_READER_QOS.reliability == ReliabilityPolicy.RELIABLE and LOOP_READER_QOS.depth == 1, (
        "the override must not change LOOP_READER_QOS")


@pytest.mark.filterwarnings("ignore:A zero depth with KEEP_LAST")
@pytest.mark.parametrize("overrides, words", [
    ({"reliability": "besteffort"}, "besteffort"),
    ({"reliability": 3}, "STRING"),
    ({"depth": 0}, "depth must be >= 1, got 0"),
    ({"depth": "ten"}, "INTEGER"),
])
def test_an_override_rclpy_cannot_use_is_refused_with_the_parameter_named(make_node, overrides, words):
    node = make_node(**overrides)
    with pytest.raises(ValueError) as e:
        loop_reader(node, JointState, JOINT_STATES, lambda msg: None)
    assert str(e.value).startswith(f"qos_overrides.{JOINT_STATES}.subscription: ")
    assert words in str(e.value) and "best_effort" in str(e.value)
