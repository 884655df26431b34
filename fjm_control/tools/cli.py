"""``fjm``: one command line for the package's tools."""

from __future__ import annotations

import importlib
import signal
import sys

from fjm_control.ros import lifeline

COMMANDS = {
    "run": ("fjm_control.tools.run", "run a control scheme as separate ROS nodes on the simulated plant"),
    "reproduce": ("fjm_control.tools.reproduce", "run the paper's three schemes offline; Table IV and figures"),
    "calibrate": ("fjm_control.tools.calibrate", "re-run the search for the paper's unstated details"),
    "alternatives": ("fjm_control.tools.alternatives", "print the numbers behind each documented ambiguity"),
    "margins": ("fjm_control.tools.margins", "each scheme's delay margin computed, against its record"),
    "bench": ("fjm_control.bench.main", "measure the fuzzy engine, the offline loop, the live loop, its memory "
                                        "and this machine's floors"),
    "check-driver": ("fjm_control.tools.check_driver", "check the joint-state publisher against docs/hardware.md"),
    "report": ("fjm_control.tools.report", "metrics and figures of a recorded rosbag2 run, one row per step"),
    "reindex": ("fjm_control.tools.reindex", "make a bag whose recorder died before closing it readable again"),
    "param-docs": ("fjm_control.tools.param_docs", "write (or --check) the parameter tables of docs/interfaces.md"),
    "live-layout": ("fjm_control.tools.live_layout", "write (or --check) the Foxglove layout of the live view"),
    "identify": ("fjm_control.tools.identify", "estimate the deflection mode from a bag; rank and write shapers"),
    "link-profile": ("fjm_control.tools.twohost", "the Fast DDS profile of one host of a two-host deployment"),
}


def usage() -> str:
    lines = ["usage: fjm COMMAND [options]", "", "commands:"]
    width = max(len(name) for name in COMMANDS) + 2
    lines += [f"  {name:<{width}}{doc}" for name, (_, doc) in COMMANDS.items()]
    lines += ["", "fjm COMMAND --help describes a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(usage())
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(f"fjm: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    if lifeline.tie() == lifeline.GONE:
        return 128 + signal.SIGTERM
    module = importlib.import_module(COMMANDS[name][0])
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
