"""SampleDriven's look at samples stuck on an input: in-process nodes, the executor left out."""

import time

import pytest

from rosgraph import env_for, new_domain

pytestmark = pytest.mark.ros


@pytest.fixture
def rclpy_default(monkeypatch, tmp_path):
    import rclpy

    for k, v in env_for(new_domain(), tmp_path).items():
        monkeypatch.setenv(k, v)
    rclpy.init()
    yield rclpy
    if rclpy.ok():
        rclpy.shutdown()


def _sample(k: int) -> bytes:
    from fjm_control.core.cdr import pack_sample

    return pack_sample(1_000_000_000 + k * 1_000_000, (0.0, 0.0, 0.0, 0.0), 0.0)


def test_a_schedule_its_reader_holds_unannounced_is_taken_once_samples_are_stuck(rclpy_default):
    """pd_flc holds a sample it cannot answer without a schedule. The schedule reaches its reader,
    but nothing spins the node, as when the executor is never told of it: the first look finds
    the sample waiting, the second (no answer between) takes the schedule by hand and answers."""
    from std_msgs.msg import Float64MultiArray

    from fjm_control.core.reference import StepSchedule
    from fjm_control.core.topics import REFERENCE
    from fjm_control.nodes.pd_flc import PDFLCNode
    from fjm_control.ros.messages import schedule_message
    from fjm_control.ros.qos import LATCHED_QOS

    rclpy = rclpy_default
    node = PDFLCNode()
    source = rclpy.create_node("schedule_source")
    try:
        node.on_sample(_sample(0))
        assert node.answered == 0 and len(node._waiting) == 1
        node.check_stuck()
        assert node.schedule is None
        pub = source.create_publisher(Float64MultiArray, REFERENCE, LATCHED_QOS)
        pub.publish(schedule_message(StepSchedule((0.0,), (0.5,))))
        deadline = time.monotonic() + 20.0
        while node.schedule is None and time.monotonic() < deadline:
            node.check_stuck()
            time.sleep(0.05)
        assert node.schedule is not None and node.answered == 1 and node._waiting == []
    finally:
        node.destroy_node()
        source.destroy_node()


def test_stuck_samples_are_named_by_what_they_wait_for(rclpy_default):
    from fjm_control.nodes.nc_flc import NCFLCNode
    from fjm_control.nodes.pd_flc import PDFLCNode

    pd, nc = PDFLCNode(), NCFLCNode()
    try:
        assert pd.waiting_for() == "the reference schedule on /fjm/reference"
        assert nc.waiting_for() == "an input"
        nc.on_sample(_sample(0))
        nc.check_stuck()
        nc.check_stuck()
        assert nc.answered == 1 and nc._stuck_seen is None
    finally:
        pd.destroy_node()
        nc.destroy_node()
