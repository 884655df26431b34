"""The deflection mode the model predicts for a recorded closed loop (:func:`model_mode`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from fjm_plant_sim.model import Plant, Profile, profile

from fjm_control.core import schemes
from fjm_control.offline.closed_loop import simulate
from fjm_control.core.calibrated import NC_FLC_CALIBRATED
from fjm_control.core.controllers import NCFLC, PDFLC, NCFLCConfig, PDFLCConfig
from fjm_control.offline.free_oscillation import HUB_HELD_RATIO
from fjm_control.offline.numbers import finite_real

FloatArray = NDArray[np.float64]
_NAN = float("nan")
MODEL_PERTURBATION = 1e-7
"""Initial deflection (rad) of the small-signal model run: PD-FLC inputs ~1e-7 of the universe."""
MODEL_HORIZON_S = 4.0
MODEL_GROWTH_LIMIT = 1e3
"""Small-signal loop counts as unstable once a state grows past this multiple of the start."""
SELF_SIMILAR = 1e-3
"""Period and amplitude ratio of the last two small-signal cycles agree to this (paper: 1e-5)."""
MODEL_CHECK_S = 5.0
HUB_CHECK_FROM_S = 1.0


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


def _small_signal_run(prof: Profile, scheme: str, dt: float, delay: int, pd: PDFLCConfig | None,
                      nc: NCFLCConfig | None, eps: float, horizon: float
                      ) -> tuple[FloatArray, int | None]:
    """Closed loop from an ``eps`` rad deflection with the voltage limit removed, as in
    closed_loop.simulate with exact sensors. Returns (x rows, blow-up sample or None)."""
    plant = Plant(dataclasses.replace(prof, voltage_limit=None), dt)
    pd_ctl = PDFLC(pd)
    nc_ctl = NCFLC(nc if nc is not None else NC_FLC_CALIBRATED) if schemes.get(scheme).has("nc_flc") else None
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
    schemes.get(scheme)
    dt = finite_real("dt", dt)
    if dt <= 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    if not (isinstance(delay, int) and delay >= 0):
        raise ValueError(f"delay must be an integer number of samples >= 0, got {delay!r}")
    eps = finite_real("perturbation", perturbation)
    horizon = finite_real("horizon", horizon)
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
