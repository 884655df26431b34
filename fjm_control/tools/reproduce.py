"""``fjm reproduce``: the paper's three schemes on the ``paper`` plant, Table IV and Figs 7-9."""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys

from fjm_control.core import paper, schemes
from fjm_control.core.calibrated import NC_FLC_CALIBRATED, SHAPER_CALIBRATED
from fjm_control.core.shapers import ShaperConfig
from fjm_control.offline.closed_loop import Run, simulate
from fjm_control.core.controllers import NC_FLC_LITERAL, NCFLCConfig
from fjm_control.io.figures import finish_psd, mark_frequencies, plot_psd, shown
from fjm_control.offline.delay_margin import CRITERION, margins_ms, nc_lag_effect
from fjm_control.offline.evaluation import deflection_psd, reference_metrics, reference_modes, scheme_metrics

PAPER = schemes.PAPER
REF = schemes.MODE_REFERENCE
LABELS = {s: schemes.get(s).label for s in PAPER}

NC_CONFIGS: dict[str, NCFLCConfig] = {"calibrated": NC_FLC_CALIBRATED, "literal": NC_FLC_LITERAL}


def run_all(nc_config: str = "calibrated", duration: float = 5.0, dt: float = 1e-3,
            shaper: ShaperConfig | None = None, delay: int = 0) -> tuple[dict[str, Run], dict]:
    """Simulate the three schemes; metrics with every scheme read at PD-FLC's modes."""
    if nc_config not in NC_CONFIGS:
        raise ValueError(f"unknown nc-FLC configuration {nc_config!r}; known: {', '.join(NC_CONFIGS)}")
    shp = shaper if shaper is not None else SHAPER_CALIBRATED
    runs = {
        s: simulate(s, duration=duration, dt=dt, nc=NC_CONFIGS[nc_config], shaper=shp, delay=delay,
                    step_deg=paper.STEP_DEG)
        for s in PAPER
    }
    out = {REF: reference_metrics(dt, duration, delay)}
    ref_freqs = reference_modes(dt, duration, delay)
    for s in PAPER:
        if s == REF:
            continue
        out[s] = scheme_metrics(runs[s].t, runs[s].theta, runs[s].alpha, ref_freqs)
    return runs, out


def _rel(ours: float | None, theirs: float | None) -> str:
    if ours is None or theirs is None:
        return "-"
    if theirs == 0:
        return "-"
    return f"{100.0 * (ours - theirs) / abs(theirs):+.1f} %"


