"""Numeric tests for fjm_control.offline.identify: mode identification, model mode, shaper ranking,
parameter file."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from fjm_control.offline import identify as I
from fjm_control.core.shapers import ShaperConfig
from fjm_control.offline.closed_loop import simulate
from fjm_control.core.params import specs
from fjm_control.core.reference import StepSchedule
from fjm_control.core.shapers import SHAPERS
from fjm_plant_sim.model import profile

ENCODER_Q = 2.0 * math.pi / 4096
"""srv02 publishes 4096-count encoder angles; Run.x is the true state, so quantise it."""
RESIDUAL_FROM_S = 2.0
"""Residual vibration is alpha's rms from here on: after the longest shaper (ZVDDD, 0.68 s)."""


def damped(t: np.ndarray, wn: float, zeta: float, amp: float = 0.2, phase: float = 0.3,
           offset: float = 0.05) -> np.ndarray:
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    return amp * np.exp(-zeta * wn * t) * np.cos(wd * t + phase) + offset


def recorded(prof: str, duration: float, reference=None, scheme: str = "pd_flc",
             shaper: ShaperConfig | None = None):
    """(t, alpha, theta, reference) as the plant publishes them."""
    run = simulate(scheme, prof=prof, duration=duration, reference=reference, shaper=shaper)
    al, th = run.alpha, run.theta
    if prof == "srv02":
        al = ENCODER_Q * np.round(al / ENCODER_Q)
        th = ENCODER_Q * np.round(th / ENCODER_Q)
    return run.t, al, th, run.reference


def residual_rms(prof: str, shaper: ShaperConfig | None) -> float:
    scheme = "pd_flc_is" if shaper is not None else "pd_flc"
    run = simulate(scheme, prof=prof, duration=6.0, shaper=shaper)
    late = run.t >= RESIDUAL_FROM_S
    return float(np.sqrt(np.mean(run.alpha[late] ** 2)))


@pytest.fixture(scope="module")
def models() -> dict[str, I.ModelMode]:
    return {p: I.model_mode(p) for p in ("paper", "srv02")}


@pytest.fixture(scope="module")
def estimates() -> dict[str, I.ModeEstimate]:
    out = {}
    for prof, dur in (("paper", 5.0), ("srv02", 8.0)):
        t, al, th, ref = recorded(prof, dur)
        out[prof] = I.identify_mode(t, al, theta=th, reference=ref)
    return out


# --- synthetic free decay ---------------------------------------------------------------------

@pytest.mark.parametrize("zeta", [0.0, 0.03, 0.15])
def test_synthetic_damped_sinusoid(zeta: float) -> None:
    wn = 20.0
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 6.0, 1e-3)
    y = damped(t, wn, zeta) + 0.002 * rng.standard_normal(t.size)
    e = I.identify_mode(t, y, t_start=0.0)
    assert e.wn == pytest.approx(wn, rel=1e-3)
    assert e.zeta == pytest.approx(zeta, abs=1e-3)
    assert abs(e.wn - wn) <= 3.0 * e.wn_std
    assert abs(e.zeta - zeta) <= 3.0 * e.zeta_std
    assert e.wn_std < 0.005 * wn and e.zeta_std < 0.005
    assert e.log_decrement.wn == pytest.approx(wn, rel=5e-3)
    assert e.log_decrement.zeta == pytest.approx(zeta, abs=5e-3)
    assert 2.0 * math.pi * e.f_psd_hz == pytest.approx(wn * math.sqrt(1 - zeta**2), rel=5e-3)
    assert e.noise_std == pytest.approx(0.002, rel=0.1)
    assert e.cycles >= I.MIN_CYCLES
    assert e.fit_r2 > 0.99
    assert len(e.sub_windows) == 2


