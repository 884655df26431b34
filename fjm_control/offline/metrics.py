"""Performance metrics on recorded arrays: step response, residual vibration, PSD.

Pure numpy/scipy; no ROS dependency.

Step-response conventions (see :func:`step_info`)
-------------------------------------------------
* The record is assumed to start at the step instant: all reported times
  (settling time, peak time) are measured from ``t[0]`` in seconds.
* ``y_initial`` defaults to ``y[0]``; ``y_final`` defaults to the last sample
  ``y[-1]``.  Pass the reference value as ``y_final`` to measure against the
  commanded target instead of the recorded end value.
* All fractions (rise limits, settling band, overshoot, undershoot) refer to
  the step size ``y_final - y_initial``.
* With ``interpolate=False`` the sample conventions of python-control's
  ``step_info`` are reproduced (for ``y_initial == 0``, where the definitions
  coincide): a level counts as reached at the first sample with
  ``sign(step) * (y - level) >= 0``; a sample is outside the settling band
  when ``|y - y_final| >= band``; the settling time is the time of the first
  sample after the last sample outside the band.
* With ``interpolate=True`` (default) the same samples are located, and the
  crossing time is then found by linear interpolation between that sample and
  the previous one.
* Differences from python-control's ``step_info`` (array input): it measures
  levels and the settling band relative to 0 and ``|y_final|`` rather than to
  ``y_initial`` and the step size; it reports times on the absolute ``t``
  axis; its ``Peak`` is ``max |y|`` whereas ``peak`` here is the signed value
  furthest in the step direction; it treats ``yfinal=0`` as "not given".
"""

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

__all__ = [
    "StepInfo",
    "Mode",
    "step_info",
    "step_info_bands",
    "max_abs",
    "psd",
    "to_db",
    "find_modes",
    "DB_FLOOR",
]

DB_FLOOR = 1e-30
"""Default lower clip of ``pxx / ref`` in :func:`to_db` (gives -300 dB)."""

_NAN = float("nan")


@dataclass(frozen=True)
class StepInfo:
    """Step-response characteristics; NaN marks an undefined metric.

    Attributes:
        rise_time_s: time between the first crossings of the lower and upper
            rise limits [s].
        settling_time_s: time from ``t[0]`` after which ``|y - y_final|``
            stays below ``settling_band * |y_final - y_initial|`` [s].
        overshoot_pct: largest excursion beyond ``y_final`` in the step
            direction, in % of the step size (0 if none).
        undershoot_pct: largest excursion beyond ``y_initial`` against the
            step direction, in % of the step size (0 if none).
        peak: signed value of ``y`` furthest in the step direction [y unit].
        peak_time_s: time of the first occurrence of ``peak`` from ``t[0]`` [s].
        y_final: final value used [y unit].
        y_initial: initial value used [y unit].
        settling_band: settling band used, as a fraction of the step size.
    """

    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    undershoot_pct: float
    peak: float
    peak_time_s: float
    y_final: float
    y_initial: float
    settling_band: float


@dataclass(frozen=True)
class Mode:
    """A spectral peak: frequency [Hz] and PSD level [dB]."""

    freq_hz: float
    magnitude_db: float


_NAN_MODE = Mode(_NAN, _NAN)


