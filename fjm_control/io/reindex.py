"""``fjm reindex``'s work: a bag whose recorder died before closing it, made readable again.

A recorder killed before it closes its bag leaves the storage file and no ``metadata.yaml``; an
MCAP file also lacks its summary, and perhaps ends in a half-written chunk. :func:`reindex`
reads every complete message in file order, one record at a time (:mod:`fjm_control.io.mcap_stream`;
sqlite3: the committed rows), writes them with their topics, types, definitions and offered QoS into a new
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
class Part:
    """How far the read of one storage file got: bytes read of its size, and why it stopped
    before the end (None: at the end)."""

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


class Rebuild:
    """The new bag at ``path``: opened at the first message, once the file has said which
    metadata version it was written with (its :data:`RECORDING_RECORD`, written before any
    message), and what it receives counted."""

    def __init__(self, path: pathlib.Path, storage: str) -> None:
        self.path, self.storage = path, storage
        self.recording: dict[str, str] = {}
        self.writer = None
        self.conns: dict[tuple[str, str], object] = {}
        self.per_topic: dict[str, int] = {}
        self.last_stamp: dict[str, int] = {}
        self.first: int | None = None
        self.last: int | None = None

    def _open(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        distro = self.recording.get("distro", "kilted")
        self.typestore = typestore_of(distro if distro in BAG_VERSION else "kilted")
        try:
            version = int(self.recording.get("bag_version", BAG_VERSION["kilted"]))
        except ValueError:
            version = BAG_VERSION["kilted"]
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        self.writer = Writer(self.path, version=version, storage_plugin=plugin)
        self.writer.open()

    def message(self, topic: Topic, log_ns: int, data: bytes) -> None:
        if self.writer is None:
            self._open()
        key = (topic.name, topic.msgtype)
        if key not in self.conns:
            self.conns[key] = self.writer.add_connection(topic.name, topic.msgtype,
                                                         **_topic_args(topic, self.typestore))
        self.writer.write(self.conns[key], log_ns, data)
        self.per_topic[topic.name] = self.per_topic.get(topic.name, 0) + 1
        self.first = log_ns if self.first is None else min(self.first, log_ns)
        self.last = log_ns if self.last is None else max(self.last, log_ns)
        if topic.msgtype == JOINT_STATE_TYPE:
            stamp = cdr_header_stamp_ns(data)
            if stamp is not None:
                self.last_stamp[topic.name] = max(stamp, self.last_stamp.get(topic.name, stamp))

    def close(self) -> None:
        if self.writer is None:
            self._open()
        for key, value in _custom(self.recording).items():
            self.writer.set_custom_data(key, value)
        self.writer.close()


def _custom(recording: dict[str, str]) -> dict[str, str]:
    return {k[len("custom."):]: v for k, v in recording.items() if k.startswith("custom.")}


def _topic(ch, schema) -> Topic:
    return Topic(ch.topic, schema.name, schema.data.decode("utf-8", "replace"), schema.encoding or "ros2msg",
                 ch.metadata.get("topic_type_hash", ""), ch.message_encoding,
                 ch.metadata.get("offered_qos_profiles", ""))


def read_mcap(path: pathlib.Path, into: Rebuild) -> Part:
    """Every complete message of an MCAP file, closed or not, into ``into``."""
    topics: dict[int, Topic] = {}
    seen = 0

    def on_message(s, m) -> None:
        nonlocal seen
        for name, entries in s.metadata[seen:]:
            if name == RECORDING_RECORD:
                into.recording |= entries
        seen = len(s.metadata)
        topic = topics.get(m.channel_id)
        if topic is None:
            ch = s.channels.get(m.channel_id)
            schema = s.schemas.get(ch.schema_id) if ch is not None else None
            if schema is None:
                return
            topic = topics[m.channel_id] = _topic(ch, schema)
        into.message(topic, m.log_time, m.data)

    try:
        s = scan(path, on_message)
    except McapStreamError as exc:
        raise BagError(str(exc)) from None
    for name, entries in s.metadata:
        if name == RECORDING_RECORD:
            into.recording |= entries
    return Part(s.stopped, s.complete_bytes, s.size)


JOURNALS = ("-journal", "-wal", "-shm")
"""Files sqlite keeps beside a database, named after it."""


def read_sqlite3(path: pathlib.Path, work: pathlib.Path, into: Rebuild) -> Part:
    """The committed messages of a rosbag2 sqlite3 file into ``into``, read from a copy in ``work``
    (with its journal: a transaction the crash left open is rolled back there, the original
    untouched)."""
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
        if SQLITE_TABLE in tables:
            into.recording |= dict(con.execute(f"SELECT key, value FROM {SQLITE_TABLE} WHERE name = ?",
                                               (RECORDING_RECORD,)).fetchall())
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
        for tid, ts, data in con.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id"):
            if tid in topics:
                into.message(topics[tid], ts, bytes(data))
    except sqlite3.Error as exc:
        raise BagError(f"{path}: {exc}") from None
    finally:
        con.close()
        for f in (copy, *(copy.with_name(copy.name + s) for s in JOURNALS)):
            f.unlink(missing_ok=True)
    size = path.stat().st_size
    return Part(None, size, size)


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


def _backups(files: list[pathlib.Path]) -> list[tuple[pathlib.Path, pathlib.Path]]:
    """(file, its backup) for each storage file and each sqlite journal beside it."""
    pairs = []
    for f in files:
        backup = f.with_name(f.name + BACKUP_SUFFIX)
        pairs.append((f, backup))
        for suffix in JOURNALS:
            side = f.with_name(f.name + suffix)
            if side.exists():
                pairs.append((side, backup.with_name(backup.name + suffix)))
    return pairs


def reindex(bag: str | pathlib.Path) -> ReindexReport:
    """Rebuild the bag at ``bag`` (a directory, or one of its storage files) from its storage
    files (module docstring). BagError when it is closed already (it has ``metadata.yaml``),
    holds no storage file, already holds a ``.orig`` backup, or cannot be read at all. The new
    storage file goes in before ``metadata.yaml``, so an interrupted reindex never leaves a bag
    that says it is closed without its data; a failure puts the originals back."""
    bag = pathlib.Path(bag)
    if bag.is_file():
        bag = bag.parent
    if not bag.is_dir():
        raise BagError(f"no bag at {bag}")
    if (bag / "metadata.yaml").exists():
        raise BagError(f"{bag} is closed already (it has metadata.yaml): nothing to reindex")
    storage, files = storage_files(bag)
    moves = _backups(files)
    taken = [b for _, b in moves if b.exists()]
    if taken:
        raise BagError(f"{bag} holds {taken[0].name} already (an earlier reindex?): move it away first")
    work = bag.parent / f".{bag.name}.reindex-{os.getpid()}"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        rebuild = Rebuild(work / bag.name, storage)
        parts = [read_mcap(f, rebuild) if storage == "mcap" else read_sqlite3(f, work, rebuild) for f in files]
        rebuild.close()
        built = sorted((work / bag.name).iterdir(), key=lambda p: p.name == "metadata.yaml")
        done: list[tuple[pathlib.Path, pathlib.Path]] = []
        try:
            for src, dst in moves:
                os.replace(src, dst)
                done.append((src, dst))
            for f in built:
                os.replace(f, bag / f.name)
                done.append((f, bag / f.name))
        except OSError:
            for src, dst in reversed(done):
                os.replace(dst, src)
            raise
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return ReindexReport(bag, storage, sum(rebuild.per_topic.values()), rebuild.per_topic, rebuild.first,
                         rebuild.last, rebuild.last_stamp, [b for _, b in moves],
                         [p.stopped for p in parts if p.stopped], sum(p.bytes_used for p in parts),
                         sum(p.size for p in parts))
