"""Observer (9) + adaptive law (17): blindness of the printed L, exact error dynamics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import lqr_observer_gains, with_sim

from twin.config import ObserverParams, PlantParams, load_scenario
from twin.control.gains import paper_gains
from twin.plant.disturbance import activation
from twin.plant.model import extended_system, make_plant, saturate
from twin.sim.simulate import simulate


@pytest.mark.parametrize("variant", ["paper", "table1", "consistent"])
@pytest.mark.parametrize("case", ["ah", "itw", "wn"])
def test_printed_L_is_blind_LB_is_zero(variant, case):
    """errata E12: the printed L has a zero 5th column, so L·B* = 0 on every plant."""
    ext = extended_system(make_plant(PlantParams.for_variant(variant)))
    LB = paper_gains(case).L_matrix @ ext.B
    assert np.all(LB == 0.0)
    # negative control: a gain with a 5th-column entry is not blind
    L = paper_gains(case).L_matrix.copy()
    L[0, 4] = 1e-3
    assert np.any(L @ ext.B != 0.0)


def test_printed_gains_never_estimate_the_disturbance(short_scenario):
    s = dataclasses.replace(short_scenario, controller=dataclasses.replace(
        short_scenario.controller, gains="paper"))
    traj = simulate(s)
    # In continuous time ε̂(0) = 0, ℵ̂(0) = 0 and L B* = 0 give σ̂2 ≡ 0. The sampled observer
    # only leaks the O(T³) trapezoid error of its L A* χ̄ term (~1e-9 V here).
    assert np.max(np.abs(traj.sigma_hat)) < 1e-6
    assert np.max(np.abs(traj.sigma)) > 1.0  # while the disturbance is large


def _rk4_observer(eps_hat, aleph, w, v, Fo, LB, M1, sign, zeta, P2, act, h, substeps):
    """Continuous ε̂' = Fo ε̂ + LB (w - v) + sign ℵ̂Ψ(ε̂), ℵ̂' = ζ P2 ε̂ Ψ^T - |ε̂| ℵ̂ (17)."""
    n = eps_hat.size

    def f(y):
        e, a = y[:n], y[n:].reshape(n, n)
        psi = activation(act, e)
        de = Fo @ e + LB * (w - v) + sign * a @ psi
        da = zeta * np.outer(P2 @ e, psi) - np.linalg.norm(e) * a
        return np.concatenate([de, da.ravel()])

    y = np.concatenate([eps_hat, aleph.ravel()])
    hs = h / substeps
    for _ in range(substeps):
        k1 = f(y)
        k2 = f(y + hs / 2 * k1)
        k3 = f(y + hs / 2 * k2)
        k4 = f(y + hs * k3)
        y = y + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y[:n], y[n:].reshape(n, n)


# x0: the paper's (far from y_d: saturated, the printed observer winds up), or 5 rad short of
# y_d, where the aware observer's predicted input sat(u + σ̂2) is clipped ~90 % of the time.
@pytest.mark.parametrize(("variant", "sign", "x0", "duration"), [
    ("printed", "printed", (2.0, -2.0, -3.0, 0.0, 0.0), 0.5),
    ("saturation-aware", "printed", (20.0, 0.0, 20.0, 0.0, 0.0), 1.5),
    ("saturation-aware", "consistent", (20.0, 0.0, 20.0, 0.0, 0.0), 1.5)])
def test_eq13_error_dynamics_match_simulation(variant, sign, x0, duration):
    """The sampled observer follows the exact reading of (9)/(13) (errata E12) along the plant.

    ε - ε̂ from the simulation is compared with ε minus the solution of the continuous
    ε̂' = (M1 + L B* M2) ε̂ + L B* (w - v) ± ℵ̂ Ψ(ε̂) and (17), driven by the recorded w, v.
    """
    base = load_scenario("paper-ah")
    obs = ObserverParams(variant=variant, aleph_sign=sign, adaptation_rate=2.0,
                         adaptation_weight="identity")
    s = with_sim(dataclasses.replace(base, controller=dataclasses.replace(
        base.controller, observer=obs)), duration=duration, record_period=1e-4, x0=x0)
    gains = lqr_observer_gains(s.plant, s.disturbance)
    traj = simulate(s, gains=gains)
    ext = extended_system(make_plant(s.plant))
    model = gains.design_model
    M1, M2 = np.asarray(model.M1), np.asarray(model.M2)
    LB = gains.L_matrix @ ext.B
    Fo = M1 + np.outer(LB, M2)
    limit = s.plant.voltage_limit
    e_hat, aleph = np.zeros(2), np.zeros((2, 2))
    ref = [e_hat]
    h = s.simulation.dt
    for k in range(traj.t.size - 1):
        u, sh, v = traj.u[k], traj.sigma_hat[k], traj.applied[k]
        w = u if variant == "printed" else saturate(u + sh, limit) - sh
        e_hat, aleph = _rk4_observer(e_hat, aleph, w, v, Fo, LB, M1,
                                     -1.0 if sign == "printed" else 1.0, 2.0, np.eye(2),
                                     model.activation, h, 2)
        ref.append(e_hat)
    ref = np.array(ref)
    err_sim = traj.eps - traj.eps_hat
    err_ref = traj.eps - ref
    scale = np.max(np.abs(traj.eps_hat))
    assert scale > 0.05  # the observer is not blind here
    # The sampled observer integrates the ε̂ terms by forward Euler at T = 1e-4 s with
    # observer poles at -20, -25: relative drift ≈ |λ|·T/2·(t·|λ|) ≲ 1e-3 of the response.
    np.testing.assert_allclose(err_sim, err_ref, atol=2e-3 * scale)
    # and the law (17) is active: ℵ̂ moved
    assert np.max(np.abs(traj.aleph_hat[-1])) > 1e-4
