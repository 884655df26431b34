"""The ``fjm_driver`` lifecycle template as a process (transitions, 0 V on every way out,
start-up refusals)."""

import os
import pathlib
import signal
import subprocess
import sys

import pytest
from rosgraph import BIN, CLEAN_EXITS, STOP_S, Probe, env_for, new_domain

RECORDING = pathlib.Path(__file__).parents[1] / "broken_drivers" / "_recording.py"


# ---------------------------------------------------------------------------- the node as a process

def start_recording(env, tmp_path, *args, **faults):
    """The recording driver; its ``max_command_age`` widened to 50 ms so that a loaded machine's
    late answers still apply (these tests judge what is written, not how soon)."""
    env = dict(env, FJM_TRACE=str(tmp_path / "trace.txt"),
               **{f"FJM_{k.upper()}": str(v) for k, v in faults.items()})
    log = open(tmp_path / "driver.log", "w")
    cmd = [sys.executable, str(RECORDING), "--ros-args", "-p", "device.profile:=srv02",
           "-p", "max_command_age:=0.05", *args]
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)


def trace(tmp_path):
    p = tmp_path / "trace.txt"
    return p.read_text().split("\n")[:-1] if p.exists() else []


def log_of(tmp_path):
    return (tmp_path / "driver.log").read_text()


class Bench:
    """A probe that records the driver's samples, while ``volts`` is set answers each, and drives
    the lifecycle through its services (first called once the driver is heard on ``/rosout``,
    see :mod:`fjm_control.ros.first_call`)."""

    def __init__(self, domain):
        from lifecycle_msgs.srv import ChangeState, GetState
        from sensor_msgs.msg import JointState

        from fjm_control.core.messages import stamp_ns
        from fjm_control.core.topics import JOINT_STATES, VOLTAGE_CMD
        from fjm_control.ros.first_call import HeardNodes
        from fjm_control.ros.messages import hub_message
        from fjm_control.ros.qos import LOOP_QOS

        self.probe = Probe(domain)
        self.clients = {srv: self.probe.node.create_client(srv, f"/fjm_driver/{name}")
                        for srv, name in ((GetState, "get_state"), (ChangeState, "change_state"))}
        self.heard = HeardNodes(self.probe.node)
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

    def call(self, srv_type, request, timeout=10.0):
        cli = self.clients[srv_type]
        assert self.probe.spin_until(lambda: cli.service_is_ready() and "fjm_driver" in self.heard,
                                     20.0), (cli.srv_name, cli.service_is_ready())
        fut = cli.call_async(request)
        assert self.probe.spin_until(fut.done, timeout), cli.srv_name
        return fut.result()

    def state(self):
        from lifecycle_msgs.srv import GetState

        return self.call(GetState, GetState.Request()).current_state.label

    def transition(self, label):
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        return self.call(ChangeState, ChangeState.Request(transition=Transition(label=label))).success

    def close(self):
        self.probe.close()


def stop(proc, sig=signal.SIGINT, timeout=STOP_S):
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
    assert code in CLEAN_EXITS, log_of(tmp_path)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_driving_ends_at_0_volts(sig, domain, tmp_path):
    """Also: with a 1 ns latency threshold every answer is past it, and the driver says so."""
    env = env_for(domain, tmp_path)
    p = start_recording(env, tmp_path, "-p", "latency_warning:=1e-9")
    bench = Bench(domain)
    try:
        bench.volts = 4.0
        assert bench.wait_samples(300)
        assert "write 4.0" in trace(tmp_path)
    finally:
        bench.close()
        code = stop(p, sig)
    assert code in CLEAN_EXITS, log_of(tmp_path)
    assert trace(tmp_path)[-2:] == ["write 0.0", "close"], trace(tmp_path)[-5:]
    assert "command latency" in log_of(tmp_path)
    assert "'latency_warnings': 0" not in log_of(tmp_path) and "'latency_warnings': " in log_of(tmp_path)


@pytest.mark.parametrize("fault, words", [("fail_after", "DeviceError: encoder cable unplugged"),
                                          ("crash_after", "RuntimeError: a bug in the driver")])
def test_a_failure_in_the_loop_writes_0_volts_and_leaves_the_node_unconfigured(fault, words, domain,
                                                                               tmp_path):
    env = env_for(domain, tmp_path)
    p = start_recording(env, tmp_path, **{fault: 200})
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
    assert code in CLEAN_EXITS, log_of(tmp_path)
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
    code = ("import os\nfrom fjm_plant_sim.nodes import driver\n"
            "c = driver.main(['fjm_driver', '--ros-args', '-p', 'rate_hz:=0.0'])\n"
            "print(c, os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'))\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert r.stdout.split() == ["2", want], r.stdout + r.stderr
