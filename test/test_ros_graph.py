"""Process-level tests of the ROS graph: real nodes in separate processes over Fast DDS.

Timing is not asserted here (the machine is shared); the figures are in the benchmark.
"""

import json
import subprocess

import numpy as np
import pytest
from rosgraph import BIN, Probe, env_for, processes

from fjm_control.tools import run as fjm_run
from fjm_control.core.calibrated import NC_FLC_CALIBRATED, SHAPER_CALIBRATED
from fjm_control.offline.closed_loop import SCHEMES, simulate
from fjm_control.offline.evaluation import scheme_metrics


def offline(scheme, delay, duration=5.0):
    return simulate(scheme, nc=NC_FLC_CALIBRATED, shaper=SHAPER_CALIBRATED, delay=delay, duration=duration)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_lockstep_run_equals_the_offline_loop(scheme, domain, tmp_path):
    res = fjm_run.run(fjm_run.RunSpec(scheme, 5.0, True, out=tmp_path), log=lambda s: None)
    rec = np.load(tmp_path / f"{scheme}.npz")
    k = rec["stamp_ns"] // 1_000_000
    assert k.tolist() == list(range(5001))
    ref = offline(scheme, delay=0)
    x = rec["data"]
    assert np.abs(x[:, 0] - ref.theta[k]).max() <= 1e-9
    assert np.abs(x[:, 1] - ref.alpha[k]).max() <= 1e-9
    np.testing.assert_allclose(x[1:, 4], ref.u_applied[k[1:] - 1], rtol=0, atol=1e-9)
    assert res["run"]["samples"] == 5001


TOL = {"rise_time_s": 0.02, "settling_time_s": 0.03, "overshoot_pct": 2.0, "max_abs_deflection_deg": 0.75}
"""Real-time vs offline with delay 1, at ``RATE_HZ``. In real time a command acts one sample after
the one it answers only when it arrives within the period; a late one acts a sample later, and the
mixer holds the non-collocated FLC's last answer when it is late (policy ``primary``). Offline at
500 Hz, a fixed delay of 2 instead of 1 sample moves the metrics by up to 5.6 ms (rise), 1.2 ms
(settling), 0.56 pt (overshoot) and 0.37 deg (deflection); real-time runs here (Python 3.11 and
3.12) deviated by up to 10.3 ms, 10 ms, 1.3 pt and 0.7 deg. The tolerances sit above that and far
below what a broken loop gives (without the non-collocated FLC the PD-FLC-FLC overshoot drops by
11.6 pt and the deflection grows by 6.9 deg; a shaper that loses samples shifts the PD-FLC-IS rise
by 50 ms). The graph runs at 500 Hz because at 1 kHz five Python nodes on a shared 2-core machine
put command latency p99 at 2-10 ms, which would make this correctness test a timing test; the
1 kHz figures are measured by ``fjm run`` and reported in docs/interfaces.md."""

RATE_HZ = 500.0

WALL_CLOCK = pytest.mark.flaky(reruns=3, reruns_delay=2)
"""Real-time runs share the machine's CPU with whatever else runs on it: a loaded machine makes
commands late in one run, a broken loop fails every run. Up to three reruns tell them apart."""


@WALL_CLOCK
@pytest.mark.parametrize("scheme", SCHEMES)
def test_realtime_run_agrees_with_the_offline_loop_with_one_sample_delay(scheme, domain, tmp_path):
    res = fjm_run.run(fjm_run.RunSpec(scheme, 5.0, out=tmp_path, rate_hz=RATE_HZ), log=lambda s: None)
    got = res["schemes"][scheme]
    ref = simulate(scheme, nc=NC_FLC_CALIBRATED, shaper=SHAPER_CALIBRATED, delay=1, dt=1.0 / RATE_HZ)
    want = scheme_metrics(ref.t, ref.theta, ref.alpha)
    for key, tol in TOL.items():
        assert abs(got[key] - want[key]) <= tol, (key, got[key], want[key], res["run"].get("plant"))


