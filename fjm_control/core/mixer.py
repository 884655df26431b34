"""Summing of controller voltages, aligned by the sensor sample each one answers.

Pure logic behind the ``mixer`` node: every input command carries the stamp
(s) of the sensor sample it was computed from. Three policies:

* ``aligned``: for each sample, sum the inputs that answered it once all
  *live* inputs have; an input silent for ``timeout`` seconds (caller's clock)
  is stale and not waited for, so a crashed controller cannot stall the loop.
* ``all``: the same, but never give up on an input (lock-step runs).
* ``primary``: publish as soon as the first input (the primary controller)
  answers a sample; every other input adds its answer to that sample if it
  already came, else its newest answer to an earlier sample if the input was
  heard within ``timeout`` (a slower auxiliary loop is held, not waited for),
  else nothing. An answer to a later sample (the primary lagging) is kept for
  that sample, never summed into an earlier one. The critical path is then
  the primary's alone (real-time runs).

The first input's answer repeated for the sample last published (a lock-step re-send: the plant
repeats a sample whose command it has not received) repeats that output, counted in
``repeated``; any other answer to a published sample only counts as that input's newest.
The sum is clamped to ``voltage_limit``; a non-finite input is refused where it arrives.
Each input's stamps must not go backwards: a command older than the same
input's previous one is ignored (see :meth:`Mixer.in_order`) and does not
count as the input being alive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fjm_control.core.params import check, spec

POLICIES = ("aligned", "all", "primary")


@dataclass(frozen=True)
class MixerConfig:
    """Parameters of the ``mixer`` node (its ``inputs`` list is declared separately)."""

    input_timeout: float = spec(0.005, 1e-4, 10.0, unit="s", read_only=True,
                                doc="an input silent this long is dropped from the sum")
    voltage_limit: float = spec(1000.0, 1e-3, 1e6, unit="V", read_only=True, doc="clamp on |sum|")
    policy: str = spec("primary", choices=POLICIES, read_only=True,
                       doc="primary: publish on the first input, hold the others; aligned: wait for "
                           "every live input; all: never drop an input (lock-step)")

    def __post_init__(self) -> None:
        check(self)


@dataclass
class _Input:
    name: str
    last_seen: float | None = None
    last_stamp: float | None = None
    missed: int = 0
    on_time: int = 0
    held: int = 0


class Mixer:
    """``mixer.offer(name, stamp, volts, now) -> [(stamp, volts, used_inputs), ...]`` ready to publish.

    ``config`` defaults to ``MixerConfig()``, the ``mixer`` node's defaults.
    """

    def __init__(self, inputs: list[str], config: MixerConfig | None = None, *,
                 max_pending: int = 64) -> None:
        if not inputs or len(set(inputs)) != len(inputs):
            raise ValueError(f"mixer inputs must be a non-empty list of unique names, got {inputs!r}")
        c = config if config is not None else MixerConfig()
        self.inputs = {n: _Input(n) for n in inputs}
        self.primary = inputs[0]
        self.policy = c.policy
        self._prior: dict[str, float] = {}
        self.timeout = c.input_timeout
        self.limit = c.voltage_limit
        self.max_pending = max_pending
        self._t0: float | None = None
        self._pending: dict[float, dict[str, float]] = {}
        self._last_ready: tuple[float, float, tuple[str, ...]] | None = None
        self.repeated = 0

    def counts(self) -> dict[str, dict[str, int]]:
        """Per input, over the outputs so far: ``on_time`` (its answer to that very sample was
        summed), ``held`` (policy ``primary``: its answer to an earlier sample was summed, so its
        loop ran at least a sample behind), ``missed`` (nothing of it was summed)."""
        return {n: {"on_time": i.on_time, "held": i.held, "missed": i.missed} for n, i in self.inputs.items()}

    def live(self, now: float) -> list[str]:
        """Inputs waited for at ``now`` (s): heard within ``timeout``, or not heard yet but
        within ``timeout`` of the mixer's first input; all of them with policy ``all``."""
        if self._t0 is None:
            self._t0 = now
        if self.policy == "all":
            return list(self.inputs)
        return [n for n, i in self.inputs.items()
                if now - (i.last_seen if i.last_seen is not None else self._t0) <= self.timeout]

    def offer(self, name: str, stamp: float, volts: float, now: float) -> list[tuple[float, float, tuple[str, ...]]]:
        """Record one input command; return the samples that are now complete, oldest first."""
        if name not in self.inputs:
            raise ValueError(f"unknown mixer input {name!r}; configured: {', '.join(self.inputs)}")
        if not (-math.inf < volts < math.inf):
            raise ValueError(f"input {name} sent a non-finite voltage {volts!r}")
        if not (-math.inf < stamp < math.inf):
            raise ValueError(f"input {name} sent a non-finite stamp {stamp!r}")
        if not self.in_order(name, stamp):
            return []
        inp = self.inputs[name]
        inp.last_seen = now
        inp.last_stamp = stamp
        if self._last_ready is not None and stamp <= self._last_ready[0]:
            if stamp == self._last_ready[0] and name == self.primary:
                self.repeated += 1
                return [self._last_ready]
            self._prior[name] = volts
            return []
        self._pending.setdefault(stamp, {})[name] = volts
        while len(self._pending) > self.max_pending:
            del self._pending[min(self._pending)]
        if self.policy == "primary":
            return self._flush_primary(stamp, volts, now) if name == self.primary else []
        return self.flush(now)

    def in_order(self, name: str, stamp: float) -> bool:
        """False if ``stamp`` is older than the last command of input ``name`` (a re-send of the
        same stamp is in order)."""
        last = self.inputs[name].last_stamp
        return last is None or stamp >= last

    def _flush_primary(self, stamp: float, volts: float, now: float) -> list[tuple[float, float, tuple[str, ...]]]:
        got = self._pending.pop(stamp, {})
        got[self.primary] = volts
        for st in sorted(s for s in self._pending if s < stamp):
            self._prior |= self._pending.pop(st)
        used = []
        parts = []
        for n, inp in self.inputs.items():
            if n in got:
                parts.append(got[n])
                inp.on_time += 1
            elif n in self._prior and inp.last_seen is not None and now - inp.last_seen <= self.timeout:
                parts.append(self._prior[n])
                inp.held += 1
            else:
                inp.missed += 1
                continue
            used.append(n)
        self._prior |= got
        self._last_ready = (stamp, self.clamp(math.fsum(parts)), tuple(used))
        return [self._last_ready]

    def flush(self, now: float) -> list[tuple[float, float, tuple[str, ...]]]:
        """Samples now complete, oldest first: each live input answered them or a later sample."""
        live = set(self.live(now))
        ready = []
        for st in sorted(self._pending):
            got = self._pending[st]
            later = {n for s2, g in self._pending.items() if s2 > st for n in g}
            if live - set(got) - later:
                break
            del self._pending[st]
            for n, inp in self.inputs.items():
                if n not in got:
                    inp.missed += 1
                else:
                    inp.on_time += 1
            total = math.fsum(got.values())
            ready.append((st, self.clamp(total), tuple(n for n in self.inputs if n in got)))
            self._last_ready = ready[-1]
        return ready

    def clamp(self, volts: float) -> float:
        lim = self.limit
        return lim if volts > lim else -lim if volts < -lim else volts
