"""Unit tests for fjm_control.core.fuzzy and the paper's rule bases (fjm_control.core.rulebases).

Every expected centroid below is a closed-form number from the geometry of the
clipped sets (rectangles and triangles, or inclusion-exclusion
``area(A u B) = area(A) + area(B) - area(min(A, B))``), checked to 1e-12.
The PD-FLC output partition is u: NM = tri(-1, -1, -0.5), NS = tri(-1, -0.5, 0),
ZE = tri(-0.5, 0, 0.5), PS = tri(0, 0.5, 1), PM = tri(0.5, 1, 1); every edge has
slope +-2, so adjacent unclipped edges cross at height 1/2.
"""

import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fjm_control.core.fuzzy import (
    COMPILE_CACHE_SIZE,
    FuzzyVariable,
    Mamdani,
    Rule,
    RuleBase,
    Trapezoid,
    _compile,
    clipped_union_moments,
    triangle,
)

from fjm_control.core.controllers import NC_FLC_LITERAL, NCFLC
from fjm_control.core.rulebases import (
    NC_FLC_TABLE,
    PD_FLC_RULES,
    nc_flc_rulebase,
    pd_flc_rulebase,
    shoulder_partition,
)

TOL = 1e-12
NC_RANGES = (1.2, 0.015, 447.0)
"""Printed universes of the nc-FLC: alpha rad, alpha rate rad/s, voltage V."""


@pytest.fixture(scope="module")
def pd():
    return Mamdani(pd_flc_rulebase())


@pytest.fixture(scope="module")
def nc():
    return Mamdani(nc_flc_rulebase(*NC_RANGES))


def shapes_of(rb):
    return [mf.points for _, mf in rb.output.terms]


def centroid(moments):
    area, moment = moments
    return moment / area


# ---------------------------------------------------------------- membership


