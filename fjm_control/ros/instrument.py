"""The hook through which a node marks the times of its loop's hops (``fjm bench``'s hop budget).

A node holds :func:`marks_for`'s object and calls it on every sample; unless the environment
variable :data:`ENV` names a directory that object does nothing (:class:`NoMarks`), and the
tracer of the measurement package (:mod:`fjm_control.bench.hop_trace`, loaded by name, so that
the runtime imports nothing of it) is used only when it does.
"""

from __future__ import annotations

import importlib
import os

ENV = "FJM_HOP_TRACE"
TRACER = "fjm_control.bench.hop_trace"
"""The module whose ``HopTrace(node_name, directory)`` marks when :data:`ENV` is set."""


class NoMarks:
    """Marks nothing: the per-sample calls of a node that is not traced."""

    on = False

    def kind(self, name: str) -> int:
        return 0

    def now(self) -> int:
        return 0

    def mark(self, kind: int, stamp_ns: int) -> None:
        pass

    def mark_at(self, kind: int, stamp_ns: int, t_ns: int) -> None:
        pass

    def save(self) -> None:
        pass


NO_MARKS = NoMarks()


def marks_for(node_name: str):
    """The marks of ``node_name``: the tracer when :data:`ENV` names a directory, else :data:`NO_MARKS`."""
    directory = os.environ.get(ENV, "")
    if not directory:
        return NO_MARKS
    return importlib.import_module(TRACER).HopTrace(node_name, directory)
