"""What a run leaves: its figures, its refusals, its bag, and why a record is not what was asked."""

from __future__ import annotations

import json
import math
import pathlib
import zipfile

from collections.abc import Iterable

import numpy as np

from fjm_control.offline.steps import control_end, schedule_steps
from fjm_plant_sim.stats import jitter_us, percentiles


MIN_SAMPLES = 10
"""The fewest recorded samples ``fjm run`` computes metrics on."""


class ShortRun(RuntimeError):
    """A run that recorded fewer than :data:`MIN_SAMPLES` samples; ``logdir`` holds its logs (and
    its bag, if asked for one), ``plant`` the plant's statistics (None without them). In real time
    the plant's stamps follow the wall clock, so a plant whose loop stops (a machine too loaded)
    reaches the end of the run with the samples of that stop never taken."""

    def __init__(self, samples: int, logdir: pathlib.Path, plant: dict | None) -> None:
        self.samples, self.logdir, self.plant = samples, logdir, plant
        skipped = (plant or {}).get("skipped_periods", 0)
        gaps = [g[1] for g in (plant or {}).get("tick_gaps", [])]
        why = ""
        if skipped and gaps:
            why = (f": the plant's loop stopped for up to {max(gaps):.2f} s ({skipped} periods without a "
                   "sample), a machine too loaded for this rate (try --lockstep or a lower --rate)")
        super().__init__(f"recorded only {samples} samples{why}; logs in {logdir}")


def windowed_timing(plant_stats: dict, path: str, start: int, end: int, period: float) -> dict:
    """``plant_stats`` with ``latency_us`` and ``jitter_us`` (|tick interval - ``period``|, s) over
    the samples stamped in ``[start, end)`` (ns, the response window), from the plant's series
    file ``path``; the plant's own figures, from its first sample to its stop (the other nodes are
    stopped before it), kept as ``latency_us_whole_run`` and ``jitter_us_whole_run``. A figure
    stays the plant's when the file is missing or unreadable, holds too little of the window, or
    begins after its start (a run longer than the plant keeps per sample)."""
    try:
        with np.load(path) as z:
            series = {k: z[k] for k in ("stamp_ns", "latency_s", "tick_stamp_ns", "tick_s")}
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return plant_stats
    out = dict(plant_stats)
    stamps = series["stamp_ns"]
    latency = series["latency_s"][(stamps >= start) & (stamps < end)] * 1e6
    if latency.size and stamps[0] <= start:
        out["latency_us_whole_run"] = plant_stats.get("latency_us")
        out["latency_us"] = percentiles(latency)
        _move_source(out, "latency_us")
    ticks = series["tick_s"][(series["tick_stamp_ns"] >= start) & (series["tick_stamp_ns"] < end)]
    if ticks.size > 2 and series["tick_stamp_ns"][0] <= start:
        out["jitter_us_whole_run"] = plant_stats.get("jitter_us")
        out["jitter_us"] = percentiles(jitter_us(ticks, period))
        _move_source(out, "jitter_us")
    return out


def _move_source(out: dict, key: str) -> None:
    source = out.pop(f"{key}_from", None)
    if source is not None:
        out[f"{key}_whole_run_from"] = source


def memory_summary(nodes: dict[str, dict[str, float]], beside: Iterable[str] = ()) -> dict:
    """Each process's memory at the end of the run (:func:`~fjm_control.deploy.processes.memory_of`,
    MB) and the graph's: each figure summed over the nodes that report it, the processes started
    ``beside`` the graph left out."""
    graph: dict[str, float] = {}
    left_out = set(beside)
    for name, figures in nodes.items():
        if name in left_out:
            continue
        for k, v in figures.items():
            graph[k] = graph.get(k, 0.0) + v
    return {"nodes": {n: dict(m) for n, m in sorted(nodes.items())}, "graph": graph}


