"""Tests for fjm_control.offline.metrics.

python-control (0.10.2) is used only as an oracle and to simulate reference
responses.  Facts relied on, from python-control 0.10.2
``control/tests/timeresp_test.py``:

* lines 228-241: MATLAB ``stepinfo`` doc example ``tf([1, 5, 5],
  [1, 1.65, 5, 6.5, 2])`` with RiseTime 3.8456, SettlingTime 27.9762,
  SettlingMin 2.0689, SettlingMax 2.6873, Overshoot 7.4915, Undershoot 0,
  Peak 2.6873, PeakTime 8.0530, SteadyStateValue 2.5;
* lines 387-399: tolerances ``atol=dt`` for RiseTime/SettlingTime/PeakTime
  with ``dt = _ideal_tfinal_and_dt(sys, is_step=True)[1]`` (0.121 s here),
  ``rtol=5e-3`` for Overshoot/Undershoot/Peak/SteadyStateValue;
* lines 433-444: time-series variant uses
  ``step_response(sys, T=3 * SettlingTime, T_num=5000)``, with and without
  ``yfinal=SteadyStateValue``.

``control.step_info`` (timeresp.py) on arrays: levels are fractions of
``yfinal`` measured from 0; a level is reached at the first sample with
``sign(yfinal) * (y - level) >= 0``; RiseTime is a difference of sample times
(no interpolation); a sample is outside the band if ``|y/yfinal - 1| >= thr``
and SettlingTime is ``T[last_outside + 1]`` (``T[0]`` if none, NaN if the last
sample is outside); Peak is ``max |y|`` and times are on the absolute T axis.
"""

import functools
import math
import time

import control as ct
import numpy as np
import pytest
from scipy import integrate, signal

from fjm_control.offline.metrics import (
    DB_FLOOR,
    Mode,
    StepInfo,
    find_modes,
    max_abs,
    psd,
    step_info,
    step_info_bands,
    to_db,
)

MATLAB_SYS = ct.tf([1, 5, 5], [1, 1.65, 5, 6.5, 2])
MATLAB_REF = {
    "RiseTime": 3.8456,
    "SettlingTime": 27.9762,
    "Overshoot": 7.4915,
    "Undershoot": 0.0,
    "Peak": 2.6873,
    "PeakTime": 8.0530,
    "SteadyStateValue": 2.5,
}
PCTRL_DT = 0.12117130055554438


def _second_order(wn: float, zeta: float, gain: float = 1.0) -> ct.TransferFunction:
    return ct.tf([gain * wn**2], [1.0, 2.0 * zeta * wn, wn**2])


def _response(sys: ct.TransferFunction, t: np.ndarray) -> np.ndarray:
    return np.asarray(ct.step_response(sys, T=t).outputs, dtype=float)


def _pctrl(t, y, band=0.02, limits=(0.1, 0.9), yfinal=None) -> dict:
    return ct.step_info(
        y,
        timepts=t,
        final_output=yfinal,
        SettlingTimeThreshold=band,
        RiseTimeLimits=limits,
    )


@pytest.fixture(scope="module")
def matlab_record():
    t, y = ct.step_response(MATLAB_SYS, T=3 * MATLAB_REF["SettlingTime"], T_num=5000)
    return np.asarray(t, dtype=float), np.asarray(y, dtype=float)


