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


def schedule_steps(schedule: StepSchedule, stamp_ns: NDArray[np.int64]) -> list[Step]:
    """The changes of ``schedule`` that fall inside the samples stamped ``stamp_ns`` (increasing).

    A step starts at the first sample whose stamp, in float seconds as the nodes evaluate the
    schedule (``stamp_ns * 1e-9``), has reached the step time (one before the first sample
    counts when at most 1 us before it); its window ends at the next step (or after the last
    sample)."""
    secs = stamp_ns * 1e-9
    before = (schedule.initial, *schedule.values)
    changes = []
    for k in change_indices(schedule.values, initial=schedule.initial).tolist():
        t = schedule.times[k]
        i = int(np.searchsorted(secs, t, side="left"))
        if i < len(stamp_ns) and (i > 0 or secs[0] - t <= 1e-6):
            changes.append((int(stamp_ns[i]), before[k], schedule.values[k]))
    ends = [ns for ns, _, _ in changes[1:]] + ([int(stamp_ns[-1]) + 1] if changes else [])
    return [Step(ns, a, b, end) for (ns, a, b), end in zip(changes, ends)]


def first_step_time(schedule: StepSchedule) -> float:
    """Where ``fjm run``'s record starts (s): the schedule's first change or first time after 0,
    else its first time (0 without any)."""
    changes = set(change_indices(schedule.values, initial=schedule.initial).tolist())
    for k, t in enumerate(schedule.times):
        if k in changes or t > 0.0:
            return t
    return schedule.times[0] if schedule.times else 0.0
