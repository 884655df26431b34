"""Where the tools keep what a run leaves: one directory per run under one root, old ones pruned.

The root is ``$FJM_LOG_DIR``, else ``fjm`` inside ROS's log directory (``$ROS_LOG_DIR``, else
``$ROS_HOME/log``, else ``~/.ros/log``), as ROS keeps its own logs. A run's directory is
``<root>/<kind>-<YYYYmmdd-HHMMSS>-<pid>`` (``fjm run``: kind ``run``) and ``<root>/latest_<kind>``
links to the newest. Each new directory prunes its kind down to the newest :data:`KEEP`; the
directory of a process still alive (the pid in its name) is never removed.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import pathlib
import re
import shutil
from collections.abc import Iterator, Mapping

from fjm_control.ros.lifeline import alive

ROOT_ENV = "FJM_LOG_DIR"
KEEP = 20
"""Directories of one kind kept under the root (the newest)."""
_NAME = re.compile(r"^(?P<kind>[a-z0-9_]+)-(?P<stamp>\d{8}-\d{6})-(?P<pid>\d+)(?:-(?P<n>\d+))?$")


def ros_log_dir(environ: Mapping[str, str] | None = None) -> pathlib.Path:
    """ROS's log directory, as rcl_logging finds it."""
    env = os.environ if environ is None else environ
    if env.get("ROS_LOG_DIR"):
        return pathlib.Path(env["ROS_LOG_DIR"]).expanduser()
    if env.get("ROS_HOME"):
        return pathlib.Path(env["ROS_HOME"]).expanduser() / "log"
    return pathlib.Path("~/.ros/log").expanduser()


def log_root(environ: Mapping[str, str] | None = None) -> pathlib.Path:
    """The root of every run directory (module docstring)."""
    env = os.environ if environ is None else environ
    if env.get(ROOT_ENV):
        return pathlib.Path(env[ROOT_ENV]).expanduser()
    return ros_log_dir(env) / "fjm"


def prune(root: pathlib.Path, kind: str, keep: int = KEEP) -> list[pathlib.Path]:
    """Remove all but the newest ``keep`` directories of ``kind`` under ``root``, never one whose
    process is alive (this one's included); the directories removed."""
    mine: list[tuple[str, pathlib.Path, int]] = []
    for p in root.glob(f"{kind}-*"):
        m = _NAME.match(p.name)
        if m and m["kind"] == kind and p.is_dir() and not p.is_symlink():
            mine.append((m["stamp"] + f"{int(m['n'] or 0):04d}", p, int(m["pid"])))
    mine.sort()
    removed = []
    for _, path, pid in mine[:max(0, len(mine) - keep)]:
        if pid != os.getpid() and not alive(pid):
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    return removed


def new_dir(kind: str, environ: Mapping[str, str] | None = None, keep: int = KEEP,
            link: bool = True) -> pathlib.Path:
    """A new directory for a run of ``kind`` under :func:`log_root`, linked as ``latest_<kind>``
    (with ``link``); older ones pruned (:func:`prune`)."""
    if not re.fullmatch(r"[a-z0-9_]+", kind):
        raise ValueError(f"a log kind is lower-case letters, digits and _, got {kind!r}")
    root = log_root(environ)
    root.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    for n in range(1000):
        path = root / f"{kind}-{stamp}-{os.getpid()}" if n == 0 else root / f"{kind}-{stamp}-{os.getpid()}-{n}"
        try:
            path.mkdir()
            break
        except FileExistsError:
            continue
    else:
        raise RuntimeError(f"no free run directory for {kind} in {root}")
    if link:
        with contextlib.suppress(OSError):
            tmp = root / f".latest_{kind}.{os.getpid()}"
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(path.name)
            os.replace(tmp, root / f"latest_{kind}")
    prune(root, kind, keep)
    return path


@contextlib.contextmanager
def scratch(kind: str) -> Iterator[pathlib.Path]:
    """A new run directory of ``kind`` (:func:`new_dir`): removed when the block ends normally,
    kept (for its logs) when it raises; one left by a killed process is pruned later."""
    d = new_dir(kind, link=False)
    yield d
    shutil.rmtree(d, ignore_errors=True)
