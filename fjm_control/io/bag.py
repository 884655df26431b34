"""Rosbag2 bags of fjm runs: exact CDR written with ``rosbags``, any rosbag2 bag read back.

Writing goes through the ``rosbags`` message classes and typestore, so the bytes
are plain CDR (no middleware padding) and ``metadata.yaml`` carries topics,
types, type hashes, offered QoS profiles, message counts and duration. MCAP is
the default storage (as in current ROS 2), sqlite3 the option.

Reading accepts a bag from this recorder or from ``ros2 bag record``: time is
taken from the header stamps of the samples, never from the log (receive)
times; each message is read as the graph's nodes read it
(:mod:`fjm_control.core.messages`: joints by name, the same limits), a refused
one counted in ``unusable`` by topic and kind; topics outside the graph are
ignored; duplicate stamps (a lock-step plant re-sends a waiting sample) keep
the last.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
from typing import Any, Iterable, Sequence

import numpy as np

from fjm_control.core import schemes
from fjm_control.core.messages import read_command, read_joint_sample, read_reference, read_schedule, read_stamp
from fjm_control.core.reference import StepSchedule
from fjm_control.offline.steps import Step, control_end, schedule_steps
from fjm_control.core.topics import (
    CMD_PREFIX, JOINT_STATE_TYPE, JOINT_STATES, REFERENCE, REFERENCE_SHAPED, SCHEDULE_TYPE,
    TOPIC_TYPES, VOLTAGE_CMD,
)

STORAGES = ("mcap", "sqlite3")
DISTROS = ("kilted", "jazzy", "humble")
BAG_VERSION = {"kilted": 9, "jazzy": 8, "humble": 8}
"""rosbag2 metadata version each distro's ``ros2 bag record`` writes (humble writes 5; the
closest the library offers is 8, which humble's reader also accepts)."""


CONTROL_DURATION_KEY = "fjm.control_duration_s"
"""``custom_data`` key of a bag recorded by ``fjm run``: seconds of control after the first step
(:func:`fjm_control.offline.steps.control_end`)."""
SCHEME_KEY = "fjm.scheme"
"""``custom_data`` key: the scheme the bag's run ran (:mod:`fjm_control.core.schemes`)."""
SETTINGS_KEY = "fjm.settings"
"""``custom_data`` key: the run's settings as JSON (rate, plant, lock-step, margins, transport, ...)."""
RECORDING_RECORD = "fjm.recording"
"""Name of the metadata written into the storage file itself when recording starts, so that a bag
whose recorder died keeps it (:mod:`fjm_control.io.reindex`): ``bag_version``, ``distro``, and
every ``custom_data`` entry as ``custom.<key>``. In MCAP a Metadata record outside the chunks,
written again whole at each change (a reader takes the last); in sqlite3 the table
:data:`SQLITE_TABLE`."""
SQLITE_TABLE = "fjm_metadata"


class BagError(ValueError):
    """A bag that cannot be written or read as asked; the message says why."""


def typestore_of(distro: str):
    from rosbags.typesys import Stores, get_typestore

    if distro not in DISTROS:
        raise BagError(f"distro must be one of {', '.join(DISTROS)}, got {distro!r}")
    return get_typestore(getattr(Stores, f"ROS2_{distro.upper()}"))


@dataclasses.dataclass(frozen=True)
class QosSpec:
    """An offered QoS profile in ROS enum values (``rmw_qos_*_policy_t``); times in ns."""

    history: int = 1
    depth: int = 10
    reliability: int = 1
    durability: int = 2
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: int = 1
    liveliness_lease_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def to_rosbags(self):
        from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

        def t(ns: int) -> QosTime:
            sec, nsec = divmod(int(ns), 1_000_000_000)
            return QosTime(sec, nsec)

        return Qos(QosHistory(self.history), int(self.depth), QosReliability(self.reliability),
                   QosDurability(self.durability), t(self.deadline_ns), t(self.lifespan_ns),
                   QosLiveliness(self.liveliness), t(self.liveliness_lease_ns),
                   bool(self.avoid_ros_namespace_conventions))


LOOP_QOS_SPEC = QosSpec(history=1, depth=10, reliability=1, durability=2)
LATCHED_QOS_SPEC = QosSpec(history=1, depth=1, reliability=1, durability=1)


