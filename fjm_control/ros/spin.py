"""The one spin loop of every fjm process: signals, executor, bounded slices, exit, clean-up.

The EventsExecutor of these wheels ignores signals inside an unbounded
``spin``; spinning in bounded slices lets a signal end the loop.
"""

from __future__ import annotations

import contextlib
import faulthandler
import json
import os
import signal
import sys
import time
from typing import Any, Callable, Collection, Sequence

import rclpy
from rclpy.node import Node

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

RCLError = _rclpy.RCLError
"""What ``rclpy.init`` raises on ROS arguments it cannot use (an unparsable parameter file)."""

from fjm_control.ros import entry, lifeline, realtime
from fjm_control.ros.parameters import log_unknown_overrides
from fjm_control.ros.protocol import hooks

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
LOST_GRACE_S = 5.0
"""s a node that stops after its sources (``sources_quiet()``: the plant's commands, the
recorder's topics) waits for them to go quiet once its launcher is gone
(:data:`fjm_control.ros.entry.LAUNCHER_LOST`), before it stops anyway."""
REPORT_ENV = "FJM_NODE_REPORTS"
"""A directory where each node writes ``<node name>.json`` as it exits: its counts of refused
input by kind (``bad_input``). ``fjm run`` sets it and reports the counts with the run."""

TEARDOWN_S = 10
"""s a process's middleware teardown (destroying its nodes, shutting rclpy down) may take: then
its threads' stacks go to stderr and, a second later, SIGALRM ends it (exit status -14, see
:data:`TEARDOWN_CUT`). Bounds :data:`TEARDOWN_SPIN`; a normal teardown takes a fraction of it."""
TEARDOWN_CUT = -signal.SIGALRM
"""The exit status of a process whose teardown :data:`TEARDOWN_S` cut short (its work was done)."""
TEARDOWN_SPIN = "https://github.com/eProsima/Fast-DDS/issues/6513"
"""Fast DDS 3.2's ``DomainParticipant::set_listener``, called when a participant is destroyed,
waits for a running discovery callback with an infinite timeout; built without
``pthread_cond_clockwait`` (the registry's wheels are) that wait never sleeps, keeps the mutex the
callback needs to finish, and spins forever. Peers tearing down together send those callbacks."""


PEERS_GONE_S = 5.0
"""s :func:`wait_gone` waits: a peer that stops leaves the graph within milliseconds (its
participant says goodbye on destruction); one killed leaves only when its lease expires."""
GHOST_S = 0.5
"""s a stopped node may stay listed with none of its topics' endpoints left before
:func:`wait_gone` takes it for gone. rmw_dds_common's graph cache re-creates a participant's
entry from a ``ros_discovery_info`` sample it reads after the participant's removal
(``GraphCache::update_participant_entities``), and nothing removes that entry again: the node's
name stays listed for good (seen in 1 stop of 20 beside two busy loops). Its endpoints, which
come from DDS discovery alone, are gone with the participant."""


def _with_endpoints(node: Node, names: set[str]) -> set[str]:
    """The names in ``names`` of nodes that own a publisher or subscription in ``node``'s graph."""
    found = set()
    for topic, _ in node.get_topic_names_and_types():
        for e in (*node.get_publishers_info_by_topic(topic), *node.get_subscriptions_info_by_topic(topic)):
            if e.node_name in names:
                found.add(e.node_name)
    return found


def wait_gone(node: Node, names: Collection[str], timeout: float = PEERS_GONE_S) -> bool:
    """Wait until no node named in ``names`` is left in ``node``'s graph: the removal of their
    participants, and the discovery callbacks it brings, is over, so that ``node``'s own can be
    destroyed next (:data:`TEARDOWN_SPIN`). A name listed without endpoints for :data:`GHOST_S`
    counts as gone. True once gone, False after ``timeout`` s."""
    wanted = set(names)
    end = time.monotonic() + timeout
    bare_since = None
    while True:
        listed = wanted.intersection(n for n, _ in node.get_node_names_and_namespaces())
        if not listed:
            return True
        now = time.monotonic()
        if _with_endpoints(node, listed):
            bare_since = None
        elif bare_since is None:
            bare_since = now
        elif now - bare_since >= GHOST_S:
            return True
        if now >= end:
            return False
        time.sleep(0.01)