@WALL_CLOCK
def test_mixer_drops_an_input_that_never_speaks(domain, tmp_path):
    params = tmp_path / "ghost.yaml"
    text = fjm_run.config_file("pd_flc").read_text().replace("inputs: [pd_flc]", "inputs: [pd_flc, ghost]")
    params.write_text(text)
    res = fjm_run.run(fjm_run.RunSpec("pd_flc", 2.0, params=params, out=tmp_path), log=lambda s: None)
    got = res["schemes"]["pd_flc"]
    ref = offline("pd_flc", delay=1, duration=2.0)
    want = scheme_metrics(ref.t, ref.theta, ref.alpha)
    assert abs(got["rise_time_s"] - want["rise_time_s"]) <= TOL["rise_time_s"]
    assert abs(got["max_abs_deflection_deg"] - want["max_abs_deflection_deg"]) <= TOL["max_abs_deflection_deg"]


def _stamp(ns):
    from builtin_interfaces.msg import Time

    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def test_plant_watchdog_zeroes_the_voltage_when_commands_stop(domain, tmp_path):
    from sensor_msgs.msg import JointState

    from fjm_control.core.messages import stamp_ns
    from fjm_control.core.topics import JOINT_STATES, VOLTAGE_CMD
    from fjm_control.ros.messages import hub_message
    from fjm_control.ros.qos import LOOP_QOS

    env = env_for(domain, tmp_path)
    probe = Probe(domain)
    samples = []
    state = {"answer": True}
    pub = probe.node.create_publisher(JointState, VOLTAGE_CMD, LOOP_QOS)

    def on_sample(msg):
        samples.append((stamp_ns(msg.header.stamp), msg.effort[0]))
        if state["answer"]:
            pub.publish(hub_message(msg.header.stamp, effort=2.0))

    probe.node.create_subscription(JointState, JOINT_STATES, on_sample, LOOP_QOS)
    try:
        stats = tmp_path / "plant_stats.json"
        with processes(env, tmp_path, ("plant_sim", ["--ros-args", "-p", "wait_for_subscribers:=1",
                                                     "-p", f"stats_file:={stats}"])):
            assert probe.spin_until(lambda: sum(1 for _, e in samples if e == 2.0) > 200, 20.0)
            state["answer"] = False
            stop_at = samples[-1][0]
            assert probe.spin_until(lambda: len(samples) > 0 and samples[-1][0] > stop_at + 50_000_000, 10.0)
    finally:
        probe.close()
    after = [(ns, e) for ns, e in samples if ns > stop_at]
    first_zero = next(ns for ns, e in after if e == 0.0)
    assert all(e == 0.0 for ns, e in after if ns >= first_zero)
    assert (first_zero - stop_at) * 1e-9 <= 0.005 + 0.003
    trips = {s: (z, r) for s, z, r in json.loads(stats.read_text())["watchdog_trips"]}
    zero, reported = trips[first_zero]
    # Decided at the first tick after the newest command is 3 ms old (+ 1 ms; + 2 ms of slack for
    # a late tick on a shared machine); reported by the sample published at the next tick.
    assert 0.003 < zero <= 0.006 and zero < reported <= zero + 0.003, (zero, reported)


