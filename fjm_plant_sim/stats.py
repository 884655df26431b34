"""The simulator's loop statistics, free of ROS: counts, command latency and period jitter."""

from __future__ import annotations

import pathlib
import threading
from typing import Any
from collections import deque

import numpy as np

from fjm_control.core.defaults import LATENCY_WARNING_S, MAX_COMMAND_AGE_S
from fjm_control.core.params import spec

STATS_WINDOW = 600_000
"""Latency and jitter are reported over the last this many samples (10 min at 1 kHz), so a
long run on hardware keeps bounded memory."""


GAP_S = 0.02
"""s: tick intervals and intervals between command arrivals longer than this are listed in
``stats_file`` (``tick_gaps``, ``command_gaps``): the loop or the command stream stopped, 20
periods at 1 kHz."""
GAP_LOG = 100_000
"""The command gaps kept (the newest)."""


LATENCY_WARNING = LATENCY_WARNING_S
"""s: the default threshold of the latency warning of ``plant_sim`` and ``fjm_driver``
(:data:`fjm_control.core.defaults.LATENCY_WARNING_S`); ``fjm run`` sets half its own scheme's margin."""


def latency_warning_spec() -> Any:
    """The ``latency_warning`` parameter (s) of ``plant_sim`` and ``fjm_driver``."""
    return spec(LATENCY_WARNING, 0.0, 10.0, unit="s", read_only=True,
                doc="warn (throttled) when a command arrives later than this after its sample; "
                    "0 = never. Default: half the smallest delay margin of the paper's schemes at "
                    "1 kHz (fjm reproduce)")


MAX_COMMAND_AGE = MAX_COMMAND_AGE_S
"""s: the default ``max_command_age`` of ``plant_sim`` and ``fjm_driver``
(:data:`fjm_control.core.defaults.MAX_COMMAND_AGE_S`)."""

STALE = "stale answer"
"""The bad-input kind of a command dropped by ``max_command_age``."""


def max_command_age_spec() -> Any:
    """The ``max_command_age`` parameter (s) of ``plant_sim`` and ``fjm_driver``."""
    return spec(MAX_COMMAND_AGE, 0.0, 10.0, unit="s", read_only=True,
                doc="drop (and count as bad input) a command that arrives more than this after the "
                    "sample it answers was published: a stale answer is never applied; 0 = off. "
                    "Default: below the smallest delay margin of the paper's schemes at 1 kHz")


def series_file(stats_file: str) -> str:
    """Where a node with ``stats_file`` (JSON) writes :meth:`LoopStats.series` at exit: beside
    it, ``<name>_series.npz``."""
    path = pathlib.Path(stats_file)
    return str(path.with_name(path.stem + "_series.npz"))


def write_series(stats_file: str, stats: "LoopStats") -> None:
    """:meth:`LoopStats.series` of ``stats`` into :func:`series_file` of ``stats_file``."""
    np.savez(series_file(stats_file), **stats.series())


class SentSamples:
    """When each of the last ``keep`` samples was sent, so a command's latency can be measured
    (s, ``time.monotonic``), how many answers came later than ``warn_above`` (s; 0 = never),
    and whether an answer is stale: later than ``max_age`` (s; 0 = never).

    Samples are sent by the sample loop and answered on the executor thread: the sent times
    and the newest stamp are kept under one lock.
    """

    def __init__(self, warn_above: float = 0.0, keep: int = 256, max_age: float = 0.0) -> None:
        self.warn_above = warn_above
        self.max_age = max_age
        self.keep = keep
        self.over = 0
        self._lock = threading.Lock()
        self._sent: dict[int, float] = {}
        self._newest_ns: int | None = None

    def published(self, ns: int, now: float) -> None:
        """The sample stamped ``ns`` (ns) was sent at ``now`` (s)."""
        with self._lock:
            self._sent[ns] = now
            if len(self._sent) > self.keep:
                del self._sent[next(iter(self._sent))]
            self._newest_ns = ns

    def newest_ns(self) -> int | None:
        """The stamp (ns) of the newest sample published, None before the first."""
        with self._lock:
            return self._newest_ns

    def answered(self, ns: int, now: float) -> float | None:
        """The latency (s) of a command answering the sample stamped ``ns`` that arrived at ``now``
        (s); None for a sample not sent or already answered."""
        with self._lock:
            sent = self._sent.pop(ns, None)
        if sent is None:
            return None
        latency = now - sent
        if 0.0 < self.warn_above < latency:
            self.over += 1
        return latency

    def stale(self, ns: int, latency: float | None) -> str | None:
        """Why a command answering the sample stamped ``ns`` (ns) with ``latency`` (s, None: that
        sample's send time is not known) is too old to apply, or None. Without a latency, the
        stamp judges: older than the newest sample by more than ``max_age``."""
        if not self.max_age > 0.0:
            return None
        if latency is None:
            newest = self.newest_ns()
            if newest is None or (newest - ns) * 1e-9 <= self.max_age:
                return None
            return (f"answers a sample stamped {(newest - ns) * 1e-6:.1f} ms before the newest "
                    f"(max_command_age {self.max_age * 1e3:g} ms)")
        if latency <= self.max_age:
            return None
        return f"arrived {latency * 1e3:.1f} ms after its sample (max_command_age {self.max_age * 1e3:g} ms)"

    def late(self, latency: float | None) -> bool:
        """Whether ``latency`` (s) passes the warning threshold."""
        return latency is not None and 0.0 < self.warn_above < latency

    def message(self, latency: float) -> str:
        """The warning for a command ``latency`` (s) past the threshold."""
        return (f"command latency {latency * 1e3:.1f} ms passes {self.warn_above * 1e3:g} ms (half the "
                f"scheme's delay margin): the loop is near the delay its controllers tolerate "
                f"({self.over} such commands so far)")


