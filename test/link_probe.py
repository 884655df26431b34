"""Prints every plant sample and voltage command it receives, one line each, until SIGINT:
``j STAMP_NS EFFORT RX_NS`` (the voltage the plant held up to that sample) and
``c STAMP_NS VOLTS RX_NS`` (a command and the stamp of the sample it answers); RX_NS is
``time.time_ns()`` at receipt. Run as a process on the host (network namespace) of the plant,
with the environment's domain and Fast DDS profile: ``python link_probe.py``. Its middleware
teardown runs within :func:`fjm_control.ros.spin.bounded_teardown`, as every node's does (exit
status :data:`~fjm_control.ros.spin.TEARDOWN_CUT` when Fast-DDS#6513's spin holds it)."""

from __future__ import annotations

import signal
import sys
import time


def main() -> int:
    import rclpy
    from sensor_msgs.msg import JointState

    from fjm_control.core.messages import BadMessage, read_command, read_stamp
    from fjm_control.core.topics import JOINT_STATES, VOLTAGE_CMD
    from fjm_control.ros.qos import RECORDER_QOS
    from fjm_control.ros.spin import bounded_teardown

    rclpy.init()
    node = rclpy.create_node("link_probe")
    out = sys.stdout

    def on_sample(msg: JointState) -> None:
        effort = msg.effort[0] if len(msg.effort) else float("nan")
        out.write(f"j {read_stamp(msg.header.stamp)} {effort!r} {time.time_ns()}\n")

    def on_command(msg: JointState) -> None:
        try:
            out.write(f"c {read_stamp(msg.header.stamp)} {read_command(msg)!r} {time.time_ns()}\n")
        except BadMessage:
            pass

    node.create_subscription(JointState, JOINT_STATES, on_sample, RECORDER_QOS)
    node.create_subscription(JointState, VOLTAGE_CMD, on_command, RECORDER_QOS)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    out.write("ready\n")
    out.flush()
    try:
        while not stop:
            rclpy.spin_once(node, timeout_sec=0.05)
            out.flush()
    finally:
        out.flush()
        with bounded_teardown():
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
