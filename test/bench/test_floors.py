"""fjm bench part (j), the machine's floors: the statistics and tables on given figures, and the
ring's plumbing in one short composed run (the bench times; these tests do not)."""

import numpy as np
import pytest

from fjm_control.bench import main as bench, floors
from fjm_control.bench.loop_targets import targets_table


def test_jitter_is_the_distance_of_each_interval_from_the_period_in_us():
    ticks = np.array([0.0, 1e-3, 2.1e-3, 2.95e-3])
    assert floors.jitter_us(ticks, 1e-3) == pytest.approx([0.0, 100.0, 150.0])
    p = floors.percentiles(np.arange(101.0))
    assert p == {"p50": 50.0, "p99": 99.0, "max": 100.0}
    assert floors.percentiles(np.array([])) is None


FLOORS = {"sleeper": {"seconds": 30.0, "ticks": 30000, "refused": [],
                      "jitter_us": {"p50": 4.0, "p99": 71.4, "max": 900.0}},
          "ring_separate": {"nodes": 3, "composed": False, "sent": 30000, "returned": 29998, "altered": 0, "publication": "synchronous",
                            "over_period": 7,
                            "latency_us": {"p50": 450.0, "p99": 702.6, "max": 2000.0}},
          "ring_composed": {"nodes": 3, "composed": True, "sent": 30000, "returned": 30000, "altered": 0,
                            "publication": "asynchronous", "latency_us": {"p50": 280.0, "p99": 419.5, "max": 1500.0}},
          "sleeper_busy": {"seconds": 30.0, "ticks": 30000, "refused": [], "busy_loops": 2,
                           "jitter_us": {"p50": 5.0, "p99": 90.0, "max": 4200.0}},
          "ring_separate_busy": {"nodes": 3, "composed": False, "sent": 30000, "returned": 29990, "altered": 0, "busy_loops": 2,
                                 "publication": "synchronous",
                                 "latency_us": {"p50": 470.0, "p99": 900.0, "max": 6100.4}},
          "sleeper_cpu_latency": {"seconds": 30.0, "ticks": 30000, "refused": [], "busy_loops": 0, "cpu_latency": True,
                               "jitter_us": {"p50": 6.0, "p99": 80.0, "max": 700.0}}}


def test_the_floors_table_has_one_line_per_measurement():
    lines = floors.floors_table(FLOORS)
    assert lines[2].split()[-5:-2] == ["4", "71", "900"] and lines[2].endswith("30000 ticks")
    assert "ring of 3 hops, separate processes " in lines[3] and "29998/30000 returned, 7 over 1 ms, synchronous" in lines[3]
    assert "ring of 3 hops, composed, one process" in lines[4] and lines[4].split()[-6:-3] == ["280", "420", "1500"]
    assert "sleeper jitter, plant priority + 2 busy" in lines[5] and lines[5].split()[-5:-2] == ["5", "90", "4200"]
    assert "ring of 3 hops, separate processes + 2 busy" in lines[6] and "29990/30000" in lines[6]
    assert "sleeper jitter, plant priority, CPUs poll" in lines[7] and lines[7].split()[-5:-2] == ["6", "80", "700"]
    assert lines[8] == "  (CPUs poll: a 0 us CPU latency request in every process, fjm run --cpu-latency)"
    assert len(lines) == 9
    assert len(floors.floors_table({"sleeper": FLOORS["sleeper"]})) == 3


def test_the_targets_print_the_floor_under_them_when_the_run_measured_it():
    without = targets_table({})
    assert not any("floor here" in line for line in without)
    lines = {line[2:40].strip(): line for line in targets_table({"floors": FLOORS})}
    assert lines["separate processes"].endswith(
        "{floor here: bare ring of three processes p99 703 us, bare sleeper's jitter p99 71 us, "
        "bare ring 7 of 29998 returns over one period}")
    assert lines["composed + recorder"].endswith(
        "{floor here: bare ring of three nodes in one process, no recorder p99 420 us}")
    assert lines["separate + recorder, two busy loops"].endswith(
        "{floor here: bare ring of three processes beside them max 6100 us, "
        "bare sleeper's jitter beside them max 4200 us}")
    assert lines["separate processes + recorder"].endswith(
        "{floor here: bare ring of three processes, no recorder 7 of 29998 returns over one period}")
    assert "over 1 ms" not in floors.floors_table({"ring_composed": FLOORS["ring_composed"]})[2]
    only_sleeper = {line[2:40].strip(): line for line in targets_table({"floors": {"sleeper": FLOORS["sleeper"]}})}
    assert only_sleeper["separate processes"].endswith("{floor here: bare sleeper's jitter p99 71 us}")


def test_floors_is_a_bench_part_and_a_bad_ring_index_is_refused(capsys):
    assert "floors" in bench.PARTS and bench.QUICK.floors_s < bench.FULL.floors_s
    assert {busy for _, busy in floors.CASES.values()} == {0, floors.BUSY_LOOPS}
    with pytest.raises(ValueError, match="need live"):
        bench.run(live=False, only=frozenset({"floors"}))
    with pytest.raises(SystemExit):
        floors.main(["ring", "--index", "3", "--nodes", "3"])
    assert "--index must be all or 0..2" in capsys.readouterr().err


@pytest.mark.ros
def test_a_composed_ring_returns_what_it_sent_and_counts_only_its_window(domain):
    res = floors.measure_ring(0.3, composed=True)
    assert res["started"] and res["composed"] and res["nodes"] == len(floors.LOOP_CHAIN)
    assert res["altered"] == 0
    assert res["returned"] <= res["sent"] and 0 <= res["over_period"] <= res["returned"]
    assert res["publication"] == "asynchronous"


def test_the_floors_run_each_case_with_its_busy_loops_beside(monkeypatch):
    beside = []
    monkeypatch.setattr(floors, "busy_loops", lambda n: _record(beside, n))
    monkeypatch.setattr(floors, "CASES", {"a": (lambda s: {"s": s}, 0), "b": (lambda s: {"s": s * 2}, 2)})
    steps = []
    assert floors.bench_floors(1.5, lambda: steps.append(1)) == {"a": {"s": 1.5, "busy_loops": 0},
                                                                  "b": {"s": 3.0, "busy_loops": 2}}
    assert beside == [0, 2] and len(steps) == 2


def _record(seen, n):
    import contextlib

    seen.append(n)
    return contextlib.nullcontext()
