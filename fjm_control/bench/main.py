"""``fjm bench``: every measurement of the package, each part on its own (``--only``).

Run as ``python -m fjm_control.bench.main [--quick] [--json]``.

(a) Microseconds per evaluation of the PD-FLC (Table II, normalised universes)
and the nc-FLC (Table III on +-1.2 rad, +-0.015 rad/s, +-447 V) with
:class:`fjm_control.core.fuzzy.Mamdani`, and of skfuzzy's
``ControlSystemSimulation.compute()`` (stock: default options, universes
``np.linspace(lo, hi, n)`` for n = 201, 2001, 20001) on the same rule bases
and the same inputs; the speed ratio and the largest output difference per
size. Inputs where no rule fires (skfuzzy leaves the output out) are counted
and excluded from the difference. skfuzzy's time per call grows with its
result cache (default ``cache=True``, flushed every 1000 runs; ``cache=False``
is slower still), so its figure covers its first ``sk_inputs * sk_repeats``
runs on fresh inputs.

(b) Wall time of ``closed_loop.simulate(scheme, duration=5.0)`` per scheme, best
of the repeats, as simulated seconds per wall second.

``--json`` prints one object; stable keys:

* ``fuzzy.us_per_eval.{pd_flc,nc_flc}``: ours, microseconds per evaluation;
* ``fuzzy.speedup_vs_skfuzzy``: skfuzzy time / ours, PD-FLC, 2001 points;
* ``fuzzy.max_abs_diff``: largest ``|u_ours - u_skfuzzy|``, PD-FLC, 2001 points
  (the PD-FLC output universe is [-1, 1], so this is also normalised);
* ``fuzzy.skfuzzy.<rule base>.<points>``: ``us_per_eval``, ``speedup``,
  ``max_abs_diff`` (output units: 1 for PD-FLC, V for nc-FLC),
  ``max_norm_diff`` (over the output half-width), ``n_inputs``, ``n_no_fire``,
  ``no_fire_mismatch`` (no-fire inputs where ours is not 0.0);
* ``offline.wall_s.<scheme>``, ``offline.realtime_factor_per_scheme.<scheme>``;
* ``offline.realtime_factor``: the slowest scheme, simulated s per wall s;
* ``offline.realtime_factor_all``: the three schemes run back to back.

(c)-(e) The live PD-FLC-FLC graph through ``fjm run`` in real time at 1 kHz, in
each configuration of :data:`VARIANTS` (separate processes or ``composed`` in
one process; SCHED_FIFO by default, normal priority, frozen GC, ...), then separate processes
at 1, 2 and 5 kHz and with 1, 2, 4 extra idle JointState readers. Figures come
from the plant (its loop statistics) and /proc (CPU after the first second):

* ``graph.*`` (separate processes, default settings) and ``composed.*``:
  ``rate_hz``, ``latency_us.{p50,p99,max}`` (sample published -> the command
  answering it received), ``jitter_us.{p50,p99,max}`` (|tick interval - period|),
  ``stale_samples`` (no fresh command while commands flow: 0 V applied; the start-up
  period and the shutdown tail are not counted), ``late_samples``,
  ``cpu_pct.<process>``, ``cpu_pct_total`` (100 = one core), ``cpu_us_per_sample.<process>``
  (CPU time per sample at the rate measured), ``memory_mb`` (``fjm run``'s ``run.memory_mb``),
  ``response``;
* ``variants.<name>.*``: the same for every configuration measured;
* ``scaling.rate.<hz>.*``, ``scaling.idle_readers.<n>.*``: the same;
* ``settings.machine``: CPU model, cores, kernel, Python.

(f) Stalls of the surviving nodes after ``kill -9``, per Fast DDS transport (shared memory,
then UDP on loopback, ``fjm run``'s default), side by side in the same run: PD-FLC-FLC with the ZVDD
shaper at 500 Hz, ``stall_kills`` kills cycling over the non-plant nodes, each restarted; the
rule that says which gaps in the plant's log are stalls is in :mod:`fjm_control.bench.stalls`.

* ``stalls.<transport>.{kills,stalls,longest_ms}``: kills, gaps longer than 50 ms after a
  kill, the longest gap after a kill (ms); ``stalls_ms``, ``loop_stalls`` (of them, the
  plant's own loop), ``after_restart`` (command gaps > 50 ms after a ``pd_flc``/``mixer``
  restart, not counted: the replacement is on the path), ``lead_stalls`` (before the first
  kill), ``resumed_s_max`` (restart -> commands arriving), ``unresumed``, ``latency_us``
  (whole run), ``per_kill``, ``crashed``, ``logs``.

(g) One host against two (network namespaces), and a command-delay sweep
(:mod:`fjm_control.bench.link`): ``link.*``.

(h) Recorded real-time runs of every scheme, judged against the offline one-sample response
(:mod:`fjm_control.bench.loop_targets`): ``recorded.<scheme>.{runs,off,reference}``.

(i) The hop budget: separate processes without and with a recorder, every node tracing its marks
(:mod:`fjm_control.bench.hops`): ``hops.<case>.budget.segments.<segment>.{p50,p99,tail}`` (µs),
``hops.<case>.loop`` (the loop figures of (c)).

(j) This machine's floors, with nothing of the loop's work in them (:mod:`fjm_control.bench.floors`):
``floors.sleeper.jitter_us`` (a bare 1 kHz sleeper at the plant's priority),
``floors.ring_{separate,composed}.{latency_us,sent,returned,over_period}`` (three nodes forwarding bytes
round a ring of topics with the loop's settings), ``floors.{sleeper,ring_separate}_busy`` (the same
beside two busy loops), run right after (c)-(e).

Then issue 10's targets beside what the run measured (:data:`fjm_control.bench.loop_targets.TARGETS`).
The live configurations with a recorder (``*_bag``) add ``bag`` (``fjm run``'s bag summary);
``separate_bag_busy`` runs beside two ``yes > /dev/null`` at normal priority.
(k) One scheme's step response against ``plant_sim``, ``fjm_driver`` and the independent driver of
the test suite, each run's figures against its bag's (:mod:`fjm_control.bench.drivers`):
``drivers.plants.<plant>[].{metrics,report_equal,latency_p99_us,zero_while_commanded}``.

(l) The graph's memory with real time on (memory locked as touched, and all of it) and off,
beside its loop figures (:mod:`fjm_control.bench.memory`):
``memory.cases.<touched|all|normal>[]`` (each run's figures of (c), with ``memory_mb``).

(m) The loop with the live view served to a client reading every channel, beside the same run
without it (:mod:`fjm_control.bench.live_view`): ``live_view.cases.<without|with>[]`` (each run's
figures of (c); with the view, ``client``: the messages it received per channel and their span).

``--only PART,...`` runs some parts: ``core`` (a, b), ``graph`` (c-e), ``stalls``, ``link``,
``recorded``, ``drivers``, ``hops``, ``floors``, ``memory``, ``live``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
import warnings
from typing import Callable
from dataclasses import dataclass

import numpy as np

from fjm_control.core import schemes
from fjm_control.offline.closed_loop import simulate
from fjm_control.core.topics import CMD_PREFIX, JOINT_STATES, VOLTAGE_CMD
from fjm_control.core.fuzzy import Mamdani, RuleBase
from fjm_control.core.rulebases import nc_flc_rulebase, pd_flc_rulebase
from fjm_control.bench.loop_targets import (GRAPH_SCHEME, RECORDED_S, bench_recorded, recorded_table,
                                            targets_table)
from fjm_control.bench.floors import CASES as FLOOR_CASES, PERIOD_S as FLOOR_PERIOD_S
from fjm_control.bench.floors import bench_floors, busy_loops, floors_table
from fjm_control.bench.drivers import DRIVERS_S, bench_drivers, drivers_table, plants as driver_plants
from fjm_control.bench.memory import CASES as MEMORY_CASES, MEMORY_S, bench_memory, memory_table
from fjm_control.bench.live_view import CASES as LIVE_VIEW_CASES, LIVE_S, bench_live_view, live_view_table
from fjm_control.bench.hops import bench_hops, hops_table
from fjm_control.tools.progress import bar
from fjm_control.bench.stalls import bench_stalls, planned_s as stalls_planned_s, stall_table

SCHEMES = schemes.PAPER

SIZES = (201, 2001, 20001)
NC_RANGES = (1.2, 0.015, 447.0)
DURATION_S = 5.0


@dataclass(frozen=True)
class Settings:
    """Repeat counts: inputs per timed block, blocks, and closed-loop repeats."""

    ours_inputs: int
    ours_repeats: int
    sk_inputs: int
    sk_repeats: int
    offline_repeats: int
    graph_s: float
    scale_s: float
    variants: tuple[str, ...]
    stall_kills: int
    link_s: float = 10.0
    link_delays_ms: tuple[float, ...] = (0.0, 2.0, 4.0, 6.0, 8.0)
    recorded_runs: int = 20
    driver_runs: int = 10
    memory_runs: int = 5
    memory_s: float = MEMORY_S
    live_view_runs: int = 5
    live_view_s: float = LIVE_S
    hops_s: float = 30.0
    floors_s: float = 30.0


FULL = Settings(ours_inputs=2000, ours_repeats=7, sk_inputs=100, sk_repeats=3, offline_repeats=3,
                graph_s=60.0, scale_s=10.0, variants=("separate", "separate_normal", "separate_bag",
                                                      "separate_bag_normal", "separate_bag_gc_freeze",
                                                      "separate_bag_busy", "separate_bag_busy_normal",
                                                      "separate_aligned", "separate_shm",
                                                      "separate_best_effort", "separate_bag_best_effort",
                                                      "separate_timer_clock", "separate_bag_timer_clock",
                                                      "separate_ten_deep", "separate_bag_ten_deep",
                                                      "separate_pinned", "composed", "composed_normal",
                                                      "composed_bag", "composed_bag_normal", "composed_sync",
                                                      "composed_bag_sync", "separate_cpu_latency",
                                                      "separate_bag_cpu_latency", "separate_bag_busy_cpu_latency",
                                                      "composed_cpu_latency", "composed_bag_cpu_latency"),
                stall_kills=20)
QUICK = Settings(ours_inputs=500, ours_repeats=3, sk_inputs=15, sk_repeats=2, offline_repeats=2,
                 graph_s=3.0, scale_s=2.0, variants=("separate", "separate_bag", "composed"), stall_kills=4,
                 link_s=2.0, link_delays_ms=(4.0,), recorded_runs=1, driver_runs=1, memory_runs=1, memory_s=3.0, hops_s=3.0,
                 floors_s=3.0, live_view_runs=1, live_view_s=3.0)

PARTS = ("core", "graph", "floors", "stalls", "link", "recorded", "drivers", "memory", "live", "hops")
"""What ``--only`` selects: (a)-(b), (c)-(e), (j), (f), (g), (h), (k), (l), (m), (i), in the order they run."""
HOP_CASES: dict[str, dict] = {"separate": {}, "separate_bag": {"bag": True}, "composed": {"composed": True},
                              "composed_bag": {"composed": True, "bag": True}}
"""Part (i)'s traced runs (:func:`_live` settings): the two targets' configurations, with and
without the recorder, whose deliveries show in the publish calls."""
LOOP_READERS = (("plant_sim", (VOLTAGE_CMD,)), ("pd_flc", (JOINT_STATES,)), ("nc_flc", (JOINT_STATES,)),
                ("mixer", (CMD_PREFIX + "pd_flc", CMD_PREFIX + "nc_flc")))
"""The loop's readers of the bench's scheme: (node, topics)."""


def _reader_qos(key: str, value) -> dict[str, dict]:
    return {node: {f"qos_overrides.{topic}.subscription.{key}": value for topic in topics}
            for node, topics in LOOP_READERS}


BEST_EFFORT = _reader_qos("reliability", "best_effort")
"""The loop's readers best-effort (:data:`fjm_control.ros.qos.LOOP_OVERRIDES`), the writers reliable."""
TEN_DEEP = _reader_qos("depth", 10)
"""The loop's readers ten samples deep, as they were before they kept the newest only
(``LOOP_READER_QOS``): a reader that fell behind takes the oldest of its backlog."""
VARIANTS: dict[str, dict] = {
    "separate": {},
    "separate_normal": {"realtime": False},
    "separate_bag": {"bag": True},
    "separate_bag_normal": {"bag": True, "realtime": False},
    "separate_gc_freeze": {"gc_mode": "freeze"},
    "separate_bag_gc_freeze": {"bag": True, "gc_mode": "freeze"},
    "separate_bag_busy": {"bag": True, "busy": 2},
    "separate_bag_busy_normal": {"bag": True, "busy": 2, "realtime": False},
    "separate_bag_busy_shm": {"bag": True, "busy": 2, "transport": "shm"},
    "separate_bag_niced_normal": {"bag": True, "recorder_niceness": 10, "realtime": False},
    "separate_timer_clock": {"params": {"plant_sim": {"sample_clock": "timer"}}},
    "separate_bag_timer_clock": {"bag": True, "params": {"plant_sim": {"sample_clock": "timer"}}},
    "separate_aligned": {"params": {"mixer": {"policy": "aligned"}}},
    "separate_pinned": {"pin": True},
    "separate_shm": {"transport": "shm"},
    "separate_best_effort": {"params": BEST_EFFORT},
    "separate_bag_best_effort": {"bag": True, "params": BEST_EFFORT},
    "separate_ten_deep": {"params": TEN_DEEP},
    "separate_bag_ten_deep": {"bag": True, "params": TEN_DEEP},
    "composed": {"composed": True},
    "composed_normal": {"composed": True, "realtime": False},
    "composed_bag": {"composed": True, "bag": True},
    "composed_bag_normal": {"composed": True, "bag": True, "realtime": False},
    "composed_sync": {"composed": True, "publication": "synchronous"},
    "composed_bag_sync": {"composed": True, "bag": True, "publication": "synchronous"},
    "separate_cpu_latency": {"cpu_latency": True},
    "separate_bag_cpu_latency": {"bag": True, "cpu_latency": True},
    "separate_bag_busy_cpu_latency": {"bag": True, "busy": 2, "cpu_latency": True},
    "composed_cpu_latency": {"composed": True, "cpu_latency": True},
    "composed_bag_cpu_latency": {"composed": True, "bag": True, "cpu_latency": True},
}
"""Live-graph configurations measured side by side (:class:`fjm_control.deploy.spec.RunSpec` fields).
Each runs with ``fjm run``'s defaults but for its fields (SCHED_FIFO where permitted);
``*_normal`` is the same at normal priority (``--no-realtime``); ``composed*_sync`` publishes
synchronously (``--publication synchronous``); ``*_cpu_latency`` holds
a 0 µs CPU latency request in every node, so idle CPUs poll (``--cpu-latency``)."""
RATES_HZ = (1000.0, 2000.0, 5000.0)
IDLE_READERS = (1, 2, 4)
IDLE_READER = "fjm_control.bench.idle_reader"
"""The module of a process that only subscribes to the joint states (the cost of extra readers)."""


