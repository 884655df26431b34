"""``fjm reindex BAG``: make a bag whose recorder died before closing it readable again.

Keeps every complete message (:mod:`fjm_control.io.reindex`), says how many it recovered per
topic and up to which stamp, and keeps the original storage file as ``<name>.orig``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from fjm_control.io.bag import BagError
from fjm_control.io.reindex import reindex


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm reindex", description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=pathlib.Path, help="the bag directory (or its storage file)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    try:
        r = reindex(a.bag)
    except (BagError, OSError) as exc:
        print(f"fjm reindex: {exc}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(r.as_dict()))
        return 0
    d = r.as_dict()
    print(f"reindexed {r.path} ({r.storage}): {r.messages} messages recovered over {d['last_log_s']:.3f} s "
          f"of log time; " + ", ".join(f"{t} {n}" for t, n in r.per_topic.items()))
    for topic, ns in r.last_stamp_ns.items():
        print(f"  {topic}: last header stamp {ns // 1_000_000_000}.{ns % 1_000_000_000:09d}")
    for why in r.stopped:
        print(f"  read stopped: {why} (what follows was lost with the recorder)")
    print(f"  original kept as {', '.join(str(p) for p in r.backup)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
