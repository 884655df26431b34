"""The control schemes as data: one record each, which every consumer iterates.

The offline loop, the metrics, the delay margin, ``fjm reproduce``, ``fjm calibrate``,
``fjm run``, the launch files, the bag reader and the bench read a scheme's nodes, its
mixer inputs, whether its reference is shaped, its paper row and its parameter file from
its :class:`Scheme`. Paper Section IV defines the three schemes; Table IV holds their rows
(:data:`fjm_control.core.paper.TABLE_IV`). Standard library only.
"""

from __future__ import annotations

import dataclasses

from fjm_control.core.graph import EXECUTABLES

CONTROLLERS = ("pd_flc", "nc_flc")
"""Controller nodes a scheme may sum, in the order a ``composed`` process builds them and a sample
reaches them: ``pd_flc`` before ``nc_flc`` keeps the mixer's primary input first, at the cost of
nc_flc's answer being summed one sample late ("held"). The other order had every nc_flc answer on
time and the p99 latency 38-206 µs higher in 6 of 6 interleaved runs (docs/performance.md,
"Composed build order")."""


@dataclasses.dataclass(frozen=True)
class Scheme:
    """One control scheme.

    ``controllers``: the controller nodes whose voltages the mixer sums (its ``inputs``), the
    collocated ``pd_flc`` first; ``shaped``: ``pd_flc`` follows the ZVDD-shaped reference of a
    ``zvdd_shaper`` node; ``paper_row``: its key in Table IV (None: not in the paper);
    ``config``: its parameter file in ``config/`` (or an absolute path); ``delay_margin_ms``: the
    command delay (ms) it tolerates at the default rate
    (:func:`fjm_control.offline.delay_margin.delay_margin`; ``fjm margins`` computes it, a test
    checks it); ``label`` and ``section``: how the paper names it.
    """

    name: str
    label: str
    controllers: tuple[str, ...]
    shaped: bool
    delay_margin_ms: float
    paper_row: str | None = None
    config: str = ""
    section: str = ""

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"scheme name {self.name!r} must be an identifier")
        if not self.controllers or self.controllers[0] != "pd_flc":
            raise ValueError(f"scheme {self.name}: controllers must start with pd_flc, got {self.controllers!r}")
        unknown = [c for c in self.controllers if c not in CONTROLLERS]
        if unknown or len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"scheme {self.name}: controllers {self.controllers!r} must be distinct names "
                             f"of {', '.join(CONTROLLERS)}")
        if not self.delay_margin_ms > 0.0:
            raise ValueError(f"scheme {self.name}: delay_margin_ms must be > 0, got {self.delay_margin_ms!r}")
        if not self.config:
            object.__setattr__(self, "config", f"{self.name}.yaml")

    @property
    def nodes(self) -> tuple[str, ...]:
        """Its nodes, one process each (or one ``composed`` process, built in this order)."""
        return ("plant_sim", "reference", *(("zvdd_shaper",) if self.shaped else ()),
                *sorted(self.controllers, key=CONTROLLERS.index), "mixer")

    @property
    def sample_readers(self) -> int:
        """How many of its nodes read every plant sample."""
        return sum(1 for n in self.nodes if EXECUTABLES[n].reads_samples)

    def has(self, controller: str) -> bool:
        return controller in self.controllers


SCHEMES: dict[str, Scheme] = {s.name: s for s in (
    Scheme("pd_flc", "PD-FLC", ("pd_flc",), False, 7.0, paper_row="pd_flc", section="IV-A"),
    Scheme("pd_flc_flc", "PD-FLC-FLC", ("pd_flc", "nc_flc"), False, 5.0, paper_row="pd_flc_flc",
           section="IV-B"),
    Scheme("pd_flc_is", "PD-FLC-IS", ("pd_flc",), True, 6.0, paper_row="pd_flc_is", section="IV-C"),
)}
"""Every scheme by name; :func:`register` adds one."""

PAPER = tuple(s.name for s in SCHEMES.values() if s.paper_row is not None)
"""The paper's schemes, in Table IV's order."""

DEFAULT = "pd_flc_flc"
"""The scheme ``fjm run`` and ``composed`` run unless told otherwise, and the bench's graph."""

MODE_REFERENCE = "pd_flc"
"""The scheme whose deflection modes every other is read at (Table IV compares levels there)."""


def get(name: str) -> Scheme:
    """The scheme ``name``; ValueError naming the known ones."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise ValueError(f"unknown scheme {name!r}; known: {', '.join(SCHEMES)}") from None


def names() -> tuple[str, ...]:
    return tuple(SCHEMES)


def find(controllers: tuple[str, ...] | set[str], shaped: bool) -> Scheme | None:
    """The first scheme summing exactly ``controllers`` with (or without) a shaped reference."""
    want = set(controllers)
    return next((s for s in SCHEMES.values() if set(s.controllers) == want and s.shaped == shaped), None)


def register(scheme: Scheme) -> Scheme:
    """Add ``scheme`` to :data:`SCHEMES` (again: nothing; ValueError if another record has its name)."""
    if SCHEMES.get(scheme.name, scheme) != scheme:
        raise ValueError(f"scheme {scheme.name!r} exists already")
    SCHEMES[scheme.name] = scheme
    return scheme


def unregister(name: str) -> None:
    SCHEMES.pop(name, None)
