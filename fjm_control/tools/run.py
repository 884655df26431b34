"""``fjm run``: bring up a whole control scheme as separate ROS processes on the simulated plant.

Starts each node of the scheme through its entry point with the scheme's
parameter file, records ``/fjm/joint_states`` in this process, stops the
nodes one at a time with SIGINT (then SIGTERM, then SIGKILL) and prints the metrics of the
recorded step response (the keys of ``fjm reproduce --json``).

DDS traffic stays on this machine and on a private ``ROS_DOMAIN_ID`` unless the caller set
them: UDP on loopback alone unless the caller names a Fast DDS profile; ``--transport`` chooses
Fast DDS's transport (:data:`TRANSPORTS`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from fjm_control.core.graph import EXECUTABLES, SAMPLE_READERS, SCHEME_NODES, sample_readers
from fjm_control.offline.closed_loop import SCHEMES
from fjm_control.offline.delay_margin import delay_margin
from fjm_control.offline.evaluation import paper_metrics
from fjm_control.offline.steps import control_end, first_step_time, schedule_steps
from fjm_plant_sim.stats import jitter_us, percentiles, series_file
from fjm_control.tools import logdirs
from fjm_control.tools.progress import bar
from fjm_control.tools.shm import clean_shm, shm_entries
from fjm_control.tools.stacks import save_native_stacks
from fjm_control.ros import lifeline
from fjm_control.ros.entry import STACKS_SIGNAL, stop_signals_held
from fjm_control.ros.spin import REPORT_ENV, TEARDOWN_CUT, TEARDOWN_S, TEARDOWN_SPIN
from fjm_control.ros.realtime import (CPU_LATENCY_ENV, ENV as REALTIME_ENV, GC_ENV, GC_MODES as NODE_GC_MODES,
                                     permitted as realtime_permitted)

IDLE_READER = "fjm_control.nodes.idle_reader"
"""The module of a process that only subscribes to the joint states (``fjm bench``: cost of extra readers)."""
PLANTS = ("plant_sim", "external")
STOP_GRACE_S = 15.0
"""s a node gets after SIGINT before SIGTERM: the plant stops its clock, writes its statistics
and waits for its readers' acknowledgements; a node's own teardown ends within
:data:`~fjm_control.ros.spin.TEARDOWN_S` (a fresh-clone run beside two busy loops once SIGTERMed
four controllers that had logged their exit: Fast DDS's spin, stopped together); a node that is
done exits at once."""
LOCKSTEP_DRAIN_S = 2.0
"""A lock-step plant exits after its last sample, possibly before this process has taken in the
last ones still in flight: the record ends only once no sample has come for this long."""
LOCKSTEP_TIMEOUT_S = 60.0
"""plant_sim ``lockstep_timeout`` in a lock-step run: its 0 V on a late command would part the run
from the offline loop, and a loaded machine can delay a command by more than the default 1 s (a
node that dies ends the run anyway)."""
LOCKSTEP_STARTUP_S = 600.0
"""plant_sim ``startup_timeout`` in a lock-step run: its 0 V on sample 0 would shift the whole run
one period from the offline loop."""
LOCKSTEP_ACK_WAIT_S = 60.0
"""plant_sim ``exit_ack_timeout`` in a lock-step run: the plant waits only for the controllers, so
on a loaded machine this process and the recorder lag it by hundreds of samples when it ends (a
2 s wait left a run 900 samples short); the wait ends once they have acknowledged all."""
REALTIME_LEAD_S = 1.5
"""Real-time runs step this long after the first sample. Under fjm's Fast DDS profile
(:data:`PROFILE`) a participant announces itself every 0.5 s, so a pair of nodes that missed each
other's start-up burst (a busy start on two cores) matches within 0.5 s: the step waits until the
whole graph is connected (with Fast DDS's default of 3 s, set ``start_delay: 4.0`` for the
reference in a parameter file)."""


def config_file(scheme: str, suffix: str = ".yaml") -> pathlib.Path:
    """The scheme's parameter file (or ``config/<scheme><suffix>``): the source tree's
    ``config/`` or the installed share dir."""
    here = pathlib.Path(__file__).resolve().parents[2] / "config" / f"{scheme}{suffix}"
    if here.exists():
        return here
    shares = [pathlib.Path(sys.prefix) / "share" / "fjm_control"]
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            shares.insert(0, pathlib.Path(get_package_share_directory("fjm_control")))
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    for share in shares:
        path = share / "config" / f"{scheme}{suffix}"
        if path.exists():
            return path
    raise FileNotFoundError(f"no parameter file for scheme {scheme!r} (looked at {here} and in "
                            f"{', '.join(str(s) for s in shares)})")


def command(node: str) -> list[str]:
    """How to start ``node``: its console script beside this interpreter or on PATH, else its
    entry point (:mod:`fjm_control.ros.entry`) run by this interpreter."""
    beside = pathlib.Path(sys.executable).parent / node
    if beside.exists():
        return [str(beside)]
    found = shutil.which(node)
    if found:
        return [found]
    if node not in EXECUTABLES:
        raise ValueError(f"unknown node executable {node!r}")
    return [sys.executable, "-c", f"import sys; from fjm_control.ros.entry import {node}; sys.exit({node}())"]


@dataclass(frozen=True)
class RunSpec:
    """One ``fjm run``: what to start and how; checked on construction (ValueError, or
    FileNotFoundError when the scheme has no parameter file).

    ``duration`` (s) of response after the step; ``params``: the scheme's parameter file unless
    given (resolved here); ``rate_hz`` overrides the file's sample rate (default 1000 Hz); ``bag``
    also records every topic with the ``recorder`` node into that (new) rosbag2 directory;
    ``composed`` runs the scheme's nodes in one process (the ``composed`` entry point);
    ``idle_readers`` adds that many processes that only subscribe to the joint states;
    ``extra_params`` are parameter files applied over the scheme's (later ones win);
    ``realtime``: SCHED_FIFO and locked memory in every node (``rt_priority`` of
    :data:`fjm_control.core.graph.EXECUTABLES`); None (the default) is :func:`realtime_choice`'s:
    on for a real-time run where the system permits it. ``gc_mode`` (:data:`GC_MODES`) sets
    their garbage collector (``fjm_control/ros/realtime.py``; None: ``normal``, untouched);
    ``pin`` (with ``realtime``) puts the plant alone on
    the last CPU and every other node on the rest; ``plant="external"`` starts no plant: the
    controllers run against whatever already publishes the joint states (``fjm_driver`` on a rig, a
    third-party driver); ``transport``: see :data:`TRANSPORTS`; ``recorder_niceness`` sets the
    recorder's ``niceness`` (0-19; None keeps its default); ``publication``: Fast DDS's
    publication mode in every node (:data:`PUBLICATION_MODES`; None: :func:`publication_choice`'s);
    ``cpu_latency``: every node holds a 0 µs CPU latency request while it runs, idle CPUs poll
    (:mod:`fjm_control.ros.realtime`; None: :func:`cpu_latency_choice`'s, off)."""

    scheme: str
    duration: float
    lockstep: bool = False
    params: pathlib.Path | None = None
    out: pathlib.Path | None = None
    rate_hz: float | None = None
    bag: pathlib.Path | None = None
    storage: str = "mcap"
    composed: bool = False
    idle_readers: int = 0
    extra_params: tuple[pathlib.Path, ...] = ()
    realtime: bool | None = None
    gc_mode: str | None = None
    plant: str = "plant_sim"
    pin: bool = False
    transport: str | None = None
    recorder_niceness: int | None = None
    publication: str | None = None
    cpu_latency: bool | None = None

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {self.scheme!r}; known: {', '.join(SCHEMES)}")
        if not (0.0 < self.duration < 1e6):
            raise ValueError(f"duration must be > 0 s, got {self.duration!r}")
        object.__setattr__(self, "params", self.params if self.params is not None else config_file(self.scheme))
        if not self.params.exists():
            raise ValueError(f"parameter file {self.params} does not exist")
        object.__setattr__(self, "extra_params", tuple(self.extra_params))
        for extra in self.extra_params:
            if not pathlib.Path(extra).exists():
                raise ValueError(f"parameter file {extra} does not exist")
        for path in (self.params, *self.extra_params):
            read_params_file(path)
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {', '.join(PLANTS)}, got {self.plant!r}")
        if self.plant == "external" and self.lockstep:
            raise ValueError("--lockstep needs the simulator (plant_sim): an external driver runs in real time")
        if self.bag is not None and self.bag.exists():
            raise ValueError(f"bag {self.bag} exists already; a bag is never overwritten")
        if self.storage not in ("mcap", "sqlite3"):
            raise ValueError(f"storage must be mcap or sqlite3, got {self.storage!r}")
        if self.gc_mode is not None and self.gc_mode not in GC_MODES:
            raise ValueError(f"gc_mode must be one of {', '.join(GC_MODES)}, got {self.gc_mode!r}")
        if self.transport is not None and self.transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {', '.join(TRANSPORTS)}, got {self.transport!r}")
        if self.recorder_niceness is not None and not (type(self.recorder_niceness) is int
                                                       and 0 <= self.recorder_niceness <= 19):
            raise ValueError(f"recorder niceness must be an integer in [0, 19], got {self.recorder_niceness!r}")
        if self.publication is not None and self.publication not in PUBLICATION_MODES:
            raise ValueError(f"publication must be one of {', '.join(PUBLICATION_MODES)}, got {self.publication!r}")
        if self.rate_hz is not None and not (1.0 <= self.rate_hz <= 20000.0):
            raise ValueError(f"rate must be in [1, 20000] Hz, got {self.rate_hz!r}")


def node_args(node: str, spec: RunSpec, logdir: pathlib.Path, overrides: dict[str, str] | None = None) -> list[str]:
    """Arguments of ``node``'s entry point; the recorder reads no ``extra_params``; ``overrides``
    replace or add to what :func:`node_sets` sets."""
    args = ["--ros-args", "--params-file", str(spec.params)]
    for extra in spec.extra_params if node != "recorder" else ():
        args += ["--params-file", str(extra)]
    for k, v in (node_sets(node, spec, logdir) | (overrides if overrides is not None else {})).items():
        args += ["-p", f"{k}:={v}"]
    return args


def composed_args(spec: RunSpec, logdir: pathlib.Path, nodes: tuple[str, ...] | None = None) -> list[str]:
    """Arguments of the ``composed`` entry point: each node's settings prefixed with its name
    (with ``bag``, the plant waits for the recorder too, as in separate processes)."""
    nodes = nodes if nodes is not None else SCHEME_NODES[spec.scheme]
    args = ["--scheme", spec.scheme, "--nodes", ",".join(nodes), "--ros-args", "--params-file", str(spec.params)]
    for extra in spec.extra_params:
        args += ["--params-file", str(extra)]
    for node in nodes:
        for k, v in node_sets(node, spec, logdir).items():
            args += ["-p", f"{node}:{k}:={v}"]
    return args


def read_params_file(path: pathlib.Path) -> object:
    """A parameter file's YAML document; ValueError naming the file if it does not parse."""
    import yaml

    try:
        return yaml.safe_load(pathlib.Path(path).read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"parameter file {path} is not valid YAML: {exc}") from None


def given_in_files(node: str, spec: RunSpec) -> set[str]:
    """Parameters of ``node`` that the run's parameter files name (under ``node``, ``/node`` or
    ``/**``): the defaults ``fjm run`` derives from the scheme do not override them."""
    names: set[str] = set()
    for path in (spec.params, *spec.extra_params):
        doc = read_params_file(path)
        for key in (node, f"/{node}", "/**"):
            section = doc.get(key) if isinstance(doc, dict) else None
            params = section.get("ros__parameters") if isinstance(section, dict) else None
            if isinstance(params, dict):
                names |= set(params)
    return names


def node_sets(node: str, spec: RunSpec, logdir: pathlib.Path) -> dict[str, str]:
    """Parameters ``fjm run`` sets on ``node`` over its parameter file."""
    sets: dict[str, str] = {}
    if node == "recorder":
        sets |= {"output": str(spec.bag), "storage": spec.storage, "control_duration": repr(float(spec.duration))}
        if spec.recorder_niceness is not None:
            sets["niceness"] = str(spec.recorder_niceness)
    if spec.rate_hz is not None and node in ("plant_sim", *SAMPLE_READERS):
        sets["rate_hz"] = repr(float(spec.rate_hz))
    if node == "plant_sim":
        sets["wait_for_subscribers"] = str(sample_readers(spec.scheme) + 2 + (spec.bag is not None))
        sets["stats_file"] = str(logdir / "plant_stats.json")
        rate = spec.rate_hz if spec.rate_hz is not None else 1000.0
        margin_s = delay_margin(spec.scheme, 1.0 / rate).ms * 1e-3
        given = given_in_files(node, spec)
        for name, value in (("latency_warning", margin_s / 2),
                            ("max_command_age", max(margin_s - 1.0 / rate, 1.0 / rate))):
            if name not in given:
                sets[name] = repr(value)
    if node == "mixer":
        sets["stats_file"] = str(logdir / "mixer_stats.json")
    if spec.lockstep:
        if node == "plant_sim":
            sets |= {"lockstep": "true", "duration": repr(float(spec.duration)),
                     "lockstep_timeout": repr(LOCKSTEP_TIMEOUT_S), "startup_timeout": repr(LOCKSTEP_STARTUP_S),
                     "exit_ack_timeout": repr(LOCKSTEP_ACK_WAIT_S)}
        else:
            sets["use_sim_time"] = "true"
        if node == "mixer":
            sets["policy"] = "all"
        if node == "pd_flc":
            sets["wait_for_shaped"] = "true"
        if node == "reference":
            sets["start_delay"] = "0.0"
    elif node == "reference" and "start_delay" not in given_in_files(node, spec):
        sets["start_delay"] = repr(REALTIME_LEAD_S)
    return sets


@dataclass
class Recording:
    """What the plant published, keyed by stamp (ns), and the reference schedule."""

    samples: dict[int, tuple[float, ...]] = field(default_factory=dict)
    schedule: object | None = None
    first_ns: int | None = None
    last_ns: int | None = None
    added_at: float = 0.0
    """``time.monotonic()`` of the newest sample taken in."""
    bad: dict[str, int] = field(default_factory=dict)
    """Messages refused, by ``"<topic>: <why>"``."""

    def refuse(self, topic: str, why: str) -> None:
        key = f"{topic}: {why}"
        self.bad[key] = self.bad.get(key, 0) + 1

    def add(self, ns: int, row: tuple[float, ...]) -> None:
        self.samples[ns] = row
        self.added_at = time.monotonic()
        if self.first_ns is None or ns < self.first_ns:
            self.first_ns = ns
        if self.last_ns is None or ns > self.last_ns:
            self.last_ns = ns

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        keys = sorted(self.samples)
        return np.array(keys, dtype=np.int64), np.array([self.samples[k] for k in keys])


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)
"""Signals that stop ``fjm run`` in order (its nodes one at a time, the plant after its command
sources, the recorder last, which closes the bag), then end it with :class:`Interrupted`."""


class Interrupted(KeyboardInterrupt):
    """``fjm run`` stopped by ``signum`` (one of :data:`STOP_SIGNALS`), its nodes stopped."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _record(stop_when, timeout: float, rec: Recording, on_tick, stop) -> None:
    """Record the joint states (by joint name) and the schedule into ``rec`` until ``stop_when(rec)``
    or ``timeout`` s; a message that cannot be read is counted in ``rec.bad``; ``on_tick(node)``
    once first, then ``on_tick(None)`` every 0.05 s. Then ``stop()`` stops the graph and returns
    the names of its nodes, and this process's node is destroyed once they have left its graph
    (:func:`~fjm_control.ros.spin.wait_gone`), not while they tear down
    (:data:`~fjm_control.ros.spin.TEARDOWN_SPIN`), within
    :func:`~fjm_control.ros.spin.bounded_teardown`. :class:`Interrupted` on one of
    :data:`STOP_SIGNALS`, after clean-up."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from fjm_control.core.cdr import decode_joint_state
    from fjm_control.core.messages import BadMessage, read_joint_sample, read_schedule, read_stamp
    from fjm_control.core.topics import JOINT_STATES, REFERENCE
    from fjm_control.ros.qos import RUN_RECORDER_QOS, SCHEDULE_READER_QOS
    from fjm_control.ros.spin import bounded_teardown, record_signals, spin_nodes, wait_gone

    rclpy.init(args=["fjm_run"])
    node = rclpy.create_node("fjm_run_recorder")

    def on_js(data: bytes) -> None:
        try:
            msg = decode_joint_state(data)
            rec.add(read_stamp(msg.header.stamp), read_joint_sample(msg))
        except BadMessage as exc:
            rec.refuse(JOINT_STATES, str(exc))

    def on_ref(msg: Float64MultiArray) -> None:
        try:
            rec.schedule = read_schedule(msg)
        except BadMessage as exc:
            rec.refuse(REFERENCE, str(exc))

    def until() -> bool:
        on_tick(None)
        return stop_when(rec) or time.monotonic() - start >= timeout

    node.create_subscription(JointState, JOINT_STATES, on_js, RUN_RECORDER_QOS, raw=True)
    node.create_subscription(Float64MultiArray, REFERENCE, on_ref, SCHEDULE_READER_QOS)
    start = time.monotonic()
    interrupted: list[int] = []
    old = record_signals(interrupted, STOP_SIGNALS)
    try:
        on_tick(node)
        spin_nodes([node], interrupted, until, period=0.05)
    finally:
        try:
            wait_gone(node, stop())
        finally:
            with bounded_teardown():
                node.destroy_node()
                rclpy.try_shutdown()
            for sig, handler in old.items():
                signal.signal(sig, handler)
    if interrupted:
        raise Interrupted(interrupted[0])


def stop_all(procs: dict[str, subprocess.Popen], grace: float = STOP_GRACE_S) -> dict[str, int]:
    """Stop each process in turn, in ``procs``' order, each exited before the next is signalled:
    SIGINT, then SIGTERM, then :data:`~fjm_control.ros.entry.STACKS_SIGNAL` (a node's entry point
    prints its threads' stacks into its log, after their native stacks are saved beside it, see
    :mod:`~fjm_control.tools.stacks`), then SIGKILL; their exit codes.

    One at a time because of Fast DDS 3.2: a participant being destroyed while one of its
    discovery callbacks runs spins (:data:`~fjm_control.ros.spin.TEARDOWN_SPIN`), and peers that
    tear down together are what send those callbacks."""
    return {name: _stop_one(p, grace) for name, p in procs.items()}


def _stop_one(p: subprocess.Popen, grace: float) -> int:
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 2.0), (STACKS_SIGNAL, 0.5), (signal.SIGKILL, 2.0)):
        if p.poll() is not None:
            break
        if sig == STACKS_SIGNAL:
            save_native_stacks(p.pid)
        p.send_signal(sig)
        try:
            p.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            pass
    return p.wait()


