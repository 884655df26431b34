"""What every fjm node shares: topics, QoS, message packing, parameters from specs, spinning.

The only module of the node layer that knows rclpy conventions in general;
the node files wire one core object each to their topics.
"""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import sys
import time
from typing import Any, Callable, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from fjm_control.ros import entry, realtime
from fjm_control.core.params import Spec, check_value, specs
from fjm_control.core.reference import StepSchedule

from fjm_control.core.topics import CMD_PREFIX, JOINT_NAMES, JOINT_STATES, REFERENCE, REFERENCE_SHAPED, VOLTAGE_CMD  # noqa: F401

LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
"""Samples and commands as read: reliable so a lock-step run loses nothing; a short reader
history so a slow controller is not fed a backlog of stale samples."""

PUBLISH_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
"""Samples and commands as published: compatible with :data:`LOOP_QOS`, with one second of
writer history at 1 kHz. A reliable keep-last writer drops samples a reader has not yet
acknowledged once its history is full, so a recorder stalled for 10 ms (depth 10) would lose
samples; with this depth it may stall for a second. Controllers still read only their last 10."""

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Reference schedule: transient-local so a node started late still receives it; one message
holds the whole schedule, so a reader never sees half of it."""

MAX_ABS_ANGLE = 1e3
"""rad: a position or reference beyond this (about 160 turns) is refused as "values out of range"."""
MAX_ABS_RATE = 1e4
"""rad/s: a measured rate beyond this is refused as "values out of range"."""
MAX_ABS_VOLTAGE = 1e6
"""V: the top of every voltage parameter's range; a command beyond it is refused as "values out
of range" (so a sum of commands cannot overflow)."""
MAX_STAMP_LEAD_NS = 1_000_000_000
"""ns: a stamp further than this ahead of the receiving node's clock is refused as "stamp in the
future" (it would otherwise make every later sample look old)."""


def stamp_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` in integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def set_stamp_ns(stamp: Any, ns: int) -> None:
    """Write integer nanoseconds into a ``builtin_interfaces/Time``."""
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


class BadMessage(ValueError):
    """An incoming message that cannot be used; the string says why (a counter key)."""


def read_stamp(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` in ns; BadMessage("stamp invalid") if negative or nanosec >= 1e9."""
    if stamp.sec < 0 or stamp.nanosec >= 1_000_000_000:
        raise BadMessage("stamp invalid")
    return stamp_ns(stamp)


def check_lead(ns: int, now_ns: int) -> None:
    """BadMessage("stamp in the future") if ``ns`` is more than :data:`MAX_STAMP_LEAD_NS` after ``now_ns``."""
    if ns - now_ns > MAX_STAMP_LEAD_NS:
        raise BadMessage("stamp in the future")


def check_answer_stamp(ns: int, oldest: int | None, newest: int | None) -> None:
    """BadMessage unless ``oldest <= ns <= newest`` (ns): a command must answer a sample already
    published (``newest``, None before the first) and be no older than the last one used."""
    if newest is None or ns > newest:
        raise BadMessage("stamp in the future")
    if oldest is not None and ns < oldest:
        raise BadMessage("stamp going backwards")


def _check_within(vals: Sequence[float], limit: float) -> None:
    if not all(-math.inf < v < math.inf for v in vals):
        raise BadMessage("non-finite values")
    if not all(-limit <= v <= limit for v in vals):
        raise BadMessage("values out of range")


def read_joint_state(msg: JointState) -> tuple[float, float, float, float]:
    """(theta, alpha, theta_dot, alpha_dot) (rad, rad/s) from a plant sample, by joint name (any
    order, other joints ignored); BadMessage if unusable."""
    names = msg.name
    if names.count("hub") != 1 or names.count("deflection") != 1:
        raise BadMessage("joint names")
    n = len(names)
    if len(msg.position) != n or len(msg.velocity) != n:
        raise BadMessage("array lengths")
    ih = names.index("hub")
    idf = names.index("deflection")
    pos, vel = msg.position, msg.velocity
    _check_within((pos[ih], pos[idf]), MAX_ABS_ANGLE)
    _check_within((vel[ih], vel[idf]), MAX_ABS_RATE)
    return pos[ih], pos[idf], vel[ih], vel[idf]


def read_command(msg: JointState) -> float:
    """Voltage (V) of a hub command; BadMessage if unusable."""
    if list(msg.name) != ["hub"] or len(msg.effort) != 1:
        raise BadMessage("command layout")
    v = msg.effort[0]
    _check_within((v,), MAX_ABS_VOLTAGE)
    return v


def read_reference(msg: JointState) -> float:
    """Hub reference (rad) of a per-sample reference message; BadMessage if unusable."""
    if list(msg.name) != ["hub"] or len(msg.position) != 1:
        raise BadMessage("reference layout")
    v = msg.position[0]
    _check_within((v,), MAX_ABS_ANGLE)
    return v


def schedule_message(schedule: StepSchedule) -> Float64MultiArray:
    """The schedule as ``[t_0, r_0, t_1, r_1, ...]`` (s, rad), the initial value at t = 0 first."""
    msg = Float64MultiArray()
    times = (0.0, *schedule.times) if not schedule.times or schedule.times[0] > 0.0 else schedule.times
    values = (schedule.initial, *schedule.values) if len(times) > len(schedule.times) else schedule.values
    msg.layout.dim = [MultiArrayDimension(label="step", size=len(times), stride=2 * len(times)),
                      MultiArrayDimension(label="time_s,value_rad", size=2, stride=2)]
    msg.data = [v for pair in zip(times, values) for v in pair]
    return msg


def read_schedule(msg: Float64MultiArray) -> StepSchedule:
    """A schedule from :func:`schedule_message` layout; BadMessage if unusable."""
    data = list(msg.data)
    if not data or len(data) % 2:
        raise BadMessage("schedule layout")
    try:
        schedule = StepSchedule(tuple(data[0::2]), tuple(data[1::2]))
    except ValueError:
        raise BadMessage("schedule values") from None
    if not all(abs(v) <= MAX_ABS_ANGLE for v in schedule.values):
        raise BadMessage("values out of range")
    return schedule


def hub_message(stamp: Any, position: float | None = None, effort: float | None = None) -> JointState:
    """A one-joint ("hub") JointState carrying a reference (position) or a voltage (effort)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = ["hub"]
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