def test_sigma_covers_truth_over_seeds() -> None:
    """Over 20 noise realisations the stated 1-sigma covers the truth at least 2/3 of the time."""
    wn, zeta = 15.0, 0.02
    t = np.arange(0.0, 5.0, 1e-3)
    cover_w = cover_z = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        e = I.identify_mode(t, damped(t, wn, zeta) + 0.01 * rng.standard_normal(t.size),
                            t_start=0.0)
        cover_w += abs(e.wn - wn) <= e.wn_std
        cover_z += abs(e.zeta - zeta) <= e.zeta_std
    assert cover_w >= 14 and cover_z >= 14


def test_window_after_largest_deflection_without_reference() -> None:
    t = np.arange(0.0, 6.0, 1e-3)
    y = np.where(t < 1.0, 0.0, damped(np.clip(t - 1.0, 0.0, None), 20.0, 0.05, phase=0.0))
    e = I.identify_mode(t, y)
    assert e.t_step == pytest.approx(1.0, abs=2e-3)
    assert e.t_start == pytest.approx(1.0 + I.SKIP_S, abs=2e-3)
    assert e.wn == pytest.approx(20.0, rel=1e-4)
    assert e.zeta == pytest.approx(0.05, abs=1e-4)


def test_jittered_time_is_resampled() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 5.0, 1e-3) + rng.uniform(-2e-4, 2e-4, 5000)
    e = I.identify_mode(t, damped(t, 20.0, 0.04), t_start=0.0)
    assert any("resampled" in n for n in e.notes)
    assert e.wn == pytest.approx(20.0, rel=1e-3)
    assert e.zeta == pytest.approx(0.04, abs=1e-3)


# --- the model's value ------------------------------------------------------------------------

def test_model_mode_paper_is_small_signal(models: dict[str, I.ModelMode]) -> None:
    m = models["paper"]
    assert m.case == "small_signal"
    assert "(self-similar" in m.how
    assert m.wn == pytest.approx(18.6476, rel=1e-4)
    assert m.zeta == pytest.approx(0.06670, abs=1e-4)
    assert m.period_s == pytest.approx(2.0 * math.pi / (m.wn * math.sqrt(1 - m.zeta**2)))
    wn0, z0 = profile("paper").params.deflection_mode()
    assert (m.open_loop_wn, m.open_loop_zeta) == (wn0, z0)
    assert wn0 / (2.0 * math.pi) == pytest.approx(4.60, abs=0.01)


def test_model_mode_srv02_is_hub_held(models: dict[str, I.ModelMode]) -> None:
    m = models["srv02"]
    p = profile("srv02").params
    assert m.case == "hub_held"
    assert "unstable" in m.how and "holds the hub" in m.how
    assert m.wn == pytest.approx(math.sqrt(p.Kstiff / p.Jarm), rel=1e-12)
    assert m.zeta == 0.0
    assert m.open_loop_wn / (2.0 * math.pi) == pytest.approx(3.86, abs=0.01)


def test_model_mode_refuses_unbounded_or_unheld_loops() -> None:
    no_limit = dataclasses.replace(profile("srv02"), voltage_limit=None)
    with pytest.raises(ValueError, match="no voltage limit"):
        I.model_mode(no_limit)
    from fjm_control.core.calibrated import NC_FLC_CALIBRATED
    with pytest.raises(ValueError, match="does not hold the hub"):
        I.model_mode("srv02", "pd_flc_flc", nc=NC_FLC_CALIBRATED)
    with pytest.raises(ValueError, match="unknown scheme"):
        I.model_mode("paper", "pid")
    with pytest.raises(ValueError, match="delay"):
        I.model_mode("paper", delay=-1)


# --- closed-loop recordings vs the model --------------------------------------------------------

