"""fjm_control/tools/run.py: the command line of fjm run."""

from __future__ import annotations

import os

import pytest

from fjm_control.tools.run import main


def test_a_run_whose_response_never_settles_prints_its_metrics(monkeypatch, capsys):
    """A loop that never drove the plant (every answer stale) has no rise or settling time: the
    summary says so instead of a traceback."""
    from fjm_control.tools import run as fjm_run

    metrics = {"rise_time_s": None, "settling_time_s": None, "overshoot_pct": 0.0,
               "max_abs_deflection_deg": 0.0, "modes": [{"freq_hz": None, "magnitude_db": None}]}
    result = {"schemes": {"pd_flc_flc": metrics},
              "run": {"samples": 10, "recorded": 12, "wall_s": 1.0, "delay_margin_ms": 5.0}}
    monkeypatch.setattr(fjm_run, "run", lambda spec, log=print, progress=None, leave=None: result)
    assert main(["--duration", "1"]) == 0
    out = capsys.readouterr().out
    assert "rise never, settling (5 %) not within the run, overshoot 0.00 %, max |deflection| 0.00 deg" in out


def test_a_run_that_left_its_reader_ends_the_process_after_its_output(monkeypatch, capsys):
    """The reader ``fjm run`` leaves is not torn down (Fast DDS can hang there): once the results
    are printed and flushed, the process ends with the run's status."""
    from fjm_control.tools import run as fjm_run

    metrics = {"rise_time_s": 0.25, "settling_time_s": 0.56, "overshoot_pct": 12.7,
               "max_abs_deflection_deg": 7.5, "modes": [{"freq_hz": 2.9, "magnitude_db": -6.0}]}
    result = {"schemes": {"pd_flc_flc": metrics},
              "run": {"samples": 10, "recorded": 12, "wall_s": 1.0, "delay_margin_ms": 5.0}}
    ended = []

    def fake_run(spec, log=print, progress=None, leave=None):
        leave.append("reader")
        return result

    monkeypatch.setattr(fjm_run, "run", fake_run)
    monkeypatch.setattr(fjm_run.os, "_exit", lambda code: ended.append((code, capsys.readouterr().out)))
    monkeypatch.setattr(fjm_run, "clean_shm", lambda before, exclude: ended.append(("clean", exclude)))
    main(["--duration", "1", "--json"])
    assert ended[0] == ("clean", os.getpid())
    assert len(ended) == 2 and ended[1][0] == 0 and '"rise_time_s": 0.25' in ended[1][1]

    def failing_run(spec, log=print, progress=None, leave=None):
        leave.append("reader")
        raise RuntimeError("nodes exited with errors")

    monkeypatch.setattr(fjm_run, "run", failing_run)
    main(["--duration", "1"])
    assert ended[2] == ("clean", os.getpid()) and ended[3][0] == 2
    monkeypatch.setattr(fjm_run, "run", lambda spec, log=print, progress=None, leave=None: result)
    ended.clear()
    assert main(["--duration", "1"]) == 0 and ended == []


def test_an_invalid_spec_is_exit_code_2(capsys):
    assert main(["--rate", "0"]) == 2
    assert capsys.readouterr().err == "fjm run: rate must be in [1, 20000] Hz, got 0.0\n"


@pytest.mark.parametrize("text, want", [("pd_flc:k1:=0.6", ("pd_flc", "k1", 0.6)),
                                        ("mixer:inputs:=[pd_flc, nc_flc]", ("mixer", "inputs", ["pd_flc", "nc_flc"])),
                                        ("reference:steps_deg:=[30.0]", ("reference", "steps_deg", [30.0])),
                                        ("plant_sim:command_timeout:=1e-3", ("plant_sim", "command_timeout", 1e-3))])
def test_a_parameter_is_set_as_node_name_value(text, want):
    from fjm_control.tools.run import parse_set

    assert parse_set(text) == want


def test_a_typo_in_a_parameter_file_stops_fjm_run_before_anything_starts(tmp_path, capsys):
    typo = tmp_path / "typo.yaml"
    typo.write_text("pd_flc:\n  ros__parameters:\n    kk1: 1.0\n")
    assert main(["--scheme", "pd_flc", "--params-file", str(typo), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert f"{typo}: pd_flc: kk1 is no parameter of pd_flc (nearest: k1)" in err
    assert not (tmp_path / "run").exists()
    assert main(["-p", "pd_flc:k1"]) == 2 and "expected NODE:NAME:=VALUE" in capsys.readouterr().err
