"""A plan's knots on the control grid (exact ZOH sub-steps): numpy only, no cvxpy.

A shipped plan (``twin/control/data/plans/``) is resampled here when a run starts, so that
a run with the default planned reference does not import the solver
(:mod:`twin.control.reference`). Layer 3 (control): imports :mod:`twin.plant`.
"""

from __future__ import annotations

import numpy as np

from twin.plant.model import N_STATE, Plant, step_matrices


def fine_grid(plant: Plant, knots: np.ndarray, voltage: np.ndarray, hbar: np.ndarray,
               dt: float, period: float) -> np.ndarray:
    """States at every control sample inside each planning step (exact ZOH sub-steps).

    Within step k, x(t_k + τ) = Φ(τ) x_k + Γ_B(τ) v_k + Γ_C(τ) h̄_k with the step's own held
    gravity term h̄_k, so τ = dt reproduces the next knot of the plan.
    """
    sub = round(dt / period)
    mats = [step_matrices(plant, j * period) for j in range(1, sub)]
    n = voltage.size
    out = np.empty((n * sub + 1, N_STATE))
    out[::sub] = knots
    for j, m in enumerate(mats, start=1):
        out[j:n * sub:sub] = (knots[:-1] @ np.asarray(m.Phi).T
                              + np.outer(voltage, m.Gamma_B) + np.outer(hbar, m.Gamma_C))
    return out


def sample_knots(plant: Plant, knots: np.ndarray, voltage: np.ndarray, hbar: np.ndarray, *,
                 dt: float, control_period: float, v_final: float, h_rest: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A plan's knots sampled on the control grid: (states, voltage, r̈, jerk).

    ``knots`` (N + 1, 5) and ``voltage`` (N,) on the planning grid, ``hbar`` (N,) the
    planning model's gravity held over each step, ``h_rest`` the gravity at rest at y_d and
    ``v_final`` its holding voltage (the entries after the last knot). States by exact ZOH
    sub-steps (:func:`fine_grid`); r̈ = ẋ2 and the jerk are the derivatives of the samples
    under the same model, eq. (4).
    """
    sub = round(dt / control_period)
    fine = fine_grid(plant, knots, voltage, hbar, dt, control_period)
    volts = np.append(np.repeat(voltage, sub), v_final)
    A, B, C = np.asarray(plant.A), np.asarray(plant.B), np.asarray(plant.C)
    h = np.append(np.repeat(hbar, sub), h_rest)
    xdot = fine @ A.T + np.outer(volts, B) + np.outer(h, C)  # eq. (4)
    jerk = xdot @ A[1]  # d/dt (A x + C h̄)[1] with h̄ held
    return fine, volts, xdot[:, 1].copy(), jerk