class BagWriter:
    """Writes one rosbag2 bag; ``write_*`` take plain values, ``flush`` makes what was written
    so far durable, ``close`` writes ``metadata.yaml``. An existing path is refused.

    ``chunk_s`` bounds what a crash can lose: before a message whose log time is ``chunk_s`` (s)
    or more after the first one not yet flushed, everything before it is flushed (an MCAP chunk
    closed, an sqlite3 transaction committed). So the messages not yet on disk at any moment
    span less than ``chunk_s`` of log time; a crash loses those and, at worst, a chunk being
    written (docs/interfaces.md, Recording). None: only :meth:`flush` and rosbags' own 1 MiB
    chunk limit flush."""

    def __init__(self, path: str | pathlib.Path, storage: str = "mcap", distro: str = "kilted",
                 chunk_s: float | None = None) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        if storage not in STORAGES:
            raise BagError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already; a bag is never overwritten")
        self.storage = storage
        self.typestore = typestore_of(distro)
        t = self.typestore.types
        self._JointState = t[JOINT_STATE_TYPE]
        self._Header = t["std_msgs/msg/Header"]
        self._Time = t["builtin_interfaces/msg/Time"]
        self._MultiArray = t[SCHEDULE_TYPE]
        self._Layout = t["std_msgs/msg/MultiArrayLayout"]
        self._Dim = t["std_msgs/msg/MultiArrayDimension"]
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        if chunk_s is not None and not (0.0 < chunk_s < math.inf):
            raise BagError(f"chunk_s must be > 0 s, got {chunk_s!r}")
        self._chunk_ns = int(chunk_s * 1e9) if chunk_s is not None else None
        self._unflushed_from: int | None = None
        self._writer = Writer(self.path, version=BAG_VERSION[distro], storage_plugin=plugin)
        self._writer.open()
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.closed = False
        self._recording = {"bag_version": str(BAG_VERSION[distro]), "distro": distro}
        self._write_recording()

    def set_custom(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of ``metadata.yaml`` (e.g. :data:`CONTROL_DURATION_KEY`), also
        written into the storage file at once (:data:`RECORDING_RECORD`)."""
        self._writer.set_custom_data(key, value)
        self._recording[f"custom.{key}"] = str(value)
        self._write_recording()

    def _write_recording(self) -> None:
        """:data:`RECORDING_RECORD` into the storage file, on disk when this returns."""
        st = self._writer.storage
        if self.storage == "mcap":
            from fjm_control.io.mcap_stream import metadata_record

            st.bio.write(metadata_record(RECORDING_RECORD, self._recording))
            st.bio.flush()
        else:
            st.conn.execute(f"CREATE TABLE IF NOT EXISTS {SQLITE_TABLE}("
                            "name TEXT NOT NULL, key TEXT NOT NULL, value TEXT NOT NULL, PRIMARY KEY(name, key))")
            st.conn.executemany(f"INSERT OR REPLACE INTO {SQLITE_TABLE}(name, key, value) VALUES(?, ?, ?)",
                                [(RECORDING_RECORD, k, v) for k, v in self._recording.items()])
            st.conn.commit()

    def _before_write(self, log_ns: int) -> None:
        """Flush first when this message would stretch the unflushed span to ``chunk_s``."""
        if self._chunk_ns is not None:
            if self._unflushed_from is not None and log_ns - self._unflushed_from >= self._chunk_ns:
                self.flush()
            if self._unflushed_from is None:
                self._unflushed_from = log_ns

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[QosSpec] = ()) -> None:
        """Declare ``topic``; ``qos`` are the publishers' offered profiles (for metadata.yaml)."""
        if topic in self._conns:
            return
        self._conns[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=[q.to_rosbags() for q in qos])
        self.counts[topic] = 0

    def has_topic(self, topic: str) -> bool:
        return topic in self._conns

    def write(self, topic: str, log_ns: int, msg: Any) -> None:
        """Serialise a ``rosbags`` message object and store it at log time ``log_ns``."""
        conn = self._conns.get(topic)
        if conn is None:
            raise BagError(f"topic {topic!r} was not added to the bag")
        data = self.typestore.serialize_cdr(msg, conn.msgtype)
        self._before_write(int(log_ns))
        self._writer.write(conn, int(log_ns), data)
        self.counts[topic] += 1

    def write_cdr(self, topic: str, log_ns: int, data: bytes) -> None:
        """Store middleware CDR bytes re-encoded through the typestore: decoded into the library's
        message class and serialised again, so padding the middleware left uninitialised is written
        as zeros (exact CDR). Malformed bytes raise :class:`BagError`."""
        conn = self._conns.get(topic)
        if conn is None:
            raise BagError(f"topic {topic!r} was not added to the bag")
        try:
            msg = self.typestore.deserialize_cdr(data, conn.msgtype)
        except Exception as exc:
            raise BagError(f"undecodable {conn.msgtype} on {topic}: {exc}") from None
        data = self.typestore.serialize_cdr(msg, conn.msgtype)
        self._before_write(int(log_ns))
        self._writer.write(conn, int(log_ns), data)
        self.counts[topic] += 1

    def joint_state(self, stamp_ns: int, names: Sequence[str], position: Sequence[float],
                    velocity: Sequence[float], effort: Sequence[float], frame_id: str = "") -> Any:
        """A ``sensor_msgs/JointState`` of the bag's typestore."""
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return self._JointState(
            header=self._Header(stamp=self._Time(sec=sec, nanosec=nsec), frame_id=frame_id),
            name=list(names), position=np.ascontiguousarray(position, dtype=np.float64),
            velocity=np.ascontiguousarray(velocity, dtype=np.float64),
            effort=np.ascontiguousarray(effort, dtype=np.float64))

    def multi_array(self, data: Sequence[float], dims: Iterable[tuple[str, int, int]] = (),
                    data_offset: int = 0) -> Any:
        """A ``std_msgs/Float64MultiArray`` of the bag's typestore; ``dims`` = (label, size, stride)."""
        layout = self._Layout(dim=[self._Dim(label=l, size=int(s), stride=int(st)) for l, s, st in dims],
                              data_offset=int(data_offset))
        return self._MultiArray(layout=layout, data=np.ascontiguousarray(data, dtype=np.float64))

    def flush(self) -> None:
        """Push everything written so far to the file (an MCAP chunk, or an sqlite3 commit)."""
        st = self._writer.storage
        if self.closed or st is None:
            return
        self._unflushed_from = None
        if self.storage == "mcap":
            if st.chunk.bio.tell():
                st.close_chunk()
            st.bio.flush()
        else:
            st.conn.commit()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._writer.close()


@dataclasses.dataclass
class Series:
    """Values of one topic keyed by header stamp (ns), sorted, one row per stamp."""

    stamp_ns: np.ndarray
    values: np.ndarray

    @classmethod
    def build(cls, rows: dict[int, Any], width: int | None = None) -> "Series":
        keys = sorted(rows)
        if not keys:
            shape = (0,) if width is None else (0, width)
            return cls(np.zeros(0, dtype=np.int64), np.zeros(shape))
        return cls(np.array(keys, dtype=np.int64), np.array([rows[k] for k in keys], dtype=float))

    def __len__(self) -> int:
        return len(self.stamp_ns)


@dataclasses.dataclass
class BagRun:
    """What a bag holds of an fjm run, in SI units (rad, rad/s, V; stamps in ns)."""

    path: pathlib.Path
    storage: str
    topics: dict[str, tuple[str, int]]
    joints: Series
    """columns: theta, alpha, theta_dot, alpha_dot, applied voltage (effort[0] of the hub)"""
    schedules: list[tuple[int, StepSchedule]]
    shaped: Series
    commands: dict[str, Series]
    voltage_cmd: Series
    unusable: dict[str, int]
    duplicates: int
    custom: dict[str, str] = dataclasses.field(default_factory=dict)
    """``custom_data`` of ``metadata.yaml``"""

    @property
    def control_duration(self) -> float | None:
        """Seconds of control after the first step, if the recorder was told (``fjm run``)."""
        v = self.custom.get(CONTROL_DURATION_KEY)
        try:
            d = float(v) if v is not None else None
        except ValueError:
            return None
        return d if d is not None and math.isfinite(d) and d > 0.0 else None

    def steps(self) -> list[Step]:
        """The reference's steps inside the recorded joint states, each window to the next step or
        to where control ended (:func:`fjm_control.offline.steps.schedule_steps`, :meth:`control_end_ns`);
        BagError without a schedule or joint states."""
        sch = self.schedule
        st = self.joints.stamp_ns
        if sch is None:
            raise BagError(f"{self.path}: no reference schedule (/fjm/reference) in the bag")
        if len(st) == 0:
            raise BagError(f"{self.path}: no usable joint states (/fjm/joint_states) in the bag")
        first = schedule_steps(sch, st)
        return schedule_steps(sch, st, self.control_end_ns(first[0].stamp_ns)) if first else first

    def control_end_ns(self, first_step_ns: int) -> int | None:
        """Where control ended (ns, exclusive): :attr:`control_duration` after the first step, else
        one period after the last mixed command (the sample reporting its voltage), else None."""
        d = self.control_duration
        if d is not None:
            return control_end(first_step_ns, d)
        st = self.joints.stamp_ns
        if len(self.voltage_cmd) and len(st) > 1:
            return int(self.voltage_cmd.stamp_ns[-1]) + int(np.median(np.diff(st))) + 1
        return None

    @property
    def schedule(self) -> StepSchedule | None:
        """The reference schedule in force (the last one published)."""
        return self.schedules[-1][1] if self.schedules else None

    @property
    def scheme(self) -> str:
        """The control scheme: the one the recorder wrote (:data:`SCHEME_KEY`), else the registered
        scheme that sums the controllers whose commands are present, shaped as the bag's reference
        is if one such exists, else the first scheme."""
        named = self.custom.get(SCHEME_KEY)
        if named:
            return named
        present = ({c for c, series in self.commands.items() if len(series)} & set(schemes.CONTROLLERS)) | {"pd_flc"}
        shaped = bool(len(self.shaped))
        found = schemes.find(present, shaped) or schemes.find(present, not shaped)
        return found.name if found is not None else schemes.names()[0]

    @property
    def settings(self) -> dict[str, Any]:
        """The run's settings as the recorder wrote them (:data:`SETTINGS_KEY`; empty if none or
        unreadable)."""
        try:
            out = json.loads(self.custom.get(SETTINGS_KEY, "{}"))
        except ValueError:
            return {}
        return out if isinstance(out, dict) else {}


def read_bag(path: str | pathlib.Path, distro: str = "kilted") -> BagRun:
    """Read an fjm run from a rosbag2 directory (MCAP or sqlite3, any writer).

    ``distro`` names the message definitions used when a bag carries none of its own. A directory
    named ``*.bag`` is read as the rosbag2 bag it is (rosbags' ``AnyReader`` takes every path
    with that suffix for a ROS 1 bag file)."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    path = pathlib.Path(path)
    if not path.exists():
        raise BagError(f"no bag at {path}")
    if path.is_file():
        path = path.parent
    if not (path / "metadata.yaml").exists():
        raise BagError(f"{path} has no metadata.yaml: not a closed rosbag2 bag (a recorder killed "
                       f"before closing leaves none); `fjm reindex {path}` rebuilds it from what was written")
    joints: dict[int, tuple[float, ...]] = {}
    shaped: dict[int, float] = {}
    cmds: dict[str, dict[int, float]] = {}
    vcmd: dict[int, float] = {}
    schedules: list[tuple[int, StepSchedule]] = []
    unusable: dict[str, int] = {}
    duplicates = 0
    try:
        reader = AnyReader([path], default_typestore=typestore_of(distro))
        if not reader.is2:
            from rosbags.rosbag2 import Reader as Rosbag2Reader

            reader.is2, reader.readers = True, [Rosbag2Reader(path)]
        reader.open()
    except (AnyReaderError, OSError, KeyError, ValueError) as exc:
        raise BagError(f"cannot open bag {path}: {exc}") from exc
    try:
        topics = {name: (info.msgtype or "", int(info.msgcount)) for name, info in reader.topics.items()}
        storage = _storage_of(path)
        wanted = [c for c in reader.connections if TOPIC_TYPES.get(c.topic) == c.msgtype
                  or (c.topic.startswith(CMD_PREFIX) and c.msgtype == JOINT_STATE_TYPE)]
        for conn, log_ns, raw in reader.messages(connections=wanted):
            topic = conn.topic
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                key = f"{topic}: undecodable {conn.msgtype} ({type(exc).__name__})"
                unusable[key] = unusable.get(key, 0) + 1
                continue
            try:
                if topic == REFERENCE:
                    schedules.append((int(log_ns), read_schedule(msg)))
                    continue
                ns = read_stamp(msg.header.stamp)
                if topic == JOINT_STATES:
                    row = read_joint_sample(msg)[:5]
                    duplicates += ns in joints
                    joints[ns] = row
                elif topic == REFERENCE_SHAPED:
                    shaped[ns] = read_reference(msg)
                elif topic == VOLTAGE_CMD:
                    vcmd[ns] = read_command(msg)
                else:
                    cmds.setdefault(topic[len(CMD_PREFIX):], {})[ns] = read_command(msg)
            except (ValueError, AttributeError, TypeError) as exc:
                key = f"{topic}: {exc}"
                unusable[key] = unusable.get(key, 0) + 1
    finally:
        reader.close()
    return BagRun(path, storage, topics, Series.build(joints, 5), schedules, Series.build(shaped),
                  {k: Series.build(v) for k, v in cmds.items()}, Series.build(vcmd), unusable, duplicates,
                  _custom_data(path))


def _custom_data(path: pathlib.Path) -> dict[str, str]:
    import yaml

    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {}
    custom = info.get("custom_data") if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _storage_of(path: pathlib.Path) -> str:
    if any(path.glob("*.mcap")):
        return "mcap"
    if any(path.glob("*.db3")):
        return "sqlite3"
    return "unknown"
