"""The matrix of LMI (16) at one saturation vertex, as numpy numbers or cvxpy expressions.

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V; readings per the project's ``docs/errata.md``,
errata E10-E20.

numpy only at import: cvxpy is imported when a cvxpy expression is asked for, so that the
re-verification of gains on load (:mod:`twin.control.integrity`) never loads it.
"""

from __future__ import annotations

import numpy as np

from twin.control.synthesis.problem import ProblemData

__all__ = ["lmi16_matrix"]


def _sym(X):
    return X + X.T


def lmi16_matrix(d: ProblemData, Q1, P2, V1, V2, V3, xi: float, xim: float, lib=None,
                 V3B=None):
    """The matrix of (16) at one vertex (Ξ = ``xi``, Ξ⁻ = ``xim``), solver coordinates.

    Implements eq. (16) with the readings of :mod:`twin.control.synthesis`. ``lib`` is ``cp``
    (cvxpy expressions, assembled with ``cp.bmat``; the default, imported on use) or ``np``
    (numbers, ``np.block``).
    ``V3B`` overrides the product V3 B* when it is known to be a constant (e.g. zero for
    gains with L B* = 0, which keeps the problem an LMI for cvxpy).
    Shape (13 + [1 with the Lipschitz block]) for n_ε = 2.
    """
    if lib is None:  # cvxpy only when asked for: the numpy re-check runs without it
        import cvxpy as lib
    bmat = np.block if lib is np else lib.bmat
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
