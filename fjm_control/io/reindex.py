"""``fjm reindex``'s work: a bag whose recorder died before closing it, made readable again.

A recorder killed before it closes its bag leaves the storage file and no ``metadata.yaml``; an
MCAP file also lacks its summary, and perhaps ends in a half-written chunk. :func:`reindex`
reads every complete message in file order (:mod:`fjm_control.io.mcap_stream`; sqlite3: the
committed rows), writes them with their topics, types, definitions and offered QoS into a new
bag with ``rosbags`` (summary and ``metadata.yaml`` included), restores the ``custom_data``
that the recorder wrote into the file when it started (:data:`~fjm_control.io.bag.RECORDING_RECORD`),
and keeps the original file beside it as ``<name>.orig``: its bytes are never changed.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
import shutil
import sqlite3
from collections.abc import Iterator

from fjm_control.core.cdr import cdr_header_stamp_ns
from fjm_control.core.topics import JOINT_STATE_TYPE
from fjm_control.io.bag import BAG_VERSION, RECORDING_RECORD, SQLITE_TABLE, BagError, typestore_of
from fjm_control.io.mcap_stream import McapStreamError, scan

BACKUP_SUFFIX = ".orig"


@dataclasses.dataclass(frozen=True)
class Topic:
    name: str
    msgtype: str
    msgdef: str
    encoding: str
    """``ros2msg`` or ``ros2idl``"""
    type_hash: str
    """RIHS01 hash of the type; empty when the file carries none"""
    serialization: str
    qos: str
    """the offered QoS profiles as the file holds them (YAML text)"""


@dataclasses.dataclass
class Recovered:
    """What one storage file still holds: topics by id, messages ``(topic id, log ns, data)`` in
    file order, the :data:`RECORDING_RECORD` entries, and why the read stopped (None: at the end)."""

    topics: dict[int, Topic]
    messages: list[tuple[int, int, bytes]]
    recording: dict[str, str]
    stopped: str | None
    bytes_used: int
    size: int


@dataclasses.dataclass(frozen=True)
class ReindexReport:
    """What :func:`reindex` recovered (times in ns)."""

    path: pathlib.Path
    storage: str
    messages: int
    per_topic: dict[str, int]
    first_log_ns: int | None
    last_log_ns: int | None
    last_stamp_ns: dict[str, int]
    """per topic with a header, the newest header stamp recovered"""
    backup: list[pathlib.Path]
    stopped: list[str]
    """per file, why its read stopped before the end (a record cut short by the crash)"""
    bytes_used: int
    bytes_total: int

    def as_dict(self) -> dict:
        first, last = self.first_log_ns, self.last_log_ns
        return {"path": str(self.path), "storage": self.storage, "messages": self.messages,
                "per_topic": self.per_topic, "first_log_ns": first, "last_log_ns": last,
                "last_log_s": (last - first) * 1e-9 if first is not None and last is not None else 0.0,
                "last_stamp_ns": self.last_stamp_ns, "backup": [str(p) for p in self.backup],
                "stopped": self.stopped, "bytes_used": self.bytes_used, "bytes_total": self.bytes_total}


def _custom(recording: dict[str, str]) -> dict[str, str]:
    return {k[len("custom."):]: v for k, v in recording.items() if k.startswith("custom.")}


def read_mcap(path: pathlib.Path) -> Recovered:
    """The complete messages of an MCAP file, closed or not."""
    try:
        s = scan(path)
    except McapStreamError as exc:
        raise BagError(str(exc)) from None
    topics = {}
    for cid, ch in s.channels.items():
        schema = s.schemas.get(ch.schema_id)
        if schema is None:
            continue
        topics[cid] = Topic(ch.topic, schema.name, schema.data.decode("utf-8", "replace"), schema.encoding or "ros2msg",
                            ch.metadata.get("topic_type_hash", ""), ch.message_encoding,
                            ch.metadata.get("offered_qos_profiles", ""))
    recording: dict[str, str] = {}
    for name, entries in s.metadata:
        if name == RECORDING_RECORD:
            recording = dict(entries)
    messages = [(m.channel_id, m.log_time, m.data) for m in s.messages if m.channel_id in topics]
    return Recovered(topics, messages, recording, s.stopped, s.complete_bytes, s.size)


JOURNALS = ("-journal", "-wal", "-shm")
"""Files sqlite keeps beside a database, named after it."""


def read_sqlite3(path: pathlib.Path, work: pathlib.Path) -> Recovered:
    """The committed messages of a rosbag2 sqlite3 file, read from a copy in ``work`` (with its
    journal: a transaction the crash left open is rolled back there, the original untouched)."""
    copy = work / path.name
    shutil.copyfile(path, copy)
    for suffix in JOURNALS:
        side = path.with_name(path.name + suffix)
        if side.exists():
            shutil.copyfile(side, copy.with_name(copy.name + suffix))
    try:
        con = sqlite3.connect(copy)
    except sqlite3.Error as exc:
        raise BagError(f"cannot open {path}: {exc}") from None
    try:
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if not {"topics", "messages"} <= tables:
            raise BagError(f"{path}: not a rosbag2 sqlite3 file (no topics or messages table)")
        cols = {r[1] for r in con.execute("PRAGMA table_info(topics)")}
        hash_col = "type_description_hash" if "type_description_hash" in cols else "''"
        defs: dict[str, tuple[str, str]] = {}
        if "message_definitions" in tables:
            for t, enc, text in con.execute(
                    "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"):
                defs[t] = (enc, text)
        topics = {}
        for tid, name, msgtype, fmt, qos, hsh in con.execute(
                f"SELECT id, name, type, serialization_format, offered_qos_profiles, {hash_col} FROM topics"):
            enc, text = defs.get(msgtype, ("ros2msg", ""))
            topics[tid] = Topic(name, msgtype, text, enc, hsh or "", fmt, qos or "")
        messages = [(tid, ts, bytes(data)) for tid, ts, data in
                    con.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id") if tid in topics]
        recording = {}
        if SQLITE_TABLE in tables:
            recording = {k: v for k, v in con.execute(f"SELECT key, value FROM {SQLITE_TABLE} WHERE name = ?",
                                                      (RECORDING_RECORD,))}
    except sqlite3.Error as exc:
        raise BagError(f"{path}: {exc}") from None
    finally:
        con.close()
    for f in (copy, *(copy.with_name(copy.name + s) for s in JOURNALS)):
        f.unlink(missing_ok=True)
    size = path.stat().st_size
    return Recovered(topics, messages, recording, None, size, size)


def storage_files(bag: pathlib.Path) -> tuple[str, list[pathlib.Path]]:
    """The bag's storage and its files, in name order; BagError when there are none."""
    for storage, pattern in (("mcap", "*.mcap"), ("sqlite3", "*.db3")):
        files = sorted(bag.glob(pattern))
        if files:
            return storage, files
    raise BagError(f"{bag}: no .mcap or .db3 file to reindex")


