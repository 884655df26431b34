"""Tests for fjm_control.offline.identify_report: the fjm identify result as JSON."""

from __future__ import annotations

import json
import math

import pytest

from fjm_control.offline.identify_report import report_dict
from fjm_control.offline.shaper_ranking import rank_shapers


# --- report -------------------------------------------------------------------------------------

def test_report_dict_is_json_with_stable_keys(estimates, models) -> None:
    e, m = estimates["paper"], models["paper"]
    rk = rank_shapers(e.wn, e.zeta, e.wn_std, e.zeta_std)
    rep = json.loads(json.dumps(report_dict(e, m, rk), allow_nan=False))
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
    assert set(report_dict(e)) == {"mode"}
