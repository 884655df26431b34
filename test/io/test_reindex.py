"""fjm_control/io/reindex.py and ``fjm reindex``: a bag left unclosed by a recorder that died
opens again with every message that reached the disk, its metadata restored, its original bytes
kept; what a crash can lose spans less than the writer's ``chunk_s`` of log time."""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import shutil

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from fjm_control.core.topics import CMD_PREFIX, JOINT_STATES, REFERENCE
from fjm_control.io.bag import CONTROL_DURATION_KEY, LATCHED_QOS_SPEC, LOOP_QOS_SPEC, BagError, BagWriter, read_bag
from fjm_control.io.mcap_stream import scan
from fjm_control.io.reindex import reindex
from fjm_control.tools.reindex import main as reindex_main

T0 = 1_765_000_000_000_000_000


def _writer(path: pathlib.Path, storage: str = "mcap", chunk_s: float | None = 0.1) -> BagWriter:
    w = BagWriter(path, storage, chunk_s=chunk_s)
    w.set_custom(CONTROL_DURATION_KEY, "3.0")
    w.add_topic(REFERENCE, "std_msgs/msg/Float64MultiArray", [LATCHED_QOS_SPEC])
    w.add_topic(JOINT_STATES, "sensor_msgs/msg/JointState", [LOOP_QOS_SPEC])
    w.add_topic(CMD_PREFIX + "pd_flc", "sensor_msgs/msg/JointState", [LOOP_QOS_SPEC])
    w.write(REFERENCE, T0, w.multi_array([0.0, 0.0, T0 * 1e-9, 0.87], [("step", 2, 4), ("pair", 2, 2)]))
    return w


def _sample(w: BagWriter, k: int, log_ns: int) -> None:
    ns = T0 + k * 1_000_000
    w.write(JOINT_STATES, log_ns, w.joint_state(ns, ["hub", "deflection"], [1e-3 * k, -1e-4 * k], [0.0, 0.0],
                                                [0.5, 0.0]))
    w.write(CMD_PREFIX + "pd_flc", log_ns + 1000, w.joint_state(ns, ["hub"], [], [], [0.5]))


def _crash_copy(bag: pathlib.Path, dest: pathlib.Path) -> pathlib.Path:
    """The bag directory as a kill -9 would leave it now: every file as the system has it."""
    shutil.copytree(bag, dest)
    return dest


def _log_times(path: pathlib.Path) -> list[int]:
    return [m.log_time for m in scan(path).messages]


def test_what_a_crash_loses_spans_less_than_chunk_s_of_log_time(tmp_path):
    """A kill after any write: the file then holds a prefix of the messages written, and the
    ones missing all arrived less than ``chunk_s`` before the newest (log times as arguments)."""
    chunk_ns = 100_000_000
    w = _writer(tmp_path / "b", chunk_s=chunk_ns * 1e-9)
    path = tmp_path / "b" / "b.mcap"
    written = [T0]
    rng = np.random.default_rng(7)
    log, size, have = T0, -1, []
    for k in range(1500):
        log += int(rng.choice([200_000, 1_000_000, 3_000_000, 40_000_000]))
        _sample(w, k, log)
        written += [log, log + 1000]
        if path.stat().st_size != size:
            size = path.stat().st_size
            have = _log_times(path)
        assert have == written[:len(have)]
        if len(have) < len(written):
            assert written[-1] - written[len(have)] < chunk_ns
    w.close()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_an_unclosed_bag_reopens_with_its_messages_metadata_and_qos(tmp_path, storage):
    w = _writer(tmp_path / "b", storage)
    for k in range(2000):
        _sample(w, k, T0 + k * 1_000_000 + 50_000)
    crashed = _crash_copy(tmp_path / "b", tmp_path / "crashed")
    w.close()
    with pytest.raises(BagError, match="fjm reindex"):
        read_bag(crashed)
    originals = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in crashed.iterdir()}
    report = reindex(crashed)
    run, full = read_bag(crashed), read_bag(tmp_path / "b")
    n = len(run.joints)
    assert 1800 <= n < 2000 and report.per_topic[JOINT_STATES] == n
    np.testing.assert_array_equal(run.joints.stamp_ns, full.joints.stamp_ns[:n])
    np.testing.assert_array_equal(run.joints.values, full.joints.values[:n])
    assert report.last_stamp_ns[JOINT_STATES] == int(run.joints.stamp_ns[-1])
    assert run.control_duration == 3.0 and run.schedule == full.schedule
    meta = yaml.safe_load((crashed / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]["durability"]
           for t in meta["topics_with_message_count"]}
    assert qos[REFERENCE] == "transient_local" and qos[JOINT_STATES] == "volatile"
    for name, digest in originals.items():
        kept = crashed / (name.replace(".db3", ".db3.orig") if ".db3" in name else name + ".orig")
        assert hashlib.sha256(kept.read_bytes()).hexdigest() == digest, name


