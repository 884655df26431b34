"""``fjm_live`` in a lock-step ``fjm run --live``, met by a client of the Foxglove protocol
(:mod:`foxglove_client`): what it serves equals the bag, a gain set through it takes effect, a bad
one comes back refused with the node's reason, the hub latch's reset answers, and a client that
stops reading costs the loop nothing."""

from __future__ import annotations

import glob
import json
import math
import subprocess
import sys
import threading
import time

import numpy as np

from fjm_control.core.controllers import PDFLCConfig
from fjm_control.core.live import ANGLES, LATENCY
from fjm_control.core.topics import JOINT_STATES, VOLTAGE_CMD
from fjm_control.deploy.live import free_port
from fjm_control.deploy.plan import node_sets
from fjm_control.deploy.session import run as run_graph
from fjm_control.deploy.spec import RunSpec, resolve
from fjm_control.offline.closed_loop import simulate

from foxglove_client import connect_when_up
from rosgraph import env_for, new_domain

DURATION = 2.0
K1 = 0.8
"""The PD-FLC gain set through the protocol (the paper's is 0.552)."""


def _decoder(channel: dict):
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    schema = Schema(id=1, name=channel["schemaName"], encoding=channel["schemaEncoding"],
                    data=channel["schema"].encode())
    return DecoderFactory().decoder_for(channel["encoding"], schema)


