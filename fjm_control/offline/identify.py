"""Identification of the deflection mode from a recorded run, and the shaper it calls for.

Pure core of ``fjm identify`` (numpy/scipy, no rclpy): the caller reads a recording into
arrays (t in s, alpha and theta in rad, reference in rad) and gets

* :func:`identify_mode`: natural frequency (rad/s) and damping ratio of the free
  oscillation of alpha after a step, from a PSD peak, a logarithmic decrement and a
  least-squares damped-sinusoid fit, with uncertainty;
* :func:`model_mode`: the value computed from the model for the same closed loop;
* :func:`rank_shapers`: every shaper in :data:`~fjm_control.core.shapers.SHAPERS` ranked by
  predicted residual vibration over an uncertainty band against added delay (in the
  spirit of Klipper's ``calibrate_shaper``, which has no ZVDD);
* :func:`shaper_params_yaml` / :func:`write_params`: a ROS 2 parameter file for
  ``zvdd_shaper``; :func:`report_dict`: the whole result with stable JSON keys.

Measured on the offline closed loop (``closed_loop.simulate("pd_flc")``, 50 deg step):
on ``paper`` alpha decays at 2.96 Hz, zeta 0.069 (0.12 rad at 0.5 s, halving every 0.5 s;
the model's small-signal mode is 2.968 Hz, zeta 0.0667); on ``srv02`` the saturated PD-FLC
holds the hub (its rms motion is 1.6 % of alpha's) and alpha rings at 2.985 Hz, zeta
0.0023 (hub fixed: 3.006 Hz, zeta 0). Neither is the open-loop mode (4.60 Hz / zeta 0.016
and 3.86 Hz / zeta 0.26).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal
from scipy.optimize import least_squares

from fjm_plant_sim.model import Plant, Profile, profile

from fjm_control.offline.closed_loop import SCHEMES, simulate
from fjm_control.core.controllers import NCFLC, PDFLC, NCFLCConfig, PDFLCConfig
from fjm_control.core.calibrated import NC_FLC_CALIBRATED
from fjm_control.core.shapers import DEFAULT_VTOL, SHAPERS, ShaperConfig, design, duration, residual_vibration

__all__ = [
    "MethodValue",
    "ModeEstimate",
    "ModelMode",
    "ShaperRank",
    "RANKING",
    "identify_mode",
    "identify_steps",
    "model_mode",
    "rank_shapers",
    "recommended",
    "report_dict",
    "shaper_params_yaml",
    "step_times",
    "write_params",
]

FloatArray = NDArray[np.float64]
_NAN = float("nan")

SKIP_S = 0.5
"""Time skipped after a step before the free oscillation is fitted (s). On ``paper`` fits
starting 0.5-3 s after the step agree within 0.15 % in wn and 0.003 in zeta (the mode is
mildly amplitude-dependent); from 0.3 s wn is 0.2 % lower still."""
HUB_BAND = 0.05
"""The window also waits until |theta - r| stays within this fraction of the step."""
TAIL_FRACTION = 0.01
"""The window ends where alpha's amplitude per period falls below this fraction of its largest..."""
NOISE_FACTOR = 5.0
"""...or below this many times the noise level (rms of the second difference / sqrt 6)."""
MIN_CYCLES = 2.0
"""Fewest oscillation cycles in a window; each half of it is fitted again with >= 1."""
MIN_SAMPLES = 64
PSD_PAD = 8
"""Zero-padding factor of the Hann periodogram used for the peak (then parabolic in log P)."""
PSD_MIN_RATIO = 100.0
"""A peak counts as an oscillation when it is 20 dB over the median of the searched band."""
MIN_FIT_R2 = 0.5
"""Least-squares fit must explain at least half of alpha's variance in the window."""
FMIN_HZ = 0.5

MODEL_PERTURBATION = 1e-7
"""Initial deflection (rad) of the small-signal model run: PD-FLC inputs ~1e-7 of the universe."""
MODEL_HORIZON_S = 4.0
MODEL_GROWTH_LIMIT = 1e3
"""Small-signal loop counts as unstable once a state grows past this multiple of the start."""
SELF_SIMILAR = 1e-3
"""Period and amplitude ratio of the last two small-signal cycles agree to this (paper: 1e-5)."""

MODEL_CHECK_S = 5.0
HUB_CHECK_FROM_S = 1.0
HUB_HELD_RATIO = 0.1
"""The hub counts as held when its rms motion is below 10 % of alpha's (srv02 PD-FLC: 1.6 %)."""

MIN_WN_BAND = 0.05
"""The frequency band of :func:`rank_shapers` is at least +-5 % of wn (model-plant mismatch
exceeds a tiny fit sigma)."""
MIN_ZETA_BAND = 0.02
"""...and at least +-0.02 in zeta (the identification tolerance of issue 4)."""
GRID = 21
RANKING: dict[str, tuple[str, ...]] = {
    "within_vtol": ("delay_s", "worst_case"),
    "outside_vtol": ("worst_case", "delay_s"),
}
"""Ranking rule: shapers whose worst case over the band is <= vtol come first, shortest added
delay first (ties by worst case); then the others, smallest worst case first."""

_NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclasses.dataclass(frozen=True)
class MethodValue:
    """One method's natural frequency (rad/s) and damping ratio, with 1-sigma; NaN = not given."""

    wn: float
    zeta: float
    wn_std: float = _NAN
    zeta_std: float = _NAN


