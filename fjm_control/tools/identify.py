"""``fjm identify BAG``: the deflection mode from a recorded run, compared with the model; shapers ranked.

Reads the bag (any rosbag2 bag of the graph), takes the free oscillation of
the deflection after a step (default: the last step; ``--step N``), estimates
its natural frequency and damping ratio with uncertainty (PSD peak, least
squares on the damped oscillation, logarithmic decrement:
``fjm_control/offline/free_oscillation.py``), compares them with what the model predicts for
the recorded scheme (``--profile``, ``none`` for a plant with no model), ranks
every shaper of the registry by predicted residual vibration over the
uncertainty band against its added delay, and with ``--write-params FILE``
writes a ROS parameter file for ``zvdd_shaper`` (``--shaper``: the paper's
ZVDD by default, ``best`` for the top of the ranking).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from fjm_control.io.shaper_params import write_params
from fjm_control.offline.free_oscillation import ModeEstimate, identify_mode, identify_steps
from fjm_control.offline.identify_report import report_dict
from fjm_control.offline.model_mode import model_mode
from fjm_control.offline.shaper_ranking import ShaperRank, rank_shapers
from fjm_control.io.bag import BagError, BagRun, read_bag
from fjm_control.core.shapers import SHAPERS

PROFILE_CHOICES = ("paper", "srv02", "none")


def command_delay(run: BagRun) -> int | None:
    """Samples between a command's stamp and the period it is applied in (0 lock-step, 1 real
    time), read from the bag: the sample whose ``effort`` equals the mixed command's voltage."""
    if len(run.voltage_cmd) == 0 or len(run.joints) < 3:
        return None
    effort = dict(zip(run.joints.stamp_ns.tolist(), run.joints.values[:, 4].tolist()))
    st = run.joints.stamp_ns
    period = int(np.median(np.diff(st)))
    hits = [0, 0]
    for ns, v in zip(run.voltage_cmd.stamp_ns.tolist(), run.voltage_cmd.values.tolist()):
        if v == 0.0:
            continue
        for d in (0, 1):
            if effort.get(ns + (d + 1) * period) == v:
                hits[d] += 1
    if max(hits) == 0:
        return None
    return int(np.argmax(hits))


