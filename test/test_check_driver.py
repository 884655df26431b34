"""``fjm check-driver``: its clauses against the driver core in a loop-back (no ROS), then against
real processes: ``plant_sim`` in both profiles, the template and every broken driver."""

import importlib
import math
import pathlib
import subprocess
import sys
from types import SimpleNamespace

import pytest
from rosgraph import BIN, Probe, env_for

from fjm_control.tools import check_driver as cd
from fjm_control.ros.common import BadMessage, read_command
from fjm_plant_sim.device import DriverCore, Guard, SimulatedDevice, SimulatedDeviceConfig

BROKEN = pathlib.Path(__file__).parent / "broken_drivers"
sys.path.insert(0, str(BROKEN))
BROKEN_DRIVERS = sorted(p.stem for p in BROKEN.glob("*.py") if not p.stem.startswith("_"))
ROS_ONLY = {"best_effort", "slow_rate"}
"""Faults of the ROS side (QoS, timer) that the loop-back cannot have."""
ALL_CLAUSES = {"rate", "jitter", "names and lengths", "finite values", "monotonic stamps", "0 V at idle",
               *cd.MOVING_CLAUSES}


class LoopContext(cd.Context):
    def __init__(self, others=()):
        self.others = list(others)

    def other_commanders(self):
        return self.others


def loopback(profile="srv02", voltage_limit=10.0, hub_deg=90.0, module=None, latency=0.0004,
             contract=None, ctx=None):
    """Run the checker's program against a DriverCore stepping at 1 kHz: a command published on
    receipt of sample k arrives ``2 latency`` later and acts from the first tick after that."""
    dt = 1e-3
    device_cls = getattr(module, "DEVICE", SimulatedDevice)
    guard_cls = getattr(module, "GUARD", Guard)
    corrupt = getattr(module, "CORRUPT", None)
    parse = getattr(module, "PARSE", read_command)
    device = device_cls(SimulatedDeviceConfig(profile), dt)
    device.open()
    hub = math.radians(hub_deg) if hub_deg else None
    core = DriverCore(device, guard_cls(voltage_limit, 0.005, hub))
    c = contract or cd.Contract(voltage_limit=voltage_limit, hub_limit=hub, passive_s=1.0)
    ctx = ctx or LoopContext()
    gen = cd.program(c, ctx)
    next(gen)
    pending, samples, k = [], [], 0
    while True:
        t = k * dt
        for at, cmd in [p for p in pending if p[0] <= t]:
            name, effort = cd.command_fields(cmd)
            try:
                core.command(parse(SimpleNamespace(name=name, effort=effort)), at)
            except BadMessage:
                pass
        pending = [p for p in pending if p[0] > t]
        state, held = core.sample()
        fields = (int(round(t * 1e9)), ["hub", "deflection"], list(state[:2]), list(state[2:]), [held, 0.0])
        if corrupt is not None:
            fields = corrupt(k, *fields)
        ns, name, pos, vel, eff = fields
        s = cd.Sample(ns, int(round((t + latency) * 1e9)), tuple(name), tuple(pos), tuple(vel), tuple(eff))
        core.actuate(t)
        try:
            step = gen.send(s)
        except StopIteration:
            break
        samples.append(cd.Sample(**{**s.__dict__, "phase": step.phase}))
        if step.command is not None:
            pending.append((t + 2 * latency, step.command))
        if step.action == "reset":
            ctx.reset_result = core.reset()
        k += 1
    return cd.evaluate(samples, c, None, ctx.reset_result), samples


def statuses(verdicts):
    return {v.clause: v.status for v in verdicts}


def failing(verdicts):
    return {v.clause for v in verdicts if v.status == "fail"}


@pytest.mark.parametrize("profile, limit", [("srv02", 10.0), ("paper", None)])
def test_the_driver_core_conforms_in_a_loopback(profile, limit):
    verdicts, samples = loopback(profile, limit)
    st = statuses(verdicts)
    assert set(st) == ALL_CLAUSES
    assert failing(verdicts) == set(), cd.format_report(verdicts, cd.Contract(), profile)
    assert st["clamp"] == ("pass" if limit else "n/a")
    assert max(abs(s.theta) for s in samples) > math.radians(90)
    assert abs(samples[-1].theta) < math.radians(90)


@pytest.mark.parametrize("name", sorted(set(BROKEN_DRIVERS) - ROS_ONLY))
def test_each_broken_driver_fails_exactly_its_clauses_in_a_loopback(name):
    module = importlib.import_module(name)
    profile = "paper" if "device.profile:=paper" in module.ARGS else "srv02"
    limit = 5.0 if "voltage_limit:=5.0" in module.ARGS else 10.0 if profile == "srv02" else None
    verdicts, _ = loopback(profile, limit, module=module)
    assert failing(verdicts) == module.FAILS, cd.format_report(verdicts, cd.Contract(), name)


