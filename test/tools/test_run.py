from __future__ import annotations

import pathlib
from dataclasses import replace

import pytest

import numpy as np

from fjm_control.tools.run import (LOCKSTEP_ACK_WAIT_S, LOCKSTEP_STARTUP_S, LOCKSTEP_TIMEOUT_S, RunSpec, composed_args,
                                   PUBLICATION_ENV, config_file, lockstep_faults, main, node_args,
                                   publication_choice, windowed_timing)


def test_the_spec_resolves_the_schemes_parameter_file():
    assert RunSpec("pd_flc", 1.0).params == config_file("pd_flc")


@pytest.mark.parametrize("kw, message", [
    ({"scheme": "pid"}, "unknown scheme 'pid'; known: pd_flc, pd_flc_flc, pd_flc_is"),
    ({"duration": 0.0}, "duration must be > 0 s, got 0.0"),
    ({"params": pathlib.Path("/nonexistent.yaml")}, "parameter file /nonexistent.yaml does not exist"),
    ({"extra_params": (pathlib.Path("/nonexistent.yaml"),)}, "parameter file /nonexistent.yaml does not exist"),
    ({"plant": "rig"}, "plant must be one of plant_sim, external, got 'rig'"),
    ({"plant": "external", "lockstep": True}, "--lockstep needs the simulator"),
    ({"storage": "zip"}, "storage must be mcap or sqlite3, got 'zip'"),
    ({"transport": "tcp"}, "transport must be one of udp, shm, got 'tcp'"),
    ({"gc_mode": "never"}, "gc_mode must be one of freeze, off, normal, got 'never'"),
    ({"rate_hz": 0.5}, r"rate must be in \[1, 20000\] Hz, got 0.5"),
    ({"recorder_niceness": 20}, r"recorder niceness must be an integer in \[0, 19\], got 20"),
    ({"recorder_niceness": 1.5}, r"recorder niceness must be an integer in \[0, 19\], got 1.5"),
    ({"publication": "auto"}, "publication must be one of synchronous, asynchronous, got 'auto'"),
])
def test_the_spec_refuses_what_run_cannot_do(kw, message):
    with pytest.raises(ValueError, match=message):
        RunSpec(**({"scheme": "pd_flc", "duration": 1.0} | kw))


def test_the_spec_never_overwrites_a_bag(tmp_path):
    with pytest.raises(ValueError, match="exists already; a bag is never overwritten"):
        RunSpec("pd_flc", 1.0, bag=tmp_path)


def test_a_run_whose_response_never_settles_prints_its_metrics(monkeypatch, capsys):
    """A loop that never drove the plant (every answer stale) has no rise or settling time: the
    summary says so instead of a traceback."""
    from fjm_control.tools import run as fjm_run

    metrics = {"rise_time_s": None, "settling_time_s": None, "overshoot_pct": 0.0,
               "max_abs_deflection_deg": 0.0, "modes": [{"freq_hz": None, "magnitude_db": None}]}
    result = {"schemes": {"pd_flc_flc": metrics},
              "run": {"samples": 10, "recorded": 12, "wall_s": 1.0, "delay_margin_ms": 5.0}}
    monkeypatch.setattr(fjm_run, "run", lambda spec, log=print, progress=None: result)
    assert main(["--duration", "1"]) == 0
    out = capsys.readouterr().out
    assert "rise never, settling (5 %) not within the run, overshoot 0.00 %, max |deflection| 0.00 deg" in out


def test_an_invalid_spec_is_exit_code_2(capsys):
    assert main(["--rate", "0"]) == 2
    assert capsys.readouterr().err == "fjm run: rate must be in [1, 20000] Hz, got 0.0\n"


def test_the_recorder_reads_no_extra_parameter_files_and_every_plant_waits_for_it(tmp_path):
    """A composed plant that did not wait for the recorder lost its first 68-142 samples from the
    bag in two of four 5 s runs."""
    extra = tmp_path / "x.yaml"
    extra.write_text("")
    spec = RunSpec("pd_flc", 1.0, bag=tmp_path / "bag", extra_params=(extra,))
    assert str(extra) in node_args("plant_sim", spec, tmp_path)
    assert str(extra) not in node_args("recorder", spec, tmp_path)
    assert "wait_for_subscribers:=4" in node_args("plant_sim", spec, tmp_path)
    assert "plant_sim:wait_for_subscribers:=4" in composed_args(spec, tmp_path)
    assert "plant_sim:wait_for_subscribers:=3" in composed_args(replace(spec, bag=None), tmp_path)
    assert not any(a.startswith("niceness") for a in node_args("recorder", spec, tmp_path))
    niced = RunSpec("pd_flc", 1.0, bag=tmp_path / "bag", recorder_niceness=10)
    assert "niceness:=10" in node_args("recorder", niced, tmp_path)


