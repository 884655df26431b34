"""fjm_control/ros/spin.py: the one spin loop ends on a signal, a finished node or ``until``."""

from __future__ import annotations

import pytest
import rclpy

from fjm_control.ros.spin import spin_nodes


@pytest.fixture
def ros():
    rclpy.init(args=["test_spin"])
    nodes = []
    yield nodes
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown()


def make(nodes, name, **attrs):
    node = rclpy.create_node(name)
    for k, v in attrs.items():
        setattr(node, k, v)
    nodes.append(node)
    return node


def test_until_ends_the_loop_and_a_node_without_on_exit_needs_none(ros):
    calls = []
    make(ros, "plain")
    spin_nodes(ros, [], until=lambda: calls.append(1) or len(calls) == 3, period=0.01)
    assert len(calls) == 3


def test_a_finished_node_ends_the_loop_and_every_on_exit_is_called(ros):
    exited = []
    make(ros, "done", finished=True, on_exit=lambda: exited.append("done"))
    make(ros, "other", on_exit=lambda: exited.append("other"))
    spin_nodes(ros, [])
    assert exited == ["done", "other"]


def test_a_received_signal_ends_the_loop_before_until_is_asked(ros):
    exited = []
    make(ros, "node", on_exit=lambda: exited.append(1))
    spin_nodes(ros, [2], until=lambda: pytest.fail("until asked after a signal"))
    assert exited == [1]
