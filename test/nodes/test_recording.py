"""The recorder and ``fjm run --bag`` as real processes; every bag read by two independent readers."""

from __future__ import annotations

import glob
import json
import signal
import subprocess
import time

import numpy as np
import pytest

from fjm_control.io.bag import read_bag
from fjm_control.offline.evaluation import reference_modes
from fjm_control.tools.report import analyse
from fjm_control.tools.reproduce import run_all
from fjm_control.core.topics import CMD_PREFIX, JOINT_STATES, REFERENCE, VOLTAGE_CMD

from rosgraph import BIN, CLEAN_EXITS, STOP_S, Probe, env_for, new_domain

METRIC_KEYS = ("rise_time_s", "settling_time_s", "overshoot_pct", "max_abs_deflection_deg")


def mcap_messages(bag) -> dict[str, list]:
    """Topic -> decoded messages, read with ``mcap`` + ``mcap-ros2-support`` (not rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    (path,) = glob.glob(str(bag / "*.mcap"))
    with open(path, "rb") as f:
        for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            out.setdefault(channel.topic, []).append(msg)
    return out


def _stop(proc: subprocess.Popen, log) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        assert proc.wait(timeout=STOP_S) in CLEAN_EXITS, log.read_text()
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError("recorder did not stop on SIGINT:\n" + log.read_text())


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_recorder_stores_exactly_what_was_published(tmp_path, storage):
    """Published as the plant publishes (1 kHz, its 1000-deep writer history); a burst into a
    keep-last-10 writer loses samples in the writer, before the recorder sees them."""
    domain = new_domain()
    env = env_for(domain, tmp_path)
    bag = tmp_path / "bag"
    log = tmp_path / "recorder.log"
    proc = subprocess.Popen([str(BIN / "recorder"), "--ros-args", "-p", f"output:={bag}",
                             "-p", f"storage:={storage}", "-p", "flush_period:=0.2"],
                            env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from fjm_control.ros.messages import hub_message, set_stamp_ns
    from fjm_control.ros.qos import LATCHED_QOS, PUBLISH_QOS

    probe = Probe(domain)
    rng = np.random.default_rng(7)
    sent: dict[str, list] = {JOINT_STATES: [], CMD_PREFIX + "pd_flc": [], VOLTAGE_CMD: []}
    try:
        pubs = {t: probe.node.create_publisher(JointState, t, PUBLISH_QOS) for t in sent}
        ref = probe.node.create_publisher(Float64MultiArray, REFERENCE, LATCHED_QOS)
        assert probe.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), 30.0), \
            log.read_text()
        sched = Float64MultiArray()
        sched.data = [0.0, 0.0, 12.5, 0.8726646259971648]
        ref.publish(sched)
        start = time.monotonic()
        for k in range(1500):
            time.sleep(max(0.0, start + k * 1e-3 - time.monotonic()))
            ns = 1_765_000_000_000_000_000 + k * 1_000_000 + int(rng.integers(0, 999))
            js = JointState()
            set_stamp_ns(js.header.stamp, ns)
            js.name = ["hub", "deflection"]
            js.position, js.velocity = rng.normal(size=2).tolist(), rng.normal(size=2).tolist()
            js.effort = [float(rng.normal() * 100), 0.0]
            pubs[JOINT_STATES].publish(js)
            sent[JOINT_STATES].append(js)
            stamp = js.header.stamp
            for t in (CMD_PREFIX + "pd_flc", VOLTAGE_CMD):
                m = hub_message(stamp, effort=float(rng.normal() * 50))
                pubs[t].publish(m)
                sent[t].append(m)
            if k % 50 == 0:
                probe.executor.spin_once(timeout_sec=0.001)
        probe.spin_until(lambda: False, 1.5)
    finally:
        _stop(proc, log)
        probe.close(gone=("recorder",))
    r = read_bag(bag)
    assert r.storage == storage
    assert r.topics[JOINT_STATES][1] == 1500 and r.topics[REFERENCE][1] == 1
    want = np.array([[*m.position, *m.velocity, m.effort[0]] for m in sent[JOINT_STATES]])
    np.testing.assert_array_equal(r.joints.values, want)
    np.testing.assert_array_equal(r.commands["pd_flc"].values, [m.effort[0] for m in sent[CMD_PREFIX + "pd_flc"]])
    np.testing.assert_array_equal(r.voltage_cmd.values, [m.effort[0] for m in sent[VOLTAGE_CMD]])
    assert r.schedule.times == (0.0, 12.5)
    if storage == "mcap":
        other = mcap_messages(bag)
        assert {t: len(v) for t, v in other.items()} == {JOINT_STATES: 1500, CMD_PREFIX + "pd_flc": 1500,
                                                         VOLTAGE_CMD: 1500, REFERENCE: 1}
        for got, m in zip(other[JOINT_STATES], sent[JOINT_STATES]):
            assert (got.header.stamp.sec, got.header.stamp.nanosec) == (m.header.stamp.sec, m.header.stamp.nanosec)
            assert list(got.name) == list(m.name)
            assert list(got.position) == list(m.position) and list(got.velocity) == list(m.velocity)
            assert list(got.effort) == list(m.effort)
        assert list(other[REFERENCE][0].data) == list(sched.data)
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    assert qos[REFERENCE][0]["durability"] == "transient_local"
    assert qos[JOINT_STATES][0]["reliability"] == "reliable"


def test_recorder_refuses_bad_parameters_and_an_existing_bag(tmp_path):
    env = env_for(new_domain(), tmp_path)
    (tmp_path / "old").mkdir()
    cases = [(["-p", "storage:=tape"], "storage"), (["-p", f"output:={tmp_path / 'old'}"], "exists already"),
             (["-p", "topics:=[/fjm/nothing]"], "not an fjm topic"),
             (["-p", "flush_period:=0.0"], "flush_period")]
    for args, text in cases:
        p = subprocess.run([str(BIN / "recorder"), "--ros-args", *args], env=env, capture_output=True,
                           text=True, timeout=60)
        assert p.returncode == 2, (args, p.stdout, p.stderr)
        assert text in p.stderr, (args, p.stderr)
    assert list((tmp_path / "old").iterdir()) == []


@pytest.mark.parametrize("args, nicer", [([], 0), (["-p", "niceness:=10"], 10)])
def test_the_recorder_process_runs_nicer_than_it_was_started(args, nicer, tmp_path):
    """``niceness`` (default 0) is added to the niceness the recorder started with, once it is
    ready; a value out of 0-19 is refused (the range test of every parameter)."""
    import os

    env = env_for(new_domain(), tmp_path)
    log = tmp_path / "recorder.log"
    proc = subprocess.Popen([str(BIN / "recorder"), "--ros-args", "-p", f"output:={tmp_path / 'bag'}", *args],
                            env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while "ready" not in log.read_text() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "ready" in log.read_text(), log.read_text()
        assert os.getpriority(os.PRIO_PROCESS, proc.pid) == min(19, os.getpriority(os.PRIO_PROCESS, 0) + nicer)
    finally:
        _stop(proc, log)


LOCKSTEP_S = 3.0
"""s of the recorded lock-step run: the step settles and the residual's modes are resolved."""