def node_names(procs: Iterable[str], composed: Iterable[str]) -> set[str]:
    """The ROS node names of ``fjm run``'s processes ``procs``; ``composed``: the nodes the
    ``composed`` process holds."""
    names: set[str] = set()
    for p in procs:
        if p == "composed":
            names.update(composed)
        else:
            names.add("idle_reader" if p.startswith("idle_reader") else p)
    return names


def crashed_nodes(codes: dict[str, int], shm_before: set[str], log=print) -> dict[str, int]:
    """The nodes of ``codes`` (exit statuses) that failed. A node whose teardown was cut short
    (:data:`~fjm_control.ros.spin.TEARDOWN_CUT`) had done its work: it gets a warning, and the
    Fast DDS files that appeared since ``shm_before`` and no live process uses are removed."""
    cut = sorted(n for n, c in codes.items() if c == TEARDOWN_CUT)
    if cut:
        removed = clean_shm(shm_before)
        log(f"fjm run: warning: the middleware teardown of {', '.join(cut)} did not end in {TEARDOWN_S} s "
            f"and was cut short (Fast DDS spinning at participant destruction, {TEARDOWN_SPIN}; "
            f"stacks in its log); {len(removed)} shared-memory files left behind removed")
    return {n: c for n, c in codes.items() if c not in (0, -signal.SIGINT, 130, TEARDOWN_CUT)}


