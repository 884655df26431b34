"""The stall part of ``fjm bench`` without ROS: which gaps in the plant's log are stalls of survivors."""

import pytest

from fjm_control.bench.stalls import (CMD, LOOP, Gap, Kill, KillGraph, StallSpec, gap, merge, stall_figures,
                                      stall_table)


def test_a_log_entry_is_the_interval_that_ended_at_its_time():
    assert gap([5.0, 1.0], LOOP) == Gap(4.0, 5.0, frozenset({LOOP}))


def test_overlapping_gaps_merge_and_name_both_sources():
    a, b, c = Gap(1.0, 2.0, frozenset({CMD})), Gap(1.5, 2.5, frozenset({LOOP})), Gap(3.0, 3.1, frozenset({CMD}))
    assert merge([c, b, a]) == [Gap(1.0, 2.5, frozenset({CMD, LOOP})), c]


KILLS = [Kill("mixer", 10.0, 11.0), Kill("zvdd_shaper", 16.0, 17.0), Kill("pd_flc", 22.0, 23.0),
         Kill("nc_flc", 28.0, 29.0)]


def test_stalls_are_survivor_gaps_past_50_ms_and_a_stream_nodes_designed_loss_is_not_one():
    cmd = [[6.03, 0.025],       # lead: 25 ms
           [12.5, 2.5],         # mixer: the designed loss, commands again 1.5 s after the restart
           [13.2, 0.2],         # after the mixer's restart: the replacement is on the path
           [16.534, 0.334],     # zvdd_shaper: the survivors stopped 334 ms
           [24.0, 2.0],         # pd_flc: the designed loss
           [28.525, 0.025],     # nc_flc: 25 ms, no stall
           [30.049, 0.049],     # 49 ms: no stall
           [34.5, 0.1]]         # after the stop: the shutdown
    ticks = [[11.3, 1.0], [23.0, 0.999]]         # the plant's loop stopped, both inside a designed loss
    f = stall_figures(cmd, ticks, KILLS, lead_from=5.0, stop_at=34.0)
    assert f["kills"] == 4 and f["kills_by_node"] == {"mixer": 1, "zvdd_shaper": 1, "pd_flc": 1, "nc_flc": 1}
    assert f["stalls_ms"] == [pytest.approx(334.0), pytest.approx(999.0), pytest.approx(1000.0)]
    assert f["stalls"] == 3 and f["loop_stalls"] == 2 and f["longest_ms"] == pytest.approx(1000.0)
    assert f["after_restart"] == 1 and f["after_restart_ms"] == [pytest.approx(200.0)]
    assert f["lead_stalls"] == 0 and f["lead_longest_ms"] == pytest.approx(25.0) and f["lead_s"] == 5.0
    assert f["resumed_s_max"] == pytest.approx(1.5) and f["unresumed"] == []
    per = f["per_kill"]
    assert [p["resumed_s"] for p in per] == [pytest.approx(1.5), None, pytest.approx(1.0), None]
    assert [p["longest_ms"] for p in per] == [pytest.approx(1000.0), pytest.approx(334.0), pytest.approx(999.0),
                                             pytest.approx(49.0)]


def test_a_plant_loop_stall_over_a_command_gap_is_one_stall_of_their_union():
    f = stall_figures([[16.6, 0.4]], [[16.5, 0.299]], KILLS[:2], lead_from=5.0, stop_at=20.0)
    assert f["stalls_ms"] == [pytest.approx(400.0)] and f["loop_stalls"] == 1


def test_a_stream_kill_whose_commands_do_not_come_back_before_the_next_kill_is_unresumed():
    f = stall_figures([[16.5, 6.5]], [], KILLS[:3], lead_from=5.0, stop_at=30.0)
    assert f["unresumed"] == [0, 2] and f["resumed_s_max"] is None
    f = stall_figures([], [], KILLS[:1], lead_from=5.0, stop_at=30.0)
    assert f["unresumed"] == [0] and f["longest_ms"] is None and f["stalls"] == 0


def test_gaps_before_the_lead_are_start_up_and_not_counted():
    f = stall_figures([[3.0, 2.0]], [[2.0, 0.5]], KILLS[:1], lead_from=5.0, stop_at=12.0)
    assert f["lead_stalls"] == 0 and f["lead_longest_ms"] is None


def test_the_table_has_one_row_per_transport_and_lists_the_stalls():
    f = stall_figures([[16.534, 0.334]], [], KILLS[:2], lead_from=5.0, stop_at=20.0)
    rows = {"shm": f | {"latency_us": {"max": 334000.0}, "crashed": []},
            "udp": stall_figures([], [], KILLS[:2], 5.0, 20.0) | {"latency_us": None, "crashed": []}}
    lines = stall_table(rows)
    assert len(lines) == 4 and lines[1].split()[:4] == ["shm", "2", "1", "334.0"]
    assert "334" in lines[2] and lines[3].split()[:5] == ["udp", "2", "0", "<", "20"]


@pytest.mark.parametrize("kw", [{"transport": "tcp"}, {"kills": 0}, {"down_s": 0.0}, {"up_s": -1.0},
                                {"rate_hz": 0.5}, {"sample_clock": "tick"}])
def test_a_stall_run_is_checked_on_construction(kw):
    with pytest.raises(ValueError):
        StallSpec(**({"transport": "shm"} | kw))


def test_the_nodes_get_the_run_settings_once_and_the_plant_waits_for_every_reader(tmp_path):
    spec = StallSpec("udp", kills=4)
    assert spec.planned_s == 8.0 + 3.0 + 4 * 6.0
    g = KillGraph(spec, tmp_path)
    assert g.env["FASTDDS_DEFAULT_PROFILES_FILE"].endswith("fastdds_udp_loopback.xml")
    from fjm_control.deploy.plan import node_args

    args = node_args("plant_sim", g.run_spec, tmp_path, g.overrides["plant_sim"])
    sets = [a for a in args if ":=" in a]
    assert "wait_for_subscribers:=4" in sets and len([a for a in sets if a.startswith("wait_for")]) == 1
    assert f"stats_file:={tmp_path / 'plant_stats.json'}" in sets
    assert "use_shaped_reference: true" in (tmp_path / "stalls.yaml").read_text()
    assert "sample_clock: thread" in (tmp_path / "stalls.yaml").read_text()
    (tmp_path / "t").mkdir()
    KillGraph(StallSpec("udp", kills=4, sample_clock="timer"), tmp_path / "t")
    assert "sample_clock: timer" in (tmp_path / "t" / "stalls.yaml").read_text()


def test_the_bench_report_of_a_stall_only_run_is_the_stall_table():
    from fjm_control.bench.main import main, report

    f = stall_figures([], [], KILLS[:2], 5.0, 20.0) | {"latency_us": None, "crashed": []}
    text = report({"settings": {"stall_kills": 2}, "stalls": {"shm": f, "udp": f}})
    assert text.startswith("Stalls after kill -9") and text.splitlines()[1:] == stall_table({"shm": f, "udp": f})
    with pytest.raises(SystemExit):
        main(["--stalls-only", "--no-graph"])