class LoopStats:
    """What ``plant_sim`` counts and times, on the clock of ``time.monotonic`` (s).

    ``sent`` (:class:`SentSamples`) times the answers; ``counts``: ``samples`` published (re-sends included), ``stale_in_control``
    (periods at 0 V by the watchdog while commands flow), ``late`` (the
    applied command answered an older sample than the one before),
    ``lockstep_timeouts``.
    """

    def __init__(self, dt: float, warn_above: float = 0.0, max_age: float = 0.0) -> None:
        self.dt = dt
        self.counts = {"samples": 0, "stale_in_control": 0, "late": 0, "lockstep_timeouts": 0,
                       "skipped_periods": 0}
        self.latency_s: deque[float] = deque(maxlen=STATS_WINDOW)
        self.latency_stamp_ns: deque[int] = deque(maxlen=STATS_WINDOW)
        self.tick_s: deque[float] = deque(maxlen=STATS_WINDOW + 1)
        self.tick_stamp_ns: deque[int] = deque(maxlen=STATS_WINDOW + 1)
        self.sent = SentSamples(warn_above, max_age=max_age)
        self.command_gaps: deque[list[float]] = deque(maxlen=GAP_LOG)
        self._stale_pending = 0
        self._had_command = False
        self._arrived: float | None = None

    def published(self, ns: int, now: float) -> None:
        """The sample stamped ``ns`` (ns) was sent at ``now`` (s)."""
        self.sent.published(ns, now)

    def newest_ns(self) -> int | None:
        """The stamp (ns) of the newest sample published, None before the first."""
        return self.sent.newest_ns()

    def answered(self, ns: int, now: float) -> float | None:
        """A command answering the sample stamped ``ns`` arrived at ``now`` (s): its latency (s),
        kept with the stamp for :meth:`timing` and :meth:`series` (None: not a sample sent and
        unanswered). An arrival more than
        :data:`GAP_S` after the one before adds ``[now, interval]`` (s) to :attr:`command_gaps`,
        whether the command is then applied or not (a stale answer still shows the stream flows)."""
        if self._arrived is not None and now - self._arrived > GAP_S:
            self.command_gaps.append([now, now - self._arrived])
        self._arrived = now
        latency = self.sent.answered(ns, now)
        if latency is not None:
            self.latency_s.append(latency)
            self.latency_stamp_ns.append(ns)
        return latency

    def series(self) -> dict[str, np.ndarray]:
        """What :meth:`timing` is computed from, per sample: ``stamp_ns`` of each sample answered
        and its ``latency_s``; ``tick_stamp_ns`` of each tick's sample and its ``tick_s``
        (``time.monotonic``)."""
        return {"stamp_ns": np.asarray(self.latency_stamp_ns, dtype=np.int64).reshape(-1),
                "latency_s": np.asarray(self.latency_s, dtype=float).reshape(-1),
                "tick_stamp_ns": np.asarray(self.tick_stamp_ns, dtype=np.int64).reshape(-1),
                "tick_s": np.asarray(self.tick_s, dtype=float).reshape(-1)}

    def ticked(self, now: float, ns: int) -> None:
        """A real-time tick began at ``now`` (s); it publishes the sample stamped ``ns``."""
        self.tick_s.append(now)
        self.tick_stamp_ns.append(ns)

    def decided(self, applied_ns: int | None, expected_ns: int) -> None:
        """A real-time decision applied the command answering ``applied_ns`` (None: 0 V by the
        watchdog); on time, it answers ``expected_ns``."""
        c = self.counts
        if applied_ns is not None:
            if applied_ns != expected_ns:
                c["late"] += 1
            self._had_command = True
            c["stale_in_control"] += self._stale_pending
            self._stale_pending = 0
        else:
            self._stale_pending += self._had_command

    def tick_gaps(self, above: float = GAP_S) -> list[list[float]]:
        """Tick intervals longer than ``above`` (s), each ``[end, interval]`` (s): the start of the
        tick that ended it and the interval."""
        if len(self.tick_s) < 2:
            return []
        ticks = np.asarray(self.tick_s)
        gaps = np.diff(ticks)
        return [[float(ticks[i + 1]), float(gaps[i])] for i in np.flatnonzero(gaps > above)]

    def timing(self) -> dict:
        """``rate_hz`` and ``jitter_us`` (|tick interval - period|) over the ticks, ``latency_us``
        (sample published -> its command received); each present only once measured."""
        out: dict = {}
        if len(self.tick_s) > 2:
            ticks = np.asarray(self.tick_s)
            out["rate_hz"] = float((len(ticks) - 1) / (ticks[-1] - ticks[0]))
            out["jitter_us"] = percentiles(jitter_us(ticks, self.dt))
        if self.latency_s:
            out["latency_us"] = percentiles(np.asarray(self.latency_s) * 1e6)
        return out


def percentiles(v: np.ndarray) -> dict[str, float]:
    """``{"p50", "p99", "max"}`` of the non-empty ``v``."""
    v = np.asarray(v, dtype=float)
    return {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)), "max": float(v.max())}


def jitter_us(ticks_s: np.ndarray, period_s: float) -> np.ndarray:
    """|tick interval - period| in µs of the monotonic tick times ``ticks_s`` (s)."""
    return np.abs(np.diff(np.asarray(ticks_s, dtype=float)) - period_s) * 1e6
