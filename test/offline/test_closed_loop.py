import math

import numpy as np
import pytest

from fjm_control.core.calibrated import NC_FLC_CALIBRATED, SHAPER_CALIBRATED
from fjm_control.core.controllers import NC_FLC_LITERAL, NCFLC, PDFLC
from fjm_control.core.params import replace
from fjm_control.core.shapers import ShaperConfig, design
from fjm_control.core.schemes import PAPER as SCHEMES
from fjm_control.offline.closed_loop import simulate
from fjm_plant_sim.model import Plant, profile

NC = replace(NC_FLC_LITERAL, alpha_range=0.3, alpha_rate_range=3.0, voltage_range=100.0)


def test_unknown_scheme_and_bad_arguments():
    with pytest.raises(ValueError, match="pd_flc, pd_flc_flc, pd_flc_is"):
        simulate("lqr")
    with pytest.raises(ValueError, match="duration"):
        simulate("pd_flc", duration=0.0)
    with pytest.raises(ValueError, match="delay"):
        simulate("pd_flc", delay=-1)
    with pytest.raises(ValueError, match="nc_lag"):
        simulate("pd_flc_flc", nc_lag=1.0)


def test_pd_flc_reaches_the_50_degree_step():
    run = simulate("pd_flc", duration=5.0)
    assert len(run.t) == 5001 and run.t[-1] == pytest.approx(5.0)
    assert math.degrees(run.theta[-1]) == pytest.approx(50.0, abs=0.05)
    assert abs(math.degrees(run.alpha[-1])) < 0.05
    assert np.all(np.isfinite(run.x))


def test_loop_is_the_same_core_objects_stepped_by_hand():
    dt = 1e-3
    run = simulate("pd_flc_flc", duration=0.3, nc=NC)
    plant, pd, nc = Plant("paper", dt), PDFLC(), NCFLC(NC)
    x = (0.0, 0.0, 0.0, 0.0)
    r = math.radians(50)
    for k in range(len(run.t)):
        np.testing.assert_array_equal(run.x[k], x)
        u = pd(r, x[0], dt, x[2]) + nc(x[1], dt, x[3])
        assert run.u_applied[k] == u
        x = plant.step(x, u)


def test_pd_flc_flc_sums_the_two_voltages():
    run = simulate("pd_flc_flc", duration=1.0, nc=NC)
    np.testing.assert_allclose(run.u_applied, run.u_pd + run.u_nc, rtol=0, atol=1e-12)
    assert np.abs(run.u_nc).max() > 1.0


def test_pd_flc_has_no_nc_voltage_and_unshaped_reference():
    run = simulate("pd_flc", duration=0.5)
    assert np.all(run.u_nc == 0.0)
    np.testing.assert_array_equal(run.reference, run.shaped_reference)


def test_one_sample_delay_shifts_the_applied_command():
    run = simulate("pd_flc", duration=0.5, delay=1)
    assert run.u_applied[0] == 0.0
    assert run.x[1].tolist() == [0.0, 0.0, 0.0, 0.0]
    plant = Plant("paper")
    x = tuple(run.x[5])
    np.testing.assert_allclose(run.u_applied[1:], run.u_pd[:-1], rtol=0, atol=0)
    np.testing.assert_allclose(plant.step(x, run.u_applied[5]), run.x[6], rtol=1e-15, atol=0)


def test_an_nc_lag_holds_the_nc_term_by_itself_as_the_mixer_primary_policy_does():
    """At sample k the nc-FLC term applied is the one computed on sample k - lag (0 V before),
    by the same controller state: the lagged loop is the plain loop with that term held."""
    dt, lag = 1e-3, 2
    run = simulate("pd_flc_flc", duration=0.3, nc=NC, nc_lag=lag)
    plant, pd, nc = Plant("paper", dt), PDFLC(), NCFLC(NC)
    x, computed = (0.0, 0.0, 0.0, 0.0), []
    r = math.radians(50)
    for k in range(len(run.t)):
        np.testing.assert_array_equal(run.x[k], x)
        computed.append(nc(x[1], dt, x[3]))
        held = computed[k - lag] if k >= lag else 0.0
        assert run.u_nc[k] == held
        u = pd(r, x[0], dt, x[2]) + held
        assert run.u_applied[k] == u
        x = plant.step(x, u)
    assert np.abs(run.u_nc).max() > 1.0
    np.testing.assert_array_equal(simulate("pd_flc", duration=0.3, nc_lag=lag).x,
                                  simulate("pd_flc", duration=0.3).x)


def test_is_scheme_shapes_the_step_with_zvdd():
    wn, zeta = 2 * math.pi * 2.5, 0.05
    run = simulate("pd_flc_is", duration=1.0, shaper=ShaperConfig("zvdd", wn, zeta))
    A, T = design("zvdd", wn, zeta)
    r = math.radians(50)
    assert run.shaped_reference[0] == pytest.approx(A[0] * r)
    assert run.shaped_reference[-1] == pytest.approx(r)
    k2 = int(math.ceil(T[1] / 1e-3)) + 1
    assert run.shaped_reference[k2] == pytest.approx((A[0] + A[1]) * r, rel=1e-9)
    assert np.all(np.diff(run.shaped_reference) >= -1e-15)


def test_defaults_are_the_calibrated_configurations_the_nodes_run():
    for scheme, kw in (("pd_flc_is", dict(shaper=SHAPER_CALIBRATED)),
                       ("pd_flc_flc", dict(nc=NC_FLC_CALIBRATED))):
        default, explicit = simulate(scheme, duration=0.5), simulate(scheme, duration=0.5, **kw)
        np.testing.assert_array_equal(default.x, explicit.x)


def test_open_loop_mode_design_is_a_shaper_config():
    wn, zeta = profile("paper").params.deflection_mode()
    run = simulate("pd_flc_is", duration=0.5, shaper=ShaperConfig("zvdd", wn, zeta))
    A, _ = design("zvdd", wn, zeta)
    assert run.shaped_reference[0] == pytest.approx(A[0] * math.radians(50))


def test_srv02_profile_saturates_at_10_volts():
    run = simulate("pd_flc", prof="srv02", duration=0.5)
    assert np.abs(run.u_applied).max() == pytest.approx(10.0)
    assert np.abs(run.u_pd).max() > 10.0


@pytest.mark.parametrize("scheme", SCHEMES)
def test_every_scheme_stays_finite(scheme):
    run = simulate(scheme, duration=2.0, nc=NC)
    assert np.all(np.isfinite(run.x)) and np.all(np.isfinite(run.u_applied))
