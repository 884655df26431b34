"""fjm_control/ros/lifeline.py: a child tied to its launcher ends when the launcher ends, however
it ends; one that nobody asked to tie, or whose variable is stale, is tied to nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import psutil
import pytest

from rosgraph import still_running

from fjm_control.ros import lifeline

TIE = "from fjm_control.ros import lifeline; print(lifeline.tie(), flush=True)"
GONE_S = 30.0
"""s a test waits for a process the kernel has signalled to be gone (a loaded machine's bound)."""


def _dead_pid() -> int:
    p = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                       check=True)
    return int(p.stdout)


@pytest.mark.parametrize("case, want", [("unset", lifeline.UNTIED), ("parent", lifeline.TIED),
                                        ("dead", lifeline.GONE), ("live other", lifeline.UNTIED),
                                        ("garbage", lifeline.UNTIED), ("reused pid", lifeline.GONE)])
def test_tie_tells_tied_untied_and_gone_apart(case, want):
    env = {k: v for k, v in os.environ.items() if k != lifeline.ENV}
    started = lifeline.start_time
    value = {"unset": None, "parent": f"{os.getpid()}:{started(os.getpid())}",
             "dead": f"{_dead_pid()}:1", "live other": f"{os.getppid()}:{started(os.getppid())}",
             "garbage": "12ab", "reused pid": f"{os.getppid()}:1"}[case]
    if value is not None:
        env[lifeline.ENV] = value
    code = TIE + "; import os; print(os.environ.get('FJM_LAUNCHER_PID'))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.stdout.split("\n")[:2] == [want, "None"], out.stderr


LAUNCHER = textwrap.dedent("""
    import subprocess, sys, time
    from fjm_control.ros import lifeline
    child = subprocess.Popen(sys.argv[1:], env=lifeline.child_env())
    print(child.pid, flush=True)
    time.sleep(600)
""")


@pytest.fixture
def launch():
    """Start a launcher process that starts ``cmd`` tied to itself: (launcher, child pid); both
    killed at the end of the test whatever happened."""
    started: list[tuple[subprocess.Popen, int]] = []

    def start(cmd: list[str]) -> tuple[subprocess.Popen, int]:
        launcher = subprocess.Popen([sys.executable, "-c", LAUNCHER, *cmd], stdout=subprocess.PIPE, text=True)
        started.append((launcher, int(launcher.stdout.readline())))
        return started[-1]

    yield start
    for launcher, child in started:
        for pid in (launcher.pid, child):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        launcher.wait()


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM, signal.SIGHUP])
def test_a_tied_child_ends_with_its_launcher(how, tmp_path, launch):
    ready = tmp_path / "ready"
    child_code = TIE + f"; open({str(ready)!r}, 'w').close(); import time; time.sleep(600)"
    launcher, child = launch([sys.executable, "-c", child_code])
    proc = psutil.Process(child)
    end = time.monotonic() + GONE_S
    while not ready.exists() and time.monotonic() < end:
        time.sleep(0.02)
    assert ready.exists()
    launcher.send_signal(how)
    launcher.wait(timeout=60)
    assert still_running([proc], GONE_S) == []


def test_the_wrapper_ties_a_command_that_is_not_an_fjm_entry_point(launch):
    launcher, child = launch(lifeline.wrap(["sleep", "600"]))
    proc = psutil.Process(child)
    end = time.monotonic() + GONE_S
    while proc.name() != "sleep" and time.monotonic() < end:
        time.sleep(0.02)
    assert proc.name() == "sleep"
    launcher.kill()
    launcher.wait(timeout=60)
    assert still_running([proc], GONE_S) == []


@pytest.mark.parametrize("reaped", [True, False])
def test_a_launcher_that_died_before_the_child_tied_stops_the_child(tmp_path, launch, reaped):
    """The child ties only after the launcher is dead (a launcher killed between fork and exec,
    or during the child's start-up): it finds its parent is no longer the launcher, also while
    the dead launcher is a zombie its own parent has not reaped yet."""
    go = tmp_path / "go"
    child_code = (f"import os, time\nwhile not os.path.exists({str(go)!r}): time.sleep(0.01)\n" + TIE)
    out = tmp_path / "out"
    launcher, child = launch(["sh", "-c", f'exec "$0" -c "$1" > {out}', sys.executable, child_code])
    proc = psutil.Process(child)
    launcher.kill()
    if reaped:
        launcher.wait(timeout=60)
    else:
        end = time.monotonic() + GONE_S
        while psutil.Process(launcher.pid).status() != psutil.STATUS_ZOMBIE and time.monotonic() < end:
            time.sleep(0.01)
        assert psutil.Process(launcher.pid).status() == psutil.STATUS_ZOMBIE
    go.touch()
    assert still_running([proc], GONE_S) == []
    assert out.read_text().strip() == lifeline.GONE


def test_the_wrapper_without_a_command_says_how_to_use_it():
    p = subprocess.run([sys.executable, "-m", "fjm_control.ros.lifeline"], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and "usage" in p.stderr