@dataclasses.dataclass(frozen=True)
class ModeEstimate:
    """Identified deflection mode. ``wn`` rad/s and ``zeta`` are the least-squares values.

    ``wn_std``/``zeta_std`` (1-sigma) combine the fit covariance (which ignores that the
    residual is not white) in quadrature with the spread of the time-domain estimates: the
    fit, the fits on each half of the window and the log decrement (it also catches an
    amplitude-dependent mode). The PSD peak, resolution-limited, is a cross-check (a note
    when it is more than half a 1/window bin from the fit) and gives a frequency only:
    ``psd.wn`` is its damped frequency corrected with the fitted zeta. ``t_start`` and
    ``t_end`` bound the window (s), ``t_step`` is the step it follows (NaN if none),
    ``hub_ratio`` the rms of theta over that of alpha in the window (NaN without theta;
    ~0 when the hub is held), ``noise_std`` the noise level (rad), ``cycles`` the number
    of oscillation periods in the window.
    """

    wn: float
    zeta: float
    wn_std: float
    zeta_std: float
    f_psd_hz: float
    psd: MethodValue
    log_decrement: MethodValue
    least_squares: MethodValue
    sub_windows: tuple[MethodValue, ...]
    t_start: float
    t_end: float
    t_step: float
    cycles: float
    fit_r2: float
    noise_std: float
    hub_ratio: float
    notes: tuple[str, ...] = ()

    @property
    def f_hz(self) -> float:
        """Natural frequency in Hz."""
        return self.wn / (2.0 * math.pi)

    @property
    def window_s(self) -> float:
        """Length of the fitted window (s)."""
        return self.t_end - self.t_start


@dataclasses.dataclass(frozen=True)
class ModelMode:
    """The deflection mode the model predicts for a recorded closed loop.

    ``case`` is ``"small_signal"`` (the loop's decaying small-signal orbit) or
    ``"hub_held"`` (saturated loop holding the hub: the link on its spring); ``how`` says
    why, with the numbers. ``open_loop_*`` is the plant's own pole pair, for comparison.
    """

    wn: float
    zeta: float
    case: str
    how: str
    open_loop_wn: float
    open_loop_zeta: float
    period_s: float = _NAN
    ratio_per_cycle: float = _NAN

    @property
    def f_hz(self) -> float:
        return self.wn / (2.0 * math.pi)


@dataclasses.dataclass(frozen=True)
class ShaperRank:
    """A shaper designed at the estimate and its residual vibration over the band.

    Residuals are fractions of the unshaped residual (0.05 = 5 %); ``delay_s`` is the
    shaper duration (s); ``wn_band`` (rad/s) and ``zeta_band`` are the evaluated ranges.
    """

    name: str
    wn: float
    zeta: float
    amplitudes: tuple[float, ...]
    times: tuple[float, ...]
    delay_s: float
    at_design: float
    worst_case: float
    mean: float
    within_vtol: bool
    wn_band: tuple[float, float]
    zeta_band: tuple[float, float]
    note: str = ""


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _array(name: str, a: ArrayLike, n: int | None) -> FloatArray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric 1-D array: {exc}") from None
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise ValueError(f"{name} and t must have the same length, got {arr.size} and {n}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(
            f"{name} must be finite; {bad.size} non-finite samples, first at index {bad[0]}")
    return arr


def _inputs(t: ArrayLike, alpha: ArrayLike, theta: ArrayLike | None, reference: ArrayLike | None
            ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None, list[str]]:
    tt = _array("t", t, None)
    if tt.size < MIN_SAMPLES:
        raise ValueError(f"too short: {tt.size} samples, need at least {MIN_SAMPLES}")
    al = _array("alpha", alpha, tt.size)
    th = _array("theta", theta, tt.size) if theta is not None else None
    rf = _array("reference", reference, tt.size) if reference is not None else None
    d = np.diff(tt)
    if not np.all(d > 0.0):
        raise ValueError("t must be strictly increasing")
    notes: list[str] = []
    dt = float(np.median(d))
    if np.max(np.abs(d - dt)) > 1e-6 * dt:
        grid = tt[0] + dt * np.arange(int(math.floor((tt[-1] - tt[0]) / dt)) + 1)
        al = np.interp(grid, tt, al)
        th = np.interp(grid, tt, th) if th is not None else None
        if rf is not None:
            rf = rf[np.clip(np.searchsorted(tt, grid, side="right") - 1, 0, tt.size - 1)]
        notes.append(f"resampled onto a uniform {dt * 1e3:.4g} ms grid (max jitter "
                     f"{np.max(np.abs(d - dt)) * 1e3:.3g} ms)")
        tt = grid
    return tt, al, th, rf, notes


def step_times(t: ArrayLike, reference: ArrayLike, *, tol: float = 1e-9) -> FloatArray:
    """Times (s) of the samples at which ``reference`` (rad) changes by more than ``tol``."""
    tt = _array("t", t, None)
    rf = _array("reference", reference, tt.size)
    return tt[1:][np.abs(np.diff(rf)) > tol]


def _noise_std(y: FloatArray) -> float:
    """White-noise level (same unit as y) from the rms of the second difference."""
    d2 = np.diff(y, 2)
    return float(np.sqrt(np.mean(d2 * d2) / 6.0)) if d2.size else 0.0


def _psd_peak(y: FloatArray, fs: float, fmin: float, fmax: float | None) -> tuple[float, float]:
    """Peak frequency (Hz) of a Hann, zero-padded periodogram, and its ratio to the band median."""
    nfft = 1 << int(math.ceil(math.log2(PSD_PAD * y.size)))
    f, p = signal.periodogram(y, fs=fs, window="hann", nfft=nfft, detrend="constant")
    hi = min(fmax if fmax is not None else fs / 2.0, fs / 2.0)
    band = np.flatnonzero((f >= fmin) & (f <= hi))
    if band.size < 3:
        raise ValueError(f"no PSD bins between {fmin} and {hi} Hz")
    k = int(band[np.argmax(p[band])])
    med = float(np.median(p[band]))
    ratio = 0.0 if p[k] <= 0.0 else float(p[k] / med) if med > 0.0 else math.inf
    freq = float(f[k])
    if 0 < k < p.size - 1 and min(p[k - 1], p[k], p[k + 1]) > 0.0:
        a, b, c = np.log(p[k - 1 : k + 2])
        curv = a - 2.0 * b + c
        if curv < 0.0:
            freq += 0.5 * (a - c) / curv * (f[1] - f[0])
    return freq, ratio