GC_MODES = (*NODE_GC_MODES, "normal")
"""``RunSpec.gc_mode``: the nodes' :data:`~fjm_control.ros.realtime.GC_ENV` (``normal``: unset)."""
TRANSPORTS = ("udp", "shm")
"""``--transport``: ``udp`` is UDPv4 on loopback alone, through the profile :data:`UDP_PROFILE`;
``shm`` is Fast DDS's own default under localhost discovery (shared memory plus UDP). Without the
option a run uses :data:`DEFAULT_TRANSPORT`, unless ``FASTDDS_DEFAULT_PROFILES_FILE`` names a
profile: then every node keeps the environment's (docs/hardware.md, section 6)."""
DEFAULT_TRANSPORT = "udp"
"""The transport of a run whose environment names no Fast DDS profile: over shared memory a
``kill -9`` of one node stalls the survivors' publishing, the plant's loop too, for up to 0.34 s;
over UDP it did not, at the same loop latency (docs/performance.md, "Transport: UDP on loopback")."""
PROFILE = "fastdds"
"""``config/fastdds.xml``: Fast DDS's transports with shorter discovery announcements and
heartbeats; the nodes of ``fjm run --transport shm`` get it."""
UDP_PROFILE = "fastdds_udp_loopback"
"""``config/fastdds_udp_loopback.xml``: :data:`PROFILE`'s timing on UDPv4 over loopback alone. It
needs ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``: under ``LOCALHOST`` rmw_fastrtps replaces
the transports with its own shared memory and UDP (and ignores ``FASTDDS_BUILTIN_TRANSPORTS``),
which is what ``--transport udp`` did before."""