class TestPublishedMatlabExample:
    def test_ideal_dt_matches_python_control(self):
        from control.timeresp import _ideal_tfinal_and_dt

        _, dt = _ideal_tfinal_and_dt(MATLAB_SYS, is_step=True)
        assert dt == pytest.approx(PCTRL_DT)

    def test_with_reference_final_value(self, matlab_record):
        """y_final = DC gain 2.5 as MATLAB uses.

        Rise/settling (interpolated) within one sample (16.8 ms): on a 1 ms
        grid the exact values are 3.8434 s / 27.9801 s, i.e. the published
        ones are accurate to ~4 ms.  Peak time is ill-conditioned (dy/dt = 0;
        exact 8.084 s vs published 8.053 s), so python-control's atol of its
        ideal step dt (0.121 s) is used; amplitudes with its rtol 5e-3.
        """
        t, y = matlab_record
        dt = t[1] - t[0]
        info = step_info(t, y, y_final=MATLAB_REF["SteadyStateValue"])
        assert info.rise_time_s == pytest.approx(MATLAB_REF["RiseTime"], abs=dt)
        assert info.settling_time_s == pytest.approx(MATLAB_REF["SettlingTime"], abs=dt)
        assert info.peak_time_s == pytest.approx(MATLAB_REF["PeakTime"], abs=PCTRL_DT)
        assert info.overshoot_pct == pytest.approx(MATLAB_REF["Overshoot"], rel=5e-3)
        assert info.peak == pytest.approx(MATLAB_REF["Peak"], rel=5e-3)
        assert info.undershoot_pct == 0.0
        assert info.y_final == MATLAB_REF["SteadyStateValue"]
        assert info.y_initial == 0.0

    @pytest.mark.parametrize("interpolate", [True, False])
    def test_default_final_value_python_control_tolerance(self, matlab_record, interpolate):
        """y_final = last sample (2.5007 at 84 s), tolerances as upstream."""
        t, y = matlab_record
        info = step_info(t, y, interpolate=interpolate)
        assert info.y_final == y[-1]
        assert info.rise_time_s == pytest.approx(MATLAB_REF["RiseTime"], abs=PCTRL_DT)
        assert info.settling_time_s == pytest.approx(
            MATLAB_REF["SettlingTime"], abs=PCTRL_DT
        )
        assert info.peak_time_s == pytest.approx(MATLAB_REF["PeakTime"], abs=PCTRL_DT)
        assert info.overshoot_pct == pytest.approx(MATLAB_REF["Overshoot"], rel=5e-3)
        assert info.peak == pytest.approx(MATLAB_REF["Peak"], rel=5e-3)

    def test_interpolation_converges_to_fine_grid(self, matlab_record):
        t, y = matlab_record
        t_fine = np.linspace(0.0, 40.0, 40001)
        fine = step_info(t_fine, _response(MATLAB_SYS, t_fine), y_final=2.5)
        coarse = step_info(t, y, y_final=2.5)
        sampled = step_info(t, y, y_final=2.5, interpolate=False)
        assert coarse.rise_time_s == pytest.approx(fine.rise_time_s, abs=1e-3)
        assert coarse.settling_time_s == pytest.approx(fine.settling_time_s, abs=1e-3)
        assert abs(sampled.rise_time_s - fine.rise_time_s) > abs(
            coarse.rise_time_s - fine.rise_time_s
        )


ORACLE_CASES = {
    "underdamped": (_second_order(2.0, 0.2), np.linspace(0, 20, 2001), None),
    "overdamped": (_second_order(2.0, 2.0), np.linspace(0, 30, 3001), None),
    "lightly_damped": (_second_order(10.0, 0.05), np.linspace(0, 15, 6001), None),
    "negative_step": (_second_order(3.0, 0.3, gain=-3.0), np.linspace(0, 10, 1001), None),
    "nonminimum_phase_pos": (ct.tf([-1, 1], [1, 1, 1]), np.linspace(0, 30, 3001), None),
    "nonminimum_phase_neg": (ct.tf([1, -1], [1, 1, 1]), np.linspace(0, 30, 3001), None),
    "explicit_final_truncated": (_second_order(2.0, 0.3), np.linspace(0, 6, 601), 1.0),
    "explicit_final_negative": (_second_order(2.0, 0.5, gain=-2.0), np.linspace(0, 10, 501), -2.0),
}


@functools.cache
def _oracle_arrays(name: str):
    sys, t, yfinal = ORACLE_CASES[name]
    y = _response(sys, t)
    t.setflags(write=False)
    y.setflags(write=False)
    return t, y, yfinal


