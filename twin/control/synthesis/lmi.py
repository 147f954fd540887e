"""The LMIs: (16) per saturation vertex, the set conditions (29), (30), E in L(G), ρ0 in E.

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V; readings per the project's ``docs/errata.md``,
errata E10-E20.

Built as cvxpy expressions (``lib=cp``) or, for the numpy re-check, as arrays (``lib=np``).
"""

from __future__ import annotations

import time
import warnings

import cvxpy as cp
import numpy as np

from twin.config import (
    SynthesisParams,
)
from twin.control.synthesis.problem import D_ROW, N_ROW, ProblemData

__all__ = [
    "lmi16_matrix",
    "set_condition_constraints",
]


# ----------------------------------------------------------------------------------------
# LMI (16), (29), (30) and the set conditions
# ----------------------------------------------------------------------------------------
def _sym(X):
    return X + X.T


def lmi16_matrix(d: ProblemData, Q1, P2, V1, V2, V3, xi: float, xim: float, lib=cp,
                 V3B=None):
    """The matrix of (16) at one vertex (Ξ = ``xi``, Ξ⁻ = ``xim``), solver coordinates.

    Implements eq. (16) with the readings of the module docstring. ``lib`` is ``cp``
    (cvxpy expressions, assembled with ``cp.bmat``) or ``np`` (numbers, ``np.block``).
    ``V3B`` overrides the product V3 B* when it is known to be a constant (e.g. zero for
    gains with L B* = 0, which keeps the problem an LMI for cvxpy).
    Shape (13 + [1 with the Lipschitz block]) for n_ε = 2.
    """
    bmat = cp.bmat if lib is cp else np.block
    n = d.n
    w1, w2, w3 = d.varpi
    col = lambda a: np.asarray(a, dtype=float).reshape(-1, 1)  # noqa: E731
    Z = np.zeros
    B, C, cbar = col(d.B), col(d.C), col(d.cbar)
    M2 = d.M2.reshape(1, -1)
    V3B = V3 @ B if V3B is None else V3B
    V3C = V3 @ C
    Phi11 = _sym(d.A @ Q1 + xi * B @ V1 + xim * B @ V2) + d.beta * Q1  # eq. (16) Φ11
    Phi22 = (_sym(P2 @ d.M1 + V3B @ M2) + d.beta * P2  # eq. (16) Φ22
             + (d.pi_eps**2 + d.varpi4**-2) * np.eye(n))
    Phi12 = B @ M2  # eq. (16) Φ12; the bilinear term only at a vertex with Ξ⁻ != 0
    if xim != 0.0:
        Phi12 = Phi12 + (xim * V3B @ (V2 - V1)).T
    rows = [
        # Departs from (16) as printed: row 1, column 4 is C*, not V3 C* (errata E19)
        [Phi11, Phi12, cbar, C, Z((6, 1)), Z((6, n))],
        [Phi12.T, Phi22, Z((n, 1)), Z((n, 1)), V3C, P2],
        [cbar.T, Z((1, n)), -(w1**2) * np.eye(1), Z((1, 1)), Z((1, 1)), Z((1, n))],
        [C.T, Z((1, n)), Z((1, 1)), -(w2**2) * np.eye(1), Z((1, 1)), Z((1, n))],
        [Z((1, 6)), V3C.T, Z((1, 1)), Z((1, 1)), -(w3**2) * np.eye(1), Z((1, n))],
        [Z((n, 6)), P2, Z((n, 1)), Z((n, 1)), Z((n, 1)), -np.eye(n) / d.aleph_bar],
    ]
    if d.lipschitz_row is not None:
        # Departs from (16) as printed: the proof's (1/λ1²) ΠᵀΠ term as a Schur block
        QPi = Q1 @ col(d.lipschitz_row)
        for r in rows:
            r.append(Z((r[1].shape[0], 1)))
        rows[0][-1] = QPi
        rows.append([QPi.T, Z((1, n)), Z((1, 1)), Z((1, 1)), Z((1, 1)), Z((1, n)),
                     -(d.lipschitz_lambda**2) * np.eye(1)])
    return bmat(rows)


