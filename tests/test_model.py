"""Plant model: hand-derived matrices (eq. (3)), printed matrices (Sec. V), extended system (7)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from twin.config import PlantParams
from twin.plant.engines.reference import ReferenceEngine
from twin.plant.model import (
    extended_system,
    make_plant,
    saturate,
    state_derivative,
    step_matrices,
)

# Hand values from Table 1 (typed here, not computed by the code under test):
# K/F = 1.15/0.023 = 50, H/F = 0.047/0.023 = 2.0434783, K/J = 1.15/0.0226 = 50.884956,
# lp·ψ/J = 0.486/0.0226 = 21.504425, lp·ψ/L = 0.486/2.5e-4 = 1944, R/L = 0.6/2.5e-4 = 2400,
# 1/L = 4000, 1/F = 43.478261.
TABLE1_A = np.array([
    [0, 1, 0, 0, 0],
    [-50.0, -2.0434783, 50.0, 0, 0],
    [0, 0, 0, 1, 0],
    [50.884956, 0, -50.884956, 0, 21.504425],
    [0, 0, 0, -1944.0, -2400.0],
])
PRINTED_A = np.array([
    [0, 1, 0, 0, 0],
    [50, -0.047, -50, 0, 0],
    [0, 0, 0, 1, 0],
    [150, 0, -150, 0, 21.504],
    [0, 0, 0, -0.486, -2400],
])


def test_table1_matrices_match_hand_derivation():
    plant = make_plant(PlantParams.table1())
    # 1e-6 relative: the hand values are typed to 8 significant digits
    np.testing.assert_allclose(plant.A, TABLE1_A, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(plant.B, [0, 0, 0, 0, 4000.0])
    np.testing.assert_allclose(plant.C, [0, 43.478261, 0, 0, 0], rtol=1e-7)
    np.testing.assert_array_equal(plant.D, [1, 0, 0, 0, 0])


def test_table1_eigenvalues_satisfy_the_characteristic_polynomial():
    """det(sI - A) = s·(s^4 + ...) with the s-coefficient K(H R + kt²)/(F J L) (by hand).

    From F s² q + H s q + K(q - q_m) = 0, J s² q_m + K(q_m - q) = kt i, L s i + R i + kt s q_m = v:
    det P(s) = (Fs²+Hs+K)[(Js²+K)(Ls+R) + kt² s] - K²(Ls+R), whose constant term vanishes
    (rigid rotation) and whose s term is K(H R + kt²).
    """
    p = PlantParams.table1()
    eig = np.linalg.eigvals(make_plant(p).A)
    assert np.min(np.abs(eig)) < 1e-9  # the rigid-rotation eigenvalue 0
    nonzero = eig[np.argsort(np.abs(eig))[1:]]
    K, F, H, J = p.spring_stiffness, p.link_inertia, p.link_friction, p.rotor_inertia
    kt, R, L = 6 * 0.081, p.resistance, p.inductance
    assert np.prod(nonzero).real == pytest.approx(K * (H * R + kt**2) / (F * J * L), rel=1e-9)
    assert np.sum(eig).real == pytest.approx(-(H / F + R / L), rel=1e-12)
    assert np.all(nonzero.real < 0)  # the table1 plant is stable apart from rotation


def test_rigid_rotation_is_an_equilibrium_of_every_variant():
    for variant in ("paper", "table1", "consistent"):
        plant = make_plant(PlantParams.for_variant(variant))
        np.testing.assert_allclose(plant.A @ [1, 0, 1, 0, 0], 0, atol=1e-12)


def test_paper_plant_reproduces_printed_matrices_digit_for_digit():
    plant = make_plant(PlantParams.paper())
    np.testing.assert_array_equal(plant.A, PRINTED_A)
    np.testing.assert_array_equal(plant.B, [0, 0, 0, 0, 40])
    np.testing.assert_array_equal(plant.C, [0, 1, 0, 0, 0])
    assert not plant.physical
    assert plant.gravity_torque == pytest.approx(19.39 * 9.8 * 1.56)
    assert make_plant(PlantParams.paper(gravity=False)).gravity_torque == 0.0


def test_saturation_clips_to_a_configurable_limit():
    assert saturate(2.6) == 1.0
    assert saturate(-9.7) == -1.0
    assert saturate(0.3) == 0.3
    assert saturate(2.6, 2.0) == 2.0
    assert saturate(-1.5, 2.0) == -1.5


def test_extended_system_structure():
    plant = make_plant(PlantParams())
    ext = extended_system(plant)
    np.testing.assert_array_equal(ext.A[:5, :5], plant.A)
    np.testing.assert_array_equal(ext.A[5], [1, 0, 0, 0, 0, 0])  # d/dt ∫e = x1 - y_d
    np.testing.assert_array_equal(ext.A[:, 5], 0)
    np.testing.assert_array_equal(ext.Cbar, [0, 0, 0, 0, 0, -1])
    assert ext.B[4] == plant.B[4]
    assert ext.B[5] == 0


def test_step_matrices_are_the_exact_zoh_discretisation():
    plant = make_plant(PlantParams())
    m = step_matrices(plant, 1e-3)
    np.testing.assert_allclose(m.Phi, expm(plant.A * 1e-3), rtol=1e-12, atol=1e-14)
    # Γ_B v: response of the gravity-free plant to a held v from x = 0, integrated tightly
    sol = solve_ivp(lambda t, x: plant.A @ x + plant.B * 0.7, (0, 1e-3), np.zeros(5),
                    method="Radau", rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(m.Gamma_B * 0.7, sol.y[:, -1], rtol=1e-7, atol=1e-13)


def test_reference_engine_matches_tight_ode_solution_with_gravity():
    """Second order in dt: halving dt cuts the error ~4x; at 1e-4 s it is below 1e-7 rad."""
    plant = make_plant(PlantParams())
    x0 = [2.0, -2.0, -3.0, 0.0, 0.0]
    v = 0.6
    sol = solve_ivp(lambda t, x: state_derivative(plant, x, v), (0, 1.0), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12)
    exact = sol.y[:, -1]
    errors = []
    for dt in (2e-4, 1e-4):
        eng = ReferenceEngine(plant, dt)
        eng.reset(x0)
        for _ in range(round(1.0 / dt)):
            eng.step(v)
        errors.append(abs(eng.state()[0] - exact[0]))
    assert errors[1] < 1e-7
    assert 3.0 < errors[0] / errors[1] < 5.0  # second order
