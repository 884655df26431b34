"""Fixtures shared by the process-level tests."""

from __future__ import annotations

import pytest

from rosgraph import env_for, new_domain


@pytest.fixture
def domain(monkeypatch, tmp_path):
    """A private DDS domain for this test, set in the environment the test's processes inherit."""
    d = new_domain()
    for k, v in env_for(d, tmp_path).items():
        monkeypatch.setenv(k, v)
    return d
