"""The device behind a driver, and the driver's per-sample safety logic, free of ROS.

A driver for the rotary flexible joint is :class:`DriverCore` (read, report,
guard, write) around one :class:`Device`: a motor driven in volts and two
encoders (hub angle theta, joint deflection alpha). :class:`SimulatedDevice`
is the plant model behind that interface; a real rig is one more subclass
(``open``/``read``/``write``/``close``), registered in :data:`DEVICES` or
through the ``fjm.devices`` entry-point group. Contract: docs/hardware.md.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections import deque
from importlib.metadata import entry_points
from typing import Any, ClassVar

from fjm_control.core.params import check, spec

from fjm_plant_sim.model import PROFILES, HubLimit, Plant, Sensor, profile

State = tuple[float, float, float, float]
"""(theta, alpha, theta_dot, alpha_dot): rad, rad, rad/s, rad/s."""


class DeviceError(RuntimeError):
    """The device failed (open, read or write); the driver zeroes the output and stops."""


@dataclasses.dataclass(frozen=True)
class NoConfig:
    """A device without parameters."""


class Device(abc.ABC):
    """One motor (volts) and two encoders; one instance per rig.

    ``Config`` is a dataclass of :func:`fjm_control.core.params.spec` fields, declared
    by the driver as ROS parameters ``device.<field>``. ``output_limit`` is the
    range (V) the hardware itself can apply, None if unbounded (simulation only).
    ``simulated`` devices may run without a clamp or hub limit; real ones may not.
    """

    Config: ClassVar[type] = NoConfig
    simulated: ClassVar[bool] = False

    def __init__(self, config: Any, period: float) -> None:
        self.config = config
        self.period = period

    @property
    def output_limit(self) -> float | None:
        return None

    @abc.abstractmethod
    def open(self) -> None:
        """Acquire the hardware and set the output to 0 V; DeviceError on failure."""

    @abc.abstractmethod
    def read(self) -> State:
        """The state now (rad, rad/s), read once per sample period; DeviceError on failure."""

    @abc.abstractmethod
    def write(self, volts: float) -> float:
        """Hold ``volts`` until the next write; return the voltage actually applied (V)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Set 0 V and release the hardware; safe to call more than once and after a failure."""


@dataclasses.dataclass(frozen=True)
class SimulatedDeviceConfig:
    """Parameters of :class:`SimulatedDevice`."""

    profile: str = spec("srv02", choices=tuple(PROFILES), read_only=True,
                        doc="plant profile (fjm_plant_sim/model.py)")

    def __post_init__(self) -> None:
        check(self)


class SimulatedDevice(Device):
    """The plant model as a device: each :meth:`read` after the first advances one period.

    The output saturates at the profile's range (the SRV02's +-10 V DAQ; none
    on ``paper``); the encoders quantise as the profile says.
    """

    Config = SimulatedDeviceConfig
    simulated = True

    def __init__(self, config: SimulatedDeviceConfig, period: float) -> None:
        super().__init__(config, period)
        self.profile = profile(config.profile)
        self.plant: Plant | None = None
        self.sensor = Sensor(self.profile.sensor)
        self.x: State = (0.0, 0.0, 0.0, 0.0)
        self.volts = 0.0
        self._fresh = True

    @property
    def output_limit(self) -> float | None:
        return self.profile.voltage_limit

    def open(self) -> None:
        self.plant = Plant(self.profile, self.period)
        self.volts = 0.0
        self._fresh = True

    def read(self) -> State:
        if self.plant is None:
            raise DeviceError("device not open")
        if not self._fresh:
            self.x = self.plant.step(self.x, self.volts)
        self._fresh = False
        return self.x if self.sensor.exact else self.sensor(self.x)

    def write(self, volts: float) -> float:
        if self.plant is None:
            raise DeviceError("device not open")
        self.volts = self.plant.saturate(volts)
        return self.volts

    def close(self) -> None:
        self.volts = 0.0
        self.plant = None


DEVICES: dict[str, type[Device]] = {"sim": SimulatedDevice}
"""Device classes by name; packages add theirs through the ``fjm.devices`` entry-point group."""


def device_classes() -> dict[str, type[Device]]:
    """:data:`DEVICES` plus the classes registered under the ``fjm.devices`` entry points."""
    found = dict(DEVICES)
    for ep in entry_points(group="fjm.devices"):
        found.setdefault(ep.name, ep.load())
    return found


class Guard:
    """What stands between a command and the motor: clamp, command watchdog, hub-angle latch.

    ``voltage_limit`` (V, None = no clamp), ``command_timeout`` (s): a command
    older than this applies 0 V; ``hub_limit`` (rad, None = off): see
    :class:`fjm_plant_sim.model.HubLimit`.
    """

    def __init__(self, voltage_limit: float | None, command_timeout: float,
                 hub_limit: float | None) -> None:
        if voltage_limit is not None and not (math.isfinite(voltage_limit) and voltage_limit > 0.0):
            raise ValueError(f"voltage_limit must be finite and > 0 V or None, got {voltage_limit!r}")
        if not (math.isfinite(command_timeout) and command_timeout > 0.0):
            raise ValueError(f"command_timeout must be finite and > 0 s, got {command_timeout!r}")
        self.voltage_limit = voltage_limit
        self.command_timeout = command_timeout
        self.hub = HubLimit(hub_limit)

    def clamp(self, volts: float) -> float:
        """``volts`` limited to +-voltage_limit; non-finite gives 0 V."""
        if not -math.inf < volts < math.inf:
            return 0.0
        lim = self.voltage_limit
        if lim is None:
            return float(volts)
        return lim if volts > lim else -lim if volts < -lim else float(volts)

    def fresh(self, age: float) -> bool:
        """Whether a command received ``age`` s ago may still be applied."""
        return age <= self.command_timeout

    def output(self, theta: float, command: float | None, age: float) -> float:
        """Voltage (V) to hold next, after a sample with hub angle ``theta`` (rad), for the newest
        ``command`` (V, None if none yet) received ``age`` s ago."""
        v = self.clamp(command) if command is not None and self.fresh(age) else 0.0
        return self.hub.gate(theta, v)


class WatchdogTrips:
    """Each loss of the command stream, as the driver saw it.

    A *trip* is a period decided at 0 V by the watchdog right after one decided
    from a command. For each it keeps ``[stamp, zero_s, reported_s]``: the
    stamp (ns, or None) of the sample that reports the 0 V, and the age (s) of
    the newest command when 0 V was decided and when that sample was published.
    """

    def __init__(self, maxlen: int = 1000) -> None:
        self.count = 0
        self.log: deque[list] = deque(maxlen=maxlen)
        self._applying = False
        self._pending: list | None = None
        self._received = 0.0

    def update(self, applied: bool, now: float, received: float, report_stamp_ns: int | None = None) -> bool:
        """One decision at ``now`` (s): ``applied`` whether a command was applied, ``received``
        (s) when the newest command arrived; True when this decision is a trip."""
        trip = self._applying and not applied
        self._applying = applied
        if trip:
            self.count += 1
            self._pending = [report_stamp_ns, now - received, None]
            self._received = received
            self.log.append(self._pending)
        return trip

    def published(self, now: float) -> None:
        """A sample was published at ``now`` (s): the first after a trip reports its 0 V."""
        if self._pending is not None:
            self._pending[2] = now - self._received
            self._pending = None

    def message(self) -> str:
        """The warning for the newest trip."""
        return f"watchdog: no command for {self.log[-1][1] * 1e3:.1f} ms, 0 V applied ({self.count} times so far)"

    def summary(self) -> dict:
        """Count and, in ms, the largest ages at the 0 V decision and at its report."""
        zero = [e[1] for e in self.log]
        rep = [e[2] for e in self.log if e[2] is not None]
        return {"trips": self.count,
                "zero_ms_max": max(zero) * 1e3 if zero else None,
                "reported_ms_max": max(rep) * 1e3 if rep else None}


class DriverCore:
    """The per-sample loop of a driver: ``state, held = sample()``, publish, ``actuate(now)``.

    ``held`` is the voltage (V) applied during the period that ended with this
    sample: what ``effort[0]`` reports. :meth:`command` stores the newest
    command with its arrival time (s, any monotonic clock shared with ``now``).
    """

    def __init__(self, device: Device, guard: Guard) -> None:
        self.device = device
        self.guard = guard
        self.held = 0.0
        self.theta = 0.0
        self._cmd: float | None = None
        self._cmd_at = -math.inf
        self.stats = {"samples": 0, "watchdog_zero": 0, "hub_zero": 0}
        self.trips = WatchdogTrips()

    def command(self, volts: float, now: float) -> None:
        self._cmd = volts
        self._cmd_at = now

    def sample(self) -> tuple[State, float]:
        state = self.device.read()
        self.theta = state[0]
        self.stats["samples"] += 1
        return state, self.held

    def actuate(self, now: float, report_stamp_ns: int | None = None) -> float:
        """Decide and write the voltage for the next period, reported by the sample stamped
        ``report_stamp_ns``; returns it (V, as applied)."""
        g = self.guard
        age = now - self._cmd_at
        fresh = self._cmd is not None and g.fresh(age)
        if not fresh:
            self.stats["watchdog_zero"] += 1
        self.trips.update(fresh, now, self._cmd_at, report_stamp_ns)
        v = g.output(self.theta, self._cmd, age)
        if g.hub.tripped:
            self.stats["hub_zero"] += 1
        self.held = self.device.write(v)
        return self.held

    def published(self, now: float) -> None:
        """The sample from :meth:`sample` was published at ``now`` (s, the clock of :meth:`actuate`)."""
        self.trips.published(now)

    def idle(self) -> None:
        """Forget the newest command; the next period is reported as 0 V."""
        self.held = 0.0
        self._cmd = None
        self._cmd_at = -math.inf

    def reset(self) -> tuple[bool, str]:
        """Clear a hub-limit trip (see :class:`fjm_plant_sim.model.HubLimit`)."""
        return self.guard.hub.reset(self.theta)

    def stop(self) -> None:
        """0 V now, then release the device; never raises."""
        self.idle()
        try:
            self.device.write(0.0)
        except Exception:
            pass
        try:
            self.device.close()
        except Exception:
            pass
