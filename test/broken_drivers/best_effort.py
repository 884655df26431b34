"""Broken: publishes the joint states best-effort (a lossy link the controllers cannot rely on)."""

from rclpy.qos import QoSProfile, ReliabilityPolicy

from fjm_control.core.topics import JOINT_STATES
from fjm_plant_sim.nodes.driver import DriverNode

ARGS = ["-p", "device.profile:=srv02"]
FAILS = {"topics and QoS"}


class NODE(DriverNode):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.destroy_lifecycle_publisher(self.pub)
        self.pub = self.create_lifecycle_publisher(
            self.pub.msg_type, JOINT_STATES, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))


if __name__ == "__main__":
    import sys

    import _base
    raise SystemExit(_base.run(sys.modules[__name__]))