@pytest.mark.parametrize(
    "x, expected",
    [(-1.0, 0.0), (0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (1.5, 1.0), (2.0, 1.0),
     (3.0, 0.5), (3.5, 0.25), (4.0, 0.0), (4.0 + 1e-12, 0.0), (1e9, 0.0), (-1e-12, 0.0)],
)
def test_trapezoid_values(x, expected):
    assert Trapezoid(0.0, 1.0, 2.0, 4.0)(x) == pytest.approx(expected, abs=TOL)


@pytest.mark.parametrize(
    "x, expected",
    [(-2.0, 0.0), (-1.0, 0.0), (-0.5, 0.5), (0.0, 1.0), (0.25, 0.75), (1.0, 0.0), (1.5, 0.0)],
)
def test_triangle_values(x, expected):
    mf = triangle(-1.0, 0.0, 1.0)
    assert mf.points == (-1.0, 0.0, 0.0, 1.0)
    assert mf(x) == pytest.approx(expected, abs=TOL)


def test_vertical_edges():
    left = Trapezoid(0.0, 0.0, 1.0, 2.0)
    assert left(0.0) == 1.0
    assert left(-1e-12) == 0.0
    assert left(1.5) == 0.5
    right = Trapezoid(0.0, 1.0, 2.0, 2.0)
    assert right(2.0) == 1.0
    assert right(2.0 + 1e-12) == 0.0
    assert right(0.5) == 0.5
    shoulder = triangle(-1.0, -1.0, -0.5)
    assert shoulder(-1.0) == 1.0
    assert shoulder(-0.75) == 0.5
    assert shoulder(-0.5) == 0.0
    rect = Trapezoid(0.0, 0.0, 1.0, 1.0)
    assert rect(0.0) == rect(0.5) == rect(1.0) == 1.0
    assert rect(1.0 + 1e-12) == 0.0


@pytest.mark.parametrize(
    "points",
    [(1.0, 0.0, 2.0, 3.0), (0.0, 2.0, 1.0, 3.0), (0.0, 1.0, 3.0, 2.0), (1.0, 1.0, 1.0, 1.0),
     (0.0, math.nan, 1.0, 2.0), (0.0, 1.0, 2.0, math.inf), (-math.inf, 0.0, 1.0, 2.0)],
)
def test_trapezoid_invalid_raises_value_error(points):
    with pytest.raises(ValueError):
        Trapezoid(*points)


def test_triangle_invalid_raises_value_error():
    with pytest.raises(ValueError):
        triangle(0.0, 2.0, 1.0)
    with pytest.raises(ValueError):
        triangle(0.0, 0.0, 0.0)


# ---------------------------------------------------------------- validation


def _var(name="x", lo=-1.0, hi=1.0, terms=None):
    if terms is None:
        terms = (("N", triangle(-1.0, -1.0, 1.0)), ("P", triangle(-1.0, 1.0, 1.0)))
    return FuzzyVariable(name, lo, hi, terms)


def test_fuzzy_variable_validation():
    v = _var()
    assert v.term_names == ("N", "P")
    assert v.index("P") == 1
    assert v.mf("N") == triangle(-1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="no term"):
        v.index("Z")
    with pytest.raises(ValueError, match="no term"):
        v.mf("Z")
    with pytest.raises(ValueError, match="leaves the universe"):
        _var(terms=(("N", triangle(-1.5, -1.0, 0.0)),))
    with pytest.raises(ValueError, match="leaves the universe"):
        _var(terms=(("P", triangle(0.0, 1.0, 1.0 + 1e-9)),))
    with pytest.raises(ValueError):
        _var(lo=1.0, hi=1.0)
    with pytest.raises(ValueError):
        _var(lo=2.0, hi=1.0)
    with pytest.raises(ValueError):
        _var(lo=-math.inf)
    with pytest.raises(ValueError):
        _var(hi=math.nan)
    with pytest.raises(ValueError, match="unique"):
        _var(terms=(("N", triangle(-1.0, -1.0, 1.0)), ("N", triangle(-1.0, 1.0, 1.0))))
    with pytest.raises(ValueError, match="non-empty"):
        _var(terms=())


def test_rule_base_validation():
    x, y, u = _var("x"), _var("y"), _var("u")
    ok = RuleBase((x, y), u, (Rule(("N", "P"), "P"),))
    assert len(ok.rules) == 1
    with pytest.raises(ValueError, match="at least one rule"):
        RuleBase((x, y), u, ())
    with pytest.raises(ValueError, match="antecedents"):
        RuleBase((x, y), u, (Rule(("N",), "P"),))
    with pytest.raises(ValueError, match="antecedents"):
        RuleBase((x, y), u, (Rule(("N", "P", "N"), "P"),))
    with pytest.raises(ValueError, match="no term"):
        RuleBase((x, y), u, (Rule(("N", "Z"), "P"),))
    with pytest.raises(ValueError, match="no term"):
        RuleBase((x, y), u, (Rule(("N", "P"), "Z"),))


def test_engine_constructor_validation():
    with pytest.raises(ValueError):
        Mamdani(pd_flc_rulebase(), no_fire_output=math.nan)
    with pytest.raises(ValueError):
        Mamdani(pd_flc_rulebase(), no_fire_output=math.inf)


def test_paper_rule_bases_shape():
    pd_rb = pd_flc_rulebase()
    assert len(pd_rb.rules) == 11
    assert [(r.antecedents, r.consequent) for r in pd_rb.rules] == [
        ((a, b), c) for a, b, c in PD_FLC_RULES]
    assert shapes_of(pd_rb) == [(-1.0, -1.0, -1.0, -0.5), (-1.0, -0.5, -0.5, 0.0),
                                (-0.5, 0.0, 0.0, 0.5), (0.0, 0.5, 0.5, 1.0), (0.5, 1.0, 1.0, 1.0)]
    nc_rb = nc_flc_rulebase(*NC_RANGES)
    assert len(nc_rb.rules) == 25
    assert len({r.antecedents for r in nc_rb.rules}) == 25
    assert shapes_of(nc_rb) == [(-447.0, -447.0, -298.0, -149.0), (-298.0, -149.0, -149.0, 0.0),
                                (-149.0, 0.0, 0.0, 149.0), (0.0, 149.0, 149.0, 298.0),
                                (149.0, 298.0, 447.0, 447.0)]
    with pytest.raises(ValueError):
        shoulder_partition("x", 1.0, 0.5, 0.5)
    with pytest.raises(ValueError):
        shoulder_partition("x", 0.0, 0.2, 0.5)


@pytest.mark.parametrize("rb_name", ["pd", "nc"])
def test_input_partitions_of_unity(rb_name, pd, nc):
    eng = pd if rb_name == "pd" else nc
    rng = random.Random(3)
    vars_ = eng.rulebase.inputs
    for _ in range(300):
        x = [rng.uniform(v.lo, v.hi) for v in vars_]
        for row, v, xi in zip(eng.memberships(*x), vars_, x):
            assert sum(row) == pytest.approx(1.0, abs=TOL)
            assert row == pytest.approx([mf(xi) for _, mf in v.terms], abs=TOL)


def test_memberships_at_universe_edges_and_breakpoints(pd, nc):
    assert pd.memberships(-1.0, 1.0) == [[1.0, 0, 0, 0, 0], [0, 0, 0, 0, 1.0]]
    assert pd.memberships(-0.5, 0.5) == [[0, 1.0, 0, 0, 0], [0, 0, 0, 1.0, 0]]
    assert pd.memberships(-0.75, 0.25) == [[0.5, 0.5, 0, 0, 0], [0, 0, 0.5, 0.5, 0]]
    m = nc.memberships(-1.2, 0.015)
    assert m == [[1.0, 0, 0, 0, 0], [0, 0, 0, 0, 1.0]]
    m = nc.memberships(-0.8, 0.005)
    assert m[0] == pytest.approx([1.0, 0, 0, 0, 0], abs=TOL)
    assert m[1] == pytest.approx([0, 0, 0, 1.0, 0], abs=TOL)


def test_membership_at_interior_vertical_right_edge_matches_trapezoid():
    """A ``c == d`` edge inside the universe has membership 1 at ``d`` (Trapezoid docstring).

    ``Trapezoid.__call__`` gives 1 there, ``Mamdani.memberships`` must agree.
    """
    box = Trapezoid(-1.0, -1.0, 0.0, 0.0)
    assert box(0.0) == 1.0
    x = FuzzyVariable("x", -1.0, 1.0, (("L", box), ("R", Trapezoid(0.0, 1.0, 1.0, 1.0))))
    rb = RuleBase((x,), x, (Rule(("L",), "L"), Rule(("R",), "R")))
    eng = Mamdani(rb)
    assert eng.memberships(-0.5) == [[1.0, 0.0]]
    assert eng.memberships(0.0) == [[box(0.0), 0.0]]
    assert eng(0.0) == pytest.approx(-0.5, abs=TOL)
    assert eng.memberships(1e-12) == [[0.0, pytest.approx(1e-12, abs=1e-15)]]
    boxes = FuzzyVariable("y", -1.0, 1.0, (("L", box), ("R", Trapezoid(0.0, 0.0, 1.0, 1.0))))
    eng = Mamdani(RuleBase((boxes,), boxes, (Rule(("L",), "L"), Rule(("R",), "R"))))
    assert eng.memberships(0.0) == [[1.0, 1.0]]
    assert eng.memberships(1.0) == [[0.0, 1.0]]
    assert eng.memberships(-1.0) == [[1.0, 0.0]]
    assert eng(0.0) == pytest.approx(0.0, abs=TOL)
    assert eng(0.5) == pytest.approx(0.5, abs=TOL)


# ---------------------------------------------------------------- exact centroids


@pytest.mark.parametrize("h", [1.0, 0.75, 0.5, 0.2, 1e-6])
def test_symmetric_triangle_clipped_centroid_at_peak(pd, h):
    area, moment = pd.moments([0.0, 0.0, h, 0.0, 0.0])
    assert area == pytest.approx(h - 0.5 * h * h, abs=TOL)
    assert moment / area == pytest.approx(0.0, abs=TOL)
    area, moment = pd.moments([0.0, 0.0, 0.0, h, 0.0])
    assert moment / area == pytest.approx(0.5, abs=TOL)


def test_shoulder_triangle_fully_fired(pd):
    area, moment = pd.moments([1.0, 0.0, 0.0, 0.0, 0.0])
    assert area == pytest.approx(0.25, abs=TOL)
    assert moment / area == pytest.approx(-1.0 + 0.5 / 3.0, abs=TOL)
    area, moment = pd.moments([0.0, 0.0, 0.0, 0.0, 1.0])
    assert moment / area == pytest.approx(1.0 - 0.5 / 3.0, abs=TOL)


def test_shoulder_triangle_clipped_at_half(pd):
    area, moment = pd.moments([0.5, 0.0, 0.0, 0.0, 0.0])
    assert area == pytest.approx(0.125 + 0.0625, abs=TOL)
    assert moment == pytest.approx(0.125 * -0.875 + 0.0625 * (-0.75 + 0.25 / 3.0), abs=TOL)


@pytest.mark.parametrize(
    "levels, area, moment",
    [
        # NS = ZE = 1: overlap triangle on [-0.5, 0], apex 1/2 at -0.25.
        ((0.0, 1.0, 1.0, 0.0, 0.0), 0.5 + 0.5 - 0.125, -0.25 + 0.03125),
        # h1 == h2 == crossing height: rise [-1,-0.75], flat 0.5 on [-0.75,0.25], fall [0.25,0.5].
        ((0.0, 0.5, 0.5, 0.0, 0.0), 0.0625 + 0.5 + 0.0625,
         0.0625 * (-1.0 + 0.25 * 2.0 / 3.0) + 0.5 * -0.25 + 0.0625 * (0.25 + 0.25 / 3.0)),
        # h1 == h2 == 0.3 below the crossing: one flat top on [-0.85, 0.35].
        ((0.0, 0.3, 0.3, 0.0, 0.0), 0.0225 + 1.2 * 0.3 + 0.0225, -0.25 * (0.0225 + 0.36 + 0.0225)),
        # h1 = 0.8, h2 = 0.6: edges cross at (-0.25, 0.5), below both tops.
        ((0.0, 0.8, 0.6, 0.0, 0.0), 0.48 + 0.42 - 0.125, 0.48 * -0.5 + 0.42 * 0.0 - 0.125 * -0.25),
        # h1 = 0.3, h2 = 0.2: clipped tops meet below the crossing; overlap = trapezoid
        # [-0.5,-0.4] rise, flat 0.2 on [-0.4,-0.1], fall [-0.1,0], area 0.08 centred at -0.25.
        ((0.0, 0.3, 0.2, 0.0, 0.0), 0.255 + 0.18 - 0.08, 0.255 * -0.5 + 0.18 * 0.0 - 0.08 * -0.25),
        # same, summed piece by piece: rise, flat 0.3, 0.3->0.2 fall, flat 0.2, fall.
        ((0.0, 0.3, 0.2, 0.0, 0.0), 0.0225 + 0.21 + 0.0125 + 0.1 + 0.01,
         0.0225 * -0.9 + 0.21 * -0.5
         + 0.05 * (-0.15 * (2 * 0.3 + 0.2) + -0.1 * (0.3 + 2 * 0.2)) / 6.0
         + 0.1 * 0.15 + 0.01 * (0.4 + 0.1 / 3.0)),
        # shoulder NM at 0.6 (flat [-1,-0.8], fall to -0.5) with NS at 0.9; cross (-0.75, 0.5).
        ((0.6, 0.9, 0.0, 0.0, 0.0), 0.21 + 0.495 - 0.125,
         (0.12 * -0.9 + 0.09 * -0.7) + 0.495 * -0.5 - 0.125 * -0.75),
        # NS at 0.8 and PS at 0.4 do not overlap: disjoint sum.
        ((0.0, 0.8, 0.0, 0.4, 0.0), 0.48 + 0.32, 0.48 * -0.5 + 0.32 * 0.5),
    ],
)
def test_two_adjacent_sets_by_hand(pd, levels, area, moment):
    for got in (pd.moments(levels), clipped_union_moments(shapes_of(pd.rulebase), levels)):
        assert got[0] == pytest.approx(area, abs=TOL)
        assert got[1] == pytest.approx(moment, abs=TOL)
        assert got[1] / got[0] == pytest.approx(moment / area, abs=TOL)


def test_nc_shoulder_trapezoid_fully_fired(nc):
    p = 149.0
    area, moment = nc.moments([0.0, 0.0, 0.0, 0.0, 1.0])
    assert area == pytest.approx(0.5 * p + p, abs=1e-9)
    assert moment / area == pytest.approx(20.0 * p / 9.0, abs=1e-9)
    assert nc(1.2, 0.015) == pytest.approx(20.0 * p / 9.0, abs=1e-9)
    assert nc(-1.2, -0.015) == pytest.approx(-20.0 * p / 9.0, abs=1e-9)
    assert nc(0.0, 0.0) == pytest.approx(0.0, abs=1e-9)


def test_engine_end_to_end_by_hand(pd):
    assert pd(0.0, 0.0) == pytest.approx(0.0, abs=TOL)
    assert pd(-1.0, 0.0) == pytest.approx(1.0 - 0.5 / 3.0, abs=TOL)
    assert pd(0.0, 1.0) == pytest.approx(-1.0 + 0.5 / 3.0, abs=TOL)
    assert pd.levels(0.25, 0.0) == [0.0, 0.5, 0.5, 0.0, 0.0]
    assert pd(0.25, 0.0) == pytest.approx(-0.25, abs=TOL)
    assert pd(-0.25, 0.0) == pytest.approx(0.25, abs=TOL)
    assert pd.levels(0.0, 0.2) == pytest.approx([0.0, 0.4, 0.6, 0.0, 0.0], abs=TOL)


def test_call_is_centroid_of_levels(pd, nc):
    rng = random.Random(11)
    for eng in (pd, nc):
        for _ in range(500):
            x = [rng.uniform(1.2 * v.lo, 1.2 * v.hi) for v in eng.rulebase.inputs]
            area, moment = eng.moments(eng.levels(*x))
            expected = moment / area if area > 0.0 else 0.0
            assert eng(*x) == pytest.approx(expected, abs=TOL * eng.rulebase.output.hi)


# ---------------------------------------------------------------- fast vs general path


def _random_levels(rng, n):
    lv = []
    for _ in range(n):
        r = rng.random()
        lv.append(0.0 if r < 0.3 else 1.0 if r < 0.4 else 0.5 if r < 0.45 else rng.random())
    if rng.random() < 0.2:
        i = rng.randrange(n - 1)
        lv[i + 1] = lv[i]
    return lv


@pytest.mark.parametrize("which", ["pd", "nc"])
def test_fast_path_equals_general_path(which, pd, nc):
    eng = pd if which == "pd" else nc
    assert eng._pairwise
    shapes = shapes_of(eng.rulebase)
    scale = eng.rulebase.output.hi
    rng = random.Random(20260 + len(which))
    for _ in range(2500):
        lv = _random_levels(rng, len(shapes))
        fa, fm = eng.moments(lv)
        ga, gm = clipped_union_moments(shapes, lv)
        assert fa == pytest.approx(ga, abs=TOL * scale)
        assert fm == pytest.approx(gm, abs=TOL * scale * scale)
        if ga > 0.0:
            assert fm / fa == pytest.approx(gm / ga, abs=TOL * scale)


def _random_neighbour_layout(rng):
    """Sorted trapezoids on [0, 10] that overlap only their neighbours (any overlap width)."""
    knots = sorted(rng.uniform(0.0, 10.0) for _ in range(8))
    knots[0], knots[-1] = 0.0, 10.0
    shapes = []
    for i in range(0, 6, 2):
        a, b, c, d = knots[i], knots[i + 1], knots[i + 2], knots[i + 3]
        shapes.append((a, b, c, d))
    if rng.random() < 0.5:
        a, b, c, d = shapes[0]
        shapes[0] = (a, a, c, d)
    if rng.random() < 0.5:
        a, b, c, d = shapes[-1]
        shapes[-1] = (a, b, d, d)
    return shapes


def test_fast_path_equals_general_path_on_other_neighbour_layouts():
    rng = random.Random(7)
    checked = 0
    for _ in range(400):
        shapes = _random_neighbour_layout(rng)
        out = FuzzyVariable("u", 0.0, 10.0, tuple((f"T{i}", Trapezoid(*s)) for i, s in enumerate(shapes)))
        rb = RuleBase((out,), out, tuple(Rule((t,), t) for t in out.term_names))
        eng = Mamdani(rb)
        if not eng._pairwise:
            continue
        checked += 1
        for _ in range(10):
            lv = _random_levels(rng, len(shapes))
            fa, fm = eng.moments(lv)
            ga, gm = clipped_union_moments(shapes, lv)
            assert fa == pytest.approx(ga, abs=1e-11)
            assert fm == pytest.approx(gm, abs=1e-10)
    assert checked > 100


def _dense_moments(shapes, levels, lo, hi, n=1_000_001):
    x = np.linspace(lo, hi, n)
    agg = np.zeros_like(x)
    for (a, b, c, d), h in zip(shapes, levels):
        rise = np.where(x >= b, 1.0, (x - a) / (b - a) if b > a else 0.0)
        fall = np.where(x <= c, 1.0, (d - x) / (d - c) if d > c else 0.0)
        mf = np.clip(np.minimum(rise, fall), 0.0, 1.0)
        mf[(x < a) | (x > d)] = 0.0
        agg = np.maximum(agg, np.minimum(h, mf))
    return np.trapezoid(agg, x), np.trapezoid(agg * x, x)


@pytest.mark.slow
def test_general_path_against_dense_integration():
    shapes = [(0.0, 0.0, 0.3, 1.0), (0.0, 1.0, 1.0, 2.0), (0.5, 1.5, 1.5, 2.5),
              (0.8, 1.0, 1.6, 3.0), (2.2, 2.6, 3.0, 3.0)]
    out = FuzzyVariable("u", 0.0, 3.0, tuple((f"T{i}", Trapezoid(*s)) for i, s in enumerate(shapes)))
    eng = Mamdani(RuleBase((out,), out, tuple(Rule((t,), t) for t in out.term_names)))
    assert not eng._pairwise
    rng = random.Random(5)
    cases = [[1.0] * 5, [0.5] * 5, [0.0, 0.7, 0.0, 0.9, 0.0], [0.2, 0.0, 0.6, 0.0, 0.3]]
    cases += [_random_levels(rng, 5) for _ in range(3)]
    for lv in cases:
        area, moment = eng.moments(lv)
        da, dm = _dense_moments(shapes, lv, 0.0, 3.0)
        assert area == pytest.approx(da, abs=1e-6)
        assert moment == pytest.approx(dm, abs=1e-6)
        if area > 0.0:
            assert moment / area == pytest.approx(dm / da, abs=1e-6)


# ---------------------------------------------------------------- no rule fires


def test_pd_no_rule_fires():
    """e = -1 is NM only, de = 1 is PM only; Table II has no (NM, PM) rule, so nothing fires."""
    rb = pd_flc_rulebase()
    assert not any(r.antecedents == ("NM", "PM") for r in rb.rules)
    assert not any(r.antecedents == ("PM", "NM") for r in rb.rules)
    eng = Mamdani(rb)
    assert eng.levels(-1.0, 1.0) == [0.0] * 5
    assert eng(-1.0, 1.0) == 0.0
    assert eng(1.0, -1.0) == 0.0
    assert eng(-5.0, 7.0) == 0.0
    assert Mamdani(rb, no_fire_output=0.37)(-1.0, 1.0) == 0.37
    assert Mamdani(rb, no_fire_output=-2.0)(1.0, -1.0) == -2.0
    assert Mamdani(rb, no_fire_output=0.37)(0.0, 0.0) == pytest.approx(0.0, abs=TOL)


def test_pd_no_fire_region_is_the_uncovered_corners():
    """In (NM|NS) x (PS|PM) Table II has only rule 3, (NS, PS) -> ZE."""
    eng = Mamdani(pd_flc_rulebase())
    assert eng.levels(-0.9, 0.9) == pytest.approx([0.0, 0.0, 0.2, 0.0, 0.0], abs=TOL)
    assert eng(-0.9, 0.9) == pytest.approx(0.0, abs=TOL)
    assert eng.levels(-1.0, 0.75) == [0.0] * 5
    assert eng.levels(-0.75, 1.0) == [0.0] * 5
    assert eng.levels(0.75, -1.0) == [0.0] * 5


def test_nc_always_fires():
    eng = Mamdani(nc_flc_rulebase(*NC_RANGES), no_fire_output=12345.0)
    rng = random.Random(2)
    for _ in range(500):
        x = (rng.uniform(-2.0, 2.0), rng.uniform(-0.03, 0.03))
        assert max(eng.levels(*x)) >= 0.5
        assert eng(*x) != 12345.0


# ---------------------------------------------------------------- inputs


def test_inputs_beyond_universe_are_clamped(pd, nc):
    rng = random.Random(4)
    for eng in (pd, nc):
        v0, v1 = eng.rulebase.inputs
        for _ in range(300):
            x = (rng.uniform(-3.0, 3.0) * v0.hi, rng.uniform(-3.0, 3.0) * v1.hi)
            xc = (min(max(x[0], v0.lo), v0.hi), min(max(x[1], v1.lo), v1.hi))
            assert eng(*x) == eng(*xc)
            assert eng.levels(*x) == eng.levels(*xc)
        assert eng(1e300, -1e300) == eng(v0.hi, v1.lo)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_raises(pd, nc, bad):
    for eng in (pd, nc):
        with pytest.raises(ValueError):
            eng(bad, 0.0)
        with pytest.raises(ValueError):
            eng(0.0, bad)
        with pytest.raises(ValueError):
            eng.levels(bad, 0.0)
        with pytest.raises(ValueError):
            eng.memberships(0.0, bad)


@pytest.mark.parametrize("args", [(), (0.1,), (0.1, 0.2, 0.3)])
def test_wrong_input_count_raises(pd, args):
    with pytest.raises(ValueError, match="expected 2 inputs"):
        pd(*args)
    with pytest.raises(ValueError):
        pd.levels(*args)


# ---------------------------------------------------------------- symmetry


def _negate(term):
    return {"N": "P", "P": "N"}.get(term[0], term[0]) + term[1:]


def test_tables_are_odd_symmetric():
    pd_rules = {(a, b): c for a, b, c in PD_FLC_RULES}
    for (a, b), c in pd_rules.items():
        assert pd_rules[(_negate(a), _negate(b))] == _negate(c)
    for a, row in NC_FLC_TABLE.items():
        for b, c in row.items():
            assert NC_FLC_TABLE[_negate(a)][_negate(b)] == _negate(c)


@pytest.mark.parametrize("which", ["pd", "nc"])
def test_engine_odd_symmetry(which, pd, nc):
    eng = pd if which == "pd" else nc
    v0, v1 = eng.rulebase.inputs
    scale = eng.rulebase.output.hi
    rng = random.Random(9)
    for _ in range(1000):
        x = (rng.uniform(1.1 * v0.lo, 1.1 * v0.hi), rng.uniform(1.1 * v1.lo, 1.1 * v1.hi))
        assert eng(-x[0], -x[1]) == pytest.approx(-eng(*x), abs=TOL * scale)


# ---------------------------------------------------------------- properties


def _bounds(eng):
    """Centroids of the outermost output sets fully fired: the extreme reachable outputs."""
    shapes = shapes_of(eng.rulebase)
    lo = centroid(eng.moments([1.0] + [0.0] * (len(shapes) - 1)))
    hi = centroid(eng.moments([0.0] * (len(shapes) - 1) + [1.0]))
    return lo, hi


finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(finite, finite)
def test_pd_output_finite_and_bounded(e, de):
    eng = Mamdani(pd_flc_rulebase())
    lo, hi = _bounds(eng)
    y = eng(e, de)
    assert math.isfinite(y)
    assert lo - TOL <= y <= hi + TOL
    assert y == eng(min(max(e, -1.0), 1.0), min(max(de, -1.0), 1.0))


@settings(max_examples=200, deadline=None)
@given(finite, finite)
def test_nc_output_finite_and_bounded(alpha, rate):
    eng = Mamdani(nc_flc_rulebase(*NC_RANGES))
    lo, hi = _bounds(eng)
    assert lo == pytest.approx(-20.0 * 149.0 / 9.0, abs=1e-9)
    y = eng(alpha, rate)
    assert math.isfinite(y)
    assert lo - 1e-9 <= y <= hi + 1e-9


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5),
       st.floats(0.05, 0.45), st.floats(0.5, 0.95))
