"""``composed``: a whole control scheme's nodes in one process, on one executor.

``composed --scheme pd_flc_flc --ros-args --params-file config/pd_flc_flc.yaml``
builds the same node classes the separate entry points run (same names, same
parameter sections, ``-p node:param:=value`` for one node) and spins them
together: no process boundaries and one thread, for users who need the lowest
latency. Messages still go through the middleware, so the graph looks the
same from outside (recorders, ``fjm check-driver``, tools).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any

from fjm_control.core import schemes
from fjm_control.core.graph import COMPOSABLE
from fjm_control.ros.spin import run_nodes


def node_class(name: str) -> Any:
    """The Node subclass of executable ``name`` (one of :data:`COMPOSABLE`)."""
    exe = COMPOSABLE[name]
    return getattr(importlib.import_module(exe.module), exe.node_class)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv if argv is None else argv)
    ros_args = args[args.index("--ros-args"):] if "--ros-args" in args else []
    own = args[1:len(args) - len(ros_args)]
    ap = argparse.ArgumentParser(prog="composed", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scheme", choices=schemes.names(), default=schemes.DEFAULT)
    ap.add_argument("--nodes", default=None,
                    help="comma-separated subset of the scheme's nodes (default: all of them)")
    a = ap.parse_args(own)
    names = list(schemes.get(a.scheme).nodes) if a.nodes is None else [n for n in a.nodes.split(",") if n]
    unknown = [n for n in names if n not in COMPOSABLE]
    if unknown or not names:
        print(f"composed: unknown nodes {unknown}; known: {', '.join(COMPOSABLE)}", file=sys.stderr)
        return 2
    return run_nodes([node_class(n) for n in names], [args[0], *ros_args], "composed")


if __name__ == "__main__":
    raise SystemExit(main())
