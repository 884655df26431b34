"""The hop traces and the budget joined from them, on marks written by HopTrace itself."""

import numpy as np
import pytest

from fjm_control.bench.hop_trace import ENV, HopTrace
from fjm_control.bench.hops import CALLS, PATH, budget, load, traced


def test_a_trace_is_off_and_writes_nothing_unless_a_directory_is_named(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV, raising=False)
    t = HopTrace("pd_flc")
    assert not t.on and t.save() is None
    monkeypatch.setenv(ENV, str(tmp_path))
    t = HopTrace("pd_flc")
    k = t.kind("in")
    assert t.on and t.kind("in") == k and t.kind("pub") == k + 1
    t.mark(k, 5)
    t.mark_at(k + 1, 5, 123)
    path = t.save()
    with np.load(path) as z:
        assert list(z["kinds"]) == ["in", "pub"]
        assert z["kind"].tolist() == [0, 1] and z["stamp"].tolist() == [5, 5] and z["t"][1] == 123


def write_path(directory, stamps, offsets_us, extra=None):
    """Marks of plant_sim, pd_flc and mixer for each stamp: the path's marks at the cumulative
    ``offsets_us`` (one row per stamp: 5 segments), each publish call 1 us."""
    traces = {n: HopTrace(n, str(directory)) for n in ("plant_sim", "pd_flc", "mixer")}
    for s, segs in zip(stamps, offsets_us):
        t = 1_000_000_000 + s
        marks = [(("plant_sim", "pub"), t)]
        for (_, _, to), d in zip(PATH, segs):
            t += int(round(d * 1000))
            marks.append((to, t))
        for (node, kind), when in marks:
            tr = traces[node]
            tr.mark_at(tr.kind(kind), s, when)
        for _, node in CALLS:
            tr = traces[node]
            start = dict(marks)[(node, "pub")]
            tr.mark_at(tr.kind("sent"), s, start + 1000)
    if extra is not None:
        extra(traces)
    for tr in traces.values():
        tr.save()


def test_the_budget_splits_each_samples_latency_into_segments_that_add_up(tmp_path):
    rng = np.random.default_rng(1)
    n = 500
    segs = np.round(rng.uniform(50, 400, size=(n, len(PATH))), 3)
    segs[::100, 2] += 8000.0
    write_path(tmp_path, list(range(0, n * 1_000_000, 1_000_000)), segs)
    b = budget(load(tmp_path))
    assert b["samples"] == n
    rows = b["segments"]
    total = segs.sum(axis=1)
    assert rows["total"]["p50"] == pytest.approx(np.percentile(total, 50), abs=1e-3)
    for i, (name, _, _) in enumerate(PATH):
        assert rows[name]["p99"] == pytest.approx(np.percentile(segs[:, i], 99), abs=1e-3)
    assert sum(rows[name]["tail"] for name, _, _ in PATH) == pytest.approx(rows["total"]["tail"], abs=1e-3)
    assert rows["to mixer"]["tail"] > 5000.0 > rows["to pd_flc"]["tail"]
    assert all(rows[name]["p50"] == pytest.approx(1.0) for name, _ in CALLS)


def test_a_second_mark_of_a_stamp_is_not_a_new_hop_and_incomplete_samples_are_left_out(tmp_path):
    def resend(traces):
        tr = traces["plant_sim"]
        tr.mark_at(tr.kind("in"), 0, 10**12)
        tr = traces["mixer"]
        tr.mark_at(tr.kind("pub"), 7_000_000, 10**9)

    write_path(tmp_path, [0, 1_000_000, 2_000_000], [[100.0] * len(PATH)] * 3, resend)
    b = budget(load(tmp_path))
    assert b["samples"] == 3
    assert b["segments"]["total"]["p99"] == pytest.approx(500.0)


def test_a_trace_missing_a_node_gives_no_budget_and_names_what_is_missing(tmp_path):
    HopTrace("plant_sim", str(tmp_path)).save()
    b = budget(load(tmp_path))
    assert b["samples"] == 0 and "pd_flc.in" in b["missing"]


def test_traced_names_a_fresh_directory_meanwhile_and_restores_the_environment(monkeypatch):
    monkeypatch.setenv(ENV, "/elsewhere")
    import os

    with traced() as d:
        assert os.environ[ENV] == str(d) and d.is_dir()
    assert os.environ[ENV] == "/elsewhere" and not d.exists()


@pytest.mark.ros
def test_a_traced_lockstep_run_marks_every_answered_sample_on_every_hop_in_causal_order(tmp_path):
    """Lock-step: the plant publishes a sample only after the command answering the last, so
    each sample's marks are ordered along the path on the one monotonic clock. The plant waits for
    no answer to its last sample, so whether each node took that one in before ``fjm run``
    stopped it is a race, not judged."""
    import json
    import subprocess

    from rosgraph import BIN, env_for, new_domain

    hops = tmp_path / "hops"
    hops.mkdir()
    env = env_for(new_domain(), tmp_path) | {ENV: str(hops)}
    p = subprocess.run([str(BIN / "fjm"), "run", "--scheme", "pd_flc_flc", "--lockstep", "--duration", "1",
                        "--json"], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    sent = json.loads(p.stdout)["run"]["plant"]["samples"]
    assert sorted(f.stem for f in hops.glob("*.npz")) == ["mixer", "nc_flc", "pd_flc", "plant_sim"]
    marks = load(hops)
    published = len(marks[("plant_sim", "pub")])
    assert published <= sent
    b = budget(marks)
    assert published - 1 <= b["samples"] <= published
    assert all(r["p50"] >= 0.0 and r["tail"] >= 0.0 for r in b["segments"].values())
    last = {max(marks[("plant_sim", "pub")])}
    assert set(marks[("nc_flc", "in")]) - last == set(marks[("pd_flc", "in")]) - last
    assert set(marks[("mixer", "in:nc_flc")]) - last <= set(marks[("mixer", "pub")])