def _noisy_arrays():
    t = np.linspace(0, 20, 2001)
    rng = np.random.default_rng(12345)
    y = _response(_second_order(2.0, 0.4), t) + rng.normal(0.0, 0.003, t.size)
    y[0] = 0.0
    return t, y


def _assert_matches_pctrl(t, y, yfinal, band, limits):
    ref = _pctrl(t, y, band=band, limits=limits, yfinal=yfinal)
    info = step_info(
        t, y, y_final=yfinal, y_initial=0.0, settling_band=band,
        rise_limits=limits, interpolate=False,
    )
    assert info.rise_time_s == pytest.approx(ref["RiseTime"], rel=1e-12, abs=1e-12)
    assert info.settling_time_s == pytest.approx(ref["SettlingTime"], rel=1e-12, abs=1e-12)
    assert info.overshoot_pct == pytest.approx(ref["Overshoot"], rel=1e-9, abs=1e-9)
    assert info.undershoot_pct == pytest.approx(ref["Undershoot"], rel=1e-9, abs=1e-9)
    assert info.peak_time_s == ref["PeakTime"]
    assert abs(info.peak) == pytest.approx(ref["Peak"], rel=1e-12)
    assert info.y_final == pytest.approx(ref["SteadyStateValue"], rel=1e-12)
    return info, ref


class TestPythonControlOracle:
    @pytest.mark.parametrize("name", sorted(ORACLE_CASES))
    @pytest.mark.parametrize("band", [0.02, 0.05])
    @pytest.mark.parametrize("limits", [(0.1, 0.9), (0.05, 0.95)])
    def test_sampled_definitions_coincide(self, name, band, limits):
        t, y, yfinal = _oracle_arrays(name)
        _assert_matches_pctrl(t, y, yfinal, band, limits)

    @pytest.mark.parametrize("band", [0.02, 0.05])
    def test_noisy(self, band):
        t, y = _noisy_arrays()
        info, ref = _assert_matches_pctrl(t, y, None, band, (0.1, 0.9))
        assert np.isfinite(info.settling_time_s)

    def test_negative_step_peak_is_signed(self):
        t, y, _ = _oracle_arrays("negative_step")
        ref = _pctrl(t, y)
        info = step_info(t, y)
        assert ref["Peak"] > 0
        assert info.peak == pytest.approx(-ref["Peak"], rel=1e-12)
        assert info.peak == y.min()

    def test_band_boundary_counts_as_outside(self):
        t = np.array([0.0, 1.0, 2.0, 3.0])
        y = np.array([0.0, 1.25, 1.0, 1.0])
        ref = _pctrl(t, y, band=0.25)
        info = step_info(t, y, settling_band=0.25, interpolate=False)
        assert ref["SettlingTime"] == 2.0
        assert info.settling_time_s == 2.0

    @pytest.mark.parametrize("name", ["underdamped", "lightly_damped", "nonminimum_phase_neg"])
    def test_interpolated_times_precede_sampled_by_less_than_one_sample(self, name):
        t, y, _ = _oracle_arrays(name)
        dt = t[1] - t[0]
        ref = _pctrl(t, y)
        info = step_info(t, y)
        assert ref["SettlingTime"] - dt < info.settling_time_s <= ref["SettlingTime"]
        assert abs(info.rise_time_s - ref["RiseTime"]) < dt

    def test_initial_offset_differs(self):
        """python-control measures levels from 0; here from y_initial."""
        t, y, _ = _oracle_arrays("underdamped")
        offset = 5.0
        shifted = step_info(t, y + offset, interpolate=False)
        base = step_info(t, y, interpolate=False)
        for field in ("rise_time_s", "settling_time_s", "overshoot_pct", "peak_time_s"):
            assert getattr(shifted, field) == pytest.approx(getattr(base, field), rel=1e-9)
        assert shifted.y_initial == offset
        ref_shifted = _pctrl(t, y + offset)
        assert ref_shifted["RiseTime"] != pytest.approx(base.rise_time_s, rel=0.1)
        assert ref_shifted["Overshoot"] != pytest.approx(base.overshoot_pct, rel=0.1)
        _assert_matches_pctrl(t, y + offset, None, 0.02, (0.1, 0.9))

    def test_time_origin_differs(self):
        """python-control reports T on the absolute axis; here from t[0]."""
        t, y, _ = _oracle_arrays("underdamped")
        ref = _pctrl(t + 100.0, y)
        info = step_info(t + 100.0, y, interpolate=False)
        base = step_info(t, y, interpolate=False)
        for field in ("rise_time_s", "settling_time_s", "peak_time_s"):
            assert getattr(info, field) == pytest.approx(getattr(base, field), abs=1e-9)
        assert ref["SettlingTime"] == pytest.approx(info.settling_time_s + 100.0)
        assert ref["PeakTime"] == pytest.approx(info.peak_time_s + 100.0)
        assert ref["RiseTime"] == pytest.approx(info.rise_time_s)

    def test_zero_final_value_respected(self):
        """python-control treats yfinal=0 as not given (``if yfinal:``)."""
        t = np.linspace(0.0, 1.0, 11)
        y = 1.0 - t
        y[-1] = 0.02
        ref = _pctrl(t, y, yfinal=0.0)
        assert ref["SteadyStateValue"] == 0.02
        info = step_info(t, y, y_final=0.0)
        assert info.y_final == 0.0
        assert info.rise_time_s == pytest.approx(0.8)

    def test_python_control_signature(self):
        import inspect

        params = inspect.signature(ct.step_info).parameters
        assert params["SettlingTimeThreshold"].default == 0.02
        assert params["RiseTimeLimits"].default == (0.1, 0.9)
        assert "timepts" in params and "final_output" in params


