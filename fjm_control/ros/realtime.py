"""Process-level real-time settings for a node: SCHED_FIFO, locked memory, CPU affinity, GC.

``fjm run --realtime`` passes the request to every node it starts through the
environment (:data:`ENV`), so the entry points stay plain ``ros2 run``
executables; a user starting a node by hand sets the same variable. Whatever
the operating system refuses is reported as a warning and the node runs on
without it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
from dataclasses import dataclass

ENV = "FJM_REALTIME"
"""``<priority>[:<cpu>[,<cpu>...]]``: SCHED_FIFO priority (1-99) and optional CPU list; ``0`` = off."""
GC_ENV = "FJM_GC"
"""``freeze`` (move everything built at start-up out of the collector's reach), ``off``, or unset."""

MCL_CURRENT, MCL_FUTURE = 1, 2


@dataclass(frozen=True)
class Request:
    """What to ask the operating system for."""

    priority: int = 0
    cpus: tuple[int, ...] = ()
    lock_memory: bool = True

    @classmethod
    def parse(cls, text: str | None) -> "Request":
        """From :data:`ENV`'s format; ValueError naming the variable on bad text."""
        if text is None or text.strip() in ("", "0"):
            return cls()
        head, _, cpus = text.partition(":")
        try:
            prio = int(head)
            cpu_list = tuple(int(c) for c in cpus.split(",") if c.strip()) if cpus else ()
        except ValueError:
            raise ValueError(f"{ENV}={text!r}: expected <priority 1-99>[:<cpu>,...]") from None
        if not 1 <= prio <= 99:
            raise ValueError(f"{ENV}={text!r}: priority must be in [1, 99]")
        if any(c < 0 for c in cpu_list):
            raise ValueError(f"{ENV}={text!r}: CPU numbers must be >= 0")
        return cls(prio, cpu_list)


def apply(req: Request) -> list[str]:
    """Apply ``req`` to this process; the list says what was refused (empty: all granted)."""
    refused: list[str] = []
    if req.cpus:
        try:
            os.sched_setaffinity(0, set(req.cpus))
        except (OSError, ValueError) as exc:
            refused.append(f"CPU affinity {list(req.cpus)}: {exc}")
    if req.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(req.priority))
        except (OSError, AttributeError) as exc:
            refused.append(f"SCHED_FIFO priority {req.priority}: {exc} (needs CAP_SYS_NICE or an rtprio limit)")
        if req.lock_memory:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
                refused.append(f"mlockall: {os.strerror(ctypes.get_errno())} (needs CAP_IPC_LOCK or a memlock limit)")
    return refused


def apply_gc(mode: str | None) -> None:
    """``freeze``: start-up objects leave the collector; ``off``: no cyclic collection at all."""
    if mode is None or mode == "":
        return
    if mode == "freeze":
        gc.collect()
        gc.freeze()
    elif mode == "off":
        gc.collect()
        gc.disable()
    else:
        raise ValueError(f"{GC_ENV}={mode!r}: expected freeze or off")


def from_environment() -> list[str]:
    """Apply :data:`ENV` and :data:`GC_ENV` if set; the refusals, as warnings to log."""
    apply_gc(os.environ.get(GC_ENV))
    return apply(Request.parse(os.environ.get(ENV)))