def test_late_commands_still_pass_and_a_lagging_watchdog_is_reported():
    verdicts, _ = loopback(latency=0.0015)
    assert failing(verdicts) == set(), cd.format_report(verdicts, cd.Contract(), "late")
    wd = next(v for v in verdicts if v.clause == "watchdog")
    assert 0.005 < wd.figures["zero_after_s"] <= 0.005 + 0.007


def test_a_slow_watchdog_fails():
    class Slow(Guard):
        def fresh(self, age):
            return age <= 0.1

    verdicts, _ = loopback(module=SimpleNamespace(GUARD=Slow))
    assert failing(verdicts) == {"watchdog"}
    wd = next(v for v in verdicts if v.clause == "watchdog")
    assert wd.figures["zero_after_s"] > 0.1


def passive(stamps_ns, rx_ns=None):
    rx_ns = stamps_ns if rx_ns is None else rx_ns
    return [cd.Sample(s, r, ("hub", "deflection"), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), "passive")
            for s, r in zip(stamps_ns, rx_ns)]


def test_rate_and_jitter_clauses_on_synthetic_stamps():
    c = cd.Contract()
    grid = [k * 1_000_000 for k in range(500)]
    st = lambda ss, rx=None: (cd._rate(passive(ss, rx), c).status, cd._jitter(passive(ss, rx), c).status)
    assert st(grid) == ("pass", "pass")
    assert st(grid[::2]) == ("fail", "pass")
    assert st(grid, [2 * g for g in grid]) == ("fail", "pass")
    shaken = [g + (400_000 if k % 2 else 0) for k, g in enumerate(grid)]
    jit = cd._jitter(passive(shaken), c)
    assert jit.figures["stamp_dev_us"]["p99"] == pytest.approx(400.0)
    assert st(grid[:9]) == ("fail", "fail")


def test_a_declared_clamp_the_driver_does_not_have_fails_and_none_declared_is_not_applicable():
    c = cd.Contract(voltage_limit=4.0, hub_limit=math.radians(90), passive_s=1.0)
    verdicts, _ = loopback("paper", None, contract=c)
    assert failing(verdicts) == {"clamp"}
    verdicts, _ = loopback("paper", None)
    assert statuses(verdicts)["clamp"] == "n/a"
    assert statuses(verdicts)["hub limit: trip"] == "pass"
    verdicts, _ = loopback("srv02", 10.0, hub_deg=0.0,
                           contract=cd.Contract(voltage_limit=10.0, hub_limit=None, passive_s=1.0))
    st = statuses(verdicts)
    assert st["hub limit: trip"] == st["hub limit: latch and reset"] == "n/a"


def test_another_command_source_stops_the_program_before_it_moves_anything():
    with pytest.raises(cd.Refused, match="/mixer"):
        loopback(ctx=LoopContext(["/mixer"]))


def test_passive_mode_moves_nothing():
    c = cd.Contract(voltage_limit=10.0, hub_limit=math.radians(90), passive_s=1.0, move=False)
    verdicts, samples = loopback(contract=c)
    assert {s.phase for s in samples} == {"passive"}
    st = statuses(verdicts)
    assert all(st[k] == "n/a" for k in cd.MOVING_CLAUSES)
    assert all(st[k] == "pass" for k in ALL_CLAUSES - set(cd.MOVING_CLAUSES))


def test_contract_reads_options_over_declared_parameters():
    opts = cd.parse_args(["--voltage-limit", "0", "--duration", "1"])
    c = cd.contract_from({"voltage_limit": 10.0, "hub_limit_deg": 90.0, "rate_hz": 500.0}, opts)
    assert c.voltage_limit is None and c.source["voltage_limit"] == "option"
    assert c.hub_limit == pytest.approx(math.pi / 2) and c.rate_hz == 500.0
    assert c.command_timeout == 0.003 and c.source["command_timeout"] == "contract default"
    c = cd.contract_from({}, cd.parse_args([]))
    assert c.voltage_limit is None and c.hub_limit is None and c.source["hub_limit_deg"] == "not declared"


@pytest.mark.parametrize("args", [["--duration", "0"], ["--command-timeout", "0"], ["--rate-hz", "nan"],
                                  ["--voltage-limit", "-1"]])
def test_bad_options_are_refused(args, capsys):
    with pytest.raises(SystemExit) as e:
        cd.parse_args(args)
    assert e.value.code == 2
    assert args[0] in capsys.readouterr().err


# ------------------------------------------------------------------ real processes over Fast DDS

