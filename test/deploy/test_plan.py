"""fjm_control/deploy/plan.py: the settings each node of a run gets over its parameter files."""

from __future__ import annotations

from dataclasses import replace

import pytest

from fjm_control.deploy.plan import LOCKSTEP_ACK_WAIT_S, LOCKSTEP_STARTUP_S, LOCKSTEP_TIMEOUT_S
from fjm_control.deploy.plan import composed_args as plan_composed_args, node_args as plan_node_args
from fjm_control.deploy.files import config_file
from fjm_control.deploy.spec import RunSpec, resolve


def node_args(node, spec, logdir):
    return plan_node_args(node, resolve(spec), logdir)


def composed_args(spec, logdir):
    return plan_composed_args(resolve(spec), logdir)


def test_the_recorder_reads_no_extra_parameter_files_and_every_plant_waits_for_it(tmp_path):
    """A composed plant that did not wait for the recorder lost its first 68-142 samples from the
    bag in two of four 5 s runs."""
    extra = tmp_path / "x.yaml"
    extra.write_text("")
    spec = RunSpec("pd_flc", 1.0, bag=tmp_path / "bag", extra_params=(extra,))
    assert str(extra) in node_args("plant_sim", spec, tmp_path)
    assert str(extra) not in node_args("recorder", spec, tmp_path)
    assert "wait_for_subscribers:=4" in node_args("plant_sim", spec, tmp_path)
    assert "plant_sim:wait_for_subscribers:=4" in composed_args(spec, tmp_path)
    assert "plant_sim:wait_for_subscribers:=3" in composed_args(replace(spec, bag=None), tmp_path)
    assert not any(a.startswith("niceness") for a in node_args("recorder", spec, tmp_path))
    niced = RunSpec("pd_flc", 1.0, bag=tmp_path / "bag", recorder_niceness=10)
    assert "niceness:=10" in node_args("recorder", niced, tmp_path)


def test_a_lockstep_run_waits_for_late_commands_instead_of_applying_0v(tmp_path):
    """A loaded machine's late command must not become plant_sim's 0 V (the run would part from
    the offline loop); real-time runs keep the plant's default."""
    lock = node_args("plant_sim", RunSpec("pd_flc", 1.0, True), tmp_path)
    assert f"lockstep_timeout:={LOCKSTEP_TIMEOUT_S!r}" in lock and LOCKSTEP_TIMEOUT_S >= 30.0
    assert f"startup_timeout:={LOCKSTEP_STARTUP_S!r}" in lock and LOCKSTEP_STARTUP_S >= 300.0
    assert f"exit_ack_timeout:={LOCKSTEP_ACK_WAIT_S!r}" in lock and LOCKSTEP_ACK_WAIT_S >= 30.0
    real = node_args("plant_sim", RunSpec("pd_flc", 1.0), tmp_path)
    assert not any(k in a for a in real for k in ("lockstep_timeout", "startup_timeout", "exit_ack_timeout"))


def test_the_plant_gets_the_schemes_stale_answer_bound_unless_a_parameter_file_names_one(tmp_path):
    """max_command_age = the scheme's delay margin less one period, latency_warning = half the
    margin; a value in a parameter file (the user's, or a test's widened one) is left to stand."""
    from fjm_control.offline.delay_margin import delay_margin

    margin = delay_margin("pd_flc_flc", 1e-3).ms * 1e-3
    args = node_args("plant_sim", RunSpec("pd_flc_flc", 1.0), tmp_path)
    assert f"max_command_age:={margin - 1e-3!r}" in args and f"latency_warning:={margin / 2!r}" in args
    extra = tmp_path / "x.yaml"
    extra.write_text("/**:\n  ros__parameters:\n    max_command_age: 0.05\n")
    args = node_args("plant_sim", RunSpec("pd_flc_flc", 1.0, extra_params=(extra,)), tmp_path)
    assert not any(a.startswith("max_command_age:=") for a in args)
    assert any(a.startswith("latency_warning:=") for a in args)


def test_the_schemes_wiring_comes_from_its_record_over_any_file(tmp_path):
    """A parameter file made for another scheme still gives each node the scheme's wiring."""
    other = config_file("pd_flc")
    flc = node_args("mixer", RunSpec("pd_flc_flc", 1.0, params=other), tmp_path)
    assert "inputs:=[pd_flc, nc_flc]" in flc
    shaped = node_args("pd_flc", RunSpec("pd_flc_is", 1.0, params=other), tmp_path)
    assert "use_shaped_reference:=true" in shaped


def test_an_override_from_the_command_line_is_set_last(tmp_path):
    args = node_args("pd_flc", RunSpec("pd_flc", 1.0, sets=(("pd_flc", "k1", 0.6), ("mixer", "policy", "all"))),
                     tmp_path)
    assert args[-2:] == ["-p", "k1:=0.6"] and "policy:=all" not in args


def test_the_recorder_writes_the_scheme_and_the_runs_settings(tmp_path):
    import json

    import yaml

    args = node_args("recorder", RunSpec("pd_flc_is", 2.0, bag=tmp_path / "bag", rate_hz=1000.0), tmp_path)
    sets = dict(a.split(":=", 1) for a in args if ":=" in a)
    assert sets["scheme"] == "pd_flc_is" and sets["control_duration"] == "2.0"
    s = json.loads(yaml.safe_load(sets["settings"]))
    assert s["scheme"] == "pd_flc_is" and s["rate_hz"] == 1000.0 and s["delay_margin_ms"] == 6.0
    assert s["max_command_age"] == 0.005 and s["latency_warning"] == 0.003 and s["lockstep"] is False
    args = node_args("recorder", RunSpec("pd_flc_is", 2.0, bag=tmp_path / "bag2",
                                         sets=(("plant_sim", "max_command_age", 0.05),)), tmp_path)
    s = json.loads(yaml.safe_load(dict(a.split(":=", 1) for a in args if ":=" in a)["settings"]))
    assert s["max_command_age"] == 0.05, "what the plant gets, -p included"


def test_the_margin_is_the_records_at_the_default_rate_and_computed_at_another():
    from fjm_control.core import schemes
    from fjm_control.deploy.plan import margin_ms
    from fjm_control.offline.delay_margin import delay_margin

    for name in schemes.PAPER:
        assert margin_ms(RunSpec(name, 1.0)) == schemes.get(name).delay_margin_ms
    assert margin_ms(RunSpec("pd_flc_flc", 1.0, rate_hz=500.0)) == delay_margin("pd_flc_flc", 2e-3).ms


@pytest.mark.parametrize("value, text", [(True, "true"), (False, "false"), (4, "4"), (0.1, "0.1"),
                                         ("all", "all"), (["pd_flc", "nc_flc"], "[pd_flc, nc_flc]"),
                                         ("/tmp/a b.json", "/tmp/a b.json"), ("{\"a\": 1}", "'{\"a\": 1}'"),
                                         ("it's: 1", "'it''s: 1'"), ("1.5", "'1.5'")])
def test_a_value_is_written_as_ros_reads_it(value, text):
    import yaml

    from fjm_control.deploy.plan import render

    assert render(value) == text and yaml.safe_load(render(value)) == value