def ros_env(transport: str | None = None) -> dict[str, str]:
    """The environment of every node: a private domain and the transport (``transport`` from
    :data:`TRANSPORTS`; None: :data:`DEFAULT_TRANSPORT`, or the caller's profile and discovery
    range where ``FASTDDS_DEFAULT_PROFILES_FILE`` names a profile)."""
    env = dict(os.environ)
    if transport is None and not env.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        transport = DEFAULT_TRANSPORT
    if transport == "udp":
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(config_file(UDP_PROFILE, ".xml"))
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    elif transport == "shm":
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(config_file(PROFILE, ".xml"))
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


PUBLICATION_ENV = "RMW_FASTRTPS_PUBLICATION_MODE"
"""rmw_fastrtps's variable for the publication mode of every writer of a process."""
PUBLICATION_MODES = ("synchronous", "asynchronous")
"""``--publication``: a writer sends to every reader inside ``publish`` (synchronous), or queues
the sample for Fast DDS's asynchronous thread, which sends it (asynchronous)."""


def publication_choice(asked: str | None, composed: bool, environ: dict[str, str]) -> tuple[str, str]:
    """The publication mode of a run's nodes, and why. ``asked`` (``--publication``) decides when
    given, then a :data:`PUBLICATION_ENV` the caller set; by default a composed run publishes
    asynchronously (its loop's hops stay in the process, and the sends to other processes, the
    recorder and this one, leave the loop's thread: composed + recorder p99 0.57 against 0.76-0.86 ms,
    docs/performance.md "Publication mode") and separate processes synchronously (every hop crosses
    processes, and the asynchronous thread's wake-up was a cost: p99 1.07-1.28 against 0.80-1.31 ms)."""
    if asked is not None:
        return asked, "--publication"
    given = environ.get(PUBLICATION_ENV, "").strip().lower()
    if given:
        return given, f"{PUBLICATION_ENV} of the environment"
    if composed:
        return "asynchronous", "default for composed"
    return "synchronous", "default for separate processes"