def _extrema(t: FloatArray, y: FloatArray, period: float, floor: float
             ) -> tuple[FloatArray, FloatArray]:
    """Alternating extrema (times s, values) of y about its median, refined by parabolas over
    +-period/8 (none within that of the ends); stops at the first within ``floor`` of the median."""
    dt = float(t[1] - t[0])
    dist = max(1, int(0.6 * period / dt))
    half = max(2, int(period / (8.0 * dt)))
    mid = float(np.median(y))
    found: list[tuple[float, float, int]] = []
    for sign in (1.0, -1.0):
        for k in signal.find_peaks(sign * y, distance=dist)[0]:
            if k < half or k + half >= y.size:
                continue
            lo, hi = k - half, k + half + 1
            x = t[lo:hi] - t[k]
            a2, a1, a0 = np.polyfit(x, y[lo:hi], 2)
            tv, yv = float(t[k]), float(y[k])
            if sign * a2 < 0.0:
                xv = -a1 / (2.0 * a2)
                if abs(xv) <= x[-1]:
                    tv, yv = float(t[k] + xv), float(a0 - a1 * a1 / (4.0 * a2))
            found.append((tv, yv, int(sign)))
    found.sort()
    alt: list[tuple[float, float, int]] = []
    for e in found:
        if alt and alt[-1][2] == e[2]:
            if e[2] * e[1] > alt[-1][2] * alt[-1][1]:
                alt[-1] = e
            continue
        alt.append(e)
    keep: list[tuple[float, float, int]] = []
    for e in alt:
        if abs(e[1] - mid) <= floor:
            break
        keep.append(e)
    return np.array([e[0] for e in keep]), np.array([e[1] for e in keep])


def _line(x: FloatArray, y: FloatArray) -> tuple[float, float]:
    """Slope of a least-squares line and its standard error."""
    A = np.column_stack([x, np.ones_like(x)])
    coef = np.linalg.lstsq(A, y, rcond=None)[0]
    dof = x.size - 2
    s2 = float(np.sum((A @ coef - y) ** 2)) / dof if dof > 0 else _NAN
    cov = s2 * np.linalg.inv(A.T @ A)
    return float(coef[0]), float(math.sqrt(max(cov[0, 0], 0.0)))


def _natural(sigma: float, wd: float, cov: FloatArray | None) -> MethodValue:
    """(sigma 1/s, wd rad/s) with their 2x2 covariance -> MethodValue in (wn, zeta)."""
    wn = math.hypot(sigma, wd)
    zeta = sigma / wn
    if cov is None:
        return MethodValue(wn, zeta)
    g_wn = np.array([sigma / wn, wd / wn])
    g_z = np.array([wd * wd / wn**3, -sigma * wd / wn**3])
    return MethodValue(wn, zeta, float(math.sqrt(max(g_wn @ cov @ g_wn, 0.0))),
                       float(math.sqrt(max(g_z @ cov @ g_z, 0.0))))


def _log_decrement(t: FloatArray, y: FloatArray, period: float, floor: float) -> MethodValue | None:
    """Decay rate from the half-cycle peak-to-peak amplitudes (offset-free), wd from their
    spacing; None with fewer than four extrema."""
    te, ye = _extrema(t, y, period, floor)
    if te.size < 4:
        return None
    h = 0.5 * np.abs(np.diff(ye))
    tm = 0.5 * (te[1:] + te[:-1])
    slope, s_err = _line(tm, np.log(h))
    half, h_err = _line(np.arange(te.size, dtype=float), te)
    wd = math.pi / half
    wd_err = math.pi * h_err / (half * half)
    sig = -slope
    if not (math.isfinite(s_err) and math.isfinite(wd_err)):
        return _natural(sig, wd, None)
    return _natural(sig, wd, np.diag([s_err * s_err, wd_err * wd_err]))


