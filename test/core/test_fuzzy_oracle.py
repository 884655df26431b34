"""Oracle: fjm_control.core.fuzzy.Mamdani against scikit-fuzzy 0.5.0 on the same RuleBase data.

The skfuzzy system is built by :func:`to_skfuzzy` from the RuleBase itself:
universes ``np.linspace(lo, hi, N)`` with N = 20001, terms
``fuzz.trapmf(universe, [a, b, c, d])``, one ``ctrl.Rule(ant1[t1] & ant2[t2],
cons[t])`` per rule, centroid defuzzification.

skfuzzy behaviour this relies on (read from the installed source):

* ``ctrl.Rule(and_func=np.fmin, or_func=np.fmax)``: AND = min.
  ``compute_rule``: activation = firing * weight (1.0); accumulation per term
  with ``Consequent.accumulation_method = accumulation_max`` (np.fmax).
  ``CrispValueCalculator.find_memberships``: implication is
  ``np.minimum(cut, mf)`` (clipping) and aggregation ``np.maximum``;
  ``FuzzyVariable.defuzzify_method = 'centroid'``. Same as ours: min/min/max.
* Fuzzification is ``np.interp(x, universe, mf)`` of the sampled MF. It is exact
  only if every breakpoint of the MF is a grid node. For the nc-FLC the
  breakpoints +-L/3, +-2L/3 sit at index 20000/3 of the 20001-point grid, off
  the nodes, and a peak there comes out as ``1 - 2 t (1 - t) h / w`` (first
  order in h; see :func:`test_linspace_fuzzification_is_first_order_off_grid`).
  So the *antecedent* universes here are the linspace grid plus the MF
  breakpoints (``np.union1d``), which makes skfuzzy's memberships exact; the
  consequent keeps the plain linspace grid.
* ``ControlSystemSimulation(clip_to_bounds=True)`` (default) clips inputs to
  ``[universe.min(), universe.max()] = [lo, hi]``, as our engine clamps.
  With ``clip_to_bounds=False`` an out-of-universe input raises IndexError.
* No rule fires: every cut is 0, ``defuzz`` raises EmptyMembershipError
  (``mfx.sum() == 0``), and with ``lenient=True`` (default) the consequent is
  silently left out of ``sim.output`` (``lenient=False`` raises). With the
  default ``cache=True`` a *repeated* no-fire input then returns the previous
  input's output (stale): ``compute`` takes the cached branch, which only
  overwrites outputs that are not None. The oracle uses ``cache=False``.
* ``ControlSystem.rules`` builds a new RuleOrderGenerator, and so re-derives
  the rule order with networkx, on every ``compute``; that is ~half of its
  run time. :class:`_FixedOrderSystem` caches that order (a single-layer
  system has one order, and max-accumulation does not depend on it); the
  inference and defuzzification code run are skfuzzy's own.

Tolerance, derived from skfuzzy's defuzzification. ``find_memberships``
upsamples: it adds to the consequent grid the points where each sampled term
equals its cut (``_interp_universe_fast``), evaluates
``S = max_k min(cut_k, I[mf_k])`` there (``I`` = linear interpolation of the
samples) and ``centroid`` integrates S as piecewise linear between those
nodes. So S is exact except at kinks that fall strictly inside a grid cell:

1. breakpoints of an output MF off the grid (I[mf_k] differs from mf_k only in
   that cell); a kink with slope jump ds at distance e from a node of a cell of
   width h leaves an error triangle of area ``ds e (h - e) / 2 <= ds h^2 / 8``;
2. crossings of two adjacent clipped sets (not added by the upsampling):
   area ``<= ds h^2 / 8`` with ds the sum of the two edge slopes.

Clip points are grid nodes after upsampling and add nothing. With E the sum of
these areas for the sets that are active, the true area A, the centroid c and
the universe width W = 2L: ``|c_sk - c| = |int (x - c)(S - F)| / A_sk <= W E /
(A - E)``. Normalised by the half-width L the bound is ``B = 2 E / (A - E)``.

* PD-FLC, h = 2/20000 = 1e-4: every MF breakpoint (multiples of 0.5) is a grid
  node, so only crossings count: at most 4, ds <= 2 + 2, each <= 4 h^2 / 8 =
  5e-9, so B <= 2 * 2e-8 / A <= 1e-6 once A >= 0.04. Table II is sparse and
  a few inputs fire two adjacent sets weakly (A down to 7e-5 near e = +-0.5),
  so the bound is evaluated per input (:func:`error_bound`): the crossing's
  position is known in closed form (:func:`_crossing_kink`), giving the exact
  node gap e, and when both sets are clipped at the same level below the edge
  crossing the envelope is flat there (no kink, no error). Largest B over the
  500 tested inputs: 5.1e-8; largest measured difference 1.2e-8.
* nc-FLC, h = 894/20000 = 0.0447 V, slopes 1/149 V^-1: the 12 term corners at
  +-149, +-298 V are off the grid (sum of slope jumps 12/149) and 4 crossings
  add at most 8/149: E <= (20/149) h^2 / 8 = 3.4e-5 V. Table III is full and
  both inputs are partitions of unity, so some rule fires at >= 1/2 and
  A >= area of a triangle of half-base 149 V clipped at 1/2 = 111.75 V:
  B <= 2 * 3.4e-5 / 111.7 = 6.0e-7 < 1e-6 for every input (per-input B at
  most 1.8e-7; largest measured difference 8.6e-9, i.e. 3.9e-6 V).

Both are O(h^2) per kink; the test asserts the per-input bound, that it is
below 1e-6 everywhere, and that the measured difference stays under it.
"""

