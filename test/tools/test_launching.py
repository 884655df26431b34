import pathlib
import py_compile

import pytest

from fjm_control.offline.closed_loop import SCHEMES
from fjm_control.tools.launching import overrides
from fjm_control.tools.run import REALTIME_LEAD_S, RunSpec, node_args

LAUNCH = pathlib.Path(__file__).resolve().parents[2] / "launch"


@pytest.mark.parametrize("scheme", SCHEMES)
def test_launch_overrides_mirror_fjm_run_without_its_recorder(scheme, tmp_path):
    (tmp_path / "p.yaml").write_text("")
    spec = RunSpec(scheme, 5.0, params=tmp_path / "p.yaml")
    args = node_args("plant_sim", spec, tmp_path)
    run_readers = int(next(a for a in args if a.startswith("wait_for_subscribers:=")).split(":=")[1])
    ov = overrides(scheme)
    assert ov["plant_sim"]["wait_for_subscribers"] == run_readers - 1
    assert ov["reference"]["start_delay"] == REALTIME_LEAD_S
    ref_args = node_args("reference", spec, tmp_path)
    assert f"start_delay:={REALTIME_LEAD_S!r}" in ref_args


@pytest.mark.parametrize("scheme", SCHEMES)
def test_each_scheme_has_a_launch_file_that_describes_it(scheme, tmp_path):
    path = LAUNCH / f"{scheme}.launch.py"
    py_compile.compile(str(path), cfile=str(tmp_path / "x.pyc"), doraise=True)
    assert f'describe("{scheme}")' in path.read_text()