def bad_input(refused: dict[str, int], reports: pathlib.Path) -> dict[str, dict[str, int]]:
    """Messages refused during the run, by reader: this process's (``fjm_run``, ``refused``) and each node's
    exit report (:data:`~fjm_control.ros.spin.REPORT_ENV`); a report that cannot be read is
    named as such."""
    out = {"fjm_run": dict(refused)}
    for path in sorted(reports.glob("*.json")):
        try:
            out[path.stem] = {str(k): int(v) for k, v in json.loads(path.read_text())["bad_input"].items()}
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            out[path.stem] = {f"exit report unreadable: {exc}": 1}
    return out


def log_tail(logdir: pathlib.Path, name: str) -> str:
    """The last line of process ``name``'s log, for a warning."""
    try:
        lines = (logdir / f"{name}.log").read_text().strip().splitlines()
    except OSError:
        return f"no {name} log"
    return f"its log ends: {lines[-1][-300:]}" if lines else "its log is empty"


def recorder_tail(logdir: pathlib.Path) -> str:
    """The last line of the recorder's log, for a warning."""
    return log_tail(logdir, "recorder")


def recover_bag(bag: pathlib.Path, published: int | None, code: int) -> dict:
    """The bag of a recorder that died (exit ``code``): rebuilt by :func:`fjm_control.io.reindex.reindex`
    when it was left unclosed, then summarised as :func:`bag_summary` does, with ``recorder_exit``
    and ``reindex`` (what was recovered) or ``error``."""
    from fjm_control.io.bag import BagError
    from fjm_control.io.reindex import reindex

    out: dict = {"path": str(bag), "recorder_exit": code}
    try:
        if not (bag / "metadata.yaml").exists():
            out["reindex"] = reindex(bag).as_dict()
        out |= bag_summary(bag, published)
    except BagError as exc:
        out["error"] = str(exc)
    except Exception as exc:
        out["error"] = f"{type(exc).__name__}: {exc} (fjm reindex {bag} tries again)"
    return out


def bag_summary(bag: pathlib.Path, published: int | None) -> dict:
    """Messages per topic in the closed bag, and the JointStates it holds against the plant's count."""
    from fjm_control.io.bag import read_bag
    from fjm_control.core.topics import JOINT_STATES

    b = read_bag(bag)
    recorded = b.topics.get(JOINT_STATES, ("", 0))[1]
    return {"path": str(bag), "storage": b.storage, "messages": {t: n for t, (_, n) in b.topics.items()},
            "joint_states_recorded": recorded, "joint_states_published": published,
            "joint_states_missing": None if published is None else published - recorded}


def lockstep_faults(stamps: np.ndarray, n_expected: int, dt_ns: int, plant_stats: dict | None) -> list[str]:
    """Why a lock-step record (stamps in ns) is not the offline loop's samples ``0 .. n_expected - 1``
    (period ``dt_ns``): samples missing, or the plant's statistics (``plant_stats.json``; None with
    an external plant) showing 0 V applied on a timeout. Empty when it is."""
    faults = []
    want = np.arange(n_expected, dtype=np.int64) * dt_ns
    if len(stamps) != n_expected or not np.array_equal(stamps, want):
        have = set(np.asarray(stamps, dtype=np.int64).tolist())
        lost = [int(ns) for ns in want if int(ns) not in have]
        extra = len(have - set(want.tolist()))
        where = f"; first missing {lost[0] / 1e9:.3f} s, last {lost[-1] / 1e9:.3f} s" if lost else ""
        faults.append(f"recorded {len(stamps)} samples of {n_expected}: {len(lost)} missing, "
                      f"{extra} off the grid{where}")
    timeouts = (plant_stats or {}).get("lockstep_timeouts", 0)
    if timeouts:
        faults.append(f"the plant applied 0 V {timeouts} times, on a lock-step timeout (plant_sim.log)")
    return faults


def response_window(schedule, stamps: np.ndarray, duration: float) -> tuple[int, int]:
    """The first step's window (ns, end exclusive) in the samples ``stamps``: to the next step or
    to ``duration`` s after the step, where ``fjm run`` ends control (:mod:`fjm_control.offline.steps`)."""
    steps = schedule_steps(schedule, stamps) if schedule is not None else []
    start = steps[0].stamp_ns if steps else int(stamps[0])
    end = control_end(start, duration)
    if steps:
        end = schedule_steps(schedule, stamps, end)[0].end_ns
    return start, end


