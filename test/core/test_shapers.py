"""Numeric tests for fjm_control.core.shapers and fjm_control.io.shaper_figures."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from fjm_control.core import shapers as S
from fjm_control.core.shapers import SHAPERS, StreamingShaper, design, residual_vibration

ZV_FAMILY = ("zv", "zvd", "zvdd", "zvddd")


def components(
    A: np.ndarray, T: np.ndarray, wn: float, zeta: float, ratio: float
) -> tuple[float, float]:
    """Signed C, S of the residual-vibration formula at true frequency ratio*wn (test-local)."""
    w = ratio * wn
    wd = w * math.sqrt(1.0 - zeta * zeta)
    c = sum(a * math.exp(zeta * w * t) * math.cos(wd * t) for a, t in zip(A, T))
    s = sum(a * math.exp(zeta * w * t) * math.sin(wd * t) for a, t in zip(A, T))
    return c, s


def band(ratios: np.ndarray, v: np.ndarray, level: float) -> tuple[float, float]:
    """Contiguous interval of ratios around 1 where v <= level."""
    i = int(np.argmin(np.abs(ratios - 1.0)))
    ok = v <= level
    assert ok[i]
    lo = i
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    hi = i
    while hi < len(ratios) - 1 and ok[hi + 1]:
        hi += 1
    assert 0 < lo and hi < len(ratios) - 1, "band reaches the grid edge"
    return float(ratios[lo]), float(ratios[hi])


FINE = np.arange(0.3, 1.7 + 1e-12, 1e-4)


# --------------------------------------------------------------------------- registry


def test_registry_keys_and_metadata() -> None:
    assert set(SHAPERS) == {"zv", "zvd", "zvdd", "zvddd", "ei"}
    for name, sd in SHAPERS.items():
        assert sd.name == name
        lo, hi = sd.zeta_range
        assert 0.0 <= lo < hi < 1.0
        assert sd.source and sd.description
        with pytest.raises(dataclasses.FrozenInstanceError):
            sd.name = "x"  # type: ignore[misc]
    assert "paper eq. (4)" in SHAPERS["zvdd"].source
    assert "Singer" in SHAPERS["zvdd"].source and "Singhose" in SHAPERS["zvdd"].source
    assert "Singer & Seering 1990" in SHAPERS["zv"].source
    assert "Singer & Seering 1990" in SHAPERS["zvd"].source


@pytest.mark.parametrize("name", list(SHAPERS))
def test_amplitudes_sum_to_one_positive_and_times_increasing(name: str) -> None:
    sd = SHAPERS[name]
    lo, hi = sd.zeta_range
    for wn in (0.5, 12.0, 800.0):
        for zeta in np.linspace(lo, hi, 7):
            A, T = design(name, wn, float(zeta))
            assert A.shape == T.shape == (sd.n_impulses,)
            assert abs(math.fsum(A) - 1.0) <= 1e-14
            assert np.all(A > 0.0)
            assert T[0] == 0.0
            assert np.all(np.diff(T) > 0.0)
            assert S.duration(A, T) == T[-1]


def test_zvdd_matches_paper_eq4_by_hand() -> None:
    # wn = 20 rad/s, zeta = 0.1:
    # sqrt(1 - 0.01) = 0.99498743710662, wd = 19.8997487421324 rad/s,
    # H = exp(-0.1*pi/0.99498743710662) = 0.7292476142876709,
    # 1 + 3H + 3H^2 + H^3 = 5.1709644919561075.
    A, T = design("zvdd", 20.0, 0.1)
    A_hand = [0.1933875201726077, 0.42308216315664904, 0.30853165812965344, 0.0749986585410897]
    T_hand = [0.0, 0.1578709708499138, 0.3157419416998276, 0.47361291254974147]
    np.testing.assert_allclose(A, A_hand, rtol=1e-13, atol=0.0)
    np.testing.assert_allclose(T, T_hand, rtol=1e-13, atol=0.0)
    h = 0.7292476142876709
    np.testing.assert_allclose(A[1] / A[0], 3 * h, rtol=1e-13)
    np.testing.assert_allclose(A[3] / A[0], h**3, rtol=1e-13)


def test_binomial_shapers_closed_form() -> None:
    wn, zeta = 7.0, 0.2
    rt = math.sqrt(1 - zeta**2)
    h = math.exp(-zeta * math.pi / rt)
    for name, coeffs in (
        ("zv", [1, h]),
        ("zvd", [1, 2 * h, h**2]),
        ("zvddd", [1, 4 * h, 6 * h**2, 4 * h**3, h**4]),
    ):
        A, T = design(name, wn, zeta)
        np.testing.assert_allclose(A, np.array(coeffs) / sum(coeffs), rtol=1e-13)
        np.testing.assert_allclose(T, np.arange(len(coeffs)) * math.pi / (wn * rt), rtol=1e-13)


# --------------------------------------------------------------------------- residual vibration


@pytest.mark.parametrize("name", ZV_FAMILY)
@pytest.mark.parametrize("wn,zeta", [(1.0, 0.0), (25.0, 0.05), (300.0, 0.3), (3.0, 0.7)])
def test_zero_residual_at_design(name: str, wn: float, zeta: float) -> None:
    A, T = design(name, wn, zeta)
    assert residual_vibration(A, T, wn, zeta) <= 1e-12


def test_residual_single_impulse_and_undamped_cosine_powers() -> None:
    assert residual_vibration([1.0], [0.0], 5.0, 0.1) == pytest.approx(1.0, abs=1e-15)
    for n, name in enumerate(ZV_FAMILY, start=1):
        for r in (0.5, 0.8, 1.2, 1.37):
            v = S.robustness_curve(name, 10.0, 0.0, [r])[0]
            assert v == pytest.approx(abs(math.cos(math.pi * r / 2.0)) ** n, abs=1e-13)
    A, T = design("zv", 10.0, 0.0)
    assert residual_vibration(A, T, 8.0, 0.0) == pytest.approx(0.30901699437494745, abs=1e-12)


def test_residual_matches_textbook_formula_damped() -> None:
    A, T = design("zvd", 10.0, 0.1)
    for r in (0.7, 1.1):
        c, s = components(A, T, 10.0, 0.1, r)
        expected = math.exp(-0.1 * r * 10.0 * T[-1]) * math.hypot(c, s)
        assert residual_vibration(A, T, r * 10.0, 0.1) == pytest.approx(expected, rel=1e-12)


# Derivatives of the signed components C(r), S(r) w.r.t. the frequency ratio r = w/wn
# (= wn * d/dw), central differences.  First derivative: h = 1e-4, tolerance 1e-6
# (truncation ~h^2, ZV control value ~1).  Second: h = 1e-3, tolerance 1e-4
# (truncation ~h^2, round-off ~1e-16/h^2, ZVD control value ~1).
def _d1(name: str, zeta: float, h: float = 1e-4) -> float:
    A, T = design(name, 10.0, zeta)
    p, m = components(A, T, 10.0, zeta, 1 + h), components(A, T, 10.0, zeta, 1 - h)
    return max(abs(p[0] - m[0]), abs(p[1] - m[1])) / (2 * h)


def _d2(name: str, zeta: float, h: float = 1e-3) -> float:
    A, T = design(name, 10.0, zeta)
    p = components(A, T, 10.0, zeta, 1 + h)
    c = components(A, T, 10.0, zeta, 1.0)
    m = components(A, T, 10.0, zeta, 1 - h)
    return max(abs(p[i] - 2 * c[i] + m[i]) for i in range(2)) / h**2


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.2])
def test_derivative_constraints(zeta: float) -> None:
    assert _d1("zv", zeta) > 0.5
    for name in ("zvd", "zvdd", "zvddd"):
        assert _d1(name, zeta) <= 1e-6, name
    assert _d2("zvd", zeta) > 0.5
    for name in ("zvdd", "zvddd"):
        assert _d2(name, zeta) <= 1e-4, name


@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_robustness_ordering(zeta: float) -> None:
    widths = []
    for name in ZV_FAMILY:
        lo, hi = band(FINE, S.robustness_curve(name, 10.0, zeta, FINE), 0.05)
        widths.append(hi - lo)
    assert all(a < b for a, b in zip(widths, widths[1:])), widths
    ratios = np.linspace(0.8, 1.2, 401)
    worst = [float(np.max(S.robustness_curve(n, 10.0, zeta, ratios))) for n in ZV_FAMILY]
    assert all(a > b for a, b in zip(worst, worst[1:])), worst
    assert worst[1] > 0.05
    assert worst[2] <= 0.05 and worst[3] <= 0.05
    if zeta == 0.0:
        assert widths == pytest.approx([0.0636, 0.2870, 0.4802, 0.6270], abs=2e-4)


def test_robustness_curve_shape_and_values() -> None:
    r = np.array([[0.9, 1.0], [1.1, 1.2]])
    v = S.robustness_curve("zvd", 4.0, 0.02, r)
    assert v.shape == (2, 2)
    A, T = design("zvd", 4.0, 0.02)
    for idx in np.ndindex(r.shape):
        assert v[idx] == pytest.approx(residual_vibration(A, T, 4.0 * r[idx], 0.02), abs=1e-14)


# --------------------------------------------------------------------------- EI


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.1, 0.2, 0.3])
@pytest.mark.parametrize("vtol", [0.005, 0.02, 0.05, 0.1, 0.2])
def test_ei_residual_at_design_equals_vtol(zeta: float, vtol: float) -> None:
    A, T = design("ei", 15.0, zeta, vtol=vtol)
    assert residual_vibration(A, T, 15.0, zeta) == pytest.approx(vtol, abs=1e-9)
    assert T[-1] == pytest.approx(2 * math.pi / (15.0 * math.sqrt(1 - zeta**2)), rel=1e-12)
    Af, Tf = S.ei_published_fit(15.0, zeta, vtol)
    fit_tol = 7e-3 if vtol <= 0.1 else 1.3e-2
    assert residual_vibration(Af, Tf, 15.0, zeta) == pytest.approx(vtol, abs=fit_tol)
    if vtol == 0.05:
        np.testing.assert_allclose(A, Af, atol=5e-3)
        assert T[1] == pytest.approx(Tf[1], rel=5e-3)


def test_ei_default_vtol_and_undamped_closed_form() -> None:
    v = 0.05
    A, T = design("ei", 2.0, 0.0)
    np.testing.assert_allclose(A, [(1 + v) / 4, (1 - v) / 2, (1 + v) / 4], rtol=1e-15)
    np.testing.assert_allclose(T, [0.0, math.pi / 2.0, math.pi], rtol=1e-15)
    A2, T2 = design("ei", 2.0, 0.0, vtol=0.1)
    np.testing.assert_allclose(A2, [0.275, 0.45, 0.275], rtol=1e-15)


@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.2])
def test_ei_has_two_zeros_around_design(zeta: float) -> None:
    A, T = design("ei", 10.0, zeta)

    def v(r: float) -> float:
        return residual_vibration(A, T, 10.0 * r, zeta)

    low = minimize_scalar(v, bounds=(0.6, 0.999), method="bounded", options={"xatol": 1e-10})
    high = minimize_scalar(v, bounds=(1.001, 1.4), method="bounded", options={"xatol": 1e-10})
    assert low.fun <= 1e-7 and high.fun <= 1e-7
    assert 0.75 < low.x < 0.9 and 1.1 < high.x < 1.25
    assert v(1.0) == pytest.approx(0.05, abs=1e-9)


@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_ei_insensitivity_wider_than_zvd_of_same_duration(zeta: float) -> None:
    # The damped EI hump peaks slightly off wn (constraint t3 = Td), exceeding vtol by
    # < 0.02 % at zeta = 0.05; the band is therefore taken at level vtol * (1 + 1e-3).
    vtol = 0.05
    Ae, Te = design("ei", 10.0, zeta, vtol=vtol)
    Az, Tz = design("zvd", 10.0, zeta)
    assert Te[-1] == pytest.approx(Tz[-1], rel=1e-12)
    level = vtol * (1 + 1e-3)
    ve = S.robustness_curve("ei", 10.0, zeta, FINE, vtol=vtol)
    vz = S.robustness_curve("zvd", 10.0, zeta, FINE)
    lo_e, hi_e = band(FINE, ve, level)
    lo_z, hi_z = band(FINE, vz, level)
    assert lo_e < lo_z and hi_e > hi_z
    assert (hi_e - lo_e) > 1.35 * (hi_z - lo_z)
    if zeta == 0.0:
        assert (lo_e, hi_e) == pytest.approx((0.8002, 1.1998), abs=2e-4)
        assert (lo_z, hi_z) == pytest.approx((0.8564, 1.1436), abs=2e-4)


# --------------------------------------------------------------------------- validation

BAD_DESIGN = [
    (("foo", 10.0, 0.1), {}, ["name", "'foo'", "zv", "zvdd", "ei"]),
    ((None, 10.0, 0.1), {}, ["name", "None"]),
    (("zv", 0.0, 0.1), {}, ["wn", "0.0", "> 0"]),
    (("zv", -3.0, 0.1), {}, ["wn", "-3.0"]),
    (("zv", float("nan"), 0.1), {}, ["wn", "nan"]),
    (("zv", float("inf"), 0.1), {}, ["wn", "inf"]),
    (("zv", "10", 0.1), {}, ["wn", "'10'"]),
    (("zv", 10.0, -0.01), {}, ["zeta", "-0.01", "[0.0, 0.99]"]),
    (("zvdd", 10.0, 1.0), {}, ["zeta", "1.0", "[0.0, 0.99]"]),
    (("zvd", 10.0, float("nan")), {}, ["zeta", "nan"]),
    (("ei", 10.0, 0.31), {}, ["zeta", "0.31", "[0.0, 0.3]"]),
    (("ei", 10.0, 0.1), {"vtol": 0.0}, ["vtol", "0.0", "[0.005, 0.2]"]),
    (("ei", 10.0, 0.1), {"vtol": 0.5}, ["vtol", "0.5"]),
    (("ei", 10.0, 0.1), {"vtol": float("nan")}, ["vtol", "nan"]),
    (("zv", 10.0, 0.1), {"vtol": 0.05}, ["vtol", "'zv'"]),
]


@pytest.mark.parametrize("args,kw,words", BAD_DESIGN)
def test_design_rejects_invalid(args: tuple, kw: dict, words: list[str]) -> None:
    with pytest.raises(ValueError) as info:
        design(*args, **kw)
    for w in words:
        assert w in str(info.value)
    with pytest.raises(ValueError, match=words[0]):
        S.robustness_curve(*args, [1.0], **kw)


NAN = float("nan")
BAD_OTHER = [
    (lambda: residual_vibration([0.5, 0.5], [0.0, 0.1], 0.0, 0.1), "wn"),
    (lambda: residual_vibration([0.5, 0.5], [0.0, 0.1], 10.0, 1.0), "zeta"),
    (lambda: residual_vibration([0.5, 0.5], [0.0, 0.1], 10.0, NAN), "zeta"),
    (lambda: residual_vibration([0.5, 0.5], [0.0], 10.0, 0.1), "same length"),
    (lambda: residual_vibration([0.5, 0.5], [0.0, -0.1], 10.0, 0.1), "T must be >= 0"),
    (lambda: residual_vibration([0.5, NAN], [0.0, 0.1], 10.0, 0.1), "A must be finite"),
    (lambda: residual_vibration([], [], 10.0, 0.1), "A must be a non-empty"),
    (lambda: S.robustness_curve("zv", 10.0, 0.1, [0.9, -1.0]), "ratios"),
    (lambda: S.robustness_curve("zv", 10.0, 0.1, [NAN]), "ratios"),
    (lambda: S.duration([1.0], [NAN]), "T must be finite"),
    (lambda: StreamingShaper([1.0], [0.0], 0.0), "dt"),
    (lambda: StreamingShaper([1.0], [0.0], -0.01), "dt"),
    (lambda: StreamingShaper([1.0], [0.0], NAN), "dt"),
    (lambda: StreamingShaper([1.0], [0.0], float("inf")), "dt"),
    (lambda: StreamingShaper([0.5, 0.4], [0.0, 0.1], 0.01), "sum"),
    (lambda: StreamingShaper([0.5, 0.5], [0.0], 0.01), "same length"),
    (lambda: StreamingShaper([0.5, 0.5], [0.0, -0.01], 0.01), "T must be >= 0"),
    (lambda: StreamingShaper([0.5, 0.5], [0.0, NAN], 0.01), "T must be finite"),
    (lambda: StreamingShaper([0.5, NAN], [0.0, 0.1], 0.01), "A must be finite"),
    (lambda: StreamingShaper([1.0], [0.0], 0.01, initial=NAN), "initial"),
    (lambda: StreamingShaper([1.0], [0.0], 0.01, max_delay=-1.0), "max_delay"),
    (lambda: StreamingShaper([1.0], [1e4], 1e-3), "history"),
    (lambda: StreamingShaper.from_design("zz", 10.0, 0.1, 0.01), "name"),
    (lambda: StreamingShaper.from_design("zv", -1.0, 0.1, 0.01), "wn"),
]


@pytest.mark.parametrize("call,word", BAD_OTHER)
def test_other_invalid_inputs(call: Callable[[], object], word: str) -> None:
    with pytest.raises(ValueError, match=word):
        call()


def test_retune_and_reset_validate() -> None:
    sh = StreamingShaper([1.0], [0.0], 0.01)
    with pytest.raises(ValueError, match="sum"):
        sh.retune([0.3, 0.3], [0.0, 0.1])
    with pytest.raises(ValueError, match="initial"):
        sh.reset(initial=float("inf"))
    assert sh(2.0) == 2.0


# --------------------------------------------------------------------------- streaming shaper


def run(sh: StreamingShaper, r: np.ndarray) -> np.ndarray:
    return np.array([sh(float(x)) for x in r])


def taps_vector(A: np.ndarray, T: np.ndarray, dt: float) -> np.ndarray:
    """Linear-split tap vector computed independently of the module."""
    d = np.asarray(T) / dt
    h = np.zeros(int(np.ceil(d.max())) + 2)
    for a, di in zip(A, d):
        k = int(np.floor(di + 1e-9))
        f = di - k
        if abs(f) < 1e-9:
            h[k] += a
        else:
            h[k] += a * (1 - f)
            h[k + 1] += a * f
    return h


def test_step_staircase_on_grid_custom() -> None:
    sh = StreamingShaper([0.25, 0.5, 0.25], [0.0, 0.05, 0.10], 0.01)
    assert sh.taps == ((0, 0.25), (5, 0.5), (10, 0.25))
    y = run(sh, np.ones(14))
    np.testing.assert_array_equal(y, [0.25] * 5 + [0.75] * 5 + [1.0] * 4)


def test_step_staircase_on_grid_designed_zvdd() -> None:
    dt, zeta = 0.002, 0.05
    wn = math.pi / (7 * dt) / math.sqrt(1 - zeta**2)
    A, T = design("zvdd", wn, zeta)
    sh = StreamingShaper(A, T, dt)
    assert [k for k, _ in sh.taps] == [0, 7, 14, 21]
    assert [w for _, w in sh.taps] == A.tolist()
    y = run(sh, np.ones(30))
    expected = np.concatenate(
        [np.full(7, A[0]), np.full(7, A[:2].sum()), np.full(7, A[:3].sum()), np.full(9, A.sum())]
    )
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-15)


def test_linear_split_off_grid() -> None:
    sh = StreamingShaper([0.5, 0.5], [0.0, 0.025], 0.01)
    assert sh.taps == ((0, 0.5), (2, 0.25), (3, 0.25))
    np.testing.assert_allclose(run(sh, np.ones(5)), [0.5, 0.5, 0.75, 1.0, 1.0], atol=1e-15)
    cases = (("zv", 31.0, 0.03, 0.001), ("ei", 17.3, 0.12, 0.004), ("zvddd", 9.1, 0.2, 0.0123))
    for name, wn, zeta, dt in cases:
        A, T = design(name, wn, zeta)
        sh = StreamingShaper(A, T, dt)
        delays = np.array([k for k, _ in sh.taps], dtype=float)
        weights = np.array([w for _, w in sh.taps])
        assert math.fsum(weights) == pytest.approx(1.0, abs=1e-14)
        assert np.all(weights > 0)
        assert float(np.dot(weights, delays)) * dt == pytest.approx(float(np.dot(A, T)), rel=1e-12)
        assert len(sh.taps) <= 2 * len(A)
        assert sh.buffer_length == math.ceil(T[-1] / dt) + 1


def test_superposition_matches_numpy_convolution() -> None:
    rng = np.random.default_rng(1)
    n = 400
    r = np.concatenate(
        [np.zeros(20), np.full(80, 1.5), np.linspace(1.5, -2.0, 100), rng.normal(size=200)]
    )
    cases = (("zvdd", 20.0, 0.07, 0.005), ("ei", 13.0, 0.1, 0.003), ("zv", 40.0, 0.0, 0.002))
    for name, wn, zeta, dt in cases:
        A, T = design(name, wn, zeta)
        sh = StreamingShaper.from_design(name, wn, zeta, dt)
        y = run(sh, r)
        h = taps_vector(A, T, dt)
        np.testing.assert_allclose(y, np.convolve(r, h)[:n], rtol=0, atol=1e-12)
        r2 = np.cos(np.arange(n) * 0.05)
        sh.reset()
        y2 = run(sh, r2)
        sh.reset()
        y12 = run(sh, 2.0 * r - 3.0 * r2)
        np.testing.assert_allclose(y12, 2.0 * y - 3.0 * y2, rtol=0, atol=1e-12)


def test_retune_takes_effect_next_sample_and_keeps_history() -> None:
    dt = 0.01
    rng = np.random.default_rng(2)
    r = rng.normal(size=120)
    A1, T1 = design("zvd", 30.0, 0.05)
    A2, T2 = design("zv", 45.0, 0.02)
    sh = StreamingShaper(A1, T1, dt)
    h1, h2 = taps_vector(A1, T1, dt), taps_vector(A2, T2, dt)
    y = []
    for k, x in enumerate(r):
        if k == 60:
            sh.retune(A2, T2)
        y.append(sh(float(x)))
    full1, full2 = np.convolve(r, h1)[:120], np.convolve(r, h2)[:120]
    np.testing.assert_allclose(y[:60], full1[:60], atol=1e-12)
    np.testing.assert_allclose(y[60:], full2[60:], atol=1e-12)
    assert abs(y[60] - full1[60]) > 1e-3


def test_retune_growing_buffer_exact_history() -> None:
    dt = 0.01
    rng = np.random.default_rng(3)
    A1, T1 = [0.5, 0.5], [0.0, 0.03]
    A3, T3 = design("zvddd", 15.0, 0.1)
    h3 = taps_vector(A3, T3, dt)
    r = rng.normal(size=100)

    sh = StreamingShaper(A1, T1, dt, initial=0.7)
    y = [sh(float(x)) for x in r[:3]]
    sh.retune(A3, T3)
    assert sh.buffer_length == sh.taps[-1][0] + 1 == math.ceil(T3[-1] / dt) + 1
    y += [sh(float(x)) for x in r[3:]]
    padded = np.concatenate([np.full(len(h3), 0.7), r])
    ref = np.convolve(padded, h3)[len(h3) : len(h3) + 100]
    np.testing.assert_allclose(y[3:], ref[3:], atol=1e-12)

    pre = StreamingShaper(A1, T1, dt, max_delay=T3[-1])
    y = [pre(float(x)) for x in r[:50]]
    pre.retune(A3, T3)
    y += [pre(float(x)) for x in r[50:]]
    ref = np.convolve(r, h3)[:100]
    np.testing.assert_allclose(y[50:], ref[50:], atol=1e-12)

    late = StreamingShaper(A1, T1, dt)
    sig = np.concatenate([np.full(60, 2.0), r[:40]])
    y = [late(float(x)) for x in sig[:60]]
    late.retune(A3, T3)
    y += [late(float(x)) for x in sig[60:]]
    np.testing.assert_allclose(y[60:], np.convolve(sig, h3)[60:100], atol=1e-12)


def test_initial_history_and_reset() -> None:
    A, T = [0.25, 0.5, 0.25], [0.0, 0.02, 0.04]
    sh = StreamingShaper(A, T, 0.01, initial=2.0)
    assert sh.initial == 2.0
    np.testing.assert_allclose(run(sh, [3.0] * 5), [2.25, 2.25, 2.75, 2.75, 3.0], atol=1e-15)
    sh.reset()
    assert sh(2.0) == pytest.approx(2.0, abs=1e-15)
    sh.reset(initial=0.0)
    assert sh(4.0) == pytest.approx(1.0, abs=1e-15)
    sh.reset()
    assert sh(4.0) == pytest.approx(0.25 * 4.0 + 0.75 * 2.0, abs=1e-15)
    zero = StreamingShaper(A, T, 0.01, initial=0.0)
    assert zero(1.0) == 0.25
    default = StreamingShaper.from_design("zvd", 10.0, 0.1, 0.01)
    assert default.initial == 0.0 and default(0.0) == 0.0
    pos = StreamingShaper.from_design("zvd", 10.0, 0.1, 0.01, initial=-1.5)
    assert pos(-1.5) == pytest.approx(-1.5, abs=1e-15)


def test_non_finite_input_raises_without_advancing() -> None:
    A, T = [0.5, 0.5], [0.0, 0.01]
    a = StreamingShaper(A, T, 0.01)
    b = StreamingShaper(A, T, 0.01)
    a(1.0)
    b(1.0)
    for bad in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(ValueError, match="r must be finite"):
            a(bad)
    assert a(3.0) == b(3.0) == 2.0


def test_from_design_matches_constructor_and_is_cheap() -> None:
    A, T = design("ei", 20.0, 0.05, vtol=0.1)
    s1 = StreamingShaper.from_design("ei", 20.0, 0.05, 0.001, vtol=0.1)
    s2 = StreamingShaper(A, T, 0.001)
    assert s1.taps == s2.taps
    np.testing.assert_array_equal(s1.amplitudes, A)
    assert s1.delay == T[-1] and s1.dt == 0.001
    t0 = time.perf_counter()
    for k in range(20000):
        s1(0.001 * k)
    assert time.perf_counter() - t0 < 1.0


# --------------------------------------------------------------------------- figure


def test_write_robustness_figure(tmp_path: Path) -> None:
    from fjm_control.io.shaper_figures import write_robustness_figure

    out = write_robustness_figure(tmp_path / "robust.png", 12.0, 0.05)
    data = out.read_bytes()
    assert out == tmp_path / "robust.png"
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 10_000