def test_a_lockstep_run_waits_for_late_commands_instead_of_applying_0v(tmp_path):
    """A loaded machine's late command must not become plant_sim's 0 V (the run would part from
    the offline loop); real-time runs keep the plant's default."""
    lock = node_args("plant_sim", RunSpec("pd_flc", 1.0, True), tmp_path)
    assert f"lockstep_timeout:={LOCKSTEP_TIMEOUT_S!r}" in lock and LOCKSTEP_TIMEOUT_S >= 30.0
    assert f"startup_timeout:={LOCKSTEP_STARTUP_S!r}" in lock and LOCKSTEP_STARTUP_S >= 300.0
    assert f"exit_ack_timeout:={LOCKSTEP_ACK_WAIT_S!r}" in lock and LOCKSTEP_ACK_WAIT_S >= 30.0
    real = node_args("plant_sim", RunSpec("pd_flc", 1.0), tmp_path)
    assert not any(k in a for a in real for k in ("lockstep_timeout", "startup_timeout", "exit_ack_timeout"))


def test_a_lockstep_record_must_hold_every_sample_on_the_grid_and_no_timeout():
    grid = np.arange(5, dtype=np.int64) * 1_000_000
    assert lockstep_faults(grid, 5, 1_000_000, {"lockstep_timeouts": 0}) == []
    assert lockstep_faults(grid, 5, 1_000_000, None) == []
    assert lockstep_faults(grid[:3], 5, 1_000_000, None) == [
        "recorded 3 samples of 5: 2 missing, 0 off the grid; first missing 0.003 s, last 0.004 s"]
    assert lockstep_faults(grid + 1_000_000, 5, 1_000_000, None) == [
        "recorded 5 samples of 5: 1 missing, 1 off the grid; first missing 0.000 s, last 0.000 s"]
    assert lockstep_faults(grid, 5, 1_000_000, {"lockstep_timeouts": 1}) == [
        "the plant applied 0 V 1 times, on a lock-step timeout (plant_sim.log)"]


def test_the_plant_gets_the_schemes_stale_answer_bound_unless_a_parameter_file_names_one(tmp_path):
    """max_command_age = the scheme's delay margin less one period, latency_warning = half the
    margin; a value in a parameter file (the user's, or a test's widened one) is left to stand."""
    from fjm_control.offline.delay_margin import delay_margin

    margin = delay_margin("pd_flc_flc", 1e-3).ms * 1e-3
    args = node_args("plant_sim", RunSpec("pd_flc_flc", 1.0), tmp_path)
    assert f"max_command_age:={margin - 1e-3!r}" in args and f"latency_warning:={margin / 2!r}" in args
    extra = tmp_path / "x.yaml"
    extra.write_text("/**:\n  ros__parameters:\n    max_command_age: 0.05\n")
    args = node_args("plant_sim", RunSpec("pd_flc_flc", 1.0, extra_params=(extra,)), tmp_path)
    assert not any(a.startswith("max_command_age:=") for a in args)
    assert any(a.startswith("latency_warning:=") for a in args)


