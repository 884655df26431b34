"""The ``fjm`` command line: the subcommand list, and ``fjm calibrate``'s text and JSON output."""

from __future__ import annotations

import math

from fjm_control.core.calibrated import NC_FLC_CALIBRATED
from fjm_control.tools import calibrate, cli


def test_the_command_list_is_aligned():
    lines = [ln for ln in cli.usage().splitlines() if ln.startswith("  ")]
    assert len(lines) == len(cli.COMMANDS)
    starts = {len(ln) - len(ln[2:].split(" ", 1)[1].lstrip()) for ln in lines}
    assert len(starts) == 1, lines


def _metrics(rise: float) -> dict:
    return {"rise_time_s": rise, "settling_time_s": 0.5, "overshoot_pct": 1.0, "max_abs_deflection_deg": 3.0,
            "modes": [{"freq_hz": 2.9, "magnitude_db": -7.0}]}


def test_calibrate_summary_names_both_results_without_json():
    out = {"shaper": {"name": "zvdd", "wn": 2 * math.pi * 3.0, "zeta": 0.1}, "shaper_score": 0.25,
           "shaper_metrics": _metrics(0.448), "nc_flc": {"alpha_range": 0.2, "sign": 1.0, "rate": "difference"},
           "nc_flc_score": 1.25, "nc_flc_metrics": _metrics(0.283), "runtime_s": 10.0}
    text = calibrate.summary(out, "targets")
    assert "zvdd, wn 18.8496 rad/s (3.000 Hz), zeta 0.1000" in text
    assert "PD-FLC-IS: rise 0.448 s" in text and "PD-FLC-FLC: rise 0.283 s" in text
    assert "alpha_range 0.2" in text and "rate difference" in text
    assert not text.lstrip().startswith("{")


def test_calibrate_with_json_prints_the_result_alone(monkeypatch, capsys):
    """The searches are replaced by their results (the search itself runs in .ci/run's --quick)."""
    import json

    shaper = calibrate.ShaperConfig("zvdd", 2 * math.pi * 3.0, 0.1)
    monkeypatch.setattr(calibrate, "search_shaper",
                        lambda *a, log, step: (log("grid"), step(), (shaper, _metrics(0.45), 0.25, []))[2])
    monkeypatch.setattr(calibrate, "search_nc",
                        lambda *a, log, step, **kw: (log("de"), step(), (NC_FLC_CALIBRATED, _metrics(0.28),
                                                                        {"score_targets": 1.2}))[2])
    assert calibrate.main(["--quick", "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    doc = json.loads(out)
    assert doc["shaper"]["name"] == "zvdd" and doc["nc_flc"]["alpha_range"] == NC_FLC_CALIBRATED.alpha_range
    assert calibrate.main(["--quick"]) == 0
    text = capsys.readouterr().out
    assert "grid" in text and "shaper: zvdd" in text and not text.lstrip().startswith("{")