@pytest.mark.parametrize("prof", ["paper", "srv02"])
def test_identified_mode_matches_model(prof: str, estimates, models) -> None:
    """Measured: paper wn -0.12 %, zeta +0.0025; srv02 wn -0.70 %, zeta +0.0023."""
    e, m = estimates[prof], models[prof]
    assert abs(e.wn - m.wn) / m.wn < 0.03
    assert abs(e.zeta - m.zeta) < 0.02
    assert e.f_psd_hz == pytest.approx(e.f_hz, rel=0.01)
    assert e.t_start >= e.t_step + I.SKIP_S
    assert e.cycles > 8


def test_srv02_recording_shows_the_hub_held(estimates) -> None:
    assert estimates["srv02"].hub_ratio < I.HUB_HELD_RATIO
    assert estimates["paper"].hub_ratio > I.HUB_HELD_RATIO


@pytest.mark.parametrize("prof", ["paper", "srv02"])
def test_two_steps_identified_per_step(prof: str, models) -> None:
    ref = StepSchedule.from_degrees([0.0, 4.0], [50.0, 20.0])
    t, al, th, r = recorded(prof, 8.0, reference=ref)
    est = I.identify_steps(t, al, r, theta=th)
    assert [e.t_step for e in est] == pytest.approx([0.0, 4.0], abs=1e-9)
    assert est[0].t_end < 4.0 <= est[1].t_start
    m = models[prof]
    for e in est:
        assert abs(e.wn - m.wn) / m.wn < 0.03
        assert abs(e.zeta - m.zeta) < 0.02
    last = I.identify_mode(t, al, theta=th, reference=r)
    assert last.t_step == pytest.approx(4.0) and last.wn == pytest.approx(est[1].wn)
    first = I.identify_mode(t, al, theta=th, reference=r, t_end=3.999)
    assert first.wn == pytest.approx(est[0].wn)


# --- shapers from the estimate reduce residual vibration ----------------------------------------

@pytest.mark.parametrize("prof", ["paper", "srv02"])
def test_written_parameters_reduce_residual_vibration(prof: str, estimates, tmp_path) -> None:
    """Measured rms ratios (shaped / unshaped, alpha after 2 s): paper ZVD 0.09, ZVDD 0.13;
    srv02 ZVD 0.18, ZVDD 0.33."""
    e = estimates[prof]
    ranking = I.rank_shapers(e.wn, e.zeta, e.wn_std, e.zeta_std)
    best = I.recommended(ranking)
    assert best.name == "zvd"
    base = residual_rms(prof, None)
    for name in (best.name, "zvdd"):
        path = I.write_params(tmp_path / f"{name}.yaml", name, e.wn, e.zeta)
        p = yaml.safe_load(path.read_text())["zvdd_shaper"]["ros__parameters"]
        ratio = residual_rms(prof, ShaperConfig(p["shaper"], p["wn"], p["zeta"])) / base
        assert ratio < 0.4, (name, ratio)


# --- ranking -------------------------------------------------------------------------------------

def test_ranking_residuals_over_ten_percent_band() -> None:
    """zeta = 0: the binomial family's residual at ratio r is |cos(pi r / 2)|^n."""
    wn = 20.0
    rk = {r.name: r for r in I.rank_shapers(wn, 0.0, min_wn_band=0.10, min_zeta_band=0.0)}
    assert set(rk) == set(SHAPERS)
    v = math.sin(0.05 * math.pi)
    for n, name in enumerate(("zv", "zvd", "zvdd", "zvddd"), start=1):
        assert rk[name].worst_case == pytest.approx(v**n, rel=1e-9)
        assert rk[name].at_design == pytest.approx(0.0, abs=1e-12)
        assert rk[name].delay_s == pytest.approx(n * math.pi / wn, rel=1e-12)
        assert rk[name].wn_band == pytest.approx((18.0, 22.0))
    assert rk["zv"].worst_case > rk["zvd"].worst_case > rk["zvdd"].worst_case
    assert rk["zv"].delay_s < rk["zvd"].delay_s < rk["zvdd"].delay_s < rk["zvddd"].delay_s
    assert rk["ei"].at_design == pytest.approx(0.05, abs=1e-6)


