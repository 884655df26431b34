"""Every shaper of :data:`~fjm_control.core.shapers.SHAPERS` designed at an identified mode and
ranked by predicted residual vibration over its uncertainty band against added delay (in the
spirit of Klipper's ``calibrate_shaper``, which has no ZVDD)."""

from __future__ import annotations

import dataclasses

import numpy as np

from fjm_control.core.shapers import DEFAULT_VTOL, SHAPERS, design, duration, residual_vibration
from fjm_control.offline.numbers import finite_real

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
    w = finite_real("wn", wn)
    z = finite_real("zeta", zeta)
    sw = finite_real("wn_std", wn_std)
    sz = finite_real("zeta_std", zeta_std)
    k = finite_real("sigmas", sigmas)
    v = finite_real("vtol", vtol)
    bw = finite_real("min_wn_band", min_wn_band)
    bz = finite_real("min_zeta_band", min_zeta_band)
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