def arrays(run: BagRun) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t (s from the first sample), theta, alpha (rad) and the reference at each sample (rad), up
    to where control ended (:meth:`BagRun.steps`): the plant coasting at 0 V afterwards is not the
    loop whose mode is identified."""
    st = run.joints.stamp_ns
    if len(st) < 2:
        raise BagError(f"{run.path}: too few joint states ({len(st)})")
    sch = run.schedule
    if sch is None:
        raise BagError(f"{run.path}: no reference schedule (/fjm/reference) in the bag")
    steps = run.steps()
    keep = st < steps[-1].end_ns if steps else np.ones(len(st), dtype=bool)
    st = st[keep]
    ref = np.array([sch(ns * 1e-9) for ns in st.tolist()])
    return (st - st[0]) * 1e-9, run.joints.values[keep, 0], run.joints.values[keep, 1], ref


def analyse(run: BagRun, profile: str = "paper", step: int | None = None, sigmas: float = 2.0,
            vtol: float | None = None) -> tuple[dict, ModeEstimate, list[ShaperRank]]:
    """The ``--json`` result, the estimate and the ranking."""
    t, theta, alpha, ref = arrays(run)
    try:
        if step is None:
            est = identify_mode(t, alpha, theta=theta, reference=ref)
        else:
            ests = identify_steps(t, alpha, ref, theta=theta)
            if not -len(ests) <= step < len(ests):
                raise BagError(f"--step {step}: the bag has {len(ests)} identifiable step(s)")
            est = ests[step]
    except ValueError as exc:
        raise BagError(f"{run.path}: no mode identified: {exc}") from None
    model = None
    model_error = None
    delay = command_delay(run)
    dt = float(np.median(np.diff(t)))
    if profile != "none":
        try:
            model = model_mode(profile, run.scheme, dt=dt, delay=delay if delay is not None else 0)
        except ValueError as exc:
            model_error = str(exc)
    kw = {"sigmas": sigmas} | ({"vtol": vtol} if vtol is not None else {})
    ranking = rank_shapers(est.wn, est.zeta, est.wn_std, est.zeta_std, **kw)
    out = report_dict(est, model, ranking)
    out |= {"bag": str(run.path), "scheme": run.scheme, "profile": profile,
            "command_delay_samples": delay, "sample_period_s": dt, "unusable": run.unusable}
    if model_error is not None:
        out["model_error"] = model_error
    return out, est, ranking


def text(out: dict) -> str:
    m = out["mode"]
    lines = [f"{out['bag']}: scheme {out['scheme']}, window {m['window_s'][0]:.2f}-{m['window_s'][1]:.2f} s "
             f"({m['cycles']:.1f} cycles)",
             f"identified: f = {m['f_hz']:.4f} Hz (wn {m['wn_rad_s']:.3f} ± {m['wn_std']:.3f} rad/s), "
             f"zeta = {m['zeta']:.4f} ± {m['zeta_std']:.4f}; PSD peak {m['f_psd_hz']:.3f} Hz"]
    if "model" in out:
        mo, er = out["model"], out["error"]
        lines.append(f"model ({out['profile']}, {mo['case']}): f = {mo['f_hz']:.4f} Hz (wn {mo['wn_rad_s']:.3f}), "
                     f"zeta = {mo['zeta']:.4f}; error wn {er['wn_pct']:+.2f} %, zeta {er['zeta']:+.4f}")
        ol = mo["open_loop"]
        lines.append(f"  (open loop: f = {ol['f_hz']:.3f} Hz, zeta {ol['zeta']:.3f})")
    elif "model_error" in out:
        lines.append(f"model: not compared ({out['model_error']})")
    lines.append(f"{'shaper':<7} {'delay (s)':>9} {'at design':>10} {'worst':>8} {'mean':>8}  within tolerance")
    for s in out["shapers"]:
        lines.append(f"{s['name']:<7} {s['delay_s']:>9.3f} {100 * s['at_design']:>9.2f}% "
                     f"{100 * s['worst_case']:>7.2f}% {100 * s['mean']:>7.2f}%  {'yes' if s['within_vtol'] else 'no'}")
    s = out["shapers"][0]
    lines.append(f"band: wn {s['wn_band'][0]:.3f}-{s['wn_band'][1]:.3f} rad/s, zeta {s['zeta_band'][0]:.4f}-"
                 f"{s['zeta_band'][1]:.4f}; recommended: {out['recommended']}")
    for n in m["notes"]:
        lines.append(f"note: {n}")
    if out.get("unusable"):
        lines.append("unusable messages (not used): " + ", ".join(f"{k} ({n})" for k, n in out["unusable"].items()))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm identify", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=pathlib.Path, help="rosbag2 directory (MCAP or sqlite3)")
    ap.add_argument("--profile", choices=PROFILE_CHOICES, default="paper",
                    help="plant model to compare with (none: no comparison)")
    ap.add_argument("--step", type=int, default=None, help="which step's free oscillation (default: last)")
    ap.add_argument("--sigmas", type=float, default=2.0, help="uncertainty band half-width in standard deviations")
    ap.add_argument("--vtol", type=float, default=None, help="residual vibration tolerance (fraction, default 0.05)")
    ap.add_argument("--write-params", type=pathlib.Path, default=None, help="ROS parameter file to write")
    ap.add_argument("--shaper", default="zvdd", choices=("best", *SHAPERS),
                    help="shaper written to the parameter file (default zvdd, the paper's)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    try:
        out, est, ranking = analyse(read_bag(a.bag), a.profile, a.step, a.sigmas, a.vtol)
        if a.write_params is not None:
            name = ranking[0].name if a.shaper == "best" else a.shaper
            path = write_params(
                a.write_params, name, est.wn, est.zeta,
                comment=f"fjm identify {a.bag}: f = {est.f_hz:.4f} Hz, zeta = {est.zeta:.4f} "
                        f"(wn ± {est.wn_std:.3g} rad/s, zeta ± {est.zeta_std:.3g})")
            out["params_file"] = {"path": str(path), "shaper": name}
    except (BagError, ValueError, OSError) as exc:
        print(f"fjm identify: {exc}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(out))
    else:
        print(text(out))
        if "params_file" in out:
            print(f"wrote {out['params_file']['path']} (shaper {out['params_file']['shaper']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
