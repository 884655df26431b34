"""The calibrated configurations: the output of ``fjm calibrate`` (docs/reproduction.md).

The defaults of the ``nc_flc`` and ``zvdd_shaper`` nodes and of the offline loop.
Regenerate with ``fjm calibrate`` (seeded; it prints these numbers as JSON) and
copy the result here. Values are kept to the digits the search printed, so a
re-run reproduces the tables in docs/reproduction.md exactly.
"""

from __future__ import annotations

import math

from fjm_control.core.controllers import NCFLCConfig
from fjm_control.core.shapers import ShaperConfig

NC_FLC_CALIBRATED = NCFLCConfig(
    alpha_range=0.09753687655846334,
    alpha_rate_range=8.562968449098578,
    voltage_range=220.9944434454925,
    inner=0.653780269312657,
    outer=0.7780307929377333,
    sign=1.0,
    rate="measured",
    rate_filter_tau=0.0,
)
"""Best of ``fjm calibrate --seed 1`` (objective ``targets``; about 5 min on one core)."""

NC_FLC_ALTERNATIVES: dict[str, NCFLCConfig] = {
    "paper_score": NCFLCConfig(
        alpha_range=0.19488201434097027, alpha_rate_range=48.798807658073905,
        voltage_range=532.2002460399187, inner=0.3074250693871664, outer=0.38424085758469273,
        sign=1.0, rate="measured",
    ),
    "rise_first": NCFLCConfig(
        alpha_range=0.23830623227485281, alpha_rate_range=8.871546252593246,
        voltage_range=411.2674995943118, inner=0.3660469090406064, outer=0.5689669856280031,
        sign=1.0, rate="difference", rate_filter_tau=0.0016026480229197199,
    ),
}
"""Other optima, for docs/reproduction.md: ``paper_score`` minimises the paper-distance
``score`` (random search + Nelder-Mead, seed 1); ``rise_first`` is the smallest deflection
found with the rise time inside its target (a constrained probe of the calibration study)."""

SHAPER_CALIBRATED = ShaperConfig(shaper="zvdd", wn=2.0 * math.pi * 2.95, zeta=0.01)
"""ZVDD at the PD-FLC closed-loop mode (2.95 Hz, zeta 0.01): the best of the (f_n, zeta) grid."""
