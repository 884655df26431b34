"""Mamdani fuzzy inference with exact centre-of-area defuzzification.

Membership functions are trapezoids (a triangle is a trapezoid with ``b == c``).
Inference is Mamdani min-max: AND = min, implication = min (clipping),
aggregation = max. The crisp output is the centroid of the aggregated set,
integrated exactly on its piecewise-linear shape: no sampling of the universe.

When no rule fires the aggregate is empty and its centroid is undefined; the
engine then returns ``no_fire_output`` (0.0 unless configured), so a
controller built on it commands zero instead of failing.

One module of about 600 lines: the membership functions, the rule base, the exact centroid of a
clipped piecewise-linear aggregate and its vectorised form are one engine, each part tested
against the others and against scikit-fuzzy (test/core/test_fuzzy_oracle.py).
"""

from __future__ import annotations

import functools
import itertools
import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Callable, Sequence


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _degree(a: float, b: float, c: float, d: float, x: float) -> float:
    """Membership of ``x`` in the trapezoid ``(a, b, c, d)``; 1 on a vertical edge's own point."""
    if x < a or x > d:
        return 0.0
    if x < b:
        return (x - a) / (b - a)
    if x <= c:
        return 1.0
    return (d - x) / (d - c)


@dataclass(frozen=True)
class Trapezoid:
    """Trapezoidal membership function with feet ``a, d`` and shoulders ``b, c``.

    ``a == b`` (or ``c == d``) gives a vertical edge with membership 1 at that
    point: the shoulder sets at the ends of a universe.
    """

    a: float
    b: float
    c: float
    d: float

    def __post_init__(self) -> None:
        for name in "abcd":
            _finite(name, getattr(self, name))
        if not (self.a <= self.b <= self.c <= self.d) or not self.a < self.d:
            raise ValueError(
                f"trapezoid needs a <= b <= c <= d and a < d, got "
                f"({self.a}, {self.b}, {self.c}, {self.d})"
            )

    def __call__(self, x: float) -> float:
        return _degree(self.a, self.b, self.c, self.d, x)

    @property
    def points(self) -> tuple[float, float, float, float]:
        return (self.a, self.b, self.c, self.d)


def triangle(a: float, b: float, c: float) -> Trapezoid:
    """Triangular membership function with feet ``a, c`` and peak ``b``."""
    return Trapezoid(a, b, b, c)


@dataclass(frozen=True)
class FuzzyVariable:
    """A linguistic variable: universe ``[lo, hi]`` and ordered named terms."""

    name: str
    lo: float
    hi: float
    terms: tuple[tuple[str, Trapezoid], ...]

    def __post_init__(self) -> None:
        _finite(f"{self.name}.lo", self.lo)
        _finite(f"{self.name}.hi", self.hi)
        if not self.lo < self.hi:
            raise ValueError(f"{self.name}: universe needs lo < hi, got [{self.lo}, {self.hi}]")
        names = [t for t, _ in self.terms]
        if len(set(names)) != len(names) or not names:
            raise ValueError(f"{self.name}: term names must be unique and non-empty, got {names}")
        for term, mf in self.terms:
            if mf.a < self.lo or mf.d > self.hi:
                raise ValueError(
                    f"{self.name}.{term}: support [{mf.a}, {mf.d}] leaves the universe "
                    f"[{self.lo}, {self.hi}]"
                )

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(t for t, _ in self.terms)

    def index(self, term: str) -> int:
        try:
            return self.term_names.index(term)
        except ValueError:
            raise ValueError(
                f"{self.name} has no term {term!r}; known: {', '.join(self.term_names)}"
            ) from None

    def mf(self, term: str) -> Trapezoid:
        return self.terms[self.index(term)][1]


@dataclass(frozen=True)
class Rule:
    """IF input_i is antecedents[i] AND ... THEN output is consequent."""

    antecedents: tuple[str, ...]
    consequent: str


