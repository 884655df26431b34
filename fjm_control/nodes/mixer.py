"""``mixer``: sums the controller voltages of a scheme into the command the plant consumes.

Subscribes ``/fjm/cmd/<input>`` for each name in ``inputs`` and publishes, per
plant sample, the clamped sum on ``/fjm/voltage_cmd`` stamped like that sample
(see :class:`fjm_control.core.mixer.Mixer`: inputs aligned by stamp, a stale input
dropped after ``input_timeout``, nothing non-finite ever published). Stale inputs are
released when the next command of a live input arrives, so no timer runs: when every
input is silent there is nothing to publish. A command is refused and counted (per input
and kind) when its layout is wrong, its voltage non-finite or beyond
:data:`~fjm_control.core.messages.MAX_ABS_VOLTAGE`, its stamp invalid, more than
:data:`~fjm_control.core.messages.MAX_STAMP_LEAD_NS` ahead of the node's clock, or older
than the same input's previous command.
"""

from __future__ import annotations

import json
import re
import time

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from fjm_control.core.cdr import HubWriter, decode_joint_state
from fjm_control.core.mixer import Mixer, MixerConfig
from fjm_control.core.params import declared_names
from fjm_control.core.messages import BadMessage, check_lead, read_command, read_stamp
from fjm_control.core.topics import CMD_PREFIX, VOLTAGE_CMD
from fjm_control.ros.instrument import marks_for
from fjm_control.ros.messages import BadInputCounter
from fjm_control.ros.parameters import declare_config
from fjm_control.ros.qos import PUBLISH_QOS, loop_reader
from fjm_control.ros.spin import run_node
from fjm_control.ros.protocol import FjmNode

INPUT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def parameter_names(overrides: dict[str, object] | None = None) -> frozenset[str]:
    """Every parameter the node declares."""
    return declared_names(MixerConfig) | {"inputs", "stats_file"}


class MixerNode(Node, FjmNode):
    def __init__(self) -> None:
        super().__init__("mixer")
        c = declare_config(self, MixerConfig())
        inputs = declare_inputs(self)
        self.mixer = Mixer(inputs, c)
        self.bad = BadInputCounter(self)
        self.published = 0
        self.stats_file = str(self.declare_parameter(
            "stats_file", "", ParameterDescriptor(description="write the input counts there as JSON on exit",
                                                  read_only=True)).value)
        self.pub = self.create_publisher(JointState, VOLTAGE_CMD, PUBLISH_QOS)
        self._writer = HubWriter("effort")
        self.trace = marks_for("mixer")
        self._in_marks = {name: self.trace.kind(f"in:{name}") for name in inputs}
        self._marks = (self.trace.kind("pub"), self.trace.kind("sent"))
        for name in inputs:
            loop_reader(self, JointState, CMD_PREFIX + name, lambda data, n=name: self.on_input(n, data), raw=True)
        self.get_logger().info(f"mixer: inputs {inputs}, limit {c.voltage_limit:g} V")

    def on_input(self, name: str, data: bytes) -> None:
        """A command of input ``name``, as its serialised bytes."""
        t_in = self.trace.now()
        try:
            msg = decode_joint_state(data)
            v = read_command(msg)
            ns = read_stamp(msg.header.stamp)
            self.trace.mark_at(self._in_marks[name], ns, t_in)
            check_lead(ns, self.get_clock().now().nanoseconds)
            if not self.mixer.in_order(name, ns):
                raise BadMessage("stamp going backwards")
            ready = self.mixer.offer(name, ns, v, time.monotonic())
        except BadMessage as exc:
            self.bad(f"{name}: {exc}")
            return
        except ValueError as exc:
            self.bad(f"{name}: refused by the mixer", str(exc))
            return
        self.publish(ready)

    def on_exit(self) -> None:
        counts = self.mixer.counts()
        missed = {n: c["missed"] for n, c in counts.items()}
        self.get_logger().info(f"mixer stopping: {self.published} commands ({self.mixer.repeated} repeated for "
                               f"a re-sent sample), samples missing an input "
                               f"{missed}, bad input totals {self.bad.report()}")
        if self.stats_file:
            with open(self.stats_file, "w") as f:
                json.dump({"commands": self.published, "repeated": self.mixer.repeated, "inputs": counts}, f)
        self.trace.save()

    def publish(self, ready: list) -> None:
        for ns, volts, _used in ready:
            out = self._writer.pack(*divmod(ns, 1_000_000_000), volts)
            self.trace.mark(self._marks[0], ns)
            self.pub.publish(out)
            self.trace.mark(self._marks[1], ns)
            self.published += 1


def declare_inputs(node: Node) -> list[str]:
    """The read-only ``inputs`` parameter: a non-empty list of unique names, each a topic token."""
    doc = "controllers summed: subscribes /fjm/cmd/<name> for each (non-empty list of unique names)"
    try:
        value = node.declare_parameter("inputs", ["pd_flc"],
                                       ParameterDescriptor(description=doc, read_only=True)).value
    except Exception as exc:
        raise ValueError(f"parameter inputs: {exc} (allowed: {doc})") from None
    inputs = list(value)
    bad = [n for n in inputs if not INPUT_NAME.fullmatch(n)]
    if bad or not inputs or len(set(inputs)) != len(inputs):
        raise ValueError(f"parameter inputs = {inputs!r} is not allowed; allowed a non-empty list of unique "
                         f"names matching {INPUT_NAME.pattern}")
    return inputs


def main(argv: list[str] | None = None) -> int:
    return run_node(MixerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