def test_a_parameter_file_that_is_not_yaml_is_refused_by_name(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant_sim: [unclosed\n")
    with pytest.raises(ValueError, match=f"parameter file {bad} is not valid YAML"):
        RunSpec("pd_flc", 1.0, extra_params=(bad,))


def test_a_short_run_names_the_stop_of_the_plant_loop(tmp_path):
    from fjm_control.tools.run import ShortRun

    stats = {"skipped_periods": 1761, "tick_gaps": [[19186.15, 3.2201], [19186.34, 0.1411]]}
    err = ShortRun(9, tmp_path, stats)
    assert isinstance(err, RuntimeError) and err.plant is stats and err.samples == 9
    assert str(err) == (f"recorded only 9 samples: the plant's loop stopped for up to 3.22 s (1761 periods "
                        f"without a sample), a machine too loaded for this rate (try --lockstep or a lower "
                        f"--rate); logs in {tmp_path}")
    assert str(ShortRun(3, tmp_path, None)) == f"recorded only 3 samples; logs in {tmp_path}"
    assert str(ShortRun(3, tmp_path, {"skipped_periods": 0, "tick_gaps": []})) == (
        f"recorded only 3 samples; logs in {tmp_path}")


def test_a_node_whose_teardown_was_cut_short_is_a_warning_and_its_shared_memory_goes(monkeypatch):
    from fjm_control.ros.spin import TEARDOWN_CUT
    from fjm_control.tools import run

    left = {"fastdds_port7411", "sem.fastdds_port7411_mutex"}
    monkeypatch.setattr(run, "clean_shm", lambda before: sorted(left - before))
    said: list[str] = []
    crashed = run.crashed_nodes({"plant_sim": 0, "pd_flc": TEARDOWN_CUT, "nc_flc": -9, "mixer": 130},
                                set(), said.append)
    assert crashed == {"nc_flc": -9}
    assert len(said) == 1 and "pd_flc" in said[0] and "cut short" in said[0] and "2 shared-memory" in said[0]
    said.clear()
    assert run.crashed_nodes({"plant_sim": 0, "recorder": -2}, set(), said.append) == {} and said == []


STOPPED_CHILD = """
import signal, sys, time
def stop(*a):
    print("signalled", time.monotonic(), flush=True)
    time.sleep(0.3)
    print("exiting", time.monotonic(), flush=True)
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
print("ready", flush=True)
while True:
    time.sleep(0.01)
"""


def test_stop_all_signals_each_process_only_once_the_one_before_has_exited():
    import subprocess
    import sys

    from fjm_control.tools.run import stop_all

    procs = {n: subprocess.Popen([sys.executable, "-c", STOPPED_CHILD], stdout=subprocess.PIPE, text=True)
             for n in ("a", "b", "c")}
    for p in procs.values():
        assert p.stdout.readline().strip() == "ready"
    assert stop_all(procs) == {"a": 0, "b": 0, "c": 0}
    times = {n: dict((w, float(t)) for w, t in (line.split() for line in p.stdout.read().splitlines()))
             for n, p in procs.items()}
    assert times["a"]["exiting"] < times["b"]["signalled"] and times["b"]["exiting"] < times["c"]["signalled"]


@pytest.mark.ros
def test_fjm_runs_own_node_is_destroyed_after_the_graph_is_stopped_not_while(domain):
    import rclpy

    from fjm_control.tools.run import Recording, _record

    alive_at_stop = []

    def stop():
        alive_at_stop.append(rclpy.ok())
        return {"absent"}

    _record(lambda r: True, 5.0, Recording(), lambda node: None, stop)
    assert alive_at_stop == [True] and not rclpy.ok()


def test_node_names_are_the_processes_and_what_composed_holds():
    from fjm_control.tools.run import node_names

    assert node_names(["composed", "recorder", "idle_reader_0", "idle_reader_1"], ("plant_sim", "pd_flc")) == \
        {"plant_sim", "pd_flc", "recorder", "idle_reader"}
    assert node_names(["reference", "mixer"], ("plant_sim",)) == {"reference", "mixer"}


def test_each_node_gets_its_priority_and_the_gc_mode_only_when_asked():
    from fjm_control.core.graph import EXECUTABLES
    from fjm_control.ros.realtime import CPU_LATENCY_ENV, ENV, GC_ENV
    from fjm_control.tools.run import realtime_env

    assert realtime_env("plant_sim", True, "freeze") == {ENV: "60", GC_ENV: "freeze"}
    assert realtime_env("recorder", True, "normal") == {ENV: str(EXECUTABLES["recorder"].rt_priority)}
    assert realtime_env("pd_flc", False, "normal") == {}
    assert realtime_env("mixer", False, "off") == {GC_ENV: "off"}
    assert realtime_env("mixer", True, "normal", pin=True)[ENV].startswith("50:")
    assert realtime_env("mixer", True, "normal", cpu_latency=True) == {ENV: "50", CPU_LATENCY_ENV: "0"}


@pytest.mark.parametrize("asked, composed, environ, want", [
    (None, True, {}, ("asynchronous", "default for composed")),
    (None, False, {}, ("synchronous", "default for separate processes")),
    ("synchronous", True, {PUBLICATION_ENV: "ASYNCHRONOUS"}, ("synchronous", "--publication")),
    (None, True, {PUBLICATION_ENV: "SYNCHRONOUS"}, ("synchronous", f"{PUBLICATION_ENV} of the environment")),
    (None, False, {PUBLICATION_ENV: " Auto "}, ("auto", f"{PUBLICATION_ENV} of the environment")),
    (None, False, {PUBLICATION_ENV: ""}, ("synchronous", "default for separate processes")),
])
def test_the_publication_mode_is_asked_inherited_or_chosen_by_configuration(asked, composed, environ, want):
    assert publication_choice(asked, composed, environ) == want


def test_latency_and_jitter_are_reported_over_the_response_window_with_the_whole_run_beside(tmp_path):
    path = tmp_path / "plant_stats_series.npz"
    stamps = np.arange(10, dtype=np.int64) * 1_000_000
    latency = np.array([9.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 50.0]) * 1e-3
    ticks = np.array([0.0, 5e-3, 6e-3, 7.1e-3, 8.1e-3, 9.1e-3, 10.1e-3, 11.1e-3, 12.1e-3, 40e-3])
    np.savez(path, stamp_ns=stamps, latency_s=latency, tick_stamp_ns=stamps, tick_s=ticks)
    whole = {"p50": 5.5e3, "p99": 4.6e4, "max": 5e4}
    jitter = {"p50": 1.0, "p99": 2.0, "max": 2.7e4}
    out = windowed_timing({"samples": 10, "latency_us": whole, "jitter_us": jitter}, str(path),
                          1_000_000, 9_000_000, 1e-3)
    assert out["latency_us_whole_run"] == whole and out["jitter_us_whole_run"] == jitter and out["samples"] == 10
    assert out["latency_us"]["max"] == pytest.approx(8e3) and out["latency_us"]["p50"] == pytest.approx(4.5e3)
    assert out["jitter_us"]["max"] == pytest.approx(100.0) and out["jitter_us"]["p50"] == pytest.approx(0.0, abs=1e-6)
    unchanged = {"latency_us": whole, "jitter_us": jitter}
    assert windowed_timing(unchanged, str(tmp_path / "none.npz"), 0, 1, 1e-3) is unchanged
    assert windowed_timing(unchanged, str(path), 10**12, 10**12 + 1, 1e-3) == unchanged
    for junk in (b"not an npz", b"", b"PK\x03\x04 cut short"):
        path.write_bytes(junk)
        assert windowed_timing(unchanged, str(path), 0, 10**12, 1e-3) is unchanged


def test_the_runs_refused_input_is_its_own_readers_and_every_nodes_exit_report(tmp_path):
    from fjm_control.tools.run import Recording, bad_input

    rec = Recording()
    rec.refuse("/fjm/reference", "schedule layout")
    rec.refuse("/fjm/reference", "schedule layout")
    (tmp_path / "mixer.json").write_text('{"bad_input": {"pd_flc: message layout": 4}}')
    (tmp_path / "pd_flc.json").write_text('{"bad_input": {}}')
    (tmp_path / "torn.json").write_text('{"bad_in')
    out = bad_input(rec, tmp_path)
    assert out["fjm_run"] == {"/fjm/reference: schedule layout": 2}
    assert out["mixer"] == {"pd_flc: message layout": 4} and out["pd_flc"] == {}
    assert len(out["torn"]) == 1 and next(iter(out["torn"])).startswith("exit report unreadable")


def test_the_bag_of_a_recorder_that_died_is_reindexed_and_summarised(tmp_path):
    import shutil

    from fjm_control.core.topics import JOINT_STATES
    from fjm_control.io.bag import BagWriter
    from fjm_control.tools.run import recover_bag

    w = BagWriter(tmp_path / "live", chunk_s=0.1)
    w.add_topic(JOINT_STATES, "sensor_msgs/msg/JointState")
    for k in range(1000):
        w.write(JOINT_STATES, k * 1_000_000, w.joint_state(k * 1_000_000, ["hub", "deflection"], [0, 0], [0, 0], [0, 0]))
    shutil.copytree(tmp_path / "live", tmp_path / "crashed")
    w.close()
    out = recover_bag(tmp_path / "crashed", 1000, -9)
    assert out["recorder_exit"] == -9 and out["reindex"]["per_topic"][JOINT_STATES] == out["joint_states_recorded"]
    assert 800 < out["joint_states_recorded"] < 1000 and out["joint_states_missing"] == 1000 - out["joint_states_recorded"]
    assert "error" in recover_bag(tmp_path / "nowhere", 1000, -9)
