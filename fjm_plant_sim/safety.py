"""What stands between a command and the motor, and the driver's per-sample loop, free of ROS.

:class:`Guard` is the safety of docs/hardware.md §2: a clamp, a command
watchdog and the hub-angle latch (:class:`HubLimit`); :class:`DriverCore` is
the loop of every driver, ``fjm_driver`` and ``plant_sim`` alike: read,
report, guard, write, around one :class:`fjm_plant_sim.device.Device`.
:class:`WatchdogTrips` logs each loss of the command stream.
"""

from __future__ import annotations

import math
import threading
from collections import deque

from fjm_plant_sim.device import Device, DeviceError, State

RESET = "/fjm/reset"
"""The service (``std_srvs/Trigger``) that clears a hub-limit trip."""

Command = tuple[float, float, "int | None"]
"""(volts, received, stamp): V, s on the driver's monotonic clock, ns of the sample it answers
(None if not known)."""


def hub_trip_message(theta: float, limit_deg: float) -> str:
    """The error logged when the hub at ``theta`` (rad) latches the ``limit_deg`` (deg) limit."""
    return (f"hub at {math.degrees(theta):.1f} deg beyond the {limit_deg:g} deg "
            f"limit: 0 V until {RESET} is called")


class HubLimit:
    """Driver-side hub-angle watchdog: beyond ``limit`` (rad) the motor gets 0 V until reset.

    :meth:`gate` passes the voltage (V) to hold next unless the limit has
    tripped: the first hub angle with ``|theta| > limit`` latches 0 V whatever
    is commanded. :meth:`reset` clears the latch; if the hub is still beyond
    the limit, only voltages driving it back toward 0 apply (positive voltage
    moves theta positive) until it is within the limit again.
    ``limit=None`` disables the watchdog.
    """

    def __init__(self, limit: float | None) -> None:
        if limit is not None and not (math.isfinite(limit) and limit > 0.0):
            raise ValueError(f"hub limit must be finite and > 0 rad or None, got {limit!r}")
        self.limit = limit
        self.tripped = False
        self.recovering = False
        self.trips = 0

    def gate(self, theta: float, volts: float) -> float:
        """Voltage (V) to hold after a sample with hub angle ``theta`` (rad) for a command ``volts``."""
        lim = self.limit
        if lim is None:
            return volts
        outside = not abs(theta) <= lim
        if self.recovering and not outside:
            self.recovering = False
        if outside and not self.recovering and not self.tripped:
            self.tripped = True
            self.trips += 1
        if self.tripped:
            return 0.0
        if self.recovering and not volts * theta < 0.0:
            return 0.0
        return volts

    def reset(self, theta: float) -> tuple[bool, str]:
        """Clear the latch after a sample with hub angle ``theta`` (rad); (success, message)."""
        if self.limit is None:
            return True, "no hub limit configured"
        was = self.tripped
        self.tripped = False
        self.recovering = not abs(theta) <= self.limit
        if self.recovering:
            return True, (f"reset: hub at {math.degrees(theta):.1f} deg, beyond the "
                          f"{math.degrees(self.limit):.1f} deg limit; only voltages toward 0 apply "
                          f"until it is back within")
        return True, "reset: latch cleared" if was else "reset: not tripped"


