"""Console-script entry points of the node executables: signals count from the first instruction.

A node module imports rclpy, numpy and scipy before its ``main`` runs (about a
second here). A SIGINT in that window raises KeyboardInterrupt wherever the
import happens to be, and inside some of the import machinery's callbacks
Python only prints "Exception ignored" and carries on: the signal was lost and
the node then ran until a second one (1 of 38 SIGINTs sent 1.0-1.4 s after the
start of ``zvdd_shaper``). Each entry point here first installs a handler that
only records SIGINT, SIGTERM, SIGHUP and :data:`LAUNCHER_LOST`, then imports the node module;
:func:`fjm_control.ros.spin.run_nodes` stops at once if one was recorded.

That still leaves the interpreter's own start-up and the import of this module,
where a signal can end the process with a traceback or, inside the same import
callbacks, be lost (seen once in 120 SIGINTs 0.05-0.15 s after the start of
``zvdd_shaper`` on Python 3.12 beside two busy loops). A launcher closes that
window with :func:`stop_signals_held`: the child starts with SIGINT, SIGTERM and SIGHUP
blocked, a signal sent meanwhile stays pending, and the entry point unblocks
them once its handler is in place, which takes the pending one. ``fjm run``
and ``fjm bench`` start every node so.
Each entry point also makes :data:`STACKS_SIGNAL` print every thread's Python stack to stderr (the
node's log under ``fjm run``), the node running on: ``fjm run`` sends it to a node that has not
stopped within its grace time, before killing it, so the log says where the node hung.
Before the node module (and with it numpy and scipy) is imported, the entry point also sets
:data:`BLAS_THREADS` to one thread unless the environment says otherwise: a node's linear algebra
is a few 4x4 products, and OpenBLAS's worker threads under SCHED_FIFO can hang the process (the
plant pinned to one CPU waited for ever in scipy's ``expm``, its caller spinning in
``exec_blas_async_wait`` for a worker of the same priority on the same CPU).
A node started by a launcher that asked for it (:mod:`fjm_control.ros.lifeline`) is tied to
that launcher before anything else: SIGTERM when the launcher ends, however it ends, or
:data:`LAUNCHER_LOST` for an executable that stops after its command sources
(``Executable.stops_last``: the plant or driver, the recorder), which then stops once its
sources have gone quiet (:func:`fjm_control.ros.spin.spin_nodes`). SIGHUP (a closed terminal, a dropped SSH
session) stops a node as SIGTERM does.
This module imports nothing but the standard library, the node table
(:mod:`fjm_control.core.graph`, itself standard library only) and :mod:`fjm_control.ros.lifeline`.
"""

from __future__ import annotations

import contextlib
import faulthandler
import importlib
import os
import signal
from typing import Any, Callable, Iterator

from fjm_control.core.graph import EXECUTABLES
from fjm_control.ros import lifeline

RECEIVED: list[int] = []
"""Signals received before the node's own handlers were installed."""
STOP_SIGNALS = frozenset((signal.SIGINT, signal.SIGTERM, signal.SIGHUP))
LAUNCHER_LOST = signal.SIGUSR2
"""The signal a ``stops_last`` executable gets when its launcher ends: it stops once its command
sources are quiet, at most :data:`fjm_control.ros.spin.LOST_GRACE_S` later."""
STACKS_SIGNAL = signal.SIGUSR1
"""Prints every thread's stack (faulthandler) and the node goes on."""
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Thread-count variables of the BLAS libraries numpy and scipy may load; a node sets each to 1
unless it is set."""


@contextlib.contextmanager
def stop_signals_held() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP blocked in the calling thread meanwhile: a process started inside
    inherits the block until its entry point takes them (a signal to this process meanwhile waits
    for the end of the block)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _record(signum: int, frame: Any) -> None:
    RECEIVED.append(signum)


def _entry(target: str, stops_last: bool = False) -> Callable[[], int]:
    module, func = target.split(":")
    lost = LAUNCHER_LOST if stops_last else signal.SIGTERM

    def main() -> int:
        for sig in (*STOP_SIGNALS, LAUNCHER_LOST):
            signal.signal(sig, _record)
        if lifeline.tie(lost) == lifeline.GONE:
            RECEIVED.append(signal.SIGTERM)
        faulthandler.register(STACKS_SIGNAL, all_threads=True)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
        for var in BLAS_THREADS:
            os.environ.setdefault(var, "1")
        return getattr(importlib.import_module(module), func)()

    main.__doc__ = f"Run ``{target}`` with signals recorded from the start."
    return main


for _name, _exe in EXECUTABLES.items():
    globals()[_name] = _entry(f"{_exe.module}:main", _exe.stops_last)