def rule_bases() -> dict[str, RuleBase]:
    return {"pd_flc": pd_flc_rulebase(), "nc_flc": nc_flc_rulebase(*NC_RANGES)}


def random_inputs(rb: RuleBase, n: int, seed: int) -> list[tuple[float, float]]:
    """``n`` inputs uniform over the input universes."""
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(v.lo, v.hi, n) for v in rb.inputs]
    return [tuple(float(c[i]) for c in cols) for i in range(n)]


def skfuzzy_simulation(rb: RuleBase, n: int, *, exact_antecedents: bool = False,
                       system_cls=None, **sim_kwargs):
    """skfuzzy ControlSystemSimulation of ``rb`` on ``n``-point linspace universes.

    ``exact_antecedents`` adds the membership breakpoints to the input grids
    (skfuzzy interpolates input memberships on its grid); ``system_cls``
    replaces ``ControlSystem``; other keywords go to the simulation.
    """
    import skfuzzy as fuzz
    from skfuzzy import control as ctrl

    ants = []
    for var in rb.inputs:
        universe = np.linspace(var.lo, var.hi, n)
        if exact_antecedents:
            universe = np.union1d(universe, [var.lo, var.hi, *(p for _, mf in var.terms for p in mf.points)])
        ant = ctrl.Antecedent(universe, var.name)
        for term, mf in var.terms:
            ant[term] = fuzz.trapmf(ant.universe, list(mf.points))
        ants.append(ant)
    cons = ctrl.Consequent(np.linspace(rb.output.lo, rb.output.hi, n), rb.output.name)
    for term, mf in rb.output.terms:
        cons[term] = fuzz.trapmf(cons.universe, list(mf.points))
    rules = []
    for k, rule in enumerate(rb.rules):
        antecedent = ants[0][rule.antecedents[0]]
        for ant, term in zip(ants[1:], rule.antecedents[1:]):
            antecedent = antecedent & ant[term]
        rules.append(ctrl.Rule(antecedent, cons[rule.consequent], label=f"rule{k + 1}"))
    system = (system_cls if system_cls is not None else ctrl.ControlSystem)(rules)
    return ctrl.ControlSystemSimulation(system, **sim_kwargs)


