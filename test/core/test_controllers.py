import math

import numpy as np
import pytest

from fjm_control.core.controllers import NC_FLC_LITERAL, NCFLC, PDFLC, NCFLCConfig, PDFLCConfig
from fjm_control.core.params import replace
from fjm_control.core.rulebases import NC_FLC_TABLE, PD_FLC_RULES, pd_flc_rulebase


def dense_centroid(levels, terms, lo, hi, n=400001):
    u = np.linspace(lo, hi, n)
    agg = np.zeros_like(u)
    for h, (_, mf) in zip(levels, terms):
        mu = np.array([0.0])
        a, b, c, d = mf.points
        rise = np.where(b > a, (u - a) / (b - a if b > a else 1.0), 1.0)
        fall = np.where(d > c, (d - u) / (d - c if d > c else 1.0), 1.0)
        mu = np.clip(np.minimum(rise, fall), 0.0, 1.0) * ((u >= a) & (u <= d))
        agg = np.maximum(agg, np.minimum(h, mu))
    return np.trapezoid(agg * u, u) / np.trapezoid(agg, u)


def test_table_ii_has_11_rules_and_table_iii_25():
    assert len(PD_FLC_RULES) == 11
    assert sum(len(r) for r in NC_FLC_TABLE.values()) == 25


def test_pd_flc_first_sample_of_the_50_degree_step():
    pd = PDFLC()
    r = math.radians(50.0)
    u = pd(r, 0.0, 1e-3, 0.0)
    e_n = 0.552 * r
    ps = (e_n - 0.0) / 0.5
    ze = 1.0 - ps
    assert 0.0 < ze < 1.0
    rb = pd_flc_rulebase()
    levels = [0.0, ps, ze, 0.0, 0.0]
    expected = -985.0 * dense_centroid(levels, rb.output.terms, -1.0, 1.0)
    assert u == pytest.approx(expected, abs=1e-4)
    assert u == pytest.approx(466.716, abs=1e-3)


def test_pd_flc_rate_by_backward_difference():
    pd = PDFLC()
    dt = 1e-3
    pd(0.2, 0.0, dt)
    u = pd(0.2, 0.001, dt)
    e1, e2 = 0.2, 0.199
    assert u == pytest.approx(-985.0 * pd.engine(0.552 * e2, 0.073 * (e2 - e1) / dt))


def test_pd_flc_rate_measured_uses_minus_theta_dot():
    pd = PDFLC(PDFLCConfig(rate="measured"))
    u = pd(0.2, 0.05, 1e-3, 3.0)
    assert u == pytest.approx(-985.0 * pd.engine(0.552 * 0.15, 0.073 * -3.0))
    with pytest.raises(ValueError, match="theta_dot"):
        pd(0.2, 0.05, 1e-3)


def test_pd_flc_zero_error_gives_zero():
    assert PDFLC()(0.3, 0.3, 1e-3) == 0.0


def test_pd_flc_output_limit_clamps():
    pd = PDFLC(PDFLCConfig(output_limit=10.0))
    assert pd(math.radians(50), 0.0, 1e-3) == 10.0
    assert pd(-math.radians(50), 0.0, 1e-3) == pytest.approx(-10.0)


def test_pd_flc_output_limit_zero_is_no_clamp():
    pd, free = PDFLC(PDFLCConfig(output_limit=0.0)), PDFLC()
    u = pd(math.radians(50), 0.0, 1e-3)
    assert PDFLCConfig().output_limit == 0.0
    assert u == free(math.radians(50), 0.0, 1e-3) and abs(u) > 10.0


@pytest.mark.parametrize("cls", [PDFLCConfig, lambda **kw: replace(NC_FLC_LITERAL, **kw)])
@pytest.mark.parametrize("v", [-1.0, 2e6, math.nan, None])
def test_output_limit_out_of_range_names_the_parameter(cls, v):
    with pytest.raises(ValueError, match="output_limit"):
        cls(output_limit=v)


def test_nc_flc_output_limit_clamps():
    free = NCFLC(NC_FLC_LITERAL)
    nc = NCFLC(replace(NC_FLC_LITERAL, output_limit=10.0))
    assert abs(free(0.5, 1e-3, 1.0)) > 10.0
    assert nc(0.5, 1e-3, 1.0) == math.copysign(10.0, free(0.5, 1e-3, 1.0))
    assert nc(0.0, 1e-3, 0.0) == 0.0


def test_nc_flc_universes_have_no_default():
    with pytest.raises(TypeError, match="alpha_range"):
        NCFLCConfig()


