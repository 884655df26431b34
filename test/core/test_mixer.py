import math

import pytest

from fjm_control.core.mixer import Mixer, MixerConfig


def mixer(inputs, timeout, limit, *, policy="aligned", **kw):
    return Mixer(inputs, MixerConfig(timeout, limit, policy), **kw)


def test_sums_when_every_live_input_answered_the_sample():
    m = mixer(["pd", "nc"], timeout=0.01, limit=100.0)
    assert m.offer("pd", 0.0, 3.0, now=0.0) == []
    assert m.offer("nc", 0.0, -1.25, now=0.0) == [(0.0, 1.75, ("pd", "nc"))]
    assert m.offer("nc", 0.001, 2.0, now=0.001) == []
    assert m.offer("pd", 0.001, 4.0, now=0.001) == [(0.001, 6.0, ("pd", "nc"))]


def test_a_stale_input_is_dropped_and_counted():
    m = mixer(["pd", "nc"], timeout=0.005, limit=100.0)
    m.offer("pd", 0.0, 1.0, 0.0)
    m.offer("nc", 0.0, 1.0, 0.0)
    assert m.offer("pd", 0.001, 2.0, 0.001) == []
    assert m.flush(0.0049) == []
    assert m.flush(0.0051) == [(0.001, 2.0, ("pd",))]
    assert m.inputs["nc"].missed == 1
    assert m.offer("pd", 0.002, 5.0, 0.006) == [(0.002, 5.0, ("pd",))]
    assert m.inputs["nc"].missed == 2


def test_an_input_not_heard_yet_is_waited_for_during_start_up_only():
    m = mixer(["pd", "nc"], timeout=0.005, limit=100.0)
    assert m.offer("pd", 0.0, 1.0, 10.0) == []
    assert m.flush(10.006) == [(0.0, 1.0, ("pd",))]


def test_wait_for_all_never_drops_an_input():
    m = mixer(["pd", "nc"], timeout=0.005, limit=100.0, policy="all")
    m.offer("pd", 0.0, 1.0, 0.0)
    assert m.flush(100.0) == []
    assert m.offer("nc", 0.0, 2.0, 100.0) == [(0.0, 3.0, ("pd", "nc"))]


def test_an_input_that_skipped_a_sample_is_not_waited_for():
    m = mixer(["pd", "nc"], timeout=1.0, limit=100.0)
    m.offer("pd", 0.0, 1.0, 0.0)
    m.offer("nc", 0.0, 1.0, 0.0)
    m.offer("pd", 0.001, 1.0, 0.001)
    out = m.offer("nc", 0.002, 1.0, 0.002)
    assert out == [(0.001, 1.0, ("pd",))]
    assert m.offer("pd", 0.002, 2.0, 0.002) == [(0.002, 3.0, ("pd", "nc"))]


def test_old_samples_are_ignored_and_a_duplicate_repeats_the_published_output():
    m = mixer(["pd"], timeout=1.0, limit=100.0)
    assert m.offer("pd", 1.0, 1.0, 0.0) == [(1.0, 1.0, ("pd",))]
    assert m.offer("pd", 1.0, 9.0, 0.0) == [(1.0, 1.0, ("pd",))]
    assert m.offer("pd", 0.5, 9.0, 0.0) == []


def test_output_is_clamped():
    m = mixer(["a", "b"], timeout=1.0, limit=10.0)
    m.offer("a", 0.0, 8.0, 0.0)
    assert m.offer("b", 0.0, 8.0, 0.0)[0][1] == 10.0
    m.offer("a", 1.0, -8.0, 0.0)
    assert m.offer("b", 1.0, -8.0, 0.0)[0][1] == -10.0