def _time_ours(eng: Mamdani, blocks: list[list[tuple[float, float]]]) -> float:
    """Median over blocks of microseconds per evaluation."""
    for x in blocks[0][:200]:
        eng(*x)
    per = []
    for block in blocks:
        t0 = time.perf_counter()
        for a, b in block:
            eng(a, b)
        per.append((time.perf_counter() - t0) / len(block) * 1e6)
    return statistics.median(per)


def _time_skfuzzy(sim, rb: RuleBase, blocks, warmup) -> tuple[float, list[float | None]]:
    """Median over blocks of microseconds per ``compute()`` and the outputs (None: no rule fired)."""
    names = [v.name for v in rb.inputs]
    out_name = rb.output.name
    for x in warmup:
        for name, v in zip(names, x):
            sim.input[name] = v
        sim.compute()
    per = []
    outputs: list[float | None] = []
    for block in blocks:
        ys = []
        t0 = time.perf_counter()
        for x in block:
            for name, v in zip(names, x):
                sim.input[name] = v
            sim.compute()
            ys.append(sim.output.get(out_name))
        per.append((time.perf_counter() - t0) / len(block) * 1e6)
        outputs.extend(None if y is None else float(y) for y in ys)
    return statistics.median(per), outputs


def bench_fuzzy(cfg: Settings) -> dict:
    """Part (a): ours vs skfuzzy per rule base and universe size."""
    result: dict = {"us_per_eval": {}, "skfuzzy": {}}
    for idx, (name, rb) in enumerate(rule_bases().items()):
        eng = Mamdani(rb)
        ours_blocks = [random_inputs(rb, cfg.ours_inputs, 100 * idx + r) for r in range(cfg.ours_repeats)]
        result["us_per_eval"][name] = _time_ours(eng, ours_blocks)
        result["skfuzzy"][name] = {}
        sk_blocks = [random_inputs(rb, cfg.sk_inputs, 1000 + 100 * idx + r) for r in range(cfg.sk_repeats)]
        flat = [x for block in sk_blocks for x in block]
        warmup = random_inputs(rb, 3, 9999)
        ours_on_sk = _time_ours(eng, sk_blocks)
        ours_y = [eng(*x) for x in flat]
        half = rb.output.hi
        for n in SIZES:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                sim = skfuzzy_simulation(rb, n)
                us_sk, sk_y = _time_skfuzzy(sim, rb, sk_blocks, warmup)
            fired = [(a, b) for a, b in zip(ours_y, sk_y) if b is not None]
            diff = max((abs(a - b) for a, b in fired), default=0.0)
            no_fire = [a for a, b in zip(ours_y, sk_y) if b is None]
            result["skfuzzy"][name][str(n)] = {
                "us_per_eval": us_sk,
                "us_per_eval_ours": ours_on_sk,
                "speedup": us_sk / ours_on_sk,
                "max_abs_diff": diff,
                "max_norm_diff": diff / half,
                "n_inputs": len(flat),
                "n_no_fire": len(no_fire),
                "no_fire_mismatch": sum(a != 0.0 for a in no_fire),
            }
    ref = result["skfuzzy"]["pd_flc"]["2001"]
    result["speedup_vs_skfuzzy"] = ref["speedup"]
    result["max_abs_diff"] = ref["max_abs_diff"]
    return result


