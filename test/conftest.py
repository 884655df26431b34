"""Fixtures shared by the tests (process-level domains, the identification tests' model modes and
estimates); the ``ros`` marker on every test that starts ROS processes or rclpy nodes and the
``slow`` marker (seconds per test, no ROS); /dev/shm left as found."""

from __future__ import annotations

import pathlib
from typing import TYPE_CHECKING

import pytest

from fjm_control.deploy.shm import clean_shm, shm_entries

if TYPE_CHECKING:
    from fjm_control.offline.free_oscillation import ModeEstimate
    from fjm_control.offline.model_mode import ModelMode

ROS_DIRS = ("ros", "nodes")
"""Layers whose every test starts ROS processes or rclpy nodes. Elsewhere a module that does says
so with ``pytestmark = pytest.mark.ros``; a test of a module that imports rclpy or a process
helper of ``rosgraph`` at its top without that mark fails."""
PROCESS_HELPERS = {"BIN", "Probe", "env_for", "new_domain", "processes", "stop_processes", "udp_env"}
TEST = pathlib.Path(__file__).resolve().parent


def pytest_configure(config):
    config.addinivalue_line("markers", "ros: starts ROS processes or rclpy nodes (deselect: -m 'not ros')")
    config.addinivalue_line("markers", "slow: seconds per test without ROS (oracle sweeps, bag files, CLI "
                                       "subprocesses); the edit-test loop runs -m 'not ros and not slow'")


def _ros_module(path: pathlib.Path) -> bool:
    rel = path.resolve().relative_to(TEST)
    return len(rel.parts) > 1 and rel.parts[0] in ROS_DIRS


def _imports_ros(path: pathlib.Path) -> bool:
    import ast

    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "rclpy" for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and (
                (node.module or "").split(".")[0] == "rclpy"
                or node.module == "rosgraph" and PROCESS_HELPERS & {a.name for a in node.names}):
            return True
    return False


SLOW_FIRST = ("test_identify_bags.py", "test_check_driver.py", "test_ros_graph.py", "test_faults.py",
              "test_run_survives.py", "test_stopping.py")
"""The longest files (minutes of lock-step and process runs), collected first, so that the two
workers each start on one and the short files fill in after: the order of files only."""


def pytest_collection_modifyitems(config, items):
    for item in items:
        if _ros_module(pathlib.Path(str(item.fspath))) or "domain" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.ros)
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda it: rank.get(pathlib.Path(str(it.fspath)).name, len(rank)))


def pytest_runtest_setup(item):
    path = pathlib.Path(str(item.fspath))
    if item.get_closest_marker("ros") is None and _imports_ros(path):
        pytest.fail(f"{path.name} imports rclpy or rosgraph's process helpers: mark it "
                    "(pytestmark = pytest.mark.ros) or move it to test/ros or test/nodes", pytrace=False)


def _controller(config) -> bool:
    """This process runs the session (not an xdist worker, which runs a share of it)."""
    return not hasattr(config, "workerinput")


def pytest_sessionstart(session):
    if _controller(session.config):
        session.config._fjm_shm_before = shm_entries()


def pytest_sessionfinish(session):
    """After the whole run (every worker done), remove the Fast DDS files in /dev/shm that its
    processes left and no live process uses."""
    before = getattr(session.config, "_fjm_shm_before", None)
    if before is not None:
        clean_shm(before)


@pytest.fixture(scope="session", autouse=True)
def _fjm_logs(tmp_path_factory):
    """The tools' run directories (``fjm_control/deploy/logdirs.py``) and the ROS logs of this
    process's tests go under pytest's temporary directory, not into the user's ROS log directory."""
    import os

    from fjm_control.deploy.logdirs import ROOT_ENV

    os.environ[ROOT_ENV] = str(tmp_path_factory.mktemp("fjm_logs"))
    os.environ["ROS_LOG_DIR"] = str(tmp_path_factory.mktemp("roslog"))


@pytest.fixture(autouse=True)
def _scheme_registry():
    """Each test sees the package's schemes: one a test or the bench registers (the stall graph's)
    is gone after it."""
    from fjm_control.core import schemes

    before = dict(schemes.SCHEMES)
    yield
    schemes.SCHEMES.clear()
    schemes.SCHEMES.update(before)


@pytest.fixture
def domain(monkeypatch, tmp_path):
    """A private DDS domain for this test, set in the environment the test's processes inherit."""
    from rosgraph import env_for, new_domain

    d = new_domain()
    for k, v in env_for(d, tmp_path).items():
        monkeypatch.setenv(k, v)
    return d


@pytest.fixture(scope="module")
def models() -> dict[str, ModelMode]:
    from fjm_control.offline.model_mode import model_mode

    return {p: model_mode(p) for p in ("paper", "srv02")}


@pytest.fixture(scope="module")
def estimates() -> dict[str, ModeEstimate]:
    from fjm_control.offline.free_oscillation import identify_mode
    from identify_cases import recorded

    out = {}
    for prof, dur in (("paper", 5.0), ("srv02", 8.0)):
        t, al, th, ref = recorded(prof, dur)
        out[prof] = identify_mode(t, al, theta=th, reference=ref)
    return out
