"""Offline closed loop of any scheme, built from the same core objects as the nodes.

One sample ``k`` (period ``dt``): the sensor reads ``x_k``; the reference
(shaped for PD-FLC-IS) and the controllers produce voltages; their sum is the
command; the plant holds the command of sample ``k - delay`` through
``[t_k, t_k+1)``. ``delay=0`` is the ideal loop of the paper's Simulink model;
``delay=1`` is what a ROS graph has when the command answering a sample
arrives after that sample was taken.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from fjm_plant_sim.model import Plant, Profile, Sensor, profile

from fjm_control.core import paper, schemes
from fjm_control.core.calibrated import NC_FLC_CALIBRATED, SHAPER_CALIBRATED
from fjm_control.core.controllers import NCFLC, PDFLC, NCFLCConfig, PDFLCConfig
from fjm_control.core.reference import StepSchedule
from fjm_control.core.shapers import ShaperConfig

@dataclasses.dataclass(frozen=True)
class Run:
    """Recorded closed-loop arrays, one row per sample; angles rad, voltages V."""

    scheme: str
    t: np.ndarray
    x: np.ndarray
    reference: np.ndarray
    shaped_reference: np.ndarray
    u_pd: np.ndarray
    u_nc: np.ndarray
    u_applied: np.ndarray

    @property
    def theta(self) -> np.ndarray:
        return self.x[:, 0]

    @property
    def alpha(self) -> np.ndarray:
        return self.x[:, 1]


def simulate(
    scheme: str,
    *,
    prof: Profile | str = "paper",
    duration: float = 5.0,
    dt: float = 1e-3,
    step_deg: float = paper.STEP_DEG,
    reference: Callable[[float], float] | None = None,
    pd: PDFLCConfig | None = None,
    nc: NCFLCConfig | None = None,
    shaper: ShaperConfig | None = None,
    delay: int = 0,
    nc_lag: int = 0,
    x0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
) -> Run:
    """Run ``scheme`` for ``duration`` s at period ``dt`` s and return the recorded arrays.

    ``pd``, ``nc`` and ``shaper`` default to what the nodes run: ``PDFLCConfig()`` and the
    calibrated configurations of :mod:`fjm_control.core.calibrated`. ``delay`` (samples) delays
    the summed voltage; ``nc_lag`` (samples) further delays the nc-FLC term alone, as the mixer's
    ``primary`` policy does when nc_flc answers after pd_flc (its last answer is held), and the
    recorded nc term is the one applied.
    """
    record = schemes.get(scheme)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be finite and > 0 s, got {duration!r}")
    if not (isinstance(delay, int) and delay >= 0):
        raise ValueError(f"delay must be an integer number of samples >= 0, got {delay!r}")
    if not (isinstance(nc_lag, int) and nc_lag >= 0):
        raise ValueError(f"nc_lag must be an integer number of samples >= 0, got {nc_lag!r}")
    prof = profile(prof) if isinstance(prof, str) else prof
    plant = Plant(prof, dt)
    sensor = Sensor(prof.sensor)
    ref = reference if reference is not None else StepSchedule.from_degrees([0.0], [step_deg])
    pd_ctl = PDFLC(pd)
    nc_ctl = NCFLC(nc if nc is not None else NC_FLC_CALIBRATED) if record.has("nc_flc") else None
    shp = None
    if record.shaped:
        shp = (shaper if shaper is not None else SHAPER_CALIBRATED).streaming(dt)
    n = int(round(duration / dt)) + 1
    rows: list[tuple[float, ...]] = []
    append = rows.append
    pending = [0.0] * delay
    nc_pending = [0.0] * nc_lag
    exact = sensor.exact
    step = plant.step
    pd_call = pd_ctl.__call__
    nc_call = nc_ctl.__call__ if nc_ctl is not None else None
    x = tuple(float(v) for v in x0)
    for k in range(n):
        th, al, thd, ald = x if exact else sensor(x)
        r = ref(k * dt)
        rs = shp(r) if shp is not None else r
        upd = pd_call(rs, th, dt, thd)
        unc = nc_call(al, dt, ald) if nc_call is not None else 0.0
        if nc_lag:
            nc_pending.append(unc)
            unc = nc_pending.pop(0)
        u = upd + unc
        if delay:
            pending.append(u)
            u = pending.pop(0)
        xn = step(x, u)
        append((*x, r, rs, upd, unc, plant.last_applied))
        x = xn
    data = np.array(rows)
    return Run(scheme, np.arange(n) * dt, data[:, :4], data[:, 4], data[:, 5], data[:, 6],
               data[:, 7], data[:, 8])
