"""Numeric tests for fjm_control.offline.model_mode: the mode the model predicts."""

from __future__ import annotations

import dataclasses
import math

import pytest

from fjm_control.offline.model_mode import model_mode, ModelMode
from fjm_plant_sim.model import profile


# --- the model's value ------------------------------------------------------------------------

def test_model_mode_paper_is_small_signal(models: dict[str, ModelMode]) -> None:
    m = models["paper"]
    assert m.case == "small_signal"
    assert "(self-similar" in m.how
    assert m.wn == pytest.approx(18.6476, rel=1e-4)
    assert m.zeta == pytest.approx(0.06670, abs=1e-4)
    assert m.period_s == pytest.approx(2.0 * math.pi / (m.wn * math.sqrt(1 - m.zeta**2)))
    wn0, z0 = profile("paper").params.deflection_mode()
    assert (m.open_loop_wn, m.open_loop_zeta) == (wn0, z0)
    assert wn0 / (2.0 * math.pi) == pytest.approx(4.60, abs=0.01)


def test_model_mode_srv02_is_hub_held(models: dict[str, ModelMode]) -> None:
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
        model_mode(no_limit)
    from fjm_control.core.calibrated import NC_FLC_CALIBRATED
    with pytest.raises(ValueError, match="does not hold the hub"):
        model_mode("srv02", "pd_flc_flc", nc=NC_FLC_CALIBRATED)
    with pytest.raises(ValueError, match="unknown scheme"):
        model_mode("paper", "pid")
    with pytest.raises(ValueError, match="delay"):
        model_mode("paper", delay=-1)