@pytest.mark.parametrize("vtol, first", [(0.2, "zv"), (0.05, "zvd"), (0.01, "zvdd"),
                                         (0.001, "zvddd"), (1e-6, "zvddd")])
def test_ranking_rule_shortest_within_vtol(vtol: float, first: str) -> None:
    rk = I.rank_shapers(20.0, 0.0, vtol=vtol, min_wn_band=0.10, min_zeta_band=0.0)
    assert rk[0].name == first
    inside = [r for r in rk if r.within_vtol]
    outside = [r for r in rk if not r.within_vtol]
    assert rk == inside + outside
    assert [r.delay_s for r in inside] == sorted(r.delay_s for r in inside)
    assert [r.worst_case for r in outside] == sorted(r.worst_case for r in outside)
    assert all(r.worst_case <= vtol for r in inside)
    assert all(r.worst_case > vtol for r in outside)


def test_ranking_band_from_sigma_and_minimum() -> None:
    tiny = I.rank_shapers(20.0, 0.01, 1e-6, 1e-6)[0]
    assert tiny.wn_band == pytest.approx((19.0, 21.0))
    assert tiny.zeta_band == pytest.approx((0.0, 0.03))
    wide = I.rank_shapers(20.0, 0.1, 2.0, 0.05, sigmas=2.0)[0]
    assert wide.wn_band == pytest.approx((16.0, 24.0))
    assert wide.zeta_band == pytest.approx((0.0, 0.2))
    ei = {r.name: r for r in I.rank_shapers(20.0, 0.5)}["ei"]
    assert ei.zeta == 0.3 and "range" in ei.note


@pytest.mark.parametrize("kw, match", [
    (dict(wn=0.0), "wn"), (dict(wn=math.nan), "wn"), (dict(zeta=1.0), "zeta"),
    (dict(zeta=-0.1), "zeta"), (dict(wn_std=-1.0), ">= 0"), (dict(vtol=0.0), "vtol"),
    (dict(grid=1), "grid"), (dict(names=("zv", "posicast")), "unknown shaper"),
])
def test_ranking_refuses_bad_input(kw: dict, match: str) -> None:
    args = dict(wn=20.0, zeta=0.05) | kw
    with pytest.raises(ValueError, match=match):
        I.rank_shapers(**args)


# --- bad recordings ------------------------------------------------------------------------------

def test_identify_refuses_bad_input() -> None:
    t = np.arange(0.0, 5.0, 1e-3)
    y = damped(t, 20.0, 0.05)
    with pytest.raises(ValueError, match="same length"):
        I.identify_mode(t, y[:-1])
    with pytest.raises(ValueError, match="same length"):
        I.identify_mode(t, y, theta=y[:10])
    bad = y.copy()
    bad[100] = math.nan
    with pytest.raises(ValueError, match="alpha must be finite.*index 100"):
        I.identify_mode(t, bad)
    with pytest.raises(ValueError, match="too short"):
        I.identify_mode(t[:20], y[:20])
    with pytest.raises(ValueError, match="too short"):
        I.identify_mode(t, y, t_start=4.9)
    with pytest.raises(ValueError, match="strictly increasing"):
        I.identify_mode(t[::-1], y)
    with pytest.raises(ValueError, match="after t_start"):
        I.identify_mode(t, y, t_start=2.0, t_end=1.0)
    with pytest.raises(ValueError, match="1-D"):
        I.identify_mode(t, np.column_stack([y, y]))
    noise = np.random.default_rng(0).standard_normal(t.size)
    with pytest.raises(ValueError, match="no oscillation"):
        I.identify_mode(t, noise, t_start=0.0)
    with pytest.raises(ValueError, match="no oscillation"):
        I.identify_mode(t, np.full(t.size, 0.3), t_start=0.0)
    with pytest.raises(ValueError, match="no step gave an estimate"):
        I.identify_steps(t, noise, np.where(t < 1.0, 0.0, 0.5))