@dataclass(frozen=True)
class RuleBase:
    """Inputs, output and rules of a Mamdani controller, with their source."""

    inputs: tuple[FuzzyVariable, ...]
    output: FuzzyVariable
    rules: tuple[Rule, ...]
    source: str = ""

    def __post_init__(self) -> None:
        if not self.rules:
            raise ValueError("a rule base needs at least one rule")
        for n, rule in enumerate(self.rules, 1):
            if len(rule.antecedents) != len(self.inputs):
                raise ValueError(
                    f"rule {n}: {len(rule.antecedents)} antecedents for {len(self.inputs)} inputs"
                )
            for var, term in zip(self.inputs, rule.antecedents):
                var.index(term)
            self.output.index(rule.consequent)


def _segment(x0: float, y0: float, x1: float, y1: float) -> tuple[float, float]:
    """Area and first moment of the linear piece from (x0, y0) to (x1, y1)."""
    w = x1 - x0
    return 0.5 * (y0 + y1) * w, w * (x0 * (2.0 * y0 + y1) + x1 * (y0 + 2.0 * y1)) / 6.0


def _clipped(mf: tuple[float, float, float, float], h: float, x: float) -> float:
    """``min(h, mf(x))`` for a level ``0 < h <= 1``."""
    v = _degree(*mf, x)
    return v if v < h else h


def _envelope_moments(
    active: Sequence[tuple[tuple[float, float, float, float], float]], pick: Callable
) -> tuple[float, float]:
    """Exact area and first moment of ``pick_k min(h_k, shape_k(u))`` over ``(shape_k, h_k)`` in ``active``.

    ``pick`` is ``max`` (the union: zero only where no shape is non-zero) or
    ``min`` (the intersection: zero wherever one shape is). Between consecutive
    vertices of the clipped shapes every shape is linear, so the envelope is
    linear except where two shapes cross; those crossings are added as
    breakpoints and each piece is integrated exactly. Levels must be in (0, 1].
    """
    xs: set[float] = set()
    for (a, b, c, d), h in active:
        xs.update((a, a + h * (b - a), d - h * (d - c), d))
    grid = sorted(xs)
    need = len(active) if pick is min else 1
    area = 0.0
    moment = 0.0
    for xl, xr in zip(grid, grid[1:]):
        cover = [(s, h) for s, h in active if s[0] <= xl and xr <= s[3]]
        if len(cover) < need:
            continue
        if len(cover) == 1:
            s, h = cover[0]
            da, dm = _segment(xl, _clipped(s, h, xl), xr, _clipped(s, h, xr))
            area += da
            moment += dm
            continue
        left = [_clipped(s, h, xl) for s, h in cover]
        right = [_clipped(s, h, xr) for s, h in cover]
        pts = [xl, xr]
        n = len(cover)
        for i in range(n):
            for j in range(i + 1, n):
                dl = left[i] - left[j]
                dr = right[i] - right[j]
                if dl * dr < 0.0:
                    pts.append(xl + (xr - xl) * dl / (dl - dr))
        pts.sort()
        w = xr - xl
        prev_x = xl
        prev_y = pick(left)
        for x in pts[1:]:
            f = (x - xl) / w
            y = pick(lv + f * (rv - lv) for lv, rv in zip(left, right))
            if x > prev_x:
                da, dm = _segment(prev_x, prev_y, x, y)
                area += da
                moment += dm
            prev_x, prev_y = x, y
    return area, moment


def clipped_union_moments(
    shapes: Sequence[tuple[float, float, float, float]], levels: Sequence[float]
) -> tuple[float, float]:
    """Exact area and first moment of ``max_k min(levels[k], shapes[k](u))``, levels in [0, 1]."""
    return _envelope_moments([(s, h) for s, h in zip(shapes, levels) if h > 0.0], max)


