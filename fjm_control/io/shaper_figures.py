"""Figures for the input-shaper module (matplotlib is imported lazily, Agg backend)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from fjm_control.core.shapers import SHAPERS, robustness_curve

__all__ = ["DEFAULT_RATIOS", "write_robustness_figure"]

DEFAULT_RATIOS = np.linspace(0.5, 1.5, 201)
"""Default true/design frequency ratios, -50 % ... +50 % frequency error."""
DEFAULT_RATIOS.setflags(write=False)


def write_robustness_figure(
    path: str | os.PathLike[str],
    wn: float,
    zeta: float,
    ratios: ArrayLike = DEFAULT_RATIOS,
) -> Path:
    """Write a PNG of residual vibration (%) versus omega/omega_n for every registered shaper.

    ``wn`` is the design natural frequency in rad/s, ``zeta`` the damping ratio;
    each shaper is designed at (wn, zeta) with default parameters; shapers whose
    ``zeta_range`` excludes ``zeta`` are omitted.  Returns the path.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    r = np.asarray(ratios, dtype=float)
    z = float(zeta)
    names = [n for n, sd in SHAPERS.items() if sd.zeta_range[0] <= z <= sd.zeta_range[1]]
    if not names:
        raise ValueError(f"zeta={zeta!r} is outside the zeta_range of every registered shaper")
    curves = {n: robustness_curve(n, wn, z, r) for n in names}
    out = Path(path)
    fig = Figure(figsize=(7.0, 4.5), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    for name, v in curves.items():
        ax.plot(r, 100.0 * v, label=name.upper(), linewidth=1.5)
    ax.axhline(5.0, color="0.3", linestyle="--", linewidth=1.0, label="5 % tolerance")
    ax.axvline(1.0, color="0.6", linestyle=":", linewidth=1.0)
    ax.set_xlim(float(r.min()), float(r.max()))
    ax.set_ylim(0.0, 1.3 * 100.0 * max(float(np.max(v)) for v in curves.values()))
    ax.set_xlabel(r"frequency ratio $\omega/\omega_n$ (-)")
    ax.set_ylabel("residual vibration (% of unshaped)")
    ax.set_title(rf"Shaper robustness, design $\omega_n$ = {wn:g} rad/s, $\zeta$ = {zeta:g}")
    top = ax.secondary_xaxis(
        "top", functions=(lambda x: 100.0 * (x - 1.0), lambda e: 1.0 + e / 100.0)
    )
    top.set_xlabel("frequency error (%)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", fontsize="small", ncol=3)
    fig.tight_layout()
    fig.savefig(out, format="png")
    return out
