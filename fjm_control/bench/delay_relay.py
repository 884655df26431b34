"""``python -m fjm_control.bench.delay_relay DELAY_S``: holds every voltage command ``DELAY_S``
seconds, then passes it on, unchanged, from ``/fjm/voltage_cmd`` to :data:`DELAYED`.

``fjm bench`` starts it beside a plant remapped to read :data:`DELAYED`
(``--ros-args -r /fjm/voltage_cmd:=/fjm/voltage_cmd_delayed``): a command path that is
``DELAY_S`` slower, as a long or loaded link would make it (this kernel has no ``netem``).
The hold is timed on the monotonic clock by a thread of its own; commands leave in the order
they came.
"""

from __future__ import annotations

import collections
import sys
import threading
import time

from rclpy.node import Node
from sensor_msgs.msg import JointState

from fjm_control.core.topics import VOLTAGE_CMD
from fjm_control.ros.qos import LOOP_QOS, PUBLISH_QOS
from fjm_control.ros.spin import run_node
from fjm_control.ros.protocol import FjmNode

DELAYED = "/fjm/voltage_cmd_delayed"
"""Where the held commands go."""


class DelayRelayNode(Node, FjmNode):
    """Passes each command on ``delay`` s (from argv) after it arrived."""

    def __init__(self) -> None:
        super().__init__("delay_relay")
        argv = sys.argv[1:sys.argv.index("--ros-args")] if "--ros-args" in sys.argv else sys.argv[1:]
        args = argv[:1]
        try:
            self.delay = float(args[0]) if args else 0.0
        except ValueError:
            raise SystemExit(f"delay_relay: DELAY_S must be seconds, got {args[0]!r}") from None
        if not 0.0 <= self.delay <= 1.0:
            raise SystemExit(f"delay_relay: DELAY_S must be within 0-1 s, got {self.delay}")
        self.held: collections.deque[tuple[float, JointState]] = collections.deque()
        self.ready = threading.Condition()
        self.pub = self.create_publisher(JointState, DELAYED, PUBLISH_QOS)
        self.create_subscription(JointState, VOLTAGE_CMD, self.on_command, LOOP_QOS)
        self.running = True
        self.thread = threading.Thread(target=self.pass_on, name="delay_relay", daemon=True)
        self.thread.start()
        self.get_logger().info(f"delay_relay: {VOLTAGE_CMD} -> {DELAYED}, {self.delay * 1e3:g} ms later")

    def on_command(self, msg: JointState) -> None:
        with self.ready:
            self.held.append((time.monotonic() + self.delay, msg))
            self.ready.notify()

    def pass_on(self) -> None:
        while self.running:
            with self.ready:
                while self.running and not self.held:
                    self.ready.wait(0.1)
                if not self.held:
                    continue
                due, msg = self.held[0]
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            with self.ready:
                self.held.popleft()
            self.pub.publish(msg)

    def on_exit(self) -> None:
        self.running = False
        with self.ready:
            self.ready.notify()


def main(argv: list[str] | None = None) -> int:
    return run_node(DelayRelayNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
