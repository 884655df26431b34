"""The command delay each scheme tolerates (its delay margin), from the offline loop.

A live loop applies each command one sample after the sample it answers when
it arrives within the period, and ``1 + floor(latency / dt)`` samples after
when it arrives later. The offline loop with a constant ``delay`` of ``d``
samples is that loop with every command ``d`` samples old. The margin is the
largest ``d`` (in ms: ``d * dt``) such that the response at every delay from
one sample up to ``d`` stays within :data:`CRITERION` of the one-sample
response: a command latency below the margin keeps the response the paper's.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from fjm_control.core import schemes
from fjm_control.offline.closed_loop import simulate
from fjm_control.offline.evaluation import scheme_metrics


@dataclasses.dataclass(frozen=True)
class Criterion:
    """Tolerances against the one-sample-delay response of the same scheme.

    ``overshoot_pts`` (percentage points), ``max_deflection_deg`` (deg),
    ``settling_s`` (s, 5 % band); ``tail_decay``: the RMS deflection over the
    last second of the run must be at most this fraction of the second before
    (no sustained or growing oscillation), unless it is below
    ``tail_floor_deg`` (deg, a response at rest).
    """

    overshoot_pts: float = 2.0
    max_deflection_deg: float = 1.0
    settling_s: float = 0.1
    tail_decay: float = 0.5
    tail_floor_deg: float = 0.01

    def describe(self) -> str:
        return (f"overshoot within {self.overshoot_pts:g} pt, max |deflection| within "
                f"{self.max_deflection_deg:g} deg, settling within {self.settling_s:g} s of the one-sample "
                f"response, and the last second's RMS deflection at most {self.tail_decay:g} of the second "
                f"before (or below {self.tail_floor_deg:g} deg)")


CRITERION = Criterion()
"""The criterion ``fjm reproduce``, ``fjm run`` and the plant's latency warning use."""

MAX_DELAY_S = 0.03
"""The longest delay tried (s); a margin at this bound is reported as at least this."""


@dataclasses.dataclass(frozen=True)
class DelayMargin:
    """A scheme's margin: ``samples`` (delays up to this many samples pass), ``ms`` (= samples *
    dt), and per delay tried, ``rows`` of (delay in samples, metrics, tail ratio, passed)."""

    scheme: str
    dt: float
    samples: int
    rows: tuple[tuple[int, dict, float, bool], ...]

    @property
    def ms(self) -> float:
        return self.samples * self.dt * 1e3


def _tail_rms_deg(alpha: np.ndarray, n: int) -> tuple[float, float]:
    a = np.degrees(alpha)
    return float(np.sqrt(np.mean(a[-2 * n:-n] ** 2))), float(np.sqrt(np.mean(a[-n:] ** 2)))


def passes(m: dict, ref: dict, tail: tuple[float, float], c: Criterion = CRITERION) -> bool:
    """Whether metrics ``m`` and ``tail`` (RMS deflection in deg over the second before last and
    the last second) stay within ``c`` of the one-sample response's metrics ``ref``."""
    prev, last = tail
    values = (m["overshoot_pct"], m["max_abs_deflection_deg"], m["settling_time_s"])
    if not all(v is not None and math.isfinite(v) for v in values):
        return False
    return (abs(m["overshoot_pct"] - ref["overshoot_pct"]) <= c.overshoot_pts
            and abs(m["max_abs_deflection_deg"] - ref["max_abs_deflection_deg"]) <= c.max_deflection_deg
            and abs(m["settling_time_s"] - ref["settling_time_s"]) <= c.settling_s
            and (last <= c.tail_floor_deg or last <= c.tail_decay * prev))


def near(m: dict, ref: dict, c: Criterion = CRITERION) -> tuple[float, float, bool]:
    """A live run's metrics ``m`` against the one-sample response's ``ref``: overshoot (points)
    and max |deflection| (deg) of ``m`` minus ``ref``, and whether both are within ``c`` (a NaN
    is not)."""
    d_os = m["overshoot_pct"] - ref["overshoot_pct"]
    d_def = m["max_abs_deflection_deg"] - ref["max_abs_deflection_deg"]
    return d_os, d_def, abs(d_os) <= c.overshoot_pts and abs(d_def) <= c.max_deflection_deg


@functools.lru_cache(maxsize=16)
def delay_margin(scheme: str, dt: float = 1e-3, duration: float = 5.0) -> DelayMargin:
    """The delay margin of ``scheme`` at period ``dt`` (s), from ``duration`` s responses (>= 2 s)
    to the paper's step with the configurations the nodes run."""
    schemes.get(scheme)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
    if not (math.isfinite(duration) and duration >= 2.0):
        raise ValueError(f"duration must be >= 2 s, got {duration!r}")
    n = int(round(1.0 / dt))
    rows = []
    ref = None
    samples = 0
    for d in range(1, max(1, int(MAX_DELAY_S / dt)) + 1):
        run = simulate(scheme, dt=dt, duration=duration, delay=d)
        m = scheme_metrics(run.t, run.theta, run.alpha)
        tail = _tail_rms_deg(run.alpha, n)
        ref = m if ref is None else ref
        ok = passes(m, ref, tail)
        rows.append((d, m, tail[1] / tail[0] if tail[0] > 0 else math.nan, ok))
        if not ok:
            break
        samples = d
    return DelayMargin(scheme, dt, samples, tuple(rows))


def margins_ms(dt: float = 1e-3, names: tuple[str, ...] = schemes.PAPER) -> dict[str, float]:
    """The margins (ms) of the schemes ``names`` (the paper's) at period ``dt`` (s), computed."""
    return {s: delay_margin(s, dt).ms for s in names}


NC_LAGS = (1, 2, 5)
"""Samples by which the nc-FLC term may come after pd-FLC's under the mixer's ``primary`` policy."""


@functools.lru_cache(maxsize=4)
def nc_lag_effect(lags: tuple[int, ...] = NC_LAGS, dt: float = 1e-3,
                  duration: float = 5.0) -> tuple[tuple[int, float, float, bool], ...]:
    """PD-FLC-FLC at a one-sample command delay with the nc-FLC term held ``lag`` samples more
    (the mixer's ``primary`` policy when nc_flc answers late): per lag, the overshoot (points)
    and max |deflection| (deg) minus the one-sample response's, and whether :func:`near` holds."""
    scheme = schemes.find(schemes.CONTROLLERS, shaped=False).name
    ref = simulate(scheme, dt=dt, duration=duration, delay=1)
    base = scheme_metrics(ref.t, ref.theta, ref.alpha)
    out = []
    for lag in lags:
        run = simulate(scheme, dt=dt, duration=duration, delay=1, nc_lag=lag)
        out.append((lag, *near(scheme_metrics(run.t, run.theta, run.alpha), base)))
    return tuple(out)
