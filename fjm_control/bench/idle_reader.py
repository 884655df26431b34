"""``python -m fjm_control.bench.idle_reader``: a node that only subscribes to the joint states.

``fjm run`` starts it for ``idle_readers`` (``fjm bench``: the cost of extra readers of the samples).
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from fjm_control.core.topics import JOINT_STATES
from fjm_control.ros.qos import LOOP_QOS
from fjm_control.ros.spin import run_node
from fjm_control.ros.protocol import FjmNode


class IdleReaderNode(Node, FjmNode):
    """Takes in every joint state and does nothing with it."""

    def __init__(self) -> None:
        super().__init__("idle_reader")
        self.create_subscription(JointState, JOINT_STATES, lambda msg: None, LOOP_QOS)


def main(argv: list[str] | None = None) -> int:
    return run_node(IdleReaderNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
