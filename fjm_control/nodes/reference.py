"""``reference``: publishes the desired hub angle as a latched step schedule on ``/fjm/reference``.

Default: the paper's 50 degree step. ``step_times`` (s) are relative to the
stamp of the first plant sample the node receives plus ``start_delay`` (s),
so the schedule lives in the plant's (or driver's) time base whatever the
start-up order; in a lock-step run that first stamp is t = 0. The whole
schedule is one transient-local message
(``std_msgs/Float64MultiArray``, ``[t_0, r_0, t_1, r_1, ...]`` in s and rad),
so a node that starts late receives all of it at once. A sample that cannot
anchor the schedule (unreadable, stamp invalid or ahead of the node's clock)
is counted and skipped. All parameters are read-only.
"""

from __future__ import annotations

import dataclasses
import math

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fjm_control.core.cdr import decode_joint_state
from fjm_control.core.params import check, declared_names, spec
from fjm_control.core.reference import StepSchedule
from fjm_control.core.messages import BadMessage, check_lead, read_joint_state, read_stamp
from fjm_control.core.topics import JOINT_STATES, REFERENCE
from fjm_control.ros.messages import BadInputCounter, schedule_message
from fjm_control.ros.parameters import declare_config
from fjm_control.ros.qos import LATCHED_QOS, LOOP_QOS
from fjm_control.ros.spin import run_node
from fjm_control.ros.protocol import FjmNode

MAX_ABS_DEG = 3600.0
"""deg: the largest step value or initial value accepted (ten turns)."""


@dataclasses.dataclass(frozen=True)
class ReferenceConfig:
    """Scalar parameters of ``reference`` (the lists ``step_times``, ``steps_deg`` are declared apart)."""

    initial_deg: float = spec(0.0, -MAX_ABS_DEG, MAX_ABS_DEG, unit="deg", read_only=True,
                              doc="reference before the first step")
    start_delay: float = spec(0.0, 0.0, 1e6, unit="s", read_only=True,
                              doc="step_times count from the first sample's stamp plus this")

    def __post_init__(self) -> None:
        check(self)


def declare_list(node: Node, name: str, default: list[float], doc: str) -> list[float]:
    """A read-only list-of-doubles parameter; ``ValueError`` naming it if its type is wrong."""
    try:
        value = node.declare_parameter(name, default, ParameterDescriptor(description=doc, read_only=True)).value
    except Exception as exc:
        raise ValueError(f"parameter {name}: {exc} (allowed: {doc})") from None
    return [float(v) for v in value]


def check_steps(times: list[float], values: list[float]) -> None:
    """``ValueError`` naming ``step_times`` or ``steps_deg`` and what is allowed."""
    if len(times) != len(values):
        raise ValueError(f"step_times and steps_deg need the same length, got {len(times)} and {len(values)}")
    if not all(math.isfinite(t) for t in times) or any(b <= a for a, b in zip(times, times[1:])):
        raise ValueError(f"step_times = {times!r} is not allowed; allowed finite, strictly increasing times (s)")
    if not all(-MAX_ABS_DEG <= v <= MAX_ABS_DEG for v in values):
        raise ValueError(f"steps_deg = {values!r} is out of range [{-MAX_ABS_DEG:g}, {MAX_ABS_DEG:g}] deg")


def parameter_names(overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter the node declares."""
    return declared_names(ReferenceConfig) | {"step_times", "steps_deg"}


class ReferenceNode(Node, FjmNode):
    def __init__(self) -> None:
        super().__init__("reference")
        self.times = declare_list(self, "step_times", [0.0], "step times (s) after the anchor, increasing")
        self.values = declare_list(self, "steps_deg", [50.0],
                                   f"step values (deg), each in [{-MAX_ABS_DEG:g}, {MAX_ABS_DEG:g}]")
        c = declare_config(self, ReferenceConfig())
        check_steps(self.times, self.values)
        self.initial = c.initial_deg
        self.delay = c.start_delay
        self.bad = BadInputCounter(self)
        self.schedule: StepSchedule | None = None
        self.pub = self.create_publisher(Float64MultiArray, REFERENCE, LATCHED_QOS)
        self.sub = self.create_subscription(JointState, JOINT_STATES, self.on_sample, LOOP_QOS, raw=True)

    def on_sample(self, data: bytes) -> None:
        """A plant sample, as its serialised bytes: the first usable one anchors the schedule."""
        if self.schedule is not None:
            return
        try:
            msg = decode_joint_state(data)
            read_joint_state(msg)
            ns = read_stamp(msg.header.stamp)
            check_lead(ns, self.get_clock().now().nanoseconds)
        except BadMessage as exc:
            self.bad(str(exc))
            return
        anchor = ns * 1e-9
        self.schedule = StepSchedule.from_degrees(self.times, self.values, offset=anchor + self.delay,
                                                  initial_deg=self.initial)
        self.pub.publish(schedule_message(self.schedule))
        self.destroy_subscription(self.sub)
        self.get_logger().info(f"reference: steps {self.values} deg at {self.times} s "
                               f"after {anchor + self.delay:.3f} s")

    def on_exit(self) -> None:
        self.get_logger().info(f"reference stopping: schedule {'sent' if self.schedule else 'not sent'}, "
                               f"bad input totals {self.bad.report()}")


def main(argv: list[str] | None = None) -> int:
    return run_node(ReferenceNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