def bench_offline(cfg: Settings) -> dict:
    """Part (b): best-of-repeats wall time of a 5 s closed-loop run per scheme."""
    for scheme in SCHEMES:
        simulate(scheme, duration=0.2)
    wall = {}
    for scheme in SCHEMES:
        times = []
        for _ in range(cfg.offline_repeats):
            t0 = time.perf_counter()
            simulate(scheme, duration=DURATION_S)
            times.append(time.perf_counter() - t0)
        wall[scheme] = min(times)
    rtf = {s: DURATION_S / w for s, w in wall.items()}
    return {
        "duration_s": DURATION_S,
        "wall_s": wall,
        "realtime_factor_per_scheme": rtf,
        "realtime_factor": min(rtf.values()),
        "realtime_factor_all": len(SCHEMES) * DURATION_S / sum(wall.values()),
    }


def graph_figures(result: dict) -> dict:
    """The loop figures of one ``fjm run`` result (plant statistics, CPU per process)."""
    r = result["run"]
    p = r.get("plant", {})
    cpu = {n: v for n, v in r.get("cpu_pct", {}).items() if not n.startswith("idle_reader")}
    return {
        "rate_hz": p.get("rate_hz"), "samples": p.get("samples"),
        "latency_us": p.get("latency_us"), "jitter_us": p.get("jitter_us"),
        "stale_samples": p.get("stale_in_control"), "late_samples": p.get("late"),
        "watchdog_zero_total": p.get("watchdog_zero"),
        "cpu_pct": cpu, "cpu_pct_total": sum(cpu.values()) if cpu else None,
        "cpu_us_per_sample": ({n: v * 1e4 / p["rate_hz"] for n, v in cpu.items()} if p.get("rate_hz") else {}),
        "response": result["schemes"][GRAPH_SCHEME],
        "memory_mb": r.get("memory_mb"), "lock_memory": r.get("realtime", {}).get("lock_memory"),
        **({"bag": r["bag"]} if "bag" in r else {}),
        **({"mixer": r["mixer"]} if "mixer" in r else {}),
        **({"live": r["live"]} if "live" in r else {}),
    }