@pytest.mark.slow
def test_moments_fast_equals_general_any_partition(levels, inner, outer):
    eng = Mamdani(nc_flc_rulebase(1.0, 1.0, 1.0, inner, outer))
    fa, fm = eng.moments(levels)
    ga, gm = clipped_union_moments(shapes_of(eng.rulebase), levels)
    assert fa == pytest.approx(ga, abs=TOL)
    assert fm == pytest.approx(gm, abs=TOL)


@pytest.mark.parametrize("rb", [pd_flc_rulebase(), nc_flc_rulebase(1.2, 0.015, 447.0),
                                nc_flc_rulebase(0.0975, 8.56, 221.0, 0.654, 0.778)],
                         ids=["pd", "nc-literal", "nc-calibrated"])
def test_compiled_cells_equal_the_interpreted_path_exactly(rb):
    eng = Mamdani(rb)
    assert eng._cells is not None
    rng = np.random.default_rng(11)
    l0, l1 = rb.inputs[0].hi, rb.inputs[1].hi
    xs = np.c_[rng.uniform(-1.3 * l0, 1.3 * l0, 3000), rng.uniform(-1.3 * l1, 1.3 * l1, 3000)].tolist()
    xs += [[a, b] for a in eng._pieces[0][0] + [l0] for b in eng._pieces[1][0] + [l1]]
    for a, b in xs:
        area, moment = eng.moments(eng._levels2(a, b))
        want = moment / area if area > 0 else eng.no_fire_output
        assert eng.evaluate2(a, b) == want


