"""Re-runnable search for the details the paper leaves unstated (``fjm calibrate``).

Two searches, each scored against one column of Table IV. The ZVDD search
runs first because its mode-1 level is the bar the nc-FLC must pass.

* **ZVDD shaper** (PD-FLC-IS column). The paper designs it "based on the
  properties of the system" without giving omega_n or zeta. Searched: a grid
  of (f_n, zeta) (51 x 31 points from 2.5-5 Hz and 0-0.3; 6 x 4 with
  ``--quick``), scored with :func:`score`.
* **nc-FLC** (PD-FLC-FLC column). Fig. 4, which would fix the membership
  breakpoints, is missing, and the printed universes (+-1.2 rad, +-0.015 rad/s,
  +-447 V) saturate the rate input almost always. Searched, per family
  (sign +1/-1 x rate "measured"/"difference", four families): the three
  universes (log-uniform, :data:`NC_BOUNDS`), the NS/PS peak and NB/PB
  shoulder fractions, and for "difference" the rate-filter time constant
  (0-0.2 s; fixed at 0 for "measured"). Each family gets one
  ``scipy.optimize.differential_evolution`` run (seed = ``--seed``, Sobol
  initialisation, ``popsize`` 8, ``--de-iters`` generations, 20 by default,
  ``tol=0``, no polish); the best family's optimum is then polished with
  Nelder-Mead (``--refine-iters``, 150 by default) and the better of the two
  is returned. Default run: about 5 min on one core (``--quick``: 2
  generations of popsize 3 per family, 10 polish iterations, ~30 s).

Two objectives (lower is better); ``--objective`` picks the one minimised,
and both are reported for the result:

* ``paper`` = :func:`score`: squared relative errors of rise and settling
  time, squared overshoot error in units of its tolerance, the mode-1 PSD
  reduction against PD-FLC minus the paper's (30.5 dB) in units of 10 dB,
  and ``10 (ratio - r_max)^2 / r_max^2`` when the deflection ratio exceeds
  its target ``r_max`` (1/2 or 1/4). This is the original objective; its
  mode-1 term asks for the paper's full 30.5 dB drop, which on this model
  costs rise time, so its optimum misses the rise-time target.
* ``targets`` (default) = :func:`target_score`: zero inside every
  reproduction target, squared normalised exceedance outside it - rise and
  settling ``((|t/t_paper - 1| - 0.15) / 0.15)^2``, overshoot
  ``((|os - 9.68| - 3) / 3)^2``, deflection ratio ``((r - 0.5) / 0.5)^2``,
  mode-1 ``((L1 - L_max) / 3 dB)^2`` with ``L_max`` = the ZVDD result's mode-1
  level minus a 1 dB margin - plus ``0.01 * score`` to break ties towards
  the paper's numbers.

The search is seeded, so a run is reproducible.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from typing import Callable

import numpy as np
from scipy.optimize import differential_evolution, minimize

from fjm_control.core import paper, schemes
from fjm_control.core.shapers import ShaperConfig
from fjm_control.offline.closed_loop import simulate
from fjm_control.core.controllers import NCFLCConfig
from fjm_control.tools.progress import bar
from fjm_control.offline.evaluation import reference_metrics, reference_modes, scheme_metrics

NC_SCHEME = schemes.find(schemes.CONTROLLERS, shaped=False).name
"""The scheme the non-collocated FLC is calibrated in (PD-FLC-FLC, its Table IV row)."""
IS_SCHEME = schemes.find(("pd_flc",), shaped=True).name
"""The scheme the ZVDD shaper is calibrated in (PD-FLC-IS, its Table IV row)."""

FAMILIES: tuple[tuple[float, str], ...] = ((1.0, "measured"), (1.0, "difference"),
                                           (-1.0, "measured"), (-1.0, "difference"))
"""(sign, rate) families of the nc-FLC search, in the order they are searched."""

MODE1_MARGIN_DB = 1.0
"""``targets`` objective: the nc-FLC's mode-1 level must be this far below PD-FLC-IS's."""

MODE1_SCALE_DB = 3.0
"""``targets`` objective: mode-1 exceedance is measured in units of this many dB."""


def _values(m: dict | None) -> list[float] | None:
    if m is None:
        return None
    vals = [m["rise_time_s"], m["settling_time_s"], m["overshoot_pct"], m["max_abs_deflection_deg"],
            m["modes"][0]["magnitude_db"]]
    if any(v is None or not math.isfinite(v) for v in vals):
        return None
    return vals


def score(m: dict, scheme: str, ref: dict) -> float:
    """Distance of a scheme's metrics from its Table IV column (``paper`` objective, module docstring)."""
    row = schemes.get(scheme).paper_row
    target = paper.TABLE_IV[row]
    vals = _values(m)
    if vals is None:
        return 1e6
    rise, settle, os_, dmax, mode1 = vals
    s = ((rise - target["rise_time_s"]) / target["rise_time_s"]) ** 2
    s += ((settle - target["settling_time_s"]) / target["settling_time_s"]) ** 2
    s += ((os_ - target["overshoot_pct"]) / paper.OVERSHOOT_TOLERANCE_PTS[row]) ** 2
    want_drop = target["modes"][0][1] - paper.TABLE_IV[schemes.MODE_REFERENCE]["modes"][0][1]
    got_drop = mode1 - ref["modes"][0]["magnitude_db"]
    s += ((got_drop - want_drop) / 10.0) ** 2
    ratio = dmax / ref["max_abs_deflection_deg"]
    s += 10.0 * max(0.0, ratio - paper.DEFLECTION_RATIO_MAX[row]) ** 2 / paper.DEFLECTION_RATIO_MAX[row] ** 2
    return float(s)


