"""A sample clock on its own thread: ``fn()`` at absolute deadlines on the monotonic clock.

The executor thread of a node is busy with callbacks when a timer falls due,
so an rclpy timer fires late by whatever callback is running. This thread
only sleeps to the next deadline (``time.sleep`` is ``clock_nanosleep`` on
Linux; under SCHED_FIFO the kernel's timer slack is zero) and calls ``fn``.
Deadlines stay on the grid ``start + k * period``: a deadline missed by a
whole period is skipped and counted in :attr:`skipped`, never made up in a
burst (a burst of samples would reach the controllers faster than they can
answer).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable


class SampleClock:
    """Calls ``fn()`` every ``period_s`` seconds from a daemon thread until :meth:`stop`."""

    def __init__(self, fn: Callable[[], None], period_s: float, name: str = "fjm-sample-clock") -> None:
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period must be finite and > 0 s, got {period_s!r}")
        self.fn = fn
        self.period = float(period_s)
        self.skipped = 0
        self.calls = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> "SampleClock":
        self._thread.start()
        return self

    def stop(self, timeout: float = 1.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        period = self.period
        start = time.monotonic()
        k = 1
        while not self._stop.is_set():
            deadline = start + k * period
            delay = deadline - time.monotonic()
            if delay > 0.0:
                time.sleep(delay)
            if self._stop.is_set():
                return
            try:
                self.fn()
            except BaseException as exc:
                self.error = exc
                return
            self.calls += 1
            late = time.monotonic() - (start + k * period)
            missed = int(late // period) if late > period else 0
            self.skipped += missed
            k += 1 + missed