@pytest.mark.parametrize("v", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused_and_nothing_is_lost(v):
    m = mixer(["a"], timeout=1.0, limit=10.0)
    with pytest.raises(ValueError, match="non-finite"):
        m.offer("a", 0.0, v, 0.0)
    assert m.offer("a", 0.0, 1.0, 0.0) == [(0.0, 1.0, ("a",))]


@pytest.mark.parametrize("kw", [dict(inputs=[]), dict(inputs=["a", "a"]), dict(timeout=0.0),
                                dict(limit=-1.0), dict(limit=math.inf)])
def test_bad_configuration(kw):
    args = dict(inputs=["a"], timeout=1.0, limit=1.0) | kw
    with pytest.raises(ValueError):
        mixer(**args)


def test_unknown_input():
    with pytest.raises(ValueError, match="configured: a"):
        mixer(["a"], 1.0, 1.0).offer("zz", 0.0, 0.0, 0.0)


def test_primary_policy_publishes_on_the_primary_and_holds_the_others():
    m = mixer(["pd", "nc"], timeout=0.005, limit=100.0, policy="primary")
    assert m.offer("nc", 0.0, 1.0, 0.0) == []
    assert m.offer("pd", 0.0, 2.0, 0.0) == [(0.0, 3.0, ("pd", "nc"))]
    assert m.offer("pd", 0.001, 2.0, 0.001) == [(0.001, 3.0, ("pd", "nc"))]
    assert m.offer("nc", 0.001, 5.0, 0.0012) == []
    assert m.offer("pd", 0.002, 2.0, 0.002) == [(0.002, 7.0, ("pd", "nc"))]
    assert m.offer("pd", 0.003, 2.0, 0.0073) == [(0.003, 2.0, ("pd",))]
    assert m.inputs["nc"].missed == 1


def test_primary_never_sums_an_answer_to_a_later_sample_into_an_earlier_one():
    """The primary lagging: nc's answer to sample 3 waits for sample 3; sample 2 holds nc's
    answer to sample 1."""
    m = mixer(["pd", "nc"], timeout=0.005, limit=100.0, policy="primary")
    m.offer("nc", 0.001, 1.0, 0.001)
    assert m.offer("pd", 0.001, 2.0, 0.001) == [(0.001, 3.0, ("pd", "nc"))]
    assert m.offer("nc", 0.003, 40.0, 0.0025) == []
    assert m.offer("pd", 0.002, 2.0, 0.003) == [(0.002, 3.0, ("pd", "nc"))]
    assert m.offer("pd", 0.003, 2.0, 0.0035) == [(0.003, 42.0, ("pd", "nc"))]
    assert m.counts()["nc"] == {"on_time": 2, "held": 1, "missed": 0}


@pytest.mark.parametrize("policy", ["primary", "aligned", "all"])
def test_a_resent_sample_gets_the_published_output_again(policy):
    """Lock-step: a command lost on its way to the plant is sent again when the plant re-sends its
    sample and the first input answers it again; the others' repeats publish nothing."""
    m = mixer(["pd", "nc"], timeout=0.005, limit=100.0, policy=policy)
    assert m.offer("nc", 0.001, 1.0, 0.001) == []
    assert m.offer("pd", 0.001, 2.0, 0.001) == [(0.001, 3.0, ("pd", "nc"))]
    assert m.offer("nc", 0.001, 1.0, 0.051) == []
    assert m.offer("pd", 0.001, 2.0, 0.051) == [(0.001, 3.0, ("pd", "nc"))]
    assert m.repeated == 1
    assert m.counts()["pd"] == {"on_time": 1, "held": 0, "missed": 0}
    assert m.offer("pd", 0.002, 5.0, 0.052) == ([(0.002, 6.0, ("pd", "nc"))] if policy == "primary" else [])


def test_unknown_policy():
    with pytest.raises(ValueError, match="primary"):
        mixer(["a"], 1.0, 1.0, policy="vote")


def test_pending_samples_stay_bounded_when_the_primary_is_silent():
    m = mixer(["pd", "nc"], timeout=0.005, limit=100.0, policy="primary", max_pending=8)
    for k in range(100):
        assert m.offer("nc", k * 1e-3, 1.0, k * 1e-3) == []
    assert len(m._pending) == 8
    assert m.offer("pd", 0.1, 2.0, 0.1) == [(0.1, 3.0, ("pd", "nc"))]


def test_default_configuration_is_the_nodes():
    m = Mixer(["a"])
    assert (m.timeout, m.limit, m.policy) == (0.005, 1000.0, "primary")


def test_primary_counts_each_auxiliary_answer_on_time_held_or_missed():
    m = Mixer(["pd", "nc"], MixerConfig(policy="primary", input_timeout=0.005))
    assert m.offer("pd", 1.0, 1.0, now=0.0) == [(1.0, 1.0, ("pd",))]
    m.offer("nc", 1.0, 0.5, now=0.0005)
    assert m.offer("pd", 2.0, 1.0, now=0.001) == [(2.0, 1.5, ("pd", "nc"))]
    m.offer("nc", 3.0, 0.25, now=0.0015)
    assert m.offer("pd", 3.0, 1.0, now=0.002) == [(3.0, 1.25, ("pd", "nc"))]
    assert m.offer("pd", 4.0, 1.0, now=0.01) == [(4.0, 1.0, ("pd",))]
    assert m.counts() == {"pd": {"on_time": 4, "held": 0, "missed": 0},
                          "nc": {"on_time": 1, "held": 1, "missed": 2}}


def test_aligned_counts_every_summed_input_on_time():
    m = Mixer(["pd", "nc"], MixerConfig(policy="all"))
    m.offer("pd", 1.0, 1.0, now=0.0)
    assert m.offer("nc", 1.0, 0.5, now=0.0) == [(1.0, 1.5, ("pd", "nc"))]
    assert m.counts()["nc"] == {"on_time": 1, "held": 0, "missed": 0}
