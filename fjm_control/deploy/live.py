"""The live view of a run (``fjm run --live``): its address, checked before anything starts, and
what it sent."""

from __future__ import annotations

import errno
import json
import pathlib
import socket

from fjm_control.core.live import LOOPBACK
from fjm_control.deploy.spec import RunSpec


def free_port(host: str | None, port: int) -> int:
    """``port`` on ``host`` (None: 127.0.0.1) once a socket could bind it (0: the free port the
    system gave); ValueError naming the address when it is taken or not this machine's."""
    where = host if host is not None else LOOPBACK
    with socket.socket(socket.AF_INET6 if ":" in where else socket.AF_INET, socket.SOCK_STREAM) as s:
        # As the server binds: a port left in TIME_WAIT by the last run's connections is free.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((where, port))
        except OSError as exc:
            why = "is in use (another live view or Foxglove bridge?)" if exc.errno == errno.EADDRINUSE \
                else f"cannot be bound: {exc.strerror}"
            raise ValueError(f"the live view's address {where}:{port} {why}; --live PORT chooses another "
                             f"port, --live 0 any free one (nothing started)") from None
        return s.getsockname()[1]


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