MIN_SAMPLES = 10
"""The fewest recorded samples ``fjm run`` computes metrics on."""


class ShortRun(RuntimeError):
    """A run that recorded fewer than :data:`MIN_SAMPLES` samples; ``logdir`` holds its logs (and
    its bag, if asked for one), ``plant`` the plant's statistics (None without them). In real time
    the plant's stamps follow the wall clock, so a plant whose loop stops (a machine too loaded)
    reaches the end of the run with the samples of that stop never taken."""

    def __init__(self, samples: int, logdir: pathlib.Path, plant: dict | None) -> None:
        self.samples, self.logdir, self.plant = samples, logdir, plant
        skipped = (plant or {}).get("skipped_periods", 0)
        gaps = [g[1] for g in (plant or {}).get("tick_gaps", [])]
        why = ""
        if skipped and gaps:
            why = (f": the plant's loop stopped for up to {max(gaps):.2f} s ({skipped} periods without a "
                   "sample), a machine too loaded for this rate (try --lockstep or a lower --rate)")
        super().__init__(f"recorded only {samples} samples{why}; logs in {logdir}")


RT_PROBE_PRIORITY = max(e.rt_priority for e in EXECUTABLES.values())
"""The priority :func:`realtime_choice` asks the system for: the highest a node gets."""


def realtime_choice(asked: bool | None, lockstep: bool, permitted=realtime_permitted) -> tuple[bool, str]:
    """Whether a run's nodes get SCHED_FIFO, and why. ``asked`` (``--realtime``/``--no-realtime``)
    decides when given; by default a real-time run gets it where ``permitted(priority)`` (None or
    the reason it is refused) allows it, and a lock-step run (on sim time) does not. A node's
    scheduling is set before its middleware starts, so Fast DDS's threads inherit it
    (:mod:`fjm_control.ros.realtime`)."""
    if asked is not None:
        return asked, "--realtime" if asked else "--no-realtime"
    if lockstep:
        return False, "lock-step (sim time)"
    refused = permitted(RT_PROBE_PRIORITY)
    if refused is not None:
        return False, f"not permitted here: {refused}"
    return True, "default (permitted here)"


def cpu_latency_choice(asked: bool | None) -> tuple[bool, str]:
    """Whether a run's nodes hold a 0 µs CPU latency request, and why: ``--cpu-latency`` /
    ``--no-cpu-latency`` (``asked``), by default not. Idle CPUs then poll, which cut the hops here
    (a bare ring's median by a third to two thirds), but on this VM a polling vCPU was taken away
    by the host for 3-8 ms now and then: the stale samples and the maxima rose in the recorded
    configurations (docs/performance.md, "CPU latency request"; :mod:`fjm_control.ros.realtime`)."""
    if asked is None:
        return False, "default (off)"
    return asked, "--cpu-latency" if asked else "--no-cpu-latency"


def realtime_env(name: str, on: bool, gc_mode: str, pin: bool = False, cpu_latency: bool = False) -> dict[str, str]:
    """The real-time variables of executable ``name``'s process (:mod:`fjm_control.ros.realtime`):
    its ``rt_priority`` when ``on`` (``pin``: the plant alone on the last CPU, the rest on the
    others), a 0 µs CPU latency request with ``cpu_latency``, and ``gc_mode`` unless ``normal``."""
    out: dict[str, str] = {}
    if cpu_latency:
        out[CPU_LATENCY_ENV] = "0"
    if on:
        out[REALTIME_ENV] = str(EXECUTABLES[name].rt_priority)
        ncpu = os.cpu_count() or 1
        if pin and ncpu > 1:
            cpus = [ncpu - 1] if name == "plant_sim" else list(range(ncpu - 1))
            out[REALTIME_ENV] += ":" + ",".join(map(str, cpus))
    if gc_mode != "normal":
        out[GC_ENV] = gc_mode
    return out