def _ramp_overshoot_hold(t):
    return np.interp(t, [0.0, 1.0, 1.5, 2.5, 10.0], [0.0, 1.0, 1.1, 1.0, 1.0])


class TestHandCases:
    t = np.arange(0.0, 10.0 + 0.125, 0.25)

    def test_ramp_rise_overshoot_settling(self):
        y = _ramp_overshoot_hold(self.t)
        info = step_info(self.t, y)
        assert info.rise_time_s == pytest.approx(0.8, abs=1e-12)
        assert info.overshoot_pct == pytest.approx(10.0, abs=1e-9)
        assert info.undershoot_pct == 0.0
        assert info.peak == pytest.approx(1.1)
        assert info.peak_time_s == 1.5
        assert info.settling_time_s == pytest.approx(2.3, abs=1e-9)
        assert info.settling_band == 0.02
        assert isinstance(info, StepInfo)

    def test_ramp_sampled(self):
        y = _ramp_overshoot_hold(self.t)
        info = step_info(self.t, y, interpolate=False)
        assert info.rise_time_s == 0.75
        assert info.settling_time_s == 2.5

    def test_bands(self):
        y = _ramp_overshoot_hold(self.t)
        res = step_info_bands(self.t, y, bands=(0.02, 0.04))
        assert set(res) == {0.02, 0.04}
        assert res[0.02].settling_time_s == pytest.approx(2.3, abs=1e-9)
        assert res[0.04].settling_time_s == pytest.approx(2.1, abs=1e-9)
        assert res[0.04].settling_band == 0.04
        assert res[0.04].rise_time_s == res[0.02].rise_time_s
        default = step_info_bands(self.t, y)
        assert sorted(default) == [0.02, 0.05]

    def test_negative_offset_step_mirrors(self):
        y = 5.0 - 2.0 * _ramp_overshoot_hold(self.t)
        info = step_info(self.t, y)
        assert info.y_initial == 5.0
        assert info.y_final == pytest.approx(3.0)
        assert info.rise_time_s == pytest.approx(0.8, abs=1e-12)
        assert info.overshoot_pct == pytest.approx(10.0, abs=1e-9)
        assert info.settling_time_s == pytest.approx(2.3, abs=1e-9)
        assert info.peak == pytest.approx(2.8)

    def test_undershoot(self):
        y = np.interp(self.t, [0.0, 0.5, 1.5, 10.0], [0.0, -0.2, 1.0, 1.0])
        info = step_info(self.t, y)
        assert info.undershoot_pct == pytest.approx(20.0)
        assert info.overshoot_pct == 0.0

    def test_custom_limits_and_initial(self):
        y = _ramp_overshoot_hold(self.t)
        info = step_info(self.t, y, rise_limits=(0.0, 1.0))
        assert info.rise_time_s == pytest.approx(1.0, abs=1e-12)
        info = step_info(self.t, y + 1.0, y_initial=0.0, y_final=2.0, rise_limits=(0.5, 0.75))
        assert info.rise_time_s == pytest.approx(0.5, abs=1e-12)

    def test_settled_from_start(self):
        y = np.ones_like(self.t)
        info = step_info(self.t, y, y_initial=0.0)
        assert info.settling_time_s == 0.0
        assert info.rise_time_s == 0.0
        assert info.peak_time_s == 0.0


