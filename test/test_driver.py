"""The driver side: hub-angle latch, guard and driver core without ROS; the ``fjm_driver``
lifecycle template as a process (transitions, 0 V on every way out, start-up refusals)."""

import math
import os
import pathlib
import signal
import subprocess
import sys

import pytest
from rosgraph import BIN, Probe, env_for, new_domain

from fjm_plant_sim.device import (
    Device, DeviceError, DriverCore, Guard, SimulatedDevice, SimulatedDeviceConfig, device_classes,
)
from fjm_plant_sim.model import HubLimit, Plant

RECORDING = pathlib.Path(__file__).parent / "broken_drivers" / "_recording.py"
LIM = math.radians(90.0)


def test_hub_limit_latches_until_reset_then_only_lets_the_hub_come_back():
    h = HubLimit(LIM)
    assert h.gate(1.0, 3.0) == 3.0 and not h.tripped
    assert h.gate(LIM + 1e-6, 3.0) == 0.0 and h.tripped
    assert h.gate(1.0, 3.0) == 0.0 and h.gate(1.0, -3.0) == 0.0
    assert h.gate(LIM + 0.1, -3.0) == 0.0
    ok, msg = h.reset(LIM + 0.1)
    assert ok and "beyond" in msg and h.recovering and not h.tripped
    assert h.gate(LIM + 0.1, 3.0) == 0.0
    assert h.gate(LIM + 0.1, -3.0) == -3.0
    assert h.gate(LIM - 0.01, 3.0) == 3.0 and not h.recovering
    assert h.gate(LIM + 0.01, 3.0) == 0.0 and h.tripped and h.trips == 2
    assert h.reset(LIM - 0.5) == (True, "reset: latch cleared")
    assert h.gate(-LIM - 0.01, -1.0) == 0.0 and h.tripped


def test_hub_limit_trips_on_a_non_finite_angle_and_can_be_off():
    h = HubLimit(LIM)
    assert h.gate(math.nan, 1.0) == 0.0 and h.tripped
    off = HubLimit(None)
    assert off.gate(100.0, 2.0) == 2.0 and off.reset(100.0) == (True, "no hub limit configured")
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="hub limit"):
            HubLimit(bad)


def test_guard_clamps_times_out_and_latches():
    g = Guard(10.0, 0.005, LIM)
    assert g.output(0.0, 25.0, 0.001) == 10.0
    assert g.output(0.0, -25.0, 0.001) == -10.0
    assert g.output(0.0, math.nan, 0.001) == 0.0
    assert g.output(0.0, 4.0, 0.0051) == 0.0
    assert g.output(0.0, None, 0.0) == 0.0
    assert g.output(2.0, 4.0, 0.001) == 0.0 and g.hub.tripped
    assert Guard(None, 0.005, None).output(5.0, 500.0, 0.0) == 500.0
    for kw in (dict(voltage_limit=0.0), dict(command_timeout=0.0), dict(command_timeout=math.inf)):
        args = dict(voltage_limit=10.0, command_timeout=0.005, hub_limit=None) | kw
        with pytest.raises(ValueError, match=next(iter(kw))):
            Guard(**args)


def test_driver_core_reports_the_voltage_held_over_the_period_that_ended():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3)
    dev.open()
    core = DriverCore(dev, Guard(10.0, 0.005, LIM))
    plant = Plant("srv02", 1e-3)
    x = (0.0, 0.0, 0.0, 0.0)
    volts = [0.0, 3.0, 12.0, -4.0, 0.0]
    for k, v in enumerate(volts):
        state, held = core.sample()
        assert state == pytest.approx(dev.sensor(x) if not dev.sensor.exact else x, abs=1e-12)
        assert held == (0.0 if k == 0 else max(-10.0, min(10.0, volts[k - 1])))
        core.command(v, k * 1e-3)
        core.actuate(k * 1e-3 + 1e-4)
        x = plant.step(x, v)
    core.stop()
    assert dev.volts == 0.0 and dev.plant is None
    core.stop()


def test_each_loss_of_the_command_stream_is_logged_once_with_its_ages():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3)
    dev.open()
    core = DriverCore(dev, Guard(10.0, 0.003, None))
    applied = []
    for k in range(12):
        t = k * 1e-3
        if k in (1, 2, 9):
            core.command(2.0, t - 2e-4)
        core.sample()
        core.published(t + 1e-5)
        applied.append(core.actuate(t + 5e-5, report_stamp_ns=k + 1))
    assert applied == [0.0] + [2.0] * 4 + [0.0] * 4 + [2.0] * 3
    assert core.trips.count == 1 and core.stats["watchdog_zero"] == 5
    assert core.trips.message() == "watchdog: no command for 3.2 ms, 0 V applied (1 times so far)"
    ((stamp, zero, reported),) = core.trips.log
    assert stamp == 6
    assert zero == pytest.approx(5e-3 + 5e-5 - (2e-3 - 2e-4))
    assert reported == pytest.approx(6e-3 + 1e-5 - (2e-3 - 2e-4))
    assert core.trips.summary() == {"trips": 1, "zero_ms_max": pytest.approx(zero * 1e3),
                                    "reported_ms_max": pytest.approx(reported * 1e3)}
    core.stop()