def run(spec: RunSpec, log=print, progress=None) -> dict:
    """Run ``spec`` and return ``{"schemes": {scheme: metrics}, "run": {...}}``; ``log`` takes
    the progress lines, ``progress(seconds)`` (if given) the seconds of response recorded so far."""
    scheme, duration, lockstep, out, bag = spec.scheme, spec.duration, spec.lockstep, spec.out, spec.bag
    idle_readers, plant = spec.idle_readers, spec.plant
    logdir = out / "logs" if out is not None else logdirs.new_dir("run")
    logdir.mkdir(parents=True, exist_ok=True)
    env = ros_env(spec.transport)
    env.setdefault("ROS_LOG_DIR", str(logdir / "ros"))
    reports = logdir / "reports"
    reports.mkdir(exist_ok=True)
    for stale in reports.glob("*.json"):
        stale.unlink()
    env[REPORT_ENV] = str(reports)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "ROS_LOG_DIR",
                                           "FASTDDS_DEFAULT_PROFILES_FILE") if k in env})
    rec = Recording()
    procs: dict[str, subprocess.Popen] = {}
    shm_before = shm_entries()
    rate = spec.rate_hz if spec.rate_hz is not None else 1000.0
    rt_on, rt_why = realtime_choice(spec.realtime, lockstep)
    cpu_on, cpu_why = cpu_latency_choice(spec.cpu_latency)
    pub_mode, pub_why = publication_choice(spec.publication, spec.composed, env)
    env[PUBLICATION_ENV] = pub_mode.upper()
    gc_mode = spec.gc_mode if spec.gc_mode is not None else "normal"
    n_expected = int(round(duration * rate)) + 1

    warm: dict[str, object] = {}
    names = tuple(n for n in SCHEME_NODES[scheme] if plant == "plant_sim" or n != "plant_sim")

    def spawn(node_handle) -> None:
        if node_handle is None:
            if not warm and rec.last_ns is not None and rec.last_ns - rec.first_ns > 1_000_000_000:
                warm["t"] = time.monotonic()
                warm["cpu"] = {n: _cpu_seconds(p.pid) for n, p in procs.items()}
            return
        if procs:
            return
        launches = {name: command(name) + node_args(name, spec, logdir) for name in names}
        if spec.composed:
            launches = {"composed": command("composed") + composed_args(spec, logdir, names)}
        if bag is not None:
            launches["recorder"] = command("recorder") + node_args("recorder", spec, logdir)
        for i in range(idle_readers):
            launches[f"idle_reader_{i}"] = [sys.executable, "-m", IDLE_READER]
        for name, cmd in launches.items():
            f = open(logdir / f"{name}.log", "w")
            penv = lifeline.child_env(env if name.startswith("idle_reader")
                                      else env | realtime_env(name, rt_on, gc_mode, spec.pin, cpu_on))
            # Entry points take SIGINT/SIGTERM once they can (fjm_control/ros/entry.py); the idle
            # readers are plain modules.
            with stop_signals_held() if name in EXECUTABLES else contextlib.nullcontext():
                procs[name] = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=penv,
                                               start_new_session=True)
        log(f"fjm run: {scheme}, {'lock-step' if lockstep else 'real-time'}, {duration:g} s; "
            f"nodes {', '.join(procs)}; SCHED_FIFO {'on' if rt_on else 'off'}: {rt_why}; "
            f"CPU latency request {'0 us' if cpu_on else 'off'}: {cpu_why}; "
            f"{pub_mode} publication: {pub_why}; logs in {logdir}")

    def done(r: Recording) -> bool:
        if any(p.poll() is not None for n, p in procs.items() if n not in ("plant_sim", "composed", "recorder")):
            return True
        if lockstep:
            plant = procs.get("plant_sim", procs.get("composed"))
            if progress is not None:
                progress(min(duration, len(r.samples) / rate))
            quiet = time.monotonic() - r.added_at > LOCKSTEP_DRAIN_S
            return len(r.samples) >= n_expected or (plant.poll() is not None and quiet)
        step = _step_time_ns(r)
        if step is None or r.last_ns is None:
            return False
        if progress is not None:
            progress(min(duration, max(0.0, (r.last_ns - step) * 1e-9)))
        return r.last_ns >= step + int(duration * 1e9)

    t0 = time.monotonic()
    cpu: dict[str, float] = {}
    codes: dict[str, int] = {}

    def stop() -> set[str]:
        if warm:
            end = {n: _cpu_seconds(p.pid) for n, p in procs.items()}
            span = time.monotonic() - warm["t"]
            cpu.update({n: 100.0 * (end[n] - warm["cpu"][n]) / span for n in end
                        if end[n] is not None and warm["cpu"][n] is not None})
        clock = procs.get("plant_sim", procs.get("composed"))
        if lockstep and clock is not None and len(rec.samples) >= n_expected:
            # It ends by itself after its last sample: no other teardown while its own runs.
            with contextlib.suppress(subprocess.TimeoutExpired):
                clock.wait(timeout=LOCKSTEP_ACK_WAIT_S + TEARDOWN_S)
        recorder = {n: p for n, p in procs.items() if n == "recorder"}
        # The plant after its command sources, so that its watchdog leaves 0 V applied.
        codes.update(stop_all({n: p for n, p in procs.items() if n not in ("recorder", "plant_sim")}))
        codes.update(stop_all({n: p for n, p in procs.items() if n == "plant_sim"}))
        if recorder:
            codes.update(stop_all(recorder, grace=30.0))
        # A killed process says no goodbye: it leaves the graph only when its lease expires.
        return node_names((n for n, c in codes.items() if c not in (-signal.SIGKILL, TEARDOWN_CUT)), names)

    _record(done, 60.0 + (20.0 if lockstep else 2.0) * duration, rec, spawn, stop)
    wall = time.monotonic() - t0
    recorder_code = codes.pop("recorder", None)
    crashed = crashed_nodes(codes, shm_before, log)
    if crashed:
        tails = {n: (logdir / f"{n}.log").read_text()[-2000:] for n in crashed}
        raise RuntimeError(f"nodes exited with errors {crashed}:\n" +
                           "\n".join(f"--- {n}\n{t}" for n, t in tails.items()))
    stamps, data = rec.arrays()
    stats_path = logdir / "plant_stats.json"
    plant_stats = json.loads(stats_path.read_text()) if stats_path.exists() else None
    if len(stamps) < MIN_SAMPLES:
        raise ShortRun(len(stamps), logdir, plant_stats)
    start, end = response_window(rec.schedule, stamps, duration)
    if lockstep:
        faults = lockstep_faults(stamps, n_expected, int(round(1e9 / rate)), plant_stats)
        if faults:
            raise RuntimeError(f"the lock-step run is not the offline loop: {'; '.join(faults)}; logs in {logdir}")
    keep = (stamps >= start) & (stamps < end)
    if plant_stats is not None:
        plant_stats = windowed_timing(plant_stats, series_file(str(stats_path)), start, end, 1.0 / rate)
    t = (stamps[keep] - stamps[keep][0]) * 1e-9
    x = data[keep]
    metrics = paper_metrics(scheme, t, x[:, 0], x[:, 1], 1.0 / rate)
    result = {"schemes": {scheme: metrics},
              "run": {"mode": "lockstep" if lockstep else "realtime", "samples": int(keep.sum()),
                      "recorded": int(len(stamps)), "window_ns": [start, end], "wall_s": wall,
                      "domain_id": int(env["ROS_DOMAIN_ID"]),
                      "fastdds_profile": env["FASTDDS_DEFAULT_PROFILES_FILE"],
                      "realtime": {"on": rt_on, "why": rt_why, "gc": gc_mode},
                      "publication": {"mode": pub_mode, "why": pub_why},
                      "cpu_latency": {"on": cpu_on, "why": cpu_why},
                      "logs": str(logdir)}}
    if lockstep:
        result["run"]["speed_x_realtime"] = duration / wall
    result["run"]["cpu_pct"] = cpu
    result["run"]["delay_margin_ms"] = delay_margin(scheme, 1.0 / rate).ms
    if plant_stats is not None:
        result["run"]["plant"] = plant_stats
    mixer_stats = logdir / "mixer_stats.json"
    if mixer_stats.exists():
        result["run"]["mixer"] = json.loads(mixer_stats.read_text())
    result["run"]["bad_input"] = bad_input(rec, reports)
    if bag is not None:
        published = result["run"].get("plant", {}).get("samples")
        if crashed_nodes({"recorder": recorder_code}, shm_before, log):
            log(f"fjm run: warning: the recorder exited with {recorder_code}; {recorder_tail(logdir)}")
            result["run"]["bag"] = recover_bag(bag, published, recorder_code)
        else:
            result["run"]["bag"] = bag_summary(bag, published)
    if out is not None:
        np.savez(out / f"{scheme}.npz", stamp_ns=stamps, data=data)
    return result