@contextlib.contextmanager
def bounded_teardown(seconds: int = TEARDOWN_S):
    """Within: :data:`TEARDOWN_S`'s bound (stacks to stderr after ``seconds - 1`` s, SIGALRM at
    ``seconds``); both cancelled on leaving."""
    faulthandler.dump_traceback_later(max(1, seconds - 1), file=sys.stderr)
    old = signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        faulthandler.cancel_dump_traceback_later()
        signal.signal(signal.SIGALRM, old)


def make_executor(context: Any = None) -> Any:
    """The EventsExecutor where rclpy has it (about 3x less CPU at 1 kHz), else SingleThreaded."""
    kw = {} if context is None else {"context": context}
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(**kw)
    return EventsExecutor(**kw)


def record_signals(received: list[int], signals: Sequence[int] = STOP_SIGNALS) -> dict[int, Any]:
    """Make each of ``signals`` only append its number to ``received``; the handlers replaced."""

    def on_signal(signum: int, frame: Any) -> None:
        received.append(signum)

    return {sig: signal.signal(sig, on_signal) for sig in signals}


DRAIN_LIMIT_S = 20.0
"""The longest a node that drains (``drain_quiet_s``) goes on taking input after a stop."""


def drain(executor: Any, nodes: Sequence[Node], stop: list[int], limit: float = DRAIN_LIMIT_S) -> None:
    """Go on spinning while a node with ``drain_quiet_s`` (s) still takes input it is behind on:
    until each has had none (``last_input_at``, ``time.monotonic`` s) for its quiet time or has
    caught up (its ``drained()``, asked after ``begin_drain()``: it received input sent after
    the stop), a further signal arrives in ``stop``, or ``limit`` s have passed."""
    draining = [n for n in nodes if hooks(n).drain_quiet_s is not None]
    if not draining:
        return
    for n in draining:
        n.begin_drain()
    signals = len(stop)
    draining[0].get_logger().info("stopping once no input has come for "
                                  f"{max(n.drain_quiet_s for n in draining):g} s (signal again to stop now)")
    end = time.monotonic() + limit
    context = draining[0].context
    while time.monotonic() < end and context.ok() and len(stop) <= signals:
        now = time.monotonic()
        if all(now - n.last_input_at > n.drain_quiet_s or n.drained() for n in draining):
            return
        executor.spin_once(timeout_sec=0.01)


def wait_for_acks(nodes: Sequence[Any]) -> bool:
    """Wait until every reliable reader has acknowledged what the publishers of the nodes with
    an ``ack_wait_s`` (s) sent, that long in all: a writer that exits at once takes with it the
    samples a lagging reader has yet to receive again (the last samples of a lock-step run, which
    a loaded recorder had dropped); a dead reader costs the whole wait. True if all were
    acknowledged."""
    from rclpy.duration import Duration

    waiting = [n for n in nodes if hooks(n).ack_wait_s is not None]
    end = time.monotonic() + max((n.ack_wait_s for n in waiting), default=0.0)
    ok = True
    for node in waiting:
        for pub in node.publishers:
            left = max(0.0, end - time.monotonic())
            ok = bool(pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))) and ok
    return ok


def _quiet_or_late(nodes: Sequence[Node], lost_at: float) -> str | None:
    """Why to stop now that the launcher is gone: every node with ``sources_quiet()`` has no live
    source, or :data:`LOST_GRACE_S` has passed since ``lost_at`` (``time.monotonic`` s); None to
    go on."""
    if all(hooks(n).sources_quiet() for n in nodes):
        return "its sources quiet"
    if time.monotonic() - lost_at >= LOST_GRACE_S:
        return f"input still arriving {LOST_GRACE_S:g} s later"
    return None


def spin_nodes(nodes: Sequence[Node], stop: list[int], until: Callable[[], bool] | None = None,
               period: float = 0.1, lost: list[int] | None = None) -> None:
    """Spin ``nodes`` on one executor in slices of at most ``period`` s until ``stop`` is not
    empty, a node is ``finished``, ``until()`` (asked at most every ``period`` s) is true, or
    ``lost`` is not empty (the launcher is gone) and the nodes' sources are quiet
    (:func:`_quiet_or_late`); then
    let the nodes that drain take in what is still arriving (:func:`drain`), call each node's
    ``on_exit``, wait for its readers to acknowledge what it published (:func:`wait_for_acks`),
    and shut the executor down."""
    context = nodes[0].context if nodes else None
    executor = make_executor(context)
    try:
        for node in nodes:
            executor.add_node(node)
        next_check = 0.0
        lost_at = None
        while not stop and (context is None or context.ok()) and not any(hooks(n).finished for n in nodes):
            executor.spin_once(timeout_sec=min(period, 0.01) if lost else period)
            if lost:
                lost_at = lost_at if lost_at is not None else time.monotonic()
                why = _quiet_or_late(nodes, lost_at)
                if why is not None:
                    nodes[0].get_logger().warning(f"launcher gone: stopping, {why}")
                    break
            if until is not None:
                now = time.monotonic()
                if now >= next_check:
                    next_check = now + period
                    if until():
                        break
        drain(executor, nodes, stop)
        for n in nodes:
            hooks(n).on_exit()
        for _ in range(3):
            executor.spin_once(timeout_sec=0.01)
        wait_for_acks(nodes)
    finally:
        executor.shutdown()


