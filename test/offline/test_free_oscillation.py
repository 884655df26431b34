"""Numeric tests for fjm_control.offline.free_oscillation: the mode of a free decay, and of
closed-loop recordings against the model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fjm_control.core.reference import StepSchedule
from fjm_control.offline.free_oscillation import HUB_HELD_RATIO, identify_mode, identify_steps, MIN_CYCLES, SKIP_S

from identify_cases import damped, recorded


# --- synthetic free decay ---------------------------------------------------------------------

@pytest.mark.parametrize("zeta", [0.0, 0.03, 0.15])
def test_synthetic_damped_sinusoid(zeta: float) -> None:
    wn = 20.0
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 6.0, 1e-3)
    y = damped(t, wn, zeta) + 0.002 * rng.standard_normal(t.size)
    e = identify_mode(t, y, t_start=0.0)
    assert e.wn == pytest.approx(wn, rel=1e-3)
    assert e.zeta == pytest.approx(zeta, abs=1e-3)
    assert abs(e.wn - wn) <= 3.0 * e.wn_std
    assert abs(e.zeta - zeta) <= 3.0 * e.zeta_std
    assert e.wn_std < 0.005 * wn and e.zeta_std < 0.005
    assert e.log_decrement.wn == pytest.approx(wn, rel=5e-3)
    assert e.log_decrement.zeta == pytest.approx(zeta, abs=5e-3)
    assert 2.0 * math.pi * e.f_psd_hz == pytest.approx(wn * math.sqrt(1 - zeta**2), rel=5e-3)
    assert e.noise_std == pytest.approx(0.002, rel=0.1)
    assert e.cycles >= MIN_CYCLES
    assert e.fit_r2 > 0.99
    assert len(e.sub_windows) == 2


def test_sigma_covers_truth_over_seeds() -> None:
    """Over 20 noise realisations the stated 1-sigma covers the truth at least 2/3 of the time."""
    wn, zeta = 15.0, 0.02
    t = np.arange(0.0, 5.0, 1e-3)
    cover_w = cover_z = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        e = identify_mode(t, damped(t, wn, zeta) + 0.01 * rng.standard_normal(t.size),
                            t_start=0.0)
        cover_w += abs(e.wn - wn) <= e.wn_std
        cover_z += abs(e.zeta - zeta) <= e.zeta_std
    assert cover_w >= 14 and cover_z >= 14


def test_window_after_largest_deflection_without_reference() -> None:
    t = np.arange(0.0, 6.0, 1e-3)
    y = np.where(t < 1.0, 0.0, damped(np.clip(t - 1.0, 0.0, None), 20.0, 0.05, phase=0.0))
    e = identify_mode(t, y)
    assert e.t_step == pytest.approx(1.0, abs=2e-3)
    assert e.t_start == pytest.approx(1.0 + SKIP_S, abs=2e-3)
    assert e.wn == pytest.approx(20.0, rel=1e-4)
    assert e.zeta == pytest.approx(0.05, abs=1e-4)


def test_jittered_time_is_resampled() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 5.0, 1e-3) + rng.uniform(-2e-4, 2e-4, 5000)
    e = identify_mode(t, damped(t, 20.0, 0.04), t_start=0.0)
    assert any("resampled" in n for n in e.notes)
    assert e.wn == pytest.approx(20.0, rel=1e-3)
    assert e.zeta == pytest.approx(0.04, abs=1e-3)


# --- bad recordings ------------------------------------------------------------------------------

def test_identify_refuses_bad_input() -> None:
    t = np.arange(0.0, 5.0, 1e-3)
    y = damped(t, 20.0, 0.05)
    with pytest.raises(ValueError, match="same length"):
        identify_mode(t, y[:-1])
    with pytest.raises(ValueError, match="same length"):
        identify_mode(t, y, theta=y[:10])
    bad = y.copy()
    bad[100] = math.nan
    with pytest.raises(ValueError, match="alpha must be finite.*index 100"):
        identify_mode(t, bad)
    with pytest.raises(ValueError, match="too short"):
        identify_mode(t[:20], y[:20])
    with pytest.raises(ValueError, match="too short"):
        identify_mode(t, y, t_start=4.9)
    with pytest.raises(ValueError, match="strictly increasing"):
        identify_mode(t[::-1], y)
    with pytest.raises(ValueError, match="after t_start"):
        identify_mode(t, y, t_start=2.0, t_end=1.0)
    with pytest.raises(ValueError, match="1-D"):
        identify_mode(t, np.column_stack([y, y]))
    noise = np.random.default_rng(0).standard_normal(t.size)
    with pytest.raises(ValueError, match="no oscillation"):
        identify_mode(t, noise, t_start=0.0)
    with pytest.raises(ValueError, match="no oscillation"):
        identify_mode(t, np.full(t.size, 0.3), t_start=0.0)
    with pytest.raises(ValueError, match="no step gave an estimate"):
        identify_steps(t, noise, np.where(t < 1.0, 0.0, 0.5))


# --- closed-loop recordings vs the model --------------------------------------------------------

@pytest.mark.parametrize("prof", ["paper", "srv02"])
def test_identified_mode_matches_model(prof: str, estimates, models) -> None:
    """Measured: paper wn -0.12 %, zeta +0.0025; srv02 wn -0.70 %, zeta +0.0023."""
    e, m = estimates[prof], models[prof]
    assert abs(e.wn - m.wn) / m.wn < 0.03
    assert abs(e.zeta - m.zeta) < 0.02
    assert e.f_psd_hz == pytest.approx(e.f_hz, rel=0.01)
    assert e.t_start >= e.t_step + SKIP_S
    assert e.cycles > 8


def test_srv02_recording_shows_the_hub_held(estimates) -> None:
    assert estimates["srv02"].hub_ratio < HUB_HELD_RATIO
    assert estimates["paper"].hub_ratio > HUB_HELD_RATIO


@pytest.mark.parametrize("prof", ["paper", "srv02"])
def test_two_steps_identified_per_step(prof: str, models) -> None:
    ref = StepSchedule.from_degrees([0.0, 4.0], [50.0, 20.0])
    t, al, th, r = recorded(prof, 8.0, reference=ref)
    est = identify_steps(t, al, r, theta=th)
    assert [e.t_step for e in est] == pytest.approx([0.0, 4.0], abs=1e-9)
    assert est[0].t_end < 4.0 <= est[1].t_start
    m = models[prof]
    for e in est:
        assert abs(e.wn - m.wn) / m.wn < 0.03
        assert abs(e.zeta - m.zeta) < 0.02
    last = identify_mode(t, al, theta=th, reference=r)
    assert last.t_step == pytest.approx(4.0) and last.wn == pytest.approx(est[1].wn)
    first = identify_mode(t, al, theta=th, reference=r, t_end=3.999)
    assert first.wn == pytest.approx(est[0].wn)
