"""The live view of a run (``fjm run --live``): its address, checked before anything starts, and
what it sent."""

from __future__ import annotations

import errno
import json
import pathlib
import random
import socket

from fjm_control.core.live import LOOPBACK
from fjm_control.deploy.spec import RunSpec


CHOSEN_PORTS = (20000, 32768)
"""Where ``--live 0`` looks for a free port: below Linux's default range of ephemeral ports
(32768-60999), so that no client's own outgoing connection, polling for the server, can take it
first (a TCP connection to a free port in that range can connect to itself)."""


def _bindable(where: str, port: int) -> bool | OSError:
    with socket.socket(socket.AF_INET6 if ":" in where else socket.AF_INET, socket.SOCK_STREAM) as s:
        # As the server binds: a port left in TIME_WAIT by the last run's connections is free.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((where, port))
        except OSError as exc:
            return exc
        return True


def free_port(host: str | None, port: int) -> int:
    """``port`` on ``host`` (None: 127.0.0.1) once a socket could bind it; for 0, a free port of
    :data:`CHOSEN_PORTS`, from a random start. ValueError naming the address when it is taken or
    not this machine's."""
    where = host if host is not None else LOOPBACK
    if port == 0:
        lo, hi = CHOSEN_PORTS
        start = random.randrange(lo, hi)
        for k in range(hi - lo):
            candidate = lo + (start - lo + k) % (hi - lo)
            if _bindable(where, candidate) is True:
                return candidate
        raise ValueError(f"no free port in {lo}-{hi - 1} on {where} for the live view (nothing started)")
    got = _bindable(where, port)
    if got is not True:
        why = "is in use (another live view or Foxglove bridge?)" if got.errno == errno.EADDRINUSE \
            else f"cannot be bound: {got.strerror}"
        raise ValueError(f"the live view's address {where}:{port} {why}; --live PORT chooses another "
                         f"port, --live 0 any free one (nothing started)")
    return port


def live_url(spec: RunSpec) -> str:
    """The WebSocket URL the Foxglove app opens for ``spec``'s live view."""
    host = spec.live_host if spec.live_host is not None else LOOPBACK
    return f"ws://{f'[{host}]' if ':' in host else host}:{spec.live}"


def live_summary(stats: pathlib.Path, url: str) -> dict:
    """``run.live`` of a run's results: the URL and, per channel, the messages sent and their rate
    (Hz, over the span of their log times), from the view's exit statistics; ``error`` when it
    wrote none."""
    try:
        data = json.loads(stats.read_text())
    except (OSError, ValueError) as exc:
        return {"url": url, "error": f"no statistics from fjm_live ({exc})"}
    channels = {}
    for topic, c in data.get("channels", {}).items():
        span = (c["last_ns"] - c["first_ns"]) * 1e-9
        channels[topic] = {"messages": c["messages"],
                           "rate_hz": (c["messages"] - 1) / span if span > 0 else None}
    return {"url": url, "channels": channels, "bad_input": data.get("bad_input", {})}
