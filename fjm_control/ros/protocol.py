"""What the spin loop asks of a node (:func:`fjm_control.ros.spin.spin_nodes`), with defaults.

Every fjm node class derives from :class:`FjmNode` beside its rclpy base and overrides what it
needs; a node that is no :class:`FjmNode` (``fjm run``'s own reader, a test's) gets the defaults
through :func:`hooks`.
"""

from __future__ import annotations

from typing import Any


class FjmNode:
    """The stop protocol of a node.

    ``finished``: the node's work is over and the process may stop; ``drain_quiet_s`` (s, None:
    no drain): after a stop, go on taking input until none has come for this long since
    ``last_input_at`` (``time.monotonic`` s), or until ``drained()`` after ``begin_drain()``;
    ``sources_quiet()``: with the launcher gone, the node may stop (its sources are quiet);
    ``on_exit()``: once the spin ends, before the readers' acknowledgements are awaited;
    ``ack_wait_s`` (s, None: none): how long to wait for every reliable reader to acknowledge what
    the node published; ``bad``: its counter of refused input (the exit report's), or None.
    """

    finished: bool = False
    drain_quiet_s: float | None = None
    last_input_at: float = 0.0
    ack_wait_s: float | None = None
    bad: Any = None

    def begin_drain(self) -> None:
        """A stop has come: note where input sent after it begins."""

    def drained(self) -> bool:
        """Input sent after the stop has arrived (nothing more is behind)."""
        return False

    def sources_quiet(self) -> bool:
        """No source of the node's input is live (its launcher is gone)."""
        return True

    def on_exit(self) -> None:
        """The spin has ended: write statistics, log totals."""


_DEFAULTS = FjmNode()


def hooks(node: Any) -> FjmNode:
    """``node``'s stop protocol: the node itself, or the defaults for a node that is no :class:`FjmNode`."""
    return node if isinstance(node, FjmNode) else _DEFAULTS