def write_report(node: Node, directory: str) -> None:
    """``<directory>/<node name>.json``: the node's counts of refused input (:data:`REPORT_ENV`);
    never raises."""
    bad = hooks(node).bad
    try:
        path = os.path.join(directory, f"{node.get_name()}.json")
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w") as f:
            json.dump({"bad_input": dict(bad.counts) if bad is not None else {}}, f)
        os.replace(tmp, path)
    except (OSError, TypeError, ValueError) as exc:
        node.get_logger().warning(f"could not write the exit report into {directory}: {exc}")


def run_nodes(factories: Sequence[Callable[[], Node]], args: list[str], prog: str) -> int:
    """Tie the process to its launcher if one asked (:mod:`fjm_control.ros.lifeline`; an entry
    point has done so already), apply the real-time request of the environment (before
    ``rclpy.init``, so the middleware's threads inherit it), init rclpy with ``args``, stop on
    SIGINT/SIGTERM/SIGHUP (also one received before, see :mod:`fjm_control.ros.entry`), or once
    the launcher is gone, build the nodes, apply the GC mode, log
    ``ready`` from each (a client's proof that the process has matched it, see
    :mod:`fjm_control.ros.first_call`), spin them together until a signal or a node is
    ``finished``, then destroy them and shut down, within :func:`bounded_teardown`.

    Returns 0, or 2 when a parameter file cannot be read, the real-time variables or the ROS
    arguments cannot be parsed or a node refuses its parameters (``prog: message`` on stderr).
    Overrides that name no parameter of a node are logged as a warning."""
    if lifeline.tie() == lifeline.GONE:
        return 0
    for path in params_files(args):
        try:
            with open(path, "rb"):
                pass
        except OSError as exc:
            print(f"{prog}: cannot read parameter file {path}: {exc.strerror}", file=sys.stderr)
            return 2
    try:
        request, gc_mode = realtime.from_environment()
    except ValueError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    refusals = realtime.apply(request)
    try:
        rclpy.init(args=args)
    except RCLError as exc:
        print(f"{prog}: the ROS arguments could not be used: {exc}", file=sys.stderr)
        return 2
    stop: list[int] = []
    lost: list[int] = []
    record_signals(stop)
    record_signals(lost, (entry.LAUNCHER_LOST,))
    if entry.RECEIVED:
        rclpy.try_shutdown()
        return 0
    nodes: list[Node] = []
    try:
        try:
            for factory in factories:
                nodes.append(factory())
        except ValueError as exc:
            print(f"{prog}: {exc}", file=sys.stderr)
            return 2
        for node in nodes:
            log_unknown_overrides(node)
            node.get_logger().info("ready")
        for refused in refusals:
            nodes[0].get_logger().warning(f"real-time request refused: {refused}")
        realtime.apply_gc(gc_mode)
        spin_nodes(nodes, stop, lost=lost)
        reports = os.environ.get(REPORT_ENV)
        if reports:
            for node in nodes:
                write_report(node, reports)
    finally:
        with bounded_teardown():
            for node in nodes:
                node.destroy_node()
            if rclpy.ok():
                rclpy.try_shutdown()
    return 0


def params_files(args: Sequence[str]) -> list[str]:
    """The files named by ``--params-file`` among the ROS arguments of ``args``."""
    ros = list(args[args.index("--ros-args"):]) if "--ros-args" in args else []
    return [ros[i + 1] for i, a in enumerate(ros[:-1]) if a == "--params-file"]


def run_node(factory: Callable[[], Node], argv: list[str] | None = None) -> int:
    """:func:`run_nodes` for one node, with ``sys.argv`` (or ``argv``) and the executable's name."""
    args = sys.argv if argv is None else argv
    return run_nodes([factory], args, args[0].rsplit("/", 1)[-1])