def _damped_fit(tau: FloatArray, y: FloatArray, sigma0: float, wd0: float
                ) -> tuple[FloatArray, FloatArray, float, float]:
    """Least squares of y = exp(-sigma tau) (a cos wd tau + b sin wd tau) + c.

    Returns (p = [sigma, wd, a, b, c], 2x2 covariance of (sigma, wd), R^2, residual rms).
    """
    e0 = np.exp(-sigma0 * tau)
    basis = np.column_stack([e0 * np.cos(wd0 * tau), e0 * np.sin(wd0 * tau), np.ones_like(tau)])
    lin = np.linalg.lstsq(basis, y, rcond=None)[0]
    p0 = np.array([sigma0, wd0, *lin])

    def parts(p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        e = np.exp(-p[0] * tau)
        return e, np.cos(p[1] * tau), np.sin(p[1] * tau)

    def fun(p: FloatArray) -> FloatArray:
        e, c, s = parts(p)
        return e * (p[2] * c + p[3] * s) + p[4] - y

    def jac(p: FloatArray) -> FloatArray:
        e, c, s = parts(p)
        return np.column_stack([
            -tau * e * (p[2] * c + p[3] * s),
            tau * e * (p[3] * c - p[2] * s),
            e * c,
            e * s,
            np.ones_like(tau),
        ])

    res = least_squares(fun, p0, jac=jac, x_scale="jac", method="lm")
    r = res.fun
    dof = max(tau.size - p0.size, 1)
    s2 = float(r @ r) / dof
    J = res.jac
    cov = s2 * np.linalg.pinv(J.T @ J)
    sst = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(r @ r) / sst if sst > 0.0 else _NAN
    return res.x, cov[:2, :2], r2, math.sqrt(s2)


def _window(t: FloatArray, alpha: FloatArray, theta: FloatArray | None, ref: FloatArray | None,
            t_start: float | None, t_end: float | None, skip: float
            ) -> tuple[float, float, float, list[str]]:
    """(start s, end s, step s or NaN, notes)."""
    notes: list[str] = []
    steps = step_times(t, ref) if ref is not None else np.empty(0)
    if t_start is not None:
        start = t_start
        before = steps[steps <= start]
        t_step = float(before[-1]) if before.size else _NAN
    else:
        seg_end = t_end if t_end is not None else float(t[-1])
        before = steps[steps < seg_end]
        if before.size:
            t_step = float(before[-1])
        elif ref is not None:
            t_step = float(t[0])
            notes.append("the reference steps at or before the record start: step taken there")
        else:
            m = t <= seg_end
            t_step = float(t[m][np.argmax(np.abs(alpha[m] - np.median(alpha[m])))])
            notes.append(f"no reference: window after the largest deflection (t = {t_step:.3f} s)")
        start = t_step + skip
        after = steps[steps > t_step]
        if theta is not None and ref is not None:
            stop = float(after[0]) if after.size else seg_end
            k = int(np.searchsorted(t, t_step))
            r_new = float(ref[min(k, t.size - 1)])
            r_old = float(ref[k - 1]) if k > 0 else float(theta[0])
            size = abs(r_new - r_old)
            seg = (t >= t_step) & (t < stop)
            if size > 0.0 and np.any(seg):
                out = np.flatnonzero(np.abs(theta[seg] - r_new) > HUB_BAND * size)
                ts = t[seg]
                if out.size == 0:
                    settled = float(ts[0])
                elif out[-1] + 1 < ts.size:
                    settled = float(ts[out[-1] + 1])
                else:
                    settled = math.inf
                if math.isinf(settled):
                    notes.append(f"hub never stays within {HUB_BAND:.0%} of the step; "
                                 f"window from step + {skip} s")
                elif settled > start:
                    start = settled
                    notes.append(f"window starts when the hub is within {HUB_BAND:.0%} of the step")
    if t_end is not None:
        end = t_end
    else:
        nxt = steps[steps > start]
        end = float(nxt[0]) - float(t[1] - t[0]) if nxt.size else float(t[-1])
    return start, end, t_step, notes


def identify_mode(
    t: ArrayLike,
    alpha: ArrayLike,
    *,
    theta: ArrayLike | None = None,
    reference: ArrayLike | None = None,
    t_start: float | None = None,
    t_end: float | None = None,
    skip: float = SKIP_S,
    fmin: float = FMIN_HZ,
    fmax: float | None = None,
    trim: bool = True,
) -> ModeEstimate:
    """Deflection mode (wn rad/s, zeta) of the free oscillation of ``alpha`` (rad).

    Window: from ``t_start`` if given, else ``skip`` s after the reference's last step
    before ``t_end`` (or after alpha's largest excursion without a reference), later if
    the hub (``theta`` with ``reference``) only then stays within :data:`HUB_BAND` of the
    step; to ``t_end`` if given, else to the next step or the record end; with ``trim``
    cut where the amplitude per period falls below :data:`TAIL_FRACTION` of its largest
    or :data:`NOISE_FACTOR` times the noise. Only the PSD peak in [``fmin``, ``fmax``] Hz
    is considered. Raises ValueError for mismatched lengths,
    non-finite or non-increasing input, too short a window (< :data:`MIN_CYCLES` cycles),
    or no oscillation (no PSD peak 20 dB over the band, or a fit explaining < 50 %).
    """
    tt, al, th, rf, notes = _inputs(t, alpha, theta, reference)
    skip = _real("skip", skip)
    fmin = _real("fmin", fmin)
    t0_arg = _real("t_start", t_start) if t_start is not None else None
    t1_arg = _real("t_end", t_end) if t_end is not None else None
    if t0_arg is not None and t1_arg is not None and t1_arg <= t0_arg:
        raise ValueError(f"t_end = {t1_arg} s must be after t_start = {t0_arg} s")
    start, end, t_step, wnotes = _window(tt, al, th, rf, t0_arg, t1_arg, skip)
    notes += wnotes
    dt = float(tt[1] - tt[0])
    fs = 1.0 / dt

    def select(a: float, b: float) -> FloatArray:
        return np.flatnonzero((tt >= a) & (tt <= b))

    idx = select(start, end)
    if idx.size < MIN_SAMPLES:
        raise ValueError(
            f"too short: the window {start:.3f}-{end:.3f} s holds {idx.size} samples, "
            f"need at least {MIN_SAMPLES} (record {tt[0]:.3f}-{tt[-1]:.3f} s)")
    y = al[idx]
    noise = _noise_std(y)
    f0, ratio = _psd_peak(y, fs, fmin, fmax)
    if ratio < PSD_MIN_RATIO:
        raise ValueError(
            f"no oscillation: the largest PSD peak ({f0:.3g} Hz) is only "
            f"{10 * math.log10(max(ratio, 1e-300)):.1f} dB over the band median "
            f"(need {10 * math.log10(PSD_MIN_RATIO):.0f} dB)")
    period = 1.0 / f0
    if trim:
        per = max(2, int(round(period * fs)))
        nb = y.size // per
        if nb >= 2:
            amp = np.array([np.ptp(y[i * per:(i + 1) * per]) / 2.0 for i in range(nb)])
            floor = max(TAIL_FRACTION * float(amp.max()), NOISE_FACTOR * noise)
            low = np.flatnonzero((amp < floor) & (np.arange(nb) > int(np.argmax(amp))))
            if low.size:
                new_end = float(tt[idx[0] + low[0] * per])
                notes.append(f"window cut at {new_end:.3f} s where the amplitude fell below "
                             f"{floor:.3g} rad")
                end = new_end
                idx = select(start, end)
                y = al[idx]
                f0, ratio = _psd_peak(y, fs, fmin, fmax)
                period = 1.0 / f0
    cycles = (end - start) * f0
    if cycles < MIN_CYCLES or idx.size < MIN_SAMPLES:
        raise ValueError(
            f"too short: the window {start:.3f}-{end:.3f} s holds {cycles:.2f} cycles of "
            f"{f0:.3g} Hz, need at least {MIN_CYCLES:g}")
    tw = tt[idx]
    tau = tw - tw[0]
    ld = _log_decrement(tw, y, period, NOISE_FACTOR * noise)
    sigma0, wd0 = 0.0, 2.0 * math.pi * f0
    if ld is None:
        notes.append("log decrement: fewer than four extrema above the noise")
    elif abs(ld.zeta) < 1.0:
        sigma0, wd0 = ld.zeta * ld.wn, ld.wn * math.sqrt(1.0 - ld.zeta**2)
    p, cov, r2, _ = _damped_fit(tau, y, sigma0, wd0)
    if not (r2 >= MIN_FIT_R2):
        raise ValueError(f"no oscillation: a damped sinusoid explains {r2:.0%} of alpha's "
                         f"variance in {start:.3f}-{end:.3f} s (need {MIN_FIT_R2:.0%})")
    if p[1] <= 0.0:
        raise ValueError("no oscillation: the fitted damped frequency is not positive")
    ls = _natural(float(p[0]), float(p[1]), cov)
    if ls.zeta < 0.0:
        notes.append("the oscillation grows (zeta < 0): the loop is unstable in this window")
    subs: list[MethodValue] = []
    mid = 0.5 * (start + end)
    for a, b in ((start, mid), (mid, end)):
        j = select(a, b)
        if j.size >= MIN_SAMPLES and (b - a) * f0 >= 0.5 * MIN_CYCLES:
            ps, cs, _, _ = _damped_fit(tt[j] - tt[j][0], al[j], float(p[0]), float(p[1]))
            if ps[1] > 0.0:
                subs.append(_natural(float(ps[0]), float(ps[1]), cs))
    if len(subs) < 2:
        notes.append("window too short for the half-window fits")
    wd_psd = 2.0 * math.pi * f0
    psd_mv = MethodValue(float(wd_psd / math.sqrt(1.0 - min(ls.zeta**2, 0.99))), _NAN)
    if abs(wd_psd - ls.wn * math.sqrt(1.0 - min(ls.zeta**2, 0.99))) > math.pi / (end - start):
        notes.append(f"PSD peak {f0:.4g} Hz is more than half a bin (1/window) from the fit")
    others = subs + ([ld] if ld is not None else [])
    wns = [ls.wn] + [m.wn for m in others]
    zetas = [ls.zeta] + [m.zeta for m in others]
    spread_wn = float(np.std(wns, ddof=1)) if len(wns) > 1 else 0.0
    spread_z = float(np.std(zetas, ddof=1)) if len(zetas) > 1 else 0.0
    wn_std = math.hypot(ls.wn_std, spread_wn)
    zeta_std = math.hypot(ls.zeta_std, spread_z)
    hub = _NAN
    if th is not None:
        sa = float(np.std(y))
        hub = float(np.std(th[idx])) / sa if sa > 0.0 else _NAN
        if hub < HUB_HELD_RATIO:
            notes.append(f"hub nearly still: its rms motion is {hub:.1%} of alpha's")
    return ModeEstimate(
        wn=ls.wn, zeta=ls.zeta, wn_std=wn_std, zeta_std=zeta_std, f_psd_hz=f0, psd=psd_mv,
        log_decrement=ld if ld is not None else MethodValue(_NAN, _NAN), least_squares=ls,
        sub_windows=tuple(subs), t_start=float(tw[0]), t_end=float(tw[-1]), t_step=t_step,
        cycles=cycles, fit_r2=r2, noise_std=noise, hub_ratio=hub, notes=tuple(notes),
    )


def identify_steps(t: ArrayLike, alpha: ArrayLike, reference: ArrayLike, *,
                   theta: ArrayLike | None = None, **kw: Any) -> list[ModeEstimate]:
    """:func:`identify_mode` after every step of ``reference``, each window ending before the next.

    The record start counts as a step when the hub starts away from the reference (a
    schedule whose first step is at t = 0), or when ``theta`` is not given. Steps whose
    window is too short or shows no oscillation are left out; ValueError if none is left
    (the message gives each step's reason).
    """
    tt = _array("t", t, None)
    rf = _array("reference", reference, tt.size)
    th = _array("theta", theta, tt.size) if theta is not None else None
    if tt.size < 2:
        raise ValueError(f"too short: {tt.size} samples, need at least {MIN_SAMPLES}")
    steps = list(step_times(tt, rf))
    if th is None or abs(rf[0] - th[0]) > 1e-9:
        steps.insert(0, float(tt[0]))
    if not steps:
        raise ValueError("reference has no step and the hub starts on it")
    dt = float(tt[1] - tt[0])
    out: list[ModeEstimate] = []
    why: list[str] = []
    for ts, nxt in zip(steps, steps[1:] + [None]):
        end = float(nxt) - dt if nxt is not None else None
        try:
            out.append(identify_mode(tt, alpha, theta=th, reference=rf, t_end=end, **kw))
        except ValueError as exc:
            why.append(f"step at {ts:.3f} s: {exc}")
    if not out:
        raise ValueError("no step gave an estimate: " + "; ".join(why))
    return out


def _small_signal_run(prof: Profile, scheme: str, dt: float, delay: int, pd: PDFLCConfig | None,
                      nc: NCFLCConfig | None, eps: float, horizon: float
                      ) -> tuple[FloatArray, int | None]:
    """Closed loop from an ``eps`` rad deflection with the voltage limit removed, as in
    closed_loop.simulate with exact sensors. Returns (x rows, blow-up sample or None)."""
    plant = Plant(dataclasses.replace(prof, voltage_limit=None), dt)
    pd_ctl = PDFLC(pd)
    nc_ctl = NCFLC(nc if nc is not None else NC_FLC_CALIBRATED) if scheme == "pd_flc_flc" else None
    pending = [0.0] * delay
    x = (0.0, eps, 0.0, 0.0)
    limit = MODEL_GROWTH_LIMIT * eps
    rows = []
    for k in range(int(round(horizon / dt)) + 1):
        rows.append(x)
        if max(abs(x[0]), abs(x[1])) > limit:
            return np.array(rows), k
        u = pd_ctl(0.0, x[0], dt, x[2])
        if nc_ctl is not None:
            u += nc_ctl(x[1], dt, x[3])
        if delay:
            pending.append(u)
            u = pending.pop(0)
        x = plant.step(x, u)
    return np.array(rows), None


def _hub_held(prof: Profile) -> tuple[float, float]:
    """Link mode with the hub fixed (theta_dot = 0) from eq. (2): rows 3 + 4 of A."""
    A, B, _ = prof.params.matrices()
    if abs(B[2] + B[3]) > 1e-12 * abs(B[2]):
        raise ValueError("the model drives the link directly (B[2] + B[3] != 0): no hub-held mode")
    w2 = -(A[2, 1] + A[3, 1])
    if not w2 > 0.0:
        raise ValueError("with the hub held the link has no restoring stiffness")
    wn = math.sqrt(w2)
    return wn, float(-(A[2, 3] + A[3, 3]) / (2.0 * wn)) + 0.0


def model_mode(
    prof: Profile | str = "paper",
    scheme: str = "pd_flc",
    *,
    dt: float = 1e-3,
    delay: int = 0,
    pd: PDFLCConfig | None = None,
    nc: NCFLCConfig | None = None,
    perturbation: float = MODEL_PERTURBATION,
    horizon: float = MODEL_HORIZON_S,
    step_deg: float = 50.0,
) -> ModelMode:
    """The deflection mode (wn rad/s, zeta) the model predicts for the recorded closed loop.

    The PD-FLC surface is not differentiable at the origin (u/lambda for an input
    lambda*d tends to -1.5 along either axis but -1.06 on the diagonal), so a Jacobian of
    the sampled loop depends on the difference step's direction and no linearisation
    exists. Near the equilibrium the loop is positively homogeneous instead: its decaying
    orbit is self-similar, one period and one amplitude ratio per cycle, which are what a
    recording's free oscillation shows. They are read off a run of the same loop as
    ``closed_loop.simulate`` (plant state, controller memory, ``delay`` samples of command
    delay, exact sensors, no voltage limit) from a ``perturbation`` rad deflection, at
    successive maxima of alpha: wd = 2 pi / T, sigma = -ln(ratio) / T; ``how`` states
    whether the last two cycles agree to :data:`SELF_SIMILAR`. On ``paper`` this gives
    2.968 Hz, zeta 0.0667; a central-difference Jacobian along the state axes would give
    3.018 Hz, zeta 0.059, and the recording shows 2.964 Hz, zeta 0.069.

    If that run grows past :data:`MODEL_GROWTH_LIMIT` times its start (or the ratio is
    >= 1) the small-signal loop is unstable and cannot describe a recording; with a voltage
    limit the loop may chatter in saturation and hold the hub (``srv02``: growth at
    ~340 Hz, 1.6x per sample). That is checked on a ``step_deg`` step of the full loop
    (``closed_loop.simulate``): if theta's rms after :data:`HUB_CHECK_FROM_S` is below
    :data:`HUB_HELD_RATIO` of alpha's, the mode is the link on its spring with the hub fixed
    (:func:`_hub_held`: wn = sqrt(Kstiff / Jarm), zeta = 0 as eq. (2) has no link damping).
    Otherwise, or without a voltage limit, ValueError: the model gives no mode to compare.
    """
    prof = profile(prof) if isinstance(prof, str) else prof
    if scheme not in SCHEMES:
        raise ValueError(f"unknown scheme {scheme!r}; known: {', '.join(SCHEMES)}")
    dt = _real("dt", dt)
    if dt <= 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    if not (isinstance(delay, int) and delay >= 0):
        raise ValueError(f"delay must be an integer number of samples >= 0, got {delay!r}")
    eps = _real("perturbation", perturbation)
    horizon = _real("horizon", horizon)
    if eps <= 0.0 or horizon <= 0.0:
        raise ValueError(f"perturbation and horizon must be > 0, got {eps!r} rad, {horizon!r} s")
    wn0, z0 = prof.params.deflection_mode()
    x, blew = _small_signal_run(prof, scheme, dt, delay, pd, nc, eps, horizon)
    period = ratio = _NAN
    unstable = ""
    if blew is not None:
        growth = max(abs(x[-1, 0]), abs(x[-1, 1])) / eps
        unstable = f"grew x{growth:.3g} in {blew} samples"
    else:
        a, ad = x[:, 1], x[:, 3]
        k = np.flatnonzero((ad[:-1] > 0.0) & (ad[1:] <= 0.0))
        if k.size < 3:
            raise ValueError(
                f"the small-signal {scheme} loop on {prof.name!r} shows fewer than three "
                f"deflection maxima in {horizon} s: no oscillatory mode")
        frac = ad[k] / (ad[k] - ad[k + 1])
        tk = (k + frac) * dt
        peaks = a[k] + frac * (a[k + 1] - a[k])
        period = float(tk[-1] - tk[-2])
        ratio = float(peaks[-1] / peaks[-2])
        if not ratio < 1.0 or peaks[-2] <= 0.0:
            unstable = f"deflection maxima grow (ratio {ratio:.4g} per cycle)"
        drift = max(abs(period / (tk[-2] - tk[-3]) - 1.0),
                    abs(ratio / (peaks[-2] / peaks[-3]) - 1.0))
    if unstable:
        if prof.voltage_limit is None:
            raise ValueError(
                f"the small-signal {scheme} loop on {prof.name!r} is unstable ({unstable}) and "
                "the profile has no voltage limit: the model predicts no bounded mode")
        run = simulate(scheme, prof=prof, duration=MODEL_CHECK_S, dt=dt, step_deg=step_deg,
                       pd=pd, nc=nc, delay=delay)
        late = run.t >= HUB_CHECK_FROM_S
        sa = float(np.std(run.alpha[late]))
        held = float(np.std(run.theta[late])) / sa if sa > 0.0 else math.inf
        if not held < HUB_HELD_RATIO:
            raise ValueError(
                f"the small-signal {scheme} loop on {prof.name!r} is unstable ({unstable}) and "
                f"in a {step_deg:g} deg step the saturated loop does not hold the hub (its rms "
                f"motion after {HUB_CHECK_FROM_S:g} s is {held:.1%} of alpha's, limit "
                f"{HUB_HELD_RATIO:.0%}): the model gives no linear mode to compare with")
        wn, zeta = _hub_held(prof)
        how = (f"hub held: the small-signal loop is unstable (from a {eps:g} rad deflection "
               f"without saturation it {unstable}); with the +-{prof.voltage_limit:g} V limit "
               f"the command chatters and holds the hub (in a {step_deg:g} deg step its rms "
               f"motion after {HUB_CHECK_FROM_S:g} s is {held:.1%} of alpha's); link mode with "
               f"theta_dot = 0 from eq. (2): wn^2 = -(A[2,1] + A[3,1]) = Kstiff/Jarm, "
               f"2 zeta wn = -(A[2,3] + A[3,3]) (no link damping in the model)")
        return ModelMode(wn, zeta, "hub_held", how, wn0, z0)
    sigma = -math.log(ratio) / period
    wd = 2.0 * math.pi / period
    wn = math.hypot(wd, sigma)
    similar = (f"self-similar: the last two cycles agree to {drift:.1e}" if drift < SELF_SIMILAR
               else f"NOT self-similar within {horizon:g} s: the last two cycles differ by "
                    f"{drift:.1e}")
    how = (f"small signal: {scheme} loop from a {eps:g} rad deflection, period {period:.6g} s "
           f"and deflection ratio {ratio:.6g} per cycle at t = {tk[-1]:.3f} s ({similar})")
    return ModelMode(wn, sigma / wn, "small_signal", how, wn0, z0, period, ratio)


def rank_shapers(
    wn: float,
    zeta: float,
    wn_std: float = 0.0,
    zeta_std: float = 0.0,
    *,
    sigmas: float = 2.0,
    vtol: float = DEFAULT_VTOL,
    min_wn_band: float = MIN_WN_BAND,
    min_zeta_band: float = MIN_ZETA_BAND,
    grid: int = GRID,
    names: tuple[str, ...] | None = None,
) -> list[ShaperRank]:
    """Every shaper (``names``, default all of SHAPERS) designed at (wn rad/s, zeta), ranked.

    Residual vibration is evaluated on a ``grid`` x ``grid`` lattice over
    wn +- max(sigmas wn_std, min_wn_band wn) and zeta +- max(sigmas zeta_std,
    min_zeta_band), zeta clamped to [0, 0.99]; worst case and mean over it, and the
    value at the design point. A design zeta outside a shaper's range is clamped to it
    (noted). Order: :data:`RANKING`.
    """
    w = _real("wn", wn)
    z = _real("zeta", zeta)
    sw = _real("wn_std", wn_std)
    sz = _real("zeta_std", zeta_std)
    k = _real("sigmas", sigmas)
    v = _real("vtol", vtol)
    bw = _real("min_wn_band", min_wn_band)
    bz = _real("min_zeta_band", min_zeta_band)
    if w <= 0.0:
        raise ValueError(f"wn must be > 0 rad/s, got {w!r}")
    if not 0.0 <= z < 1.0:
        raise ValueError(f"zeta must be in [0, 1), got {z!r}")
    if sw < 0.0 or sz < 0.0 or k < 0.0 or bw < 0.0 or bz < 0.0:
        raise ValueError("wn_std, zeta_std, sigmas, min_wn_band and min_zeta_band must be >= 0")
    if not 0.0 < v < 1.0:
        raise ValueError(f"vtol must be in (0, 1), got {v!r}")
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 2:
        raise ValueError(f"grid must be an integer >= 2, got {grid!r}")
    chosen = names if names is not None else tuple(SHAPERS)
    unknown = [n for n in chosen if n not in SHAPERS]
    if unknown or not chosen:
        raise ValueError(f"unknown shaper(s) {unknown or chosen!r}; known: {', '.join(SHAPERS)}")
    hw = max(k * sw, bw * w)
    hz = max(k * sz, bz)
    w_lo = max(w - hw, 1e-9 * w)
    ws = np.linspace(w_lo, w + hw, grid)
    z_lo, z_hi = max(z - hz, 0.0), min(z + hz, 0.99)
    zs = np.linspace(z_lo, z_hi, grid)
    out: list[ShaperRank] = []
    for name in chosen:
        lo, hi = SHAPERS[name].zeta_range
        zd = min(max(z, lo), hi)
        note = f"designed at zeta {zd:g} (range of {name})" if zd != z else ""
        A, T = design(name, w, zd)
        vals = np.array([[residual_vibration(A, T, wi, zi) for zi in zs] for wi in ws])
        worst = float(vals.max())
        out.append(ShaperRank(
            name=name, wn=w, zeta=zd, amplitudes=tuple(float(a) for a in A),
            times=tuple(float(t) for t in T), delay_s=duration(A, T),
            at_design=residual_vibration(A, T, w, z), worst_case=worst, mean=float(vals.mean()),
            within_vtol=worst <= v, wn_band=(float(w_lo), float(w + hw)),
            zeta_band=(float(z_lo), float(z_hi)), note=note,
        ))

    def key(r: ShaperRank) -> tuple[int, ...]:
        group = "within_vtol" if r.within_vtol else "outside_vtol"
        return (0 if r.within_vtol else 1, *(round(getattr(r, f), 9) for f in RANKING[group]))

    return sorted(out, key=key)


def recommended(ranking: list[ShaperRank]) -> ShaperRank:
    """The first of a :func:`rank_shapers` list."""
    if not ranking:
        raise ValueError("empty shaper ranking")
    return ranking[0]


def _yaml_float(name: str, v: float) -> str:
    s = np.format_float_positional(v, trim="0")
    if float(s) != v:
        raise ValueError(f"{name} = {v!r} does not round-trip through its decimal form")
    return s


def shaper_params_yaml(name: str, wn: float, zeta: float, *, node: str = "zvdd_shaper",
                       comment: str | None = None) -> str:
    """ROS 2 parameter file text for ``zvdd_shaper``: ``shaper``, ``wn`` (rad/s), ``zeta``.

    Values are checked against the node's declared ranges (``shapers.ShaperConfig``, the
    node's parameters: wn in [1e-3, 1e4] rad/s, zeta in [0, 0.99], and ``shapers.design``);
    ValueError otherwise. Floats are written in
    positional notation (``0.00001``, never ``1e-05``, which YAML 1.1 reads as a string)
    and always with a decimal point, so ROS declares them as doubles.
    """
    if wn is None or zeta is None:
        raise ValueError(f"wn and zeta must be numbers, got wn={wn!r}, zeta={zeta!r}")
    if not isinstance(node, str) or not _NODE_NAME.match(node):
        raise ValueError(f"node must be a ROS node name ([A-Za-z_][A-Za-z0-9_]*), got {node!r}")
    ShaperConfig(name, wn, zeta)
    w, z = float(wn), float(zeta)
    design(name, w, z)
    lines = []
    if comment:
        lines += [f"# {line}" for line in str(comment).splitlines()]
    lines += [f"{node}:", "  ros__parameters:", f"    shaper: {name}",
              f"    wn: {_yaml_float('wn', w)}", f"    zeta: {_yaml_float('zeta', z)}"]
    return "\n".join(lines) + "\n"


def write_params(path: str | os.PathLike[str], name: str, wn: float, zeta: float, *,
                 node: str = "zvdd_shaper", comment: str | None = None) -> Path:
    """Write :func:`shaper_params_yaml` to ``path`` atomically (temp file + rename).

    Values are validated before anything is written; on any failure an existing file at
    ``path`` is left untouched and no temporary file remains.
    """
    text = shaper_params_yaml(name, wn, zeta, node=node, comment=comment)
    dest = Path(path)
    fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return dest


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _method(m: MethodValue) -> dict[str, float | None]:
    return {"wn_rad_s": _num(m.wn), "zeta": _num(m.zeta), "wn_std": _num(m.wn_std),
            "zeta_std": _num(m.zeta_std)}


def report_dict(estimate: ModeEstimate, model: ModelMode | None = None,
                ranking: list[ShaperRank] | None = None) -> dict[str, Any]:
    """The result as plain JSON types; non-finite numbers become None.

    Keys: ``mode`` {wn_rad_s, f_hz, zeta, wn_std, zeta_std, f_psd_hz, window_s [start,
    end], t_step_s, cycles, fit_r2, noise_std_rad, hub_ratio, methods {psd, log_decrement,
    least_squares}, notes}; ``model`` {wn_rad_s, f_hz, zeta, case, how, open_loop
    {wn_rad_s, f_hz, zeta}} and ``error`` {wn_pct, zeta} (identified minus model) when a
    model is given; ``shapers`` [{name, wn_rad_s, zeta, delay_s, at_design, worst_case,
    mean, within_vtol, wn_band, zeta_band}] and ``recommended`` (name) with a ranking.
    """
    e = estimate
    out: dict[str, Any] = {
        "mode": {
            "wn_rad_s": _num(e.wn), "f_hz": _num(e.f_hz), "zeta": _num(e.zeta),
            "wn_std": _num(e.wn_std), "zeta_std": _num(e.zeta_std),
            "f_psd_hz": _num(e.f_psd_hz), "window_s": [_num(e.t_start), _num(e.t_end)],
            "t_step_s": _num(e.t_step), "cycles": _num(e.cycles), "fit_r2": _num(e.fit_r2),
            "noise_std_rad": _num(e.noise_std), "hub_ratio": _num(e.hub_ratio),
            "methods": {"psd": _method(e.psd), "log_decrement": _method(e.log_decrement),
                        "least_squares": _method(e.least_squares)},
            "notes": list(e.notes),
        }
    }
    if model is not None:
        out["model"] = {
            "wn_rad_s": _num(model.wn), "f_hz": _num(model.f_hz), "zeta": _num(model.zeta),
            "case": model.case, "how": model.how,
            "open_loop": {"wn_rad_s": _num(model.open_loop_wn),
                          "f_hz": _num(model.open_loop_wn / (2.0 * math.pi)),
                          "zeta": _num(model.open_loop_zeta)},
        }
        out["error"] = {"wn_pct": _num(100.0 * (e.wn - model.wn) / model.wn),
                        "zeta": _num(e.zeta - model.zeta)}
    if ranking is not None:
        out["shapers"] = [
            {"name": r.name, "wn_rad_s": _num(r.wn), "zeta": _num(r.zeta),
             "delay_s": _num(r.delay_s), "at_design": _num(r.at_design),
             "worst_case": _num(r.worst_case), "mean": _num(r.mean),
             "within_vtol": bool(r.within_vtol), "wn_band": [_num(v) for v in r.wn_band],
             "zeta_band": [_num(v) for v in r.zeta_band]}
            for r in ranking
        ]
        out["recommended"] = ranking[0].name if ranking else None
    return out
