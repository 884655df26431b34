"""The hop budget: where a sample's command latency goes, from the nodes' hop traces
(:mod:`fjm_control.bench.hop_trace`), and ``fjm bench`` part (i), which measures it.

The primary path of a sample is plant → ``pd_flc`` → ``mixer`` → plant. Its segments, each from
one node's mark to the next node's (one machine-wide monotonic clock):

* ``to pd_flc``: the plant starts publishing the sample → ``pd_flc``'s callback has it (the
  plant's publish call, Fast DDS, the wake-up of ``pd_flc``'s executor, deserialising);
* ``pd_flc``: its callback → it starts publishing the answer (parse, fuzzy inference, message);
* ``to mixer``, ``mixer``, ``to plant``: the same for the next two hops;
* ``total``: the plant publishing → the plant's command callback (the plant's latency figure).

The publish calls alone (``plant publish``, ``pd_flc publish``, ``mixer publish``: start → return)
are shown beside, as part of the segment after them. Figures are µs over the samples every mark
of the path has: p50 and p99 per segment, and ``tail``: the mean of each segment over the
samples whose total is at or above the total's p99, so the tail's rows add up to its total.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
from typing import Callable, Iterator

import numpy as np

from fjm_control.bench.hop_trace import ENV
from fjm_control.deploy.logdirs import scratch

PATH = (("to pd_flc", ("plant_sim", "pub"), ("pd_flc", "in")),
        ("pd_flc", ("pd_flc", "in"), ("pd_flc", "pub")),
        ("to mixer", ("pd_flc", "pub"), ("mixer", "in:pd_flc")),
        ("mixer", ("mixer", "in:pd_flc"), ("mixer", "pub")),
        ("to plant", ("mixer", "pub"), ("plant_sim", "in")))
"""The primary path's segments: (name, from (node, mark), to (node, mark))."""
CALLS = (("plant publish", "plant_sim"), ("pd_flc publish", "pd_flc"), ("mixer publish", "mixer"))
"""The publish calls shown beside the path: (name, node); each is that node's ``pub`` → ``sent``."""


def load(directory: pathlib.Path) -> dict[tuple[str, str], dict[int, int]]:
    """Every node's marks in ``directory``: (node, mark) → {stamp ns: t ns}, the first mark of each
    stamp (a lock-step re-send or a second command for one sample is not a new hop)."""
    out: dict[tuple[str, str], dict[int, int]] = {}
    for f in sorted(pathlib.Path(directory).glob("*.npz")):
        with np.load(f) as z:
            kinds, kind, stamp, t = list(z["kinds"]), z["kind"], z["stamp"], z["t"]
        for i, name in enumerate(kinds):
            sel = kind == i
            st, tt = stamp[sel], t[sel]
            _, first = np.unique(st, return_index=True)
            out[(f.stem, str(name))] = dict(zip(st[first].tolist(), tt[first].tolist()))
    return out


def budget(marks: dict[tuple[str, str], dict[int, int]]) -> dict:
    """The path's segments (µs: ``p50``, ``p99``, ``tail``) over the samples with every mark;
    ``{"samples": 0}`` when none has."""
    needed = {m for _, a, b in PATH for m in (a, b)} | {(n, k) for _, n in CALLS for k in ("pub", "sent")}
    if not needed <= set(marks):
        return {"samples": 0, "missing": sorted(f"{n}.{k}" for n, k in needed - set(marks))}
    stamps = sorted(set.intersection(*(set(marks[m]) for m in needed)))
    if not stamps:
        return {"samples": 0}

    def column(m: tuple[str, str]) -> np.ndarray:
        d = marks[m]
        return np.array([d[s] for s in stamps], dtype=np.int64)

    seg = {name: (column(b) - column(a)) * 1e-3 for name, a, b in PATH}
    seg["total"] = (column(("plant_sim", "in")) - column(("plant_sim", "pub"))) * 1e-3
    calls = {name: (column((node, "sent")) - column((node, "pub"))) * 1e-3 for name, node in CALLS}
    tail = seg["total"] >= np.percentile(seg["total"], 99)
    rows = {name: {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)),
                   "tail": float(v[tail].mean())} for name, v in {**seg, **calls}.items()}
    return {"samples": len(stamps), "segments": rows}


@contextlib.contextmanager
def traced() -> Iterator[pathlib.Path]:
    """A fresh directory named in ``FJM_HOP_TRACE`` meanwhile (the nodes a run starts inherit it)."""
    old = os.environ.get(ENV)
    with scratch("hops") as d:
        os.environ[ENV] = str(d)
        try:
            yield d
        finally:
            if old is None:
                os.environ.pop(ENV, None)
            else:
                os.environ[ENV] = old


def bench_hops(duration: float, cases: dict[str, dict], live: Callable[..., dict],
               step: Callable[[], object] = lambda: None) -> dict:
    """Part (i): per case (``fjm run`` settings for ``live``), the loop figures and the budget;
    ``step()`` after each run."""
    out = {}
    for name, kw in cases.items():
        with traced() as d:
            figures = live(duration, **kw)
            out[name] = {"loop": figures, "budget": budget(load(d))}
        step()
    return out


def hops_table(res: dict) -> list[str]:
    """Part (i) as text: one column per case."""
    names = list(res)
    lines = ["Hop budget, PD-FLC-FLC primary path plant -> pd_flc -> mixer -> plant (us: p50 / p99 / "
             "mean over the samples in the total's top 1 %; publish calls are inside the segment after them)",
             "  " + f"{'segment':<16}" + "".join(f" {n:>22}" for n in names)]
    order = [name for name, _, _ in PATH] + ["total"] + [name for name, _ in CALLS]
    for seg in order:
        cells = []
        for n in names:
            r = (res[n]["budget"].get("segments") or {}).get(seg)
            cells.append(f" {'-':>22}" if r is None else f" {r['p50']:>6.0f} /{r['p99']:>6.0f} /{r['tail']:>6.0f}")
        lines.append(f"  {seg:<16}" + "".join(cells))
    lines.append("  " + f"{'samples':<16}" + "".join(f" {res[n]['budget'].get('samples', 0):>22}" for n in names))
    return lines