def test_simulated_device_needs_open_and_saturates_at_its_range():
    dev = SimulatedDevice(SimulatedDeviceConfig("srv02"), 1e-3)
    with pytest.raises(DeviceError):
        dev.read()
    dev.open()
    assert dev.write(30.0) == 10.0 and dev.output_limit == 10.0
    assert SimulatedDevice(SimulatedDeviceConfig("paper"), 1e-3).output_limit is None
    assert device_classes()["sim"] is SimulatedDevice and issubclass(SimulatedDevice, Device)
    with pytest.raises(ValueError, match="profile"):
        SimulatedDeviceConfig("moon")


# ---------------------------------------------------------------------------- the node as a process

def start_recording(env, tmp_path, *args, **faults):
    env = dict(env, FJM_TRACE=str(tmp_path / "trace.txt"),
               **{f"FJM_{k.upper()}": str(v) for k, v in faults.items()})
    log = open(tmp_path / "driver.log", "w")
    cmd = [sys.executable, str(RECORDING), "--ros-args", "-p", "device.profile:=srv02", *args]
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)


def trace(tmp_path):
    p = tmp_path / "trace.txt"
    return p.read_text().split("\n")[:-1] if p.exists() else []


def log_of(tmp_path):
    return (tmp_path / "driver.log").read_text()


class Bench:
    """A probe that records the driver's samples and, while ``volts`` is set, answers each."""

    def __init__(self, domain):
        from sensor_msgs.msg import JointState

        from fjm_control.ros.common import JOINT_STATES, LOOP_QOS, VOLTAGE_CMD, hub_message, stamp_ns

        self.probe = Probe(domain)
        self.samples = []
        self.volts = None
        pub = self.probe.node.create_publisher(JointState, VOLTAGE_CMD, LOOP_QOS)

        def on_sample(msg):
            self.samples.append((stamp_ns(msg.header.stamp), msg.effort[0]))
            if self.volts is not None:
                pub.publish(hub_message(msg.header.stamp, effort=self.volts))

        self.probe.node.create_subscription(JointState, JOINT_STATES, on_sample, LOOP_QOS)

    def wait_samples(self, n, timeout=20.0):
        want = len(self.samples) + n
        return self.probe.spin_until(lambda: len(self.samples) >= want, timeout)

    def call(self, srv_type, name, request, timeout=10.0):
        cli = self.probe.node.create_client(srv_type, name)
        assert self.probe.spin_until(cli.service_is_ready, 20.0), name
        fut = cli.call_async(request)
        assert self.probe.spin_until(fut.done, timeout), name
        return fut.result()

    def state(self):
        from lifecycle_msgs.srv import GetState

        return self.call(GetState, "/fjm_driver/get_state", GetState.Request()).current_state.label

    def transition(self, label):
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        return self.call(ChangeState, "/fjm_driver/change_state",
                         ChangeState.Request(transition=Transition(label=label))).success

    def close(self):
        self.probe.close()


def stop(proc, sig=signal.SIGINT, timeout=10.0):
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError("the driver did not stop")


