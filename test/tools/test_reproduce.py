import json
import subprocess
import sys

import pytest

from fjm_control.core import paper
from fjm_control.core.schemes import PAPER as SCHEMES
from fjm_control.offline.delay_margin import NC_LAGS, delay_margin
from fjm_control.tools.reproduce import run_all, table

KEYS = {"rise_time_s", "settling_time_s", "overshoot_pct", "max_abs_deflection_deg", "modes"}


@pytest.fixture(scope="module")
def calibrated():
    return run_all("calibrated")


@pytest.mark.slow
def test_json_schema_from_the_cli():
    out = subprocess.run([sys.executable, "-m", "fjm_control.tools.cli", "reproduce", "--json"],
                         capture_output=True, text=True, check=True).stdout
    doc = json.loads(out)
    assert set(doc) == {"schemes", "nc_flc_config", "delay_margin_ms", "nc_lag_effect"}
    assert [r["lag"] for r in doc["nc_lag_effect"]] == list(NC_LAGS)
    assert doc["nc_flc_config"] == "calibrated"
    assert doc["delay_margin_ms"] == {s: delay_margin(s).ms for s in SCHEMES}
    assert set(doc["schemes"]) == {"pd_flc", "pd_flc_flc", "pd_flc_is"}
    for m in doc["schemes"].values():
        assert set(m) == KEYS
        assert len(m["modes"]) == 3
        assert all(set(x) == {"freq_hz", "magnitude_db"} for x in m["modes"])


@pytest.mark.slow
def test_literal_switch_and_bad_choice():
    out = subprocess.run([sys.executable, "-m", "fjm_control.tools.cli", "reproduce", "--json",
                          "--nc-flc", "literal", "--duration", "2"],
                         capture_output=True, text=True, check=True).stdout
    assert json.loads(out)["nc_flc_config"] == "literal"
    bad = subprocess.run([sys.executable, "-m", "fjm_control.tools.cli", "reproduce", "--nc-flc", "nope"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "nope" in bad.stderr


def _target_checks():
    """Every reproduction target of docs/reproduction.md as (id, check(metrics) -> bool)."""
    T = paper.TABLE_IV
    checks = []
    for s in ("pd_flc", "pd_flc_flc", "pd_flc_is"):
        for key in ("rise_time_s", "settling_time_s"):
            checks.append((f"{s}-{key}", lambda m, s=s, key=key:
                           abs(m[s][key] - T[s][key]) <= paper.TIME_TOLERANCE * T[s][key]))
        checks.append((f"{s}-overshoot", lambda m, s=s: abs(m[s]["overshoot_pct"] - T[s]["overshoot_pct"])
                       <= paper.OVERSHOOT_TOLERANCE_PTS[s]))
    for i in range(3):
        checks.append((f"pd_flc-mode{i + 1}-freq", lambda m, i=i: abs(
            m["pd_flc"]["modes"][i]["freq_hz"] - T["pd_flc"]["modes"][i][0]) <= paper.MODE_FREQ_TOLERANCE_HZ))
    checks.append(("mode1-ordering", lambda m: m["pd_flc_flc"]["modes"][0]["magnitude_db"]
                   < m["pd_flc_is"]["modes"][0]["magnitude_db"] < m["pd_flc"]["modes"][0]["magnitude_db"]))
    for s, ratio in paper.DEFLECTION_RATIO_MAX.items():
        checks.append((f"{s}-deflection", lambda m, s=s, ratio=ratio: m[s]["max_abs_deflection_deg"]
                       <= ratio * m["pd_flc"]["max_abs_deflection_deg"]))
    return checks


KNOWN_MISSES = {
    "pd_flc_flc-rise_time_s": "0.249 s vs 0.215 s: +15.8 % (docs/reproduction.md, nc-FLC)",
    "pd_flc_flc-overshoot": "12.70 % vs 9.68 %: +3.02 points",
    "pd_flc_flc-deflection": "0.52 x PD-FLC, target 0.5",
    "pd_flc_is-settling_time_s": "5 % band: 0.676 s vs 0.857 s, no ZVDD design point reaches it",
}


@pytest.mark.parametrize("name, check", [
    pytest.param(n, c, marks=pytest.mark.xfail(strict=True, reason=KNOWN_MISSES[n]) if n in KNOWN_MISSES else ())
    for n, c in _target_checks()
], ids=[n for n, _ in _target_checks()])
def test_reproduction_target(calibrated, name, check):
    assert check(calibrated[1])


def test_table_lists_every_scheme_and_the_paper_numbers(calibrated):
    text = table(calibrated[1])
    for label in ("PD-FLC", "PD-FLC-FLC", "PD-FLC-IS", "0.222", "0.857", "9.68", "32.38"):
        assert label in text


@pytest.mark.slow
def test_figures_are_written(tmp_path, calibrated):
    from fjm_control.tools.reproduce import write_figures

    runs, _ = calibrated
    paths = write_figures(runs, tmp_path)
    assert [p.name for p in paths] == ["tip_angle.png", "deflection.png", "deflection_psd.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
