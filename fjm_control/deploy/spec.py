"""What a run is: :class:`RunSpec` (plain values, checked on construction) and :func:`resolve`,
which finds and reads its parameter files and refuses a name no node declares."""

from __future__ import annotations

import dataclasses
import difflib
import pathlib

from fjm_control.core import schemes
from fjm_control.core.defaults import RATE_HZ, RATE_RANGE_HZ
from fjm_control.core.graph import EXECUTABLES
from fjm_control.core.live import check_host
from fjm_control.deploy import files
from fjm_control.deploy.environment import GC_MODES, LOCK_MODES, PUBLICATION_MODES, TRANSPORTS

PLANTS = ("plant_sim", "external")
"""``plant_sim``: the simulator; ``external``: whatever already publishes the joint states."""
STORAGES = ("mcap", "sqlite3")


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run: what to start and how, as plain values; ValueError on construction for a value
    no run can have. The filesystem is read only by :func:`resolve`.

    ``duration`` (s) of response after the step (None: until stopped, a launch file's run);
    ``params``: a parameter file in place of the scheme's; ``rate_hz`` overrides the sample rate
    (default :data:`~fjm_control.core.defaults.RATE_HZ`); ``bag`` also records every topic with the
    ``recorder`` node into that new rosbag2 directory; ``composed`` runs the scheme's nodes in one
    process; ``extra_params`` are parameter files applied over the scheme's (later ones win); ``sets`` are
    ``(node, name, value)`` overrides applied last; ``realtime``: SCHED_FIFO and locked memory in
    every node (None: on for a real-time run where the system permits it); ``gc_mode``
    (:data:`~fjm_control.deploy.environment.GC_MODES`; None: ``normal``); ``pin`` (with
    ``realtime``) puts the plant alone on the last CPU; ``plant="external"`` starts no plant;
    ``transport``: :data:`~fjm_control.deploy.environment.TRANSPORTS`; ``recorder_niceness`` (0-19);
    ``publication``: Fast DDS's publication mode in every node (None: by ``composed``);
    ``cpu_latency``: a 0 µs CPU latency request in every node (None: off); ``lock_memory``: how
    a real-time node locks its memory (:data:`~fjm_control.ros.realtime.LOCK_MODES`; None:
    ``touched`` where permitted); ``accept_driver``:
    with an external plant, go on when its settings disagree with the scheme's needs; ``live``:
    also serve the run to the Foxglove app (``fjm_live``) on this TCP port (0: any free one), bound
    to ``live_host`` (None: 127.0.0.1).
    """

    scheme: str
    duration: float | None
    lockstep: bool = False
    params: pathlib.Path | None = None
    out: pathlib.Path | None = None
    rate_hz: float | None = None
    bag: pathlib.Path | None = None
    storage: str = "mcap"
    composed: bool = False
    extra_params: tuple[pathlib.Path, ...] = ()
    realtime: bool | None = None
    gc_mode: str | None = None
    plant: str = "plant_sim"
    pin: bool = False
    transport: str | None = None
    recorder_niceness: int | None = None
    publication: str | None = None
    cpu_latency: bool | None = None
    sets: tuple[tuple[str, str, object], ...] = ()
    accept_driver: bool = False
    lock_memory: str | None = None
    live: int | None = None
    live_host: str | None = None

    def __post_init__(self) -> None:
        schemes.get(self.scheme)
        object.__setattr__(self, "extra_params", tuple(pathlib.Path(p) for p in self.extra_params))
        object.__setattr__(self, "sets", tuple(tuple(s) for s in self.sets))
        if self.duration is None:
            if self.lockstep or self.bag is not None:
                raise ValueError("a lock-step or recorded run needs a duration")
        elif not (0.0 < self.duration < 1e6):
            raise ValueError(f"duration must be > 0 s, got {self.duration!r}")
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {', '.join(PLANTS)}, got {self.plant!r}")
        if self.plant == "external" and self.lockstep:
            raise ValueError("--lockstep needs the simulator (plant_sim): an external driver runs in real time")
        if self.storage not in STORAGES:
            raise ValueError(f"storage must be mcap or sqlite3, got {self.storage!r}")
        if self.gc_mode is not None and self.gc_mode not in GC_MODES:
            raise ValueError(f"gc_mode must be one of {', '.join(GC_MODES)}, got {self.gc_mode!r}")
        if self.transport is not None and self.transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {', '.join(TRANSPORTS)}, got {self.transport!r}")
        if self.recorder_niceness is not None and not (type(self.recorder_niceness) is int
                                                       and 0 <= self.recorder_niceness <= 19):
            raise ValueError(f"recorder niceness must be an integer in [0, 19], got {self.recorder_niceness!r}")
        if self.publication is not None and self.publication not in PUBLICATION_MODES:
            raise ValueError(f"publication must be one of {', '.join(PUBLICATION_MODES)}, got {self.publication!r}")
        if self.lock_memory is not None and self.lock_memory not in LOCK_MODES:
            raise ValueError(f"lock_memory must be one of {', '.join(LOCK_MODES)}, got {self.lock_memory!r}")
        if self.live is not None and not (type(self.live) is int and 0 <= self.live <= 65535):
            raise ValueError(f"the live view's port must be an integer in [0, 65535], got {self.live!r}")
        if self.live_host is not None:
            if self.live is None:
                raise ValueError("--live-host needs --live")
            check_host(self.live_host)
        lo, hi = RATE_RANGE_HZ
        if self.rate_hz is not None and not (lo <= self.rate_hz <= hi):
            raise ValueError(f"rate must be in [{lo:g}, {hi:g}] Hz, got {self.rate_hz!r}")
        for s in self.sets:
            if len(s) != 3 or not all(isinstance(x, str) and x for x in s[:2]):
                raise ValueError(f"an override is (node, name, value), got {s!r}")

    @property
    def rate(self) -> float:
        """The sample rate (Hz)."""
        return self.rate_hz if self.rate_hz is not None else RATE_HZ

    @property
    def record(self) -> schemes.Scheme:
        return schemes.get(self.scheme)

    @property
    def nodes(self) -> tuple[str, ...]:
        """The scheme's node executables this run starts (the plant only for ``plant_sim``), the
        live view with ``live``, and the recorder with a bag."""
        names = tuple(n for n in self.record.nodes if self.plant == "plant_sim" or n != "plant_sim")
        return names + (("fjm_live",) if self.live is not None else ()) + (("recorder",) if self.bag is not None else ())


@dataclasses.dataclass(frozen=True)
class Resolved:
    """A :class:`RunSpec` with its parameter files found and read: ``params`` (the scheme's or
    the spec's), ``docs`` the YAML document of each of ``params`` and ``extra_params``."""

    spec: RunSpec
    params: pathlib.Path
    docs: tuple[dict, ...]

    def given(self, node: str) -> dict[str, object]:
        """What the run's parameter files set on ``node``."""
        return files.given(node, list(self.docs))


def resolve(spec: RunSpec) -> Resolved:
    """Find and read ``spec``'s parameter files. ValueError when a file is missing or not YAML,
    when the bag exists already, or when a file or ``sets`` names a parameter that its node does
    not declare (a message per name, with the file, the node and the nearest declared names);
    FileNotFoundError when the scheme has no parameter file."""
    params = spec.params if spec.params is not None else files.config_file(spec.record.config)
    paths = (pathlib.Path(params), *spec.extra_params)
    for path in paths:
        if not path.exists():
            raise ValueError(f"parameter file {path} does not exist")
    if spec.bag is not None and spec.bag.exists():
        raise ValueError(f"bag {spec.bag} exists already; a bag is never overwritten")
    docs = tuple(files.read_params_file(p) for p in paths)
    problems = unknown_names(spec, paths, docs)
    if problems:
        raise ValueError("unknown parameters (nothing started):\n  " + "\n  ".join(problems))
    return Resolved(spec, pathlib.Path(params), docs)


def unknown_names(spec: RunSpec, paths: tuple[pathlib.Path, ...], docs: tuple[dict, ...]) -> list[str]:
    """What :func:`resolve` refuses: each name, in a file or in ``spec.sets``, that its node does
    not declare; a section whose name is close to an fjm executable's but none; a ``/**`` name no
    node of the run declares. Sections of other nodes, of node patterns other than ``/**`` and of
    namespaced names are left to ROS."""
    problems: list[str] = []
    running = spec.nodes
    chosen = {n: files.given(n, list(docs)) | {k: v for node, k, v in spec.sets if node == n} for n in running}
    cache: dict[str, frozenset[str]] = {}

    def known(node: str) -> frozenset[str]:
        if node not in cache:
            cache[node] = files.declared(node, chosen.get(node, files.given(node, list(docs))))
        return cache[node]

    for path, doc in zip(paths, docs):
        for node, params in files.sections(doc).items():
            if node == files.WILDCARD:
                anywhere = frozenset().union(*(known(n) for n in running))
                problems += [f"{path}: {files.WILDCARD}: {k} is a parameter of none of "
                             f"{', '.join(running)} ({files.nearest(k, anywhere)})"
                             for k in params if files.unknown(k, anywhere)]
            elif "*" in node or "/" in node or not files.has_parameters(node):
                continue
            elif node not in EXECUTABLES:
                close = difflib.get_close_matches(node, list(EXECUTABLES), n=1, cutoff=0.8)
                if close:
                    problems.append(f"{path}: {node}: no such node (nearest: {close[0]})")
            else:
                problems += [f"{path}: {node}: {k} is no parameter of {node} ({files.nearest(k, known(node))})"
                             for k in params if files.unknown(k, known(node))]
    for node, name, _ in spec.sets:
        if node not in running:
            problems.append(f"-p {node}:{name}: {node} is not a node of this run ({', '.join(running)})")
        elif files.unknown(name, known(node)):
            problems.append(f"-p {node}:{name}: {name} is no parameter of {node} ({files.nearest(name, known(node))})")
    return problems
