"""fjm_control/io/mcap_stream.py against the mcap library's own stream reader: the same records
from a closed file, and from every cut of an unclosed one the complete records before the cut."""

from __future__ import annotations

import io
import pathlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Metadata, Schema

from fjm_control.core.topics import JOINT_STATES, REFERENCE
from fjm_control.io.bag import LATCHED_QOS_SPEC, LOOP_QOS_SPEC, BagWriter
from fjm_control.io.mcap_stream import MAGIC, McapStreamError, metadata_record, scan


def _write(path: pathlib.Path, n: int, close: bool) -> BagWriter:
    w = BagWriter(path, chunk_s=0.05)
    w.set_custom("fjm.control_duration_s", "2.0")
    w.add_topic(REFERENCE, "std_msgs/msg/Float64MultiArray", [LATCHED_QOS_SPEC])
    w.add_topic(JOINT_STATES, "sensor_msgs/msg/JointState", [LOOP_QOS_SPEC])
    w.write(REFERENCE, 1, w.multi_array([0.0, 0.0, 1.0, 0.5], [("step", 2, 4), ("pair", 2, 2)]))
    for k in range(n):
        w.write(JOINT_STATES, 10**9 + k * 1_000_000,
                w.joint_state(k * 1_000_000, ["hub", "deflection"], [0.01 * k, -0.002 * k], [0.1, 0.2], [1.5, 0.0]))
    if close:
        w.close()
    return w


def _oracle(data: bytes) -> tuple[list, list, list, list]:
    """Schemas and channels (by id: a closed file repeats them in its summary), messages and
    metadata the mcap library streams from ``data`` before it stops (at the end or at a record it
    cannot complete)."""
    schemas, channels, messages, metadata = {}, {}, [], []
    try:
        for r in StreamReader(io.BytesIO(data), skip_magic=False).records:
            if isinstance(r, Schema):
                schemas[r.id] = (r.id, r.name, r.encoding, bytes(r.data))
            elif isinstance(r, Channel):
                channels[r.id] = (r.id, r.schema_id, r.topic, r.message_encoding, dict(r.metadata))
            elif isinstance(r, Message):
                messages.append((r.channel_id, r.log_time, r.publish_time, bytes(r.data)))
            elif isinstance(r, Metadata):
                metadata.append((r.name, dict(r.metadata)))
    except Exception:
        pass
    return list(schemas.values()), list(channels.values()), messages, metadata


def _mine(path: pathlib.Path) -> tuple[list, list, list, list]:
    s = scan(path)
    return ([(x.id, x.name, x.encoding, x.data) for x in s.schemas.values()],
            [(c.id, c.schema_id, c.topic, c.message_encoding, c.metadata) for c in s.channels.values()],
            [(m.channel_id, m.log_time, m.publish_time, m.data) for m in s.messages], s.metadata)


_FILES: dict[str, bytes] = {}


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, bytes]:
    if not _FILES:
        d = tmp_path_factory.mktemp("mcap")
        _write(d / "closed", 600, close=True)
        _write(d / "open", 600, close=False)
        _FILES.update(closed=(d / "closed" / "closed.mcap").read_bytes(), open=(d / "open" / "open.mcap").read_bytes())
    return _FILES


def test_a_closed_file_streams_as_the_mcap_library_streams_it(files, tmp_path):
    path = tmp_path / "f.mcap"
    path.write_bytes(files["closed"])
    assert _mine(path) == _oracle(files["closed"])
    s = scan(path)
    assert s.closed and s.stopped is None and len(s.messages) == 601
    assert [name for name, _ in s.metadata][-1] == "rosbag2"


def test_every_cut_of_an_unclosed_file_keeps_the_complete_records_before_it(files, tmp_path):
    whole = _mine_bytes(files["open"], tmp_path / "whole.mcap")

    @settings(max_examples=80, deadline=None, database=None)
    @given(cut=st.integers(8, len(files["open"])))
    def check(cut: int) -> None:
        data = files["open"][:cut]
        mine = _mine_bytes(data, tmp_path / "cut.mcap")
        assert mine == _oracle(data)
        assert mine[2] == whole[2][:len(mine[2])]

    check()


def _mine_bytes(data: bytes, path: pathlib.Path) -> tuple[list, list, list, list]:
    path.write_bytes(data)
    return _mine(path)


def test_an_unclosed_file_holds_the_recording_record_and_every_flushed_chunk(files, tmp_path):
    path = tmp_path / "f.mcap"
    path.write_bytes(files["open"])
    s = scan(path)
    assert not s.closed and s.stopped is None and s.complete_bytes == s.size
    assert s.metadata[-1] == ("fjm.recording", {"bag_version": "9", "distro": "kilted",
                                                "custom.fjm.control_duration_s": "2.0"})
    stamps = [m.log_time for m in s.messages[1:]]
    assert stamps == [10**9 + k * 1_000_000 for k in range(len(stamps))] and 500 < len(stamps) < 600


def test_a_zero_filled_tail_stops_the_read_and_keeps_what_came_before(files, tmp_path):
    path = tmp_path / "f.mcap"
    path.write_bytes(files["open"] + bytes(4096))
    s = scan(path)
    assert "0x00" in s.stopped and s.complete_bytes == len(files["open"])
    assert len(s.messages) == len(_mine_bytes(files["open"], tmp_path / "whole.mcap")[2])


def test_a_private_record_is_skipped_as_the_specification_says(files, tmp_path):
    data = files["closed"]
    header_end = 8 + 9 + int.from_bytes(data[9:17], "little")
    private = bytes([0x80]) + (3).to_bytes(8, "little") + b"abc"
    path = tmp_path / "f.mcap"
    path.write_bytes(data[:header_end] + private + data[header_end:])
    assert _mine(path) == _oracle(path.read_bytes())
    assert scan(path).closed


def test_a_file_with_zstd_chunks_streams_as_the_mcap_library_streams_it(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    w = Writer(tmp_path / "z", version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    conn = w.add_connection(JOINT_STATES, "sensor_msgs/msg/JointState", typestore=store)
    Msg, Header, Time = (store.types[t] for t in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                                  "builtin_interfaces/msg/Time"))
    import numpy as np

    for k in range(300):
        m = Msg(header=Header(stamp=Time(sec=k, nanosec=0), frame_id=""), name=["hub"],
                position=np.array([0.1 * k]), velocity=np.array([], dtype=float), effort=np.array([], dtype=float))
        w.write(conn, k, store.serialize_cdr(m, conn.msgtype))
    w.close()
    path = tmp_path / "z" / "z.mcap"
    mine = _mine(path)
    assert mine == _oracle(path.read_bytes()) and len(mine[2]) == 300


def test_a_file_that_is_not_mcap_is_refused(tmp_path):
    path = tmp_path / "f.mcap"
    path.write_bytes(b"not an mcap file at all")
    with pytest.raises(McapStreamError, match="not an MCAP file"):
        scan(path)
    path.write_bytes(MAGIC + b"\x01\x40")
    s = scan(path)
    assert s.messages == [] and "cut short" in s.stopped


def test_a_metadata_record_reads_back_through_the_mcap_library():
    entries = {"bag_version": "9", "custom.k": "välue"}
    record = metadata_record("fjm.recording", entries)
    header = bytes([0x01]) + (12).to_bytes(8, "little") + (4).to_bytes(4, "little") + b"ros2" + bytes(4)
    *_, metadata = _oracle(MAGIC + header + record)
    assert metadata == [("fjm.recording", entries)]