def test_lifecycle_transitions_gate_the_loop_and_every_way_down_writes_0_volts(domain, tmp_path):
    """The device's own trace judges the gating (nothing written while inactive); a 50 ms watchdog
    lets a loaded machine's late commands still apply."""
    env = env_for(domain, tmp_path)
    p = start_recording(env, tmp_path, "-p", "autostart:=false", "-p", "command_timeout:=0.05")
    bench = Bench(domain)
    try:
        assert bench.state() == "unconfigured"
        bench.probe.spin_until(lambda: False, 0.5)
        assert bench.samples == [] and trace(tmp_path) == []
        assert bench.transition("configure") and bench.state() == "inactive"
        assert trace(tmp_path) == ["open"]
        bench.probe.spin_until(lambda: False, 0.3)
        assert bench.samples == []
        assert bench.transition("activate") and bench.state() == "active"
        bench.volts = 3.0
        assert bench.wait_samples(300)
        assert any(e == 3.0 for _, e in bench.samples)
        assert bench.transition("deactivate") and bench.state() == "inactive"
        assert trace(tmp_path)[-1] == "write 0.0"
        written = trace(tmp_path)
        bench.probe.spin_until(lambda: False, 0.3)
        assert trace(tmp_path) == written, "the device was driven while inactive"
        bench.volts = None
        assert bench.transition("activate")
        assert bench.wait_samples(50)
        stamps = [ns for ns, _ in bench.samples]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        assert bench.transition("deactivate") and bench.transition("cleanup")
        assert bench.state() == "unconfigured"
        assert trace(tmp_path)[-2:] == ["write 0.0", "close"]
        assert bench.transition("configure") and bench.transition("activate")
        bench.volts = 2.0
        assert bench.wait_samples(100)
        assert bench.transition("shutdown") and bench.state() == "finalized"
        assert trace(tmp_path)[-2:] == ["write 0.0", "close"]
    finally:
        bench.close()
        code = stop(p)
    assert code == 0, log_of(tmp_path)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_driving_ends_at_0_volts(sig, domain, tmp_path):
    env = env_for(domain, tmp_path)
    p = start_recording(env, tmp_path)
    bench = Bench(domain)
    try:
        bench.volts = 4.0
        assert bench.wait_samples(300)
        assert "write 4.0" in trace(tmp_path)
    finally:
        bench.close()
        code = stop(p, sig)
    assert code == 0, log_of(tmp_path)
    assert trace(tmp_path)[-2:] == ["write 0.0", "close"], trace(tmp_path)[-5:]


@pytest.mark.parametrize("fault, words", [("fail_after", "DeviceError: encoder cable unplugged"),
                                          ("crash_after", "RuntimeError: a bug in the driver")])
def test_a_failure_in_the_loop_writes_0_volts_and_leaves_the_node_unconfigured(fault, words, domain,
                                                                               tmp_path):
    env = env_for(domain, tmp_path)
    p = start_recording(env, tmp_path, **{fault: 5000})
    bench = Bench(domain)
    try:
        bench.volts = 4.0
        assert bench.probe.spin_until(lambda: "write 4.0" in trace(tmp_path), 20.0), log_of(tmp_path)
        assert bench.probe.spin_until(lambda: "close" in trace(tmp_path), 30.0), log_of(tmp_path)
        assert bench.state() == "unconfigured"
        assert p.poll() is None
    finally:
        bench.close()
        code = stop(p)
    assert code == 0
    t = trace(tmp_path)
    assert "write 4.0" in t and t[-2:] == ["write 0.0", "close"], t[-5:]
    assert words in log_of(tmp_path)


def test_configure_refuses_a_hardware_device_without_clamp_or_hub_limit(domain, tmp_path):
    env = env_for(domain, tmp_path)
    for param in ("voltage_limit", "hub_limit_deg"):
        p = start_recording(env, tmp_path, "-p", f"{param}:=0.0", hardware=1)
        code = p.wait(timeout=60)
        assert code == 2, log_of(tmp_path)
        assert f"{param} = 0" in log_of(tmp_path) and "refused for a hardware device" in log_of(tmp_path)
        assert "write" not in "".join(trace(tmp_path)) or trace(tmp_path)[-1] == "close"


@pytest.mark.parametrize("args, words", [
    (["-p", "rate_hz:=0.0"], ["rate_hz", "[1, 20000] Hz"]),
    (["-p", "device.profile:=moon"], ["device.profile", "'paper', 'srv02'"]),
    (["-p", "command_timeout:=5.0"], ["command_timeout", "1] s"]),
    (["-p", "device:=quanser"], ["device", "'sim'"]),
])
def test_a_bad_parameter_at_start_up_is_refused_with_its_name_and_range(args, words, domain, tmp_path):
    env = env_for(domain, tmp_path)
    r = subprocess.run([str(BIN / "fjm_driver"), "--ros-args", *args], env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    for w in words:
        assert w in r.stderr, r.stderr


@pytest.mark.parametrize("given, want", [(None, "LOCALHOST"), ("SUBNET", "SUBNET")])
def test_the_driver_confines_discovery_to_localhost_unless_told(given, want, tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}
    env.update(ROS_LOG_DIR=str(tmp_path), ROS_DOMAIN_ID=str(new_domain()))
    if given is not None:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = given
    code = ("import os\nfrom fjm_plant_sim import driver\n"
            "c = driver.main(['fjm_driver', '--ros-args', '-p', 'rate_hz:=0.0'])\n"
            "print(c, os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'))\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert r.stdout.split() == ["2", want], r.stdout + r.stderr