def windowed_timing(plant_stats: dict, path: str, start: int, end: int, period: float) -> dict:
    """``plant_stats`` with ``latency_us`` and ``jitter_us`` (|tick interval - ``period``|, s) over
    the samples stamped in ``[start, end)`` (ns, the response window), from the plant's series
    file ``path``; the plant's own figures, from its first sample to its stop (the other nodes are
    stopped before it), kept as ``latency_us_whole_run`` and ``jitter_us_whole_run``. A figure
    stays the plant's when the file is missing or unreadable or holds too little of the window."""
    try:
        with np.load(path) as z:
            series = {k: z[k] for k in ("stamp_ns", "latency_s", "tick_stamp_ns", "tick_s")}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return plant_stats
    out = dict(plant_stats)
    latency = series["latency_s"][(series["stamp_ns"] >= start) & (series["stamp_ns"] < end)] * 1e6
    if latency.size:
        out["latency_us_whole_run"] = plant_stats.get("latency_us")
        out["latency_us"] = percentiles(latency)
    ticks = series["tick_s"][(series["tick_stamp_ns"] >= start) & (series["tick_stamp_ns"] < end)]
    if ticks.size > 2:
        out["jitter_us_whole_run"] = plant_stats.get("jitter_us")
        out["jitter_us"] = percentiles(jitter_us(ticks, period))
    return out