def target_checks(m: dict | None, ref: dict, mode1_max_db: float) -> dict[str, bool]:
    """Which PD-FLC-FLC reproduction targets ``m`` meets (mode-1: level below ``mode1_max_db``)."""
    vals = _values(m)
    keys = ("rise", "settling", "overshoot", "deflection_ratio", "mode1")
    if vals is None:
        return {k: False for k in keys}
    t = paper.TABLE_IV[NC_SCHEME]
    rise, settle, os_, dmax, mode1 = vals
    return {
        "rise": abs(rise / t["rise_time_s"] - 1.0) <= paper.TIME_TOLERANCE,
        "settling": abs(settle / t["settling_time_s"] - 1.0) <= paper.TIME_TOLERANCE,
        "overshoot": abs(os_ - t["overshoot_pct"]) <= paper.OVERSHOOT_TOLERANCE_PTS[NC_SCHEME],
        "deflection_ratio": dmax / ref["max_abs_deflection_deg"] <= paper.DEFLECTION_RATIO_MAX[NC_SCHEME],
        "mode1": mode1 < mode1_max_db,
    }


def target_score(m: dict | None, ref: dict, mode1_max_db: float) -> float:
    """``targets`` objective (module docstring): hinge penalties outside the targets + 0.01 score."""
    vals = _values(m)
    if vals is None:
        return 1e6
    t = paper.TABLE_IV[NC_SCHEME]
    rise, settle, os_, dmax, mode1 = vals
    tol_t = paper.TIME_TOLERANCE
    tol_os = paper.OVERSHOOT_TOLERANCE_PTS[NC_SCHEME]
    r_max = paper.DEFLECTION_RATIO_MAX[NC_SCHEME]

    def h(x: float) -> float:
        return max(0.0, x) ** 2

    s = h((abs(rise / t["rise_time_s"] - 1.0) - tol_t) / tol_t)
    s += h((abs(settle / t["settling_time_s"] - 1.0) - tol_t) / tol_t)
    s += h((abs(os_ - t["overshoot_pct"]) - tol_os) / tol_os)
    s += h((dmax / ref["max_abs_deflection_deg"] - r_max) / r_max)
    s += h((mode1 - mode1_max_db) / MODE1_SCALE_DB)
    return float(s + 0.01 * score(m, NC_SCHEME, ref))


NC_BOUNDS = np.array([
    [-2.0, 0.5],
    [-2.0, 1.7],
    [0.0, 3.0],
    [0.05, 0.7],
    [0.2, 1.0],
    [0.0, 0.2],
])
"""log10 alpha range (rad), log10 rate range (rad/s), log10 voltage range (V), inner, outer, tau (s).
The tau row is used only for rate="difference"."""


def _nc_from_vector(v: np.ndarray, sign: float, rate: str) -> NCFLCConfig | None:
    la, lr, lu, inner, outer = v[:5]
    tau = v[5] if rate == "difference" and len(v) > 5 else 0.0
    try:
        return NCFLCConfig(
            alpha_range=float(10.0 ** la), alpha_rate_range=float(10.0 ** lr),
            voltage_range=float(10.0 ** lu), inner=float(inner), outer=float(outer), sign=sign,
            rate=rate, rate_filter_tau=float(tau),
        )
    except ValueError:
        return None