def _as_1d(name: str, a: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    return arr


def _check_time(t: NDArray[np.float64], n: int, y_name: str = "y", t_name: str = "t") -> None:
    """ValueError unless the axis ``t`` (named ``t_name``) has ``n`` points, finite and increasing."""
    if t.size != n:
        raise ValueError(
            f"{t_name} and {y_name} must have the same length, got {t.size} and {n}"
        )
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{t_name} must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError(f"{t_name} must be strictly increasing")


def _resolve(value: float | None, default: float) -> float:
    return float(default) if value is None else float(value)


def _first_reach(
    t: NDArray[np.float64],
    y: NDArray[np.float64],
    level: float,
    sign: float,
    interpolate: bool,
) -> float:
    reached = np.flatnonzero(sign * (y - level) >= 0)
    if reached.size == 0:
        return _NAN
    k = int(reached[0])
    if not interpolate or k == 0:
        return float(t[k])
    frac = (level - y[k - 1]) / (y[k] - y[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def _settling_time(
    t: NDArray[np.float64],
    y: NDArray[np.float64],
    y_final: float,
    band: float,
    interpolate: bool,
) -> float:
    outside = np.flatnonzero(np.abs(y - y_final) >= band)
    if outside.size == 0:
        return float(t[0])
    k = int(outside[-1])
    if k == y.size - 1:
        return _NAN
    if not interpolate:
        return float(t[k + 1])
    boundary = y_final + np.copysign(band, y[k] - y_final)
    frac = (boundary - y[k]) / (y[k + 1] - y[k])
    return float(t[k] + frac * (t[k + 1] - t[k]))


def step_info(
    t: ArrayLike,
    y: ArrayLike,
    *,
    y_final: float | None = None,
    y_initial: float | None = None,
    rise_limits: tuple[float, float] = (0.1, 0.9),
    settling_band: float = 0.02,
    interpolate: bool = True,
) -> StepInfo:
    """Step-response characteristics of a recorded response.

    Args:
        t: sample times [s], 1-D, strictly increasing; ``t[0]`` is taken as
            the step instant and all reported times are relative to it.
        y: response samples [any unit], 1-D, same length as ``t``.
        y_final: final value; defaults to the last sample ``y[-1]``. Pass the
            reference (commanded) value to measure against the target.
        y_initial: initial value; defaults to ``y[0]``.
        rise_limits: (lower, upper) fractions of the step size, with
            ``0 <= lower < upper <= 1``; rise time is the time between the
            first samples reaching ``y_initial + f * step`` for each fraction.
        settling_band: half-width of the settling band as a fraction of the
            step size ``|y_final - y_initial|``, > 0.
        interpolate: if True, crossing times are interpolated linearly
            between samples; if False, sample times are used (python-control
            convention).

    Returns:
        StepInfo. Metrics that are undefined are NaN: rise time if a limit is
        never reached; settling time if the last sample is outside the band;
        every metric if the record is empty, contains NaN/inf, or the step
        size is zero or not finite.

    Raises:
        ValueError: ``t`` or ``y`` not 1-D, different lengths, ``t`` not
            finite or not strictly increasing, or invalid ``rise_limits`` /
            ``settling_band``.
    """
    t_arr = _as_1d("t", t)
    y_arr = _as_1d("y", y)
    _check_time(t_arr, y_arr.size)
    lo, hi = (float(v) for v in rise_limits)
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(
            f"rise_limits must satisfy 0 <= lower < upper <= 1, got {rise_limits}"
        )
    band_frac = float(settling_band)
    if not (np.isfinite(band_frac) and band_frac > 0.0):
        raise ValueError(f"settling_band must be finite and > 0, got {settling_band}")

    empty = y_arr.size == 0
    yf = _resolve(y_final, _NAN if empty else y_arr[-1])
    y0 = _resolve(y_initial, _NAN if empty else y_arr[0])
    step = yf - y0
    undefined = StepInfo(_NAN, _NAN, _NAN, _NAN, _NAN, _NAN, yf, y0, band_frac)
    if empty or not np.all(np.isfinite(y_arr)) or not np.isfinite(step) or step == 0:
        return undefined

    sign = float(np.sign(step))
    size = abs(step)
    t_rel = t_arr - t_arr[0]

    t_lo = _first_reach(t_rel, y_arr, y0 + lo * step, sign, interpolate)
    t_hi = _first_reach(t_rel, y_arr, y0 + hi * step, sign, interpolate)
    settling = _settling_time(t_rel, y_arr, yf, band_frac * size, interpolate)

    overshoot = 100.0 * max(0.0, float(np.max(sign * (y_arr - yf)))) / size
    undershoot = 100.0 * max(0.0, float(np.max(-sign * (y_arr - y0)))) / size
    k_peak = int(np.argmax(sign * y_arr))

    return StepInfo(
        rise_time_s=t_hi - t_lo,
        settling_time_s=settling,
        overshoot_pct=overshoot,
        undershoot_pct=undershoot,
        peak=float(y_arr[k_peak]),
        peak_time_s=float(t_rel[k_peak]),
        y_final=yf,
        y_initial=y0,
        settling_band=band_frac,
    )


def step_info_bands(
    t: ArrayLike,
    y: ArrayLike,
    *,
    bands: Iterable[float] = (0.02, 0.05),
    y_final: float | None = None,
    y_initial: float | None = None,
    rise_limits: tuple[float, float] = (0.1, 0.9),
    interpolate: bool = True,
) -> dict[float, StepInfo]:
    """:func:`step_info` for several settling bands (fractions of the step).

    Returns:
        dict mapping each band to its StepInfo (only the settling time and
        ``settling_band`` differ between entries).
    """
    return {
        float(b): step_info(
            t,
            y,
            y_final=y_final,
            y_initial=y_initial,
            rise_limits=rise_limits,
            settling_band=b,
            interpolate=interpolate,
        )
        for b in bands
    }


def max_abs(
    y: ArrayLike, t: ArrayLike | None = None, t_from: float | None = None
) -> float:
    """Maximum of ``|y|`` [y unit], optionally only over samples with ``t >= t_from``.

    Args:
        y: samples, 1-D.
        t: sample times [s], 1-D, strictly increasing; required with ``t_from``.
        t_from: start of the evaluated window [s] (same time base as ``t``).

    Returns:
        The maximum, or NaN if no sample is selected. NaN samples propagate.

    Raises:
        ValueError: non-1-D input, length mismatch, non-increasing ``t``, or
            ``t_from`` given without ``t``.
    """
    y_arr = _as_1d("y", y)
    if t is not None:
        t_arr = _as_1d("t", t)
        _check_time(t_arr, y_arr.size)
        if t_from is not None:
            y_arr = y_arr[t_arr >= t_from]
    elif t_from is not None:
        raise ValueError("t_from requires t")
    if y_arr.size == 0:
        return _NAN
    return float(np.max(np.abs(y_arr)))


def psd(
    x: ArrayLike,
    fs: float,
    *,
    window: str | tuple | ArrayLike = "boxcar",
    nfft: int | None = None,
    detrend: str | bool = "constant",
    scaling: str = "density",
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One-sided periodogram of ``x`` (thin wrapper of ``scipy.signal.periodogram``).

    Args:
        x: samples, 1-D [unit].
        fs: sampling frequency [Hz], > 0.
        window: window passed to scipy (default rectangular).
        nfft: FFT length (default ``len(x)``; zero padding if larger).
        detrend: scipy detrend option ("constant" removes the mean, False keeps it).
        scaling: "density" -> pxx in unit²/Hz, so that ``sum(pxx) * df`` equals
            the (windowed, detrended) mean square; "spectrum" -> unit².

    Returns:
        (f [Hz], pxx), f from 0 to fs/2 with spacing ``fs / nfft``.

    Raises:
        ValueError: ``x`` not 1-D or ``fs`` not finite and > 0.
    """
    x_arr = _as_1d("x", x)
    fs_f = float(fs)
    if not (np.isfinite(fs_f) and fs_f > 0.0):
        raise ValueError(f"fs must be finite and > 0, got {fs}")
    f, pxx = signal.periodogram(
        x_arr,
        fs=fs_f,
        window=window,
        nfft=nfft,
        detrend=detrend,
        return_onesided=True,
        scaling=scaling,
    )
    return np.asarray(f, dtype=float), np.asarray(pxx, dtype=float)


def to_db(pxx: ArrayLike, ref: float = 1.0, floor: float = DB_FLOOR) -> NDArray[np.float64]:
    """Power quantity in dB: ``10 * log10(max(pxx / ref, floor))``.

    The ratio ``pxx / ref`` is clipped below at ``floor`` (default 1e-30, i.e.
    -300 dB re ``ref``) so zeros (and negative values) give a finite level.
    NaN propagates.

    Raises:
        ValueError: ``ref`` or ``floor`` not finite and > 0.
    """
    ref_f = float(ref)
    floor_f = float(floor)
    if not (np.isfinite(ref_f) and ref_f > 0.0):
        raise ValueError(f"ref must be finite and > 0, got {ref}")
    if not (np.isfinite(floor_f) and floor_f > 0.0):
        raise ValueError(f"floor must be finite and > 0, got {floor}")
    ratio = np.asarray(pxx, dtype=float) / ref_f
    return 10.0 * np.log10(np.maximum(ratio, floor_f))


def _refined(f: NDArray[np.float64], p: NDArray[np.float64], k: int, refine: bool) -> Mode:
    if refine and 0 < k < p.size - 1:
        a, b, c = p[k - 1], p[k], p[k + 1]
        curvature = a - 2.0 * b + c
        if b >= a and b >= c and curvature < 0.0:
            delta = 0.5 * (a - c) / curvature
            freq = f[k] + delta * 0.5 * (f[k + 1] - f[k - 1])
            return Mode(float(freq), float(b - 0.25 * (a - c) * delta))
    return Mode(float(f[k]), float(p[k]))


def find_modes(
    f: ArrayLike,
    pxx_db: ArrayLike,
    n: int = 3,
    *,
    fmin: float = 0.5,
    fmax: float | None = None,
    ref_freqs: Sequence[float] | None = None,
    window_hz: float = 0.5,
    refine: bool = True,
    min_prominence_db: float | None = None,
    rank: str = "prominence",
    min_separation_hz: float | None = None,
) -> list[Mode]:
    """Dominant spectral peaks of a PSD given in dB.

    Without ``ref_freqs``: the ``n`` most prominent local maxima
    (``scipy.signal.find_peaks`` prominence, computed on the whole spectrum)
    with ``fmin <= f <= fmax``, returned sorted by frequency and padded with
    ``Mode(nan, nan)`` up to length ``n``.

    With ``ref_freqs``: one Mode per reference frequency [Hz], the largest
    ``pxx_db`` within ``±window_hz`` of it (``n``, ``fmin``, ``fmax`` and
    ``min_prominence_db`` are ignored); ``Mode(nan, nan)`` if the reference is
    NaN or no bin lies in the window. This compares runs at the same modes.

    With ``refine`` a parabola is fitted through the dB values of the peak
    bin and its two neighbours (uniform bin spacing assumed); its vertex gives
    the frequency and level (applied only to interior bins that are local
    maxima, so the shift is at most half a bin).

    Args:
        f: frequencies [Hz], 1-D, strictly increasing.
        pxx_db: PSD levels [dB], same length as ``f``.
        n: number of peaks to return (>= 0).
        fmin, fmax: search range [Hz] (``fmax`` None -> no upper limit).
        ref_freqs: reference mode frequencies [Hz].
        window_hz: half-width of the search window around each reference [Hz].
        refine: enable parabolic refinement.
        min_prominence_db: minimum prominence [dB] for a peak to count.
        rank: ``"prominence"`` keeps the most prominent peaks, ``"level"``
            the highest ones.
        min_separation_hz: peaks closer than this [Hz] to a higher one are
            dropped (``scipy.signal.find_peaks`` ``distance``).

    Raises:
        ValueError: malformed ``f``/``pxx_db``, ``n < 0`` or ``window_hz <= 0``.
    """
    f_arr = _as_1d("f", f)
    p_arr = _as_1d("pxx_db", pxx_db)
    _check_time(f_arr, p_arr.size, "pxx_db", "f")

    if ref_freqs is not None:
        if not (np.isfinite(window_hz) and window_hz > 0.0):
            raise ValueError(f"window_hz must be finite and > 0, got {window_hz}")
        modes = []
        for fr in ref_freqs:
            fr = float(fr)
            if np.isnan(fr):
                modes.append(_NAN_MODE)
                continue
            idx = np.flatnonzero(
                (np.abs(f_arr - fr) <= window_hz) & ~np.isnan(p_arr)
            )
            if idx.size == 0:
                modes.append(_NAN_MODE)
                continue
            k = int(idx[np.argmax(p_arr[idx])])
            modes.append(_refined(f_arr, p_arr, k, refine))
        return modes

    if int(n) != n or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n}")
    n = int(n)
    if rank not in ("prominence", "level"):
        raise ValueError(f"rank must be 'prominence' or 'level', got {rank!r}")
    distance = None
    if min_separation_hz is not None and f_arr.size > 1:
        distance = max(1.0, float(min_separation_hz) / float(f_arr[1] - f_arr[0]))
    peaks, props = signal.find_peaks(
        p_arr, prominence=(min_prominence_db, None), distance=distance
    )
    in_range = f_arr[peaks] >= fmin
    if fmax is not None:
        in_range &= f_arr[peaks] <= fmax
    peaks = peaks[in_range]
    key = props["prominences"][in_range] if rank == "prominence" else p_arr[peaks]
    chosen = peaks[np.argsort(-key, kind="stable")[:n]]
    modes = [_refined(f_arr, p_arr, int(k), refine) for k in np.sort(chosen)]
    return modes + [_NAN_MODE] * (n - len(modes))
