"""Console-script entry points of the node executables: signals count from the first instruction.

A node module imports rclpy, numpy and scipy before its ``main`` runs (about a
second here). A SIGINT in that window raises KeyboardInterrupt wherever the
import happens to be, and inside some of the import machinery's callbacks
Python only prints "Exception ignored" and carries on: the signal was lost and
the node then ran until a second one (1 of 38 SIGINTs sent 1.0-1.4 s after the
start of ``zvdd_shaper``). Each entry point here first installs a handler that
only records SIGINT and SIGTERM, then imports the node module;
:func:`fjm_control.ros.spin.run_nodes` stops at once if one was recorded.
This module imports nothing but the standard library and the node table
(:mod:`fjm_control.core.graph`, itself standard library only).
"""

from __future__ import annotations

import importlib
import signal
from typing import Any, Callable

from fjm_control.core.graph import EXECUTABLES

RECEIVED: list[int] = []
"""Signals received before the node's own handlers were installed."""


def _record(signum: int, frame: Any) -> None:
    RECEIVED.append(signum)


def _entry(target: str) -> Callable[[], int]:
    module, func = target.split(":")

    def main() -> int:
        signal.signal(signal.SIGINT, _record)
        signal.signal(signal.SIGTERM, _record)
        return getattr(importlib.import_module(module), func)()

    main.__doc__ = f"Run ``{target}`` with signals recorded from the start."
    return main


for _name, _exe in EXECUTABLES.items():
    globals()[_name] = _entry(f"{_exe.module}:main")
