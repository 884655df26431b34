"""Packing into rclpy messages (hub values, schedules, stamps) and the count of refused input.

The readers are :mod:`fjm_control.core.messages`, shared with the bag reader.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from fjm_control.core.messages import schedule_data
from fjm_control.core.reference import StepSchedule
from fjm_control.core.topics import JOINT_NAMES


def set_stamp_ns(stamp: Any, ns: int) -> None:
    """Write integer nanoseconds into a ``builtin_interfaces/Time``."""
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def sample_message() -> JointState:
    """An empty plant sample: names [hub, deflection]; fill it with :func:`fill_sample`."""
    msg = JointState()
    msg.name = list(JOINT_NAMES)
    return msg


def fill_sample(msg: JointState, ns: int, state: tuple[float, float, float, float], held: float) -> JointState:
    """``msg`` stamped ``ns`` (ns) with ``state`` (theta, alpha: rad; their rates: rad/s) and
    ``effort = [held, 0]`` (V, applied during the period that ended at the stamp)."""
    set_stamp_ns(msg.header.stamp, ns)
    th, al, thd, ald = state
    msg.position = [th, al]
    msg.velocity = [thd, ald]
    msg.effort = [held, 0.0]
    return msg


def schedule_message(schedule: StepSchedule) -> Float64MultiArray:
    """The schedule as ``[t_0, r_0, t_1, r_1, ...]`` (s, rad), the initial value at t = 0 first."""
    msg = Float64MultiArray()
    msg.data = schedule_data(schedule)
    n = len(msg.data) // 2
    msg.layout.dim = [MultiArrayDimension(label="step", size=n, stride=2 * n),
                      MultiArrayDimension(label="time_s,value_rad", size=2, stride=2)]
    return msg


def hub_message(stamp: Any, position: float | None = None, effort: float | None = None) -> JointState:
    """A one-joint ("hub") JointState carrying a reference (position, rad) or a voltage (effort, V)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = [JOINT_NAMES[0]]
    if position is not None:
        msg.position = [position]
    if effort is not None:
        msg.effort = [effort]
    return msg


class BadInputCounter:
    """Counts unusable messages by kind; warns at once for a kind not seen before, else at most
    once per ``period`` seconds (each warning carries the totals)."""

    def __init__(self, node: Node, period: float = 2.0) -> None:
        self.node = node
        self.period = period
        self.counts: dict[str, int] = {}
        self._last_warn = -math.inf

    def __call__(self, kind: str, detail: str = "") -> None:
        """Count one message of ``kind`` (a fixed string: the counter key); ``detail`` only goes
        into the warning."""
        first = kind not in self.counts
        self.counts[kind] = self.counts.get(kind, 0) + 1
        now = time.monotonic()
        if first or now - self._last_warn >= self.period:
            self._last_warn = now
            more = f" [{detail}]" if detail else ""
            self.node.get_logger().warning(f"dropped bad input ({kind}){more}; totals {self.counts}")

    def report(self) -> str:
        """The totals as one JSON object, for the exit log line ``bad input totals {...}``."""
        return json.dumps(self.counts, sort_keys=True)
