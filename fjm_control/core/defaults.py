"""Defaults shared by the nodes, the offline tools and the deployment library: one place each.

The node specs (:mod:`fjm_control.core.params` fields), ``fjm run``, the launch files,
``fjm check-driver`` and the docs read them from here. Standard library only.
"""

from __future__ import annotations

from typing import Any

from fjm_control.core.params import spec

RATE_HZ = 1000.0
"""Hz: the sample rate of the plant, the driver and every controller (the paper's 1 ms)."""

RATE_RANGE_HZ = (1.0, 20000.0)
"""Hz: the sample rates a node or ``fjm run --rate`` accepts."""

COMMAND_TIMEOUT_S = 0.003
"""s: the watchdog of the plant and the driver: a command older than this applies 0 V."""

COMMAND_TIMEOUT_RANGE_S = (1e-4, 1.0)
"""s: the watchdogs a plant or a driver accepts."""

MAX_COMMAND_AGE_S = 0.004
"""s: the default ``max_command_age`` of ``plant_sim`` and ``fjm_driver``, below the smallest
delay margin of the paper's schemes at 1 kHz (5 ms, PD-FLC-FLC); ``fjm run`` and the launch
files derive it from the scheme's margin (:func:`margin_settings`)."""

LATENCY_WARNING_S = 0.0025
"""s: the default ``latency_warning`` of ``plant_sim`` and ``fjm_driver``: half the smallest delay
margin of the paper's schemes at 1 kHz."""

PROFILE = "paper"
"""The plant profile ``plant_sim`` and ``fjm_driver device:=sim`` simulate by default (Table I)."""

REALTIME_LEAD_S = 1.5
"""s: real-time runs step this long after the first sample. Under fjm's Fast DDS profiles a
participant announces itself every 0.5 s, so a pair of nodes that missed each other's start-up
burst (a busy start on two cores) matches within 0.5 s: the step waits until the whole graph is
connected (with Fast DDS's default of 3 s, set ``start_delay: 4.0`` for the reference)."""


def margin_settings(margin_ms: float, rate_hz: float) -> dict[str, float]:
    """``latency_warning`` and ``max_command_age`` (s) of a plant or driver running a scheme whose
    delay margin is ``margin_ms`` at ``rate_hz``: warn at half the margin, drop an answer older than
    the margin less one period (at least one period)."""
    period = 1.0 / rate_hz
    margin_s = margin_ms * 1e-3
    return {"latency_warning": margin_s / 2, "max_command_age": max(margin_s - period, period)}


def rate_spec(doc: str = "sample rate") -> Any:
    """The read-only ``rate_hz`` parameter (Hz) of a node: :data:`RATE_HZ` in :data:`RATE_RANGE_HZ`."""
    return spec(RATE_HZ, *RATE_RANGE_HZ, unit="Hz", read_only=True, doc=doc)


def command_timeout_spec() -> Any:
    """The read-only ``command_timeout`` parameter (s) of a plant or a driver."""
    return spec(COMMAND_TIMEOUT_S, *COMMAND_TIMEOUT_RANGE_S, unit="s", read_only=True,
                doc="watchdog: a command older than this applies 0 V")