def _live(duration: float, params: dict[str, dict] | None = None, bag: bool = False, busy: int = 0,
          idle_readers: int = 0, **kw) -> dict:
    """One ``fjm run`` of the bench's scheme: ``params`` per node over the scheme's file, ``bag``
    records, ``busy`` busy loops beside, ``idle_readers`` processes beside that only subscribe to
    the joint states, the rest :class:`~fjm_control.deploy.spec.RunSpec` fields.
    A run too short for metrics (``ShortRun``) gives the plant's figures, no response, and its
    reason under ``short``; its logs are kept (any failure's are), the others' removed."""
    import pathlib

    from fjm_control.deploy.logdirs import scratch
    from fjm_control.deploy.spec import RunSpec
    from fjm_control.deploy.results import ShortRun
    from fjm_control.deploy.session import run as run_graph

    try:
        with scratch("bench") as tmp:
            kw["out"] = tmp / "run"
            if params:
                f = pathlib.Path(tmp) / "overrides.yaml"
                f.write_text("".join(f"{node}:\n  ros__parameters:\n"
                                     + "".join(f"    {k}: {v}\n" for k, v in ps.items())
                                     for node, ps in params.items()))
                kw["extra_params"] = (f,)
            if bag:
                kw["bag"] = pathlib.Path(tmp) / "bag"
            with busy_loops(busy):
                readers = {f"idle_reader_{i}": ([sys.executable, "-m", IDLE_READER], "idle_reader")
                           for i in range(idle_readers)}
                return graph_figures(run_graph(RunSpec(GRAPH_SCHEME, duration, **kw), log=lambda s: None,
                                               beside=readers))
    except ShortRun as short:
        return graph_figures({"run": {"plant": short.plant or {}}, "schemes": {GRAPH_SCHEME: {}}}) | {
            "short": str(short)}


def bench_graph(cfg: Settings, step: Callable[[float], object] = lambda s: None) -> dict:
    """Parts (c)-(d): the PD-FLC-FLC graph in real time at 1 kHz in each configuration;
    ``step(seconds)`` after each run with the run's planned seconds."""
    out = {}
    for name in cfg.variants:
        out[name] = _live(cfg.graph_s, **VARIANTS[name])
        step(cfg.graph_s + LIVE_OVERHEAD_S)
    return out


def bench_scaling(cfg: Settings, step: Callable[[float], object] = lambda s: None) -> dict:
    """Part (e): separate processes at 1, 2 and 5 kHz, and at 1 kHz with idle extra readers."""
    rate, readers = {}, {}
    for r in RATES_HZ:
        rate[f"{r:g}"] = _live(cfg.scale_s, rate_hz=r)
        step(cfg.scale_s + LIVE_OVERHEAD_S)
    for n in IDLE_READERS:
        readers[str(n)] = _live(cfg.scale_s, idle_readers=n)
        step(cfg.scale_s + LIVE_OVERHEAD_S)
    return {"rate": rate, "idle_readers": readers}


LIVE_OVERHEAD_S = 10.0
"""s a live run takes beyond its response: start-up, discovery, the lead before the step, stop."""
DRIVER_OVERHEAD_S = 8.0
"""s a run of part (k) takes beyond its response: start-up, the 1.5 s lead, stop, the bag read."""


def _pcts(d: dict | None) -> str:
    if not d:
        return f"{'-':>7} {'-':>7} {'-':>7}"
    return f"{d['p50']:>7.0f} {d['p99']:>7.0f} {d['max']:>7.0f}"


def graph_table(rows: dict[str, dict], label: str) -> list[str]:
    lines = [f"  {label:<28} {'rate Hz':>8} {'lat p50':>7} {'p99':>7} {'max':>7} {'jit p50':>7} {'p99':>7} "
             f"{'max':>7} {'stale':>6} {'late %':>7} {'CPU %':>6}"]
    for name, g in rows.items():
        late = 100.0 * g["late_samples"] / g["samples"] if g.get("samples") else float("nan")
        lines.append(f"  {name:<28} {g['rate_hz'] or float('nan'):>8.1f} {_pcts(g['latency_us'])} "
                     f"{_pcts(g['jitter_us'])} {g['stale_samples'] if g['stale_samples'] is not None else '-':>6} "
                     f"{late:>7.1f} {g['cpu_pct_total'] or float('nan'):>6.0f}")
    return lines


def mixer_counts(mixer: dict | None) -> str:
    """``; nc_flc on time a %, held b %, missed c %`` for each input but the primary (the
    mixer's counts, :meth:`fjm_control.core.mixer.Mixer.counts`)."""
    if not mixer or "inputs" not in mixer:
        return ""
    out = []
    for name, c in list(mixer["inputs"].items())[1:]:
        n = sum(c.values())
        if n:
            out.append(f"{name} on time {100.0 * c['on_time'] / n:.1f} %, held {100.0 * c['held'] / n:.1f} %, "
                       f"missed {100.0 * c['missed'] / n:.1f} %")
    return "".join(f"; {x}" for x in out)


