"""Piecewise-constant reference schedules (the paper's 50 degree step, or a list of steps)."""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Sequence


@dataclass(frozen=True)
class StepSchedule:
    """``values[i]`` (rad) holds from ``times[i]`` (s) until the next time; ``initial`` before."""

    times: tuple[float, ...]
    values: tuple[float, ...]
    initial: float = 0.0

    def __post_init__(self) -> None:
        if len(self.times) != len(self.values):
            raise ValueError(
                f"step_times and step values need the same length, got {len(self.times)} and "
                f"{len(self.values)}"
            )
        for name, seq in (("step_times", self.times), ("step values", self.values)):
            if not all(math.isfinite(v) for v in seq):
                raise ValueError(f"{name} must be finite, got {list(seq)}")
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise ValueError(f"step_times must increase strictly, got {list(self.times)}")
        if not math.isfinite(self.initial):
            raise ValueError(f"initial reference must be finite, got {self.initial!r}")

    @classmethod
    def from_degrees(cls, times: Sequence[float], values_deg: Sequence[float],
                     offset: float = 0.0, initial_deg: float = 0.0) -> "StepSchedule":
        """Schedule from step times (s, shifted by ``offset``) and values in degrees."""
        return cls(tuple(float(t) + offset for t in times),
                   tuple(math.radians(v) for v in values_deg), math.radians(initial_deg))

    def __call__(self, t: float) -> float:
        i = bisect_right(self.times, t)
        return self.values[i - 1] if i else self.initial

    def shifted(self, offset: float) -> "StepSchedule":
        return StepSchedule(tuple(t + offset for t in self.times), self.values, self.initial)
