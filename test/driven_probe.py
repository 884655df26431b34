"""Exit 0 once the plant has reported N samples with a voltage applied (``effort[0] != 0``),
1 at DEADLINE without; run as a process on the environment's domain:
``python driven_probe.py N DEADLINE``, DEADLINE a ``time.monotonic()`` value (CLOCK_MONOTONIC is
one clock for every process of the machine), so a probe whose start a loaded machine delayed
still ends when its caller expects. UDP on loopback only (``fjm run --transport udp``'s
profile), so it opens no shared-memory segment. It prints when it subscribed, matched and first
heard the plant, and its count before the middleware's teardown, which runs within
:func:`fjm_control.ros.spin.bounded_teardown` (exit status
:data:`~fjm_control.ros.spin.TEARDOWN_CUT` when Fast-DDS#6513's spin holds it); a hang before it
dumps the threads' stacks and exits 1, :data:`HANG_S` after DEADLINE."""

from __future__ import annotations

import faulthandler
import os
import sys
import time

HANG_S = 30.0
"""s after DEADLINE at which a probe still short of its teardown dumps its stacks and exits 1."""


def main(n: int, deadline: float) -> int:
    faulthandler.dump_traceback_later(max(1.0, deadline - time.monotonic() + HANG_S), exit=True)
    from fjm_control.deploy.environment import ros_env

    os.environ.update({k: v for k, v in ros_env("udp").items()
                       if k in ("FASTDDS_DEFAULT_PROFILES_FILE", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    import rclpy
    from sensor_msgs.msg import JointState

    from fjm_control.core.topics import JOINT_STATES
    from fjm_control.ros.qos import LOOP_QOS
    from fjm_control.ros.spin import bounded_teardown

    rclpy.init()
    node = rclpy.create_node("driven_probe")
    seen = [0]
    marks: set[str] = set()

    def mark(what: str) -> None:
        if what not in marks:
            marks.add(what)
            print(f"driven_probe: {what}, {time.monotonic() - deadline:+.2f} s from the deadline", flush=True)

    def on_sample(msg: JointState) -> None:
        mark("first sample")
        if msg.effort and msg.effort[0] != 0.0:
            mark("first sample with a voltage applied")
            seen[0] += 1

    node.create_subscription(JointState, JOINT_STATES, on_sample, LOOP_QOS)
    mark("subscribed")
    try:
        while seen[0] < n and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            if node.count_publishers(JOINT_STATES):
                mark("a publisher matched")
        print(f"driven_probe: {seen[0]} samples with a voltage applied", flush=True)
    finally:
        faulthandler.cancel_dump_traceback_later()
        with bounded_teardown():
            node.destroy_node()
            rclpy.shutdown()
    return 0 if seen[0] >= n else 1


if __name__ == "__main__":
    raise SystemExit(main(int(sys.argv[1]), float(sys.argv[2])))