import math
import time

import numpy as np
import pytest
import skfuzzy as fuzz
from skfuzzy import control as ctrl
from skfuzzy.control.controlsystem import RuleOrderGenerator
from skfuzzy.control.exceptions import EmptyMembershipError

from fjm_control.bench.main import skfuzzy_simulation
from fjm_control.core.fuzzy import Mamdani, RuleBase
from fjm_control.core.rulebases import nc_flc_rulebase, pd_flc_rulebase

pytestmark = pytest.mark.filterwarnings(
    "ignore:Passing more than 2 positional arguments to np.maximum:DeprecationWarning")
sweep = pytest.mark.slow
"""The 500-input sweeps on 20001-point grids (about 13 s per rule base)."""

N = 20001
N_INPUTS = 500
"""Inputs per rule base: every breakpoint, midpoint, edge and saturated value (189 for the
PD-FLC, 325 for the nc-FLC), the rest random, a fifth of them up to 30 % beyond the universes."""
TOL = 1e-6
NC_RANGES = (1.2, 0.015, 447.0)
"""Printed universes of the nc-FLC: alpha rad, alpha rate rad/s, voltage V."""


class _FixedOrderSystem(ctrl.ControlSystem):
    """ControlSystem whose rule order is derived once per rule graph, not per ``compute``."""

    @property
    def rules(self):
        cached = self.__dict__.get("_order")
        if cached is None or cached[0] is not self.graph:
            cached = (self.graph, list(RuleOrderGenerator(self)))
            self.__dict__["_order"] = cached
        return iter(cached[1])


def _breakpoints(var):
    return sorted({var.lo, var.hi, *(p for _, mf in var.terms for p in mf.points)})


def to_skfuzzy(rb: RuleBase, n: int = N, *, exact_antecedents: bool = True, fixed_order: bool = True,
               **sim_kwargs) -> ctrl.ControlSystemSimulation:
    """skfuzzy ControlSystemSimulation of ``rb``; antecedent grids get the MF breakpoints if asked."""
    return skfuzzy_simulation(rb, n, exact_antecedents=exact_antecedents,
                              system_cls=_FixedOrderSystem if fixed_order else None, **sim_kwargs)


