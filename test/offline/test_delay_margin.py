"""The delay margin: the criterion on metrics, and each scheme's margin from the offline loop."""

from __future__ import annotations

import math

import pytest

from fjm_control.core.schemes import PAPER as SCHEMES
from fjm_control.offline.delay_margin import (CRITERION, Criterion, delay_margin, margins_ms, nc_lag_effect, near,
                                              passes)
from fjm_plant_sim.stats import LATENCY_WARNING

REF = {"overshoot_pct": 1.0, "max_abs_deflection_deg": 14.0, "settling_time_s": 0.5}


def test_the_criterion_holds_each_tolerance_and_the_tail():
    assert passes(REF, REF, (0.2, 0.05))
    assert passes({**REF, "overshoot_pct": 2.9}, REF, (0.2, 0.05))
    assert not passes({**REF, "overshoot_pct": 3.1}, REF, (0.2, 0.05))
    assert not passes({**REF, "max_abs_deflection_deg": 15.1}, REF, (0.2, 0.05))
    assert not passes({**REF, "settling_time_s": 0.61}, REF, (0.2, 0.05))
    assert not passes(REF, REF, (0.2, 0.11)), "a tail that does not halve in a second"
    assert passes(REF, REF, (0.001, 0.009)), "a response at rest"
    assert not passes({**REF, "settling_time_s": math.nan}, REF, (0.2, 0.05))
    assert not passes({**REF, "settling_time_s": None}, REF, (0.2, 0.05))
    assert "overshoot within 2 pt" in CRITERION.describe()
    assert not passes({**REF, "overshoot_pct": 1.6}, REF, (0.2, 0.05), Criterion(overshoot_pts=0.5))


@pytest.mark.parametrize("scheme", SCHEMES)
def test_each_delay_up_to_the_margin_passes_and_the_next_fails(scheme):
    m = delay_margin(scheme)
    assert m.samples >= 2, "the one-sample loop must tolerate at least one more sample"
    assert [d for d, *_ in m.rows] == list(range(1, m.samples + 2))
    assert all(ok for *_, ok in m.rows[:-1]) and not m.rows[-1][3]
    assert m.ms == pytest.approx(m.samples * 1.0)


@pytest.mark.slow
def test_margins_at_500_hz_are_whole_periods_and_the_default_warning_is_half_the_smallest():
    ms = margins_ms(2e-3)
    assert set(ms) == set(SCHEMES) and all(v % 2.0 == 0.0 for v in ms.values())
    assert LATENCY_WARNING == min(margins_ms().values()) / 2e3


@pytest.mark.parametrize("kw, match", [(dict(scheme="nope"), "unknown scheme"), (dict(dt=0.0), "dt"),
                                       (dict(duration=1.0), "duration")])
def test_bad_arguments_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        delay_margin(**({"scheme": "pd_flc"} | kw))


def test_an_nc_term_held_a_few_samples_stays_near_the_one_sample_response():
    """The mixer's ``primary`` policy holds a late nc-FLC answer: by the offline loop that costs
    the response less than the criterion's tolerances, up to five samples, so the mixer need not
    wait for it (each row is :func:`near` of the lagged run against the one-sample run)."""
    from fjm_control.offline.closed_loop import simulate
    from fjm_control.offline.evaluation import scheme_metrics

    rows = nc_lag_effect()
    ref = simulate("pd_flc_flc", delay=1)
    lagged = simulate("pd_flc_flc", delay=1, nc_lag=rows[0][0])
    assert rows[0][1:] == near(scheme_metrics(lagged.t, lagged.theta, lagged.alpha),
                               scheme_metrics(ref.t, ref.theta, ref.alpha))
    assert all(ok for *_, ok in rows), rows
    assert 0.0 < abs(rows[0][1]) < abs(rows[-1][1]), "the effect grows with the lag"


@pytest.mark.slow
def test_every_records_delay_margin_is_the_computed_one():
    """``fjm run`` and the launch files read the margin from the record; ``fjm margins --check``
    computes it again (the stall graph's record included)."""
    from fjm_control.bench import stalls
    from fjm_control.tools.margins import main, margins

    from fjm_control.core import schemes

    schemes.register(stalls.RECORD)
    try:
        got = margins((*SCHEMES, stalls.SCHEME))
        assert {n: m["record_ms"] for n, m in got.items()} == {n: m["computed_ms"] for n, m in got.items()}
        assert main(["--check"]) == 0
    finally:
        schemes.unregister(stalls.SCHEME)
