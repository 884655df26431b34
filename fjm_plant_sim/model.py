"""Linear model of the rotary flexible joint on a DC servo (paper Section III).

State ``x = [theta, alpha, theta_dot, alpha_dot]``: hub angle and joint
deflection (rad) and their rates (rad/s). Input: motor voltage ``u`` (V).
Output (eq. 1): ``y = C x``. The model is discretised exactly under a
zero-order hold on the input (the augmented matrix exponential), so a step of
``dt`` is exact for a voltage held constant during the sample.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
from scipy.linalg import expm

from fjm_control.core.params import check, spec


@dataclasses.dataclass(frozen=True)
class PlantParams:
    """Physical parameters, Table I of the paper unless the profile says otherwise."""

    Rm: float = spec(2.6, 1e-6, None, unit="ohm", doc="armature resistance")
    Km: float = spec(0.00767, 1e-9, None, unit="V s/rad", doc="motor back-EMF constant")
    Kt: float = spec(0.00767, 1e-9, None, unit="N m/A", doc="motor torque constant")
    Jarm: float = spec(0.0035, 1e-9, None, unit="kg m^2", doc="total arm inertia (J_link)")
    Jeq: float = spec(0.0026, 1e-9, None, unit="kg m^2", doc="equivalent hub inertia")
    Kg: float = spec(2.8, 1e-6, None, unit="1", doc="gear ratio ('14:5' in Table I)")
    Kstiff: float = spec(1.2485, 1e-9, None, unit="N m/rad", doc="joint stiffness")
    Beq: float = spec(0.004, 0.0, None, unit="N m s/rad", doc="equivalent viscous damping")
    eta_g: float = spec(0.9, 1e-6, 1.0, unit="1", doc="gearbox efficiency")
    eta_m: float = spec(0.69, 1e-6, 1.0, unit="1", doc="motor efficiency")
    damping_form: str = spec("physical", choices=("physical", "as_printed"),
                             doc="A[2, 2] of eq. (2): -(back-EMF + friction), or as printed")

    def __post_init__(self) -> None:
        check(self)

    @property
    def torque_gain(self) -> float:
        """Output-shaft torque per volt at standstill, eq. (3): eta_m eta_g Kt Kg / Rm (N m/V)."""
        return self.eta_m * self.eta_g * self.Kt * self.Kg / self.Rm

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A (4x4), B (4,), C (1x4) of eq. (2).

        Eq. (2) prints the damping entry as ``(-eta_m eta_g Kt Km Kg^2 + Beq Rm)/(Jeq Rm)``;
        read literally, viscous friction would feed energy in and A[2, 2] > 0.
        The physical form, the default, is ``-(eta_m eta_g Kt Km Kg^2 + Beq Rm)/(Jeq Rm)``
        (back-EMF and friction both oppose the hub rate), with opposite sign in row 4;
        ``damping_form="as_printed"`` keeps the printed A[2, 2] for comparison.
        """
        p = self
        damp = (p.eta_m * p.eta_g * p.Kt * p.Km * p.Kg**2 + p.Beq * p.Rm) / (p.Jeq * p.Rm)
        b = p.eta_m * p.eta_g * p.Kt * p.Kg / (p.Jeq * p.Rm)
        hub_damp = damp
        if p.damping_form == "as_printed":
            hub_damp = (p.eta_m * p.eta_g * p.Kt * p.Km * p.Kg**2 - p.Beq * p.Rm) / (p.Jeq * p.Rm)
        A = np.array(
            [
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [0.0, p.Kstiff / p.Jeq, -hub_damp, 0.0],
                [0.0, -p.Kstiff * (p.Jeq + p.Jarm) / (p.Jeq * p.Jarm), damp, 0.0],
            ]
        )
        B = np.array([0.0, 0.0, b, -b])
        C = np.array([[1.0, 0.0, 0.0, 0.0]])
        return A, B, C

    def deflection_mode(self) -> tuple[float, float]:
        """Natural frequency (rad/s) and damping ratio of the open-loop oscillatory pole pair."""
        A, _, _ = self.matrices()
        ev = np.linalg.eigvals(A)
        osc = [e for e in ev if e.imag > 1e-9]
        if not osc:
            raise ValueError("the model has no oscillatory mode for these parameters")
        e = osc[0]
        wn = float(abs(e))
        return wn, float(-e.real / wn)


@dataclasses.dataclass(frozen=True)
class SensorModel:
    """Encoder quantisation and additive noise applied to what a sensor reports."""

    counts_per_rev: int = spec(0, 0, None, unit="counts/rev", doc="encoder resolution; 0 = exact")
    angle_noise_std: float = spec(0.0, 0.0, None, unit="rad", doc="white noise on both angles")
    rate_noise_std: float = spec(0.0, 0.0, None, unit="rad/s", doc="white noise on both rates")
    seed: int = spec(0, 0, None, doc="noise generator seed")

    def __post_init__(self) -> None:
        check(self)


@dataclasses.dataclass(frozen=True)
class Profile:
    """A named plant configuration: physics, input saturation and sensors."""

    name: str
    params: PlantParams
    voltage_limit: float | None
    sensor: SensorModel
    notes: str = ""