def _psd(M):
    """cvxpy constraint M ⪰ 0 on the explicitly symmetrised M (``>>`` needs symmetry)."""
    return 0.5 * (M + M.T) >> 0


def set_condition_constraints(d: ProblemData, Q1, P2, V2, conditions) -> list:
    """(29), (30), E in L(G) and ρ0 in E for the fixed level π, as cvxpy constraints.

    Implements, with E = {χ̄ᵀQ1⁻¹χ̄ + e_εᵀP2e_ε <= π}:

    - (29): [[Q1, Q1 D*ᵀ], [D* Q1, y_b²/π]] ⪰ 0, i.e. |D* χ̄| <= y_b on E;
    - (30): the same with N = [0, 1, 0, 0, 0, 0] and x_2d;
    - E in L(G): [[1/π, V2, G2], [V2ᵀ, Q1, 0], [G2ᵀ, 0, P2]] ⪰ 0 with G2 = g·M2, i.e.
      π (G1 Q1 G1ᵀ + G2 P2⁻¹ G2ᵀ) <= 1 (errata E16: needed by (11), never imposed);
    - ρ0 in E: [[π - e0ᵀP2e0, χ0ᵀ], [χ0, Q1]] ⪰ 0.
    """
    out = []
    n = d.n
    for name, row, bound in (("29", D_ROW, d.y_bound), ("30", N_ROW, d.x2d)):
        if name in conditions:
            r = (np.array(row) * d.T).reshape(1, -1)
            out.append(_psd(cp.bmat([[Q1, Q1 @ r.T],
                                     [r @ Q1, np.array([[bound**2 / d.level]])]])))  # (29)/(30)
    if "ellipsoid" in conditions:
        G2 = d.g2_scale * d.M2.reshape(1, -1)
        out.append(_psd(cp.bmat([[np.array([[1.0 / d.level]]), V2, G2],
                                 [V2.T, Q1, np.zeros((6, n))],
                                 [G2.T, np.zeros((n, 6)), P2]])))
    if "rho0" in conditions:
        c0 = (d.chi0 / d.T).reshape(-1, 1)
        e0 = d.e0.reshape(-1, 1)
        top = cp.reshape(d.level - e0.T @ P2 @ e0, (1, 1), order="C")
        out.append(_psd(cp.bmat([[top, c0.T], [c0, Q1]])))
    return out


def _bound_constraints(params: SynthesisParams, v: dict) -> list:
    """Q1 ⪰ q_min I, P2 ⪰ p_min I and the gain bounds [[μ, V], [Vᵀ, Q1]] ⪰ 0."""
    out = []
    if isinstance(v["Q1"], cp.Variable):
        out.append(v["Q1"] >> max(params.q_min, params.margin) * np.eye(6))
    if isinstance(v["P2"], cp.Variable):
        out.append(v["P2"] >> max(params.p_min, params.margin) * np.eye(v["P2"].shape[0]))
    for mu, V in ((params.mu_K, v["V1"]), (params.mu_G, v["V2"])):
        if mu is not None:  # also with V fixed: it then bounds Q1 from below
            out.append(_psd(cp.bmat([[np.array([[mu]]), V], [V.T, v["Q1"]]])))
    return out


# ----------------------------------------------------------------------------------------
# solving one convex problem
# ----------------------------------------------------------------------------------------
def _run_solver(problem: cp.Problem, solver: str) -> str:
    """Solve with the named solver and return cvxpy's status (never raises on failure)."""
    try:
        with warnings.catch_warnings():
            # cvxpy warns "Solution may be inaccurate" exactly when the status says so; the
            # status is what is checked, so the warning adds nothing.
            warnings.simplefilter("ignore")
            problem.solve(solver=solver)
    except cp.error.SolverError:
        return "solver_error"
    return str(problem.status)


def _solve(problem: cp.Problem, solver: str) -> tuple[str, float]:
    start = time.perf_counter()
    status = _run_solver(problem, solver)
    return status, time.perf_counter() - start


def _value(a) -> np.ndarray:
    return np.asarray(a.value if hasattr(a, "value") else a, dtype=float)
