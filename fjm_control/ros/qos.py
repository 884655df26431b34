"""The QoS profiles of the fjm topics, each with the reason for its settings."""

from __future__ import annotations

import copy
from typing import Any, Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import InvalidQosOverridesError, QoSOverridingOptions

LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
"""Samples and commands, reliable so a lock-step run loses nothing, 10 deep: the profile of the
tools' and tests' own readers and writers of the loop (the nodes' loop readers are
:data:`LOOP_READER_QOS`)."""

LOOP_READER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
"""The nodes' loop readers: reliable like :data:`LOOP_QOS`, one sample deep. A controller that
fell behind takes the newest sample, not a backlog of stale ones (10 deep, a loaded PD-FLC-FLC
loop answered most samples after the next had come: docs/performance.md). Lock-step loses
nothing: the plant sends the next sample only once the last is answered."""


def _loop_overrides_valid(qos: QoSProfile) -> SetParametersResult:
    ok = qos.depth >= 1
    return SetParametersResult(successful=ok, reason="" if ok else f"depth must be >= 1, got {qos.depth}")


LOOP_OVERRIDES = QoSOverridingOptions(policy_kinds=(QoSPolicyKind.RELIABILITY, QoSPolicyKind.DEPTH),
                                      callback=_loop_overrides_valid)
"""The loop readers' reliability and depth, which a parameter file may set at start-up (rclpy's
``qos_overrides.<topic>.subscription.{reliability,depth}``, read-only). A best-effort reader of a
reliable writer never waits for a lost sample's repair: it takes the next one (the watchdog covers
the gap), where a reliable reader holds every later sample until the repair arrives."""


def loop_reader(node: Any, msg_type: Any, topic: str, callback: Callable[[Any], None], raw: bool = False) -> Any:
    """A loop reader of ``topic`` on ``node``: :data:`LOOP_READER_QOS`, overridable by
    :data:`LOOP_OVERRIDES` (applied to a copy: rclpy writes them into the profile it is given);
    ``raw``: the callback gets the serialised bytes (:mod:`fjm_control.core.cdr`); ValueError
    naming the parameter for an override rclpy cannot use."""
    qos = copy.copy(LOOP_READER_QOS)
    try:
        return node.create_subscription(msg_type, topic, callback, qos, qos_overriding_options=LOOP_OVERRIDES,
                                        raw=raw)
    except (InvalidParameterTypeException, InvalidQosOverridesError, RuntimeError) as exc:
        raise ValueError(f"qos_overrides.{topic}.subscription: {exc} (reliability: reliable or "
                         "best_effort; depth: an integer >= 1)") from None


PUBLISH_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
"""Samples and commands as published: compatible with :data:`LOOP_QOS`, with one second of
writer history at 1 kHz. A reliable keep-last writer drops samples a reader has not yet
acknowledged once its history is full, so a recorder stalled for 10 ms (depth 10) would lose
samples; with this depth it may stall for a second. Controllers still read only the newest."""

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Reference schedule: transient-local so a node started late still receives it; one message
holds the whole schedule, so a reader never sees half of it."""

SCHEDULE_READER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""The schedule as its readers take it: :data:`LATCHED_QOS` with ten messages kept, so that a
burst of malformed schedules from another participant (refused, the schedule in force kept)
cannot push the good one out of the reader before it is taken."""

RECORDER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=2000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
"""Loop topics as the ``recorder`` node reads them: reliable like their publishers, with a deep
reader history (2 s at 1 kHz) so a moment of delay in that process loses nothing."""

RUN_RECORDER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=5000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
"""Joint states as ``fjm run`` reads them in its own process: reliable, with 5 s of reader
history at 1 kHz, since that process also starts, polls and stops the nodes."""

LIVE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE,
)
"""Loop topics as the live view (``fjm_live``) reads them: best-effort, so no writer of the loop
ever waits for its acknowledgements or repairs a sample for it (a reliable writer's exit waits for
its reliable readers); 0.1 s of reader history at 1 kHz, beyond which a view that fell behind
loses the oldest."""

ROSOUT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""``/rosout`` as read by :class:`fjm_control.ros.first_call.HeardNodes`: compatible with rcl's
publisher (reliable, transient-local, 1000 deep), so records logged before the reader matched
still arrive (rcl keeps them 10 s)."""