class PartialRecord(RuntimeError):
    """A record that does not hold the whole response: no figures are computed from it."""


def incomplete(step_ns: int | None, stamps: np.ndarray, end: int, period_ns: int) -> str | None:
    """Why the samples ``stamps`` (ns) do not hold the whole response from the step at ``step_ns``
    (ns, None: no schedule received) to ``end`` (ns, exclusive), or None: a sample at or before the
    step (within 1 µs: the schedule's times are seconds) and one within two periods of the end are
    needed. Samples missing inside are counted elsewhere, not judged here."""
    if step_ns is None:
        return "no reference schedule was received"
    if not len(stamps) or stamps[0] > step_ns + 1000:
        first = (stamps[0] - step_ns) * 1e-9 if len(stamps) else math.nan
        return (f"the record begins {first:.3f} s after the step (this process's reader matched the "
                f"plant late), so its first part is missing")
    if stamps[-1] < end - 2 * period_ns:
        return f"the record ends {(end - stamps[-1]) * 1e-9:.3f} s before the end of the response"
    return None


def reader_health(stamps: np.ndarray, efforts: np.ndarray, arrived: dict[int, float],
                  answers: dict[int, tuple[float, float]], start: int, end: int, period: float) -> dict:
    """The loop's health over ``[start, end)`` (ns) as this process saw it, for a plant that keeps
    no statistics of its own: ``rate_hz`` and the stamps' ``samples_missing`` against the grid;
    ``jitter_us`` (``stamp``: |stamp - regular grid|, ``arrival``: |arrival interval - period|);
    ``latency_us``: each command's arrival here after the stamp of the sample it answers (on this
    machine's clock: the plant's stamps are its reading instants; this process's own delay in
    taking the command makes it an upper bound); ``zero_while_commanded``: samples reporting 0 V
    held although the sample two periods before was answered with a voltage (the answer to sample
    k is held from tick k+1, so sample k+2 reports it). ``stamps`` and ``efforts`` (V
    held) are the recorded samples; ``arrived``: stamp -> arrival (s, ``time.monotonic``);
    ``answers``: stamp -> (arrival ns, ``time.time_ns``; volts) of the commands."""
    from fjm_control.offline.driver_contract import grid_deviation_us

    keep = (stamps >= start) & (stamps < end)
    st, eff = stamps[keep], efforts[keep]
    out: dict = {"source": "fjm run's reader (the plant keeps no statistics fjm run can read)",
                 "window_samples": int(len(st))}
    if len(st) < 3:
        return out
    span = (st[-1] - st[0]) * 1e-9
    out["rate_hz"] = float((len(st) - 1) / span) if span > 0 else math.nan
    out["samples_missing"] = max(0, int(round(span / period)) + 1 - len(st))
    rx = np.array([arrived[int(ns)] for ns in st if int(ns) in arrived])
    out["jitter_us"] = {"stamp": percentiles(grid_deviation_us(st, period))}
    if rx.size > 2:
        out["jitter_us"]["arrival"] = percentiles(np.abs(np.diff(rx) - period) * 1e6)
    lat = [answers[int(ns)][0] - int(ns) for ns in st if int(ns) in answers]
    if lat:
        out["latency_us"] = percentiles(np.asarray(lat, dtype=float) * 1e-3)
    out["answered"] = len(lat)
    period_ns = period * 1e9
    zero = 0
    for i in range(len(st) - 2):
        answer = answers.get(int(st[i]))
        on_grid = abs(st[i + 2] - st[i] - 2 * period_ns) < period_ns / 2
        if answer is not None and answer[1] != 0.0 and on_grid and eff[i + 2] == 0.0:
            zero += 1
    out["zero_while_commanded"] = zero
    return out