def sk_eval(sim, rb: RuleBase, x):
    """skfuzzy output for inputs ``x`` (raw, clipped by skfuzzy), or None when nothing fires."""
    for var, v in zip(rb.inputs, x):
        sim.input[var.name] = float(v)
    seen = tuple(sim.input._get_inputs()[var.name] for var in rb.inputs)
    sim.compute()
    y = sim.output.get(rb.output.name)
    return (None if y is None else float(y)), seen


def _kinks(shape):
    """(position, |slope jump|) of a trapezoid's corners; a vertical edge counts as inf."""
    a, b, c, d = shape
    pts = [a, b, c, d]
    slopes = [0.0, 1.0 / (b - a) if b > a else math.inf, 0.0, -1.0 / (d - c) if d > c else -math.inf, 0.0]
    out = {}
    for p, sl, sr in zip(pts, slopes, slopes[1:]):
        if math.isinf(sl) or math.isinf(sr):
            out[p] = math.inf
        elif sl != sr:
            out[p] = out.get(p, 0.0) + abs(sr - sl)
    return out


def _node_gap(grid: np.ndarray, p: float) -> tuple[float, float]:
    """(distance from ``p`` to the nearest grid node, width of the cell holding ``p``)."""
    i = int(np.clip(np.searchsorted(grid, p), 1, len(grid) - 1))
    left, right = float(grid[i - 1]), float(grid[i])
    return max(0.0, min(p - left, right - p)), right - left


def _crossing_kink(s, hs: float, t, ht: float) -> tuple[float, float] | None:
    """(position, slope jump) of the envelope kink where clipped ``s`` meets clipped ``t``.

    ``s`` is the left set; its falling edge and the rising edge of ``t`` span
    their whole overlap (true of both paper partitions). None when the
    envelope is flat there (equal levels below the edge crossing).
    """
    wf, wr = s[3] - s[2], t[1] - t[0]
    x_star = (s[3] * wr + t[0] * wf) / (wr + wf)
    y_star = (x_star - t[0]) / wr
    if y_star <= min(hs, ht):
        return x_star, 1.0 / wf + 1.0 / wr
    if hs < ht:
        return t[0] + hs * wr, 1.0 / wr
    if ht < hs:
        return s[3] - ht * wf, 1.0 / wf
    return None


def error_bound(eng: Mamdani, x, grid: np.ndarray) -> tuple[float, float]:
    """(normalised centroid bound B, exact area A) of skfuzzy's defuzzification error at ``x``."""
    out = eng.rulebase.output
    shapes = [mf.points for _, mf in out.terms]
    levels = eng.levels(*x)
    area, _ = eng.moments(levels)
    if area <= 0.0:
        return 0.0, 0.0
    err = 0.0
    off_grid_cells = []
    for k, shape in enumerate(shapes):
        if levels[k] <= 0.0:
            continue
        for p, jump in _kinks(shape).items():
            eps, cell = _node_gap(grid, p)
            if eps > 0.0:
                off_grid_cells.append((p - cell, p + cell))
                err += cell if math.isinf(jump) else jump * eps * (cell - eps) / 2.0
    for k in range(1, len(shapes)):
        s, t = shapes[k - 1], shapes[k]
        if not (levels[k - 1] > 0.0 and levels[k] > 0.0 and s[3] > t[0]):
            continue
        if not (s[2] <= t[0] < s[3] <= t[1]):
            h = float(np.max(np.diff(grid)))
            err += (1.0 / (s[3] - s[2]) + 1.0 / (t[1] - t[0])) * h * h / 8.0
            continue
        kink = _crossing_kink(s, levels[k - 1], t, levels[k])
        if kink is None:
            continue
        p, jump = kink
        eps, cell = _node_gap(grid, p)
        if any(lo <= p <= hi for lo, hi in off_grid_cells):
            eps = 0.5 * cell
        err += jump * eps * (cell - eps) / 2.0
    if err >= area:
        return math.inf, area
    return (out.hi - out.lo) * err / (area - err) / out.hi, area


