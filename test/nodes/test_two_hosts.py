"""The plant on one host, the controllers on another (two network namespaces joined by a veth
pair, docs/deployment.md): control across the link, 0 V while the link is cut, and after it is
restored control again only from fresh commands. Judged from the plant's own stamps and applied
voltages as a probe on the plant's host receives them; the link is cut and restored by the test.
Needs root to make the namespaces; skipped with the reason otherwise."""

from __future__ import annotations

import json
import pathlib
import signal
import subprocess
import sys
import threading
import time

import pytest

from fjm_control.core import schemes
from fjm_control.bench.namespaces import TwoHosts, unavailable
from fjm_control.tools.twohost import link_env, link_profile

from rosgraph import BIN, CLEAN_EXITS, STOP_S, env_for, new_domain

WHY_NOT = unavailable()
pytestmark = pytest.mark.skipif(WHY_NOT is not None, reason=f"two hosts: {WHY_NOT}")

SCHEME = "pd_flc"
RATE_HZ = 500.0
DT_NS = int(round(1e9 / RATE_HZ))
COMMAND_TIMEOUT_S = 0.003
MAX_COMMAND_AGE_S = 0.004
"""plant_sim's defaults, set explicitly: the bound below is theirs."""
HUB_LIMIT_DEG = 0.0
"""The hub latch off: under load the loop's latency can pass the delay margin and swing the hub
past 90 deg, and a latched plant would never resume; the latch is tested elsewhere."""
CLOCK_SLACK_NS = 20_000_000
"""The plant stamps on the system clock and ticks on the monotonic one; 20 ms bounds the two
drifting apart (500 ppm of slew) over this test's minute."""
ZERO_AFTER_NS = int((COMMAND_TIMEOUT_S + MAX_COMMAND_AGE_S) * 1e9) + DT_NS + CLOCK_SLACK_NS
"""A voltage held after a tick at wall time w came from a command that arrived after
w - command_timeout and answered a sample sent after that - max_command_age; a sample sent
before the cut is the newest the controllers can answer, so every sample stamped this long
after the cut reports 0 V (its voltage was chosen at the tick one period before its stamp)."""
DRIVEN = 250
REPAIR_NS = 1_000_000_000
"""The applied voltages are judged up to this long before the end, so that every command behind
them has reached the probe (a reliable writer repairs a loss within its 0.1 s heartbeat)."""
CUT_S = 0.5
PROBE = pathlib.Path(__file__).parents[1] / "link_probe.py"


