"""Fixtures shared by the tests (process-level domains, the identification tests' model modes and
estimates); the ``ros`` marker on every test that starts ROS or imports rclpy."""

from __future__ import annotations

import pathlib

import pytest

from fjm_control.offline.free_oscillation import ModeEstimate, identify_mode
from fjm_control.offline.model_mode import ModelMode, model_mode
from identify_cases import recorded
from rosgraph import clean_shm, env_for, new_domain, shm_entries

ROS_FILES = {"test_bag.py", "test_composed.py", "test_driver.py", "test_faults.py",
             "test_launching.py", "test_recording.py", "test_ros_graph.py", "test_identify_bags.py"}
"""Test modules whose tests start ROS processes or rclpy nodes (``-m "not ros"``: the fast core)."""


def pytest_configure(config):
    config.addinivalue_line("markers", "ros: starts ROS processes or rclpy nodes (deselect: -m 'not ros')")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if pathlib.Path(str(item.fspath)).name in ROS_FILES or "domain" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.ros)


@pytest.fixture(scope="session", autouse=True)
def dds_shared_memory_left_as_found():
    """At the end of the session, remove the Fast DDS files in /dev/shm that its processes left."""
    before = shm_entries()
    yield
    clean_shm(before)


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
