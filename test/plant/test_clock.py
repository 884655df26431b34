"""The plant's sample clock thread: grid deadlines, skipped (not bursted) late ticks, errors kept."""

from __future__ import annotations

import time

import pytest

from fjm_plant_sim.clock import SampleClock


def test_calls_on_a_fixed_grid_and_stops():
    stamps = []
    c = SampleClock(lambda: stamps.append(time.monotonic()), 0.005).start()
    time.sleep(0.3)
    c.stop()
    n = len(stamps)
    assert c.calls == n and not c.running
    assert 0.3 / 0.005 * 0.3 <= n + c.skipped <= 0.3 / 0.005 * 1.2, (n, c.skipped)
    time.sleep(0.05)
    assert len(stamps) == n


def test_a_late_call_skips_the_missed_deadlines_instead_of_bursting():
    stamps = []

    def fn():
        stamps.append(time.monotonic())
        if len(stamps) == 1:
            time.sleep(0.05)

    c = SampleClock(fn, 0.01).start()
    time.sleep(0.2)
    c.stop()
    assert c.skipped >= 3
    assert stamps[1] - stamps[0] >= 0.05
    assert stamps[2] - stamps[1] >= 0.005, "no burst after the late call"


def test_an_exception_stops_the_clock_and_is_kept():
    def boom():
        raise RuntimeError("device gone")

    c = SampleClock(boom, 0.001).start()
    time.sleep(0.05)
    assert not c.running and isinstance(c.error, RuntimeError)


@pytest.mark.parametrize("period", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_period_is_refused(period):
    with pytest.raises(ValueError, match="period"):
        SampleClock(lambda: None, period)
