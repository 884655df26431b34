"""A launch file starts what ``fjm run`` starts: the data the launch files are built from
(``fjm_control.deploy.launching.plan``) against the processes ``fjm run`` spawns, scheme by scheme.

``launch`` and ``launch_ros`` are not installable here, so the comparison is on that data; what
only ``fjm run`` has is named: its own joint-state reader, its log directory, its private domain.
"""

import pathlib
import py_compile

import pytest

from fjm_control.core import schemes
from fjm_control.deploy.environment import policy, ros_env
from fjm_control.deploy.launching import plan
from fjm_control.deploy.plan import node_args, render
from fjm_control.deploy.spec import RunSpec, resolve

LAUNCH = pathlib.Path(__file__).resolve().parents[2] / "launch"
ONLY_FJM_RUN = {("plant_sim", "stats_file"), ("mixer", "stats_file")}
"""What ``fjm run`` sets and a launch cannot: files in its own log directory."""


def run_sets(args: list[str]) -> dict[str, str]:
    """The ``-p name:=value`` of an entry point's arguments."""
    out = {}
    for flag, value in zip(args, args[1:]):
        if flag == "-p":
            name, _, v = value.partition(":=")
            out[name] = v
    return out


def run_files(args: list[str]) -> list[str]:
    return [v for flag, v in zip(args, args[1:]) if flag == "--params-file"]


@pytest.mark.parametrize("scheme", schemes.PAPER)
def test_a_launch_starts_the_nodes_and_settings_of_fjm_run(scheme, tmp_path, monkeypatch):
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    r = resolve(RunSpec(scheme, 5.0))
    common, launched = plan(scheme)
    assert [n.name for n in launched] == list(r.spec.nodes) == list(schemes.get(scheme).nodes)
    for node in launched:
        args = node_args(node.name, r, tmp_path)
        assert list(node.params) == run_files(args), node.name
        fjm_run = run_sets(args)
        launch = {k: render(v) for k, v in node.sets.items()}
        if node.name == "plant_sim":
            assert int(fjm_run.pop("wait_for_subscribers")) == int(launch.pop("wait_for_subscribers")) + 1
        assert launch == {k: v for k, v in fjm_run.items() if (node.name, k) not in ONLY_FJM_RUN}, node.name
    env = ros_env()
    pol = policy(None, False, None, None, False, env)
    for key in ("FASTDDS_DEFAULT_PROFILES_FILE", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        assert common[key] == env[key]
    assert common["FASTDDS_DEFAULT_PROFILES_FILE"].endswith("fastdds_udp_loopback.xml")
    assert {k: common[k] for k in pol.process_env()} == pol.process_env()
    assert {n.name: n.env for n in launched} == {n: pol.node_env(n) for n in r.spec.nodes}


def test_a_launch_keeps_the_profile_its_caller_names(tmp_path):
    common, _ = plan("pd_flc", environ={"FASTDDS_DEFAULT_PROFILES_FILE": "/site/profile.xml"})
    assert "FASTDDS_DEFAULT_PROFILES_FILE" not in common and common["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_a_launch_refuses_a_parameter_file_with_a_name_no_node_declares(tmp_path):
    typo = tmp_path / "typo.yaml"
    typo.write_text("pd_flc:\n  ros__parameters:\n    kk1: 1.0\n")
    with pytest.raises(ValueError, match=r"kk1 is no parameter of pd_flc \(nearest: k1"):
        plan("pd_flc", str(typo))


@pytest.mark.parametrize("scheme", schemes.PAPER)
def test_each_scheme_has_a_launch_file_that_describes_it(scheme, tmp_path):
    path = LAUNCH / f"{scheme}.launch.py"
    py_compile.compile(str(path), cfile=str(tmp_path / "x.pyc"), doraise=True)
    assert f'describe("{scheme}")' in path.read_text()