def _topic_args(topic: Topic, typestore) -> dict:
    """``rosbags`` ``add_connection`` keywords for ``topic``: its own definition and hash where
    the file has them, else the typestore's for a type it knows."""
    from rosbags.rosbag2.metadata import parse_qos

    qos = parse_qos(topic.qos) if topic.qos.strip() else []
    kw: dict = {"serialization_format": topic.serialization or "cdr", "offered_qos_profiles": qos}
    known = topic.msgtype in typestore.types
    if topic.msgdef and (topic.type_hash or not known):
        kw |= {"msgdef": topic.msgdef, "rihs01": topic.type_hash or _hash_of(topic)}
    elif known:
        kw["typestore"] = typestore
    else:
        raise BagError(f"topic {topic.name}: type {topic.msgtype} has no definition in the file")
    return kw


def _hash_of(topic: Topic) -> str:
    """The RIHS01 hash of a type known only from its definition in the file."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_idl, get_types_from_msg

    store = get_typestore(Stores.EMPTY)
    if topic.encoding == "ros2idl":
        store.register(get_types_from_idl(topic.msgdef))
    else:
        store.register(get_types_from_msg(topic.msgdef, topic.msgtype))
    return store.hash_rihs01(topic.msgtype)


def _messages(parts: list[Recovered]) -> Iterator[tuple[Topic, int, bytes]]:
    for part in parts:
        for tid, log_ns, data in part.messages:
            yield part.topics[tid], log_ns, data


def reindex(bag: str | pathlib.Path) -> ReindexReport:
    """Rebuild the bag at ``bag`` (a directory, or one of its storage files) from its storage
    files (module docstring). BagError when it is closed already (it has ``metadata.yaml``),
    holds no storage file, or cannot be read at all."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    bag = pathlib.Path(bag)
    if bag.is_file():
        bag = bag.parent
    if not bag.is_dir():
        raise BagError(f"no bag at {bag}")
    if (bag / "metadata.yaml").exists():
        raise BagError(f"{bag} is closed already (it has metadata.yaml): nothing to reindex")
    storage, files = storage_files(bag)
    work = bag.parent / f".{bag.name}.reindex-{os.getpid()}"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        parts = [read_mcap(f) if storage == "mcap" else read_sqlite3(f, work) for f in files]
        recording: dict[str, str] = {}
        for part in parts:
            recording |= part.recording
        distro = recording.get("distro", "kilted")
        typestore = typestore_of(distro if distro in BAG_VERSION else "kilted")
        try:
            version = int(recording.get("bag_version", BAG_VERSION["kilted"]))
        except ValueError:
            version = BAG_VERSION["kilted"]
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(work / bag.name, version=version, storage_plugin=plugin)
        for key, value in _custom(recording).items():
            writer.set_custom_data(key, value)
        writer.open()
        conns: dict[tuple[str, str], object] = {}
        per_topic: dict[str, int] = {}
        last_stamp: dict[str, int] = {}
        first = last = None
        for topic, log_ns, data in _messages(parts):
            key = (topic.name, topic.msgtype)
            if key not in conns:
                conns[key] = writer.add_connection(topic.name, topic.msgtype, **_topic_args(topic, typestore))
            writer.write(conns[key], log_ns, data)
            per_topic[topic.name] = per_topic.get(topic.name, 0) + 1
            first = log_ns if first is None else min(first, log_ns)
            last = log_ns if last is None else max(last, log_ns)
            if topic.msgtype == JOINT_STATE_TYPE:
                stamp = cdr_header_stamp_ns(data)
                if stamp is not None:
                    last_stamp[topic.name] = max(stamp, last_stamp.get(topic.name, stamp))
        writer.close()
        backups = []
        for f in files:
            backup = f.with_name(f.name + BACKUP_SUFFIX)
            os.replace(f, backup)
            backups.append(backup)
            for suffix in JOURNALS:
                side = f.with_name(f.name + suffix)
                if side.exists():
                    os.replace(side, backup.with_name(backup.name + suffix))
        for built in sorted((work / bag.name).iterdir()):
            os.replace(built, bag / built.name)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return ReindexReport(bag, storage, sum(per_topic.values()), per_topic, first, last, last_stamp, backups,
                         [p.stopped for p in parts if p.stopped], sum(p.bytes_used for p in parts),
                         sum(p.size for p in parts))