def _all_metrics_nan(info: StepInfo) -> bool:
    return all(
        math.isnan(getattr(info, f))
        for f in ("rise_time_s", "settling_time_s", "overshoot_pct",
                  "undershoot_pct", "peak", "peak_time_s")
    )


class TestUndefined:
    t = np.linspace(0.0, 5.0, 51)

    def test_never_settles(self):
        y = 1.0 - np.exp(-self.t / 5.0)
        info = step_info(self.t, y, y_final=1.0)
        assert math.isnan(info.settling_time_s)
        assert math.isnan(info.rise_time_s)
        assert np.isfinite(info.peak)
        assert info.overshoot_pct == 0.0

    def test_never_rises_to_upper_limit(self):
        y = 0.85 * (1.0 - np.exp(-self.t))
        info = step_info(self.t, y, y_final=1.0)
        assert math.isnan(info.rise_time_s)
        assert math.isnan(info.settling_time_s)

    def test_sustained_oscillation(self):
        y = 1.0 + 0.5 * np.cos(2 * np.pi * self.t)
        info = step_info(self.t, y, y_final=1.0, y_initial=0.0)
        assert math.isnan(info.settling_time_s)
        assert info.overshoot_pct == pytest.approx(50.0, rel=1e-9)

    def test_zero_step(self):
        info = step_info(self.t, np.full(self.t.size, 2.0))
        assert _all_metrics_nan(info)
        assert info.y_final == 2.0 and info.y_initial == 2.0

    def test_empty(self):
        info = step_info([], [])
        assert _all_metrics_nan(info)
        assert math.isnan(info.y_final) and math.isnan(info.y_initial)

    def test_single_sample(self):
        assert _all_metrics_nan(step_info([0.0], [1.0]))

    def test_nan_in_y(self):
        y = 1.0 - np.exp(-self.t)
        y[10] = np.nan
        assert _all_metrics_nan(step_info(self.t, y))
        y[10] = np.inf
        assert _all_metrics_nan(step_info(self.t, y))

    def test_nan_final_value(self):
        y = 1.0 - np.exp(-self.t)
        assert _all_metrics_nan(step_info(self.t, y, y_final=float("nan")))