PROFILES: dict[str, Profile] = {
    "paper": Profile(
        "paper",
        PlantParams(),
        None,
        SensorModel(),
        notes=(
            "Table I with Kg = 14/5 = 2.8 and SI units; no saturation (the paper's PD-FLC "
            "commands several hundred volts, k3 = -985); exact sensors. This reading "
            "reproduces the paper's responses (docs/reproduction.md)."
        ),
    ),
    "srv02": Profile(
        "srv02",
        PlantParams(Kg=70.0, Beq=0.015),
        10.0,
        SensorModel(counts_per_rev=4096),
        notes=(
            "Quanser SRV02 in high gear: Kg = 14 x 5 = 70, Beq = 0.015 N m s/rad (SRV02 "
            "user manual), +-10 V DAQ output, 4096 counts/rev quadrature encoders."
        ),
    ),
}


def profile(name: str, **sensor_overrides: float) -> Profile:
    """Look up a plant profile by name; keyword arguments override its sensor model."""
    try:
        prof = PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown plant profile {name!r}; known: {', '.join(PROFILES)}") from None
    if sensor_overrides:
        prof = dataclasses.replace(prof, sensor=dataclasses.replace(prof.sensor, **sensor_overrides))
    return prof


def discretise(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: ``expm([[A, B], [0, 0]] dt)``."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * dt
    M[:n, n] = B * dt
    E = expm(M)
    return E[:n, :n], E[:n, n]


class Plant:
    """Sampled plant: ``x_next = plant.step(x, u)`` at a fixed period ``dt`` (s).

    ``step`` clamps ``u`` to the profile's voltage limit and returns the new
    state as a tuple of floats; :attr:`last_applied` is the voltage that was
    actually held during that sample. The plant holds no state of its own
    besides that record: the caller owns ``x``.
    """

    def __init__(self, prof: Profile | str = "paper", dt: float = 1e-3,
                 voltage_limit: float | None = None) -> None:
        self.profile = profile(prof) if isinstance(prof, str) else prof
        self.dt = float(dt)
        limit = voltage_limit if voltage_limit is not None else self.profile.voltage_limit
        if limit is not None and not (math.isfinite(limit) and limit > 0.0):
            raise ValueError(f"voltage_limit must be finite and > 0 V or None, got {limit!r}")
        self.voltage_limit = limit
        self.A, self.B, self.C = self.profile.params.matrices()
        self.Ad, self.Bd = discretise(self.A, self.B, self.dt)
        self._ad = tuple(tuple(float(v) for v in row) for row in self.Ad)
        self._bd = tuple(float(v) for v in self.Bd)
        self.last_applied = 0.0

    def saturate(self, u: float) -> float:
        """Voltage actually applied for command ``u`` (V); non-finite commands apply 0 V."""
        if not (-math.inf < u < math.inf):
            return 0.0
        lim = self.voltage_limit
        if lim is None:
            return float(u)
        return lim if u > lim else -lim if u < -lim else float(u)

    def step(self, x: Sequence[float], u: float) -> tuple[float, float, float, float]:
        """State after one sample with ``u`` volts held (clamped) from the current state ``x``."""
        v = self.saturate(u)
        self.last_applied = v
        x0, x1, x2, x3 = x
        (a00, a01, a02, a03), (a10, a11, a12, a13), (a20, a21, a22, a23), (a30, a31, a32, a33) = self._ad
        b0, b1, b2, b3 = self._bd
        return (
            a00 * x0 + a01 * x1 + a02 * x2 + a03 * x3 + b0 * v,
            a10 * x0 + a11 * x1 + a12 * x2 + a13 * x3 + b1 * v,
            a20 * x0 + a21 * x1 + a22 * x2 + a23 * x3 + b2 * v,
            a30 * x0 + a31 * x1 + a32 * x2 + a33 * x3 + b3 * v,
        )


class Sensor:
    """What an encoder-based sensor reports for a true state: quantised, noisy angles and rates."""

    def __init__(self, model: SensorModel) -> None:
        self.model = model
        self._rng = np.random.default_rng(model.seed)
        self._q = 2.0 * math.pi / model.counts_per_rev if model.counts_per_rev else 0.0

    @property
    def exact(self) -> bool:
        m = self.model
        return not (m.counts_per_rev or m.angle_noise_std > 0.0 or m.rate_noise_std > 0.0)

    def __call__(self, x: Sequence[float]) -> tuple[float, float, float, float]:
        th, al, thd, ald = x
        m = self.model
        if m.angle_noise_std > 0.0:
            th += m.angle_noise_std * float(self._rng.standard_normal())
            al += m.angle_noise_std * float(self._rng.standard_normal())
        if m.rate_noise_std > 0.0:
            thd += m.rate_noise_std * float(self._rng.standard_normal())
            ald += m.rate_noise_std * float(self._rng.standard_normal())
        if self._q:
            th = self._q * round(th / self._q)
            al = self._q * round(al / self._q)
        return th, al, thd, ald