def report(res: dict) -> str:
    """Human-readable tables of a :func:`run` result."""
    lines: list[str] = []
    if "fuzzy" in res:
        fz = res["fuzzy"]
        lines += ["Fuzzy inference: fjm_control.core.fuzzy.Mamdani vs skfuzzy ControlSystemSimulation.compute()",
                  f"  ours: PD-FLC {fz['us_per_eval']['pd_flc']:.1f} us/eval, "
                  f"nc-FLC {fz['us_per_eval']['nc_flc']:.1f} us/eval (median, {res['settings']['ours_inputs']} inputs"
                  f" x {res['settings']['ours_repeats']} blocks)",
                  "",
                  f"  {'rule base':<9} {'points':>6} {'ours us':>9} {'skfuzzy us':>11} {'speedup':>9} "
                  f"{'max |du|':>11} {'max |du|/L':>11} {'no-fire':>8}"]
        for name, sizes in fz["skfuzzy"].items():
            unit = "" if name == "pd_flc" else " V"
            for n, r in sizes.items():
                lines.append(
                    f"  {name:<9} {n:>6} {r['us_per_eval_ours']:>9.1f} {r['us_per_eval']:>11.0f} "
                    f"{r['speedup']:>8.0f}x {r['max_abs_diff']:>9.2e}{unit:<2} {r['max_norm_diff']:>11.2e} "
                    f"{r['n_no_fire']:>4}/{r['n_inputs']:<3}"
                    + ("" if r["no_fire_mismatch"] == 0 else f"  MISMATCH {r['no_fire_mismatch']}"))
        lines += [f"  speedup_vs_skfuzzy (PD-FLC, 2001 points): {fz['speedup_vs_skfuzzy']:.0f}x; "
                  f"max_abs_diff: {fz['max_abs_diff']:.2e}",
                  "",
                  f"Offline closed loop: simulate(scheme, duration={DURATION_S:g}) best of "
                  f"{res['settings']['offline_repeats']}",
                  f"  {'scheme':<11} {'wall s':>8} {'sim s / wall s':>15}"]
        off = res["offline"]
        for s in SCHEMES:
            lines.append(f"  {s:<11} {off['wall_s'][s]:>8.3f} {off['realtime_factor_per_scheme'][s]:>15.1f}")
        lines.append(f"  {'all three':<11} {sum(off['wall_s'].values()):>8.3f} {off['realtime_factor_all']:>15.1f}")
        lines.append(f"  realtime_factor (slowest scheme): {off['realtime_factor']:.1f}")
    if "variants" in res:
        s = res["settings"]
        lines += ["", f"Live graph, {GRAPH_SCHEME}, real time, {s['graph_s']:g} s after the step "
                      "(latency: sample published -> its command received by the plant; jitter: |tick "
                      "interval - period|; us; stale: samples with no fresh command, 0 V)"]
        lines += graph_table(res["variants"], "configuration")
        for name, g in res["variants"].items():
            per = ", ".join(f"{n} {v:.0f} ({g.get('cpu_us_per_sample', {}).get(n, math.nan):.0f} us)"
                            for n, v in g["cpu_pct"].items())
            lines.append(f"    {name}: CPU % per process (per sample): {per}{mixer_counts(g.get('mixer'))}")
        sc = res["scaling"]
        lines += ["", f"Scaling, separate processes, {s['scale_s']:g} s each"]
        lines += graph_table({f"{k} Hz": v for k, v in sc["rate"].items()}, "sample rate")
        lines += graph_table({f"+{k} idle reader(s)": v for k, v in sc["idle_readers"].items()}, "1 kHz with")
    if "stalls" in res:
        k = res["settings"]["stall_kills"]
        lines += ["", f"Stalls after kill -9, per transport, the same run: {k} kills each of the non-plant nodes "
                      "in turn, restarted (gaps in the plant's log: no command arrived or no tick, logged from 20 ms; "
                      "longest in ms; lead: before the first kill; after restart: pd_flc/mixer replacement on "
                      "the path, not counted; resumed: restart -> commands arriving, s; latency max over the "
                      "whole run)"]
        lines += stall_table(res["stalls"])
    if "link" in res:
        from fjm_control.bench.link import link_table

        lines += ["", *link_table(res["link"])]
    if "recorded" in res:
        lines += ["", *recorded_table(res["recorded"])]
    if "drivers" in res:
        lines += ["", *drivers_table(res["drivers"])]
    if "memory" in res:
        lines += ["", *memory_table(res["memory"])]
    if "live_view" in res:
        lines += ["", *live_view_table(res["live_view"])]
    if "hops" in res:
        lines += ["", *hops_table(res["hops"])]
    if "floors" in res:
        lines += ["", *floors_table(res["floors"])]
    if "variants" in res or "recorded" in res or "floors" in res:
        lines += ["", *targets_table(res)]
    return "\n".join(lines).lstrip("\n")