class TestMalformed:
    @pytest.mark.parametrize(
        "t, y, match",
        [
            ([0.0, 1.0, 2.0], [0.0, 1.0], "same length"),
            ([0.0, 1.0, 1.0], [0.0, 1.0, 1.0], "strictly increasing"),
            ([0.0, 2.0, 1.0], [0.0, 1.0, 1.0], "strictly increasing"),
            ([0.0, np.nan, 1.0], [0.0, 1.0, 1.0], "finite"),
            (np.zeros((2, 3)), np.zeros((2, 3)), "1-D"),
            (np.arange(3.0), np.zeros((3, 1)), "1-D"),
            (1.0, 1.0, "1-D"),
        ],
    )
    def test_step_info_raises(self, t, y, match):
        with pytest.raises(ValueError, match=match):
            step_info(t, y)

    @pytest.mark.parametrize("limits", [(0.9, 0.1), (0.5, 0.5), (-0.1, 0.9), (0.1, 1.5)])
    def test_bad_rise_limits(self, limits):
        with pytest.raises(ValueError, match="rise_limits"):
            step_info([0.0, 1.0], [0.0, 1.0], rise_limits=limits)

    @pytest.mark.parametrize("band", [0.0, -0.02, float("nan")])
    def test_bad_band(self, band):
        with pytest.raises(ValueError, match="settling_band"):
            step_info([0.0, 1.0], [0.0, 1.0], settling_band=band)


class TestMaxAbs:
    t = np.linspace(0.0, 2.0, 21)
    y = np.where(t < 1.0, -3.0 * t, 0.1 * np.cos(5 * t))

    def test_whole_record(self):
        assert max_abs(self.y) == pytest.approx(2.7)

    def test_from_time(self):
        expected = np.max(np.abs(self.y[self.t >= 1.0]))
        assert max_abs(self.y, self.t, t_from=1.0) == expected
        assert expected <= 0.1

    def test_empty(self):
        assert math.isnan(max_abs([]))
        assert math.isnan(max_abs(self.y, self.t, t_from=5.0))

    def test_nan_propagates(self):
        assert math.isnan(max_abs([1.0, np.nan]))

    def test_errors(self):
        with pytest.raises(ValueError, match="requires t"):
            max_abs(self.y, t_from=1.0)
        with pytest.raises(ValueError, match="same length"):
            max_abs(self.y, self.t[:-1], t_from=1.0)
        with pytest.raises(ValueError, match="1-D"):
            max_abs(np.zeros((2, 2)))


FS = 1000.0
N = 10000
DF = FS / N
TONES = ((3.0, 1.0), (12.5, 0.5), (47.0, 0.2))


def _tones(freq_amp, fs=FS, n=N, noise=0.0, seed=0):
    t = np.arange(n) / fs
    x = sum(a * np.sin(2 * np.pi * f * t + 0.3 * i) for i, (f, a) in enumerate(freq_amp))
    if noise:
        x = x + np.random.default_rng(seed).normal(0.0, noise, n)
    return x


class TestPsd:
    def test_wraps_periodogram(self):
        x = _tones(TONES, noise=0.01)
        f, pxx = psd(x, FS, window="hann")
        f_ref, p_ref = signal.periodogram(x, fs=FS, window="hann")
        np.testing.assert_array_equal(f, f_ref)
        np.testing.assert_array_equal(pxx, p_ref)
        assert f[0] == 0.0 and f[-1] == FS / 2
        assert f[1] - f[0] == pytest.approx(DF)

    def test_parseval(self):
        x = _tones(TONES, noise=0.05) + 3.0
        f, pxx = psd(x, FS)
        assert np.sum(pxx) * DF == pytest.approx(np.var(x), rel=1e-10)
        assert integrate.trapezoid(pxx, f) == pytest.approx(np.var(x), rel=1e-2)

    def test_on_bin_tones(self):
        x = _tones(TONES)
        f, pxx = psd(x, FS)
        modes = find_modes(f, to_db(pxx), n=3, refine=False)
        assert [m.freq_hz for m in modes] == [3.0, 12.5, 47.0]
        for m, (_, a) in zip(modes, TONES):
            assert m.magnitude_db == pytest.approx(10 * np.log10(a**2 / 2 / DF), abs=1e-6)
        refined = find_modes(f, to_db(pxx), n=3)
        for m, (f0, _) in zip(refined, TONES):
            assert abs(m.freq_hz - f0) < 0.05 * DF

    def test_off_bin_tones_refinement_and_power(self):
        tones = ((3.03, 1.0), (12.57, 0.5), (47.21, 0.2))
        x = _tones(tones, noise=1e-3)
        f, pxx = psd(x, FS, window="hann")
        p_db = to_db(pxx)
        coarse = find_modes(f, p_db, n=3, refine=False)
        fine = find_modes(f, p_db, n=3)
        for mc, mf, (f0, a) in zip(coarse, fine, tones):
            assert abs(mc.freq_hz - f0) <= 0.5 * DF + 1e-9
            assert abs(mf.freq_hz - f0) < 0.1 * DF
            assert abs(mf.freq_hz - f0) <= abs(mc.freq_hz - f0)
            assert mf.magnitude_db >= mc.magnitude_db
            lobe = np.abs(f - f0) <= 5 * DF
            assert np.sum(pxx[lobe]) * DF == pytest.approx(a**2 / 2, rel=1e-2)

    def test_errors(self):
        with pytest.raises(ValueError, match="fs"):
            psd(np.ones(8), 0.0)
        with pytest.raises(ValueError, match="1-D"):
            psd(np.ones((2, 8)), 10.0)


