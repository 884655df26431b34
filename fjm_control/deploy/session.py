"""A run in session: its processes started in order, the response recorded in this process, the
nodes stopped in order (the plant after its command sources, the recorder last), and its results."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fjm_control.core.graph import COMPOSABLE, EXECUTABLES
from fjm_control.deploy import logdirs
from fjm_control.deploy.environment import policy, ros_env
from fjm_control.deploy.live import free_port, live_summary, live_url
from fjm_control.deploy.plan import (DRIVER_SETTINGS, LOCKSTEP_ACK_WAIT_S, composed_args, driver_disagreements,
                                     margin_ms, node_args)
from fjm_control.deploy.processes import command, cpu_seconds, crashed_nodes, memory_of, node_names, stop_all
from fjm_control.deploy.results import (MIN_SAMPLES, PartialRecord, ShortRun, bad_input, bag_summary, incomplete,
                                        lockstep_faults, log_tail, memory_summary, reader_health, recorder_tail,
                                        recover_bag, response_window, windowed_timing)
from fjm_control.deploy.shm import shm_entries
from fjm_control.deploy.spec import Resolved, RunSpec, resolve
from fjm_control.offline.evaluation import paper_metrics
from fjm_control.offline.steps import first_step_time
from fjm_control.ros import lifeline
from fjm_control.ros.entry import stop_signals_held
from fjm_control.ros.spin import REPORT_ENV, TEARDOWN_CUT, TEARDOWN_S
from fjm_plant_sim.stats import series_file

EXTERNAL_WAIT_S = 30.0
"""s: how long ``fjm run`` waits for its reader to match an external plant before it gives up."""
RECORDER_MATCH_S = 10.0
"""s: with an external plant, how long the recorder may take to show on the graph before the
scheme's nodes start anyway (the step waits for neither)."""

DRIVER_READ_S = 15.0
"""s: how long ``fjm run`` tries to learn an external plant's node name, then to read its parameters."""


class DriverRefused(RuntimeError):
    """An external plant whose settings disagree with the scheme's needs (nothing of the scheme started)."""


LOCKSTEP_DRAIN_S = 2.0
"""A lock-step plant exits after its last sample, possibly before this process has taken in the
last ones still in flight: the record ends only once no sample has come for this long."""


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
    arrived: dict[int, float] | None = None
    """With an external plant: each sample's arrival (``time.monotonic`` s) by stamp."""
    answers: dict[int, tuple[float, float]] | None = None
    """With an external plant: each command's first arrival (ns, ``time.time_ns``: the clock of a
    plant's stamps on this machine) and voltage (V) by the stamp it answers."""
    sources: Callable[[], int] = lambda: 0
    """The publishers of the joint states this process's reader is matched with."""

    def refuse(self, topic: str, why: str) -> None:
        key = f"{topic}: {why}"
        self.bad[key] = self.bad.get(key, 0) + 1

    def add(self, ns: int, row: tuple[float, ...]) -> None:
        self.samples[ns] = row
        self.added_at = time.monotonic()
        if self.arrived is not None:
            self.arrived.setdefault(ns, self.added_at)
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