def run(quick: bool = False, live: bool = True, show_progress: bool = False,
        only: frozenset[str] | None = None) -> dict:
    """The parts in ``only`` (:data:`PARTS`; every part if None; ``live=False``: only ``core``);
    the returned dict is what ``--json`` prints. ``show_progress``: a bar on a terminal, in
    planned seconds."""
    parts = frozenset(PARTS) if only is None else frozenset(only)
    unknown = parts - set(PARTS)
    if unknown:
        raise ValueError(f"unknown bench part(s) {', '.join(sorted(unknown))}; known: {', '.join(PARTS)}")
    if not live:
        if only is not None and parts - {"core"}:
            raise ValueError("the graph, floors, stalls, link, recorded, drivers, memory, live and hops parts are live: they "
                             "need live")
        parts = frozenset({"core"})
    cfg = QUICK if quick else FULL
    t0 = time.perf_counter()
    offline_s = OFFLINE_PARTS_S * (0.3 if quick else 1.0) if "core" in parts else 0.0
    planned = offline_s
    if "graph" in parts:
        planned += len(cfg.variants) * (cfg.graph_s + LIVE_OVERHEAD_S)
        planned += (len(RATES_HZ) + len(IDLE_READERS)) * (cfg.scale_s + LIVE_OVERHEAD_S)
    if "stalls" in parts:
        planned += stalls_planned_s(cfg.stall_kills)
    if "link" in parts:
        planned += (2 + len(cfg.link_delays_ms)) * (cfg.link_s + LIVE_OVERHEAD_S)
    if "recorded" in parts:
        planned += len(SCHEMES) * cfg.recorded_runs * (RECORDED_S + LIVE_OVERHEAD_S)
    if "drivers" in parts:
        planned += len(driver_plants()) * cfg.driver_runs * (DRIVERS_S + DRIVER_OVERHEAD_S)
    if "memory" in parts:
        planned += len(MEMORY_CASES) * cfg.memory_runs * (cfg.memory_s + LIVE_OVERHEAD_S)
    if "live" in parts:
        planned += len(LIVE_VIEW_CASES) * cfg.live_view_runs * (cfg.live_view_s + LIVE_OVERHEAD_S)
    if "hops" in parts:
        planned += len(HOP_CASES) * (cfg.hops_s + LIVE_OVERHEAD_S)
    if "floors" in parts:
        planned += len(FLOOR_CASES) * (cfg.floors_s + LIVE_OVERHEAD_S)
    with bar(round(planned), "fjm bench", enabled=show_progress, unit="s") as progress:
        res = {"settings": {**cfg.__dict__, "quick": quick, "sizes": list(SIZES), "parts": sorted(parts),
                            "machine": machine()}}
        if "core" in parts:
            res["fuzzy"] = bench_fuzzy(cfg)
            res["offline"] = bench_offline(cfg)
            progress.update(round(offline_s))
        if "graph" in parts:
            res["variants"] = bench_graph(cfg, progress.update)
            res["graph"] = res["variants"]["separate"]
            res["composed"] = res["variants"]["composed"]
            res["scaling"] = bench_scaling(cfg, progress.update)
        if "floors" in parts:
            res["floors"] = bench_floors(cfg.floors_s, lambda: progress.update(cfg.floors_s + LIVE_OVERHEAD_S))
        if "stalls" in parts:
            res["stalls"] = bench_stalls(cfg.stall_kills, progress.update)
        if "link" in parts:
            res["link"] = bench_link_part(cfg, progress.update)
        if "recorded" in parts:
            res["recorded"] = bench_recorded(cfg.recorded_runs, RECORDED_S,
                                             lambda: progress.update(RECORDED_S + LIVE_OVERHEAD_S))
        if "drivers" in parts:
            res["drivers"] = bench_drivers(cfg.driver_runs, DRIVERS_S,
                                           lambda: progress.update(DRIVERS_S + DRIVER_OVERHEAD_S))
        if "memory" in parts:
            res["memory"] = bench_memory(cfg.memory_runs, cfg.memory_s, _live,
                                         lambda: progress.update(cfg.memory_s + LIVE_OVERHEAD_S))
        if "live" in parts:
            res["live_view"] = bench_live_view(cfg.live_view_runs, cfg.live_view_s, _live,
                                               lambda: progress.update(cfg.live_view_s + LIVE_OVERHEAD_S))
        if "hops" in parts:
            res["hops"] = bench_hops(cfg.hops_s, HOP_CASES, _live,
                                     lambda: progress.update(cfg.hops_s + LIVE_OVERHEAD_S))
    res["settings"]["wall_s_total"] = time.perf_counter() - t0
    return res


def bench_link_part(cfg: Settings, step: Callable[[float], object] = lambda s: None) -> dict:
    """Part (g): the graph across two hosts (:mod:`fjm_control.bench.link`)."""
    from fjm_control.bench.link import bench_link

    return bench_link(GRAPH_SCHEME, cfg.link_s, cfg.link_delays_ms, step=lambda: step(cfg.link_s + LIVE_OVERHEAD_S))


OFFLINE_PARTS_S = 60.0
"""s the fuzzy-engine and offline parts take in a full run (about a third in ``--quick``)."""


def machine() -> dict:
    """CPU model, core count, kernel and Python of this machine."""
    import os
    import platform

    model = ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cores": os.cpu_count(), "kernel": platform.release(),
            "python": platform.python_version()}


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"a whole number >= 1; got {text!r}")
    return v


def _run_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not 0.5 <= v <= 3600.0:
        raise argparse.ArgumentTypeError(f"seconds between 0.5 and 3600; got {text!r}")
    return v


def _parts(text: str) -> frozenset[str]:
    parts = frozenset(p.strip() for p in text.split(",") if p.strip())
    unknown = parts - set(PARTS)
    if not parts or unknown:
        raise argparse.ArgumentTypeError(f"parts are {', '.join(PARTS)}; got {text!r}")
    return parts


def _variant_names(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in VARIANTS and n not in FLOOR_CASES]
    if len(names) < 1 or unknown or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"a comma-separated list of distinct configurations among "
                                         f"{', '.join(VARIANTS)} or floors among {', '.join(FLOOR_CASES)}; "
                                         f"got {text!r}")
    return names


def side_by_side(names: tuple[str, ...], rounds: int, seconds: float) -> dict[str, list[dict]]:
    """Live configurations or floors (part (j)'s cases) ``names`` interleaved: each round runs
    every one for ``seconds`` s."""
    out: dict[str, list[dict]] = {n: [] for n in names}
    for _ in range(rounds):
        for n in names:
            if n in FLOOR_CASES:
                measure, busy = FLOOR_CASES[n]
                with busy_loops(busy):
                    out[n].append({**measure(seconds), "busy_loops": busy})
            else:
                out[n].append(_live(seconds, **VARIANTS[n]))
    return out