def _bounds(rate: str) -> np.ndarray:
    return NC_BOUNDS if rate == "difference" else NC_BOUNDS[:5]


def nc_metrics(cfg: NCFLCConfig | None, ref: dict, duration: float = 5.0) -> dict | None:
    """PD-FLC-FLC metrics with ``cfg`` read at PD-FLC's modes; None if the run diverges."""
    if cfg is None:
        return None
    run = simulate(NC_SCHEME, nc=cfg, duration=duration)
    if not np.all(np.isfinite(run.x)) or np.abs(run.x[:, 0]).max() > 10.0:
        return None
    return scheme_metrics(run.t, run.theta, run.alpha, reference_modes())


def search_nc(seed: int, mode1_max_db: float, *, objective: str = "targets", de_iters: int = 20,
              popsize: int = 8, refine_iters: int = 150, duration: float = 5.0,
              families: tuple[tuple[float, str], ...] = FAMILIES,
              log: Callable[[str], None] = print,
              step: Callable[[], object] | None = None) -> tuple[NCFLCConfig, dict, dict]:
    """Differential evolution per (sign, rate) family, then Nelder-Mead from the best (docstring);
    ``step()`` after each closed-loop run."""
    if objective not in ("targets", "paper"):
        raise ValueError(f"objective must be 'targets' or 'paper', got {objective!r}")
    ref = reference_metrics()

    def obj(m: dict | None) -> float:
        if m is None:
            return 1e6
        return target_score(m, ref, mode1_max_db) if objective == "targets" else score(m, NC_SCHEME, ref)

    per_family = []
    for sign, rate in families:
        b = _bounds(rate)

        def f(v: np.ndarray, sign: float = sign, rate: str = rate, b: np.ndarray = b) -> float:
            if np.any(v < b[:, 0]) or np.any(v > b[:, 1]):
                return 1e6
            if step is not None:
                step()
            return obj(nc_metrics(_nc_from_vector(v, sign, rate), ref, duration))

        t0 = time.perf_counter()
        res = differential_evolution(f, b, seed=seed, popsize=popsize, maxiter=de_iters, tol=0.0,
                                     polish=False, init="sobol")
        log(f"nc-FLC DE ({'+' if sign > 0 else '-'}, {rate}): {objective} {res.fun:.4f} "
            f"({res.nfev} runs, {time.perf_counter() - t0:.0f} s)")
        per_family.append((float(res.fun), np.asarray(res.x), sign, rate, f))
    s0, v0, sign, rate, f = min(per_family, key=lambda r: r[0])
    res = minimize(f, v0, method="Nelder-Mead",
                   options={"maxiter": refine_iters, "xatol": 1e-4, "fatol": 1e-6})
    log(f"nc-FLC Nelder-Mead ({'+' if sign > 0 else '-'}, {rate}): {s0:.4f} -> {res.fun:.4f}")
    v = res.x if res.fun < s0 else v0
    cfg = _nc_from_vector(v, sign, rate)
    m = nc_metrics(cfg, ref, duration)
    info = {
        "objective": objective,
        "score_paper": score(m, NC_SCHEME, ref) if m is not None else 1e6,
        "score_targets": target_score(m, ref, mode1_max_db),
        "mode1_max_db": mode1_max_db,
        "targets_met": target_checks(m, ref, mode1_max_db + MODE1_MARGIN_DB),
        "families": [{"sign": fs, "rate": fr, "best": fv} for fv, _, fs, fr, _ in per_family],
    }
    return cfg, m, info


def _evaluate_shaper(wn: float, zeta: float, ref: dict, duration: float) -> tuple[float, dict]:
    run = simulate(IS_SCHEME, shaper=ShaperConfig("zvdd", wn, zeta), duration=duration)
    m = scheme_metrics(run.t, run.theta, run.alpha, reference_modes())
    return score(m, IS_SCHEME, ref), m


