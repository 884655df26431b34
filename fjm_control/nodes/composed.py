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
import signal
import sys
from typing import Any

import rclpy

from fjm_control.ros import entry
from fjm_control.ros.common import spin_nodes

CLASSES = {
    "plant_sim": "fjm_plant_sim.nodes.plant_sim:PlantSimNode",
    "reference": "fjm_control.nodes.reference:ReferenceNode",
    "zvdd_shaper": "fjm_control.nodes.zvdd_shaper:ShaperNode",
    "pd_flc": "fjm_control.nodes.pd_flc:PDFLCNode",
    "nc_flc": "fjm_control.nodes.nc_flc:NCFLCNode",
    "mixer": "fjm_control.nodes.mixer:MixerNode",
}
"""Node name -> class, for every node a scheme can compose."""


def node_class(name: str) -> Any:
    module, cls = CLASSES[name].split(":")
    return getattr(importlib.import_module(module), cls)


def main(argv: list[str] | None = None) -> int:
    from fjm_control.tools.run import NODES

    args = list(sys.argv if argv is None else argv)
    ros_args = args[args.index("--ros-args"):] if "--ros-args" in args else []
    own = args[1:len(args) - len(ros_args)]
    ap = argparse.ArgumentParser(prog="composed", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scheme", choices=tuple(NODES), default="pd_flc_flc")
    ap.add_argument("--nodes", default=None,
                    help="comma-separated subset of the scheme's nodes (default: all of them)")
    a = ap.parse_args(own)
    names = list(NODES[a.scheme]) if a.nodes is None else [n for n in a.nodes.split(",") if n]
    unknown = [n for n in names if n not in CLASSES]
    if unknown or not names:
        print(f"composed: unknown nodes {unknown}; known: {', '.join(CLASSES)}", file=sys.stderr)
        return 2
    rclpy.init(args=[args[0], *ros_args])
    stop = {"now": False}
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.__setitem__("now", True))
    stop["now"] = bool(entry.RECEIVED)
    nodes: list[Any] = []
    try:
        try:
            for n in names:
                nodes.append(node_class(n)())
        except ValueError as exc:
            print(f"composed: {exc}", file=sys.stderr)
            return 2
        spin_nodes(nodes, stop)
    finally:
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
