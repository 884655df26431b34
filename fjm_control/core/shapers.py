"""Input shapers for a lightly damped vibration mode: registry, analysis, streaming.

Units: natural frequency ``wn`` in rad/s, damping ratio ``zeta`` dimensionless,
impulse times ``T`` in seconds, control period ``dt`` in seconds.  Every shaper
is an impulse train ``(A, T)`` with ``sum(A) == 1``, ``T[0] == 0`` and ``T``
increasing; shaping a reference means convolving it with that train.

Shaper definitions are pure data: each design function maps ``(wn, zeta)`` to
``(A, T)`` and the :data:`SHAPERS` table carries the admissible damping range
and extra parameters, which :func:`design` uses for validation.

References
----------
* N. C. Singer, W. P. Seering, "Preshaping command inputs to reduce system
  vibration", ASME J. Dyn. Sys. Meas. Control 112(1):76-82, 1990 (ZV, ZVD and
  the derivative-constraint family).
* W. Singhose, W. Seering, N. Singer, "Residual vibration reduction using
  vector diagrams to generate shaped inputs", ASME J. Mech. Design
  116(2):654-659, 1994 (extra-insensitive shaper).
* W. Singhose, S. Derezinski, N. Singer, "Extra-insensitive input shapers for
  controlling flexible spacecraft", AIAA J. Guidance Control Dyn.
  19(2):385-391, 1996; W. Singhose, W. Seering, N. Singer, "Vibration
  reduction using multi-hump input shapers", ASME J. Dyn. Sys. Meas. Control
  119(2):320-326, 1997; W. Singhose, "Command shaping for flexible systems:
  a review of the first 50 years", Int. J. Precis. Eng. Manuf. 10(4):153-168,
  2009 (damped EI curve fits).
* "Non-collocated Fuzzy Logic and Input Shaping Control Strategy for Elastic
  Joint Manipulator", eq. (4) (positive ZVDD shaper used by this package).

One module of about 700 lines: the registry is data, and each record's design formula, its
source and the analysis every consumer runs on it (residual vibration, sensitivity, streaming)
sit beside it, so that a shaper is added in one place.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import fsolve

from fjm_control.core.params import check, spec

__all__ = [
    "DEFAULT_VTOL",
    "ParamSpec",
    "ShaperConfig",
    "ShaperDef",
    "SHAPERS",
    "StreamingShaper",
    "design",
    "duration",
    "ei_published_fit",
    "residual_vibration",
    "robustness_curve",
    "shaper_names",
]

FloatArray = NDArray[np.float64]
DesignFn = Callable[..., tuple[FloatArray, FloatArray]]
_Amp3 = tuple[float, float, float]
_Taps = tuple[tuple[int, float], ...]

DEFAULT_VTOL = 0.05
"""Default EI vibration tolerance (fraction of the unshaped residual, 5 %)."""

_SUM_TOL = 1e-6
_SNAP_TOL = 1e-9
_MAX_HISTORY = 1_000_000


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return x


def _check_wn(wn: Any) -> float:
    x = _real("wn", wn)
    if x <= 0.0:
        raise ValueError(f"wn must be > 0 rad/s, got {x!r}")
    return x


def _check_zeta(zeta: Any) -> float:
    x = _real("zeta", zeta)
    if not 0.0 <= x < 1.0:
        raise ValueError(f"zeta must be in [0, 1), got {x!r}")
    return x


def _check_impulses(A: ArrayLike, T: ArrayLike) -> tuple[FloatArray, FloatArray]:
    try:
        a = np.asarray(A, dtype=float)
        t = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"A and T must be numeric sequences: {exc}") from None
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"A must be a non-empty 1-D sequence, got shape {a.shape}")
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"T must be a non-empty 1-D sequence, got shape {t.shape}")
    if a.size != t.size:
        raise ValueError(f"A and T must have the same length, got len(A)={a.size}, len(T)={t.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"A must be finite, got {a.tolist()}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"T must be finite, got {t.tolist()}")
    if np.any(t < 0.0):
        raise ValueError(f"T must be >= 0 s, got {t.tolist()}")
    return a, t


def _damped(wn: float, zeta: float) -> tuple[float, float]:
    """Return (wd in rad/s, H = exp(-zeta*pi/sqrt(1-zeta^2)))."""
    root = math.sqrt(1.0 - zeta * zeta)
    return wn * root, math.exp(-zeta * math.pi / root)


def _normalised(a: Iterable[float], t: Iterable[float]) -> tuple[FloatArray, FloatArray]:
    amp = np.asarray(list(a), dtype=float)
    return amp / math.fsum(amp), np.asarray(list(t), dtype=float)


def _binomial(wn: float, zeta: float, order: int) -> tuple[FloatArray, FloatArray]:
    wd, h = _damped(wn, zeta)
    n = order + 1
    return _normalised(
        (math.comb(order, i) * h**i for i in range(n)),
        (i * math.pi / wd for i in range(n)),
    )


def zv(wn: float, zeta: float) -> tuple[FloatArray, FloatArray]:
    """ZV shaper: A = [1, H]/(1+H), T = [0, pi/wd] s."""
    return _binomial(wn, zeta, 1)


def zvd(wn: float, zeta: float) -> tuple[FloatArray, FloatArray]:
    """ZVD shaper: A = [1, 2H, H^2]/(1+H)^2, T = k*pi/wd s, k = 0..2."""
    return _binomial(wn, zeta, 2)


def zvdd(wn: float, zeta: float) -> tuple[FloatArray, FloatArray]:
    """Positive ZVDD shaper, paper eq. (4).

    t = 0, pi/wd, 2pi/wd, 3pi/wd (s); A = [1, 3H, 3H^2, H^3]/(1+3H+3H^2+H^3);
    H = exp(-zeta*pi/sqrt(1-zeta^2)); wd = wn*sqrt(1-zeta^2) (rad/s).
    """
    wd, h = _damped(wn, zeta)
    amp = (1.0, 3.0 * h, 3.0 * h * h, h * h * h)
    times = (0.0, math.pi / wd, 2.0 * math.pi / wd, 3.0 * math.pi / wd)
    return _normalised(amp, times)


def zvddd(wn: float, zeta: float) -> tuple[FloatArray, FloatArray]:
    """ZVDDD shaper: A = [1, 4H, 6H^2, 4H^3, H^4]/(1+H)^4, T = k*pi/wd s, k = 0..4."""
    return _binomial(wn, zeta, 4)


def _ei_fit_normalised(zeta: float, vtol: float) -> tuple[_Amp3, float, float]:
    """Singhose damped EI curve fit for wn = 1 rad/s: ((A1, A2, A3), t2 s, t3 s)."""
    v, z = vtol, zeta
    a1 = 0.24968 + 0.24961 * v + (0.80008 + 1.23328 * v) * z + (0.49599 + 3.17316 * v) * z * z
    a3 = 0.25149 + 0.21474 * v + (-0.83249 + 1.41498 * v) * z + (0.85181 - 4.90094 * v) * z * z
    t2_frac = (
        0.4999
        + (0.46159 + 8.57843 * v) * v * z
        + (4.26169 - 108.644 * v) * v * z * z
        + (1.75601 + 336.989 * v) * v * z**3
    )
    period = 2.0 * math.pi / math.sqrt(1.0 - z * z)
    return (a1, 1.0 - a1 - a3, a3), t2_frac * period, period


def ei_published_fit(
    wn: float, zeta: float, vtol: float | None = None
) -> tuple[FloatArray, FloatArray]:
    """Published EI curve fit (Singhose 1996/1997; Singhose 2009, table of EI fits).

    A1 = 0.24968 + 0.24961 V + (0.80008 + 1.23328 V) z + (0.49599 + 3.17316 V) z^2,
    A3 = 0.25149 + 0.21474 V + (-0.83249 + 1.41498 V) z + (0.85181 - 4.90094 V) z^2,
    A2 = 1 - A1 - A3,
    t2 = Td [0.4999 + (0.46159 + 8.57843 V) V z + (4.26169 - 108.644 V) V z^2
             + (1.75601 + 336.989 V) V z^3],
    t3 = Td = 2 pi / wd (s), with V = vtol, z = zeta.  Not validated; for
    zeta <= 0.3 its residual at wn deviates from vtol by up to 0.007 (absolute,
    vtol <= 0.1) and 0.012 (vtol = 0.2), hence the refinement in :func:`ei`.
    """
    v = vtol if vtol is not None else DEFAULT_VTOL
    amp, t2, t3 = _ei_fit_normalised(zeta, v)
    return _normalised(amp, (0.0, t2 / wn, t3 / wn))


def _cs(a: FloatArray, t: FloatArray, w: float, zeta: float) -> tuple[float, float]:
    wd = w * math.sqrt(1.0 - zeta * zeta)
    e = np.exp(zeta * w * t)
    return float(np.dot(a, e * np.cos(wd * t))), float(np.dot(a, e * np.sin(wd * t)))


@functools.lru_cache(maxsize=256)
def _ei_solve_normalised(zeta: float, vtol: float) -> tuple[_Amp3, float, float]:
    """EI shaper for wn = 1 rad/s satisfying the EI constraints to ~1e-12.

    Unknowns A1, A2, t2, w_lo, w_hi (A3 = 1 - A1 - A2, t3 = Td fixed);
    equations V(1) = vtol, C(w_lo) = S(w_lo) = 0, C(w_hi) = S(w_hi) = 0.
    """
    amp0, t2_0, t3 = _ei_fit_normalised(zeta, vtol)
    if zeta == 0.0:
        return ((1.0 + vtol) / 4.0, (1.0 - vtol) / 2.0, (1.0 + vtol) / 4.0), t3 / 2.0, t3
    a0 = np.asarray(amp0)
    t0 = np.array([0.0, t2_0, t3])
    lo_grid = np.linspace(0.3, 1.0, 701, endpoint=False)
    hi_grid = np.linspace(1.0, 2.5, 1501)[1:]
    w_lo0 = float(lo_grid[np.argmin(_residual_many(a0, t0, lo_grid, zeta))])
    w_hi0 = float(hi_grid[np.argmin(_residual_many(a0, t0, hi_grid, zeta))])

    def equations(x: FloatArray) -> list[float]:
        a1, a2, t2, w_lo, w_hi = (float(v) for v in x)
        a = np.array([a1, a2, 1.0 - a1 - a2])
        t = np.array([0.0, t2, t3])
        return [
            _residual_scalar(a, t, 1.0, zeta) - vtol,
            *_cs(a, t, w_lo, zeta),
            *_cs(a, t, w_hi, zeta),
        ]

    x0 = np.array([amp0[0], amp0[1], t2_0, w_lo0, w_hi0])
    sol = fsolve(equations, x0, xtol=1e-13, full_output=True)[0]
    a1, a2, t2, w_lo, w_hi = (float(v) for v in sol)
    amp = (a1, a2, 1.0 - a1 - a2)
    err = max(abs(e) for e in equations(sol))
    if not (
        err <= 1e-10
        and min(amp) > 0.0
        and 0.0 < t2 < t3
        and w_lo < 1.0 - 1e-6
        and w_hi > 1.0 + 1e-6
    ):
        raise RuntimeError(
            f"EI design did not converge for zeta={zeta!r}, vtol={vtol!r} "
            f"(constraint error {err:.3g}, A={amp}, t2={t2:.6g}, zeros at {w_lo:.4g}, {w_hi:.4g})"
        )
    return amp, t2, t3


def ei(wn: float, zeta: float, vtol: float | None = None) -> tuple[FloatArray, FloatArray]:
    """Extra-insensitive shaper, 3 impulses, T = [0, t2, Td] s with Td = 2 pi/wd.

    zeta = 0: closed form A = [(1+V)/4, (1-V)/2, (1+V)/4], T = [0, pi/wn, 2 pi/wn].
    zeta > 0: the published curve fit (:func:`ei_published_fit`) is refined with
    scipy.optimize.fsolve so that the EI constraints hold exactly: residual
    vibration at wn equals vtol and is zero at one frequency below and one above
    wn, with t3 = Td as in the published fit.  ``vtol`` is a fraction (0.05 = 5 %).
    """
    v = vtol if vtol is not None else DEFAULT_VTOL
    amp, t2, t3 = _ei_solve_normalised(float(zeta), float(v))
    return _normalised(amp, (0.0, t2 / wn, t3 / wn))


@dataclass(frozen=True)
class ParamSpec:
    """Extra numeric design parameter: default and closed admissible range [low, high]."""

    name: str
    default: float
    low: float
    high: float
    description: str = ""


@dataclass(frozen=True)
class ShaperDef:
    """Registry entry: a pure design function ``(wn rad/s, zeta, **params) -> (A, T s)``.

    ``zeta_range`` is the closed admissible damping interval [low, high], high < 1.
    """

    name: str
    design: DesignFn
    zeta_range: tuple[float, float] = field(default=(0.0, 0.99), kw_only=True)
    source: str = field(kw_only=True)
    description: str = field(kw_only=True)
    n_impulses: int = field(kw_only=True)
    params: tuple[ParamSpec, ...] = field(default=(), kw_only=True)

    def __post_init__(self) -> None:
        low, high = self.zeta_range
        if not 0.0 <= low < high < 1.0:
            raise ValueError(
                f"zeta_range must satisfy 0 <= low < high < 1, got {self.zeta_range!r}"
            )
        if self.n_impulses < 1:
            raise ValueError(f"n_impulses must be >= 1, got {self.n_impulses!r}")

    def param(self, name: str) -> ParamSpec | None:
        """Return the named extra parameter spec, or None."""
        for p in self.params:
            if p.name == name:
                return p
        return None


_FAMILY = (
    "Singer & Seering 1990 (ASME JDSMC 112:76-82); binomial family "
    "[1, H]^(*n) of Singhose (Singhose 2009 review)"
)

SHAPERS: dict[str, ShaperDef] = {
    d.name: d
    for d in (
        ShaperDef(
            "zv",
            zv,
            source="Singer & Seering 1990 (ZV); Smith 1957 posicast",
            description="zero vibration, 2 impulses, duration pi/wd",
            n_impulses=2,
        ),
        ShaperDef(
            "zvd",
            zvd,
            source="Singer & Seering 1990 (ZVD)",
            description="zero vibration and derivative, 3 impulses, duration 2pi/wd",
            n_impulses=3,
        ),
        ShaperDef(
            "zvdd",
            zvdd,
            source=(
                "paper eq. (4): 'Non-collocated Fuzzy Logic and Input Shaping Control "
                "Strategy for Elastic Joint Manipulator'; " + _FAMILY
            ),
            description="positive ZVDD, 4 impulses, duration 3pi/wd",
            n_impulses=4,
        ),
        ShaperDef(
            "zvddd",
            zvddd,
            source="binomial extension of Singer & Seering 1990; " + _FAMILY,
            description="zero vibration and three derivatives, 5 impulses, duration 4pi/wd",
            n_impulses=5,
        ),
        ShaperDef(
            "ei",
            ei,
            zeta_range=(0.0, 0.3),
            source=(
                "Singhose, Seering & Singer 1994 (ASME J. Mech. Des. 116:654-659); "
                "damped fits: Singhose, Derezinski & Singer 1996 (JGCD 19:385-391), "
                "Singhose, Seering & Singer 1997 (ASME JDSMC 119:320-326), "
                "Singhose 2009 review; refined numerically (scipy fsolve)"
            ),
            description="extra-insensitive, 3 impulses, duration 2pi/wd, V(wn) = vtol",
            n_impulses=3,
            params=(
                ParamSpec(
                    "vtol",
                    DEFAULT_VTOL,
                    0.005,
                    0.2,
                    "vibration tolerance at wn, fraction of unshaped residual",
                ),
            ),
        ),
    )
}
"""Shaper registry, keyed by name."""


def shaper_names() -> tuple[str, ...]:
    """Registered shaper names in registry order."""
    return tuple(SHAPERS)


def _lookup(name: Any) -> ShaperDef:
    known = ", ".join(SHAPERS)
    if not isinstance(name, str) or name not in SHAPERS:
        raise ValueError(f"name: unknown shaper {name!r}; known shapers: {known}")
    return SHAPERS[name]


def _validated(
    name: Any, wn: Any, zeta: Any, kw: Mapping[str, Any]
) -> tuple[ShaperDef, float, float, dict[str, float]]:
    sd = _lookup(name)
    w = _check_wn(wn)
    low, high = sd.zeta_range
    z = _real("zeta", zeta)
    if not low <= z <= high:
        raise ValueError(f"zeta must be in [{low}, {high}] for shaper {sd.name!r}, got {z!r}")
    params: dict[str, float] = {}
    for key, value in kw.items():
        spec = sd.param(key)
        if spec is None:
            allowed = ", ".join(p.name for p in sd.params) or "none"
            raise ValueError(
                f"{key}: shaper {sd.name!r} has no parameter {key!r}; allowed parameters: {allowed}"
            )
        if value is None:
            continue
        x = _real(key, value)
        if not spec.low <= x <= spec.high:
            raise ValueError(
                f"{key} must be in [{spec.low}, {spec.high}] for shaper {sd.name!r}, got {x!r}"
            )
        params[key] = x
    return sd, w, z, params


def design(name: str, wn: float, zeta: float, **kw: float) -> tuple[FloatArray, FloatArray]:
    """Validated shaper design: ``(A, T)`` with A summing to 1 and T in s.

    ``wn`` in rad/s (finite, > 0); ``zeta`` within the shaper's ``zeta_range``;
    extra keyword parameters (e.g. ``vtol`` for ``"ei"``) within their ranges.
    Raises ValueError naming the offending parameter, its value and the range.
    """
    sd, w, z, params = _validated(name, wn, zeta, kw)
    return sd.design(w, z, **params)


@dataclasses.dataclass(frozen=True)
class ShaperConfig:
    """Shaper of PD-FLC-IS: ``shaper`` (registry name), ``wn`` (rad/s), ``zeta`` (1).

    The parameters of the ``zvdd_shaper`` node and of the offline loop; the
    calibrated design point is ``fjm_control.core.calibrated.SHAPER_CALIBRATED``.
    """

    shaper: str = spec(dataclasses.MISSING, choices=tuple(SHAPERS), doc="shaper in the registry")
    wn: float = spec(dataclasses.MISSING, 1e-3, 1e4, unit="rad/s", doc="design natural frequency")
    zeta: float = spec(dataclasses.MISSING, 0.0, 0.99, unit="1", doc="design damping ratio")

    def __post_init__(self) -> None:
        check(self)
        design(self.shaper, self.wn, self.zeta)

    def impulses(self) -> tuple[FloatArray, FloatArray]:
        """``(A, T s)`` of this design."""
        return design(self.shaper, self.wn, self.zeta)

    def streaming(self, dt: float, initial: float = 0.0) -> StreamingShaper:
        """A :class:`StreamingShaper` of this design at period ``dt`` s."""
        return StreamingShaper.from_design(self.shaper, self.wn, self.zeta, dt, initial=initial)


def _residual_scalar(a: FloatArray, t: FloatArray, w: float, zeta: float) -> float:
    s = complex(zeta, math.sqrt(1.0 - zeta * zeta))
    z = np.exp(s * w * (t - t.max()))
    return float(abs(np.dot(a, z)))


def _residual_many(a: FloatArray, t: FloatArray, w: FloatArray, zeta: float) -> FloatArray:
    s = complex(zeta, math.sqrt(1.0 - zeta * zeta))
    phase = np.exp(s * np.multiply.outer(w, t - t.max()))
    return np.abs(phase @ a)


def residual_vibration(A: ArrayLike, T: ArrayLike, wn: float, zeta: float) -> float:
    """Residual vibration of a mode (wn rad/s, zeta) after the impulse train (A, T s).

    Returned as a FRACTION of the residual of a single unit impulse (0.05 = 5 %):
    V = exp(-zeta wn t_N) sqrt(C^2 + S^2), C = sum A_i exp(zeta wn t_i) cos(wd t_i),
    S = sum A_i exp(zeta wn t_i) sin(wd t_i), t_N = max(T), wd = wn sqrt(1-zeta^2).
    Evaluated in the equivalent overflow-free form
    |sum A_i exp((zeta + j sqrt(1-zeta^2)) wn (t_i - t_N))|.
    """
    a, t = _check_impulses(A, T)
    return _residual_scalar(a, t, _check_wn(wn), _check_zeta(zeta))


def robustness_curve(
    name: str, wn: float, zeta: float, ratios: ArrayLike, **kw: float
) -> FloatArray:
    """Residual vibration (fraction) versus true/design frequency ratio.

    The shaper ``name`` is designed at ``wn`` rad/s and ``zeta``; entry k is the
    residual when the true mode is ``ratios[k] * wn`` with the same damping.
    """
    sd, w, z, params = _validated(name, wn, zeta, kw)
    try:
        r = np.asarray(ratios, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"ratios must be numeric: {exc}") from None
    if r.size == 0 or not np.all(np.isfinite(r)) or np.any(r <= 0.0):
        raise ValueError(f"ratios must be a non-empty array of finite values > 0, got {r!r}")
    a, t = sd.design(w, z, **params)
    return _residual_many(a, t, r * w, z)


def duration(A: ArrayLike, T: ArrayLike) -> float:
    """Added delay of the shaper in s: the last impulse time T[-1] (= max(T))."""
    _, t = _check_impulses(A, T)
    return float(t.max())


def _taps(a: FloatArray, t: FloatArray, dt: float) -> _Taps:
    acc: dict[int, float] = {}
    for amp, time in zip(a.tolist(), t.tolist()):
        d = time / dt
        k = round(d)
        if abs(d - k) <= _SNAP_TOL * max(1.0, d):
            acc[k] = acc.get(k, 0.0) + amp
        else:
            k0 = math.floor(d)
            frac = d - k0
            acc[k0] = acc.get(k0, 0.0) + amp * (1.0 - frac)
            acc[k0 + 1] = acc.get(k0 + 1, 0.0) + amp * frac
    return tuple((k, w) for k, w in sorted(acc.items()) if w != 0.0)


class StreamingShaper:
    """Causal sample-by-sample convolution of a reference with an impulse train.

    ``y[k] = sum_i A_i r[k - T_i/dt]`` with ``dt`` the control period in s; one
    call advances time by one sample.  An impulse at a fractional delay
    ``d = T_i/dt`` is split linearly between delays floor(d) and floor(d)+1 with
    weights (1 - frac) and frac, which keeps the weight sum and the time
    centroid sum A_i T_i exact; an impulse within 1e-9 samples of a grid point
    goes to that sample only.  Samples before the first call equal ``initial``.
    The history is a preallocated ring buffer of length max_delay/dt + 1.
    """

    __slots__ = (
        "_dt", "_initial", "_amps", "_times", "_taps", "_buf", "_size", "_head", "_count", "_fill"
    )

    def __init__(
        self,
        A: ArrayLike,
        T: ArrayLike,
        dt: float,
        initial: float = 0.0,
        *,
        max_delay: float | None = None,
    ) -> None:
        """A: amplitudes (sum 1 within 1e-6), T: impulse times >= 0 s, dt: period s.

        ``max_delay`` (s, optional) preallocates history for later :meth:`retune`
        calls to longer shapers.
        """
        step = _real("dt", dt)
        if step <= 0.0:
            raise ValueError(f"dt must be > 0 s, got {step!r}")
        self._dt = step
        self._initial = _real("initial", initial)
        a, t, taps = self._prepare(A, T)
        reserve = 0
        if max_delay is not None:
            md = _real("max_delay", max_delay)
            if md < 0.0:
                raise ValueError(f"max_delay must be >= 0 s, got {md!r}")
            reserve = self._samples_for(md)
        size = max(taps[-1][0], reserve) + 1
        self._amps, self._times, self._taps = a, t, taps
        self._size = size
        self._fill = self._initial
        self._buf: list[float] = [self._initial] * size
        self._head = 0
        self._count = 0

    def _samples_for(self, delay: float) -> int:
        n = math.ceil(delay / self._dt - _SNAP_TOL * max(1.0, delay / self._dt))
        if n > _MAX_HISTORY:
            raise ValueError(
                f"delay {delay!r} s at dt={self._dt!r} s needs {n} samples of history, "
                f"more than the limit of {_MAX_HISTORY}"
            )
        return n

    def _prepare(self, A: ArrayLike, T: ArrayLike) -> tuple[FloatArray, FloatArray, _Taps]:
        a, t = _check_impulses(A, T)
        total = math.fsum(a.tolist())
        if abs(total - 1.0) > _SUM_TOL:
            raise ValueError(f"A must sum to 1 (within {_SUM_TOL}), got sum(A)={total!r}")
        self._samples_for(float(t.max()))
        taps = _taps(a, t, self._dt)
        if not taps:
            raise ValueError("A must have at least one non-zero amplitude")
        return a.copy(), t.copy(), taps

    @classmethod
    def from_design(
        cls, name: str, wn: float, zeta: float, dt: float, initial: float = 0.0, **kw: float
    ) -> StreamingShaper:
        """Streaming shaper for ``design(name, wn, zeta, **kw)`` at period ``dt`` s."""
        a, t = design(name, wn, zeta, **kw)
        return cls(a, t, dt, initial=initial)

    def __call__(self, r: float) -> float:
        """Push one reference sample and return the shaped sample."""
        x = float(r)
        if not math.isfinite(x):
            raise ValueError(f"r must be finite, got {x!r}")
        buf = self._buf
        size = self._size
        head = self._head + 1
        if head == size:
            head = 0
        buf[head] = x
        self._head = head
        self._count += 1
        y = 0.0
        for delay, weight in self._taps:
            i = head - delay
            if i < 0:
                i += size
            y += weight * buf[i]
        return y

    def reset(self, initial: float | None = None) -> None:
        """Forget the history; past samples become ``initial`` (default: constructor value)."""
        value = _real("initial", initial) if initial is not None else self._initial
        self._fill = value
        self._buf = [value] * self._size
        self._head = 0
        self._count = 0

    def retune(self, A: ArrayLike, T: ArrayLike) -> None:
        """Switch to a new impulse train from the next sample on, keeping the history.

        The buffer grows when the new shaper is longer.  History is exact as long
        as no more samples have been pushed since the last reset than the old
        buffer held; otherwise samples older than the old buffer are taken equal
        to the oldest retained sample (use ``max_delay`` to avoid this).
        """
        a, t, taps = self._prepare(A, T)
        need = taps[-1][0] + 1
        if need > self._size:
            old, size, head = self._buf, self._size, self._head
            chron = [old[(head - age) % size] for age in range(size - 1, -1, -1)]
            missing = need - size
            lost = min(max(self._count - size, 0), missing)
            self._buf = [self._fill] * (missing - lost) + [chron[0]] * lost + chron
            self._size = need
            self._head = need - 1
        self._amps, self._times, self._taps = a, t, taps

    @property
    def dt(self) -> float:
        """Control period in s."""
        return self._dt

    @property
    def initial(self) -> float:
        """Value assumed for samples before the first call (constructor argument)."""
        return self._initial

    @property
    def amplitudes(self) -> FloatArray:
        """Impulse amplitudes (copy)."""
        return self._amps.copy()

    @property
    def times(self) -> FloatArray:
        """Impulse times in s (copy)."""
        return self._times.copy()

    @property
    def delay(self) -> float:
        """Added delay in s: the last impulse time."""
        return float(self._times.max())

    @property
    def taps(self) -> _Taps:
        """Effective taps as (delay in samples, weight), sorted by delay."""
        return self._taps

    @property
    def buffer_length(self) -> int:
        """Ring buffer length in samples."""
        return self._size

    def __repr__(self) -> str:
        return (
            f"StreamingShaper(A={self._amps.tolist()}, T={self._times.tolist()}, "
            f"dt={self._dt!r}, initial={self._initial!r})"
        )
