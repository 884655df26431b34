"""Rule tables and membership layouts of the paper's two fuzzy controllers, as data.

Source: "Non-collocated Fuzzy Logic and Input Shaping Control Strategy for
Elastic Joint Manipulator: Vibration Suppression and Time Response Analysis"
(``shared/paper``), Sections IV-A and IV-B, Tables II and III.
"""

from __future__ import annotations

from fjm_control.core.fuzzy import FuzzyVariable, Rule, RuleBase, Trapezoid, triangle

PD_TERMS = ("NM", "NS", "ZE", "PS", "PM")
"""Five primary sets of e, de/dt and u (Section IV-A)."""

PD_FLC_RULES: tuple[tuple[str, str, str], ...] = (
    ("NM", "ZE", "PM"),
    ("NS", "ZE", "PS"),
    ("NS", "PS", "ZE"),
    ("ZE", "NM", "PM"),
    ("ZE", "NS", "PS"),
    ("ZE", "ZE", "ZE"),
    ("ZE", "PS", "NS"),
    ("ZE", "PM", "NM"),
    ("PS", "NS", "ZE"),
    ("PS", "ZE", "NS"),
    ("PM", "ZE", "NM"),
)
"""Table II, rules 1-11 in order: (e, de/dt) -> u."""

NC_TERMS = ("NB", "NS", "Z", "PS", "PB")
"""Five sets of alpha, dalpha/dt and u (Section IV-B, Fig. 4)."""

NC_FLC_TABLE: dict[str, dict[str, str]] = {
    "PB": {"PB": "PB", "PS": "PB", "Z": "PB", "NS": "NB", "NB": "NB"},
    "PS": {"PB": "PB", "PS": "PS", "Z": "PS", "NS": "NS", "NB": "NB"},
    "Z": {"PB": "PB", "PS": "PS", "Z": "Z", "NS": "NS", "NB": "NB"},
    "NS": {"PB": "PB", "PS": "PS", "Z": "NS", "NS": "NS", "NB": "NB"},
    "NB": {"PB": "PB", "PS": "PB", "Z": "NB", "NS": "NB", "NB": "NB"},
}
"""Table III: ``NC_FLC_TABLE[alpha][alpha_rate] -> u`` (25 rules)."""


def normalised_triangles(name: str, terms: tuple[str, ...] = PD_TERMS) -> FuzzyVariable:
    """Five triangles with 50 % overlap on the normalised universe [-1, 1].

    Peaks at -1, -0.5, 0, 0.5, 1; the end sets are the halves of triangles
    that lie inside the universe (Section IV-A: "triangular membership
    functions ... with 50% overlap", "normalized universes of discourse").
    """
    peaks = (-1.0, -0.5, 0.0, 0.5, 1.0)
    mfs = []
    for i, p in enumerate(peaks):
        left = peaks[i - 1] if i > 0 else p
        right = peaks[i + 1] if i < len(peaks) - 1 else p
        mfs.append((terms[i], triangle(left, p, right)))
    return FuzzyVariable(name, -1.0, 1.0, tuple(mfs))


def pd_flc_rulebase() -> RuleBase:
    """PD-type FLC of Section IV-A: Table II on normalised universes."""
    e = normalised_triangles("e")
    de = normalised_triangles("de")
    u = normalised_triangles("u")
    rules = tuple(Rule((a, b), c) for a, b, c in PD_FLC_RULES)
    return RuleBase((e, de), u, rules, source="paper Section IV-A, Table II")


def shoulder_partition(name: str, half_range: float, inner: float, outer: float) -> FuzzyVariable:
    """NB, NS, Z, PS, PB on [-L, L]: trapezoids at the ends, triangles inside.

    With L = ``half_range``, p1 = ``inner``·L and p2 = ``outer``·L the sets are
    NB = trap(-L, -L, -p2, -p1), NS = tri(-p2, -p1, 0), Z = tri(-p1, 0, p1),
    PS = tri(0, p1, p2), PB = trap(p1, p2, L, L): a partition of unity with
    50 % overlap. Fig. 4 of the paper, which would fix p1 and p2, is missing;
    ``inner=1/3, outer=2/3`` spaces the four breakpoints evenly.
    """
    if not (half_range > 0.0):
        raise ValueError(f"{name}: half_range must be > 0, got {half_range}")
    if not (0.0 < inner < outer <= 1.0):
        raise ValueError(f"{name}: need 0 < inner < outer <= 1, got inner={inner}, outer={outer}")
    L = float(half_range)
    p1 = inner * L
    p2 = outer * L
    mfs = (
        ("NB", Trapezoid(-L, -L, -p2, -p1)),
        ("NS", triangle(-p2, -p1, 0.0)),
        ("Z", triangle(-p1, 0.0, p1)),
        ("PS", triangle(0.0, p1, p2)),
        ("PB", Trapezoid(p1, p2, L, L)),
    )
    return FuzzyVariable(name, -L, L, mfs)


def nc_flc_rulebase(
    alpha_range: float,
    alpha_rate_range: float,
    voltage_range: float,
    inner: float = 1.0 / 3.0,
    outer: float = 2.0 / 3.0,
) -> RuleBase:
    """Non-collocated FLC of Section IV-B: Table III on (alpha rad, dalpha/dt rad/s) -> V."""
    a = shoulder_partition("alpha", alpha_range, inner, outer)
    da = shoulder_partition("alpha_rate", alpha_rate_range, inner, outer)
    u = shoulder_partition("u", voltage_range, inner, outer)
    rules = tuple(
        Rule((ra, rd), out) for ra, row in NC_FLC_TABLE.items() for rd, out in row.items()
    )
    return RuleBase((a, da), u, rules, source="paper Section IV-B, Table III")
