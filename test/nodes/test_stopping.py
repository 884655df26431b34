"""Stopping is safe however it happens: ``fjm run`` and the bench's stall part leave no process
behind when they are signalled or killed, and the bag is closed.

Every assertion is on process tables, exit codes, logs and the messages recorded; no test
judges a wall-clock time.
"""

from __future__ import annotations

import signal
import subprocess
import sys

import psutil
import pytest
from rosgraph import BIN, STOP_S, bag_grows, env_for, logs_say_ready, new_domain, still_running, wait_until

from fjm_control.ros.spin import DRAIN_LIMIT_S, LOST_GRACE_S

START_S = 120.0
"""s a graph gets to come up on a loaded machine (every node logs ``ready``, the bag grows)."""
GONE_S = STOP_S + LOST_GRACE_S + DRAIN_LIMIT_S
"""s the nodes of a launcher that died may take to stop: each waits up to ``LOST_GRACE_S`` for its
sources, the recorder drains up to ``DRAIN_LIMIT_S``, then a teardown within ``STOP_S``."""
GRAPH = ("plant_sim", "reference", "pd_flc", "nc_flc", "mixer", "recorder")


@pytest.mark.parametrize("how", ["SIGHUP", "SIGTERM", "SIGKILL"])
def test_fjm_run_signalled_mid_run_leaves_no_process_and_a_closed_bag(tmp_path, how):
    """SIGHUP and SIGTERM stop the run in order (exit 128 + signal), the plant after its
    command sources, the recorder last; SIGKILL gives ``fjm run`` no say: each node has its
    launcher's death signal (fjm_control/ros/lifeline.py) and stops, the plant once its command
    sources are quiet and a sample has reported the watchdog's 0 V, the recorder once every
    stream it records is quiet. Either way the bag is closed and ends at 0 V, and no process of
    the run is left once the teardown bound has passed."""
    from fjm_control.io.bag import read_bag

    sig = getattr(signal, how)
    env = env_for(new_domain(), tmp_path)
    out, bag = tmp_path / "run", tmp_path / "bag"
    with open(tmp_path / "fjm_run.log", "w") as log:
        run = subprocess.Popen([str(BIN / "fjm"), "run", "--scheme", "pd_flc_flc", "--duration", "600",
                                "--out", str(out), "--bag", str(bag)], env=env, stdout=log, stderr=subprocess.STDOUT)
    text = (tmp_path / "fjm_run.log").read_text
    try:
        wait_until(lambda: logs_say_ready(out / "logs", GRAPH) and bag_grows(bag), START_S, "the graph running", text)
        nodes = psutil.Process(run.pid).children(recursive=True)
        assert sorted(p.name() for p in nodes) == sorted(GRAPH), nodes
        run.send_signal(sig)
        run.wait(timeout=len(nodes) * STOP_S)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == (-sig if sig == signal.SIGKILL else 128 + sig), text()
    assert still_running(nodes, GONE_S) == [], [p.name() for p in nodes if p.is_running()]
    assert (bag / "metadata.yaml").exists(), (out / "logs" / "recorder.log").read_text()[-2000:]
    joints = read_bag(bag).joints
    assert len(joints) > 0
    if sig == signal.SIGKILL:
        for node in ("plant_sim", "recorder"):
            log = (out / "logs" / f"{node}.log").read_text()
            assert "launcher gone: stopping, its sources quiet" in log, log[-2000:]
    else:
        assert f"stopped by {how}; all nodes stopped, bag {bag} closed" in text()
    assert joints.values[-1, 4] == 0.0, joints.values[-5:, 4]


def test_the_bench_stall_part_killed_mid_part_leaves_no_process(tmp_path):
    """``fjm bench``'s stall graph (six nodes at SCHED_FIFO where permitted) outlives no kill of
    the bench: its nodes are tied to it. Its logs go to the run directory, none to /tmp."""
    from fjm_control.bench.stalls import NODES

    env = env_for(new_domain(), tmp_path)
    (tmp_path / "tmp").mkdir()
    env["TMPDIR"] = str(tmp_path / "tmp")
    code = ("from fjm_control.ros import lifeline; lifeline.tie(); "
            "from fjm_control.bench.stalls import StallSpec, measure; "
            "measure(StallSpec('udp', kills=1, startup_s=600.0))")
    bench = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    logs = tmp_path / "fjm_logs"
    try:
        wait_until(lambda: any(logs_say_ready(d, NODES, ".0.log") for d in logs.glob("stalls_udp-*")), START_S,
              "the stall graph running")
        nodes = psutil.Process(bench.pid).children(recursive=True)
        assert sorted(p.name() for p in nodes) == sorted(NODES), nodes
        bench.kill()
        bench.wait(timeout=60)
    finally:
        if bench.poll() is None:
            bench.kill()
            bench.wait()
    assert still_running(nodes, GONE_S) == [], [p.name() for p in nodes if p.is_running()]
    assert list((tmp_path / "tmp").iterdir()) == []
