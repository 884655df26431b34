"""fjm_control/deploy/logdirs.py: one documented place for run directories, pruned, never a live one."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest

from fjm_control.deploy import logdirs


def test_the_root_follows_ros_log_directory_rules(tmp_path):
    home = pathlib.Path("~/.ros/log").expanduser()
    assert logdirs.log_root({}) == home / "fjm"
    assert logdirs.log_root({"ROS_HOME": str(tmp_path)}) == tmp_path / "log" / "fjm"
    assert logdirs.log_root({"ROS_HOME": "/x", "ROS_LOG_DIR": str(tmp_path)}) == tmp_path / "fjm"
    assert logdirs.log_root({"ROS_LOG_DIR": "/x", logdirs.ROOT_ENV: str(tmp_path)}) == tmp_path


def test_a_new_directory_is_linked_as_latest_and_older_ones_are_pruned(tmp_path, monkeypatch):
    monkeypatch.setenv(logdirs.ROOT_ENV, str(tmp_path))
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()
    old = [tmp_path / f"run-20260101-0000{i:02d}-{dead}" for i in range(5)]
    for d in old:
        d.mkdir()
    live = tmp_path / f"run-20260101-000000-{os.getppid()}"
    live.mkdir()
    other = tmp_path / f"stalls_udp-20260101-000000-{dead}"
    other.mkdir()
    made = logdirs.new_dir("run", keep=2)
    assert made.parent == tmp_path and made.name.startswith("run-") and made.name.endswith(f"-{os.getpid()}")
    assert (tmp_path / "latest_run").resolve() == made.resolve()
    assert [d.exists() for d in old] == [False, False, False, False, True]
    assert live.exists() and other.exists()


def test_two_directories_in_one_second_are_distinct(tmp_path, monkeypatch):
    monkeypatch.setenv(logdirs.ROOT_ENV, str(tmp_path))
    assert logdirs.new_dir("bench") != logdirs.new_dir("bench")


def test_a_scratch_directory_is_removed_after_the_block_and_kept_when_it_raises(tmp_path, monkeypatch):
    monkeypatch.setenv(logdirs.ROOT_ENV, str(tmp_path))
    with logdirs.scratch("bench") as d:
        (d / "log").write_text("x")
    assert not d.exists()
    with pytest.raises(RuntimeError):
        with logdirs.scratch("bench") as kept:
            raise RuntimeError("the run failed")
    assert kept.exists() and kept.parent == tmp_path


def test_a_kind_is_a_plain_name():
    with pytest.raises(ValueError, match="log kind"):
        logdirs.new_dir("../x")
