"""Steps of a reference: where its value changes, in a schedule or in recorded samples."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fjm_control.core.reference import StepSchedule
from fjm_control.offline.numbers import finite_array


@dataclasses.dataclass(frozen=True)
class Step:
    """One step of the reference inside the record: stamp (ns), from and to (rad), window end (ns)."""

    stamp_ns: int
    initial: float
    final: float
    end_ns: int


def change_indices(values: ArrayLike, *, initial: float | None = None, tol: float = 0.0) -> NDArray[np.intp]:
    """Indices at which ``values`` (rad) differ from the value before by more than ``tol`` (rad);
    the first value is compared with ``initial``, or never without it."""
    v = np.asarray(values, dtype=float)
    if initial is None:
        return np.flatnonzero(np.abs(np.diff(v)) > tol) + 1
    return np.flatnonzero(np.abs(v - np.concatenate(([initial], v[:-1]))) > tol)


def step_times(t: ArrayLike, reference: ArrayLike, *, tol: float = 1e-9) -> NDArray[np.float64]:
    """Times (s) of the samples at which ``reference`` (rad) changes by more than ``tol``."""
    tt = finite_array("t", t, None)
    rf = finite_array("reference", reference, tt.size)
    return tt[change_indices(rf, tol=tol)]


def schedule_steps(schedule: StepSchedule, stamp_ns: NDArray[np.int64],
                   control_end_ns: int | None = None) -> list[Step]:
    """The changes of ``schedule`` that fall inside the samples stamped ``stamp_ns`` (increasing):
    the one definition of a step and its window that ``fjm run``, ``fjm report`` and
    ``fjm identify`` share.

    A step starts at the first sample whose stamp, in float seconds as the nodes evaluate the
    schedule (``stamp_ns * 1e-9``), has reached the step time (one before the first sample
    counts when at most 1 us before it); its window (``stamp_ns <= stamp < end_ns``) ends at the
    next step or where control ends (``control_end_ns``, exclusive; None: after the last sample),
    whichever is first: what follows is the plant coasting at 0 V, not the response."""
    secs = stamp_ns * 1e-9
    before = (schedule.initial, *schedule.values)
    changes = []
    for k in change_indices(schedule.values, initial=schedule.initial).tolist():
        t = schedule.times[k]
        i = int(np.searchsorted(secs, t, side="left"))
        if i < len(stamp_ns) and (i > 0 or secs[0] - t <= 1e-6):
            changes.append((int(stamp_ns[i]), before[k], schedule.values[k]))
    last = int(stamp_ns[-1]) + 1 if len(stamp_ns) else 0
    stop = last if control_end_ns is None else min(last, int(control_end_ns))
    ends = [min(ns, stop) for ns, _, _ in changes[1:]] + ([stop] if changes else [])
    return [Step(ns, a, b, end) for (ns, a, b), end in zip(changes, ends) if ns < stop]


def control_end(first_step_ns: int, duration_s: float) -> int:
    """Where ``fjm run``'s control ends (ns, exclusive): ``duration_s`` after the first step's sample,
    that sample included."""
    return int(first_step_ns) + int(round(duration_s * 1e9)) + 1


def first_step_time(schedule: StepSchedule) -> float:
    """Where ``fjm run``'s record starts (s): the schedule's first change or first time after 0,
    else its first time (0 without any)."""
    changes = set(change_indices(schedule.values, initial=schedule.initial).tolist())
    for k, t in enumerate(schedule.times):
        if k in changes or t > 0.0:
            return t
    return schedule.times[0] if schedule.times else 0.0