def _descriptor(name: str, s: Spec) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=f"{s.doc} ({s.describe()})".strip(),
                            read_only=s.read_only)
    if s.choices is None and s.lo is not None and s.hi is not None:
        if isinstance(s.lo, int) and isinstance(s.hi, int) and not isinstance(s.lo, bool):
            d.integer_range = [IntegerRange(from_value=int(s.lo), to_value=int(s.hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(s.lo), to_value=float(s.hi),
                                                         step=0.0)]
    return d


def declare_config(node: Node, config: Any, prefix: str = "", skip: Sequence[str] = ()) -> Any:
    """Declare every spec'd field of ``config`` as a parameter; return the config read back.

    Nullable fields and those in ``skip`` are not exposed. Raises ``ValueError``
    naming the parameter and its range when a start-up value is refused.
    """
    values = {}
    for name, s in specs(config).items():
        if s.nullable or name in skip:
            continue
        full = prefix + name
        default = getattr(config, name)
        if isinstance(default, int) and not isinstance(default, bool) and s.choices is None \
                and not (isinstance(s.lo, int) and isinstance(s.hi, int)):
            default = float(default)
        try:
            value = node.declare_parameter(full, default, _descriptor(full, s)).value
        except Exception as exc:
            raise ValueError(f"parameter {full}: {exc} (allowed {s.describe()})") from None
        check_value("", full, s, value)
        values[name] = value
    return dataclasses.replace(config, **values)


def live_retune(node: Node, fields: Sequence[str], apply: Callable[[dict[str, Any]], None]) -> None:
    """Route changes of ``fields`` (``ros2 param set``) through ``apply``, the one validator.

    ``apply({field: value})`` raises ``ValueError`` to refuse the whole change
    (its message, naming the parameter and its range, goes back to the caller)
    or applies it, in effect from the next sample.
    """
    names = set(fields)

    def cb(params: list) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in names}
        if changes:
            try:
                apply(changes)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(cb)


def make_executor(context: Any = None) -> Any:
    """The EventsExecutor where rclpy has it (about 3x less CPU at 1 kHz), else SingleThreaded."""
    kw = {} if context is None else {"context": context}
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(**kw)
    return EventsExecutor(**kw)