def side_by_side_table(rows: dict[str, list[dict]], seconds: float) -> list[str]:
    """One line per configuration and round: latency and jitter p99 (us), rate, stale and late
    samples, overshoot; then one per floor and round."""
    floors = {n: runs for n, runs in rows.items() if n in FLOOR_CASES}
    if len(floors) == len(rows):
        return _floor_rounds(floors, seconds)
    lines = [f"Side by side, {GRAPH_SCHEME}, real time, {seconds:g} s per run, rounds interleaved "
             f"(latency us; jitter: |tick interval - period| us; stale and late of the samples)",
             f"  {'configuration':<28} {'round':>5} {'lat p50':>7} {'p99':>7} {'max':>7} {'jit p99':>7} "
             f"{'rate Hz':>8} "
             f"{'stale':>6} {'late':>6} {'samples':>7} {'oversh %':>8} {'bag lost':>8}"]
    for name, runs in rows.items():
        if name in floors:
            continue
        for k, g in enumerate(runs, 1):
            bag = (g.get("bag") or {}).get("joint_states_missing")
            over = (g.get("response") or {}).get("overshoot_pct")
            jit = (g.get("jitter_us") or {}).get("p99", float("nan"))
            lines.append(f"  {name:<28} {k:>5} {_pcts(g['latency_us'])} {jit:>7.0f} "
                         f"{g['rate_hz'] or float('nan'):>8.1f} "
                         f"{_int(g['stale_samples']):>6} {_int(g['late_samples']):>6} {_int(g['samples']):>7} "
                         f"{over if over is not None else float('nan'):>8.1f} {_int(bag):>8}")
            if g.get("short"):
                lines.append(f"  {'':<28} {'':>5} {g['short']}")
    return lines + _floor_rounds(floors, seconds)


def _floor_rounds(floors: dict[str, list[dict]], seconds: float) -> list[str]:
    """One line per floor case and round (none without floors)."""
    if not floors:
        return []
    lines = [f"Floors in the same rounds (part (j)'s cases, {seconds:g} s each; sleeper: jitter, "
             "ring: latency; us)",
             f"  {'case':<28} {'round':>5} {'p50':>7} {'p99':>7} {'max':>7}  counts"]
    for name, runs in floors.items():
        for k, r in enumerate(runs, 1):
            p = r.get("jitter_us") if "ticks" in r else r.get("latency_us")
            over = f"{_int(r.get('over_period'))} over {FLOOR_PERIOD_S * 1e3:g} ms"
            counts = f"{r['ticks']} ticks" if "ticks" in r else f"{r['returned']}/{r['sent']} returned, {over}"
            lines.append(f"  {name:<28} {k:>5} {_pcts(p)}  {counts}")
    return lines


def _int(v) -> str:
    return "-" if v is None else str(v)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fjm_control.bench.main", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="shortened runs for CI (about 3.5 min; the stall part 4 kills per transport); "
                             "no pass/fail on timing")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--no-graph", action="store_true", help="skip the live ROS graph parts")
    parser.add_argument("--only", type=_parts, default=None, metavar="PART[,PART]",
                        help=f"only these parts: {', '.join(PARTS)} (core: fuzzy engine and offline loop; "
                             "graph: live configurations and scaling; stalls: kill -9 per transport; link: "
                             "two hosts, root; recorded: recorded runs of every scheme; drivers: one scheme against "
                             "plant_sim, fjm_driver and the independent driver; memory: the graph's memory with real "
                             "time on and off; hops: the hop budget; "
                             "floors: the machine's latency and jitter floors)")
    parser.add_argument("--stalls-only", action="store_true",
                        help="= --only stalls (about 4.5 min, --quick 1.5 min)")
    parser.add_argument("--link-only", action="store_true",
                        help="= --only link (one host against across a link, and a delay sweep; root)")
    parser.add_argument("--side-by-side", type=_variant_names, default=None, metavar="CONF[,CONF]",
                        help="only these live configurations, interleaved round by round (a decision's "
                             f"measurement): {', '.join(VARIANTS)}; also the floors: {', '.join(FLOOR_CASES)}")
    parser.add_argument("--rounds", type=_positive_int, default=3, help="--side-by-side rounds (3)")
    parser.add_argument("--seconds", type=_run_seconds, default=20.0,
                        help="--side-by-side seconds after the step per run (20)")
    args = parser.parse_args(argv)
    if args.side_by_side is not None:
        if args.only is not None or args.stalls_only or args.link_only or args.no_graph or args.quick:
            parser.error("--side-by-side runs live configurations alone: no --only, --stalls-only, "
                         "--link-only, --no-graph or --quick")
        res = side_by_side(args.side_by_side, args.rounds, args.seconds)
        _print(res, args.json, lambda: "\n".join(side_by_side_table(res, args.seconds)))
        return 0
    chosen = [p for p, flag in (("stalls", args.stalls_only), ("link", args.link_only)) if flag]
    if args.only is not None and chosen:
        parser.error("--only and --stalls-only/--link-only: choose one")
    if len(chosen) > 1:
        parser.error("choose one of --stalls-only and --link-only (or --only stalls,link)")
    only = args.only if args.only is not None else frozenset(chosen) if chosen else None
    if only is not None and args.no_graph and only - {"core"}:
        parser.error(f"{', '.join(sorted(only - {'core'}))}: live ROS graph parts, not with --no-graph")
    res = run(quick=args.quick, live=not args.no_graph, show_progress=not args.json, only=only)
    _print(res, args.json, lambda: report(res))
    return 0


def _print(res: dict, as_json: bool, text: Callable[[], str]) -> None:
    if as_json:
        json.dump(res, sys.stdout, indent=2, sort_keys=True)
        sys.stdout.write("\n")
    else:
        print(text())


if __name__ == "__main__":
    raise SystemExit(main())
