"""The base of the nodes that answer each plant sample with one value stamped like the sample."""

from __future__ import annotations

import math
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fjm_control.core.cdr import HubWriter, JointStateData, decode_joint_state
from fjm_control.core.messages import BadMessage, check_lead, read_joint_state, read_schedule, read_stamp
from fjm_control.core.reference import StepSchedule
from fjm_control.core.topics import JOINT_STATES, REFERENCE
from fjm_control.ros.instrument import marks_for
from fjm_control.ros.messages import BadInputCounter
from fjm_control.ros.qos import PUBLISH_QOS, SCHEDULE_READER_QOS, loop_reader
from fjm_control.ros.protocol import FjmNode


def take_waiting(sub: Any) -> Any:
    """The next message held in ``sub``'s reader, taken past the executor (None if it holds none)."""
    with sub.handle:
        got = sub.handle.take_message(sub.msg_type, sub.raw)
    return got[0] if got is not None else None


class SampleDriven(Node, FjmNode):
    """Base of the nodes that answer each plant sample with one value stamped like the sample.

    Subclasses implement ``compute(stamp_ns, state, dt) -> value | None``
    (None: an input is missing) and may bound the answer with
    :meth:`output_bound`. Samples waiting for an input are queued in order (at
    most ``max_waiting``, the oldest dropped) and answered by
    :meth:`retry_pending` when the input arrives. A sample seen again (a
    lock-step re-send) gets the cached answer; an older one, one stamped more
    than :data:`~fjm_control.core.messages.MAX_STAMP_LEAD_NS` ahead of the node's clock and any unreadable
    one are dropped and counted by kind; ``dt`` (s) is the stamp difference to
    the previous answered sample, or ``nominal_dt`` for the first.
    """

    output_field = "effort"
    max_waiting = 16
    stuck_check_s = 1.0
    """s between two looks at the waiting samples (:meth:`check_stuck`)."""

    def __init__(self, name: str, out_topic: str, nominal_dt: float = 1e-3) -> None:
        super().__init__(name)
        self.bad = BadInputCounter(self)
        self.nominal_dt = nominal_dt
        self.answered = 0
        self.received = 0
        self.schedule_reach = 0.0
        self.pub = self.create_publisher(JointState, out_topic, PUBLISH_QOS)
        self._writer = HubWriter(self.output_field)
        self._last_ns: int | None = None
        self._last_out: bytes | None = None
        self._waiting: list[tuple[int, JointStateData, tuple[float, float, float, float]]] = []
        self.trace = marks_for(name)
        self._marks = tuple(self.trace.kind(k) for k in ("in", "pub", "sent"))
        loop_reader(self, JointState, JOINT_STATES, self.on_sample, raw=True)
        self._schedule_sub = None
        self._stuck_seen: int | None = None
        """``answered`` at the last look that found samples waiting (None: none were)."""
        self.create_timer(self.stuck_check_s, self.check_stuck, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def compute(self, stamp: int, state: tuple[float, float, float, float], dt: float) -> float | None:
        raise NotImplementedError

    def output_bound(self) -> float:
        """Largest |answer| the node may publish; answers are clamped to it (rounding only)."""
        return math.inf

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def subscribe_schedule(self) -> None:
        """Follow the latched step schedule on ``/fjm/reference`` into ``self.schedule``."""
        self.schedule: StepSchedule | None = None
        self._schedule_sub = self.create_subscription(Float64MultiArray, REFERENCE, self.on_schedule,
                                                      SCHEDULE_READER_QOS)

    def lacks_schedule(self) -> bool:
        """The node follows the schedule and has none yet."""
        return self._schedule_sub is not None and self.schedule is None

    def waiting_for(self) -> str:
        """What the waiting samples lack, for the log."""
        return f"the reference schedule on {REFERENCE}" if self.lacks_schedule() else "an input"

    def check_stuck(self) -> None:
        """Every :attr:`stuck_check_s`: samples waiting at two looks in a row with no answer
        between are stuck on an input. A schedule its reader holds unannounced (the executor was
        never told of it) is taken by hand and logged; otherwise a throttled warning names what
        is missing."""
        stuck = bool(self._waiting) and self._stuck_seen == self.answered
        self._stuck_seen = self.answered if self._waiting else None
        if not stuck:
            return
        if self.lacks_schedule():
            msg = take_waiting(self._schedule_sub)
            if msg is not None:
                self.get_logger().warning(f"the reference schedule was in its reader unannounced; taken "
                                          f"by hand with {len(self._waiting)} samples waiting for it")
                self.on_schedule(msg)
                return
        self.get_logger().warning(f"{len(self._waiting)} samples wait for {self.waiting_for()}; none answered "
                                  f"for {self.stuck_check_s:g} s", throttle_duration_sec=5.0)

    def on_schedule(self, msg: Float64MultiArray) -> None:
        try:
            self.schedule = read_schedule(msg)
        except BadMessage as exc:
            self.bad(str(exc))
            return
        self.schedule_reach = max(self.schedule_reach, abs(self.schedule.initial),
                                  *(abs(v) for v in self.schedule.values))
        self.retry_pending()

    def on_sample(self, data: bytes) -> None:
        """A plant sample, as its serialised bytes."""
        t_in = self.trace.now()
        try:
            msg = decode_joint_state(data)
            state = read_joint_state(msg)
            ns = read_stamp(msg.header.stamp)
            check_lead(ns, self.now_ns())
        except BadMessage as exc:
            self.bad(str(exc))
            return
        self.received += 1
        self.trace.mark_at(self._marks[0], ns, t_in)
        last = self._waiting[-1][0] if self._waiting else self._last_ns
        if last is not None and ns <= last:
            if ns == self._last_ns and self._last_out is not None:
                self.pub.publish(self._last_out)
            elif not any(w[0] == ns for w in self._waiting):
                self.bad("stamp going backwards")
            return
        self._waiting.append((ns, msg, state))
        if len(self._waiting) > self.max_waiting:
            del self._waiting[0]
        self.retry_pending()

    def retry_pending(self) -> None:
        """Answer the waiting samples in order until one still lacks an input."""
        while self._waiting:
            ns, msg, state = self._waiting[0]
            last = self._last_ns
            dt = (ns - last) * 1e-9 if last is not None else self.nominal_dt
            try:
                value = self.compute(ns, state, dt)
            except ValueError as exc:
                self._waiting.pop(0)
                self.bad("refused by the controller", str(exc))
                continue
            if value is None:
                return
            self._waiting.pop(0)
            if not -math.inf < value < math.inf:
                self.bad("non-finite output")
                continue
            bound = self.output_bound()
            value = bound if value > bound else -bound if value < -bound else value
            self._last_ns = ns
            stamp = msg.header.stamp
            out = self._writer.pack(stamp.sec, stamp.nanosec, value)
            self._last_out = out
            self.trace.mark(self._marks[1], ns)
            self.pub.publish(out)
            self.trace.mark(self._marks[2], ns)
            self.answered += 1

    def on_exit(self) -> None:
        waiting = f", {len(self._waiting)} waiting for an input" if self._waiting else ""
        self.get_logger().info(f"{self.get_name()} stopping: {self.answered} samples answered of "
                               f"{self.received} readable{waiting}, bad input totals {self.bad.report()}")
        self.trace.save()