# --- parameter file ------------------------------------------------------------------------------

def test_yaml_text_and_round_trip_into_node_config(tmp_path: Path) -> None:
    text = I.shaper_params_yaml("zvdd", 18.5, 0.05)
    assert text == ("zvdd_shaper:\n  ros__parameters:\n    shaper: zvdd\n    wn: 18.5\n"
                    "    zeta: 0.05\n")
    for name, wn, zeta in (("zvdd", 18.62338256598813, 0.0691502447940349), ("ei", 1e-3, 0.0),
                           ("zv", 1e4, 0.3)):
        path = I.write_params(tmp_path / "p.yaml", name, wn, zeta, comment="fjm identify\nrun 1")
        doc = yaml.safe_load(path.read_text())
        params = doc["zvdd_shaper"]["ros__parameters"]
        assert isinstance(params["wn"], float) and isinstance(params["zeta"], float)
        cfg = ShaperConfig(**params)
        assert (cfg.shaper, cfg.wn, cfg.zeta) == (name, wn, zeta)
    assert path.read_text().startswith("# fjm identify\n# run 1\n")
    assert set(params) == set(specs(ShaperConfig))


@pytest.mark.parametrize("name, wn, zeta, match", [
    ("zvdd", 0.0, 0.05, "wn"), ("zvdd", 2e4, 0.05, "wn"), ("zvdd", math.nan, 0.05, "wn"),
    ("zvdd", None, 0.05, "wn"), ("zvdd", 18.0, 1.0, "zeta"), ("zvdd", 18.0, -0.01, "zeta"),
    ("zvdd", 18.0, True, "zeta"), ("posicast", 18.0, 0.05, "posicast"), ("ei", 18.0, 0.5, "zeta"),
])
def test_bad_parameters_are_refused_and_nothing_is_written(name, wn, zeta, match,
                                                           tmp_path: Path) -> None:
    path = tmp_path / "shaper.yaml"
    I.write_params(path, "zvdd", 18.5, 0.05)
    before = path.read_text()
    with pytest.raises(ValueError, match=match):
        I.write_params(path, name, wn, zeta)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shaper.yaml"]


def test_failed_write_keeps_the_old_file(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "shaper.yaml"
    I.write_params(path, "zvdd", 18.5, 0.05)
    before = path.read_text()

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        I.write_params(path, "zvd", 19.0, 0.02)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shaper.yaml"]
    with pytest.raises(ValueError, match="node"):
        I.shaper_params_yaml("zvdd", 18.5, 0.05, node="zvdd shaper")


# --- report -------------------------------------------------------------------------------------

def test_report_dict_is_json_with_stable_keys(estimates, models) -> None:
    e, m = estimates["paper"], models["paper"]
    rk = I.rank_shapers(e.wn, e.zeta, e.wn_std, e.zeta_std)
    rep = json.loads(json.dumps(I.report_dict(e, m, rk), allow_nan=False))
    assert set(rep) == {"mode", "model", "error", "shapers", "recommended"}
    assert rep["mode"]["wn_rad_s"] == pytest.approx(e.wn)
    assert rep["mode"]["f_hz"] == pytest.approx(e.wn / (2 * math.pi))
    assert rep["mode"]["methods"]["psd"]["zeta"] is None
    assert set(rep["mode"]["methods"]) == {"psd", "log_decrement", "least_squares"}
    assert rep["model"]["case"] == "small_signal"
    assert rep["error"]["wn_pct"] == pytest.approx(100 * (e.wn - m.wn) / m.wn)
    assert rep["error"]["zeta"] == pytest.approx(e.zeta - m.zeta)
    assert [s["name"] for s in rep["shapers"]] == [r.name for r in rk]
    assert rep["recommended"] == rk[0].name
    assert set(I.report_dict(e)) == {"mode"}
