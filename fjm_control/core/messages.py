"""The wire format of the fjm topics, read: joint states by name, commands, references, schedules, stamps.

Duck-typed on the field names, which rclpy's message classes and the
``rosbags`` ones share; no message type is imported. Every reader refuses an
unusable message with :class:`BadMessage`, whose string is the kind (a counter
key, listed in docs/interfaces.md) of the first check that failed.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from fjm_control.core.reference import StepSchedule
from fjm_control.core.topics import JOINT_NAMES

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

HUB, DEFLECTION = JOINT_NAMES


class BadMessage(ValueError):
    """An incoming message that cannot be used; the string says why (a counter key)."""


def stamp_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` in integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def read_stamp(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` in ns; BadMessage("stamp invalid") if negative or nanosec >= 1e9."""
    if stamp.sec < 0 or stamp.nanosec >= 1_000_000_000:
        raise BadMessage("stamp invalid")
    return int(stamp_ns(stamp))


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


def _joint_indices(msg: Any) -> tuple[int, int, int]:
    names = msg.name
    if names.count(HUB) != 1 or names.count(DEFLECTION) != 1:
        raise BadMessage("joint names")
    n = len(names)
    if len(msg.position) != n or len(msg.velocity) != n:
        raise BadMessage("array lengths")
    return names.index(HUB), names.index(DEFLECTION), n


def _read_joints(msg: Any) -> tuple[tuple[float, float, float, float], int, int, int]:
    ih, idf, n = _joint_indices(msg)
    pos, vel = msg.position, msg.velocity
    _check_within((pos[ih], pos[idf]), MAX_ABS_ANGLE)
    _check_within((vel[ih], vel[idf]), MAX_ABS_RATE)
    return (float(pos[ih]), float(pos[idf]), float(vel[ih]), float(vel[idf])), ih, idf, n


def read_joint_state(msg: Any) -> tuple[float, float, float, float]:
    """(theta, alpha, theta_dot, alpha_dot) (rad, rad/s) from a plant sample, by joint name (any
    order, other joints ignored); BadMessage if unusable."""
    return _read_joints(msg)[0]


def read_joint_sample(msg: Any) -> tuple[float, float, float, float, float, float]:
    """(theta, alpha, theta_dot, alpha_dot, hub effort, deflection effort) (rad, rad/s, V) of a plant
    sample, by joint name; the efforts (the applied voltage, not checked) are NaN unless there is one
    per name. BadMessage as :func:`read_joint_state`."""
    state, ih, idf, n = _read_joints(msg)
    eff = msg.effort
    efforts = (float(eff[ih]), float(eff[idf])) if len(eff) == n else (math.nan, math.nan)
    return (*state, *efforts)


def read_command(msg: Any) -> float:
    """Voltage (V) of a hub command; BadMessage if unusable."""
    if list(msg.name) != [HUB] or len(msg.effort) != 1:
        raise BadMessage("command layout")
    v = msg.effort[0]
    _check_within((v,), MAX_ABS_VOLTAGE)
    return float(v)


def read_reference(msg: Any) -> float:
    """Hub reference (rad) of a per-sample reference message; BadMessage if unusable."""
    if list(msg.name) != [HUB] or len(msg.position) != 1:
        raise BadMessage("reference layout")
    v = msg.position[0]
    _check_within((v,), MAX_ABS_ANGLE)
    return float(v)


def schedule_data(schedule: StepSchedule) -> list[float]:
    """The schedule as ``[t_0, r_0, t_1, r_1, ...]`` (s, rad), the initial value at t = 0 first."""
    times = (0.0, *schedule.times) if not schedule.times or schedule.times[0] > 0.0 else schedule.times
    values = (schedule.initial, *schedule.values) if len(times) > len(schedule.times) else schedule.values
    return [v for pair in zip(times, values) for v in pair]


def read_schedule(msg: Any) -> StepSchedule:
    """A schedule from :func:`schedule_data` layout; BadMessage if unusable."""
    data = [float(v) for v in msg.data]
    if not data or len(data) % 2:
        raise BadMessage("schedule layout")
    try:
        schedule = StepSchedule(tuple(data[0::2]), tuple(data[1::2]))
    except ValueError:
        raise BadMessage("schedule values") from None
    if not all(abs(v) <= MAX_ABS_ANGLE for v in schedule.values):
        raise BadMessage("values out of range")
    return schedule
