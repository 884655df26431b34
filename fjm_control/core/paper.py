"""Published reference numbers: Table IV and Section V of the paper, and the reproduction targets."""

from __future__ import annotations

TABLE_IV: dict[str, dict[str, object]] = {
    "pd_flc": {
        "rise_time_s": 0.222,
        "settling_time_s": 0.565,
        "overshoot_pct": 1.78,
        "max_abs_deflection_deg": 15.0,
        "modes": [(2.94, 32.38), (8.83, -12.08), (14.52, -26.52)],
    },
    "pd_flc_flc": {
        "rise_time_s": 0.215,
        "settling_time_s": 0.613,
        "overshoot_pct": 9.68,
        "max_abs_deflection_deg": None,
        "modes": [(None, 1.87), (None, -41.95), (None, -48.25)],
    },
    "pd_flc_is": {
        "rise_time_s": 0.469,
        "settling_time_s": 0.857,
        "overshoot_pct": 0.16,
        "max_abs_deflection_deg": None,
        "modes": [(None, 17.59), (None, -25.28), (None, -36.69)],
    },
}
"""Table IV (rise, settling, overshoot, mode levels in dB); mode frequencies and the
+-15 deg residual deflection of PD-FLC from the text of Section V. The paper gives
no deflection figure for the other schemes, only "two-fold" (PD-FLC-FLC) and
"four-fold" (PD-FLC-IS) improvements over PD-FLC."""

STEP_DEG = 50.0
"""Section V: the manipulator follows a 50 degree step."""

TIME_TOLERANCE = 0.15
"""Targets: rise and settling within +-15 % of Table IV."""

OVERSHOOT_TOLERANCE_PTS = {"pd_flc": 1.5, "pd_flc_flc": 3.0, "pd_flc_is": 1.5}
"""Targets: overshoot within these percentage points of Table IV."""

MODE_FREQ_TOLERANCE_HZ = 0.3
"""Targets: PD-FLC mode frequencies within +-0.3 Hz of 2.94 / 8.83 / 14.52 Hz."""

DEFLECTION_RATIO_MAX = {"pd_flc_flc": 0.5, "pd_flc_is": 0.25}
"""Targets: max residual deflection at most 1/2 (PD-FLC-FLC) and 1/4 (PD-FLC-IS) of PD-FLC's."""
