"""Native stacks of a hung process, for its log: the Python stacks a node's entry point prints
(:data:`~fjm_control.ros.entry.STACKS_SIGNAL`) end where a hang enters the middleware."""

from __future__ import annotations

import os
import shutil
import subprocess

GDB_TIMEOUT_S = 60.0
"""Longest wait for ``gdb`` to attach and print, s."""


def save_native_stacks(pid: int) -> str | None:
    """Write every thread's native stack of process ``pid`` (``gdb``, where installed) to
    ``<its stdout file>.stacks.txt``; that path, or None when there is no gdb or no such file."""
    gdb = shutil.which("gdb")
    try:
        out = os.readlink(f"/proc/{pid}/fd/1")
    except OSError:
        return None
    if gdb is None or not out.startswith("/") or out.startswith("/dev/"):
        return None
    path = out + ".stacks.txt"
    with open(path, "w") as f:
        try:
            subprocess.run([gdb, "-p", str(pid), "-batch", "-ex", "thread apply all bt"], stdout=f,
                           stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, timeout=GDB_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            f.write(f"gdb took over {GDB_TIMEOUT_S:g} s\n")
    return path
