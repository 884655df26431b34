"""The deflection mode from a recording: natural frequency and damping of the free oscillation.

:func:`identify_mode` takes arrays (t in s, alpha and theta in rad, reference in rad) and
estimates the natural frequency (rad/s) and damping ratio of the free oscillation of alpha
after a step, from a PSD peak, a logarithmic decrement and a least-squares damped-sinusoid
fit, with uncertainty; :func:`identify_steps` does so after every step.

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
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal
from scipy.optimize import least_squares

from fjm_control.offline.numbers import finite_array, finite_real
from fjm_control.offline.steps import step_times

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
HUB_HELD_RATIO = 0.1
"""The hub counts as held when its rms motion is below 10 % of alpha's (srv02 PD-FLC: 1.6 %)."""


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


def _inputs(t: ArrayLike, alpha: ArrayLike, theta: ArrayLike | None, reference: ArrayLike | None
            ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None, list[str]]:
    tt = finite_array("t", t, None)
    if tt.size < MIN_SAMPLES:
        raise ValueError(f"too short: {tt.size} samples, need at least {MIN_SAMPLES}")
    al = finite_array("alpha", alpha, tt.size)
    th = finite_array("theta", theta, tt.size) if theta is not None else None
    rf = finite_array("reference", reference, tt.size) if reference is not None else None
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
    skip = finite_real("skip", skip)
    fmin = finite_real("fmin", fmin)
    t0_arg = finite_real("t_start", t_start) if t_start is not None else None
    t1_arg = finite_real("t_end", t_end) if t_end is not None else None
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
    tt = finite_array("t", t, None)
    rf = finite_array("reference", reference, tt.size)
    th = finite_array("theta", theta, tt.size) if theta is not None else None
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
