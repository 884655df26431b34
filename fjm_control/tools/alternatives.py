"""``fjm alternatives``: the numbers behind each ambiguity in docs/reproduction.md, as Markdown.

Every table runs the offline loop (paper profile, 50 deg step, 5 s at 1 kHz)
with one reading of an ambiguous detail changed and the rest as chosen, so
each choice in the docs can be checked by re-running this command.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from fjm_plant_sim.model import PlantParams, profile

from fjm_control.offline import metrics
from fjm_control.core.calibrated import NC_FLC_ALTERNATIVES, NC_FLC_CALIBRATED, SHAPER_CALIBRATED
from fjm_control.core.shapers import ShaperConfig
from fjm_control.core import schemes
from fjm_control.offline.closed_loop import simulate
from fjm_control.core.controllers import NC_FLC_LITERAL, PDFLCConfig
from fjm_control.offline.evaluation import PSD_WINDOW, SETTLING_BAND, modes_of, reference_modes, scheme_metrics

HEAD = "| variant | rise (s) | settling 5 % (s) | settling 2 % (s) | overshoot (%) | max abs alpha (deg) | modes (Hz @ dB) |"
RULE = "|---|---|---|---|---|---|---|"


def _f(v: float | None, spec: str = ".3f") -> str:
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


def _row(label: str, run, ref_freqs=None) -> str:
    m = scheme_metrics(run.t, run.theta, run.alpha, ref_freqs)
    s2 = metrics.step_info(run.t, np.degrees(run.theta), settling_band=0.02).settling_time_s
    modes = ", ".join(f"{_f(x['freq_hz'], '.2f')} @ {_f(x['magnitude_db'], '.1f')}" for x in m["modes"])
    return (f"| {label} | {_f(m['rise_time_s'])} | {_f(m['settling_time_s'])} | {_f(s2)} | "
            f"{_f(m['overshoot_pct'], '.2f')} | {_f(m['max_abs_deflection_deg'], '.2f')} | {modes} |")


def tables() -> str:
    out: list[str] = []
    paper_prof = profile("paper")

    def section(title: str, rows: list[str]) -> None:
        out.extend([f"### {title}", "", HEAD, RULE, *rows, ""])

    kg70 = dataclasses.replace(paper_prof, params=PlantParams(Kg=70.0))
    section("Gear ratio Kg ('14:5' in Table I), PD-FLC", [
        _row("Kg = 14/5 = 2.8 (chosen)", simulate("pd_flc")),
        _row("Kg = 14 x 5 = 70", simulate("pd_flc", prof=kg70)),
    ])
    printed = dataclasses.replace(paper_prof, params=PlantParams(damping_form="as_printed"))
    section("Hub damping entry A[2, 2] of eq. (2), PD-FLC", [
        _row("-(back-EMF + friction) (chosen)", simulate("pd_flc")),
        _row("as printed: (-back-EMF + friction)", simulate("pd_flc", prof=printed)),
    ])
    section("PD-FLC error rate", [
        _row("backward difference of e (chosen)", simulate("pd_flc")),
        _row("-theta_dot measured", simulate("pd_flc", pd=PDFLCConfig(rate="measured"))),
    ])
    ref = reference_modes()
    wn0, z0 = paper_prof.params.deflection_mode()
    section("ZVDD design point, PD-FLC-IS (modes read at PD-FLC's)", [
        _row(f"closed-loop mode {SHAPER_CALIBRATED.wn / (2 * math.pi):.2f} Hz, zeta "
             f"{SHAPER_CALIBRATED.zeta:.2f} (chosen)", simulate("pd_flc_is", shaper=SHAPER_CALIBRATED), ref),
        _row(f"open-loop model mode {wn0 / (2 * math.pi):.2f} Hz, zeta {z0:.4f}",
             simulate("pd_flc_is", shaper=ShaperConfig("zvdd", wn0, z0)), ref),
        _row("paper's mode 1, 2.94 Hz, zeta 0", simulate(
            "pd_flc_is", shaper=ShaperConfig("zvdd", 2 * math.pi * 2.94, 0.0)), ref),
    ])
    section("Non-collocated FLC, PD-FLC-FLC (modes read at PD-FLC's)", [
        _row("calibrated (chosen)", simulate("pd_flc_flc", nc=NC_FLC_CALIBRATED), ref),
        *(_row(f"alternative optimum `{name}`", simulate("pd_flc_flc", nc=cfg), ref)
          for name, cfg in NC_FLC_ALTERNATIVES.items()),
        _row("literal: +-1.2 rad, +-0.015 rad/s, +-447 V", simulate("pd_flc_flc", nc=NC_FLC_LITERAL), ref),
    ])
    section("One-sample command delay (what a ROS loop adds), calibrated configuration", [
        _row(f"{s}, delay {d}", simulate(s, nc=NC_FLC_CALIBRATED, shaper=SHAPER_CALIBRATED, delay=d),
             None if s == schemes.MODE_REFERENCE else ref)
        for s in schemes.PAPER for d in (0, 1)
    ])
    run = simulate("pd_flc")
    out.extend(["### PSD convention, PD-FLC deflection (first three modes, Hz @ dB)", "",
                "| window | scaling | modes |", "|---|---|---|"])
    fs = 1000.0
    for window in ("boxcar", "hann"):
        for scaling in ("density", "spectrum"):
            f, p = metrics.psd(np.degrees(run.alpha), fs, window=window, scaling=scaling)
            modes = modes_of(f, metrics.to_db(p))
            chosen = " (chosen)" if (window, scaling) == (PSD_WINDOW, "density") else ""
            out.append(f"| {window}{chosen} | {scaling} | "
                       + ", ".join(f"{_f(m.freq_hz, '.2f')} @ {_f(m.magnitude_db, '.1f')}" for m in modes)
                       + " |")
    out.append("")
    out.append(f"Settling band used for Table IV: {SETTLING_BAND:.0%}.")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm alternatives", description=__doc__.split("\n\n")[0])
    ap.parse_args(argv)
    print(tables())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