def _piecewise(var: FuzzyVariable) -> tuple[list[float], list[tuple[tuple[int, float, float], ...]],
                                            list[tuple[int, ...]]]:
    """Breakpoints of a variable and, per interval, each non-zero term as ``slope * x + offset``.

    Interval ``i`` is ``[bounds[i], bounds[i + 1])``; the last one also holds
    ``hi``. Between breakpoints every trapezoid is linear, so fuzzification is
    one bisection and at most a few multiply-adds. A term with a vertical right
    edge (``c == d``) inside the universe has membership 1 at ``d`` itself:
    ``closed[i]`` lists such terms ending at ``bounds[i]``; at exactly that
    point they are added with degree 1 (the term is 0 elsewhere in interval i).
    """
    bounds = sorted({var.lo, var.hi, *(p for _, mf in var.terms for p in mf.points)})
    bounds = [b for b in bounds if var.lo <= b <= var.hi]
    pieces = []
    for xl, xr in zip(bounds, bounds[1:]):
        row = []
        for k, (_, mf) in enumerate(var.terms):
            yl = mf(xl) if not (xl == mf.a == mf.b) else 1.0
            if xl == mf.d:
                yl = 0.0
            yr = mf(xr) if not (xr == mf.c == mf.d) else 1.0
            if xr == mf.a:
                yr = 0.0
            if yl == 0.0 and yr == 0.0:
                continue
            slope = (yr - yl) / (xr - xl)
            row.append((k, slope, yl - slope * xl))
        pieces.append(tuple(row))
    closed = [
        tuple(k for k, (_, mf) in enumerate(var.terms) if mf.c == mf.d == x and x < var.hi)
        for x in bounds[:-1]
    ]
    return bounds[:-1], pieces, closed


def _pairwise_only(shapes: Sequence[tuple[float, float, float, float]]) -> bool:
    """True when the shapes, sorted by position, overlap only with their neighbours."""
    if any(shapes[i][0] > shapes[i + 1][0] or shapes[i][3] > shapes[i + 1][3]
           for i in range(len(shapes) - 1)):
        return False
    return all(shapes[i][3] <= shapes[i + 2][0] for i in range(len(shapes) - 2))


def _min_pair_moments(
    s: tuple[float, float, float, float], hs: float,
    t: tuple[float, float, float, float], ht: float,
) -> tuple[float, float]:
    """Exact area and moment of ``min`` of two shapes clipped at levels in (0, 1]."""
    return _envelope_moments(((s, hs), (t, ht)), min)


def _trapezoid_poly(a: float, b: float, c: float, d: float) -> tuple[float, float, float, float, float]:
    """Coefficients of the area and moment of a trapezoid clipped at height h.

    With r = b - a and s = d - c: area = h (d - a) - h^2 (r + s)/2 and
    moment = h (d^2 - a^2)/2 - h^2 (a r + d s)/2 + h^3 (s^2 - r^2)/6.
    Returned as (d - a, (r + s)/2, (d^2 - a^2)/2, (a r + d s)/2, (s^2 - r^2)/6).
    """
    r = b - a
    s = d - c
    return d - a, 0.5 * (r + s), 0.5 * (d * d - a * a), 0.5 * (a * r + d * s), (s * s - r * r) / 6.0


def _overlap_data(
    s: tuple[float, float, float, float], t: tuple[float, float, float, float]
) -> tuple | None:
    """What :func:`_aggregate_lines` needs to subtract ``min(f_s, f_t)`` of neighbours s, t.

    None when the supports do not overlap. When the overlap ``[lo, hi]`` lies
    on the falling edge of ``s`` and the rising edge of ``t`` (every 50 %
    partition), ``min(h, rise, fall)`` is a triangle with apex ``(xs, ys)``
    where the edges cross, or, below ``h < ys``, the trapezoid cut at ``h``;
    the tuple holds ``(lo, hi, rise_width, fall_width, ys, apex_centroid)``.
    Otherwise it holds the two shapes for :func:`_min_pair_moments`.
    """
    if not s[3] > t[0]:
        return None
    if s[2] <= t[0] < s[3] <= t[1]:
        lo, hi = t[0], s[3]
        wr, wf = t[1] - t[0], s[3] - s[2]
        xs = (lo * wf + hi * wr) / (wr + wf)
        return (lo, hi, wr, wf, (xs - lo) / wr, (lo + hi + xs) / 3.0)
    return (s, t)


COMPILE_CACHE_SIZE = 8
"""Rule bases whose compiled form is kept, least recently used dropped first.

Each live retune of an FLC builds a new rule base; the bound keeps a long
session of retunes at a fixed memory cost (an evicted rule base is compiled
again, to the same code, when it comes back).
"""


def _r(v: float) -> str:
    return repr(float(v))


