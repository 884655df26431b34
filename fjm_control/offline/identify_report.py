"""The result of ``fjm identify`` (estimate, model mode, ranking) as plain JSON types."""

from __future__ import annotations

import math
from typing import Any

from fjm_control.offline.free_oscillation import MethodValue, ModeEstimate
from fjm_control.offline.model_mode import ModelMode
from fjm_control.offline.numbers import json_number
from fjm_control.offline.shaper_ranking import ShaperRank


def _method(m: MethodValue) -> dict[str, float | None]:
    return {"wn_rad_s": json_number(m.wn), "zeta": json_number(m.zeta), "wn_std": json_number(m.wn_std),
            "zeta_std": json_number(m.zeta_std)}


def report_dict(estimate: ModeEstimate, model: ModelMode | None = None,
                ranking: list[ShaperRank] | None = None) -> dict[str, Any]:
    """The result as plain JSON types; non-finite numbers become None.

    Keys: ``mode`` {wn_rad_s, f_hz, zeta, wn_std, zeta_std, f_psd_hz, window_s [start,
    end], t_step_s, cycles, fit_r2, noise_std_rad, hub_ratio, methods {psd, log_decrement,
    least_squares}, notes}; ``model`` {wn_rad_s, f_hz, zeta, case, how, open_loop
    {wn_rad_s, f_hz, zeta}} and ``error`` {wn_pct, zeta} (identified minus model) when a
    model is given; ``shapers`` [{name, wn_rad_s, zeta, delay_s, at_design, worst_case,
    mean, within_vtol, wn_band, zeta_band}] and ``recommended`` (name) with a ranking.
    """
    e = estimate
    out: dict[str, Any] = {
        "mode": {
            "wn_rad_s": json_number(e.wn), "f_hz": json_number(e.f_hz), "zeta": json_number(e.zeta),
            "wn_std": json_number(e.wn_std), "zeta_std": json_number(e.zeta_std),
            "f_psd_hz": json_number(e.f_psd_hz), "window_s": [json_number(e.t_start), json_number(e.t_end)],
            "t_step_s": json_number(e.t_step), "cycles": json_number(e.cycles), "fit_r2": json_number(e.fit_r2),
            "noise_std_rad": json_number(e.noise_std), "hub_ratio": json_number(e.hub_ratio),
            "methods": {"psd": _method(e.psd), "log_decrement": _method(e.log_decrement),
                        "least_squares": _method(e.least_squares)},
            "notes": list(e.notes),
        }
    }
    if model is not None:
        out["model"] = {
            "wn_rad_s": json_number(model.wn), "f_hz": json_number(model.f_hz), "zeta": json_number(model.zeta),
            "case": model.case, "how": model.how,
            "open_loop": {"wn_rad_s": json_number(model.open_loop_wn),
                          "f_hz": json_number(model.open_loop_wn / (2.0 * math.pi)),
                          "zeta": json_number(model.open_loop_zeta)},
        }
        out["error"] = {"wn_pct": json_number(100.0 * (e.wn - model.wn) / model.wn),
                        "zeta": json_number(e.zeta - model.zeta)}
    if ranking is not None:
        out["shapers"] = [
            {"name": r.name, "wn_rad_s": json_number(r.wn), "zeta": json_number(r.zeta),
             "delay_s": json_number(r.delay_s), "at_design": json_number(r.at_design),
             "worst_case": json_number(r.worst_case), "mean": json_number(r.mean),
             "within_vtol": bool(r.within_vtol), "wn_band": [json_number(v) for v in r.wn_band],
             "zeta_band": [json_number(v) for v in r.zeta_band]}
            for r in ranking
        ]
        out["recommended"] = ranking[0].name if ranking else None
    return out