def _fmt(v: float | None, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def table(metrics: dict) -> str:
    """Table IV side by side: fjm, paper, relative error (points for overshoot, dB for modes)."""
    rows = []
    head = f"{'metric':<24}" + "".join(f"{LABELS[s]:>36}" for s in PAPER)
    sub = f"{'':<24}" + "".join(f"{'fjm':>12}{'paper':>12}{'error':>12}" for _ in PAPER)
    rows += [head, sub, "-" * len(sub)]
    for key, name, spec in (("rise_time_s", "rise time (s)", ".3f"),
                            ("settling_time_s", "settling time 5 % (s)", ".3f")):
        line = f"{name:<24}"
        for s in PAPER:
            ours, theirs = metrics[s][key], paper.TABLE_IV[s][key]
            line += f"{_fmt(ours, spec):>12}{_fmt(theirs, spec):>12}{_rel(ours, theirs):>12}"
        rows.append(line)
    line = f"{'overshoot (%)':<24}"
    for s in PAPER:
        ours, theirs = metrics[s]["overshoot_pct"], paper.TABLE_IV[s]["overshoot_pct"]
        err = "-" if ours is None else f"{ours - theirs:+.2f} pt"
        line += f"{_fmt(ours, '.2f'):>12}{theirs:>12.2f}{err:>12}"
    rows.append(line)
    line = f"{'max |deflection| (deg)':<24}"
    base = metrics[REF]["max_abs_deflection_deg"]
    for s in PAPER:
        ours, theirs = metrics[s]["max_abs_deflection_deg"], paper.TABLE_IV[s]["max_abs_deflection_deg"]
        if s == REF:
            claim = _fmt(theirs, ".1f")
            err = _rel(ours, theirs)
        else:
            claim = "<= 1/%d" % round(1 / paper.DEFLECTION_RATIO_MAX[s])
            err = "-" if ours is None or not base else f"x{ours / base:.2f}"
        line += f"{_fmt(ours, '.2f'):>12}{claim:>12}{err:>12}"
    rows.append(line)
    for i in range(3):
        line = f"{f'mode {i + 1} freq (Hz)':<24}"
        for s in PAPER:
            ours = metrics[s]["modes"][i]["freq_hz"]
            theirs = paper.TABLE_IV[s]["modes"][i][0]
            err = "-" if ours is None or theirs is None else f"{ours - theirs:+.2f} Hz"
            line += f"{_fmt(ours, '.2f'):>12}{_fmt(theirs, '.2f'):>12}{err:>12}"
        rows.append(line)
    for i in range(3):
        line = f"{f'mode {i + 1} level (dB)':<24}"
        for s in PAPER:
            ours = metrics[s]["modes"][i]["magnitude_db"]
            theirs = paper.TABLE_IV[s]["modes"][i][1]
            ref_o = metrics[REF]["modes"][i]["magnitude_db"]
            ref_t = paper.TABLE_IV[REF]["modes"][i][1]
            if s == REF or ours is None or ref_o is None:
                err = "-"
            else:
                err = f"{(ours - ref_o) - (theirs - ref_t):+.1f} dB"
            line += f"{_fmt(ours, '.2f'):>12}{theirs:>12.2f}{err:>12}"
        rows.append(line)
    rows.append("")
    rows.append("error: relative for times, points for overshoot, ratio to PD-FLC for deflection,")
    rows.append("frequency difference for modes, and for mode levels the difference between the")
    rows.append("reductions relative to PD-FLC (fjm minus paper): absolute PSD levels depend on a")
    rows.append("convention the paper does not state.")
    return "\n".join(rows)


def write_figures(runs: dict[str, Run], out: pathlib.Path, metrics: dict | None = None) -> list[pathlib.Path]:
    """Figs 7-9 analogues (tip angle, deflection, deflection PSD), the three schemes overlaid."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    first = next(iter(runs.values()))
    for name, field, ylabel, title in (("tip_angle", "theta", "tip angle θ (deg)", "Tip angular position (cf. Fig. 7)"),
                                       ("deflection", "alpha", "deflection α (deg)", "Deflection angle (cf. Fig. 8)")):
        fig = Figure(figsize=(7, 4))
        ax = fig.add_subplot()
        if field == "theta":
            ax.plot(first.t, [math.degrees(v) for v in first.reference], "k:", label="reference")
        for s, r in runs.items():
            ax.plot(r.t, [math.degrees(v) for v in getattr(r, field)], label=LABELS[s])
        ax.set(xlabel="time (s)", ylabel=ylabel, title=title)
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        paths.append(out / f"{name}.png")
        fig.savefig(paths[-1], dpi=120)

    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    curves = []
    for s, r in runs.items():
        f, p = deflection_psd(r.t, r.alpha)
        plot_psd(ax, f, p, LABELS[s], (metrics or {}).get(s, {}).get("modes", ()))
        curves.append(shown(f, p))
    mark_frequencies(ax, [fr for fr, _ in paper.TABLE_IV[REF]["modes"]], "paper's PD-FLC modes")
    finish_psd(ax, curves, "Power spectral density of deflection (cf. Fig. 9)")
    fig.tight_layout()
    paths.append(out / "deflection_psd.png")
    fig.savefig(paths[-1], dpi=120)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm reproduce", description=__doc__)
    ap.add_argument("--nc-flc", choices=tuple(NC_CONFIGS), default="calibrated",
                    help="non-collocated FLC configuration (default: calibrated)")
    ap.add_argument("--out", type=pathlib.Path, default=None, help="directory for the PNG figures")
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON only")
    ap.add_argument("--duration", type=float, default=5.0, help="simulated time per scheme (s)")
    ap.add_argument("--delay", type=int, default=0, help="command delay in samples (ROS loop: 1)")
    a = ap.parse_args(argv)
    try:
        runs, metrics = run_all(a.nc_flc, duration=a.duration, delay=a.delay)
    except ValueError as exc:
        print(f"fjm reproduce: {exc}", file=sys.stderr)
        return 2
    if a.out is not None:
        paths = write_figures(runs, a.out, metrics)
        from fjm_control.io.shaper_figures import write_robustness_figure

        paths.append(write_robustness_figure(a.out / "shaper_robustness.png", SHAPER_CALIBRATED.wn,
                                             SHAPER_CALIBRATED.zeta))
    if a.json:
        print(json.dumps({"schemes": metrics, "nc_flc_config": a.nc_flc, "delay_margin_ms": margins_ms(),
                          "nc_lag_effect": [{"lag": lag, "overshoot_pts": d_os, "max_deflection_deg": d_def,
                                             "within": ok} for lag, d_os, d_def, ok in nc_lag_effect()]}))
        return 0
    print(f"Table IV, paper profile, 50 deg step, {a.duration:g} s at 1 kHz, "
          f"nc-FLC {a.nc_flc}, delay {a.delay} sample(s)\n")
    print(table(metrics))
    print("\ndelay margin (the nodes' configurations, 1 kHz): " +
          ", ".join(f"{LABELS[s]} {ms:g} ms" for s, ms in margins_ms().items()))
    print(f"  the largest constant command delay whose response keeps {CRITERION.describe()}")
    print("\nnc-FLC term held behind pd-FLC's (the mixer's primary policy), PD-FLC-FLC against its "
          "one-sample response:")
    for lag, d_os, d_def, ok in nc_lag_effect():
        print(f"  {lag} sample{'s' if lag > 1 else ' '}: overshoot {d_os:+.2f} pt, max |deflection| "
              f"{d_def:+.2f} deg ({'within' if ok else 'OFF'})")
    if a.out is not None:
        print("\nfigures: " + ", ".join(str(p) for p in paths))
    return 0
