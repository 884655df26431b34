"""A run's environment: the transport, the publication mode and the real-time policy of its nodes.

DDS traffic stays on this machine: UDP on loopback alone unless the caller names a Fast DDS profile;
``--transport`` chooses Fast DDS's transport (:data:`TRANSPORTS`). Real-time settings are handed to
each node through the variables of :mod:`fjm_control.ros.realtime`, read before its middleware starts.
"""

from __future__ import annotations

import dataclasses
import os

from fjm_control.core.graph import EXECUTABLES
from fjm_control.deploy.files import config_file
from fjm_control.ros.realtime import (CPU_LATENCY_ENV, ENV as REALTIME_ENV, GC_ENV, GC_MODES as NODE_GC_MODES,
                                     LOCK_ENV, LOCK_MODES as NODE_LOCK_MODES, lock_permitted, parse_lock,
                                     permitted as realtime_permitted)

GC_MODES = (*NODE_GC_MODES, "normal")
"""``RunSpec.gc_mode``: the nodes' :data:`~fjm_control.ros.realtime.GC_ENV` (``normal``: unset)."""
LOCK_MODES = NODE_LOCK_MODES
"""``RunSpec.lock_memory``, ``--lock-memory``: the real-time nodes' :data:`~fjm_control.ros.realtime.LOCK_ENV`."""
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


def transport_env(transport: str | None, environ: dict[str, str]) -> dict[str, str]:
    """The variables that give every node the transport ``transport`` (from :data:`TRANSPORTS`;
    None: :data:`DEFAULT_TRANSPORT`, or the profile and discovery range of ``environ`` where its
    ``FASTDDS_DEFAULT_PROFILES_FILE`` names a profile): what ``fjm run`` and the launch files set."""
    out: dict[str, str] = {}
    if transport is None and not environ.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        transport = DEFAULT_TRANSPORT
    if transport == "udp":
        out["FASTDDS_DEFAULT_PROFILES_FILE"] = str(config_file(UDP_PROFILE, ".xml"))
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    elif transport == "shm":
        out["FASTDDS_DEFAULT_PROFILES_FILE"] = str(config_file(PROFILE, ".xml"))
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if "ROS_AUTOMATIC_DISCOVERY_RANGE" not in out and not environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return out


def ros_env(transport: str | None = None) -> dict[str, str]:
    """The environment of every node of ``fjm run``: this process's, the transport
    (:func:`transport_env`) and a private domain unless the caller set ``ROS_DOMAIN_ID``."""
    env = dict(os.environ)
    env |= transport_env(transport, env)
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


def memory_lock_choice(asked: str | None, realtime_on: bool, environ: dict[str, str],
                       permitted=lock_permitted) -> tuple[str, str]:
    """How a real-time run's nodes lock their memory (:data:`~fjm_control.ros.realtime.LOCK_MODES`),
    and why: only with SCHED_FIFO; ``asked`` (``--lock-memory``) decides, then a
    :data:`~fjm_control.ros.realtime.LOCK_ENV` the caller set; by default ``touched`` where
    ``permitted()`` (None or the reason it is refused) allows locking, else ``off``."""
    given = environ.get(LOCK_ENV, "").strip()
    inherited = parse_lock(given) if given else None
    if not realtime_on:
        return "off", "no SCHED_FIFO" + (" (--lock-memory needs it)" if asked not in (None, "off") else "")
    if asked is not None:
        return parse_lock(asked), "--lock-memory"
    if inherited is not None:
        return inherited, f"{LOCK_ENV} of the environment"
    refused = permitted()
    if refused is not None:
        return "off", f"not permitted here: {refused}"
    return "touched", "default (permitted here)"


def cpu_latency_choice(asked: bool | None) -> tuple[bool, str]:
    """Whether a run's nodes hold a 0 µs CPU latency request, and why: ``--cpu-latency`` /
    ``--no-cpu-latency`` (``asked``), by default not. Idle CPUs then poll, which cut the hops here
    (a bare ring's median by a third to two thirds), but on this VM a polling vCPU was taken away
    by the host for 3-8 ms now and then: the stale samples and the maxima rose in the recorded
    configurations (docs/performance.md, "CPU latency request"; :mod:`fjm_control.ros.realtime`)."""
    if asked is None:
        return False, "default (off)"
    return asked, "--cpu-latency" if asked else "--no-cpu-latency"


def realtime_env(name: str, on: bool, gc_mode: str, pin: bool = False, cpu_latency: bool = False,
                 lock: str | None = None) -> dict[str, str]:
    """The real-time variables of executable ``name``'s process (:mod:`fjm_control.ros.realtime`):
    its ``rt_priority`` when ``on`` and it has one (``pin``: the plant alone on the last CPU, the rest on the
    others), its memory ``lock`` mode if given (``off`` when not ``on``), a 0 µs CPU latency request with
    ``cpu_latency``, and ``gc_mode`` unless ``normal``."""
    out: dict[str, str] = {}
    if cpu_latency:
        out[CPU_LATENCY_ENV] = "0"
    on = on and EXECUTABLES[name].rt_priority > 0
    if lock is not None:
        out[LOCK_ENV] = lock if on else "off"
    if on:
        out[REALTIME_ENV] = str(EXECUTABLES[name].rt_priority)
        ncpu = os.cpu_count() or 1
        if pin and ncpu > 1:
            cpus = [ncpu - 1] if name == "plant_sim" else list(range(ncpu - 1))
            out[REALTIME_ENV] += ":" + ",".join(map(str, cpus))
    if gc_mode != "normal":
        out[GC_ENV] = gc_mode
    return out


@dataclasses.dataclass(frozen=True)
class Policy:
    """The real-time policy of a run's nodes, each choice with why it was made."""

    realtime: tuple[bool, str]
    cpu_latency: tuple[bool, str]
    publication: tuple[str, str]
    gc_mode: str = "normal"
    pin: bool = False
    memory_lock: tuple[str, str] = ("off", "no SCHED_FIFO")

    def process_env(self) -> dict[str, str]:
        """Variables every node gets."""
        return {PUBLICATION_ENV: self.publication[0].upper()}

    def node_env(self, name: str) -> dict[str, str]:
        """Variables executable ``name`` gets (:func:`realtime_env`)."""
        return realtime_env(name, self.realtime[0], self.gc_mode, self.pin, self.cpu_latency[0],
                            self.memory_lock[0])

    def describe(self) -> str:
        (rt, rt_why), (cpu, cpu_why), (pub, pub_why) = self.realtime, self.cpu_latency, self.publication
        lock, lock_why = self.memory_lock
        return (f"SCHED_FIFO {'on' if rt else 'off'}: {rt_why}; memory lock {lock}: {lock_why}; "
                f"CPU latency request {'0 us' if cpu else 'off'}: {cpu_why}; {pub} publication: {pub_why}")


def policy(realtime: bool | None, lockstep: bool, cpu_latency: bool | None, publication: str | None,
           composed: bool, environ: dict[str, str], gc_mode: str | None = None, pin: bool = False,
           lock_memory: str | None = None) -> Policy:
    """The :class:`Policy` of a run asked for these options (None: the default)."""
    rt = realtime_choice(realtime, lockstep)
    return Policy(rt, cpu_latency_choice(cpu_latency), publication_choice(publication, composed, environ),
                  gc_mode if gc_mode is not None else "normal", pin,
                  memory_lock_choice(lock_memory, rt[0], environ))
