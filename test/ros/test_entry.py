"""fjm_control/ros/entry.py: a signal at any moment of a node's start-up stops it."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest
from rosgraph import BIN, env_for, new_domain

from fjm_control.ros.entry import BLAS_THREADS, stop_signals_held

SELF_INTERRUPTING = textwrap.dedent("""
    import os, signal
    os.kill(os.getpid(), signal.SIGINT)
    from fjm_control.ros.spin import run_node, run_nodes

    def factory():
        raise SystemExit("the node was built after the signal")

    def main():
        return RUN
""")
RUNS = {"one node": 'run_node(factory, ["self_interrupting"])',
        "composed": 'run_nodes([factory, factory], ["self_interrupting"], "self_interrupting")'}


@pytest.mark.parametrize("run", RUNS)
@pytest.mark.parametrize("wrapped", [True, False])
def test_a_signal_while_the_node_module_imports_is_kept_until_run_node(tmp_path, wrapped, run):
    """Through the entry module the early SIGINT ends the run cleanly (0) before a node is built;
    without it the process fails either way (KeyboardInterrupt in the middle of an import, or, when
    Python swallows it there, the node built after the signal): which one is not deterministic."""
    (tmp_path / "self_interrupting.py").write_text(SELF_INTERRUPTING.replace("RUN", RUNS[run]))
    code = ("import sys; from fjm_control.ros.entry import _entry; sys.exit(_entry('self_interrupting:main')())"
            if wrapped else "import sys, self_interrupting; sys.exit(self_interrupting.main())")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    if wrapped:
        assert p.returncode == 0, p.stderr
    else:
        assert p.returncode != 0, (p.returncode, p.stderr)


@pytest.mark.parametrize("preset", [None, "3"])
def test_a_node_loads_blas_with_one_thread_unless_the_environment_says_otherwise(tmp_path, preset):
    (tmp_path / "blas_node.py").write_text(textwrap.dedent("""
        import os
        import numpy

        def main():
            print(os.environ["OPENBLAS_NUM_THREADS"], len(os.listdir("/proc/self/task")))
            return 0
    """))
    env = {k: v for k, v in env_for(new_domain(), tmp_path).items() if k not in BLAS_THREADS}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    code = "import sys; from fjm_control.ros.entry import _entry; sys.exit(_entry('blas_node:main')())"
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=120)
    value, threads = p.stdout.split()
    assert p.returncode == 0 and value == (preset if preset is not None else "1"), p.stderr
    if preset is None:
        assert threads == "1"


def test_every_node_executable_goes_through_the_entry_module():
    for exe in ("plant_sim", "fjm_driver", "reference", "zvdd_shaper", "pd_flc", "nc_flc", "mixer", "recorder",
                "composed"):
        assert f"from fjm_control.ros.entry import {exe}" in (BIN / exe).read_text(), exe


@pytest.mark.parametrize("delay", [0.0, 0.05, 0.1, 0.3, 0.6, 0.9, 1.2, 2.5])
def test_sigint_at_any_moment_of_start_up_ends_the_node_cleanly(tmp_path, delay):
    """Started as ``fjm run`` starts a node (stop signals held until the entry point takes them),
    a SIGINT at any moment of start-up ends it cleanly (0). Without the hold, a signal in the
    interpreter's own start-up can end it with a traceback or, rarely, be lost in CPython's import
    callbacks (docs: fjm_control/ros/entry.py), which no code of the node can prevent."""
    env = env_for(new_domain(), tmp_path)
    with stop_signals_held():
        p = subprocess.Popen([str(BIN / "zvdd_shaper")], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    try:
        out, _ = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        raise AssertionError(f"still running 60 s after a SIGINT {delay} s into start-up:\n{p.communicate()[0]}")
    assert p.returncode == 0, (p.returncode, out)


HANGING_AT_EXIT = textwrap.dedent("""
    import time

    def stuck_in_shutdown():
        print("ready", flush=True)
        while True:
            time.sleep(0.05)

    def main():
        return stuck_in_shutdown()
""")


def test_a_node_that_does_not_stop_has_its_stacks_in_its_log_before_it_is_killed(tmp_path):
    """``fjm run``'s stop_all: SIGINT and SIGTERM are only recorded by the entry point's handler,
    so a node stuck after them gets the stacks signal, prints where each thread is, then SIGKILL."""
    from fjm_control.ros import entry
    from fjm_control.deploy.processes import stop_all

    (tmp_path / "hanging.py").write_text(HANGING_AT_EXIT)
    log = tmp_path / "hanging.log"
    code = "import sys; from fjm_control.ros.entry import _entry; sys.exit(_entry('hanging:main')())"
    with open(log, "w") as f, stop_signals_held():
        p = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, stdout=f, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 30
    while "ready" not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert entry.STACKS_SIGNAL not in entry.STOP_SIGNALS
    codes = stop_all({"hanging": p}, grace=0.5)
    assert codes == {"hanging": -signal.SIGKILL}
    text = log.read_text()
    assert "stuck_in_shutdown" in text and "Current thread" in text, text


def test_a_node_whose_launcher_died_before_it_started_stops_at_once(tmp_path):
    """Its launcher named in the environment but gone (died between fork and exec): the entry
    point finds its parent is not the launcher and the node ends cleanly, never built."""
    from fjm_control.ros import lifeline

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()
    (tmp_path / "never_built.py").write_text(textwrap.dedent("""
        from fjm_control.ros.spin import run_node

        def factory():
            raise SystemExit("the node was built although its launcher was gone")

        def main():
            return run_node(factory, ["never_built"])
    """))
    env = env_for(new_domain(), tmp_path) | {lifeline.ENV: f"{dead}:1"}
    code = "import sys; from fjm_control.ros.entry import _entry; sys.exit(_entry('never_built:main', True)())"
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
