"""``fjm run --live``'s address and summary (:mod:`fjm_control.deploy.live`) and its place in the plan."""

from __future__ import annotations

import json
import socket

import pytest

from fjm_control.deploy.live import CHOSEN_PORTS, free_port, live_summary, live_url
from fjm_control.deploy.plan import node_sets
from fjm_control.deploy.spec import RunSpec, resolve


def test_a_taken_port_is_refused_before_anything_starts_and_zero_picks_a_free_one():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        with pytest.raises(ValueError, match=f"127.0.0.1:{taken} is in use.*--live 0"):
            free_port(None, taken)
    port = free_port(None, 0)
    assert CHOSEN_PORTS[0] <= port < CHOSEN_PORTS[1]
    assert free_port("127.0.0.1", port) == port


def test_the_url_names_the_host_and_port():
    assert live_url(RunSpec("pd_flc", 1.0, live=8765)) == "ws://127.0.0.1:8765"
    assert live_url(RunSpec("pd_flc", 1.0, live=9000, live_host="0.0.0.0")) == "ws://0.0.0.0:9000"
    assert live_url(RunSpec("pd_flc", 1.0, live=9000, live_host="::1")) == "ws://[::1]:9000"


def test_the_spec_refuses_a_bad_port_or_host():
    for kw, match in (({"live": 70000}, "port"), ({"live": True}, "port"), ({"live": 1.5}, "port"),
                      ({"live": 1, "live_host": "localhost"}, "not an IP address"),
                      ({"live_host": "127.0.0.1"}, "--live-host needs --live")):
        with pytest.raises(ValueError, match=match):
            RunSpec("pd_flc", 1.0, **kw)


def test_the_live_view_is_a_node_of_the_run_the_plant_waits_for_with_the_margin():
    plain = resolve(RunSpec("pd_flc_flc", 1.0))
    live = resolve(RunSpec("pd_flc_flc", 1.0, live=8765))
    assert "fjm_live" in live.spec.nodes and "fjm_live" not in plain.spec.nodes
    assert node_sets("plant_sim", live, None)["wait_for_subscribers"] == \
        node_sets("plant_sim", plain, None)["wait_for_subscribers"] + 1
    sets = node_sets("fjm_live", live, None)
    assert sets["port"] == 8765 and sets["delay_margin_ms"] == live.spec.record.delay_margin_ms
    assert "host" not in sets
    assert node_sets("fjm_live", resolve(RunSpec("pd_flc_flc", 1.0, live=1, live_host="0.0.0.0")), None)["host"] \
        == "0.0.0.0"


def test_the_summary_gives_each_channel_its_messages_and_rate(tmp_path):
    stats = tmp_path / "live_stats.json"
    stats.write_text(json.dumps({"port": 1, "channels": {
        "/fjm/joint_states": {"messages": 1001, "first_ns": 0, "last_ns": 1_000_000_000},
        "/fjm/reference": {"messages": 1, "first_ns": 5, "last_ns": 5}}, "bad_input": {}}))
    s = live_summary(stats, "ws://127.0.0.1:1")
    assert s["channels"]["/fjm/joint_states"] == {"messages": 1001, "rate_hz": pytest.approx(1000.0)}
    assert s["channels"]["/fjm/reference"] == {"messages": 1, "rate_hz": None}
    assert "error" in live_summary(tmp_path / "none.json", "ws://x:1")