def test_a_reindexed_mcap_file_reads_with_the_mcap_librarys_seeking_reader(tmp_path):
    w = _writer(tmp_path / "b")
    for k in range(500):
        _sample(w, k, T0 + k * 1_000_000)
    crashed = _crash_copy(tmp_path / "b", tmp_path / "crashed")
    reindex(crashed)
    with open(crashed / "crashed.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        decoded = [(c.topic, msg) for _, c, _, msg in reader.iter_decoded_messages(topics=[JOINT_STATES])]
    assert summary is not None and summary.statistics.message_count == len(scan(crashed / "crashed.mcap").messages)
    assert decoded and decoded[-1][1].name == ["hub", "deflection"]


def test_a_file_cut_inside_a_chunk_keeps_the_chunks_before_it(tmp_path):
    w = _writer(tmp_path / "b")
    for k in range(1000):
        _sample(w, k, T0 + k * 1_000_000)
    crashed = _crash_copy(tmp_path / "b", tmp_path / "crashed")
    w.close()
    f = crashed / "b.mcap"
    whole = _log_times(f)
    f.write_bytes(f.read_bytes()[:-500])
    report = reindex(crashed)
    assert report.stopped and "cut short" in report.stopped[0]
    assert _log_times(crashed / "crashed.mcap") == whole[:report.messages]


def test_a_bag_that_holds_a_backup_already_is_left_as_it_is(tmp_path):
    w = _writer(tmp_path / "b")
    _sample(w, 0, T0)
    w.flush()
    crashed = _crash_copy(tmp_path / "b", tmp_path / "crashed")
    (crashed / "b.mcap.orig").write_bytes(b"an earlier original")
    before = sorted((p.name, p.read_bytes()) for p in crashed.iterdir())
    with pytest.raises(BagError, match="b.mcap.orig already"):
        reindex(crashed)
    assert sorted((p.name, p.read_bytes()) for p in crashed.iterdir()) == before


def test_a_closed_bag_or_an_empty_directory_is_refused_with_the_reason(tmp_path):
    w = _writer(tmp_path / "b")
    w.close()
    with pytest.raises(BagError, match="closed already"):
        reindex(tmp_path / "b")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="no .mcap or .db3"):
        reindex(tmp_path / "empty")
    with pytest.raises(BagError, match="no bag"):
        reindex(tmp_path / "missing")


def test_fjm_reindex_says_what_it_recovered(tmp_path, capsys):
    w = _writer(tmp_path / "b")
    for k in range(700):
        _sample(w, k, T0 + k * 1_000_000)
    crashed = _crash_copy(tmp_path / "b", tmp_path / "crashed")
    assert reindex_main([str(crashed), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["per_topic"][JOINT_STATES] == len(read_bag(crashed).joints) and out["stopped"] == []
    assert reindex_main([str(crashed)]) == 2
    assert "closed already" in capsys.readouterr().err
    assert not any(p.name.startswith(".crashed.reindex") for p in tmp_path.iterdir())
    assert os.path.exists(crashed / "b.mcap.orig")