def oracle_inputs(rb: RuleBase, n_total: int, seed: int) -> list[tuple[float, float]]:
    """Breakpoints and midpoints, universe edges, saturated values, then random inputs."""
    rng = np.random.default_rng(seed)
    axes = []
    for var in rb.inputs:
        bp = _breakpoints(var)
        mids = [0.5 * (p + q) for p, q in zip(bp, bp[1:])]
        axes.append(sorted(set(bp) | set(mids)))
    pts = [(a, b) for a in axes[0] for b in axes[1]]
    for k, var in enumerate(rb.inputs):
        other = axes[1 - k]
        span = var.hi - var.lo
        for beyond in (var.lo - 1e-9 * span, var.hi + 1e-9 * span, var.lo - span, var.hi + 10.0 * span,
                       -1e6 * span, 1e6 * span):
            for o in other:
                pts.append((beyond, o) if k == 0 else (o, beyond))
    v0, v1 = rb.inputs
    n_random = n_total - len(pts)
    n_wide = n_random // 5
    for wide, count in ((1.0, n_random - n_wide), (1.3, n_wide)):
        pts.extend(zip(rng.uniform(wide * v0.lo, wide * v0.hi, count),
                       rng.uniform(wide * v1.lo, wide * v1.hi, count)))
    return [(float(a), float(b)) for a, b in pts]


def _clamp(rb, x):
    return tuple(min(max(v, var.lo), var.hi) for var, v in zip(rb.inputs, x))


def _run(rb: RuleBase, seed: int) -> dict:
    eng = Mamdani(rb)
    sim = to_skfuzzy(rb, cache=False)
    grid = np.linspace(rb.output.lo, rb.output.hi, N)
    xs = oracle_inputs(rb, N_INPUTS, seed)
    rows = []
    t0 = time.perf_counter()
    for x in xs:
        y_sk, seen = sk_eval(sim, rb, x)
        bound, area = error_bound(eng, x, grid)
        rows.append(dict(x=x, seen=seen, xc=_clamp(rb, x), sk=y_sk, ours=eng(*x),
                         ours_clamped=eng(*_clamp(rb, x)), levels=eng.levels(*x),
                         bound=bound, area=area))
    return dict(rb=rb, rows=rows, seconds=time.perf_counter() - t0)


@pytest.fixture(scope="module", params=["pd_flc", "nc_flc"])
def oracle(request):
    if request.param == "pd_flc":
        return _run(pd_flc_rulebase(), seed=1)
    return _run(nc_flc_rulebase(*NC_RANGES), seed=2)


@sweep
def test_input_count(oracle):
    """Every input was evaluated on both sides (the oracle's run time is printed: timing is the bench's)."""
    assert len(oracle["rows"]) == N_INPUTS
    print(f"\noracle: {N_INPUTS} inputs in {oracle['seconds']:.1f} s")


@sweep
def test_both_sides_see_the_same_clamped_inputs(oracle):
    rows = oracle["rows"]
    assert all(r["seen"] == r["xc"] for r in rows)
    assert all(r["ours"] == r["ours_clamped"] for r in rows)
    rb = oracle["rb"]
    n_out = sum(any(not (var.lo <= v <= var.hi) for var, v in zip(rb.inputs, r["x"])) for r in rows)
    assert n_out >= 100


@sweep
def test_no_fire_inputs_agree(oracle):
    """skfuzzy omits the output exactly where no rule fires; ours returns 0.0 there."""
    rows = oracle["rows"]
    silent = [r for r in rows if r["sk"] is None]
    assert all(r["ours"] == 0.0 and max(r["levels"]) == 0.0 for r in silent)
    assert all(max(r["levels"]) > 0.0 for r in rows if r["sk"] is not None)
    if len(oracle["rb"].rules) == 25:
        assert not silent
    else:
        assert len(silent) >= 20


@sweep
def test_derived_bound_is_below_tolerance(oracle):
    bounds = [r["bound"] for r in oracle["rows"] if r["sk"] is not None]
    assert max(bounds) < TOL