TIMING = {"rate", "jitter", "watchdog"}
"""Clauses that measure wall-clock time: on a shared machine a loaded run can fail them, so the
process tests print their verdicts and the loopback tests above assert them on synthetic samples."""
LOADED_TIMEOUT = ["-p", "command_timeout:=0.05"]
"""The drivers' watchdog in the process tests: 50 ms, so that a command the checker sends late
on a loaded machine is still applied (the clauses judged here are about values, not timing)."""


def judged(report):
    """Clauses that failed, split into (deterministic, timing); timing verdicts are printed."""
    fails = {v["clause"] for v in report["verdicts"] if v["status"] == "fail"}
    print("\n" + "\n".join(f"{v['status']:<5} {v['clause']}: {v['detail']}" for v in report["verdicts"]
                           if v["clause"] in TIMING))
    return fails - TIMING, fails & TIMING


def start(env, tmp_path, cmd, name):
    log = open(tmp_path / f"{name}.log", "w")
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)


def stop(proc, tmp_path, name):
    if proc.poll() is None:
        proc.send_signal(2)
    try:
        code = proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"{name} did not stop on SIGINT")
    return code, (tmp_path / f"{name}.log").read_text()


def check(argv):
    opts = cd.parse_args(["--duration", "1.5", "--wait", "20", *argv])
    return cd.run(opts, log=lambda s: None)


@pytest.mark.parametrize("profile", ["paper", "srv02"])
def test_plant_sim_conforms(profile, domain, tmp_path):
    env = env_for(domain, tmp_path)
    p = start(env, tmp_path, [str(BIN / "plant_sim"), "--ros-args", "-p", f"profile:={profile}", *LOADED_TIMEOUT],
              "plant_sim")
    try:
        code, report = check([])
    finally:
        _, log = stop(p, tmp_path, "plant_sim")
    assert "error" not in report, report
    st = {v["clause"]: v["status"] for v in report["verdicts"]}
    fails, timing = judged(report)
    assert fails == set() and code == (1 if timing else 0), report["text"] + log
    assert st["clamp"] == ("pass" if profile == "srv02" else "n/a")
    assert st["hub limit: trip"] == "pass" and st["topics and QoS"] == "pass"
    assert "hub_trips': 1" in log
    (tmp_path / "verdict.txt").write_text(report["text"])


def test_the_driver_template_conforms(domain, tmp_path):
    env = env_for(domain, tmp_path)
    p = start(env, tmp_path, [str(BIN / "fjm_driver"), "--ros-args", "-p", "device.profile:=srv02",
                              *LOADED_TIMEOUT], "driver")
    try:
        code, report = check([])
    finally:
        exit_code, log = stop(p, tmp_path, "driver")
    assert "error" not in report, report
    fails, timing = judged(report)
    assert fails == set() and code == (1 if timing else 0), report["text"] + log
    assert report["driver"] == "/fjm_driver"
    assert exit_code == 0 and "stopping at 0 V" in log


@pytest.mark.parametrize("name", BROKEN_DRIVERS)
def test_each_broken_driver_fails_exactly_its_clauses(name, domain, tmp_path):
    """Exactly its value clauses fail, and its timing clauses fail too (a load only adds
    timing failures, never removes one: a driver without a watchdog never zeroes)."""
    module = importlib.import_module(name)
    env = env_for(domain, tmp_path)
    p = start(env, tmp_path, [sys.executable, str(BROKEN / f"{name}.py"), "--ros-args", *module.ARGS,
                              *LOADED_TIMEOUT], name)
    try:
        code, report = check([])
    finally:
        _, log = stop(p, tmp_path, name)
    assert "error" not in report, (report, log)
    assert code == 1
    fails, timing = judged(report)
    assert fails == module.FAILS - TIMING and timing >= module.FAILS & TIMING, report["text"]
    assert "DOES NOT CONFORM" in report["text"]


def test_the_checker_refuses_while_another_node_commands(domain, tmp_path):
    from sensor_msgs.msg import JointState

    from fjm_control.ros.common import LOOP_QOS, VOLTAGE_CMD

    env = env_for(domain, tmp_path)
    probe = Probe(domain)
    probe.node.create_publisher(JointState, VOLTAGE_CMD, LOOP_QOS)
    p = start(env, tmp_path, [str(BIN / "plant_sim")], "plant_sim")
    try:
        code, report = check([])
    finally:
        stop(p, tmp_path, "plant_sim")
        probe.close()
    assert code == 2
    assert "refusing" in report["error"] and "test_probe" in report["error"]


def test_the_cli_reports_no_driver_and_exits_2(domain, tmp_path):
    env = env_for(domain, tmp_path)
    r = subprocess.run([str(BIN / "fjm"), "check-driver", "--wait", "2"], env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "nothing publishes /fjm/joint_states" in r.stderr