def _aggregate_lines(terms: list, live: Sequence[int]) -> list[str]:
    """Source of the aggregate integrator: ``area`` and first moment ``mom`` from levels ``h<k>``.

    Inclusion-exclusion over neighbour-only output sets, ``max(f, g) = f + g -
    min(f, g)``: each clipped set in closed form (:func:`_trapezoid_poly`),
    minus each neighbour overlap (:func:`_overlap_data`), in closed form for
    edge type and by :func:`_min_pair_moments` otherwise. ``live`` holds the
    sets whose level can be non-zero; the others contribute nothing and are
    left out. :meth:`Mamdani.moments` and every compiled input cell run this.
    """
    lines = ["area = 0.0", "mom = 0.0"]
    for k in sorted(live):
        w, r2, m0, m1, m2, edge = terms[k]
        h = f"h{k}"
        lines += [f"if {h} > 0.0:",
                  f"    area += {h} * ({_r(w)} - {h} * {_r(r2)})",
                  f"    mom += {h} * ({_r(m0)} - {h} * ({_r(m1)} - {h} * {_r(m2)}))"]
        if edge is None or (k - 1) not in live:
            continue
        p = f"h{k - 1}"
        lines.append(f"    if {p} > 0.0:")
        if len(edge) == 2:
            s, t = (f"({', '.join(_r(v) for v in shape)})" for shape in edge)
            lines += [f"        da, dm = _min_pair_moments({s}, {p}, {t}, {h})",
                      "        area -= da",
                      "        mom -= dm"]
            continue
        lo, hi, wr, wf, ys, apex = edge
        lines += [f"        hm = {h} if {h} < {p} else {p}",
                  f"        if {_r(ys)} <= hm:",
                  f"            da = {_r(0.5 * (hi - lo) * ys)}",
                  "            area -= da",
                  f"            mom -= da * {_r(apex)}",
                  "        else:",
                  f"            x1 = {_r(lo)} + hm * {_r(wr)}",
                  f"            x2 = {_r(hi)} - hm * {_r(wf)}",
                  f"            w1 = x1 - {_r(lo)}",
                  f"            w3 = {_r(hi)} - x2",
                  "            area -= hm * (0.5 * w1 + (x2 - x1) + 0.5 * w3)",
                  f"            mom -= hm * (w1 * ({_r(lo)} + 2.0 * x1) / 6.0 + (x2 - x1) * (x1 + x2) / 2.0"
                  f" + w3 * (2.0 * x2 + {_r(hi)}) / 6.0)"]
    return lines


def _compile_moments(terms: list) -> Callable[..., tuple[float, float]]:
    """``moments(h0, ..., h{n-1}) -> (area, moment)``: :func:`_aggregate_lines` with every set live."""
    n = len(terms)
    src = [f"def _moments({', '.join(f'h{k}' for k in range(n))}):",
           *("    " + line for line in _aggregate_lines(terms, range(n))),
           "    return area, mom"]
    ns: dict = {"_min_pair_moments": _min_pair_moments}
    exec(compile("\n".join(src), "<fjm_control.core.fuzzy moments>", "exec"), ns)
    return ns["_moments"]


def _compile_cells(pieces: list, grid: list, terms: list, no_fire: float) -> list[list] | None:
    """Straight-line evaluators, one per cell of the two inputs' piecewise-linear intervals.

    Inside a cell every membership is one known linear function of its input and
    the rules that can fire are known, so the levels are written out as plain
    arithmetic followed by :func:`_aggregate_lines` for the sets that can fire.
    Returns None when an input has an interior vertical edge (the general path).
    """
    if any(any(c) for _, _, c in pieces):
        return None
    (_, p0, _), (_, p1, _) = pieces
    src = []
    names = []
    for i0, row0 in enumerate(p0):
        for i1, row1 in enumerate(p1):
            fn = f"_cell_{i0}_{i1}"
            names.append((i0, i1, fn))
            body = [f"def {fn}(v0, v1):"]
            for t, sl, of in row0:
                body.append(f"    a{t} = {_r(sl)} * v0 + {_r(of)}")
            for t, sl, of in row1:
                body.append(f"    b{t} = {_r(sl)} * v1 + {_r(of)}")
            cands: dict[int, list[str]] = {}
            for t0, _, _ in row0:
                for t1, _, _ in row1:
                    for k in grid[t0][t1]:
                        cands.setdefault(k, []).append(f"(a{t0} if a{t0} < b{t1} else b{t1})")
            if not cands:
                body.append(f"    return {_r(no_fire)}")
                src.append("\n".join(body))
                continue
            for k, ws in cands.items():
                body.append(f"    h{k} = {ws[0]}")
                for w in ws[1:]:
                    body.append(f"    w = {w}")
                    body.append(f"    if w > h{k}: h{k} = w")
            body.extend("    " + line for line in _aggregate_lines(terms, cands))
            body.append(f"    return mom / area if area > 0.0 else {_r(no_fire)}")
            src.append("\n".join(body))
    ns: dict = {"_min_pair_moments": _min_pair_moments}
    exec(compile("\n\n".join(src), "<fjm_control.core.fuzzy cells>", "exec"), ns)
    cells = [[None] * len(p1) for _ in p0]
    for i0, i1, fn in names:
        cells[i0][i1] = ns[fn]
    return cells