def search_shaper(freqs_hz: np.ndarray, zetas: np.ndarray, duration: float = 5.0,
                  log: Callable[[str], None] = print,
                  step: Callable[[], object] | None = None) -> tuple[ShaperConfig, dict, float, list[dict]]:
    """Grid over (f_n, zeta) plus the open-loop and closed-loop mode candidates; ``step()`` after
    each closed-loop run."""
    ref = reference_metrics()
    rows = []
    for fn in freqs_hz:
        for z in zetas:
            s, m = _evaluate_shaper(2 * math.pi * fn, float(z), ref, duration)
            rows.append({"freq_hz": float(fn), "zeta": float(z), "score": s, "metrics": m})
            if step is not None:
                step()
    best = min(rows, key=lambda r: r["score"])
    log(f"ZVDD grid: best f_n = {best['freq_hz']:.3f} Hz, zeta = {best['zeta']:.3f}, "
        f"score {best['score']:.4f}")
    cfg = ShaperConfig("zvdd", 2 * math.pi * best["freq_hz"], best["zeta"])
    return cfg, best["metrics"], best["score"], rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm calibrate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--objective", choices=("targets", "paper"), default="targets",
                    help="nc-FLC objective minimised (both are reported)")
    ap.add_argument("--de-iters", type=int, default=20, help="DE generations per (sign, rate) family")
    ap.add_argument("--popsize", type=int, default=8, help="DE population multiplier")
    ap.add_argument("--refine-iters", type=int, default=150, help="Nelder-Mead iterations on the best family")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="tiny search, for CI (< 60 s)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    de_iters, popsize, refine = (2, 3, 10) if a.quick else (a.de_iters, a.popsize, a.refine_iters)
    log = (lambda s: None) if a.json else print
    t0 = time.perf_counter()
    freqs = np.linspace(2.5, 5.0, 6 if a.quick else 51)
    zetas = np.linspace(0.0, 0.3, 4 if a.quick else 31)
    runs = len(freqs) * len(zetas) + len(FAMILIES) * (de_iters + 1) * popsize * len(NC_BOUNDS) + refine
    with bar(runs, "fjm calibrate", enabled=not a.json, unit="run") as progress:
        log = log if a.json else progress.write
        shp, shp_m, shp_s, _ = search_shaper(freqs, zetas, log=log, step=progress.update)
        mode1_max = shp_m["modes"][0]["magnitude_db"] - MODE1_MARGIN_DB  # targets_met uses the IS level itself
        nc, nc_m, nc_info = search_nc(a.seed, mode1_max, objective=a.objective, de_iters=de_iters,
                                      popsize=popsize, refine_iters=refine, log=log, step=progress.update)
    out = {
        "nc_flc": {k: getattr(nc, k) for k in dataclasses.asdict(nc)},
        "nc_flc_score": nc_info["score_targets" if a.objective == "targets" else "score_paper"],
        "nc_flc_search": nc_info,
        "nc_flc_metrics": nc_m,
        "shaper": {"name": shp.shaper, "wn": shp.wn, "zeta": shp.zeta},
        "shaper_score": shp_s,
        "shaper_metrics": shp_m,
        "runtime_s": time.perf_counter() - t0,
    }
    if a.json:
        print(json.dumps(out))
        return 0
    print(summary(out, a.objective))
    return 0


def summary(out: dict, objective: str) -> str:
    """The search's result as text: the calibrated shaper and nc-FLC with their metrics."""
    s, nc = out["shaper"], out["nc_flc"]

    def metrics(m: dict) -> str:
        return (f"rise {m['rise_time_s']:.3f} s, settling {m['settling_time_s']:.3f} s, overshoot "
                f"{m['overshoot_pct']:.2f} %, max |deflection| {m['max_abs_deflection_deg']:.2f} deg, mode 1 "
                f"{m['modes'][0]['magnitude_db']:.1f} dB")

    return "\n".join([
        f"shaper: {s['name']}, wn {s['wn']:.4f} rad/s "
        f"({s['wn'] / (2 * math.pi):.3f} Hz), zeta {s['zeta']:.4f}; score {out['shaper_score']:.4g}",
        f"  PD-FLC-IS: {metrics(out['shaper_metrics'])}",
        f"nc-FLC ({objective} objective): " + ", ".join(f"{k} {v:.6g}" if isinstance(v, float) else f"{k} {v}"
                                                         for k, v in nc.items()) + f"; score {out['nc_flc_score']:.4g}",
        f"  PD-FLC-FLC: {metrics(out['nc_flc_metrics'])}",
        f"search took {out['runtime_s']:.1f} s; --json prints every figure of it",
    ])


if __name__ == "__main__":
    raise SystemExit(main())