def _pd_flc_probe(probe, outputs):
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from fjm_control.core.messages import stamp_ns
    from fjm_control.core.topics import CMD_PREFIX, JOINT_STATES, REFERENCE
    from fjm_control.ros.messages import schedule_message
    from fjm_control.ros.qos import LATCHED_QOS, LOOP_QOS
    from fjm_control.core.reference import StepSchedule

    ref_pub = probe.node.create_publisher(Float64MultiArray, REFERENCE, LATCHED_QOS)
    ref_pub.publish(schedule_message(StepSchedule((0.0,), (0.2,))))
    js_pub = probe.node.create_publisher(JointState, JOINT_STATES, LOOP_QOS)
    probe.node.create_subscription(
        JointState, CMD_PREFIX + "pd_flc",
        lambda m: outputs.__setitem__(stamp_ns(m.header.stamp) // 1_000_000, m.effort[0]), LOOP_QOS)

    def send(k):
        m = JointState()
        m.header.stamp = _stamp(k * 1_000_000)
        m.name = ["hub", "deflection"]
        m.position = [0.0, 0.0]
        m.velocity = [0.0, 0.0]
        js_pub.publish(m)

    return send


def _set_params(probe, node, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    cli = probe.node.create_client(SetParameters, f"/{node}/set_parameters")
    assert probe.spin_until(cli.service_is_ready, 20.0)
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    fut = cli.call_async(req)
    assert probe.spin_until(fut.done, 10.0)
    return fut.result().results


def test_live_retune_takes_effect_at_the_next_sample_and_bad_values_are_refused(domain, tmp_path):
    env = env_for(domain, tmp_path)
    probe = Probe(domain)
    outputs = {}
    try:
        with processes(env, tmp_path, ("pd_flc", [])):
            send = _pd_flc_probe(probe, outputs)
            k = 0
            while not outputs and k < 2000:
                send(k)
                probe.spin_until(lambda: k in outputs, 0.05)
                k += 1
            assert outputs, "pd_flc never answered"
            u0 = outputs[max(outputs)]
            res = _set_params(probe, "pd_flc", k3=-492.5)
            assert res[0].successful
            send(k)
            assert probe.spin_until(lambda: k in outputs, 5.0)
            assert outputs[k] == pytest.approx(u0 / 2, rel=1e-12)
            bad = _set_params(probe, "pd_flc", k1=1e9)
            assert not bad[0].successful
            assert "k1" in bad[0].reason and "1e+06" in bad[0].reason.replace("1000000.0", "1e+06")
            bad = _set_params(probe, "pd_flc", rate="psychic")
            assert not bad[0].successful and "rate" in bad[0].reason
            send(k + 1)
            assert probe.spin_until(lambda: k + 1 in outputs, 5.0)
            assert outputs[k + 1] == pytest.approx(u0 / 2, rel=1e-12)
    finally:
        probe.close()


@pytest.mark.parametrize("exe, args, words", [
    ("pd_flc", ["-p", "k1:=1e9"], ["k1", "1e+06"]),
    ("nc_flc", ["-p", "inner:=0.9", "-p", "outer:=0.5"], ["inner", "outer"]),
    ("plant_sim", ["-p", "profile:=moon"], ["profile", "paper", "srv02"]),
    ("mixer", ["-p", "input_timeout:=-1.0"], ["input_timeout"]),
])
def test_a_bad_parameter_at_start_up_is_refused_with_its_name_and_range(exe, args, words, domain, tmp_path):
    env = env_for(domain, tmp_path)
    p = subprocess.run([str(BIN / exe), "--ros-args", *args], env=env, capture_output=True, text=True,
                       timeout=30)
    assert p.returncode == 2, p.stdout + p.stderr
    for w in words:
        assert w in p.stderr, p.stderr


def test_the_transport_choice_reaches_the_nodes_environment_and_nothing_else(monkeypatch):
    monkeypatch.delenv("FASTDDS_BUILTIN_TRANSPORTS", raising=False)
    assert "FASTDDS_BUILTIN_TRANSPORTS" not in fjm_run.ros_env()
    assert fjm_run.ros_env("udp")["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
    assert fjm_run.ros_env("shm")["FASTDDS_BUILTIN_TRANSPORTS"] == "DEFAULT"
    monkeypatch.setenv("FASTDDS_BUILTIN_TRANSPORTS", "SHM")
    assert fjm_run.ros_env()["FASTDDS_BUILTIN_TRANSPORTS"] == "SHM"
    assert fjm_run.ros_env("udp")["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
    with pytest.raises(ValueError, match="transport must be one of udp, shm"):
        fjm_run.RunSpec("pd_flc", 1.0, transport="tcp")
