"""fjm_control/core/schemes.py: one record per scheme, which every consumer reads."""

import pytest

from fjm_control.core import paper, schemes
from fjm_control.core.schemes import Scheme


def test_the_papers_schemes_and_their_nodes():
    assert schemes.PAPER == ("pd_flc", "pd_flc_flc", "pd_flc_is")
    assert schemes.get("pd_flc").nodes == ("plant_sim", "reference", "pd_flc", "mixer")
    assert schemes.get("pd_flc_flc").nodes == ("plant_sim", "reference", "pd_flc", "nc_flc", "mixer")
    assert schemes.get("pd_flc_is").nodes == ("plant_sim", "reference", "zvdd_shaper", "pd_flc", "mixer")
    assert [schemes.get(s).sample_readers for s in schemes.PAPER] == [1, 2, 2]
    assert all(schemes.get(s).paper_row in paper.TABLE_IV for s in schemes.PAPER)


@pytest.mark.parametrize("kw, message", [
    ({"name": "a-b"}, "must be an identifier"),
    ({"controllers": ("nc_flc",)}, "must start with pd_flc"),
    ({"controllers": ("pd_flc", "pid")}, "must be distinct names of pd_flc, nc_flc"),
    ({"controllers": ("pd_flc", "pd_flc")}, "must be distinct names"),
    ({"delay_margin_ms": 0.0}, "delay_margin_ms must be > 0"),
])
def test_a_record_refuses_what_no_graph_can_run(kw, message):
    with pytest.raises(ValueError, match=message):
        Scheme(**({"name": "x", "label": "X", "controllers": ("pd_flc",), "shaped": False, "delay_margin_ms": 1.0}
                  | kw))


def test_a_scheme_is_found_by_what_it_sums_and_registered_once():
    assert schemes.find({"pd_flc", "nc_flc"}, False).name == "pd_flc_flc"
    assert schemes.find({"pd_flc"}, True).name == "pd_flc_is"
    assert schemes.find({"pd_flc", "nc_flc"}, True) is None
    with pytest.raises(ValueError, match="unknown scheme 'pid'; known: pd_flc, pd_flc_flc, pd_flc_is"):
        schemes.get("pid")
    with pytest.raises(ValueError, match="exists already"):
        schemes.register(Scheme("pd_flc", "other", ("pd_flc",), False, 1.0))
    assert schemes.register(schemes.get("pd_flc")) is schemes.get("pd_flc")
