"""fjm_control/deploy/spec.py: a run's plain values, and the resolve step that reads its files."""

from __future__ import annotations

import pathlib

import pytest

from fjm_control.deploy.files import config_file
from fjm_control.deploy.spec import RunSpec, resolve


def test_the_spec_holds_plain_values_and_resolve_finds_the_schemes_file():
    spec = RunSpec("pd_flc", 1.0)
    assert spec.params is None
    r = resolve(spec)
    assert r.params == config_file("pd_flc") and r.docs[0]["mixer"]["ros__parameters"]["inputs"] == ["pd_flc"]


@pytest.mark.parametrize("kw, message", [
    ({"scheme": "pid"}, "unknown scheme 'pid'; known: pd_flc, pd_flc_flc, pd_flc_is"),
    ({"duration": 0.0}, "duration must be > 0 s, got 0.0"),
    ({"duration": None, "lockstep": True}, "a lock-step or recorded run needs a duration"),
    ({"plant": "rig"}, "plant must be one of plant_sim, external, got 'rig'"),
    ({"plant": "external", "lockstep": True}, "--lockstep needs the simulator"),
    ({"storage": "zip"}, "storage must be mcap or sqlite3, got 'zip'"),
    ({"transport": "tcp"}, "transport must be one of udp, shm, got 'tcp'"),
    ({"gc_mode": "never"}, "gc_mode must be one of freeze, off, normal, got 'never'"),
    ({"rate_hz": 0.5}, r"rate must be in \[1, 20000\] Hz, got 0.5"),
    ({"recorder_niceness": 20}, r"recorder niceness must be an integer in \[0, 19\], got 20"),
    ({"recorder_niceness": 1.5}, r"recorder niceness must be an integer in \[0, 19\], got 1.5"),
    ({"publication": "auto"}, "publication must be one of synchronous, asynchronous, got 'auto'"),
    ({"sets": (("pd_flc", "", 1.0),)}, r"an override is \(node, name, value\)"),
])
def test_the_spec_refuses_what_run_cannot_do(kw, message):
    with pytest.raises(ValueError, match=message):
        RunSpec(**({"scheme": "pd_flc", "duration": 1.0} | kw))


@pytest.mark.parametrize("kw, message", [
    ({"params": pathlib.Path("/nonexistent.yaml")}, "parameter file /nonexistent.yaml does not exist"),
    ({"extra_params": (pathlib.Path("/nonexistent.yaml"),)}, "parameter file /nonexistent.yaml does not exist"),
])
def test_resolve_refuses_a_missing_file(kw, message):
    spec = RunSpec(**({"scheme": "pd_flc", "duration": 1.0} | kw))
    with pytest.raises(ValueError, match=message):
        resolve(spec)


def test_resolve_never_overwrites_a_bag(tmp_path):
    with pytest.raises(ValueError, match="exists already; a bag is never overwritten"):
        resolve(RunSpec("pd_flc", 1.0, bag=tmp_path))


def test_a_parameter_file_that_is_not_yaml_is_refused_by_name(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant_sim: [unclosed\n")
    with pytest.raises(ValueError, match=f"parameter file {bad} is not valid YAML"):
        resolve(RunSpec("pd_flc", 1.0, extra_params=(bad,)))


def test_a_name_no_node_declares_is_refused_with_the_file_the_node_and_the_nearest_names(tmp_path):
    typo = tmp_path / "typo.yaml"
    typo.write_text("pd_flc:\n  ros__parameters:\n    kk1: 1.0\n    k2: 0.07\n"
                    "/mixer:\n  ros__parameters:\n    polcy: all\n"
                    "pd_flcc:\n  ros__parameters:\n    k1: 1.0\n"
                    "/**:\n  ros__parameters:\n    max_command_age: 0.05\n    rate_hzz: 1.0\n")
    with pytest.raises(ValueError) as err:
        resolve(RunSpec("pd_flc", 1.0, extra_params=(typo,), sets=(("mixer", "voltage_limt", 5.0),
                                                                   ("nc_flc", "sign", 1.0))))
    lines = str(err.value).splitlines()
    assert lines[0] == "unknown parameters (nothing started):"
    assert lines[1:] == [
        f"  {typo}: pd_flc: kk1 is no parameter of pd_flc (nearest: k1)",
        f"  {typo}: mixer: polcy is no parameter of mixer (nearest: policy)",
        f"  {typo}: pd_flcc: no such node (nearest: pd_flc)",
        f"  {typo}: /**: rate_hzz is a parameter of none of plant_sim, reference, pd_flc, mixer (nearest: rate_hz, rate)",
        "  -p mixer:voltage_limt: voltage_limt is no parameter of mixer (nearest: voltage_limit)",
        "  -p nc_flc:sign: nc_flc is not a node of this run (plant_sim, reference, pd_flc, mixer)",
    ]


def test_the_drivers_device_parameters_are_those_of_the_device_it_names(tmp_path):
    from fjm_control.deploy.files import declared

    assert "device.profile" in declared("fjm_driver") and "device.profile" in declared("fjm_driver", {"device": "sim"})
    assert {n for n in declared("fjm_driver", {"device": "quanser"}) if n.startswith("device.")} == {"device.*"}
    shared = tmp_path / "rig.yaml"
    shared.write_text("fjm_driver:\n  ros__parameters:\n    device: quanser\n    device.board: q8\n"
                      "/**/mixer:\n  ros__parameters:\n    anything: 1\n/ns/pd_flc:\n  ros__parameters:\n    x: 1\n"
                      "composed:\n  ros__parameters:\n    x: 1\nrobot_state_publisher:\n  ros__parameters:\n"
                      "    robot_description: ''\n")
    resolve(RunSpec("pd_flc", 1.0, extra_params=(shared,)))


def test_every_parameter_file_of_the_package_names_only_declared_parameters():
    for name in ("pd_flc", "pd_flc_flc", "pd_flc_is", "two_steps"):
        resolve(RunSpec("pd_flc_flc", 1.0, params=config_file(name)))


def test_nested_parameters_are_checked_by_their_dotted_names(tmp_path):
    nested = tmp_path / "nested.yaml"
    nested.write_text("plant_sim:\n  ros__parameters:\n    qos_overrides:\n      /fjm/voltage_cmd:\n"
                      "        subscription:\n          depth: 64\n"
                      "fjm_driver:\n  ros__parameters:\n    device:\n      profle: srv02\n")
    with pytest.raises(ValueError) as err:
        resolve(RunSpec("pd_flc", 1.0, extra_params=(nested,)))
    assert str(err.value).splitlines()[1:] == [
        f"  {nested}: fjm_driver: device.profle is no parameter of fjm_driver (nearest: device.profile, device)"]