class Lines:
    """The probe's output, read on a thread: samples (stamp, effort, rx) and commands."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.samples: list[tuple[int, float, int]] = []
        self.commands: list[tuple[int, float, int]] = []
        self.ready = threading.Event()
        self._t = threading.Thread(target=self._read, args=(proc.stdout,), daemon=True)
        self._t.start()

    def _read(self, stream) -> None:
        for line in stream:
            kind, *rest = line.split()
            if kind == "ready":
                self.ready.set()
            elif kind in ("j", "c") and len(rest) == 3:
                row = (int(rest[0]), float(rest[1]), int(rest[2]))
                (self.samples if kind == "j" else self.commands).append(row)

    def driven_since(self, rx_ns: int) -> int:
        return sum(1 for _, e, rx in list(self.samples) if rx > rx_ns and e != 0.0)

    def driven_stamped_after(self, ns: int) -> int:
        """Samples with a voltage applied whose sample before was stamped after ``ns``: the plant
        chose that voltage after ``ns`` (a loaded plant runs behind its stamps, never ahead)."""
        return sum(1 for s, e, _ in list(self.samples) if s > ns + DT_NS and e != 0.0)

    def newest_stamp(self) -> int:
        s = list(self.samples)
        return s[-1][0] if s else 0


def wait(cond, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def test_control_crosses_the_link_and_a_cut_link_leaves_0v_then_fresh_commands_only(tmp_path):
    domain = new_domain()
    with TwoHosts() as hosts:
        envs = {}
        for name, host in (("rig", hosts.rig), ("ctl", hosts.ctl)):
            profile = tmp_path / f"{name}.xml"
            profile.write_text(link_profile(host.address, host.peer))
            envs[name] = env_for(domain, tmp_path / name) | link_env(profile)
        stats = tmp_path / "plant_stats.json"
        readers = schemes.get(SCHEME).sample_readers + 2 + 1
        logs = {n: open(tmp_path / f"{n}.log", "w") for n in ("plant_sim", "fjm_run", "probe")}
        procs: dict[str, subprocess.Popen] = {}
        try:
            procs["plant_sim"] = subprocess.Popen(hosts.rig.command(
                [str(BIN / "plant_sim"), "--ros-args", "-p", f"rate_hz:={RATE_HZ!r}",
                 "-p", f"wait_for_subscribers:={readers}", "-p", f"stats_file:={stats}",
                 "-p", f"command_timeout:={COMMAND_TIMEOUT_S!r}", "-p", f"max_command_age:={MAX_COMMAND_AGE_S!r}",
                 "-p", f"hub_limit_deg:={HUB_LIMIT_DEG!r}"]),
                env=envs["rig"], stdout=logs["plant_sim"], stderr=subprocess.STDOUT)
            procs["probe"] = subprocess.Popen(hosts.rig.command([sys.executable, str(PROBE)]), env=envs["rig"],
                                              stdout=subprocess.PIPE, stderr=logs["probe"], text=True)
            lines = Lines(procs["probe"])
            assert lines.ready.wait(60), "the probe never started"
            procs["fjm_run"] = subprocess.Popen(hosts.ctl.command(
                [str(BIN / "fjm"), "run", "--plant", "external", "--scheme", SCHEME, "--rate", str(RATE_HZ),
                 "--duration", "600", "--out", str(tmp_path / "run")]),
                env=envs["ctl"], stdout=logs["fjm_run"], stderr=subprocess.STDOUT)

            assert wait(lambda: lines.driven_since(0) >= DRIVEN, 120), "control never crossed the link"
            hosts.cut()
            cut_ns = time.time_ns()
            assert wait(lambda: lines.newest_stamp() >= cut_ns + int(CUT_S * 1e9), 60), \
                "the plant stopped publishing while the link was down"
            restore_ns = time.time_ns()
            hosts.restore()
            assert wait(lambda: lines.driven_stamped_after(restore_ns) >= DRIVEN, 60), \
                "control did not resume after the link came back"
            spin_ns = lines.newest_stamp() + REPAIR_NS
            wait(lambda: lines.newest_stamp() >= spin_ns, 30)
            judged_ns = spin_ns - REPAIR_NS
        finally:
            for name in ("fjm_run", "plant_sim", "probe"):
                p = procs.get(name)
                if p is not None and p.poll() is None:
                    p.send_signal(signal.SIGINT)
                    try:
                        p.wait(timeout=STOP_S)
                    except subprocess.TimeoutExpired:
                        p.kill()
                        p.wait()
            for f in logs.values():
                f.close()
        codes = {n: p.returncode for n, p in procs.items()}
    assert codes["fjm_run"] == 130 and codes["plant_sim"] in CLEAN_EXITS and codes["probe"] in CLEAN_EXITS, (
        codes, (tmp_path / "fjm_run.log").read_text()[-2000:])

    samples, commands = list(lines.samples), list(lines.commands)
    during = [(s, e) for s, e, rx in samples if s > cut_ns + ZERO_AFTER_NS and rx < restore_ns]
    assert len(during) >= (CUT_S * 1e9 - ZERO_AFTER_NS) / DT_NS * 0.5, len(during)
    assert [x for x in during if x[1] != 0.0] == [], "a voltage was applied while the link was down"
    held = [s for s, e, rx in samples if s > cut_ns and rx < restore_ns and e != 0.0]
    last_held_ms = (max(held) - cut_ns) * 1e-6 if held else 0.0

    after = [(s, e) for s, e, rx in samples if restore_ns + DT_NS < s <= judged_ns and e != 0.0]
    assert after, "no voltage applied on a sample stamped after the restore"
    old = {v for s, v, _ in commands if s <= cut_ns}
    fresh = {v for s, v, _ in commands if s > cut_ns}
    stale_applied = [(s, e) for s, e in after if e in old and e not in fresh]
    unknown = [(s, e) for s, e in after if e not in fresh and e not in old]
    assert stale_applied == [], f"answers from before the cut applied after it: {stale_applied[:3]}"
    assert unknown == [], f"voltages no command carried: {unknown[:3]}"
    plant = json.loads(stats.read_text())
    print(f"\ntwo hosts: last voltage applied {last_held_ms:.1f} ms after the cut "
          f"(bound {ZERO_AFTER_NS * 1e-6:.0f} ms); {len(during)} samples at 0 V while cut; "
          f"first driven sample stamped {(after[0][0] - restore_ns) * 1e-6:.1f} ms after the restore; "
          f"plant: {plant['bad_input']}, watchdog {plant['watchdog']}, latency {plant.get('latency_us')}")
