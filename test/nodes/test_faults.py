"""Faults with real processes: ``kill -9`` of each node during a run, the plant disappearing, and
a clean SIGINT of ``fjm run``.

The graph is PD-FLC-IS plus the non-collocated FLC (every node type at once), following a ±10
degree square wave so that the deflection, hence the non-collocated FLC's term, is never idle.
While a command source is down the plant applies 0 V and the hub coasts (tens of degrees in a
second from a swing); the hub-angle latch is set to 360 degrees here so that a coast does not
need ``/fjm/reset`` before control can resume.

The graph runs at :data:`RATE_HZ` = 500 Hz (``FJM_FAULT_RATE_HZ`` overrides it, e.g. 1000 for the 1 kHz figures): six Python nodes and the probe at 1 kHz on a shared
2-core machine made the plant tick at 770-900 Hz with 70-83 % of the commands late, and the
probe's view of which sample was newest then lags by several ticks (test_ros_graph.py runs at
500 Hz for the same reason; the 1 kHz figures are in docs/interfaces.md). A probe records every
sample and command with its receive time. The assertions use the stamps the plant reports (its
simulated time), never the probe's receive times to judge the plant; the plant's own wall-clock
figures (its watchdog log in ``stats_file``: the newest command's age when 0 V was decided and
when it was reported) are printed with the rest (``pytest -s``), not asserted: they are timing.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import psutil
import pytest
from fjm_control.deploy.shm import shm_in_use
from rosgraph import BIN, CLEAN_EXITS, STOP_S, Probe, env_for, new_domain, stop_processes, udp_env



def private_domain() -> int:
    """A DDS domain no concurrent test process uses (claimed through test/rosgraph.py)."""
    return new_domain()


RATE_HZ = float(os.environ.get("FJM_FAULT_RATE_HZ", "500"))
DT_NS = int(round(1e9 / RATE_HZ))
COMMAND_TIMEOUT_NS = 3_000_000
"""plant_sim ``command_timeout`` (its default)."""
MAX_COMMAND_AGE_S = 0.05
"""plant_sim ``max_command_age``: widened, so that a loaded machine's late answers are still
applied (which voltages the plant applies is judged here, not how soon)."""
INPUT_TIMEOUT_NS = 5_000_000
"""mixer ``input_timeout`` (its default)."""
STEP_DEG = 10.0
MIN_ZERO_S = 0.3
"""Of the 0.5 s between a kill and the restart, the plant must report 0 V for at least this long."""
STEP_PERIOD = 0.5



HUB_LIMIT_DEG = 0.0
"""The hub latch off: a fresh-clone suite run's loop, its latency past the delay margin, swung
the hub past a 360 deg limit, and the latched plant never drove again; the latch has its own
tests (test_driver_contract, test_check_driver)."""


def params_file(tmp: pathlib.Path) -> pathlib.Path:
    n = int(120 / STEP_PERIOD)
    times = [round(i * STEP_PERIOD, 3) for i in range(n)]
    steps = [STEP_DEG if i % 2 == 0 else -STEP_DEG for i in range(n)]
    text = {
        "plant_sim": {"rate_hz": RATE_HZ, "command_timeout": COMMAND_TIMEOUT_NS * 1e-9, "hub_limit_deg": HUB_LIMIT_DEG,
                      "max_command_age": MAX_COMMAND_AGE_S,
                      "stats_file": str(tmp / "plant_stats.json")},
        "reference": {"step_times": times, "steps_deg": steps},
        "zvdd_shaper": {"rate_hz": RATE_HZ},
        "pd_flc": {"rate_hz": RATE_HZ, "use_shaped_reference": True},
        "nc_flc": {"rate_hz": RATE_HZ},
        "mixer": {"inputs": ["pd_flc", "nc_flc"], "input_timeout": INPUT_TIMEOUT_NS * 1e-9},
    }
    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v) if isinstance(v, float) else str(v)

    lines = []
    for node, params in text.items():
        lines += [f"{node}:", "  ros__parameters:"] + [f"    {k}: {value(v)}" for k, v in params.items()]
    path = tmp / "faults.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def spin(probe: Probe, cond, timeout: float) -> bool:
    """Spin the probe until ``cond()`` (checked every 50 ms, as it scans the recording)."""
    end = time.monotonic() + timeout
    next_check = 0.0
    while time.monotonic() < end:
        now = time.monotonic()
        if now >= next_check:
            if cond():
                return True
            next_check = now + 0.05
        probe.executor.spin_once(timeout_sec=0.01)
    return cond()


class Graph:
    """The node processes; each can be killed and started again with the same arguments."""

    def __init__(self, env: dict, tmp: pathlib.Path, params: pathlib.Path) -> None:
        self.env, self.tmp, self.params = env, tmp, params
        self.procs: dict[str, subprocess.Popen] = {}
        self.starts: dict[str, int] = {}

    def start(self, name: str, *extra: str) -> None:
        k = self.starts.get(name, 0)
        self.starts[name] = k + 1
        log = open(self.tmp / f"{name}.{k}.log", "w")
        self.procs[name] = subprocess.Popen(
            [str(BIN / name), "--ros-args", "--params-file", str(self.params), *extra],
            env=self.env, stdout=log, stderr=subprocess.STDOUT)

    def kill(self, name: str) -> None:
        p = self.procs[name]
        os.kill(p.pid, signal.SIGKILL)
        assert p.wait(timeout=10) == -signal.SIGKILL

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def stop(self) -> dict[str, int | None]:
        """SIGINT every process; exit codes (None: had to be killed)."""
        return stop_processes(self.procs)


class Recorder:
    """Everything the graph publishes, with receive times (monotonic s) and, for commands, the
    newest plant stamp the probe had received when the command arrived."""

    def __init__(self, probe: Probe) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from fjm_control.core.messages import stamp_ns
        from fjm_control.core.topics import JOINT_STATES, REFERENCE, REFERENCE_SHAPED, VOLTAGE_CMD
        from fjm_control.ros.qos import LATCHED_QOS

        self.stamp_ns = stamp_ns
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
        self.js: list[tuple[int, float, float]] = []
        self.newest = 0
        self.cmds: dict[str, dict[int, tuple[float, float, int]]] = {"vcmd": {}, "pd": {}, "nc": {}, "shaped": {}}
        self.schedules: list[tuple[float, list[float]]] = []
        node = probe.node
        node.create_subscription(JointState, JOINT_STATES, self.on_js, deep)
        for key, topic, field in (("vcmd", VOLTAGE_CMD, "effort"), ("pd", "/fjm/cmd/pd_flc", "effort"),
                                  ("nc", "/fjm/cmd/nc_flc", "effort"),
                                  ("shaped", REFERENCE_SHAPED, "position")):
            node.create_subscription(JointState, topic, self.listener(key, field), deep)
        node.create_subscription(Float64MultiArray, REFERENCE,
                                 lambda m: self.schedules.append((time.monotonic(), list(m.data))),
                                 LATCHED_QOS)

    def on_js(self, msg) -> None:
        ns = self.stamp_ns(msg.header.stamp)
        self.js.append((ns, msg.effort[0], time.monotonic()))
        self.newest = max(self.newest, ns)

    def listener(self, key: str, field: str):
        store = self.cmds[key]

        def cb(msg) -> None:
            store[self.stamp_ns(msg.header.stamp)] = (getattr(msg, field)[0], time.monotonic(), self.newest)
        return cb

    def received(self, key: str, after: float, before: float = math.inf) -> dict[int, tuple[float, float, int]]:
        """Commands received in (after, before), scanning back from the newest (receive order)."""
        out = {}
        for s, v in reversed(self.cmds[key].items()):
            if v[1] <= after - 1.0:
                break
            if after < v[1] < before:
                out[s] = v
        return out

    def samples(self, after: float, before: float = math.inf) -> list[tuple[int, float, float]]:
        out = []
        for x in reversed(self.js):
            if x[2] <= after:
                break
            if x[2] < before:
                out.append(x)
        return out[::-1]


def after_kill(stamps, dead_ns: int) -> list[int]:
    """Stamps of samples published after the killed node was gone (system time ``dead_ns``,
    read once it was reaped: read before the signal, it let a starved test process's delay
    between the two count as the node's, 172 answers beside two SCHED_FIFO loops). A sample's stamp is
    never later than its publication, bar the first tick's lateness (well under 5 ms): a command
    answering one cannot come from the killed node. (The probe's receipt times cannot tell: a
    starved probe receives commands sent before the kill long after it.)"""
    return sorted(s for s in stamps if s > dead_ns + 5_000_000)


def time_to_zero(rec: Recorder, t_kill: float, dead_ns: int) -> dict[str, float]:
    """Judged on the plant's stamps over the whole record (its stamps may lag the wall clock, so
    the kill is placed only after the last sample the probe had received by then): the longest
    run at 0 V after that sample lasts at least :data:`MIN_ZERO_S` (the source is dead); before
    it, a run of one voltage that some command carried (the last the plant applied; not
    necessarily the newest the probe saw, which a starved plant may never have received in
    time), and no command answering a sample surely published after the kill. Returned, in stamp
    time: ``held_samples``, how many samples reported that voltage (``held_ms`` the same in stamp
    time), ``from_stamp_ms`` from its command's
    stamp to the first period at 0 V (the hold plus the command's latency), and ``zero_stamp``,
    the stamp of the first sample at 0 V, to look up the plant's own wall-clock figures."""
    last_before = max(s for s, _, rx in rec.js if rx < t_kill)
    every = sorted({s: e for s, e, _ in rec.js}.items())
    runs, k = [], None
    for i, (s, e) in enumerate(every):
        if s <= last_before or e != 0.0:
            k = None
            continue
        if k is None:
            k = i
            runs.append([i, i + 1])
        runs[-1][1] = i + 1
    assert runs, "the plant never reported 0 V after the kill"
    k, end = max(runs, key=lambda r: every[r[1] - 1][0] - every[r[0]][0])
    js = every[:end]
    while k > 0 and js[k - 1][1] == 0.0:
        k -= 1
    trace = [(round((s - js[k][0]) * 1e-6, 3), e) for s, e in js[max(0, k - 10):k + 10]]
    assert k > 0, "no voltage was applied before the kill"
    assert (js[-1][0] - js[k][0]) * 1e-9 >= MIN_ZERO_S, f"0 V only for the last samples: {trace}"
    before = {s: v for s, v in rec.cmds["vcmd"].items() if s < js[k][0]}
    late = after_kill(before, dead_ns)
    assert late == [], f"{len(late)} commands answered samples published after their source was killed"
    v_last = js[k - 1][1]
    sources = [s for s, v in before.items() if v[0] == v_last]
    assert sources, f"the plant applied {v_last} V, which no command carried: {trace}"
    first = k - 1
    while first > 0 and js[first - 1][1] == v_last and js[first - 1][0] > max(sources):
        first -= 1
    return {"held_samples": k - first, "held_ms": (js[k][0] - js[first][0]) * 1e-6,
            "from_stamp_ms": (js[k][0] - DT_NS - max(sources)) * 1e-6,
            "zero_stamp": js[k][0]}


def plant_trip(stats: dict, stamp: int) -> dict[str, float]:
    """The plant's record of the watchdog trip reported by the sample stamped ``stamp``: ages (ms)
    of the newest command when the plant decided 0 V and when it reported it."""
    trips = {s: (z, r) for s, z, r in stats["watchdog_trips"]}
    assert stamp in trips, f"the plant logged no watchdog trip for the 0 V sample {stamp}"
    z, r = trips[stamp]
    return {"zero_ms": round(z * 1e3, 3), "reported_ms": round(r * 1e3, 3) if r is not None else None}


def mixer_outputs_after(rec: Recorder, stamp: int, since: float, before: float = math.inf) -> list[tuple[int, bool]]:
    """Mixer outputs answering samples stamped after ``stamp``, received in (``since``,
    ``before``), in stamp order: (stamp, whether the output equals PD-FLC's command alone)."""
    pd = rec.cmds["pd"]
    return sorted((s, v == pd[s][0]) for s, (v, _, _) in rec.received("vcmd", since, before).items()
                  if s > stamp and s in pd)


def nc_term_dropped(rec: Recorder, t_kill: float, t_restart: float) -> dict[str, float]:
    """Stamp span (ms) from nc_flc's last command to the first mixer output without its term."""
    nc = rec.received("nc", t_kill - 5.0, t_restart)
    n_last = max(nc)
    v_last, _, newest = nc[n_last]
    assert abs(v_last) > 1e-6, "the non-collocated term was idle: the test cannot tell it from its absence"
    out = mixer_outputs_after(rec, n_last, t_kill - 5.0, t_restart)
    without = [w for _, w in out]
    assert without and without[-1], "the mixer kept the dead controller's term"
    k = len(without)
    while k > 0 and without[k - 1]:
        k -= 1
    return {"drop_ms": (out[k][0] - n_last) * 1e-6, "nc_latency_ms": (newest - n_last) * 1e-6}


def share_nonzero(rec: Recorder, after: float, before: float) -> float:
    """Share of the samples received in (after, before) that report a voltage applied (a lost
    command source gives 0; a loaded machine's late commands give a few per cent)."""
    window = rec.samples(after, before)
    return sum(1 for _, e, _ in window if e != 0.0) / max(1, len(window))


SETTLE_NS = 50_000_000
"""Samples stamped this long after a kill judge whether control went on without the victim."""
GONE_NS = 500_000_000
"""A victim stays down until the plant has reported samples stamped this long after its kill."""
DRAINED_S = 0.3
"""After the plant's kill, the probe has received everything it sent once no sample came for this long."""


def share_nonzero_stamped(rec: Recorder, after_ns: int, before: float) -> float:
    """Share of the samples stamped after ``after_ns`` (received before ``before``) that report a
    voltage applied."""
    window = []
    for s, e, rx in reversed(rec.js):
        if s <= after_ns:
            break
        if rx < before:
            window.append(e)
    return sum(1 for e in window if e != 0.0) / max(1, len(window))


def victim_gone(rec: Recorder, victim: str, t_kill: float, dead_ns: int) -> bool:
    """The graph has run long enough without ``victim`` to judge it, in the plant's own stamps:
    :data:`GONE_NS` of samples after the kill, and what the victim's absence must show, seen at
    least once (the other nodes kept control; the mixer dropped the non-collocated term). For the
    plant: its stream has ended at the probe (no sample for :data:`DRAINED_S`)."""
    if victim == "plant_sim":
        return bool(rec.js) and time.monotonic() - rec.js[-1][2] > DRAINED_S and time.monotonic() - t_kill > 0.5
    if not rec.js or rec.js[-1][0] < dead_ns + GONE_NS:
        return False
    if victim in ("pd_flc", "mixer"):
        return True
    if share_nonzero_stamped(rec, dead_ns + SETTLE_NS, math.inf) == 0.0:
        return False
    if victim == "nc_flc":
        n_last = max(rec.received("nc", t_kill - 5.0))
        out = mixer_outputs_after(rec, n_last, t_kill - 5.0)
        return bool(out) and out[-1][1]
    return True


def zero_runs(rec: Recorder, t_kill: float, t_restart: float) -> list[tuple[float, int]]:
    """Runs of 0 V samples between the kill and the restart: (receipt s after the kill, length)."""
    out: list[tuple[float, int]] = []
    prev = False
    for _, e, rx in rec.samples(t_kill, t_restart):
        if e == 0.0:
            if not prev:
                out.append((round(rx - t_kill, 3), 0))
            out[-1] = (out[-1][0], out[-1][1] + 1)
        prev = e == 0.0
    return out


def fastdds_shm_clean(env: dict) -> subprocess.CompletedProcess:
    """Remove the segments the ``kill -9``s left. The ``fastdds`` script runs ``python3`` from PATH,
    which must be this venv's (it needs psutil)."""
    env = dict(env, PATH=f"{BIN}{os.pathsep}{env.get('PATH', '')}")
    return subprocess.run([str(BIN / "fastdds"), "shm", "clean"], env=env, capture_output=True, text=True,
                          timeout=60)


def test_kill_each_node_then_the_plant(tmp_path):
    """Over UDP (``--transport udp``): with Fast DDS's shared memory a process started again after
    a ``kill -9`` can match and yet never receive (eProsima/Fast-DDS issues 5053 and 5469; here a
    restarted shaper once got nothing for 60 s), which is docs/hardware.md's reason to run a rig on
    UDP. The probe in this process keeps shared memory and reaches the nodes over UDP."""
    domain = private_domain()
    env = udp_env(env_for(domain, tmp_path))
    graph = Graph(env, tmp_path, params_file(tmp_path))
    probe = Probe(domain)
    rec = Recorder(probe)
    figures: dict[str, dict] = {}
    events: list[tuple[str, int]] = []
    others_ok = {}
    try:
        graph.start("plant_sim", "-p", "wait_for_subscribers:=5")
        for name in ("reference", "zvdd_shaper", "pd_flc", "nc_flc", "mixer"):
            graph.start(name)

        def flowing(since: float) -> bool:
            """Commands of both controllers since ``since``, and the plant driven over the last 0.5 s."""
            now = time.monotonic()
            return (len(rec.received("vcmd", since)) > 250 and len(rec.received("nc", since)) > 250
                    and share_nonzero(rec, now - 0.5, now) > 0.0)

        t = time.monotonic()
        assert spin(probe, lambda: flowing(t), 90.0), ("the graph never ran", graph.dead())
        # The plant goes first, so that the instance that replaces it sees the other kills and
        # writes its watchdog log (plant_stats.json) when the graph stops.
        for victim in ("plant_sim", "nc_flc", "reference", "zvdd_shaper", "pd_flc", "mixer"):
            t = time.monotonic()
            assert spin(probe, lambda: flowing(t), 60.0), (f"no steady control before killing {victim}",
                                                           graph.dead())
            t_kill = time.monotonic()
            graph.kill(victim)
            dead_ns = time.time_ns()
            assert spin(probe, lambda: victim_gone(rec, victim, t_kill, dead_ns), 60.0), (
                f"the graph did not settle without {victim}", graph.dead())
            t_restart, restart_ns = time.monotonic(), time.time_ns()
            events += [(f"kill {victim}", dead_ns), (f"restart {victim}", restart_ns)]
            others_ok[victim] = {n: c for n, c in graph.dead().items() if n != victim}
            assert others_ok[victim] == {}, f"killing {victim} took down {others_ok[victim]}"
            if victim == "plant_sim":
                # A sample is stamped no later than it is sent, so the dead plant sent none stamped
                # after its death (the probe, on UDP, may not have received its last ones), and
                # every one it sent is on its grid.
                grid = min(s for s, _, rx in rec.js if rx < t_restart)
                last_old = dead_ns
                stale = {k: [s for s in rec.received(k, 0.0, t_restart) if s > last_old or (s - grid) % DT_NS]
                         for k in rec.cmds}
                assert stale == {k: [] for k in rec.cmds}, f"answers to samples never published: {stale}"
            graph.start(victim, *(["-p", "wait_for_subscribers:=4"] if victim == "plant_sim" else []))
            resumed = {"nc_flc": "nc", "zvdd_shaper": "shaped", "pd_flc": "pd", "mixer": "vcmd",
                       "plant_sim": "vcmd"}.get(victim)
            assert spin(probe, lambda: flowing(t_restart) and (
                resumed is None or len(rec.received(resumed, t_restart)) > 250) and (
                victim != "reference" or any(rx > t_restart for rx, _ in rec.schedules)), 60.0), (
                f"control did not resume after restarting {victim}", graph.dead())
            t_end = time.monotonic()
            f: dict = {"kept_control": round(share_nonzero_stamped(rec, dead_ns + SETTLE_NS, t_restart), 3)}
            if victim in ("pd_flc", "mixer"):
                f |= time_to_zero(rec, t_kill, dead_ns)
                # Ticks are on the grid or late, at most one per grid point: at most
                # timeout / period + 1 ticks find the command younger than command_timeout, + 1
                # for a late tick just after the receipt. Counted in samples, not in stamp time:
                # a tick more than a period late is stamped on its grid point, so a loaded plant
                # holds a voltage longer in stamp time, as a late driver loop would.
                assert f["held_samples"] <= COMMAND_TIMEOUT_NS // DT_NS + 2, f
            elif victim == "nc_flc":
                f |= nc_term_dropped(rec, t_kill, t_restart)
                # The mixer holds the last term input_timeout after receiving it, which is
                # nc_latency after its stamp; + 1 tick of quantisation, + 1 tick of probe lag.
                assert f["kept_control"] > 0.0, (f, zero_runs(rec, t_kill, t_restart))
            elif victim in ("reference", "zvdd_shaper"):
                assert f["kept_control"] > 0.0, (f"control lost when {victim} died: {f}",
                                                 zero_runs(rec, t_kill, t_restart))
                if victim == "zvdd_shaper":
                    assert after_kill(rec.received("shaped", 0.0, t_restart), dead_ns) == []
            else:
                new = [s for s, _, rx in rec.js if rx > t_restart]
                assert min(new) > last_old
                for key in rec.cmds:
                    # In the order received (one writer per topic, reliable: the order sent): an
                    # answer to the old plant after one to the new is stale; one before it may
                    # just have reached a starved probe late.
                    got = list(rec.received(key, t_restart, t_end))[::-1]
                    first_new = next((i for i, s in enumerate(got) if s > last_old), len(got))
                    old = [s for s in got[first_new:] if s <= last_old or (s - new[0]) % DT_NS]
                    assert old == [], f"{key} answered samples the new plant never published: {old[:3]}"
            figures[victim] = f
        spin(probe, lambda: False, 0.3)
        assert graph.dead() == {}
    finally:
        probe.close()
        codes = graph.stop()
        cleaned = fastdds_shm_clean(env)
    assert all(c in CLEAN_EXITS for c in codes.values()), codes
    assert cleaned.returncode == 0 and "psutil" not in cleaned.stdout + cleaned.stderr, cleaned
    stats = json.loads((tmp_path / "plant_stats.json").read_text())
    for victim in ("pd_flc", "mixer"):
        f = figures[victim]
        f |= plant_trip(stats, f.pop("zero_stamp"))
        assert f["zero_ms"] > COMMAND_TIMEOUT_NS * 1e-6, f
    stalls = []
    for stamp, zero, _ in stats["watchdog_trips"]:
        if zero > 0.02:
            name, ns = min(events, key=lambda e: abs(e[1] - stamp))
            stalls.append((round(zero * 1e3), name, round((stamp - ns) * 1e-6)))
    print("\nfaults:", json.dumps(figures))
    print("watchdog trips after a silence > 20 ms (ms, nearest event, ms after it):", stalls)
    (tmp_path / "figures.json").write_text(json.dumps(figures))


def shm_owned(pid: int) -> set[str]:
    """Fast DDS shared-memory files a process created: each segment it owns has its ``_el``
    lock file held open by it (segments of other participants are only mapped)."""
    owned = set()
    try:
        for fd in pathlib.Path(f"/proc/{pid}/fd").iterdir():
            target = os.readlink(fd)
            if target.startswith("/dev/shm/fastdds_") and target.endswith("_el"):
                owned |= {target, target[:-3]}
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        pass
    return owned


DRIVEN_PROBE = pathlib.Path(__file__).parents[1] / "driven_probe.py"
DRIVEN = 100
"""Samples with a voltage applied that the plant must report before the SIGINT: the run drove the
plant, so its last 0 V shows the stop order. The plant accepts answers up to 50 ms old here:
beside two busy loops the default bound (the delay margin) dropped most, and 60 s of the square
wave gave 260 driven samples."""
RUN_S = 600
"""s ``fjm run --duration`` of the SIGINT test: far past the probe's deadline, so that the SIGINT
always finds the run running (a suite run beside two SCHED_FIFO loops had a 60 s run's nodes end
after the probe had counted and before the signal)."""
SQUARE_WAVE = ("reference:\n  ros__parameters:\n"
               f"    step_times: [{', '.join(f'{float(t)!r}' for t in range(RUN_S))}]\n"
               f"    steps_deg: [{', '.join('20.0' if t % 2 == 0 else '-20.0' for t in range(RUN_S))}]\n")
"""A +-20 degree step every second: the loop keeps being driven. After one step a settled loop
applies exactly 0 V, so a loaded machine, its answers mostly stale, reported 233 driven samples
of a single step's transient in two minutes."""
PROBE_S = 180.0
"""s from the probe's start to its deadline: the run's start-up and driving. Beside two
SCHED_FIFO loops below the run's priorities, each busy 9.7 ms of every 10 ms on its own core,
the probe subscribed 20 s after its start and first saw a voltage applied at 62 s (idle: 0.3 s
and 4.3 s)."""


def test_sigint_of_fjm_run_leaves_0v_and_nothing_behind(tmp_path):
    """SIGINT to ``fjm run`` once the plant has reported :data:`DRIVEN` samples with a voltage
    applied, following :data:`SQUARE_WAVE` (a probe process sees them; it runs on UDP and exits first):
    exit 130, no node left, the bag holds those samples and ends at 0 V (its recorder stops
    last), and no segment a node created left in /dev/shm unused (one that a live process of a
    concurrent test shares is not this run's leak). No probe runs in the test process:
    Fast DDS keeps the port segments a process has talked to until that process exits. The hub
    latch is off: its 0 V would hide a wrong order, and a loaded machine's loop, its commands
    mostly stale, can swing the hub past any bound (an idle fresh-clone run tripped a 360 degree
    latch beside the suite's other worker). The probe starts before the run, with a deadline on
    the machine's monotonic clock: started once the graph ran, a fresh-clone run's probe printed
    nothing and outlived its 180 s, its start-up starved by SCHED_FIFO threads (this kernel has
    no classic real-time throttling) and its timeout counted from the end of it. Its count
    decides also when its middleware teardown is cut short (bounded as every node's is,
    Fast-DDS#6513).
    The run names shared memory (``--transport shm``), the transport that leaves segments."""
    from driven_probe import HANG_S

    from fjm_control.io.bag import read_bag
    from fjm_control.ros.spin import TEARDOWN_S

    env = env_for(private_domain(), tmp_path)
    before = set(os.listdir("/dev/shm"))
    log = open(tmp_path / "fjm_run.log", "w")
    bag, out = tmp_path / "bag", tmp_path / "run"
    overlay = tmp_path / "overlay.yaml"
    overlay.write_text("plant_sim:\n  ros__parameters:\n    hub_limit_deg: 0.0\n    max_command_age: 0.05\n"
                       + SQUARE_WAVE)
    probe_log = tmp_path / "probe.log"
    deadline = time.monotonic() + PROBE_S
    with open(probe_log, "w") as plog:
        probe = subprocess.Popen([sys.executable, str(DRIVEN_PROBE), str(DRIVEN), repr(deadline)], env=env,
                                 stdout=plog, stderr=subprocess.STDOUT)
    run = subprocess.Popen([str(BIN / "fjm"), "run", "--scheme", "pd_flc_flc", "--duration", str(RUN_S),
                            "--transport", "shm",
                            "--out", str(out), "--bag", str(bag), "--params-file", str(overlay)],
                           env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        bound = deadline + HANG_S + TEARDOWN_S + 5.0
        while probe.poll() is None and run.poll() is None and time.monotonic() < bound:
            time.sleep(0.2)
        assert run.poll() is None, ((tmp_path / "fjm_run.log").read_text(), probe_log.read_text())
        assert probe.poll() is not None, f"the probe outlived its bounds: {probe_log.read_text()}"
        seen = re.findall(r"driven_probe: ([0-9]+) samples", probe_log.read_text())
        assert probe.returncode in CLEAN_EXITS and seen and int(seen[0]) >= DRIVEN, (
            probe.returncode, probe_log.read_text())
        print(f"\n{probe_log.read_text()}", end="")
        nodes = psutil.Process(run.pid).children(recursive=True)
        assert len(nodes) >= 6, nodes
        held = shm_owned(run.pid).union(*(shm_owned(p.pid) for p in nodes))
        assert held, "found no shared-memory segments to watch"
        run.send_signal(signal.SIGINT)
        run.wait(timeout=len(nodes) * STOP_S)
    finally:
        for proc in (probe, run):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    text = (tmp_path / "fjm_run.log").read_text()
    assert run.returncode == 130, text
    assert "stopped by SIGINT; all nodes stopped" in text
    stray = [p.pid for p in nodes if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    assert stray == [], stray
    joints = read_bag(bag).joints
    driven = int((joints.values[:, 4] != 0.0).sum())
    assert driven >= DRIVEN, f"the bag holds {driven} samples with a voltage applied; the probe saw {DRIVEN}"
    last = joints.values[-5:, 4].tolist()
    assert last[-1] == 0.0, f"the plant stopped with {last[-1]} V applied (last efforts {last})"
    in_use = shm_in_use()
    leaked = {p for p in held if os.path.exists(p) and os.path.basename(p) not in before | in_use}
    assert leaked == set(), leaked
    print(f"\nfjm run SIGINT: {len(nodes)} nodes stopped, {len(held)} segments created and released, "
          f"last efforts {last}")


def test_a_restarted_shaper_carries_on_from_the_current_reference(tmp_path, monkeypatch):
    """In-process: a shaper whose first sample comes long after the step outputs the step value
    at once (its history is the schedule's value one period earlier), not a re-shaped step."""
    import rclpy

    from fjm_control.core.cdr import decode_joint_state, pack_sample
    from fjm_control.ros.messages import schedule_message
    from fjm_control.nodes.zvdd_shaper import ShaperNode
    from fjm_control.core.reference import StepSchedule

    for k, v in env_for(private_domain(), tmp_path).items():
        monkeypatch.setenv(k, v)
    rclpy.init(args=["faults"])
    try:
        node = ShaperNode()
        out = []
        monkeypatch.setattr(node.pub, "publish", lambda b: out.append(decode_joint_state(b).position[0]))
        step = math.radians(50.0)
        node.on_schedule(schedule_message(StepSchedule((100.0,), (step,))))
        for k in range(3):
            node.on_sample(pack_sample(200_000_000_000 + k * 1_000_000, (0.0, 0.0, 0.0, 0.0), 0.0))
        assert out == pytest.approx([step] * 3, rel=1e-9)
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_fjm_run_over_udp_opens_no_shared_memory(tmp_path):
    """``--transport udp``: every node of the run (and ``fjm run``'s own recorder) talks UDP on
    loopback only, so none of them holds a Fast DDS shared-memory segment at any point of a
    lock-step run (watched every 50 ms from the first node on); the run still completes."""
    env = env_for(private_domain(), tmp_path)
    out = tmp_path / "run"
    run = subprocess.Popen([str(BIN / "fjm"), "run", "--scheme", "pd_flc", "--lockstep", "--duration", "2",
                            "--transport", "udp", "--out", str(out), "--json"],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    held: set[str] = set()
    seen: set[int] = set()
    try:
        while run.poll() is None:
            try:
                procs = [psutil.Process(run.pid), *psutil.Process(run.pid).children(recursive=True)]
            except psutil.NoSuchProcess:
                break
            seen |= {p.pid for p in procs}
            for p in procs:
                held |= shm_owned(p.pid)
            time.sleep(0.05)
        stdout, stderr = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 0, stderr[-3000:]
    assert len(seen) >= 4, f"watched only {len(seen)} processes"
    assert held == set(), held
    assert json.loads(stdout)["run"]["samples"] > 1000