def spin_nodes(nodes: Sequence[Node], stop: dict) -> None:
    """Apply the real-time request, spin ``nodes`` on one executor in bounded slices until
    ``stop["now"]`` or a node is ``finished``, then call each node's ``on_exit`` and drain."""
    for refused in realtime.from_environment():
        nodes[0].get_logger().warning(f"real-time request refused: {refused}")
    executor = make_executor()
    for node in nodes:
        executor.add_node(node)
    while not stop["now"] and rclpy.ok() and not any(getattr(n, "finished", False) for n in nodes):
        executor.spin_once(timeout_sec=0.1)
    for node in nodes:
        on_exit = getattr(node, "on_exit", None)
        if on_exit is not None:
            on_exit()
    for _ in range(3):
        executor.spin_once(timeout_sec=0.01)
    executor.shutdown()


def run_node(factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    """Init rclpy, build the node, spin it on an EventsExecutor until SIGINT/SIGTERM, clean up.

    The EventsExecutor of these wheels ignores signals inside an unbounded
    ``spin``; spinning in bounded slices lets a signal end the loop.
    """
    args = sys.argv if argv is None else argv
    rclpy.init(args=args)
    stop = {"now": False}

    def on_signal(signum: int, frame: Any) -> None:
        stop["now"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if entry.RECEIVED:
        rclpy.try_shutdown()
        return 0
    node = None
    code = 0
    try:
        try:
            node = factory()
        except ValueError as exc:
            print(f"{args[0].rsplit('/', 1)[-1]}: {exc}", file=sys.stderr)
            return 2
        spin_nodes([node], stop)
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return code


class SampleDriven(Node):
    """Base of the nodes that answer each plant sample with one value stamped like the sample.

    Subclasses implement ``compute(stamp_ns, state, dt) -> value | None``
    (None: an input is missing) and may bound the answer with
    :meth:`output_bound`. Samples waiting for an input are queued in order (at
    most ``max_waiting``, the oldest dropped) and answered by
    :meth:`retry_pending` when the input arrives. A sample seen again (a
    lock-step re-send) gets the cached answer; an older one, one stamped more
    than :data:`MAX_STAMP_LEAD_NS` ahead of the node's clock and any unreadable
    one are dropped and counted by kind; ``dt`` (s) is the stamp difference to
    the previous answered sample, or ``nominal_dt`` for the first.
    """

    output_field = "effort"
    max_waiting = 16

    def __init__(self, name: str, out_topic: str, nominal_dt: float = 1e-3) -> None:
        super().__init__(name)
        self.bad = BadInputCounter(self)
        self.nominal_dt = nominal_dt
        self.answered = 0
        self.schedule_reach = 0.0
        self.pub = self.create_publisher(JointState, out_topic, PUBLISH_QOS)
        self._last_ns: int | None = None
        self._last_out: JointState | None = None
        self._waiting: list[tuple[int, JointState, tuple[float, float, float, float]]] = []
        self.create_subscription(JointState, JOINT_STATES, self.on_sample, LOOP_QOS)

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
        self.create_subscription(Float64MultiArray, REFERENCE, self.on_schedule, LATCHED_QOS)

    def on_schedule(self, msg: Float64MultiArray) -> None:
        try:
            self.schedule = read_schedule(msg)
        except BadMessage as exc:
            self.bad(str(exc))
            return
        self.schedule_reach = max(self.schedule_reach, abs(self.schedule.initial),
                                  *(abs(v) for v in self.schedule.values))
        self.retry_pending()

    def on_sample(self, msg: JointState) -> None:
        try:
            state = read_joint_state(msg)
            ns = read_stamp(msg.header.stamp)
            check_lead(ns, self.now_ns())
        except BadMessage as exc:
            self.bad(str(exc))
            return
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
            out = JointState()
            out.header.stamp = msg.header.stamp
            out.name = ["hub"]
            setattr(out, self.output_field, [value])
            self._last_out = out
            self.pub.publish(out)
            self.answered += 1

    def on_exit(self) -> None:
        self.get_logger().info(f"{self.get_name()} stopping: {self.answered} samples answered, "
                               f"bad input totals {self.bad.report()}")
