import math

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from fjm_plant_sim.model import PROFILES, Plant, PlantParams, Sensor, SensorModel, discretise, profile


def test_matrices_match_eq2_hand_values():
    p = PlantParams()
    A, B, C = p.matrices()
    damp = (0.69 * 0.9 * 0.00767 * 0.00767 * 2.8**2 + 0.004 * 2.6) / (0.0026 * 2.6)
    b = 0.69 * 0.9 * 0.00767 * 2.8 / (0.0026 * 2.6)
    assert A[2, 1] == pytest.approx(1.2485 / 0.0026)
    assert A[3, 1] == pytest.approx(-1.2485 * (0.0026 + 0.0035) / (0.0026 * 0.0035))
    assert A[2, 2] == pytest.approx(-damp)
    assert A[3, 2] == pytest.approx(damp)
    assert B[2] == pytest.approx(b) and B[3] == pytest.approx(-b)
    assert C.tolist() == [[1.0, 0.0, 0.0, 0.0]]
    assert damp == pytest.approx(1.5808, abs=1e-4)
    assert b == pytest.approx(1.9728, abs=1e-4)


def test_paper_mode_is_lightly_damped_near_4_6_hz():
    wn, zeta = PlantParams().deflection_mode()
    assert wn / (2 * math.pi) == pytest.approx(4.6026, abs=1e-3)
    assert zeta == pytest.approx(0.01567, abs=1e-4)


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_eigenvalues_agree_with_python_control(name):
    A, B, C = PROFILES[name].params.matrices()
    sys = control.ss(A, B.reshape(4, 1), C, [[0.0]])
    ours = np.sort_complex(np.linalg.eigvals(A))
    theirs = np.sort_complex(np.asarray(control.poles(sys)))
    np.testing.assert_allclose(ours, theirs, atol=1e-9)


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_step_response_agrees_with_python_control(name):
    prof = PROFILES[name]
    dt = 1e-3
    plant = Plant(prof, dt, voltage_limit=1e9)
    A, B, C = prof.params.matrices()
    sys = control.ss(A, B.reshape(4, 1), np.eye(4), np.zeros((4, 1)))
    t = np.arange(0, 2.0 + dt / 2, dt)
    resp = control.step_response(sys, T=t)
    ref = np.asarray(resp.outputs)[:, 0, :].T
    x = (0.0, 0.0, 0.0, 0.0)
    ours = [x]
    for _ in t[1:]:
        x = plant.step(x, 1.0)
        ours.append(x)
    np.testing.assert_allclose(np.array(ours), ref, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("dt", [1e-4, 1e-3, 2e-3, 0.01])
def test_discretisation_agrees_with_scipy_cont2discrete(dt):
    A, B, C = PlantParams().matrices()
    Ad, Bd = discretise(A, B, dt)
    ref = cont2discrete((A, B.reshape(4, 1), C, np.zeros((1, 1))), dt, method="zoh")
    np.testing.assert_allclose(Ad, ref[0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Bd, ref[1][:, 0], rtol=1e-10, atol=1e-14)


def test_step_is_linear_and_matches_matrices():
    plant = Plant("paper", 1e-3)
    x = (0.1, -0.02, 0.5, 1.0)
    got = np.array(plant.step(x, 3.0))
    np.testing.assert_allclose(got, plant.Ad @ np.array(x) + plant.Bd * 3.0, rtol=1e-13, atol=1e-15)


def test_srv02_clamps_to_10_volts_and_non_finite_applies_zero():
    plant = Plant("srv02", 1e-3)
    assert plant.voltage_limit == 10.0
    plant.step((0, 0, 0, 0), 25.0)
    assert plant.last_applied == 10.0
    plant.step((0, 0, 0, 0), -1e9)
    assert plant.last_applied == -10.0
    for bad in (math.nan, math.inf, -math.inf):
        plant.step((0, 0, 0, 0), bad)
        assert plant.last_applied == 0.0


def test_paper_profile_has_no_saturation_unless_asked():
    assert Plant("paper").saturate(900.0) == 900.0
    assert Plant("paper", voltage_limit=5.0).saturate(-9.0) == -5.0


def test_srv02_parameters():
    p = profile("srv02").params
    assert p.Kg == 70.0 and p.Beq == 0.015
    assert profile("srv02").sensor.counts_per_rev == 4096


@pytest.mark.parametrize("kw", [dict(Rm=0.0), dict(Kg=-1.0), dict(eta_g=1.5), dict(Jeq=float("nan"))])
def test_bad_parameters_are_refused_with_their_name(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        PlantParams(**kw)


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_dt(dt):
    with pytest.raises(ValueError, match="dt"):
        Plant("paper", dt)


def test_unknown_profile_lists_known():
    with pytest.raises(ValueError, match="paper, srv02"):
        profile("nope")


def test_sensor_quantises_to_encoder_counts():
    s = Sensor(SensorModel(counts_per_rev=4096))
    q = 2 * math.pi / 4096
    th, al, thd, ald = s((0.30001, -0.0004, 1.5, -2.0))
    assert th == pytest.approx(round(0.30001 / q) * q)
    assert al == pytest.approx(round(-0.0004 / q) * q)
    assert (thd, ald) == (1.5, -2.0)


def test_sensor_noise_is_seeded_and_has_the_stated_std():
    m = SensorModel(angle_noise_std=0.01, seed=7)
    s1, s2 = Sensor(m), Sensor(m)
    x1 = np.array([s1((0.0, 0.0, 0.0, 0.0)) for _ in range(4000)])
    x2 = np.array([s2((0.0, 0.0, 0.0, 0.0)) for _ in range(4000)])
    np.testing.assert_array_equal(x1, x2)
    assert x1[:, 0].std() == pytest.approx(0.01, rel=0.05)
    assert np.all(x1[:, 2] == 0.0)


def test_exact_sensor_flag():
    assert Sensor(SensorModel()).exact
    assert not Sensor(SensorModel(counts_per_rev=4096)).exact