def test_pd_flc_retune_takes_effect_on_next_call():
    pd = PDFLC()
    u1 = pd(0.5, 0.0, 1e-3, 0.0)
    pd.retune(k3=-492.5)
    assert pd.config.k3 == -492.5
    assert pd(0.5, 0.0, 1e-3) == pytest.approx(u1 / 2)


def test_retune_refuses_unknown_and_out_of_range_names():
    pd = PDFLC()
    with pytest.raises(ValueError, match="k4"):
        pd.retune(k4=1.0)
    with pytest.raises(ValueError, match=r"PDFLCConfig.k1 .*\[-1e\+06, 1e\+06\]"):
        pd.retune(k1=1e9)
    with pytest.raises(ValueError, match="rate"):
        pd.retune(rate="psychic")
    assert pd.config == PDFLCConfig()


@pytest.mark.parametrize("args", [(math.nan, 0.0, 1e-3), (0.0, math.inf, 1e-3), (0.1, 0.0, 0.0),
                                  (0.1, 0.0, -1e-3), (0.1, 0.0, math.nan)])
def test_pd_flc_rejects_bad_inputs(args):
    with pytest.raises(ValueError):
        PDFLC()(*args)


def test_pd_flc_is_odd():
    pd1, pd2 = PDFLC(PDFLCConfig(rate="measured")), PDFLC(PDFLCConfig(rate="measured"))
    rng = np.random.default_rng(3)
    for e, th, thd in rng.uniform(-3, 3, (500, 3)):
        assert pd1(e, th, 1e-3, thd) == pytest.approx(-pd2(-e, -th, 1e-3, -thd), abs=1e-9)


def test_nc_flc_literal_universes_as_printed():
    c = NC_FLC_LITERAL
    assert (c.alpha_range, c.alpha_rate_range, c.voltage_range) == (1.2, 0.015, 447.0)
    rb = NCFLC(NC_FLC_LITERAL).engine.rulebase
    assert rb.inputs[0].lo == -1.2 and rb.inputs[1].hi == 0.015 and rb.output.hi == 447.0


def test_nc_flc_zero_deflection_gives_zero_and_saturated_rate_gives_pb_centroid():
    nc = NCFLC(NC_FLC_LITERAL)
    assert nc(0.0, 1e-3, 0.0) == 0.0
    pb = NCFLC(NC_FLC_LITERAL).engine.rulebase.output.terms[-1][1]
    a, b, c, d = pb.points
    expected = dense_centroid([0, 0, 0, 0, 1.0], nc.engine.rulebase.output.terms, -447, 447)
    assert nc(0.0, 1e-3, 5.0) == pytest.approx(expected, abs=1e-3)
    assert expected > (a + d) / 2


def test_nc_flc_sign_reverses_output():
    plus = NCFLC(replace(NC_FLC_LITERAL, alpha_rate_range=2.0))
    minus = NCFLC(replace(NC_FLC_LITERAL, alpha_rate_range=2.0, sign=-1.0))
    assert minus(0.1, 1e-3, 0.5) == pytest.approx(-plus(0.1, 1e-3, 0.5))


def test_nc_flc_difference_rate_with_filter():
    cfg = replace(NC_FLC_LITERAL, alpha_rate_range=10.0, rate="difference", rate_filter_tau=0.01)
    nc = NCFLC(cfg)
    dt = 1e-3
    nc(0.0, dt)
    nc(0.001, dt)
    raw = 0.001 / dt
    assert nc._rate == pytest.approx(raw * dt / (0.01 + dt))
    unfiltered = NCFLC(replace(NC_FLC_LITERAL, alpha_rate_range=10.0, rate="difference"))
    unfiltered(0.0, dt)
    u = unfiltered(0.001, dt)
    assert u == pytest.approx(unfiltered.engine(0.001, raw))


@pytest.mark.parametrize("kw, name", [(dict(inner=0.7, outer=0.5), "inner"), (dict(sign=0.5), "sign"),
                                      (dict(alpha_range=0.0), "alpha_range"),
                                      (dict(rate_filter_tau=-1.0), "rate_filter_tau")])
def test_nc_flc_config_validation_names_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        replace(NC_FLC_LITERAL, **kw)


def test_nc_flc_retune_rebuilds_universes():
    nc = NCFLC(NC_FLC_LITERAL)
    nc.retune(voltage_range=100.0)
    assert nc.engine.rulebase.output.hi == 100.0
