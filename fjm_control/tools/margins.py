"""``fjm margins``: each scheme's delay margin computed by the offline loop, against its record.

The margin a scheme tolerates (:func:`fjm_control.offline.delay_margin.delay_margin`) is data
of its record (:attr:`fjm_control.core.schemes.Scheme.delay_margin_ms`), which ``fjm run`` and
the launch files read to set the plant's ``max_command_age`` and ``latency_warning``. This
command computes it again at the default rate; ``--check`` fails when a record disagrees.
"""

from __future__ import annotations

import argparse
import json
import sys

from fjm_control.core import schemes
from fjm_control.core.defaults import RATE_HZ, margin_settings
from fjm_control.offline.delay_margin import CRITERION, delay_margin


def margins(names: tuple[str, ...] | None = None) -> dict[str, dict[str, float]]:
    """Per scheme: the record's margin and the computed one (ms, at the default rate), and the
    plant settings the record gives."""
    out = {}
    for name in names if names is not None else schemes.names():
        record = schemes.get(name)
        computed = delay_margin(name, 1.0 / RATE_HZ).ms
        out[name] = {"record_ms": record.delay_margin_ms, "computed_ms": computed,
                     **margin_settings(record.delay_margin_ms, RATE_HZ)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm margins", description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when a record differs from the computed margin")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    out = margins()
    wrong = [n for n, m in out.items() if m["record_ms"] != m["computed_ms"]]
    if a.json:
        print(json.dumps(out))
    else:
        print(f"delay margins at {RATE_HZ:g} Hz ({CRITERION.describe()}):")
        for name, m in out.items():
            flag = "" if name not in wrong else f"  <- the record says {m['record_ms']:g} ms"
            print(f"  {schemes.get(name).label:<12} {m['computed_ms']:g} ms: max_command_age "
                  f"{m['max_command_age'] * 1e3:g} ms, latency_warning {m['latency_warning'] * 1e3:g} ms{flag}")
    if wrong and a.check:
        print(f"fjm margins: the records of {', '.join(wrong)} differ from the computed margins "
              "(fjm_control/core/schemes.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