class Guard:
    """What stands between a command and the motor: clamp, command watchdog, hub-angle latch.

    ``voltage_limit`` (V, None = no clamp), ``command_timeout`` (s): a command
    older than this applies 0 V; ``hub_limit`` (rad, None = off): see
    :class:`HubLimit`.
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

    def output(self, theta: float, command: float | None, age: float | None) -> float:
        """Voltage (V) to hold next, after a sample with hub angle ``theta`` (rad), for the newest
        ``command`` (V, None if none yet) received ``age`` s ago (None: lock-step, no watchdog)."""
        v = self.clamp(command) if command is not None and (age is None or self.fresh(age)) else 0.0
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

    def published(self, now: float, stamp_ns: int | None = None) -> None:
        """A sample (stamped ``stamp_ns``, if given) was published at ``now`` (s): the first after a
        trip reports its 0 V, and its stamp is the trip's report stamp."""
        if self._pending is not None:
            if stamp_ns is not None:
                self._pending[0] = stamp_ns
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
    command with its arrival time (s, any monotonic clock shared with ``now``)
    as one value, so it may be called from another thread than the loop; the
    hub latch changes only under a lock, so :meth:`reset` may too.
    After each decision, :attr:`applied` is the command it applied (None: 0 V
    by the watchdog), :attr:`watchdog_tripped` whether it was a watchdog trip
    and :attr:`hub_latched` whether it latched the hub limit.
    """

    def __init__(self, device: Device, guard: Guard) -> None:
        self.device = device
        self.guard = guard
        self.held = 0.0
        self.reported = 0.0
        """V held over the period that ended at the newest sample (what it reports)"""
        self.theta = 0.0
        self._newest: Command | None = None
        self._hub_lock = threading.Lock()
        self.applied: Command | None = None
        self.watchdog_tripped = False
        self.hub_latched = False
        self.stats = {"samples": 0, "watchdog_zero": 0, "hub_zero": 0}
        self.trips = WatchdogTrips()

    def command(self, volts: float, now: float, stamp_ns: int | None = None) -> None:
        """The newest command: ``volts`` (V) received at ``now`` (s), answering the sample
        stamped ``stamp_ns`` (ns)."""
        self._newest = (volts, now, stamp_ns)

    def commands_quiet(self, now: float) -> bool:
        """At ``now`` (s), no command is fresh (the watchdog applies 0 V) and the newest sample
        reported 0 V held: the driver may stop with its last report at 0 V."""
        cmd = self._newest
        return (cmd is None or not self.guard.fresh(now - cmd[1])) and self.reported == 0.0

    @property
    def newest(self) -> Command | None:
        """The newest command, None since start or :meth:`idle`."""
        return self._newest

    def sample(self) -> tuple[State, float]:
        """The state read now and the voltage held over the period that ended (V); DeviceError for
        a reading that is not finite (no sample is made of it)."""
        state = self.device.read()
        if not all(-math.inf < v < math.inf for v in state):
            raise DeviceError(f"non-finite reading {state}")
        self.theta = state[0]
        self.stats["samples"] += 1
        self.reported = self.held
        return state, self.held

    def actuate(self, now: float, report_stamp_ns: int | None = None) -> float:
        """Decide and write the voltage for the next period, reported by the sample stamped
        ``report_stamp_ns``; returns it (V, as applied)."""
        g = self.guard
        cmd = self._newest
        received = cmd[1] if cmd is not None else -math.inf
        age = now - received
        fresh = cmd is not None and g.fresh(age)
        if not fresh:
            self.stats["watchdog_zero"] += 1
        self.watchdog_tripped = self.trips.update(fresh, now, received, report_stamp_ns)
        self.applied = cmd if fresh else None
        return self._write(cmd[0] if cmd is not None else None, age)

    def hold(self, volts: float) -> float:
        """Write ``volts`` (V) for the next period through the clamp and the hub latch, without
        the watchdog: a command that answers the newest sample in lock-step; returns it (V, as
        applied)."""
        return self._write(volts, None)

    def _write(self, command: float | None, age: float | None) -> float:
        """The guard's output for ``command`` (V) of ``age`` (s; None: no watchdog) to the device,
        the hub latch under its lock; the voltage applied (V)."""
        g = self.guard
        hub = g.hub
        with self._hub_lock:
            trips = hub.trips
            v = g.output(self.theta, command, age)
            self.hub_latched = hub.trips != trips
            tripped = hub.tripped
        if tripped:
            self.stats["hub_zero"] += 1
        self.held = self.device.write(v)
        return self.held

    def published(self, now: float, stamp_ns: int | None = None) -> None:
        """The sample from :meth:`sample` (stamped ``stamp_ns``) was published at ``now`` (s, the
        clock of :meth:`actuate`)."""
        self.trips.published(now, stamp_ns)

    def idle(self) -> None:
        """Forget the newest command; the next period is reported as 0 V."""
        self.held = 0.0
        self._newest = None

    def reset(self) -> tuple[bool, str]:
        """Clear a hub-limit trip (see :class:`HubLimit`) for the newest hub angle."""
        with self._hub_lock:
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