@pytest.fixture(scope="module")
def lockstep_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lockstep")
    env = env_for(new_domain(), tmp)
    bag = tmp / "bag"
    p = subprocess.run([str(BIN / "fjm"), "run", "--scheme", "pd_flc_flc", "--lockstep",
                        "--duration", str(LOCKSTEP_S), "--bag", str(bag), "--out", str(tmp / "out"), "--json"],
                       env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return bag, json.loads(p.stdout), np.load(tmp / "out" / "pd_flc_flc.npz")


def test_a_recorded_lockstep_run_reports_the_metrics_of_fjm_reproduce(lockstep_bag):
    bag, result, _ = lockstep_bag
    summary = result["run"]["bag"]
    assert summary["joint_states_missing"] == 0, summary
    r = read_bag(bag)
    got = analyse(r, reference_modes(1e-3))["schemes"]["pd_flc_flc"]
    _, want = run_all(duration=LOCKSTEP_S)
    want = want["pd_flc_flc"]
    for k in METRIC_KEYS:
        assert got[k] == pytest.approx(want[k], rel=1e-12, abs=1e-12), k
    for a, b in zip(got["modes"], want["modes"]):
        assert a["freq_hz"] == pytest.approx(b["freq_hz"], rel=1e-12)
        assert a["magnitude_db"] == pytest.approx(b["magnitude_db"], rel=1e-9)


def test_the_report_of_a_runs_bag_equals_the_runs_own_metrics(lockstep_bag):
    """One window and one mode convention: ``fjm report`` on the bag of an ``fjm run`` prints the
    run's own numbers, to the last digit, from the same samples."""
    bag, result, _ = lockstep_bag
    r = read_bag(bag)
    assert r.control_duration == LOCKSTEP_S
    rep = analyse(r)
    assert rep["schemes"]["pd_flc_flc"] == result["schemes"]["pd_flc_flc"]
    assert rep["steps"][0]["window_ns"] == result["run"]["window_ns"]
    assert rep["steps"][0]["samples"] == result["run"]["samples"]


def test_both_readers_decode_the_graph_bag_alike_and_as_the_graph_published(lockstep_bag):
    bag, _, npz = lockstep_bag
    r = read_bag(bag)
    np.testing.assert_array_equal(r.joints.stamp_ns, npz["stamp_ns"])
    np.testing.assert_array_equal(r.joints.values, npz["data"][:, [0, 1, 2, 3, 4]])
    other = mcap_messages(bag)
    assert {t: len(v) for t, v in other.items()} == {t: n for t, (_, n) in r.topics.items()}
    rows = {}
    for m in other[JOINT_STATES]:
        rows[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = (*m.position, *m.velocity, m.effort[0])
    keys = sorted(rows)
    np.testing.assert_array_equal(keys, r.joints.stamp_ns)
    np.testing.assert_array_equal(np.array([rows[k] for k in keys]), r.joints.values)
    nc = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m.effort[0] for m in other[CMD_PREFIX + "nc_flc"]}
    np.testing.assert_array_equal([nc[k] for k in sorted(nc)], r.commands["nc_flc"].values)


def test_the_recorder_reads_a_joint_states_stamp_from_its_cdr_bytes():
    """Against rclpy's own serialiser: the stamp the drain watches for is the header's."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from fjm_control.core.cdr import cdr_header_stamp_ns

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = 1_797_000_123, 999_999_999
    m.name, m.effort = ["hub", "deflection"], [1.5, 0.0]
    assert cdr_header_stamp_ns(serialize_message(m)) == 1_797_000_123 * 10**9 + 999_999_999
    assert cdr_header_stamp_ns(b"\x00\x01\x00\x00") is None


def test_the_drain_waits_for_each_stamped_topic_not_only_the_joint_states(monkeypatch):
    """The recorder's callbacks and drain rule on a clock the test sets: the plant's samples
    stamped after the stop do not end the drain while a controller's answers are still arriving;
    that topic catching up, or falling quiet for drain_quiet_s, does. The latched schedule
    (unstamped) is never waited for."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from fjm_control.core.topics import JOINT_STATE_TYPE, SCHEDULE_TYPE
    from fjm_control.nodes import recorder

    class Writer:
        closed = False

        def write_cdr(self, topic, t, data):
            pass

    class Clock:
        ns = 5_000_000_000

        def now(self):
            return type("T", (), {"nanoseconds": Clock.ns})()

    clock = [100.0]
    monkeypatch.setattr(recorder.time, "monotonic", lambda: clock[0])
    node = recorder.RecorderNode.__new__(recorder.RecorderNode)
    node.types = {JOINT_STATES: JOINT_STATE_TYPE, CMD_PREFIX + "pd_flc": JOINT_STATE_TYPE, REFERENCE: SCHEDULE_TYPE}
    node.writer, node.drain_quiet_s = Writer(), 0.5
    node._drain_from_ns, node._caught_up, node._last_at = None, set(), {}
    node.get_clock = lambda: Clock()
    node._ensure = lambda topic: None
    cbs = {t: node._callback(t) for t in node.types}

    def msg(stamp_ns):
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        return serialize_message(m)

    for t in (JOINT_STATES, CMD_PREFIX + "pd_flc"):
        cbs[t](msg(4_999_000_000))
    cbs[REFERENCE](b"\x00" * 16)
    assert not node.drained()
    node.begin_drain()
    cbs[JOINT_STATES](msg(5_001_000_000))
    assert not node.drained(), "closed while pd_flc's answers before the stop were still arriving"
    clock[0] += 0.3
    cbs[CMD_PREFIX + "pd_flc"](msg(4_999_500_000))
    assert not node.drained()
    cbs[CMD_PREFIX + "pd_flc"](msg(5_001_000_000))
    assert node.drained()
    node._caught_up.discard(CMD_PREFIX + "pd_flc")
    assert not node.drained()
    clock[0] += 0.51
    assert node.drained(), "a topic quiet for drain_quiet_s is not waited for"


def test_a_recorder_that_refuses_its_parameters_ends_the_run_at_once_with_its_reason(domain, tmp_path):
    """The plant holds its first sample for the recorder: one that exits at start-up would
    otherwise keep the run waiting until its timeout."""
    from fjm_control.deploy.session import run as run_graph
    from fjm_control.deploy.spec import RunSpec

    spec = RunSpec("pd_flc", 2.0, out=tmp_path / "run", bag=tmp_path / "bag", realtime=False,
                   sets=(("recorder", "flush_period", 0.0),))
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match=r"the recorder exited with 2 before the first sample.*flush_period"):
        run_graph(spec, log=lambda s: None)
    assert time.monotonic() - t0 < 60.0
