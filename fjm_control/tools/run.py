"""``fjm run``: bring up a whole control scheme as separate ROS processes on the simulated plant.

Starts each node of the scheme through its entry point with the scheme's
parameter file, records ``/fjm/joint_states`` in this process, stops the
nodes one at a time with SIGINT (then SIGTERM, then SIGKILL) and prints the metrics of the
recorded step response (the keys of ``fjm reproduce --json``). The library behind it is
:mod:`fjm_control.deploy`; a launch file starts the same nodes with the same settings.

DDS traffic stays on this machine and on a private ``ROS_DOMAIN_ID`` unless the caller set
them: UDP on loopback alone unless the caller names a Fast DDS profile; ``--transport`` chooses
Fast DDS's transport.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import sys

from fjm_control.core import schemes
from fjm_control.core.defaults import RATE_HZ
from fjm_control.core.live import DEFAULT_PORT
from fjm_control.deploy.environment import LOCK_MODES, PUBLICATION_ENV, PUBLICATION_MODES, TRANSPORTS
from fjm_control.deploy.session import run
from fjm_control.deploy.shm import clean_shm, shm_entries
from fjm_control.deploy.spec import PLANTS, RunSpec, resolve
from fjm_control.offline.evaluation import modes_read_at, modes_text
from fjm_control.tools.progress import bar


def parse_set(text: str) -> tuple[str, str, object]:
    """``NODE:NAME:=VALUE`` as ``(node, name, value)``, the value read as YAML; ValueError naming
    the form."""
    import yaml

    target, sep, value = text.partition(":=")
    node, colon, name = target.partition(":")
    if not (sep and colon and node and name and value.strip()):
        raise ValueError(f"-p {text!r}: expected NODE:NAME:=VALUE, e.g. pd_flc:k1:=0.6")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise ValueError(f"-p {text!r}: the value is not YAML: {exc}") from None
    if isinstance(parsed, str):
        try:
            parsed = float(parsed)
        except ValueError:
            pass
    return node, name, parsed


def _num(value: float | None, fmt: str, unit: str, undefined: str) -> str:
    """``value`` in ``fmt`` and its ``unit``, or ``undefined`` for a metric that is not defined
    (None, JSON null)."""
    return f"{value:{fmt}} {unit}" if value is not None else undefined


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fjm run", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scheme", choices=schemes.names(), default=schemes.DEFAULT)
    ap.add_argument("--duration", type=float, default=5.0, help="seconds of response after the step")
    ap.add_argument("--lockstep", action="store_true",
                    help="advance the plant only on each sample's command (sim time)")
    ap.add_argument("--params", type=pathlib.Path, default=None,
                    help="ROS parameter file to use instead of the scheme's")
    ap.add_argument("--params-file", type=pathlib.Path, action="append", default=[], dest="extra_params",
                    help="parameter file applied over the scheme's (repeatable; e.g. from fjm identify)")
    ap.add_argument("-p", "--set", action="append", default=[], dest="sets", metavar="NODE:NAME:=VALUE",
                    help="set a parameter of one node over the files (repeatable; VALUE is YAML)")
    ap.add_argument("--rate", type=float, default=None,
                    help=f"sample rate in Hz of the plant and the controllers (default: the files', {RATE_HZ:g})")
    ap.add_argument("--out", type=pathlib.Path, default=None, help="directory for logs and the recording")
    ap.add_argument("--bag", type=pathlib.Path, default=None,
                    help="also record every topic into this new rosbag2 directory (recorder node)")
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage")
    ap.add_argument("--composed", action="store_true",
                    help="run the scheme's nodes in one process on one executor")
    ap.add_argument("--plant", choices=PLANTS, default="plant_sim",
                    help="external: start no plant, control whatever publishes /fjm/joint_states "
                         "(its settings read and compared with the scheme's needs first)")
    ap.add_argument("--accept-driver", action="store_true",
                    help="with --plant external, go on when the driver's settings disagree with the scheme's")
    ap.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=None,
                    help="SCHED_FIFO and locked memory in every node, set before the middleware starts "
                         "(a node warns where refused); default: on for a real-time run where permitted")
    ap.add_argument("--lock-memory", choices=LOCK_MODES, default=None,
                    help="with SCHED_FIFO, how each node locks its memory: touched (each page once touched, "
                         "bounded thread stacks and malloc arenas), all (every mapping, populated) or off; "
                         "default: touched where permitted (CAP_IPC_LOCK or no memlock limit)")
    ap.add_argument("--transport", choices=tuple(TRANSPORTS), default=None,
                    help="Fast DDS transport: udp (UDP on loopback only, config/fastdds_udp_loopback.xml) or "
                         "shm (Fast DDS's default: shared memory + UDP); default: udp, or the profile "
                         "FASTDDS_DEFAULT_PROFILES_FILE names")
    ap.add_argument("--publication", choices=PUBLICATION_MODES, default=None,
                    help="Fast DDS publication mode of every node; default: asynchronous with --composed, "
                         f"synchronous otherwise, unless {PUBLICATION_ENV} is set")
    ap.add_argument("--cpu-latency", action=argparse.BooleanOptionalAction, default=None,
                    help="every node holds a 0 us CPU latency request (/dev/cpu_dma_latency: idle CPUs poll, "
                         "never halt) while it runs; default: off (docs/interfaces.md, Real-time settings)")
    ap.add_argument("--live", nargs="?", type=int, const=DEFAULT_PORT, default=None, metavar="PORT",
                    help=f"also serve the run to the Foxglove app (fjm_live) on this port (default {DEFAULT_PORT}; "
                         f"0: any free one), on this machine only unless --live-host says otherwise")
    ap.add_argument("--live-host", default=None, metavar="ADDRESS",
                    help="the address the live view binds instead of 127.0.0.1 (e.g. 0.0.0.0: every interface; "
                         "whoever reaches it can watch and retune the run, docs/deployment.md)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    log = (lambda s: None) if a.json else print
    shm_before = shm_entries()
    left: list = []
    try:
        spec = RunSpec(a.scheme, a.duration, a.lockstep, a.params, a.out, a.rate, a.bag, a.storage, a.composed,
                       extra_params=tuple(a.extra_params), realtime=a.realtime, plant=a.plant,
                       transport=a.transport, publication=a.publication, cpu_latency=a.cpu_latency,
                       sets=tuple(parse_set(s) for s in a.sets), accept_driver=a.accept_driver,
                       lock_memory=a.lock_memory, live=a.live, live_host=a.live_host)
        resolved = resolve(spec)
        with bar(spec.duration, "fjm run", enabled=not a.json, unit="s") as shown:
            result = run(resolved, log if a.json else shown.write, progress=lambda s: shown.update(s - shown.n),
                         leave=left)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"fjm run: {exc}", file=sys.stderr)
        return _end(left, shm_before, 2)
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"fjm run: stopped by {signal.Signals(signum).name}; all nodes stopped"
              + (f", bag {a.bag} closed" if a.bag is not None and (a.bag / "metadata.yaml").exists() else ""),
              file=sys.stderr)
        return _end(left, shm_before, 128 + signum)
    if a.json:
        print(json.dumps(result))
        return _end(left, shm_before, 0)
    m = result["schemes"][a.scheme]
    r = result["run"]
    print(f"recorded {r['samples']} samples after the step ({r['recorded']} in all) in {r['wall_s']:.1f} s")
    print(f"rise {_num(m['rise_time_s'], '.3f', 's', 'never')}, settling (5 %) "
          f"{_num(m['settling_time_s'], '.3f', 's', 'not within the run')}, overshoot "
          f"{_num(m['overshoot_pct'], '.2f', '%', 'n/a')}, max |deflection| "
          f"{_num(m['max_abs_deflection_deg'], '.2f', 'deg', 'n/a')}")
    print(modes_text(m["modes"], modes_read_at(a.scheme, 1.0 / (a.rate if a.rate is not None else RATE_HZ))))
    plant = r.get("plant", {})
    driver = r.get("driver")
    if driver is not None:
        given = ", ".join(f"{k} {v:g}" for k, v in (driver["parameters"] or {}).items())
        print(f"driver {driver['node']}: {given or 'parameters not read'}; "
              + ("disagrees: " + "; ".join(driver["disagreements"]) if driver["disagreements"]
                 else "agrees with the scheme's needs"))
    if "source" in plant and "rate_hz" in plant:
        st = plant["jitter_us"]["stamp"]
        print(f"the external plant as fjm run saw it: {plant['rate_hz']:.1f} Hz, {plant['samples_missing']} "
              f"samples missing, stamps off the grid p99 {st['p99']:.0f} us, {plant['zero_while_commanded']} "
              f"samples at 0 V while commanded"
              + (" (its watchdog acted: commands came too late; see its log)" if plant["zero_while_commanded"]
                 else "")
              + (" (missing: the driver skipped them or this process lost them)" if plant["samples_missing"]
                 else ""))
    lat = plant.get("latency_us")
    if lat is not None:
        what = "command arrival here after its sample's stamp" if "source" in plant else "command latency"
        print(f"{what} over the response p50/p99/max {lat['p50'] * 1e-3:.2f} / {lat['p99'] * 1e-3:.2f} / "
              f"{lat['max'] * 1e-3:.2f} ms against a delay margin of {r['delay_margin_ms']:g} ms"
              + ("" if lat["max"] * 1e-3 < r["delay_margin_ms"] else
                 " (max beyond it: the response may not be the paper's)"))
    graph = r.get("memory_mb", {}).get("graph", {})
    if "peak_rss_mb" in graph:
        print(f"memory of the nodes: {graph['peak_rss_mb']:.0f} MB resident at peak, "
              f"{graph.get('locked_mb', 0.0):.0f} MB locked (memory locked: {r['realtime']['lock_memory']}; "
              f"each node in run.memory_mb of --json)")
    live = r.get("live")
    if live is not None:
        print(f"live view {live['url']}: " + (live["error"] if "error" in live else ", ".join(
            f"{t} {c['messages']}" + (f" ({c['rate_hz']:.0f} Hz)" if c["rate_hz"] is not None else "")
            for t, c in live["channels"].items())))
    refused = {who: kinds for who, kinds in r.get("bad_input", {}).items() if kinds}
    if refused:
        print("input refused: " + "; ".join(
            f"{who} " + ", ".join(f"{n} {kind}" for kind, n in sorted(kinds.items(), key=lambda kv: -kv[1])[:3])
            + (", ..." if len(kinds) > 3 else "") for who, kinds in refused.items())
            + " (run.bad_input in --json; each node's log)")
    if "bag" in r:
        b = r["bag"]
        if "reindex" in b:
            x = b["reindex"]
            print(f"the recorder died ({b['recorder_exit']}); its bag was reindexed: {x['messages']} messages "
                  f"recovered, up to {x['last_log_s']:.3f} s of log time")
        if "error" in b:
            print(f"bag {b['path']}: {b['error']}")
        else:
            of = f" of {b['joint_states_published']} published" if b["joint_states_published"] is not None else ""
            print(f"bag {b['path']} ({b['storage']}): {b['joint_states_recorded']} joint states{of}; " +
                  ", ".join(f"{t} {n}" for t, n in b["messages"].items()))
    return _end(left, shm_before, 0)


def _end(left: list, shm_before: set[str], code: int) -> int:
    """``code``. When the run left its reader (``left``, :func:`fjm_control.deploy.session.run`):
    the output flushed and the Fast DDS files of /dev/shm that appeared since ``shm_before`` and
    only this process still uses removed, the process ends at once with ``code``, without the
    reader's middleware teardown, which Fast DDS can hang in (docs/known-issues.md); its peers are
    gone already."""
    if left:
        sys.stdout.flush()
        sys.stderr.flush()
        clean_shm(shm_before, exclude=os.getpid())
        os._exit(code)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
