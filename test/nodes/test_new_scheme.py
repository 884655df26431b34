"""A scheme added in one place: the record below, and nothing else, runs offline, lock-step and live.

PD-FLC on the ZVDD-shaped reference with the non-collocated FLC summed is no scheme of the paper;
its record names the nodes it is built from, and the offline loop, ``fjm run``, the recorder, the
bag reader and the metrics read it from there.
"""

import numpy as np
import pytest

from fjm_control.core import schemes
from fjm_control.core.calibrated import NC_FLC_CALIBRATED, SHAPER_CALIBRATED
from fjm_control.core.schemes import Scheme
from fjm_control.deploy.results import ShortRun
from fjm_control.deploy.session import run as run_graph
from fjm_control.deploy.spec import RunSpec
from fjm_control.offline.closed_loop import simulate
from fjm_control.offline.delay_margin import delay_margin

pytestmark = pytest.mark.ros

NEW = Scheme("pd_flc_flc_is", "PD-FLC-FLC-IS", ("pd_flc", "nc_flc"), True, 6.0, config="pd_flc_is.yaml")

LOCKSTEP_S = 2.0
LOADED = "plant_sim:\n  ros__parameters:\n    command_timeout: 0.05\n    max_command_age: 0.05\n"
"""A 50 ms watchdog and stale-answer bound (as in test_ros_graph): the live run judges which nodes
took part, not how soon they answered."""


@pytest.fixture
def new_scheme():
    schemes.register(NEW)
    yield NEW
    schemes.unregister(NEW.name)


def test_offline_it_shapes_the_reference_and_sums_both_controllers(new_scheme):
    run = simulate(NEW.name, duration=LOCKSTEP_S)
    alone = simulate("pd_flc_is", duration=LOCKSTEP_S)
    np.testing.assert_array_equal(run.shaped_reference, alone.shaped_reference)
    assert not np.array_equal(run.shaped_reference, run.reference) and np.abs(run.u_nc).max() > 0.0
    assert delay_margin(NEW.name).ms == NEW.delay_margin_ms


def test_lockstep_it_is_the_offline_loop(new_scheme, domain, tmp_path):
    res = run_graph(RunSpec(NEW.name, LOCKSTEP_S, True, out=tmp_path), log=lambda s: None)
    rec = np.load(tmp_path / f"{NEW.name}.npz")
    k = rec["stamp_ns"] // 1_000_000
    assert k.tolist() == list(range(int(LOCKSTEP_S * 1000) + 1))
    ref = simulate(NEW.name, nc=NC_FLC_CALIBRATED, shaper=SHAPER_CALIBRATED, duration=LOCKSTEP_S)
    assert np.abs(rec["data"][:, 0] - ref.theta[k]).max() <= 1e-9
    assert np.abs(rec["data"][:, 1] - ref.alpha[k]).max() <= 1e-9
    assert res["run"]["delay_margin_ms"] == NEW.delay_margin_ms
    assert set(res["run"]["mixer"]["inputs"]) == {"pd_flc", "nc_flc"}


def test_live_its_bag_names_it_and_holds_every_node_it_is_built_from(new_scheme, domain, tmp_path):
    from fjm_control.io.bag import read_bag

    overlay = tmp_path / "loaded.yaml"
    overlay.write_text(LOADED)
    spec = RunSpec(NEW.name, 1.0, out=tmp_path / "run", rate_hz=500.0, bag=tmp_path / "bag",
                   extra_params=(overlay,))
    try:
        run_graph(spec, log=lambda s: None)
    except ShortRun:
        pass
    bag = read_bag(tmp_path / "bag")
    assert bag.scheme == NEW.name
    assert bag.settings["scheme"] == NEW.name and bag.settings["rate_hz"] == 500.0
    assert bag.settings["max_command_age"] == 0.05
    assert len(bag.commands["pd_flc"]) and len(bag.commands["nc_flc"]) and len(bag.shaped)
