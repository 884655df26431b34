"""The paper's two fuzzy controllers as small callables; time is an argument.

``PDFLC`` (Section IV-A) maps the hub-angle error and its rate to a voltage;
``NCFLC`` (Section IV-B) maps the deflection and its rate to a voltage. Each
is called once per sample with the sample period ``dt`` (s); neither reads a
clock. Inputs must be finite (``ValueError`` otherwise) and the output is
finite and within ``output_limit`` when it is > 0.
"""

from __future__ import annotations

import dataclasses
import math

from fjm_control.core.fuzzy import Mamdani
from fjm_control.core.params import check, replace, spec
from fjm_control.core.rulebases import nc_flc_rulebase, pd_flc_rulebase

RATE_MODES = ("difference", "measured")


def _limit(u: float, lim: float) -> float:
    if lim <= 0.0:
        return u
    return lim if u > lim else -lim if u < -lim else u


@dataclasses.dataclass(frozen=True)
class PDFLCConfig:
    """PD-FLC scaling (Section IV-A): ``u = k3 * FLC(k1 e, k2 de/dt)``."""

    k1: float = spec(0.552, -1e6, 1e6, unit="1/rad", doc="error scaling to the normalised universe")
    k2: float = spec(0.073, -1e6, 1e6, unit="s/rad", doc="error-rate scaling to the normalised universe")
    k3: float = spec(-985.0, -1e6, 1e6, unit="V", doc="output scaling from the normalised universe")
    rate: str = spec("difference", choices=RATE_MODES,
                     doc="de/dt from a backward difference of e, or -theta_dot measured")
    output_limit: float = spec(0.0, 0.0, 1e6, unit="V", doc="clamp on |u|; 0 = none")

    def __post_init__(self) -> None:
        check(self)


class PDFLC:
    """Collocated PD-type fuzzy controller: ``u = pd(r, theta, dt, theta_dot=None)`` in volts.

    ``e = r - theta`` (rad). With ``rate="difference"`` the rate is the
    backward difference of ``e`` (0 on the first call); with ``"measured"``
    it is ``-theta_dot`` (the reference treated as piecewise constant).
    """

    def __init__(self, config: PDFLCConfig | None = None) -> None:
        self.config = config if config is not None else PDFLCConfig()
        self.engine = Mamdani(pd_flc_rulebase())
        self._eval = self.engine.evaluate2
        self._e_prev: float | None = None

    def retune(self, **changes: float) -> None:
        """Replace configuration fields (validated); takes effect at the next call."""
        self.config = replace(self.config, **changes)

    def reset(self) -> None:
        self._e_prev = None

    def __call__(self, r: float, theta: float, dt: float, theta_dot: float | None = None) -> float:
        if not (0.0 < dt < math.inf):
            raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
        c = self.config
        e = r - theta
        if not (-math.inf < e < math.inf):
            raise ValueError(f"reference and theta must be finite, got r={r!r}, theta={theta!r}")
        if c.rate == "measured":
            if theta_dot is None:
                raise ValueError("rate='measured' needs theta_dot")
            if not (-math.inf < theta_dot < math.inf):
                raise ValueError(f"theta_dot must be finite, got {theta_dot!r}")
            de = -theta_dot
        else:
            de = 0.0 if self._e_prev is None else (e - self._e_prev) / dt
        self._e_prev = e
        return _limit(c.k3 * self._eval(c.k1 * e, c.k2 * de), c.output_limit)


@dataclasses.dataclass(frozen=True)
class NCFLCConfig:
    """Non-collocated FLC (Section IV-B): universes, set layout and rate estimate.

    The universes and the set layout have no default: the paper's are :data:`NC_FLC_LITERAL`,
    the ones the nodes and the offline loop use ``fjm_control.core.calibrated.NC_FLC_CALIBRATED``.
    """

    alpha_range: float = spec(dataclasses.MISSING, 1e-9, 100.0, unit="rad",
                              doc="alpha universe is [-range, range]")
    alpha_rate_range: float = spec(dataclasses.MISSING, 1e-9, 1e4, unit="rad/s",
                                   doc="dalpha/dt universe is [-range, range]")
    voltage_range: float = spec(dataclasses.MISSING, 1e-9, 1e6, unit="V",
                                doc="output universe is [-range, range]")
    inner: float = spec(dataclasses.MISSING, 1e-3, 0.999, doc="NS/PS peak as a fraction of the range")
    outer: float = spec(dataclasses.MISSING, 1e-3, 1.0, doc="NB/PB shoulder start as a fraction of the range")
    sign: float = spec(1.0, -1.0, 1.0, doc="+1: PB output is a positive voltage; -1 reverses it")
    rate: str = spec("measured", choices=RATE_MODES,
                     doc="dalpha/dt measured, or a backward difference of alpha")
    rate_filter_tau: float = spec(0.0, 0.0, 10.0, unit="s",
                                  doc="first-order low-pass on the differenced rate; 0 = none")
    output_limit: float = spec(0.0, 0.0, 1e6, unit="V", doc="clamp on |u|; 0 = none")

    def __post_init__(self) -> None:
        check(self)
        if not self.inner < self.outer:
            raise ValueError(
                f"NCFLCConfig.inner = {self.inner} must be < outer = {self.outer}"
            )
        if self.sign not in (-1.0, 1.0):
            raise ValueError(f"NCFLCConfig.sign = {self.sign!r} must be -1 or +1")


NC_FLC_LITERAL = NCFLCConfig(alpha_range=1.2, alpha_rate_range=0.015, voltage_range=447.0,
                             inner=1.0 / 3.0, outer=2.0 / 3.0)
"""Universes exactly as printed in Section IV-B; evenly spaced breakpoints (Fig. 4 is missing)."""


class NCFLC:
    """Non-collocated fuzzy controller: ``u = nc(alpha, dt, alpha_dot=None)`` in volts."""

    def __init__(self, config: NCFLCConfig) -> None:
        self.config = config
        self._build()
        self._alpha_prev: float | None = None
        self._rate = 0.0

    def _build(self) -> None:
        c = self.config
        self.engine = Mamdani(
            nc_flc_rulebase(c.alpha_range, c.alpha_rate_range, c.voltage_range, c.inner, c.outer)
        )
        self._eval = self.engine.evaluate2

    def retune(self, **changes: float) -> None:
        """Replace configuration fields (validated); takes effect at the next call."""
        self.config = replace(self.config, **changes)
        self._build()

    def reset(self) -> None:
        self._alpha_prev = None
        self._rate = 0.0

    def __call__(self, alpha: float, dt: float, alpha_dot: float | None = None) -> float:
        if not (0.0 < dt < math.inf):
            raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
        if not (-math.inf < alpha < math.inf):
            raise ValueError(f"alpha must be finite, got {alpha!r}")
        c = self.config
        if c.rate == "measured":
            if alpha_dot is None:
                raise ValueError("rate='measured' needs alpha_dot")
            if not (-math.inf < alpha_dot < math.inf):
                raise ValueError(f"alpha_dot must be finite, got {alpha_dot!r}")
            rate = alpha_dot
        else:
            raw = 0.0 if self._alpha_prev is None else (alpha - self._alpha_prev) / dt
            tau = c.rate_filter_tau
            rate = raw if tau <= 0.0 else self._rate + (raw - self._rate) * dt / (tau + dt)
        self._alpha_prev = alpha
        self._rate = rate
        return _limit(c.sign * self._eval(alpha, rate), c.output_limit)