def _bag_joint_states(bag) -> dict[int, tuple[float, ...]]:
    """Stamp (ns) -> positions of the bag's joint states, read with ``mcap`` + ``mcap-ros2-support``."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {}
    (path,) = glob.glob(str(bag / "*.mcap"))
    with open(path, "rb") as f:
        for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=[JOINT_STATES]):
            out[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = tuple(msg.position)
    return out


def run_beside(spec: RunSpec, drive, seen_by: dict) -> dict:
    """``fjm run`` of ``spec`` in this thread (it takes the signals), ``drive()`` on another beside
    it; then the gate and the clients ``drive`` left in ``seen_by`` closed."""
    driver = threading.Thread(target=drive)
    driver.start()
    try:
        return run_graph(spec, log=lambda s: None)
    finally:
        driver.join(timeout=60)
        if "gate" in seen_by:
            seen_by["gate"].terminate()
            seen_by["gate"].wait(timeout=30)
        for client in ("watcher", "stalled"):
            if client in seen_by:
                seen_by[client].close()


def test_a_client_watches_and_retunes_a_lockstep_run(tmp_path, monkeypatch):
    for k, v in env_for(new_domain(), tmp_path).items():
        monkeypatch.setenv(k, v)
    port = free_port(None, 0)
    base = RunSpec("pd_flc", DURATION, True, out=tmp_path, bag=tmp_path / "bag", live=port)
    # The plant waits for one reader more than the run has: the test's gate, opened once the gain is set.
    readers = node_sets("plant_sim", resolve(base), None)["wait_for_subscribers"]
    spec = RunSpec("pd_flc", DURATION, True, out=tmp_path, bag=tmp_path / "bag", live=port,
                   sets=(("plant_sim", "wait_for_subscribers", readers + 1),))
    seen_by: dict = {}

    def drive() -> None:
        """The app's side, beside the run: watch, retune, then open the plant's gate (whatever happened)."""
        try:
            url = f"ws://127.0.0.1:{port}"
            seen_by["watcher"] = watcher = connect_when_up(url)
            watcher.subscribe([JOINT_STATES, VOLTAGE_CMD, ANGLES, LATENCY])
            seen_by["stalled"] = stalled = connect_when_up(url, read=False)
            stalled.subscribe([JOINT_STATES, VOLTAGE_CMD, ANGLES])
            stalled.stall()
            for i in range(240):
                names = {p["name"] for p in watcher.get_parameters([], f"all {i}")}
                if "/pd_flc.k1" in names:
                    break
                time.sleep(0.25)
            seen_by["names"] = names
            seen_by["refused"] = watcher.set_parameters([{"name": "/pd_flc.k1", "value": 1e7}], "bad")
            seen_by["wrong_type"] = watcher.set_parameters([{"name": "/pd_flc.k1", "value": "fast"}], "type")
            seen_by["accepted"] = watcher.set_parameters([{"name": "/pd_flc.k1", "value": K1}], "good")
            seen_by["reset"] = json.loads(watcher.call_service("/fjm/reset", b"{}"))
        except BaseException as exc:
            seen_by["error"] = exc
        finally:
            open_gate()

    def open_gate() -> None:
        if "gate" not in seen_by:
            seen_by["gate"] = subprocess.Popen([sys.executable, "-m", "fjm_control.bench.idle_reader"],
                                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    res = run_beside(spec, drive, seen_by)
    assert "error" not in seen_by, seen_by["error"]
    watcher = seen_by["watcher"]
    names = seen_by["names"]
    assert {"/pd_flc.k1", "/pd_flc.k2", "/pd_flc.k3"} <= names, names
    assert not any(n.endswith((".use_sim_time", ".use_shaped_reference", ".rate_hz")) for n in names), names
    assert seen_by["refused"] == [{"name": "/pd_flc.k1", "type": "float64", "value": 0.552}]
    warnings = [s for s in watcher.statuses if s["message"].startswith("/pd_flc.k1 = 10000000.0")]
    assert len(warnings) == 1 and warnings[0]["level"] == 1, watcher.statuses
    assert "refused by /pd_flc" in warnings[0]["message"] and "out of range" in warnings[0]["message"], warnings
    assert seen_by["wrong_type"] == [{"name": "/pd_flc.k1", "type": "float64", "value": 0.552}]
    assert [s for s in watcher.statuses if "takes a double" in s["message"]], watcher.statuses
    assert seen_by["accepted"] == [{"name": "/pd_flc.k1", "type": "float64", "value": K1}]
    assert seen_by["reset"] == {"success": True, "message": "reset: not tripped"}

    n = int(round(DURATION * 1000)) + 1
    rec = np.load(tmp_path / "pd_flc.npz")
    k = rec["stamp_ns"] // 1_000_000
    tuned = simulate("pd_flc", pd=PDFLCConfig(k1=K1), duration=DURATION)
    paper = simulate("pd_flc", duration=DURATION)
    assert np.abs(tuned.theta - paper.theta).max() > 1e-3
    assert np.abs(rec["data"][:, 0] - tuned.theta[k]).max() == 0.0
    assert np.abs(rec["data"][:, 1] - tuned.alpha[k]).max() == 0.0

    # The stalled client cost the loop nothing: every sample published, answered and recorded.
    bag = _bag_joint_states(tmp_path / "bag")
    assert sorted(bag) == [i * 1_000_000 for i in range(n)]

    # What the watcher decoded equals the bag, stamp by stamp, over at least a second.
    decode = _decoder(watcher.channel(JOINT_STATES))
    seen = {}
    for log_time, payload in watcher.received(JOINT_STATES):
        msg = decode(payload)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert log_time == stamp
        seen[stamp] = tuple(msg.position)
    assert max(seen) - min(seen) >= 1_000_000_000, (min(seen), max(seen), len(seen))
    assert all(bag[s] == p for s, p in seen.items())
    angles = {t: json.loads(p) for t, p in watcher.received(ANGLES)}
    assert max(angles) - min(angles) >= 1_000_000_000
    for t, a in angles.items():
        hub, alpha = bag[t]
        assert math.isclose(a["hub_deg"], np.degrees(hub), rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(a["tip_deg"], np.degrees(hub + alpha), rel_tol=1e-12, abs_tol=1e-12)
    # The reference node publishes its schedule once it has a sample (the step is at 0 s in lock-step):
    # the first few samples may come before it, none after it lacks it.
    referenced = sorted(t for t, a in angles.items() if "reference_deg" in a)
    assert referenced and all(t < referenced[0] for t, a in angles.items() if "reference_deg" not in a)
    assert all(math.isclose(angles[t]["reference_deg"], 50.0, rel_tol=1e-12) for t in referenced)

    assert watcher.received(LATENCY) == []  # lock-step: each sample waits for its command

    live = res["run"]["live"]
    assert live["url"] == f"ws://127.0.0.1:{port}"
    assert live["channels"][JOINT_STATES]["messages"] >= len(seen)
    assert not res["run"]["bad_input"].get("fjm_live")


def test_in_real_time_each_latency_follows_its_sample_beside_the_schemes_margin(tmp_path, monkeypatch):
    for k, v in env_for(new_domain(), tmp_path).items():
        monkeypatch.setenv(k, v)
    port = free_port(None, 0)
    spec = RunSpec("pd_flc", 1.0, out=tmp_path, live=port)
    seen_by: dict = {}

    def drive() -> None:
        try:
            seen_by["watcher"] = watcher = connect_when_up(f"ws://127.0.0.1:{port}")
            watcher.subscribe([LATENCY])
        except BaseException as exc:
            seen_by["error"] = exc

    res = run_beside(spec, drive, seen_by)
    assert "error" not in seen_by, seen_by["error"]
    got = [(t, json.loads(p)) for t, p in seen_by["watcher"].received(LATENCY)]
    assert got, (res["run"]["live"], seen_by["watcher"].statuses)
    stamps = set(np.load(tmp_path / "pd_flc.npz")["stamp_ns"].tolist())
    for t, m in got:
        assert m["delay_margin_ms"] == res["run"]["delay_margin_ms"]
        assert math.isfinite(m["latency_ms"]) and m["latency_ms"] > 0.0, m
    assert {t for t, _ in got} & stamps