class TestToDb:
    def test_values(self):
        np.testing.assert_allclose(to_db([1.0, 10.0, 100.0, 0.01]), [0.0, 10.0, 20.0, -20.0])
        assert to_db(2.0, ref=2.0) == 0.0
        assert to_db(20.0, ref=2.0) == pytest.approx(10.0)

    def test_floor(self):
        assert DB_FLOOR == 1e-30
        np.testing.assert_array_equal(to_db([0.0, -1.0, 1e-40]), [-300.0, -300.0, -300.0])
        assert to_db(0.0, ref=1e-3) == -300.0
        assert to_db(0.0, floor=1e-12) == pytest.approx(-120.0)
        assert np.all(np.isfinite(to_db(np.zeros(5))))

    def test_nan_propagates(self):
        assert np.isnan(to_db([np.nan, 1.0])[0])

    def test_errors(self):
        with pytest.raises(ValueError, match="ref"):
            to_db(1.0, ref=0.0)
        with pytest.raises(ValueError, match="floor"):
            to_db(1.0, floor=0.0)


def _bumps(f, centers_heights, width=0.3):
    p = np.full(f.shape, -60.0)
    for c, h in centers_heights:
        p = np.maximum(p, -60.0 + (h + 60.0) * np.exp(-0.5 * ((f - c) / width) ** 2))
    return p