@dataclass(frozen=True)
class _Compiled:
    """What :class:`Mamdani` derives from a rule base; built once per rule base (:func:`_compile`)."""

    inputs: list
    pieces: list
    table: dict
    grid: list
    out_shapes: list
    pairwise: bool
    moments: Callable[..., tuple[float, float]] | None
    cells: list[list] | None


@functools.lru_cache(maxsize=COMPILE_CACHE_SIZE)
def _compile(rulebase: RuleBase, no_fire: float) -> _Compiled:
    """Tables, fuzzification pieces and generated code of ``rulebase``; the last few kept."""
    inputs = [(var.name, var.lo, var.hi, [mf.points for _, mf in var.terms]) for var in rulebase.inputs]
    pieces = [_piecewise(var) for var in rulebase.inputs]
    rows: dict[tuple[int, ...], list[int]] = {}
    for rule in rulebase.rules:
        key = tuple(var.index(t) for var, t in zip(rulebase.inputs, rule.antecedents))
        rows.setdefault(key, []).append(rulebase.output.index(rule.consequent))
    table = {k: tuple(v) for k, v in rows.items()}
    two = len(rulebase.inputs) == 2
    grid = [[table.get((i, j), ()) for j in range(len(rulebase.inputs[1].terms))]
            for i in range(len(rulebase.inputs[0].terms))] if two else []
    shapes = [mf.points for _, mf in rulebase.output.terms]
    pairwise = _pairwise_only(shapes)
    moments = cells = None
    if pairwise:
        edges = [None, *(_overlap_data(s, t) for s, t in zip(shapes, shapes[1:]))]
        terms = [(*_trapezoid_poly(*shape), edge) for shape, edge in zip(shapes, edges)]
        moments = _compile_moments(terms)
        if two:
            cells = _compile_cells(pieces, grid, terms, no_fire)
    return _Compiled(inputs, pieces, table, grid, shapes, pairwise, moments, cells)