def record(stop_when, timeout: float, rec: Recording, on_tick, stop, leave: list | None = None) -> None:
    """Record the joint states (by joint name) and the schedule into ``rec`` until ``stop_when(rec)``
    or ``timeout`` s; a message that cannot be read is counted in ``rec.bad``; ``on_tick(node)``
    once first, then ``on_tick(None)`` every 0.05 s. Then ``stop()`` stops the graph and returns
    the names of its nodes, and this process's node (on a context of its own) is destroyed once
    they have left its graph (:func:`~fjm_control.ros.spin.wait_gone`), not while they tear down
    (:data:`~fjm_control.ros.spin.TEARDOWN_SPIN`), within
    :func:`~fjm_control.ros.spin.bounded_teardown`; with ``leave`` (a list) it is appended there
    instead, for a caller that ends its process without a teardown (Fast DDS can hang in one:
    docs/known-issues.md). :class:`Interrupted` on one of :data:`STOP_SIGNALS`, after clean-up."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from fjm_control.core.cdr import decode_joint_state
    from fjm_control.core.messages import BadMessage, read_command, read_joint_sample, read_schedule, read_stamp
    from fjm_control.core.topics import JOINT_STATES, REFERENCE, VOLTAGE_CMD
    from fjm_control.ros.qos import RUN_RECORDER_QOS, SCHEDULE_READER_QOS
    from fjm_control.ros.spin import bounded_teardown, record_signals, spin_nodes, wait_gone

    context = rclpy.Context()
    rclpy.init(args=["fjm_run"], context=context)
    node = rclpy.create_node("fjm_run_recorder", context=context)

    def on_js(data: bytes) -> None:
        try:
            msg = decode_joint_state(data)
            rec.add(read_stamp(msg.header.stamp), read_joint_sample(msg))
        except BadMessage as exc:
            rec.refuse(JOINT_STATES, str(exc))

    def on_cmd(data: bytes) -> None:
        now = time.time_ns()
        try:
            msg = decode_joint_state(data)
            volts, ns = read_command(msg), read_stamp(msg.header.stamp)
        except BadMessage as exc:
            rec.refuse(VOLTAGE_CMD, str(exc))
            return
        rec.answers.setdefault(ns, (now, volts))

    def on_ref(msg: Float64MultiArray) -> None:
        try:
            rec.schedule = read_schedule(msg)
        except BadMessage as exc:
            rec.refuse(REFERENCE, str(exc))

    def until() -> bool:
        on_tick(None)
        return stop_when(rec) or time.monotonic() - start >= timeout

    rec.sources = node.create_subscription(JointState, JOINT_STATES, on_js, RUN_RECORDER_QOS,
                                           raw=True).get_publisher_count
    node.create_subscription(Float64MultiArray, REFERENCE, on_ref, SCHEDULE_READER_QOS)
    if rec.answers is not None:
        node.create_subscription(JointState, VOLTAGE_CMD, on_cmd, RUN_RECORDER_QOS, raw=True)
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
            if leave is not None:
                leave.append(node)
            else:
                with bounded_teardown():
                    node.destroy_node()
                    rclpy.try_shutdown(context=context)
            for sig, handler in old.items():
                signal.signal(sig, handler)
    if interrupted:
        raise Interrupted(interrupted[0])


def record_at(priority: int | None, *args) -> None:
    """:func:`record` with this thread, and the middleware's threads it starts, at SCHED_FIFO
    ``priority`` (None: as it is; where not permitted, as it is) while it records, then back."""
    before = (os.sched_getscheduler(0), os.sched_getparam(0)) if priority else None
    if priority:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    try:
        record(*args)
    finally:
        if before is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, *before)


def _step_time_ns(rec: Recording) -> int | None:
    return int(round(first_step_time(rec.schedule) * 1e9)) if rec.schedule is not None else None


def run(spec: RunSpec | Resolved, log=print, progress=None,
        beside: dict[str, tuple[list[str], str]] | None = None, leave: list | None = None) -> dict:
    """Resolve and run ``spec`` and return ``{"schemes": {scheme: metrics}, "run": {...}}``; ``log``
    takes the progress lines, ``progress(seconds)`` (if given) the seconds of response recorded so
    far; ``beside`` adds processes that are no node of the scheme, started after it with this
    process's environment and stopped with its controllers: process name -> (argv, its ROS node's
    name); ``leave``: this process's reader is appended there, not torn down (:func:`record`).
    ValueError (nothing started) for what :func:`~fjm_control.deploy.spec.resolve` refuses."""
    beside = beside if beside is not None else {}
    r = spec if isinstance(spec, Resolved) else resolve(spec)
    spec = r.spec
    if spec.duration is None:
        raise ValueError("fjm run needs a duration")
    if spec.live is not None:
        r = Resolved(dataclasses.replace(spec, live=free_port(spec.live_host, spec.live)), r.params, r.docs)
        spec = r.spec
    scheme, duration, lockstep, out, bag = spec.scheme, spec.duration, spec.lockstep, spec.out, spec.bag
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
    rate = spec.rate
    pol = policy(spec.realtime, lockstep, spec.cpu_latency, spec.publication, spec.composed, env,
                 spec.gc_mode, spec.pin, spec.lock_memory)
    env |= pol.process_env()
    n_expected = int(round(duration * rate)) + 1
    margin = margin_ms(spec)

    warm: dict[str, object] = {}
    names = tuple(n for n in spec.nodes if n != "recorder")
    external = spec.plant == "external"
    if external:
        rec.arrived, rec.answers = {}, {}
    waiting: dict[str, object] = {}

    def launch(which: dict[str, list[str]]) -> None:
        for name, cmd in which.items():
            f = open(logdir / f"{name}.log", "w")
            penv = lifeline.child_env(env if name in beside else env | pol.node_env(name))
            # Entry points take SIGINT/SIGTERM once they can (fjm_control/ros/entry.py); the idle
            # readers are plain modules.
            with stop_signals_held() if name in EXECUTABLES else contextlib.nullcontext():
                procs[name] = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=penv,
                                               start_new_session=True)

    def recorder_matched() -> bool:
        from fjm_control.core.topics import JOINT_STATES

        node = waiting["node"]
        return any(e.node_name == "recorder" for e in node.get_subscriptions_info_by_topic(JOINT_STATES))

    def driver_checked(now: float) -> bool:
        """The external plant's settings read (or given up on) and compared with the scheme's needs;
        DriverRefused naming each disagreement unless ``accept_driver``."""
        from fjm_control.core.topics import JOINT_STATES
        from fjm_control.ros.remote_params import ask, numbers, parameter_client, publisher_of

        d = waiting.setdefault("driver", {"at": now})
        if "values" in d:
            return True
        node = waiting["node"]
        if "client" not in d:
            target = publisher_of(node, JOINT_STATES)
            if target is None and now - d["at"] < DRIVER_READ_S:
                return False
            d["name"] = target
            d["client"] = parameter_client(node, target) if target is not None else None
            d["asked"] = now
        cli, futures = d["client"], d.get("futures")
        if cli is not None and futures is None and cli.service_is_ready():
            d["futures"] = futures = ask(cli, DRIVER_SETTINGS)
        if futures is not None and all(f.done() for f in futures):
            d["values"] = numbers(DRIVER_SETTINGS, futures)
        elif cli is None or now - d["asked"] > DRIVER_READ_S:
            d["values"] = numbers(DRIVER_SETTINGS, futures) if futures is not None else None
        else:
            return False
        if cli is not None:
            node.destroy_client(cli)
        d["disagreements"] = driver_disagreements(d["values"], rate, margin)
        if d["disagreements"]:
            named = "; ".join(d["disagreements"])
            who = d["name"] if d["name"] is not None else "the external plant"
            if not spec.accept_driver:
                raise DriverRefused(f"{who} disagrees with {scheme}'s needs: {named} (nothing started; "
                                    f"--accept-driver goes on)")
            log(f"fjm run: warning: {who} disagrees with {scheme}'s needs: {named} (going on: --accept-driver)")
        return True

    def ready_for_scheme() -> bool:
        """With an external plant: this process's reader is matched with it, and the recorder (if
        any) is on the graph, before the scheme's nodes start (the reference steps a fixed time
        after the first sample it receives, so every reader must be there first; a plant that holds
        its first sample for its readers, ``wait_for_subscribers``, waits for the scheme's)."""
        now = time.monotonic()
        if rec.sources() < 1:
            if now - waiting["since"] > EXTERNAL_WAIT_S:
                raise RuntimeError(f"no external plant publishes /fjm/joint_states within {EXTERNAL_WAIT_S:g} s "
                                   f"(ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}): is its driver running, on this "
                                   f"domain and transport?")
            return False
        if not driver_checked(now):
            return False
        if bag is not None and "recorder" not in procs:
            launch({"recorder": command("recorder") + node_args("recorder", r, logdir)})
            waiting["recorder"] = now
            return False
        if bag is not None and not recorder_matched():
            if now - waiting["recorder"] < RECORDER_MATCH_S:
                return False
            log(f"fjm run: warning: the recorder is not on the graph {RECORDER_MATCH_S:g} s after its start; "
                f"starting the scheme anyway (the bag may lack the start of the response)")
        return True

    def spawn(node_handle) -> None:
        if node_handle is not None:
            waiting["node"], waiting["since"] = node_handle, time.monotonic()
        if "started" not in waiting:
            if external and not ready_for_scheme():
                return
            waiting["started"] = time.monotonic()
            launches = {name: command(name) + node_args(name, r, logdir) for name in names}
            if spec.composed:
                inside = tuple(n for n in names if n in COMPOSABLE)
                launches = {"composed": command("composed") + composed_args(r, logdir, inside)} | {
                    n: cmd for n, cmd in launches.items() if n not in inside}
            if bag is not None and "recorder" not in procs:
                launches["recorder"] = command("recorder") + node_args("recorder", r, logdir)
            launches |= {name: argv for name, (argv, _) in beside.items()}
            launch(launches)
            log(f"fjm run: {scheme}, {'lock-step' if lockstep else 'real-time'}, {duration:g} s; "
                f"nodes {', '.join(procs)}; {pol.describe()}; logs in {logdir}")
            if spec.live is not None:
                log(f"fjm run: live view on {live_url(spec)} (Foxglove: Open connection, Foxglove WebSocket; "
                    f"layout config/fjm_live_layout.json)")
            return
        if not warm and rec.last_ns is not None and rec.last_ns - rec.first_ns > 1_000_000_000 \
                and time.monotonic() - waiting["started"] > 1.0:
            warm["t"] = time.monotonic()
            warm["cpu"] = {n: cpu_seconds(p.pid) for n, p in procs.items()}

    def done(rec: Recording) -> bool:
        if any(p.poll() is not None for n, p in procs.items() if n not in ("plant_sim", "composed", "recorder", "fjm_live")):
            return True
        for waited in ("recorder", "fjm_live"):
            p = procs.get(waited)
            if p is not None and rec.first_ns is None and p.poll() is not None:
                return True
        if lockstep:
            plant = procs.get("plant_sim", procs.get("composed"))
            if progress is not None:
                progress(min(duration, len(rec.samples) / rate))
            quiet = time.monotonic() - rec.added_at > LOCKSTEP_DRAIN_S
            return len(rec.samples) >= n_expected or (plant.poll() is not None and quiet)
        step = _step_time_ns(rec)
        if step is None or rec.last_ns is None:
            return False
        if progress is not None:
            progress(min(duration, max(0.0, (rec.last_ns - step) * 1e-9)))
        return rec.last_ns >= step + int(duration * 1e9)

    t0 = time.monotonic()
    cpu: dict[str, float] = {}
    memory: dict[str, dict[str, float]] = {}
    codes: dict[str, int] = {}

    def stop() -> set[str]:
        memory.update({n: m for n, p in procs.items() if (m := memory_of(p.pid)) is not None})
        if warm:
            end = {n: cpu_seconds(p.pid) for n, p in procs.items()}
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
        return node_names((n for n, c in codes.items() if c not in (-signal.SIGKILL, TEARDOWN_CUT)), names,
                          {p: node for p, (_, node) in beside.items()})

    # With an external plant the loop's health is what this reader sees: at the recorder's
    # priority it keeps up beside the real-time nodes, so that it measures the driver, not itself.
    reader_priority = EXECUTABLES["recorder"].rt_priority if external and pol.realtime[0] else None
    record_at(reader_priority, done, 60.0 + (20.0 if lockstep else 2.0) * duration, rec, spawn, stop, leave)
    wall = time.monotonic() - t0
    recorder_code = codes.pop("recorder", None)
    live_code = codes.pop("fjm_live", None)
    if live_code is not None and crashed_nodes({"fjm_live": live_code}, shm_before, log):
        if rec.first_ns is None:
            raise RuntimeError(f"the live view exited with {live_code} before the first sample (the plant "
                               f"waits for it); {log_tail(logdir, 'fjm_live')}")
        log(f"fjm run: warning: the live view exited with {live_code}; the run went on without it "
            f"({log_tail(logdir, 'fjm_live')})")
    crashed = crashed_nodes(codes, shm_before, log)
    if crashed:
        tails = {n: (logdir / f"{n}.log").read_text()[-2000:] for n in crashed}
        raise RuntimeError(f"nodes exited with errors {crashed}:\n" +
                           "\n".join(f"--- {n}\n{t}" for n, t in tails.items()))
    if recorder_code not in (None, 0) and rec.first_ns is None:
        raise RuntimeError(f"the recorder exited with {recorder_code} before the first sample (the plant "
                           f"waits for it); {recorder_tail(logdir)}")
    stamps, data = rec.arrays()
    stats_path = logdir / "plant_stats.json"
    plant_stats = json.loads(stats_path.read_text()) if stats_path.exists() else None
    if len(stamps) < MIN_SAMPLES:
        raise ShortRun(len(stamps), logdir, plant_stats)
    start, end = response_window(rec.schedule, stamps, duration)
    partial = None if lockstep else incomplete(_step_time_ns(rec), stamps, end, int(round(1e9 / rate)))
    if partial is not None:
        raise PartialRecord(f"no figures: {partial}"
                            + (f"; the bag {bag} may hold it all (fjm report)" if bag is not None else "")
                            + f"; logs in {logdir}")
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
                      "realtime": {"on": pol.realtime[0], "why": pol.realtime[1], "gc": pol.gc_mode,
                                   "lock_memory": pol.memory_lock[0], "lock_why": pol.memory_lock[1]},
                      "publication": {"mode": pol.publication[0], "why": pol.publication[1]},
                      "cpu_latency": {"on": pol.cpu_latency[0], "why": pol.cpu_latency[1]},
                      "logs": str(logdir)}}
    if lockstep:
        result["run"]["speed_x_realtime"] = duration / wall
    result["run"]["cpu_pct"] = cpu
    result["run"]["memory_mb"] = memory_summary(memory, beside)
    result["run"]["delay_margin_ms"] = margin
    if "driver" in waiting:
        d = waiting["driver"]
        result["run"]["driver"] = {"node": d.get("name"), "parameters": d.get("values"),
                                   "disagreements": d.get("disagreements", [])}
    if plant_stats is not None:
        result["run"]["plant"] = plant_stats
    elif rec.answers is not None:
        result["run"]["plant"] = reader_health(stamps, data[:, 4], rec.arrived, rec.answers, start, end,
                                               1.0 / rate)
    if spec.live is not None:
        result["run"]["live"] = live_summary(logdir / "live_stats.json", live_url(spec)) | {"exit": live_code}
    mixer_stats = logdir / "mixer_stats.json"
    if mixer_stats.exists():
        result["run"]["mixer"] = json.loads(mixer_stats.read_text())
    result["run"]["bad_input"] = bad_input(rec.bad, reports)
    if bag is not None:
        published = plant_stats.get("samples") if plant_stats is not None else None
        if crashed_nodes({"recorder": recorder_code}, shm_before, log):
            log(f"fjm run: warning: the recorder exited with {recorder_code}; {recorder_tail(logdir)}")
            result["run"]["bag"] = recover_bag(bag, published, recorder_code)
        else:
            result["run"]["bag"] = bag_summary(bag, published)
    if out is not None:
        np.savez(out / f"{scheme}.npz", stamp_ns=stamps, data=data)
    return result