class TestFindModes:
    f = np.arange(0.0, 50.0, 0.1)

    def test_most_prominent_sorted_by_frequency(self):
        p = _bumps(self.f, [(5.0, -10.0), (15.0, 0.0), (25.0, -40.0), (35.0, -5.0)])
        modes = find_modes(self.f, p, n=2, refine=False)
        assert [m.freq_hz for m in modes] == pytest.approx([15.0, 35.0])
        assert [m.magnitude_db for m in modes] == pytest.approx([0.0, -5.0])
        modes = find_modes(self.f, p, n=3, refine=False)
        assert [m.freq_hz for m in modes] == pytest.approx([5.0, 15.0, 35.0])

    def test_padding_and_range(self):
        p = _bumps(self.f, [(0.2, 10.0), (10.0, 0.0), (40.0, 0.0)], width=0.15)
        modes = find_modes(self.f, p, n=3, fmax=30.0)
        assert modes[0].freq_hz == pytest.approx(10.0)
        assert all(isinstance(m, Mode) for m in modes)
        assert len(modes) == 3
        assert all(math.isnan(m.freq_hz) and math.isnan(m.magnitude_db) for m in modes[1:])
        assert find_modes(self.f, p, n=0) == []
        assert find_modes([], [], n=2)[0] == find_modes([], [], n=2)[1]
        assert all(math.isnan(m.freq_hz) for m in find_modes([], [], n=2))

    def test_min_prominence(self):
        p = _bumps(self.f, [(10.0, 0.0), (20.0, -57.0)])
        modes = find_modes(self.f, p, n=2, min_prominence_db=10.0)
        assert modes[0].freq_hz == pytest.approx(10.0)
        assert math.isnan(modes[1].freq_hz)

    def test_parabolic_refinement_exact_on_parabola(self):
        f0, level = 10.03, -3.0
        p = level - 40.0 * (self.f - f0) ** 2
        p = np.maximum(p, -100.0)
        (m,) = find_modes(self.f, p, n=1)
        assert m.freq_hz == pytest.approx(f0, abs=1e-9)
        assert m.magnitude_db == pytest.approx(level, abs=1e-9)
        (m_raw,) = find_modes(self.f, p, n=1, refine=False)
        assert m_raw.freq_hz == pytest.approx(10.0)
        assert m_raw.magnitude_db < level

    def test_ref_freqs_compare_runs(self):
        f, p_ref = psd(_tones(TONES, noise=1e-3), FS, window="hann")
        ref_modes = find_modes(f, to_db(p_ref), n=3)
        damped = ((3.1, 1.0), (12.4, 0.05), (47.0, 0.2))
        _, p_run = psd(_tones(damped, noise=1e-3, seed=1), FS, window="hann")
        run_modes = find_modes(
            f, to_db(p_run), ref_freqs=[m.freq_hz for m in ref_modes], window_hz=0.5
        )
        assert len(run_modes) == 3
        for m, (f0, _) in zip(run_modes, damped):
            assert abs(m.freq_hz - f0) < DF
        drop = [r.magnitude_db - m.magnitude_db for r, m in zip(ref_modes, run_modes)]
        assert drop[1] == pytest.approx(20.0, abs=0.5)
        assert drop[0] == pytest.approx(0.0, abs=0.5)
        assert drop[2] == pytest.approx(0.0, abs=0.5)

    def test_ref_freqs_nan_and_out_of_range(self):
        p = _bumps(self.f, [(10.0, 0.0)])
        modes = find_modes(self.f, p, n=5, ref_freqs=[10.2, float("nan"), 80.0])
        assert len(modes) == 3
        assert modes[0].freq_hz == pytest.approx(10.0, abs=1e-6)
        assert all(math.isnan(m.freq_hz) and math.isnan(m.magnitude_db) for m in modes[1:])

    def test_ref_freqs_window_limits_search(self):
        p = _bumps(self.f, [(10.0, 0.0), (12.0, 5.0)])
        (m,) = find_modes(self.f, p, ref_freqs=[10.0], window_hz=0.5)
        assert m.freq_hz == pytest.approx(10.0, abs=1e-6)
        (m,) = find_modes(self.f, p, ref_freqs=[10.0], window_hz=3.0)
        assert m.freq_hz == pytest.approx(12.0, abs=1e-6)

    def test_errors(self):
        with pytest.raises(ValueError, match="same length"):
            find_modes(self.f, self.f[:-1])
        with pytest.raises(ValueError, match="increasing"):
            find_modes(self.f[::-1], self.f)
        with pytest.raises(ValueError, match="n must"):
            find_modes(self.f, self.f, n=-1)
        with pytest.raises(ValueError, match="window_hz"):
            find_modes(self.f, self.f, ref_freqs=[1.0], window_hz=0.0)


def test_frozen_dataclasses():
    info = step_info([0.0, 1.0], [0.0, 1.0])
    with pytest.raises(AttributeError):
        info.rise_time_s = 1.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        Mode(1.0, 2.0).freq_hz = 3.0  # type: ignore[misc]


def test_step_info_is_fast():
    t = np.linspace(0.0, 100.0, 200001)
    y = 1.0 - np.exp(-t) * np.cos(3 * t)
    start = time.perf_counter()
    step_info_bands(t, y)
    assert time.perf_counter() - start < 0.5
