"""Per-sample times of the loop's hops, for ``fjm bench``'s hop budget; off unless the environment
variable ``FJM_HOP_TRACE`` names a directory.

A node marks, for the sample stamp it handles, when a message reached its callback (``in``, or
``in:<input>`` in the mixer), when it began to publish its answer (``pub``) and when that call
returned (``sent``), on ``time.monotonic_ns()``: CLOCK_MONOTONIC, one clock for every process of
the machine, so the marks of different nodes can be subtracted. At exit it writes
``<dir>/<node>.npz`` (``kind`` index into ``kinds``, ``stamp`` ns, ``t`` ns). A mark is three
integers added to one ``array('q')`` in a single ``extend`` (atomic under the GIL, so a plant
publishing from its clock thread and receiving in the executor's marks safely; and no object the
garbage collector tracks is kept: a list of tuples grew by thousands of them a second and set off
full collections of 10 ms inside the traced callbacks). A node gets it from
:func:`fjm_control.ros.instrument.marks_for`; untraced, its marks go to a tracer that does nothing.
:mod:`fjm_control.bench.hops` joins the files.
"""

from __future__ import annotations

import os
import time
from array import array

from fjm_control.ros.instrument import ENV


class HopTrace:
    """The marks of one node; ``on`` is False (and nothing is kept) unless ``FJM_HOP_TRACE`` (or
    ``directory``) names a directory."""

    def __init__(self, node_name: str, directory: str | None = None) -> None:
        d = directory if directory is not None else os.environ.get(ENV, "")
        self.path = os.path.join(d, f"{node_name}.npz") if d else None
        self.on = self.path is not None
        self.kinds: list[str] = []
        self._index: dict[str, int] = {}
        self._marks = array("q")

    def kind(self, name: str) -> int:
        """The index of mark kind ``name`` (registered on first use)."""
        i = self._index.get(name)
        if i is None:
            i = self._index[name] = len(self.kinds)
            self.kinds.append(name)
        return i

    def now(self) -> int:
        """``time.monotonic_ns()``: the time of an arrival, taken before its stamp is read."""
        return time.monotonic_ns()

    def mark(self, kind: int, stamp_ns: int) -> None:
        """Now, for the sample stamped ``stamp_ns``, under ``kind`` (from :meth:`kind`)."""
        self._marks.extend((kind, stamp_ns, time.monotonic_ns()))

    def mark_at(self, kind: int, stamp_ns: int, t_ns: int) -> None:
        """``t_ns`` (``time.monotonic_ns()``, taken before the stamp was read), for ``stamp_ns``."""
        self._marks.extend((kind, stamp_ns, t_ns))

    def save(self) -> str | None:
        """Write the marks (if on); the file's path."""
        if self.path is None:
            return None
        import numpy as np

        marks = np.array(self._marks, dtype=np.int64).reshape(-1, 3)
        np.savez(self.path, kind=marks[:, 0], stamp=marks[:, 1], t=marks[:, 2], kinds=np.array(self.kinds))
        return self.path
