"""Recordings and free decays shared by the identification tests (mode, model, ranking, parameter file)."""

from __future__ import annotations

import math

import numpy as np

from fjm_control.core.shapers import ShaperConfig
from fjm_control.offline.closed_loop import simulate

ENCODER_Q = 2.0 * math.pi / 4096
"""srv02 publishes 4096-count encoder angles; Run.x is the true state, so quantise it."""
RESIDUAL_FROM_S = 2.0
"""Residual vibration is alpha's rms from here on: after the longest shaper (ZVDDD, 0.68 s)."""


def damped(t: np.ndarray, wn: float, zeta: float, amp: float = 0.2, phase: float = 0.3,
           offset: float = 0.05) -> np.ndarray:
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    return amp * np.exp(-zeta * wn * t) * np.cos(wd * t + phase) + offset


def recorded(prof: str, duration: float, reference=None, scheme: str = "pd_flc",
             shaper: ShaperConfig | None = None):
    """(t, alpha, theta, reference) as the plant publishes them."""
    run = simulate(scheme, prof=prof, duration=duration, reference=reference, shaper=shaper)
    al, th = run.alpha, run.theta
    if prof == "srv02":
        al = ENCODER_Q * np.round(al / ENCODER_Q)
        th = ENCODER_Q * np.round(th / ENCODER_Q)
    return run.t, al, th, run.reference


def residual_rms(prof: str, shaper: ShaperConfig | None) -> float:
    scheme = "pd_flc_is" if shaper is not None else "pd_flc"
    run = simulate(scheme, prof=prof, duration=6.0, shaper=shaper)
    late = run.t >= RESIDUAL_FROM_S
    return float(np.sqrt(np.mean(run.alpha[late] ** 2)))
