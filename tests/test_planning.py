"""Minimum-time bound and planned reference (twin.control.planning)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from twin.config import PlantParams
from twin.control.planning import (
    SCP_TOLERANCE,
    check_reference,
    min_time,
    min_time_discrete,
    plan_reference,
    rest_state,
)
from twin.errors import ParameterError, PlanningError
from twin.plant.model import StepMatrices, make_plant

X0 = [2.0, -2.0, -3.0, 0.0, 0.0]  # Sec. V, AH case
Y_D = 25.0
#: Coarse planning step of the fast tests (the bound changes by hundredths of a second
#: between 10 ms and 50 ms, see test_default_bound_without_gravity). [s]
DT = 0.05
#: Minimum time of the default move without gravity measured independently (15.3 s at
#: 10 ms and 20 ms ZOH, another cvxpy formulation). [s]
INDEPENDENT_BOUND = 15.3


@pytest.fixture(scope="module")
def plant():
    return make_plant(PlantParams())


@pytest.fixture(scope="module")
def bound_flat(plant):
    return min_time(plant, X0, Y_D, v_max=1.0, x2_max=30.0, dt=DT, gravity=False)


@pytest.fixture(scope="module")
def bound_gravity(plant):
    return min_time(plant, X0, Y_D, v_max=1.0, x2_max=30.0, dt=DT)


def _double_integrator(dt: float) -> StepMatrices:
    """Exact ZOH of q̈ = u: x+ = [[1, dt], [0, 1]] x + [dt²/2, dt] u."""
    return StepMatrices(dt=dt, Phi=np.array([[1.0, dt], [0.0, 1.0]]),
                        Gamma_B=np.array([0.5 * dt * dt, dt]), Gamma_C=np.zeros(2))


@pytest.mark.parametrize("distance", [0.7, 2.0, 5.0])
def test_double_integrator_min_time_is_bang_bang_time_to_discretisation_error(distance):
    # Rest to rest over d with |u| <= 1 takes T = 2 sqrt(d) (bang-bang, switch at T/2).
    # With u held over steps of dt, N steps reach at most (N dt)²/4 for even N (+1 for N/2
    # steps, -1 after) and ((N dt)² - dt²)/4 for odd N (a zero step at the middle), and
    # never more than the continuous (N dt)²/4. So the discrete minimum satisfies
    #     T <= N dt < sqrt(T² + dt²) + dt,
    # the tolerance asserted (for these d no grid point is within solver tolerance of the
    # boundary: d_max(N) - d >= 2e-3 at the answers, far above Clarabel's 1e-8).
    dt = 0.01
    T = 2.0 * math.sqrt(distance)
    n, sol, solves = min_time_discrete(
        _double_integrator(dt), [0.0, 0.0], [distance, 0.0], v_max=1.0,
        state_limit=[math.inf, math.inf], scale=[distance, math.sqrt(distance)],
        guess_steps=50)
    assert T <= n * dt < math.sqrt(T * T + dt * dt) + dt
    assert sol.feasible
    assert any(s.status == "infeasible" for s in solves)
    u = sol.voltage
    assert np.max(np.abs(u)) <= 1.0 + 1e-7  # solver feasibility tolerance on |u| <= 1
    # bang-bang: accelerate, then brake (one sign change, ignoring the middle zero step)
    signs = np.sign(u[np.abs(u) > 1e-3])
    assert np.count_nonzero(np.diff(signs)) == 1
    assert signs[0] > 0


def test_rest_state_balances_gravity(plant):
    x_f, v_f = rest_state(plant, Y_D)
    xdot = plant.A @ x_f + plant.B * v_f + plant.C * plant.h(Y_D)
    # 1e-12 of the largest term (K·x3 / F ~ 1e3): a linear solve's round-off
    assert np.max(np.abs(xdot)) < 1e-9
    p = plant.params
    assert v_f == pytest.approx(p.resistance * p.gravity_torque * math.sin(Y_D)
                                / p.torque_constant, rel=1e-12)


def test_default_bound_without_gravity(plant, bound_flat):
    b = bound_flat
    assert not b.gravity
    assert b.iterations == 0
    # the 50 ms grid is a sub-grid of 10 ms: it cannot be faster; it may be slower by a
    # step or two of 50 ms (the bound at 10 ms and 20 ms is 15.31-15.32 s)
    assert INDEPENDENT_BOUND - 0.05 <= b.time <= INDEPENDENT_BOUND + 2 * DT
    assert b.states.shape == (b.n_steps + 1, 5)
    assert b.voltage.shape == (b.n_steps,)
    assert np.max(np.abs(b.voltage)) <= 1.0 + 1e-7  # solver feasibility tolerance
    assert np.max(np.abs(b.states[:, 1])) <= 30.0 + 1e-6
    np.testing.assert_allclose(b.states[0], X0, atol=1e-7)
    assert b.statuses[-1] in ("optimal", "infeasible")
    assert set(b.statuses) <= {"optimal", "infeasible"}
    # without gravity the ZOH model is exact: the reference engine (linear part exact)
    # reproduces the plan to the solver's equality tolerance (1e-8 of the 25 rad scale)
    assert b.verification_error < 1e-6
    assert b.verification_path_error < 1e-6


def test_bound_halves_grid_consistently(plant, bound_flat):
    # feasible on the 50 ms grid implies feasible on its 25 ms refinement
    fine = min_time(plant, X0, Y_D, v_max=1.0, x2_max=30.0, dt=DT / 2, gravity=False,
                    verify=False)
    assert fine.time <= bound_flat.time + 1e-12
    assert fine.time >= INDEPENDENT_BOUND - 0.05


def test_default_bound_with_gravity_converges_and_verifies(plant, bound_flat, bound_gravity):
    b = bound_gravity
    assert b.gravity
    assert b.iterations >= 2  # at least one re-linearisation and the confirming solve
    assert b.scp_change < SCP_TOLERANCE
    # lifting the link against M g l costs time at 1 V (measured 17.45 s at 10 ms)
    assert b.time > bound_flat.time + 1.0
    assert np.max(np.abs(b.voltage)) <= 1.0 + 1e-7  # solver feasibility tolerance
    np.testing.assert_allclose(b.states[-1], b.x_final, atol=1e-6)
    # the trapezoid gravity term is second order in dt: measured 1.8e-4 rad at 10 ms and
    # 7.3e-4 rad at 20 ms (ratio 4), so ~4.5e-3 rad at 50 ms; 4x that as the bound
    assert b.verification_error < 0.02


def _assert_satisfies_own_constraints(ref):
    n = round(ref.horizon / ref.control_period) + 1
    assert ref.r.shape == ref.r_dot.shape == ref.voltage.shape == (n,)
    assert ref.states.shape == (n, 5)
    check = check_reference(ref)
    # limits: 1e-7 V and rad/s, the solver's feasibility tolerance on the scaled limits
    # (|w| <= 1); terminal: the equality x_N = x_f to 1e-8 of the scales (25 rad);
    # dynamics: the central difference of ṙ is second order, T² r⁗/6 ~ 1e-5 of max r̈ at
    # T = 1 ms (r⁗ ~ 1e5 rad/s⁴ from the initial spring deflection)
    assert check.ok(limit_tol=1e-7, terminal_tol=1e-6, dynamics_tol=1e-3), check
    assert np.max(np.abs(ref.voltage)) <= ref.v_limit + 1e-7
    assert ref.r[0] == pytest.approx(X0[0])
    assert ref.r[-1] == pytest.approx(Y_D, abs=1e-6)
    assert ref.horizon >= ref.horizon_factor * ref.bound.time - 1e-9


def test_planned_reference_satisfies_its_constraints_at_every_sample():
    flat = make_plant(PlantParams(gravity=False))
    ref = plan_reference(flat, X0, Y_D, v_max=1.0, x2_max=30.0, dt=DT, control_period=1e-3,
                         voltage_margin=0.8, velocity_margin=0.8, horizon_factor=1.25)
    assert ref.v_limit == pytest.approx(0.8)
    assert ref.iterations == 0
    _assert_satisfies_own_constraints(ref)


def test_planned_reference_with_gravity_satisfies_its_constraints(plant, bound_gravity):
    ref = plan_reference(plant, X0, Y_D, v_max=1.0, x2_max=30.0, dt=DT, control_period=1e-3,
                         voltage_margin=0.9, velocity_margin=1.0, horizon_factor=1.2,
                         bound=bound_gravity)
    assert ref.iterations >= 1
    assert ref.bound is bound_gravity
    _assert_satisfies_own_constraints(ref)


def test_margins_without_room_are_one_clear_error(plant, bound_flat):
    flat = make_plant(PlantParams(gravity=False))
    with pytest.raises(PlanningError, match=r"horizon_factor must leave room for the margins "
                                            r"\(voltage_margin 0\.8, velocity_margin 1\) "
                                            r"over the bound 15\.\d+ s; got 1"):
        plan_reference(flat, X0, Y_D, v_max=1.0, x2_max=30.0, dt=DT, control_period=1e-2,
                       voltage_margin=0.8, velocity_margin=1.0, horizon_factor=1.0,
                       bound=bound_flat)


def test_reference_check_detects_a_violation(bound_flat):
    flat = make_plant(PlantParams(gravity=False))
    ref = plan_reference(flat, X0, Y_D, v_max=1.0, x2_max=30.0, dt=DT, control_period=1e-2,
                         bound=bound_flat)
    louder = dataclasses.replace(ref, voltage=ref.voltage * 1.1)
    check = check_reference(louder)
    assert check.voltage_excess > 0.01
    assert not check.ok(limit_tol=1e-7, terminal_tol=1e-6, dynamics_tol=1e-4)


def test_too_small_voltage_to_hold_gravity_is_one_clear_error(plant):
    y_d = math.pi / 2 + 8 * math.pi  # sin = 1: the largest holding voltage, 0.50 V
    with pytest.raises(ParameterError, match=r"v_max must be >= the voltage that holds the "
                                             r"link at y_d = 26\.7035 rad against gravity, "
                                             r"0\.5025 V; got 0\.4 \[V\]"):
        min_time(plant, X0, y_d, v_max=0.4, x2_max=30.0, dt=DT)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"v_max": 0.0}, r"v_max must be positive and finite; got 0\.0 \[V\]"),
    ({"x2_max": -1.0}, r"x2_max must be positive and finite; got -1\.0 \[rad/s\]"),
    ({"dt": math.nan}, r"dt must be positive and finite; got nan \[s\]"),
    ({"x2_max": 1.0}, r"x0\[1\] must satisfy \|x0\[1\]\| <= x2_max = 1; got -2 \[rad/s\]"),
    ({"dt": 0.01234}, r"dt must be an integer multiple of verify_dt = 0\.0001; got 0\.01234"),
])
def test_bad_requests_raise_parameter_error(plant, kwargs, match):
    args = {"v_max": 1.0, "x2_max": 30.0, "dt": DT, **kwargs}
    with pytest.raises(ParameterError, match=match):
        min_time(plant, X0, Y_D, **args)