@sweep
def test_agreement_within_derived_bound(oracle):
    rb = oracle["rb"]
    half = rb.output.hi
    worst = 0.0
    for r in oracle["rows"]:
        if r["sk"] is None:
            continue
        diff = abs(r["sk"] - r["ours"]) / half
        worst = max(worst, diff)
        assert diff <= r["bound"] + 1e-12, r
        assert diff <= TOL, r
    assert worst > 0.0


@sweep
def test_breakpoint_grid_agrees_to_rounding(oracle):
    """At breakpoint x breakpoint inputs the difference is the derived bound or float rounding."""
    rb = oracle["rb"]
    bps = [set(_breakpoints(v)) for v in rb.inputs]
    rows = [r for r in oracle["rows"] if r["x"][0] in bps[0] and r["x"][1] in bps[1]]
    assert len(rows) == len(bps[0]) * len(bps[1])
    for r in rows:
        if r["sk"] is not None:
            assert abs(r["sk"] - r["ours"]) / rb.output.hi <= r["bound"] + 1e-12


# ---------------------------------------------------------------- skfuzzy facts relied on


def test_skfuzzy_defaults_are_min_max_clip_centroid():
    import inspect

    sig = inspect.signature(ctrl.Rule.__init__)
    assert sig.parameters["and_func"].default is np.fmin
    assert sig.parameters["or_func"].default is np.fmax
    cons = ctrl.Consequent(np.linspace(0.0, 1.0, 11), "u")
    assert cons.defuzzify_method == "centroid"
    assert cons.accumulation_method(np.float64(0.2), np.float64(0.7)) == 0.7
    sig = inspect.signature(ctrl.ControlSystemSimulation.__init__)
    assert sig.parameters["clip_to_bounds"].default is True
    assert sig.parameters["lenient"].default is True
    assert sig.parameters["cache"].default is True


def test_skfuzzy_clipping_no_fire_and_stale_cache():
    rb = pd_flc_rulebase()
    sim = to_skfuzzy(rb, 201)
    assert sk_eval(sim, rb, (0.25, 0.0))[0] == pytest.approx(-0.25, abs=1e-9)
    y, seen = sk_eval(sim, rb, (5.0, -3.0))
    assert seen == (1.0, -1.0)
    assert y is None
    assert sk_eval(sim, rb, (-1.0, 1.0))[0] is None
    assert sk_eval(sim, rb, (0.25, 0.0))[0] == pytest.approx(-0.25, abs=1e-9)
    y_cached, _ = sk_eval(sim, rb, (-1.0, 1.0))
    assert y_cached == pytest.approx(-0.25, abs=1e-9)
    strict = to_skfuzzy(rb, 201, lenient=False)
    with pytest.raises(EmptyMembershipError):
        sk_eval(strict, rb, (-1.0, 1.0))
    unclipped = to_skfuzzy(rb, 201, clip_to_bounds=False)
    with pytest.raises(IndexError):
        unclipped.input["e"] = 1.5


def test_linspace_fuzzification_is_first_order_off_grid():
    """alpha = -L/3 = -0.4 rad (peak of NS) lies 2/3 of a cell past a node of linspace(-1.2, 1.2, N)."""
    universe = np.linspace(-1.2, 1.2, N)
    mf = fuzz.trapmf(universe, [-0.8, -0.4, -0.4, 0.0])
    h = 2.4 / (N - 1)
    t = (-0.4 - -1.2) / h % 1.0
    assert t == pytest.approx(2.0 / 3.0, abs=1e-6)
    got = fuzz.interp_membership(universe, mf, -0.4)
    assert 1.0 - got == pytest.approx(2.0 * t * (1.0 - t) * h / 0.4, rel=1e-6)
    assert 1.0 - got > 1e-4
    exact = np.union1d(universe, [-0.8, -0.4, 0.0])
    assert fuzz.interp_membership(exact, fuzz.trapmf(exact, [-0.8, -0.4, -0.4, 0.0]), -0.4) == 1.0