def bad_input(rec: Recording, reports: pathlib.Path) -> dict[str, dict[str, int]]:
    """Messages refused during the run, by reader: this process's (``fjm_run``) and each node's
    exit report (:data:`~fjm_control.ros.spin.REPORT_ENV`); a report that cannot be read is
    named as such."""
    out = {"fjm_run": dict(rec.bad)}
    for path in sorted(reports.glob("*.json")):
        try:
            out[path.stem] = {str(k): int(v) for k, v in json.loads(path.read_text())["bad_input"].items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            out[path.stem] = {f"exit report unreadable: {exc}": 1}
    return out


def recorder_tail(logdir: pathlib.Path) -> str:
    """The last line of the recorder's log, for a warning."""
    try:
        lines = (logdir / "recorder.log").read_text().strip().splitlines()
    except OSError:
        return "no recorder log"
    return f"its log ends: {lines[-1][-300:]}" if lines else "its log is empty"


def recover_bag(bag: pathlib.Path, published: int | None, code: int) -> dict:
    """The bag of a recorder that died (exit ``code``): rebuilt by :func:`fjm_control.io.reindex.reindex`
    when it was left unclosed, then summarised as :func:`bag_summary` does, with ``recorder_exit``
    and ``reindex`` (what was recovered) or ``error``."""
    from fjm_control.io.bag import BagError
    from fjm_control.io.reindex import reindex

    out: dict = {"path": str(bag), "recorder_exit": code}
    try:
        if not (bag / "metadata.yaml").exists():
            out["reindex"] = reindex(bag).as_dict()
        out |= bag_summary(bag, published)
    except BagError as exc:
        out["error"] = str(exc)
    except Exception as exc:
        out["error"] = f"{type(exc).__name__}: {exc} (fjm reindex {bag} tries again)"
    return out


def bag_summary(bag: pathlib.Path, published: int | None) -> dict:
    """Messages per topic in the closed bag, and the JointStates it holds against the plant's count."""
    from fjm_control.io.bag import read_bag
    from fjm_control.core.topics import JOINT_STATES

    b = read_bag(bag)
    recorded = b.topics.get(JOINT_STATES, ("", 0))[1]
    return {"path": str(bag), "storage": b.storage, "messages": {t: n for t, (_, n) in b.topics.items()},
            "joint_states_recorded": recorded, "joint_states_published": published,
            "joint_states_missing": None if published is None else published - recorded}


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time (s) of a live process, from /proc (None where unavailable)."""
    try:
        fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def lockstep_faults(stamps: np.ndarray, n_expected: int, dt_ns: int, plant_stats: dict | None) -> list[str]:
    """Why a lock-step record (stamps in ns) is not the offline loop's samples ``0 .. n_expected - 1``
    (period ``dt_ns``): samples missing, or the plant's statistics (``plant_stats.json``; None with
    an external plant) showing 0 V applied on a timeout. Empty when it is."""
    faults = []
    want = np.arange(n_expected, dtype=np.int64) * dt_ns
    if len(stamps) != n_expected or not np.array_equal(stamps, want):
        have = set(np.asarray(stamps, dtype=np.int64).tolist())
        lost = [int(ns) for ns in want if int(ns) not in have]
        extra = len(have - set(want.tolist()))
        where = f"; first missing {lost[0] / 1e9:.3f} s, last {lost[-1] / 1e9:.3f} s" if lost else ""
        faults.append(f"recorded {len(stamps)} samples of {n_expected}: {len(lost)} missing, "
                      f"{extra} off the grid{where}")
    timeouts = (plant_stats or {}).get("lockstep_timeouts", 0)
    if timeouts:
        faults.append(f"the plant applied 0 V {timeouts} times, on a lock-step timeout (plant_sim.log)")
    return faults


def _step_time_ns(rec: Recording) -> int | None:
    return int(round(first_step_time(rec.schedule) * 1e9)) if rec.schedule is not None else None


def response_window(schedule, stamps: np.ndarray, duration: float) -> tuple[int, int]:
    """The first step's window (ns, end exclusive) in the samples ``stamps``: to the next step or
    to ``duration`` s after the step, where ``fjm run`` ends control (:mod:`fjm_control.offline.steps`)."""
    steps = schedule_steps(schedule, stamps) if schedule is not None else []
    start = steps[0].stamp_ns if steps else int(stamps[0])
    end = control_end(start, duration)
    if steps:
        end = schedule_steps(schedule, stamps, end)[0].end_ns
    return start, end


def _num(value: float | None, fmt: str, unit: str, undefined: str) -> str:
    """``value`` in ``fmt`` and its ``unit``, or ``undefined`` for a metric that is not defined
    (None, JSON null)."""
    return f"{value:{fmt}} {unit}" if value is not None else undefined


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm run", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scheme", choices=SCHEMES, default="pd_flc_flc")
    ap.add_argument("--duration", type=float, default=5.0, help="seconds of response after the step")
    ap.add_argument("--lockstep", action="store_true",
                    help="advance the plant only on each sample's command (sim time)")
    ap.add_argument("--params", type=pathlib.Path, default=None,
                    help="ROS parameter file to use instead of the scheme's")
    ap.add_argument("--params-file", type=pathlib.Path, action="append", default=[], dest="extra_params",
                    help="parameter file applied over the scheme's (repeatable; e.g. from fjm identify)")
    ap.add_argument("--rate", type=float, default=None, help="sample rate in Hz (default: the file's, 1000)")
    ap.add_argument("--out", type=pathlib.Path, default=None, help="directory for logs and the recording")
    ap.add_argument("--bag", type=pathlib.Path, default=None,
                    help="also record every topic into this new rosbag2 directory (recorder node)")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage")
    ap.add_argument("--composed", action="store_true",
                    help="run the scheme's nodes in one process on one executor")
    ap.add_argument("--plant", choices=PLANTS, default="plant_sim",
                    help="external: start no plant, control whatever publishes /fjm/joint_states")
    ap.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=None,
                    help="SCHED_FIFO and locked memory in every node, set before the middleware starts "
                         "(a node warns where refused); default: on for a real-time run where permitted")
    ap.add_argument("--transport", choices=tuple(TRANSPORTS), default=None,
                    help="Fast DDS transport: udp (UDP on loopback only, config/fastdds_udp_loopback.xml) or "
                         "shm (Fast DDS's default: shared memory + UDP); default: udp, or the profile "
                         "FASTDDS_DEFAULT_PROFILES_FILE names")
    ap.add_argument("--publication", choices=PUBLICATION_MODES, default=None,
                    help="Fast DDS publication mode of every node; default: asynchronous with --composed, "
                         f"synchronous otherwise, unless {PUBLICATION_ENV} is set")
    ap.add_argument("--cpu-latency", action=argparse.BooleanOptionalAction, default=None,
                    help="every node holds a 0 us CPU latency request (/dev/cpu_dma_latency: idle CPUs poll, "
                         "never halt) while it runs; default: off (docs/interfaces.md, Real-time settings)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    log = (lambda s: None) if a.json else print
    try:
        spec = RunSpec(a.scheme, a.duration, a.lockstep, a.params, a.out, a.rate, a.bag, a.storage, a.composed,
                       extra_params=tuple(a.extra_params), realtime=a.realtime, plant=a.plant,
                       transport=a.transport, publication=a.publication, cpu_latency=a.cpu_latency)
        with bar(spec.duration, "fjm run", enabled=not a.json, unit="s") as shown:
            result = run(spec, log if a.json else shown.write, progress=lambda s: shown.update(s - shown.n))
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"fjm run: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"fjm run: stopped by {signal.Signals(signum).name}; all nodes stopped"
              + (f", bag {a.bag} closed" if a.bag is not None and (a.bag / "metadata.yaml").exists() else ""),
              file=sys.stderr)
        return 128 + signum
    if a.json:
        print(json.dumps(result))
        return 0
    m = result["schemes"][a.scheme]
    r = result["run"]
    print(f"recorded {r['samples']} samples after the step ({r['recorded']} in all) in {r['wall_s']:.1f} s")
    print(f"rise {_num(m['rise_time_s'], '.3f', 's', 'never')}, settling (5 %) "
          f"{_num(m['settling_time_s'], '.3f', 's', 'not within the run')}, overshoot "
          f"{_num(m['overshoot_pct'], '.2f', '%', 'n/a')}, max |deflection| "
          f"{_num(m['max_abs_deflection_deg'], '.2f', 'deg', 'n/a')}")
    print("modes: " + ", ".join(f"{x['freq_hz']:.2f} Hz @ {x['magnitude_db']:.1f} dB" for x in m["modes"]
                                if x["freq_hz"] is not None))
    lat = r.get("plant", {}).get("latency_us")
    if lat is not None:
        print(f"command latency over the response p50/p99/max {lat['p50'] * 1e-3:.2f} / {lat['p99'] * 1e-3:.2f} / "
              f"{lat['max'] * 1e-3:.2f} ms against a delay margin of {r['delay_margin_ms']:g} ms"
              + ("" if lat["max"] * 1e-3 < r["delay_margin_ms"] else
                 " (max beyond it: the response may not be the paper's)"))
    refused = {who: kinds for who, kinds in r.get("bad_input", {}).items() if kinds}
    if refused:
        print("input refused: " + "; ".join(
            f"{who} " + ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items(), key=lambda kv: -kv[1])[:3])
            + (", ..." if len(kinds) > 3 else "") for who, kinds in refused.items())
            + " (run.bad_input in --json; each node's log)")
    if "bag" in r:
        b = r["bag"]
        if "reindex" in b:
            x = b["reindex"]
            print(f"the recorder died ({b['recorder_exit']}); its bag was reindexed: {x['messages']} messages "
                  f"recovered, up to {x['last_log_s']:.3f} s of log time")
        if "error" in b:
            print(f"bag {b['path']}: {b['error']}")
        else:
            print(f"bag {b['path']} ({b['storage']}): {b['joint_states_recorded']} joint states of "
                  f"{b['joint_states_published']} published; " +
                  ", ".join(f"{t} {n}" for t, n in b["messages"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
