"""fjm_control/deploy/environment.py: the transport and real-time policy of a run's nodes."""

from __future__ import annotations

import pytest

from fjm_control.deploy.environment import PUBLICATION_ENV, publication_choice


def test_each_node_gets_its_priority_and_the_gc_mode_only_when_asked():
    from fjm_control.core.graph import EXECUTABLES
    from fjm_control.ros.realtime import CPU_LATENCY_ENV, ENV, GC_ENV
    from fjm_control.deploy.environment import realtime_env

    assert realtime_env("plant_sim", True, "freeze") == {ENV: "60", GC_ENV: "freeze"}
    assert realtime_env("recorder", True, "normal") == {ENV: str(EXECUTABLES["recorder"].rt_priority)}
    assert realtime_env("pd_flc", False, "normal") == {}
    assert realtime_env("mixer", False, "off") == {GC_ENV: "off"}
    assert realtime_env("mixer", True, "normal", pin=True)[ENV].startswith("50:")
    assert realtime_env("mixer", True, "normal", cpu_latency=True) == {ENV: "50", CPU_LATENCY_ENV: "0"}


@pytest.mark.parametrize("asked, composed, environ, want", [
    (None, True, {}, ("asynchronous", "default for composed")),
    (None, False, {}, ("synchronous", "default for separate processes")),
    ("synchronous", True, {PUBLICATION_ENV: "ASYNCHRONOUS"}, ("synchronous", "--publication")),
    (None, True, {PUBLICATION_ENV: "SYNCHRONOUS"}, ("synchronous", f"{PUBLICATION_ENV} of the environment")),
    (None, False, {PUBLICATION_ENV: " Auto "}, ("auto", f"{PUBLICATION_ENV} of the environment")),
    (None, False, {PUBLICATION_ENV: ""}, ("synchronous", "default for separate processes")),
])
def test_the_publication_mode_is_asked_inherited_or_chosen_by_configuration(asked, composed, environ, want):
    assert publication_choice(asked, composed, environ) == want
