"""Fixtures shared by the process-level tests, and the identification tests' model modes and estimates."""

from __future__ import annotations

import pytest

from fjm_control.offline.free_oscillation import ModeEstimate, identify_mode
from fjm_control.offline.model_mode import ModelMode, model_mode
from identify_cases import recorded
from rosgraph import env_for, new_domain


@pytest.fixture
def domain(monkeypatch, tmp_path):
    """A private DDS domain for this test, set in the environment the test's processes inherit."""
    d = new_domain()
    for k, v in env_for(d, tmp_path).items():
        monkeypatch.setenv(k, v)
    return d


@pytest.fixture(scope="module")
def models() -> dict[str, ModelMode]:
    return {p: model_mode(p) for p in ("paper", "srv02")}


@pytest.fixture(scope="module")
def estimates() -> dict[str, ModeEstimate]:
    out = {}
    for prof, dur in (("paper", 5.0), ("srv02", 8.0)):
        t, al, th, ref = recorded(prof, dur)
        out[prof] = identify_mode(t, al, theta=th, reference=ref)
    return out
