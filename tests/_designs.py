"""A working DOBC design for closed-loop tests (the synthesized default gains live elsewhere).

LQR state feedback on the extended system (7) in error coordinates, and an observer gain L
with only its 5th column nonzero placing eig(M1 + L B* M2) at (-20, -25), i.e. a non-blind
observer (ERRATA 12). On the default plant this design tracks y_d = 25 (lead's check).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are
from scipy.signal import place_poles

from twin.gains import Gains
from twin.model import Plant, extended_system
from twin.params import ExogenousParams, paper_exogenous

#: LQR weights on χ̄ = [x; ∫e] and on u (lead's working design).
Q_WEIGHTS = (10.0, 1.0, 1.0, 0.1, 0.01, 1.0)
R_WEIGHT = 1e3
#: Observer error poles of M1 + L B* M2. [1/s]
OBSERVER_POLES = (-20.0, -25.0)


def lqr_dobc_gains(plant: Plant, model: ExogenousParams | None = None) -> Gains:
    """LQR K (u = K (χ̄ - χ̄_ref) - σ̂2) and a pole-placed observer L for ``plant``."""
    model = paper_exogenous("ah") if model is None else model
    ext = extended_system(plant)
    A, B = np.asarray(ext.A), np.asarray(ext.B).reshape(6, 1)
    P = solve_continuous_are(A, B, np.diag(Q_WEIGHTS), np.array([[R_WEIGHT]]))
    K = -(B.T @ P).ravel() / R_WEIGHT  # u = +K χ̄ (ERRATA 15)
    M1, M2 = np.asarray(model.M1), np.asarray(model.M2).reshape(1, -1)
    # eig(M1 + l M2) = poles  <=>  eig(M1^T + M2^T l^T): place_poles gives eig(M1^T - M2^T G)
    G = place_poles(M1.T, M2.T, OBSERVER_POLES).gain_matrix
    col = -G.ravel() / ext.B[4]  # L B* = L[:, 4] B5
    L = np.zeros((model.order, 6))
    L[:, 4] = col
    return Gains(name="lqr-test", K_P=tuple(K[:5]), K_I=float(K[5]), L=tuple(map(tuple, L)),
                 design_model=model, coordinates="error",
                 info={"source": "tests/_designs.py: LQR + observer pole placement"})