class Mamdani:
    """Compiled evaluator of a :class:`RuleBase`; a callable ``engine(*inputs) -> float``.

    Inputs outside their universe are clamped to its edge (saturation), which
    is what the scaling-factor design of a normalised-universe FLC assumes.
    A non-finite input raises ``ValueError``.

    When the output sets overlap only with their neighbours (every partition
    in this package), the aggregate's moments come from one integrator,
    :func:`_aggregate_lines`, compiled into :meth:`moments` and, for two-input
    rule bases, into one straight-line evaluator per input cell
    (:func:`_compile_cells`); other layouts use the general envelope
    integration of :func:`clipped_union_moments`. The last
    :data:`COMPILE_CACHE_SIZE` rule bases stay compiled.
    """

    def __init__(self, rulebase: RuleBase, *, no_fire_output: float = 0.0) -> None:
        self.rulebase = rulebase
        self.no_fire_output = _finite("no_fire_output", no_fire_output)
        c = _compile(rulebase, self.no_fire_output)
        self._inputs = c.inputs
        self._pieces = c.pieces
        self._table = c.table
        self._grid = c.grid
        self._out_shapes = c.out_shapes
        self._n_out = len(c.out_shapes)
        self._pairwise = c.pairwise
        self._moments = c.moments
        self._cells = c.cells
        self._fast2 = len(rulebase.inputs) == 2
        if self._cells is not None:
            (_, lo0, hi0, _), (_, lo1, hi1, _) = self._inputs
            self._clamp0 = (lo0, hi0, self._pieces[0][0])
            self._clamp1 = (lo1, hi1, self._pieces[1][0])

    def _active(self, x: Sequence[float]) -> list[list[tuple[int, float]]]:
        if len(x) != len(self._inputs):
            raise ValueError(f"expected {len(self._inputs)} inputs, got {len(x)}")
        return [self._fuzzify(k, v) for k, v in enumerate(x)]

    def _fuzzify(self, k: int, value: float) -> list[tuple[int, float]]:
        name, lo, hi, _ = self._inputs[k]
        if not (-math.inf < value < math.inf):
            raise ValueError(f"fuzzy input {name} must be finite, got {value!r}")
        v = lo if value < lo else hi if value > hi else value
        bounds, pieces, closed = self._pieces[k]
        i = bisect_right(bounds, v) - 1
        out = []
        for term, slope, offset in pieces[i]:
            m = slope * v + offset
            if m > 0.0:
                out.append((term, m))
        if closed[i] and v == bounds[i]:
            out.extend((term, 1.0) for term in closed[i])
        return out

    def memberships(self, *x: float) -> list[list[float]]:
        """Membership degree of each (clamped) input in each of its terms."""
        rows = []
        for (_, _, _, mfs), active in zip(self._inputs, self._active(x)):
            row = [0.0] * len(mfs)
            for i, m in active:
                row[i] = m
            rows.append(row)
        return rows

    def levels(self, *x: float) -> list[float]:
        """Aggregated activation (max over rules of the min of antecedents) per output term."""
        act = self._active(x)
        lv = [0.0] * self._n_out
        table = self._table
        if len(act) == 2:
            for i, mi in act[0]:
                for j, mj in act[1]:
                    ks = table.get((i, j))
                    if ks is None:
                        continue
                    w = mi if mi < mj else mj
                    for k in ks:
                        if w > lv[k]:
                            lv[k] = w
            return lv
        for combo in itertools.product(*act):
            ks = table.get(tuple(i for i, _ in combo))
            if ks is None:
                continue
            w = min(m for _, m in combo)
            for k in ks:
                if w > lv[k]:
                    lv[k] = w
        return lv

    def moments(self, levels: Sequence[float]) -> tuple[float, float]:
        """Exact area and first moment of the aggregate for the given term levels."""
        if len(levels) != self._n_out:
            raise ValueError(f"expected {self._n_out} levels, got {len(levels)}")
        if self._moments is None:
            return clipped_union_moments(self._out_shapes, levels)
        return self._moments(*levels)

    def __call__(self, *x: float) -> float:
        if self._fast2 and len(x) == 2:
            return self.evaluate2(x[0], x[1])
        area, moment = self.moments(self.levels(*x))
        if area <= 0.0:
            return self.no_fire_output
        return moment / area

    def evaluate2(self, x0: float, x1: float) -> float:
        """``engine(x0, x1)`` for a two-input rule base, without argument packing."""
        cells = self._cells
        if cells is not None:
            if not (-math.inf < x0 < math.inf and -math.inf < x1 < math.inf):
                self._active((x0, x1))
            lo0, hi0, b0 = self._clamp0
            lo1, hi1, b1 = self._clamp1
            v0 = lo0 if x0 < lo0 else hi0 if x0 > hi0 else x0
            v1 = lo1 if x1 < lo1 else hi1 if x1 > hi1 else x1
            return cells[bisect_right(b0, v0) - 1][bisect_right(b1, v1) - 1](v0, v1)
        area, moment = self.moments(self._levels2(x0, x1))
        if area <= 0.0:
            return self.no_fire_output
        return moment / area

    def _levels2(self, x0: float, x1: float) -> list[float]:
        lv = [0.0] * self._n_out
        grid = self._grid
        act1 = self._fuzzify(1, x1)
        for i, mi in self._fuzzify(0, x0):
            row = grid[i]
            for j, mj in act1:
                ks = row[j]
                if ks:
                    w = mi if mi < mj else mj
                    for k in ks:
                        if w > lv[k]:
                            lv[k] = w
        return lv