def test_layouts_the_cells_cannot_express_use_the_interpreted_path():
    box = Trapezoid(-1.0, -1.0, 0.0, 0.0)
    x = FuzzyVariable("x", -1.0, 1.0, (("L", box), ("R", Trapezoid(0.0, 1.0, 1.0, 1.0))))
    y = FuzzyVariable("y", -1.0, 1.0, (("L", triangle(-1.0, -1.0, 1.0)), ("R", triangle(-1.0, 1.0, 1.0))))
    rb = RuleBase((x, y), x, (Rule(("L", "L"), "L"), Rule(("R", "R"), "R")))
    eng = Mamdani(rb)
    assert eng._cells is None
    assert eng(0.0, -1.0) == eng(-0.5, -1.0)


def test_moments_needs_one_level_per_output_set(pd):
    with pytest.raises(ValueError, match="expected 5 levels"):
        pd.moments([0.5] * 4)
    with pytest.raises(ValueError, match="expected 5 levels"):
        pd.moments([0.5] * 6)


# ---------------------------------------------------------------- compile cache


def _compiled_entries():
    return _compile.cache_info().currsize


@pytest.mark.slow
def test_fifty_retunes_keep_the_compile_cache_bounded_and_results_identical():
    assert 1 <= COMPILE_CACHE_SIZE < 50
    probe = [(0.3, 0.004, 0.1), (-0.05, 0.011, 0.5), (1.5, -0.02, 2.0), (0.0, 0.0, 0.0)]
    nc = NCFLC(NC_FLC_LITERAL)
    first = [nc(a, 1e-3, r) for a, r, _ in probe]
    seen = {}
    for n in range(50):
        nc.retune(voltage_range=100.0 + n)
        seen[n] = [nc(a, 1e-3, r) for a, r, _ in probe]
        assert _compiled_entries() <= COMPILE_CACHE_SIZE
    for n in (0, 17, 49):
        nc.retune(voltage_range=100.0 + n)
        assert [nc(a, 1e-3, r) for a, r, _ in probe] == seen[n]
    nc.retune(voltage_range=447.0)
    assert [nc(a, 1e-3, r) for a, r, _ in probe] == first
    assert _compiled_entries() <= COMPILE_CACHE_SIZE


def test_engine_rebuilt_after_eviction_equals_the_first_build_exactly():
    rb = nc_flc_rulebase(0.0975, 8.56, 221.0, 0.654, 0.778)
    before = Mamdani(rb)
    for n in range(COMPILE_CACHE_SIZE + 1):
        Mamdani(nc_flc_rulebase(*NC_RANGES[:2], 300.0 + n))
    after = Mamdani(rb)
    assert after._cells is not before._cells
    rng = random.Random(13)
    for _ in range(2000):
        x = (rng.uniform(-0.15, 0.15), rng.uniform(-12.0, 12.0))
        assert after(*x) == before(*x)
        lv = before.levels(*x)
        assert after.moments(lv) == before.moments(lv)
