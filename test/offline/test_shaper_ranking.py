"""Numeric tests for fjm_control.offline.shaper_ranking."""

from __future__ import annotations

import math

import pytest

from fjm_control.core.shapers import SHAPERS
from fjm_control.offline.shaper_ranking import rank_shapers


# --- ranking -------------------------------------------------------------------------------------

def test_ranking_residuals_over_ten_percent_band() -> None:
    """zeta = 0: the binomial family's residual at ratio r is |cos(pi r / 2)|^n."""
    wn = 20.0
    rk = {r.name: r for r in rank_shapers(wn, 0.0, min_wn_band=0.10, min_zeta_band=0.0)}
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
    rk = rank_shapers(20.0, 0.0, vtol=vtol, min_wn_band=0.10, min_zeta_band=0.0)
    assert rk[0].name == first
    inside = [r for r in rk if r.within_vtol]
    outside = [r for r in rk if not r.within_vtol]
    assert rk == inside + outside
    assert [r.delay_s for r in inside] == sorted(r.delay_s for r in inside)
    assert [r.worst_case for r in outside] == sorted(r.worst_case for r in outside)
    assert all(r.worst_case <= vtol for r in inside)
    assert all(r.worst_case > vtol for r in outside)


def test_ranking_band_from_sigma_and_minimum() -> None:
    tiny = rank_shapers(20.0, 0.01, 1e-6, 1e-6)[0]
    assert tiny.wn_band == pytest.approx((19.0, 21.0))
    assert tiny.zeta_band == pytest.approx((0.0, 0.03))
    wide = rank_shapers(20.0, 0.1, 2.0, 0.05, sigmas=2.0)[0]
    assert wide.wn_band == pytest.approx((16.0, 24.0))
    assert wide.zeta_band == pytest.approx((0.0, 0.2))
    ei = {r.name: r for r in rank_shapers(20.0, 0.5)}["ei"]
    assert ei.zeta == 0.3 and "range" in ei.note


@pytest.mark.parametrize("kw, match", [
    (dict(wn=0.0), "wn"), (dict(wn=math.nan), "wn"), (dict(zeta=1.0), "zeta"),
    (dict(zeta=-0.1), "zeta"), (dict(wn_std=-1.0), ">= 0"), (dict(vtol=0.0), "vtol"),
    (dict(grid=1), "grid"), (dict(names=("zv", "posicast")), "unknown shaper"),
])
def test_ranking_refuses_bad_input(kw: dict, match: str) -> None:
    args = dict(wn=20.0, zeta=0.05) | kw
    with pytest.raises(ValueError, match=match):
        rank_shapers(**args)
