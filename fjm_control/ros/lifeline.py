"""A child's life tied to its launcher's: the child stops when the launcher ends, however it ends.

The launcher names itself in :data:`ENV` in the child's environment (:func:`child_env`); the
child, first thing in its entry point, asks the kernel for a signal when its parent dies (Linux
``PR_SET_PDEATHSIG``) and then checks that its parent is still the launcher (:func:`tie`). The
check covers a launcher that died between the fork and the request: the child has then been
given to another parent already. Setting the request in the child, after ``exec``, keeps it out
of ``preexec_fn`` (unsafe in a launcher that already runs threads, as every rclpy process does).

The kernel sends the signal when the *thread* that forked the child exits, not only the
process: a launcher starts its children from a thread that lives as long as it does (its main
thread). A node that a user starts by hand or from a launch file of their own has no :data:`ENV`
and is tied to nothing. An :data:`ENV` that names a live process other than the parent was
inherited through a process that is not a launcher: it is dropped and ties nothing.

``python -m fjm_control.ros.lifeline CMD ...`` ties itself, then becomes ``CMD`` (``exec``; the
request survives it, unless ``CMD`` is set-user-ID, set-group-ID or has file capabilities): the
form for a child that is not an fjm entry point.

Standard library only.
"""

from __future__ import annotations

import ctypes
import os
import pathlib
import signal
import sys
from collections.abc import Mapping, Sequence

ENV = "FJM_LAUNCHER_PID"
"""``<pid>:<start time>`` of the launcher (the start time in clock ticks since boot, field 22 of
``/proc/<pid>/stat``, so that a reused pid is not taken for it), in the environment of each
child it ties to itself."""
PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal the calling process gets when its parent thread exits."""

TIED, UNTIED, GONE = "tied", "untied", "launcher gone"
"""What :func:`tie` found: tied to the launcher; no launcher asked (or a stale :data:`ENV`); the
launcher had already ended (the caller stops at once)."""


def start_time(pid: int) -> str | None:
    """The start time of the live process ``pid`` (clock ticks since boot, as text); None when
    there is none or it has exited (a zombie not yet reaped)."""
    try:
        fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return None if fields[0] in ("Z", "X") else fields[19]


def child_env(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: this process's environment) with :data:`ENV` naming this process."""
    out = dict(os.environ if env is None else env)
    out[ENV] = f"{os.getpid()}:{start_time(os.getpid())}"
    return out


def _prctl_pdeathsig(signum: int) -> bool:
    """Ask for ``signum`` when the parent thread exits (0 clears the request); False where the
    system has no ``prctl`` (not Linux)."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    return libc.prctl(PR_SET_PDEATHSIG, ctypes.c_ulong(signum), 0, 0, 0) == 0


def alive(pid: int) -> bool:
    """Whether a process ``pid`` exists and has not exited (a zombie has)."""
    return start_time(pid) is not None


def tie(signum: int = signal.SIGTERM, environ: dict[str, str] | None = None) -> str:
    """Tie this process to the launcher named in :data:`ENV` (removed from ``environ``, default
    ``os.environ``, so that this process's own children do not inherit it): ``signum`` comes when
    it ends. :data:`TIED`, :data:`UNTIED` (no launcher asked; a malformed or stale :data:`ENV`) or
    :data:`GONE` (it had ended before the request: the caller stops now)."""
    environ = os.environ if environ is None else environ
    text = environ.pop(ENV, None)
    if text is None:
        return UNTIED
    pid, _, started = text.partition(":")
    try:
        launcher = int(pid)
    except ValueError:
        return UNTIED
    if launcher <= 1 or not started or not _prctl_pdeathsig(signum):
        return UNTIED
    if os.getppid() == launcher:
        return TIED
    if start_time(launcher) == started:
        _prctl_pdeathsig(0)
        return UNTIED
    return GONE


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fjm_control.ros.lifeline [--] CMD ...``: tie, then exec ``CMD``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["--"]:
        args = args[1:]
    if not args:
        print("usage: python -m fjm_control.ros.lifeline [--] CMD [ARG ...]", file=sys.stderr)
        return 2
    if tie() == GONE:
        return 128 + signal.SIGTERM
    try:
        os.execvp(args[0], args)
    except OSError as exc:
        print(f"lifeline: cannot run {args[0]}: {exc.strerror}", file=sys.stderr)
        return 127


def wrap(cmd: Sequence[str]) -> list[str]:
    """``cmd`` started through :func:`main`: tied to the launcher whose :func:`child_env` it gets."""
    return [sys.executable, "-m", "fjm_control.ros.lifeline", "--", *cmd]


if __name__ == "__main__":
    raise SystemExit(main())
