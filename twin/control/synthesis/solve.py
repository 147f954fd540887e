"""Gain synthesis: LMI (16) of Theorem 1, (29) and (30) of Theorem 2 and the polytopic
validity condition, solved with cvxpy + Clarabel; every accepted solution re-verified with
numpy. The only module of `twin` that imports cvxpy.

Source: Zhou, Lin, Yi, IEEE Access (shared ``paper/paper.md``), Sec. III-V; readings per
``paper/ERRATA.md`` items 10-20. Symbols: χ̄ = [x; ∫e] (6), ρ = [χ̄; e_ε] (6 + n_ε),
K = [K_P, K_I] = V1 Q1⁻¹, L = P2⁻¹ V3, G1 = V2 Q1⁻¹, P1 = Q1⁻¹.

LMI (16), one per saturation vertex i, blocks (6, n_ε, 1, 1, 1, n_ε)::

    [ Φ11   Φ12   c̄       C*     0       0     ]
    [  *    Φ22   0       0      V3 C*   P2    ]
    [  *     *   -ϖ1²     0      0       0     ]   <  0
    [  *     *    *      -ϖ2²    0       0     ]
    [  *     *    *       *     -ϖ3²     0     ]
    [  *     *    *       *      *      -ℵ̄⁻¹   ]

    Φ11 = sym(A* Q1 + B* Ξ_i V1 + B* Ξ_i⁻ V2) + β Q1
    Φ22 = sym(P2 M1 + V3 B* M2) + β P2 + Π_εᵀΠ_ε + ϖ4⁻² I
    Φ12 = B* M2 + (V3 B* Ξ_i⁻ (V2 - V1))ᵀ,     vertex 1: Ξ = 1, Ξ⁻ = 0; vertex 2: Ξ = 0, Ξ⁻ = 1.

Departures from (16) as printed, each a parameter of :class:`twin.params.SynthesisParams`:
row 1 column 4 is C* (printed V3 C*, dimensionally wrong, ERRATA 19); ϑ_i read as vertex
weights, one LMI per vertex (ERRATA 17); the "+Q1", "+P2" decay made β; the ϖ1 column c̄ is
C̄ (printed), 0 or the ramp column of error coordinates; V3 may be fixed (printed), given, or
free (the bilinear problem, solved by alternating convex steps). The solve runs in scaled
coordinates χ̄ = T χ̄_s (an exact congruence; FACTS: physical units can give inaccurate solves).

Claims. A result of :func:`synthesize` is "(16)-verified": numpy finds every vertex matrix of
(16) negative definite and A* + B*K, A* + B*G1, M1 + L B* M2 Hurwitz with the returned
numbers. It is *not* Theorem-2 certified: (16) holds only where the polytopic model is valid
(the ellipsoid inside L(G)), which the default design does not impose and the analysis of
:func:`analyse` measures to fail (max |Gρ| on an invariant ellipsoid is 8-17, not <= 1).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
from scipy.linalg import matrix_balance, null_space

from twin.errors import ConfigError, SynthesisError
from twin.gains import PAPER_V3, Gains, paper_gains
from twin.model import extended_system, make_plant
from twin.params import (
    PAPER_PRESETS,
    CertificationParams,
    ExogenousParams,
    PlantParams,
    ReferenceParams,
    SynthesisParams,
)

__all__ = [
    "ACCEPTED_STATUS",
    "CLAIM",
    "ProblemData",
    "analyse",
    "check",
    "fixed_gains_lmi16",
    "gain_report",
    "lmi16_matrix",
    "necessary_conditions",
    "problem_data",
    "synthesize",
    "verify",
]

#: The only solver status accepted; ``optimal_inaccurate`` and the rest raise SynthesisError.
ACCEPTED_STATUS = "optimal"
#: Clarabel's default feasibility/optimality tolerances; every margin is chosen above it.
SOLVER_TOLERANCE = 1e-8
#: The min-t objective is bounded below at t >= -T_FLOOR_MARGINS·margin: strict feasibility
#: needs only t < -margin, and an unbounded t would buy margin with ever larger gains.
T_FLOOR_MARGINS = 10.0
#: Weight of ‖V3‖_F in step 0 of the alternating scheme: once t sits on its floor (|t| ~ 1e-5)
#: this picks the smallest observer gain among the feasible V3 instead of an arbitrary one.
V3_REGULARISATION = 1e-3
#: Relative slack of the numpy re-check of the non-strict set conditions (29), (30), E in L(G),
#: ρ0 in E: the solver satisfies them to its 1e-8 tolerance on entries of size <= 1e2.
SET_TOLERANCE = 1e-6
#: Typical sizes [5 rad, 25 rad/s, 5 rad, 25 rad/s, 20 A, 20 rad·s] of χ̄ (x5 in units of the
#: back-EMF current, so row 5 of A* is ~2400): the prototype's scaling for the analysis.
T_PHYSICAL = (5.0, 25.0, 5.0, 25.0, 20.0, 20.0)
#: Scalings tried in turn by :func:`analyse` until one returns ``optimal``: the analysis LMIs
#: are exact congruences of each other under these, but Clarabel's accuracy is not invariant
#: (the prototype found single scalings ending ``optimal_inaccurate`` for some cases).
ANALYSIS_SCALINGS = (T_PHYSICAL, (25.0, 25.0, 25.0, 25.0, 20.0, 100.0),
                     (5.0, 25.0, 5.0, 25.0, 2.0, 20.0))
#: Lipschitz constants of the activations Ψ (Assumption 1): tanh, arctan 1; tanh(0.2·) 0.2;
#: ITW's logistic 1/(1 + e^{-0.2ε}) has slope <= 0.05 on its smooth branch (its jump at 0
#: violates Assumption 1 whatever the constant).
LIPSCHITZ = {"ah": 1.0, "itw": 0.05, "wn": 0.2, "identity": 1.0}
#: sup Ψ_j² per component (ah: tanh² <= 1 and arctan² <= (π/2)²; itw: 2.5²; wn: 1).
PSI_SQUARED_SUP = {"itw": 2.5**2, "wn": 1.0}
#: Ramp column of error coordinates about r(t): x̃1' = x2 - s, x̃3' = x4 - s (input s = r').
RAMP_COLUMN = (-1.0, 0.0, -1.0, 0.0, 0.0, 0.0)
#: Rows picking y = x1 (D*) and x2 (N of (30), 1 × 6 per ERRATA 19) from χ̄.
D_ROW = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
N_ROW = (0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
#: Saturation vertices of (11) as (Ξ_i, Ξ_i⁻) for a scalar input (ERRATA 16).
VERTICES_16 = ((1.0, 0.0), (0.0, 1.0))
#: (θ, θ') vertices of the analysis: θ for sat(Kχ + M2 e), θ' for sat(Kχ) of the
#: saturation-aware observer; (1, 1) and (0, 1) are (16)'s two vertices.
ANALYSIS_VERTICES = ((1, 1), (0, 1), (1, 0), (0, 0))
CLAIM = ("(16)-verified: numpy re-checked every vertex LMI of (16) and the Hurwitz conditions "
         "with the returned numbers; NOT Theorem-2 certified (the ellipsoid-in-L(G), rho0-in-E "
         "and (30) conditions are reported as measured numbers under 'certification')")


# ----------------------------------------------------------------------------------------
# problem data
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ProblemData:
    """Matrices and constants of (16), (29), (30) in solver coordinates χ̄ = T χ̄_s.

    Attributes
    ----------
    A, B, C : (6, 6), (6,), (6,)
        T⁻¹ A* T, T⁻¹ B*, T⁻¹ C*.
    cbar : (6,)
        The ϖ1 column (T⁻¹ C̄, T⁻¹ ramp column, or zeros).
    T : (6,)
        Diagonal of the scaling.
    M1, M2 : (n, n), (n,)
        Design exogenous model.
    varpi : (3,)
        ϖ1, ϖ2, ϖ3.
    pi_eps, aleph_bar
        Π_ε = pi_eps·I, ℵ̄ = aleph_bar·I.
    lipschitz_row : (6,) or None
        Π T (the optional (1/λ1²)ΠᵀΠ block), with λ1 = ``lipschitz_lambda``.
    chi0, e0 : (6,), (n,)
        ρ(0) in the synthesis coordinates (physical units); e0 = ε(0) since ε̂(0) = 0.
    level
        π of the set conditions (fixed).
    y_bound, x2d
        Bounds of (29) [rad] and (30) [rad/s].
    gravity_torque
        Mgl of the plant. [N·m]
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    cbar: np.ndarray
    T: np.ndarray
    M1: np.ndarray
    M2: np.ndarray
    varpi: tuple[float, float, float]
    varpi4: float
    beta: float
    pi_eps: float
    aleph_bar: float
    lipschitz_row: np.ndarray | None
    lipschitz_lambda: float | None
    chi0: np.ndarray
    e0: np.ndarray
    level: float
    y_bound: float
    x2d: float
    gravity_torque: float
    g2_scale: float

    @property
    def n(self) -> int:
        """Order n_ε of the design model."""
        return self.M1.shape[0]


def solver_scaling(plant: PlantParams, scaling: str) -> np.ndarray:
    """Diagonal T of χ̄ = T χ̄_s: balanced [A*, B*, C*], :data:`T_PHYSICAL`, or ones."""
    ext = extended_system(make_plant(plant))
    if scaling == "physical":
        return np.array(T_PHYSICAL)
    if scaling == "none":
        return np.ones(6)
    aug = np.zeros((8, 8))
    aug[:6, :6] = ext.A
    aug[:6, 6] = ext.B
    aug[:6, 7] = ext.C
    _, (sc, _) = matrix_balance(aug, permute=False, separate=True)
    return sc[:6] / sc[6]  # the input stays in volts


def _varpi(model: ExogenousParams, params: SynthesisParams) -> tuple[float, float, float]:
    if params.varpi is not None:
        return params.varpi
    if model.name not in PAPER_PRESETS:
        raise ConfigError("synthesis.varpi must be given for a disturbance model that is not "
                          f"a paper preset ({', '.join(PAPER_PRESETS)}); got {model.name!r}")
    return tuple(paper_gains(model.name).info["varpi"])


def initial_state(params: SynthesisParams, reference: ReferenceParams,
                  x0) -> np.ndarray:
    """χ̄(0) in the synthesis coordinates: [x0; 0] raw, x0 - [r0, 0, r0, 0, 0] in error
    coordinates (r0 = y_d for a step, x1(0) for the ramp)."""
    chi0 = np.append(np.asarray(x0, dtype=float), 0.0)
    if params.cbar == "paper":
        return chi0
    r0 = chi0[0] if params.cbar == "ramp" else reference.y_d
    return chi0 - r0 * np.array([1.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def problem_data(plant: PlantParams, model: ExogenousParams, params: SynthesisParams,
                 reference: ReferenceParams, x0) -> ProblemData:
    """Collect the matrices of (7) (scaled) and every constant of (16), (29), (30)."""
    ext = extended_system(make_plant(plant))
    T = solver_scaling(plant, params.scaling)
    Ti = 1.0 / T
    M1, M2 = np.asarray(model.M1, dtype=float), np.asarray(model.M2, dtype=float)
    varpi = _varpi(model, params)
    pi_eps = LIPSCHITZ[model.activation] if params.pi_eps is None else params.pi_eps
    aleph_bar = (float(np.linalg.norm(np.asarray(model.aleph), 2) ** 2)
                 if params.aleph_bar is None else params.aleph_bar)
    cbar = {"paper": ext.Cbar, "none": np.zeros(6), "ramp": np.array(RAMP_COLUMN)}[params.cbar]
    u_ref = {"paper": reference.y_d, "none": 0.0, "ramp": reference.ramp_rate}[params.cbar]
    # Theorem 2's π = ϖ1² ū² + ϖ2² + ϖ3² + κ with κ := 0 (κ divides by λ_min(M2ᵀM2) = 0)
    level = (params.level if params.level is not None
             else varpi[0] ** 2 * u_ref**2 + varpi[1] ** 2 + varpi[2] ** 2)
    lip = None
    if params.lipschitz_lambda is not None:
        lip = plant.gravity_torque * np.array(D_ROW) * T
    return ProblemData(
        A=Ti[:, None] * ext.A * T[None, :], B=Ti * ext.B, C=Ti * ext.C, cbar=Ti * cbar, T=T,
        M1=M1, M2=M2, varpi=varpi, varpi4=params.varpi4, beta=params.beta, pi_eps=pi_eps,
        aleph_bar=aleph_bar, lipschitz_row=lip, lipschitz_lambda=params.lipschitz_lambda,
        chi0=initial_state(params, reference, x0), e0=np.asarray(model.eps0, dtype=float),
        level=float(level),
        y_bound=reference.y_d if params.y_bound is None else params.y_bound,
        x2d=reference.x2d, gravity_torque=plant.gravity_torque, g2_scale=params.g2_scale,
    )


def _vertices(params: SynthesisParams) -> tuple[tuple[float, float], ...]:
    if params.vertex_weights is None:
        return VERTICES_16
    return (tuple(params.vertex_weights),)  # the literal "known ϑ_i" reading: one LMI


def _vertex_name(params: SynthesisParams, i: int) -> str:
    return f"lmi16_vertex{i + 1}" if params.vertex_weights is None else "lmi16_literal"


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
        # Departs from (16) as printed: row 1, column 4 is C*, not V3 C* (ERRATA 19)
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
      π (G1 Q1 G1ᵀ + G2 P2⁻¹ G2ᵀ) <= 1 (ERRATA 16: needed by (11), never imposed);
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
# solving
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


def _step(d: ProblemData, params: SynthesisParams, fixed: dict, *, vertices,
          objective: str = "margin", conditions=(), regularise_v3: bool = False):
    """One convex problem of (16): the variables not in ``fixed`` (solver coordinates) free.

    ``objective``: ``"margin"`` minimises t subject to every vertex matrix ⪯ t·I and
    t >= -T_FLOOR_MARGINS·margin; ``"feasibility"`` asks for every vertex matrix ⪯ -margin·I.
    Returns (status, seconds, values or None).
    """
    n = d.n
    v = {"Q1": fixed.get("Q1", cp.Variable((6, 6), symmetric=True)),
         "P2": fixed.get("P2", cp.Variable((n, n), symmetric=True)),
         "V1": fixed.get("V1", cp.Variable((1, 6))),
         "V2": fixed.get("V2", cp.Variable((1, 6)))}
    if "V3" in fixed:
        v["V3"] = fixed["V3"]
    elif params.structured_L:
        w = cp.Variable((n, 1))  # V3 = [0, 0, 0, 0, w, 0]: only L B* enters (ERRATA 12)
        v["V3"] = cp.hstack([np.zeros((n, 4)), w, np.zeros((n, 1))])
    else:
        v["V3"] = cp.Variable((n, 6))
    t = cp.Variable()
    cons = _bound_constraints(params, v)
    for xi, xim in vertices:
        M = lmi16_matrix(d, v["Q1"], v["P2"], v["V1"], v["V2"], v["V3"], xi, xim, cp)
        M = 0.5 * (M + M.T)  # symmetrise before the LMI constraint
        k = M.shape[0]
        cons.append(M << (t * np.eye(k) if objective == "margin"
                          else -params.margin * np.eye(k)))
    cons += set_condition_constraints(d, v["Q1"], v["P2"], v["V2"], conditions)
    if objective == "margin":
        cons.append(t >= -T_FLOOR_MARGINS * params.margin)
        obj = t
        if regularise_v3 and "V3" not in fixed:
            obj = t + V3_REGULARISATION * cp.norm(v["V3"], "fro")
    else:
        obj = cp.Constant(0.0)
    problem = cp.Problem(cp.Minimize(obj), cons)
    status, secs = _solve(problem, params.solver)
    if status != ACCEPTED_STATUS:
        return status, secs, None
    vals = {k: _value(x) for k, x in v.items()}
    vals["t"] = float(t.value) if objective == "margin" else -params.margin
    return status, secs, vals


def _reject(step: str, status: str, history: list) -> SynthesisError:
    spent = sum(h["seconds"] for h in history)
    return SynthesisError(
        f"synthesis step {step} ended with solver status {status!r} (only "
        f"{ACCEPTED_STATUS!r} is accepted) after {len(history)} solves, {spent:.2f} s",
        status=status)


def _record(history: list, step: str, status: str, secs: float, vals) -> None:
    history.append({"step": step, "status": status, "seconds": secs,
                    "t": None if vals is None else vals["t"]})


def _fixed_v3(d: ProblemData, params: SynthesisParams, V3_phys: np.ndarray, label: str,
              pre: dict, history: list) -> dict:
    """Modes ``paper-v3`` and ``v3``: (16) is an LMI in (Q1, P2, V1, V2) for a fixed V3."""
    if V3_phys.shape != (d.n, 6):
        raise ConfigError(f"synthesis.v3 must have {d.n} rows of 6; got shape "
                          f"{V3_phys.shape}")
    fixed = {"V3": V3_phys * d.T[None, :]}  # V̄3 = V3 T
    vertices = _vertices(params)
    status, secs, vals = _step(d, params, fixed, vertices=vertices,
                               conditions=params.conditions)
    _record(history, "min-t", status, secs, vals)
    if vals is None:
        raise _reject("min-t (V3 fixed)", status, history)
    if vals["t"] < -params.margin:
        return vals
    # not strictly feasible: the solver's own verdict on the feasibility problem
    f_status, f_secs, _ = _step(d, params, fixed, vertices=vertices, objective="feasibility",
                                conditions=params.conditions)
    _record(history, "feasibility", f_status, f_secs, None)
    blind = pre["blind_v3"]
    why = (f"; necessary condition (ERRATA 20, V3 B* = 0): 2 tr M1 + n β + 2n sqrt(c a) = "
           f"{blind['lhs']:.4g} must be < 0" if blind["applies"] else "")
    raise SynthesisError(
        f"LMI (16) with {label} is infeasible: solver status {f_status!r} on the feasibility "
        f"problem; min t s.t. (16) <= t I is {vals['t']:+.4g} (status {status!r}), a "
        f"certificate up to the solver tolerance{why}",
        status=f_status if f_status != ACCEPTED_STATUS else "not_strictly_feasible",
        margin=-vals["t"])


def _blmi(d: ProblemData, params: SynthesisParams, history: list) -> dict:
    """Mode ``blmi``: V3 free, (16) bilinear (V3 multiplies V2 - V1 in Φ12, ERRATA 18).

    Alternating convex steps, each minimising t s.t. (16) ⪯ t I:

    - step 0: vertex 1 alone (Φ12 = B* M2 there, so jointly convex) with ‖V3‖ regularised
      gives the initial V3;
    - step A: V3 fixed, (Q1, P2, V1, V2) free; step B: V1, V2 fixed, (Q1, P2, V3) free.

    Each step keeps the previous point feasible, so t does not increase. Stops at the first
    t < -margin (strictly feasible), or raises when t stalls or max_iter is reached.
    """
    status, secs, vals = _step(d, params, {}, vertices=(VERTICES_16[0],),
                               regularise_v3=True)
    _record(history, "0", status, secs, vals)
    if vals is None:
        raise _reject("0 (vertex 1)", status, history)
    V3 = vals["V3"]
    vertices = _vertices(params)
    t_b = []
    for _ in range(params.max_iter):
        status, secs, vals = _step(d, params, {"V3": V3}, vertices=vertices,
                                   conditions=params.conditions)
        _record(history, "A", status, secs, vals)
        if vals is None:
            raise _reject("A (V3 fixed)", status, history)
        if vals["t"] < -params.margin:
            return vals
        status, secs, vals = _step(d, params, {"V1": vals["V1"], "V2": vals["V2"]},
                                   vertices=vertices, conditions=params.conditions)
        _record(history, "B", status, secs, vals)
        if vals is None:
            raise _reject("B (V1, V2 fixed)", status, history)
        if vals["t"] < -params.margin:
            return vals
        V3 = vals["V3"]
        t_b.append(vals["t"])
        if len(t_b) >= 2 and abs(t_b[-2] - t_b[-1]) < params.stall_tol * max(1.0, abs(t_b[-1])):
            raise SynthesisError(
                f"blmi: (16) not strictly feasible, the alternating scheme stalled at "
                f"t = {t_b[-1]:+.4g} after {len(history)} solves", status="stalled",
                margin=-t_b[-1])
    raise SynthesisError(
        f"blmi: (16) not strictly feasible after {len(history)} solves (max_iter = "
        f"{params.max_iter}); t = {vals['t']:+.4g}", status="max_iter", margin=-vals["t"])


# ----------------------------------------------------------------------------------------
# necessary conditions (pre-checks)
# ----------------------------------------------------------------------------------------
def necessary_conditions(model: ExogenousParams, params: SynthesisParams,
                         v3: np.ndarray | None = None, B5: float = 1.0) -> dict[str, Any]:
    """Necessary conditions of (16) (synthesis report §2.3), with their measured values.

    With c = π_ε² + ϖ4⁻² and a = ℵ̄ (scalar multiples of I), the Φ22 block of (16) after
    the Schur complement of its P2 column is sym(P2 (M1 + ℓ M2)) + β P2 + c I + a P2² < 0,
    ℓ = P2⁻¹ V3 B*. Hence

    - ``blind_v3`` (ERRATA 20, when V3 B* = 0): its trace after the congruence P2^-1/2 needs
      2 tr M1 + n β + 2 n sqrt(c a) < 0;
    - ``any_v3`` (bounded-real lemma; V3 enters only through the rank-one ℓ M2): for every
      unit v with M2 v = 0, sqrt(c a) < ‖(M1 + β/2 I) v‖, i.e.
      sqrt(c a) < σ_min((M1 + β/2 I) N), N an orthonormal basis of ker M2;
    - ``ellipsoid_rho0``: E in L(G) with ρ0 in E and ε̂(0) = 0 need |G2 ε0| <= 1 (Cauchy-
      Schwarz: |G2 e0|² <= (G2 P2⁻¹ G2ᵀ)(e0ᵀ P2 e0) <= (1/π) π).

    ``v3`` is the fixed V3 (physical) or None (free); ``B5`` the 5th entry of B*.
    """
    M1, M2 = np.asarray(model.M1, dtype=float), np.asarray(model.M2, dtype=float)
    n = M1.shape[0]
    pi_eps = LIPSCHITZ[model.activation] if params.pi_eps is None else params.pi_eps
    c = pi_eps**2 + params.varpi4**-2
    a = (float(np.linalg.norm(np.asarray(model.aleph), 2) ** 2)
         if params.aleph_bar is None else params.aleph_bar)
    lhs = 2.0 * float(np.trace(M1)) + n * params.beta + 2.0 * n * math.sqrt(c * a)
    # V3 B* = V3[:, 4] B5; the printed V3 has an exact zero there (allclose: numerically 0)
    blind = v3 is not None and bool(np.allclose(np.asarray(v3)[:, 4] * B5, 0.0))
    N = null_space(M2.reshape(1, -1))
    bound = float(np.linalg.svd((M1 + 0.5 * params.beta * np.eye(n)) @ N,
                                compute_uv=False).min()) if N.size else None
    cs = abs(params.g2_scale * float(M2 @ np.asarray(model.eps0, dtype=float)))
    return {
        "c": c, "a": a,
        "blind_v3": {"applies": blind, "lhs": lhs, "holds": lhs < 0.0},
        "any_v3": {"sqrt_ca": math.sqrt(c * a), "bound": bound,  # None: ker M2 = {0}
                   "holds": bound is None or math.sqrt(c * a) < bound},
        "ellipsoid_rho0": {"abs_G2_eps0": cs, "holds": cs <= 1.0},
    }


# ----------------------------------------------------------------------------------------
# the result and its verification
# ----------------------------------------------------------------------------------------
def _eig_list(e: np.ndarray) -> list[list[float]]:
    """Eigenvalues as JSON-able [re, im] pairs, sorted by real part."""
    e = sorted(np.asarray(e, dtype=complex), key=lambda z: (z.real, z.imag))
    return [[float(z.real), float(z.imag)] for z in e]


def gain_report(gains: Gains, plant: PlantParams) -> dict[str, Any]:
    """Eigenvalues of A* + B*K, A* + B*G1 (if G1), the observer M1 + L B* M2, and L B*.

    Pure numpy; used for the synthesis table and the comparison with the printed gains.
    """
    ext = extended_system(make_plant(plant))
    m = gains.design_model
    LB = gains.L_matrix @ ext.B
    eK = np.linalg.eigvals(ext.A + np.outer(ext.B, gains.K))
    eO = np.linalg.eigvals(np.asarray(m.M1) + np.outer(LB, np.asarray(m.M2)))
    out = {"eig_AK": _eig_list(eK), "max_re_AK": float(eK.real.max()),
           "eig_observer": _eig_list(eO), "max_re_observer": float(eO.real.max()),
           "LB": LB.tolist(), "eig_AG": None, "max_re_AG": None}
    if gains.G1 is not None:
        eG = np.linalg.eigvals(ext.A + np.outer(ext.B, np.asarray(gains.G1)))
        out["eig_AG"], out["max_re_AG"] = _eig_list(eG), float(eG.real.max())
    return out


def _context(gains: Gains, params, reference, x0):
    info = gains.info
    if params is None:
        if "synthesis_params" not in info:
            raise SynthesisError(f"gains {gains.name!r} carry no synthesis parameters to "
                                 "verify against", status="no_certificate")
        params = SynthesisParams.from_dict(info["synthesis_params"])
    if reference is None:
        reference = ReferenceParams(**info["reference"]) if "reference" in info \
            else ReferenceParams()
    if x0 is None:
        x0 = info.get("x0", (2.0, -2.0, -3.0, 0.0, 0.0))
    return params, reference, x0


def verify(gains: Gains, plant: PlantParams, params: SynthesisParams | None = None, *,
           reference: ReferenceParams | None = None, x0=None) -> dict[str, Any]:
    """Re-verify synthesized gains with numpy, independently of the solver.

    From the returned numbers only (K, G1, L, P1, P2) it rebuilds V1 = K Q1, V2 = G1 Q1,
    V3 = P2 L with Q1 = P1⁻¹, assembles every vertex matrix of (16) in the solver
    coordinates (an exact congruence: Sylvester's law keeps the signs of the eigenvalues) and
    computes the margins, positive when satisfied:

    - ``lmi16_vertex1``, ``lmi16_vertex2``: -λ_max of each vertex matrix (strict, > 0);
    - ``Q1_positive``, ``P2_positive``: λ_min (strict);
    - ``hurwitz_AK``, ``hurwitz_AG``, ``hurwitz_observer``: -max Re eig of A* + B*K,
      A* + B*G1, M1 + L B* M2 (strict);
    - for each imposed set condition, bound - value at the level π (non-strict, with
      :data:`SET_TOLERANCE`): ``cond_29`` y_b - max|y| on E, ``cond_30`` x_2d - max|x2|,
      ``cond_ellipsoid`` 1 - max|Gρ|, ``cond_rho0`` π - V(ρ0).

    ``params``, ``reference`` and ``x0`` default to those stored in ``gains.info``.

    Returns
    -------
    dict
        ``margins``, ``measured`` (the set-condition values at Theorem 2's level
        π = max(V(ρ0), level), whether imposed or not), ``passed`` and ``failed`` (the first
        failed check or None).
    """
    params, reference, x0 = _context(gains, params, reference, x0)
    if gains.P1 is None or gains.P2 is None:
        raise SynthesisError(f"gains {gains.name!r} carry no Lyapunov certificate (P1, P2) to "
                             "verify", status="no_certificate")
    d = problem_data(plant, gains.design_model, params, reference, x0)
    T = d.T
    P1 = np.asarray(gains.P1, dtype=float)
    P2 = np.asarray(gains.P2, dtype=float)
    Q1 = np.linalg.inv(P1)
    Q1s = Q1 / np.outer(T, T)  # Q̄1 = T⁻¹ Q1 T⁻¹
    G1 = np.zeros(6) if gains.G1 is None else np.asarray(gains.G1, dtype=float)
    V1s = (gains.K @ Q1).reshape(1, -1) / T[None, :]  # V̄1 = K Q1 T⁻¹
    V2s = (G1 @ Q1).reshape(1, -1) / T[None, :]
    V3s = P2 @ gains.L_matrix * T[None, :]  # V̄3 = P2 L T
    margins: dict[str, float] = {}
    for i, (xi, xim) in enumerate(_vertices(params)):
        M = lmi16_matrix(d, Q1s, P2, V1s, V2s, V3s, xi, xim, np)
        margins[_vertex_name(params, i)] = -float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())
    margins["Q1_positive"] = float(np.linalg.eigvalsh(0.5 * (Q1s + Q1s.T)).min())
    margins["P2_positive"] = float(np.linalg.eigvalsh(0.5 * (P2 + P2.T)).min())
    rep = gain_report(gains, plant)
    margins["hurwitz_AK"] = -rep["max_re_AK"]
    margins["hurwitz_AG"] = -rep["max_re_AG"] if rep["max_re_AG"] is not None else math.nan
    margins["hurwitz_observer"] = -rep["max_re_observer"]
    strict = list(margins)

    def on_E(row, level):
        return math.sqrt(level * float(row @ Q1 @ row))

    G2 = d.g2_scale * d.M2
    v_rho0 = float(d.chi0 @ P1 @ d.chi0 + d.e0 @ P2 @ d.e0)

    def set_values(level):
        return {"y_max_on_E": on_E(np.array(D_ROW), level),
                "x2_max_on_E": on_E(np.array(N_ROW), level),
                "G_max_on_E": math.sqrt(level * (float(G1 @ Q1 @ G1)
                                                 + float(G2 @ np.linalg.solve(P2, G2))))}
    nonstrict = {}
    if params.conditions:
        vals = set_values(d.level)
        for name, value, bound in (("29", vals["y_max_on_E"], d.y_bound),
                                   ("30", vals["x2_max_on_E"], d.x2d),
                                   ("ellipsoid", vals["G_max_on_E"], 1.0),
                                   ("rho0", v_rho0, d.level)):
            if name in params.conditions:
                margins[f"cond_{name}"] = bound - value
                nonstrict[f"cond_{name}"] = bound
    level_thm2 = max(v_rho0, d.level)
    measured = {"V_rho0": v_rho0, "level": d.level, "level_theorem2": level_thm2,
                **set_values(level_thm2), "y_bound": d.y_bound, "x2d": d.x2d}
    failed = None
    for name in strict:
        if not margins[name] > 0.0:  # strict inequalities; NaN fails too
            failed = name
            break
    if failed is None:
        for name, bound in nonstrict.items():
            if margins[name] < -SET_TOLERANCE * max(1.0, abs(bound)):
                failed = name
                break
    return {"margins": margins, "measured": measured, "eigenvalues": rep,
            "passed": failed is None, "failed": failed}


def check(gains: Gains, plant: PlantParams, params: SynthesisParams | None = None, *,
          reference: ReferenceParams | None = None, x0=None) -> dict[str, Any]:
    """:func:`verify` and raise SynthesisError(status=<check>, margin=<value>) on failure."""
    out = verify(gains, plant, params, reference=reference, x0=x0)
    if not out["passed"]:
        name = out["failed"]
        raise SynthesisError(
            f"verification of gains {gains.name!r} failed: {name} margin "
            f"{out['margins'][name]:.4g} (must be > 0)", status=name,
            margin=out["margins"][name])
    return out


def fixed_gains_lmi16(gains: Gains, plant: PlantParams, params: SynthesisParams | None = None,
                      *, reference: ReferenceParams | None = None,
                      x0=(2.0, -2.0, -3.0, 0.0, 0.0)) -> dict[str, Any]:
    """Do given K, G1, L satisfy (16) with some Q1 = P1⁻¹ > 0, P2 > 0? (e.g. the printed gains)

    With V1 = K Q1, V2 = G1 Q1, V3 = P2 L the vertex matrices of (16) are affine in (Q1, P2)
    except the vertex-2 term V3 B* (V2 - V1) = P2 L B* (G1 - K) Q1, which vanishes when
    L B* = 0 (as for every printed L). Then min t s.t. every vertex ⪯ t I is an LMI whose
    optimum answers the question (t* < -margin: yes). Otherwise the question is bilinear and
    ``applicable`` is False.

    Returns
    -------
    dict
        ``applicable``, ``status``, ``t`` (min t), ``holds``.
    """
    params = SynthesisParams.printed() if params is None else params
    reference = ReferenceParams() if reference is None else reference
    if gains.G1 is None:
        return {"applicable": False, "reason": "the gains carry no G1"}
    d = problem_data(plant, gains.design_model, params, reference, x0)
    Ks = gains.K * d.T  # u = K χ̄ = (K T) χ̄_s
    G1s = np.asarray(gains.G1) * d.T
    Ls = gains.L_matrix * d.T[None, :]
    if np.any(Ls @ d.B != 0.0):
        return {"applicable": False,
                "reason": "L B* != 0: (16) is bilinear in (Q1, P2) for fixed gains"}
    n = d.n
    Q1 = cp.Variable((6, 6), symmetric=True)
    P2 = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    V1, V2, V3 = Ks[None, :] @ Q1, G1s[None, :] @ Q1, P2 @ Ls
    cons = [Q1 >> params.q_min * np.eye(6), P2 >> params.p_min * np.eye(n),
            t >= -T_FLOOR_MARGINS * params.margin]
    for xi, xim in _vertices(params):
        # L B* = 0 checked above, so V3 B* = P2 L B* = 0 exactly: pass it as the constant
        M = lmi16_matrix(d, Q1, P2, V1, V2, V3, xi, xim, cp, V3B=np.zeros((n, 1)))
        M = 0.5 * (M + M.T)  # symmetrise before the LMI constraint
        cons.append(M << t * np.eye(M.shape[0]))
    status, secs = _solve(cp.Problem(cp.Minimize(t), cons), params.solver)
    if status != ACCEPTED_STATUS:
        return {"applicable": True, "status": status, "t": None, "holds": False,
                "seconds": secs}
    return {"applicable": True, "status": status, "t": float(t.value),
            "holds": bool(t.value < -params.margin), "seconds": secs}


# ----------------------------------------------------------------------------------------
# synthesis
# ----------------------------------------------------------------------------------------
def _gains(d: ProblemData, vals: dict, model: ExogenousParams, params: SynthesisParams,
           name: str, pi: float | None, info: dict) -> Gains:
    """Gains in physical units from solver-coordinate variables (χ̄ = T χ̄_s)."""
    Ti = 1.0 / d.T
    Q1s = vals["Q1"]
    K = (vals["V1"] @ np.linalg.inv(Q1s)).ravel() * Ti  # K = V1 Q1⁻¹ (Theorem 1)
    G1 = (vals["V2"] @ np.linalg.inv(Q1s)).ravel() * Ti  # G1 = V2 Q1⁻¹
    L = np.linalg.solve(vals["P2"], vals["V3"]) * Ti[None, :]  # L = P2⁻¹ V3
    Q1 = Q1s * np.outer(d.T, d.T)
    P1 = np.linalg.inv(Q1)
    P1 = 0.5 * (P1 + P1.T)
    P2 = 0.5 * (vals["P2"] + vals["P2"].T)
    return Gains(name=name, K_P=K[:5].tolist(), K_I=float(K[5]), L=L.tolist(),
                 G1=G1.tolist(), design_model=model, coordinates=params.coordinates,
                 P1=P1.tolist(), P2=P2.tolist(), pi=pi, info=info)


def synthesize(plant: PlantParams, model: ExogenousParams,
               params: SynthesisParams | None = None, *,
               reference: ReferenceParams | None = None, x0=(2.0, -2.0, -3.0, 0.0, 0.0),
               name: str | None = None) -> Gains:
    """Synthesize K, L, G1 from (16) (+ imposed set conditions) and verify them.

    Parameters
    ----------
    plant
        Plant variant; (16) depends on A, B, C only (not on the gravity amplitude, which
        enters the certification analysis).
    model
        Exogenous design model (M1, M2, ℵ*, Ψ, ε0) of the observer.
    params
        Constants and mode; default :class:`SynthesisParams` (the working design).
    reference
        y_d, x_2d and the ramp rate (for ρ0, the level π, (29), (30) and the analysis).
    x0
        Initial plant state of ρ(0). [rad, rad/s, rad, rad/s, A]
    name
        Label of the gains; default ``"<mode>-<model name>"``.

    Returns
    -------
    Gains
        Coordinates ``error`` (or ``raw`` for cbar ``paper``), P1, P2 the (16) certificate,
        π only when set conditions were imposed; ``info`` holds status, solver, mode,
        iterations, history, solve time, margins, verification, necessary conditions, the
        certification analysis and the parameters.

    Raises
    ------
    SynthesisError
        Infeasible or not strictly feasible (status = the solver's, margin = -t*), any
        solver status other than ``optimal`` (e.g. ``optimal_inaccurate``), a failed
        necessary pre-check in ``blmi`` mode, or a failed numpy verification
        (status = the check's name).
    """
    params = SynthesisParams() if params is None else params
    reference = ReferenceParams() if reference is None else reference
    start = time.perf_counter()
    d = problem_data(plant, model, params, reference, x0)
    ext = extended_system(make_plant(plant))
    v3_fixed = None
    if params.mode == "paper-v3":
        v3_fixed = np.array(PAPER_V3, dtype=float)
    elif params.mode == "v3":
        v3_fixed = np.array(params.v3, dtype=float)
    pre = necessary_conditions(model, params, v3_fixed, float(ext.B[4]))
    if params.mode == "blmi" and not pre["any_v3"]["holds"]:
        a = pre["any_v3"]
        raise SynthesisError(
            f"(16) is infeasible for every V3: necessary condition sqrt(c a) = "
            f"{a['sqrt_ca']:.4g} < sigma_min((M1 + beta/2 I) N) = {a['bound']:.4g} fails "
            f"(beta = {params.beta:g}, varpi4 = {params.varpi4:g})", status="precheck_any_v3",
            margin=a["bound"] - a["sqrt_ca"])
    if {"ellipsoid", "rho0"} <= set(params.conditions) and not pre["ellipsoid_rho0"]["holds"]:
        v = pre["ellipsoid_rho0"]["abs_G2_eps0"]
        raise SynthesisError(
            f"E in L(G) with rho0 in E is infeasible for any gains: |G2 eps0| = {v:.4g} must "
            f"be <= 1 (Cauchy-Schwarz; lower synthesis.g2_scale)",
            status="precheck_ellipsoid_rho0", margin=1.0 - v)
    history: list[dict] = []
    if v3_fixed is not None:
        label = "the printed V3" if params.mode == "paper-v3" else "the given V3"
        vals = _fixed_v3(d, params, v3_fixed, label, pre, history)
    else:
        vals = _blmi(d, params, history)
    solve_time = sum(h["seconds"] for h in history)
    info: dict[str, Any] = {
        "source": "twin.synthesis",
        "claim": CLAIM,
        "mode": params.mode,
        "status": ACCEPTED_STATUS,
        "solver": params.solver,
        "cvxpy_version": cp.__version__,
        "iterations": len(history),
        "history": history,
        "t": vals["t"],
        "solve_time_s": solve_time,
        "necessary_conditions": pre,
        "synthesis_params": params.to_dict(),
        "plant": {"variant": plant.variant, "gravity": plant.gravity},
        "reference": {"y_d": reference.y_d, "x2d": reference.x2d,
                      "ramp_rate": reference.ramp_rate},
        "x0": [float(v) for v in x0],
        "scaling": d.T.tolist(),
    }
    pi = d.level if params.conditions else None
    gains = _gains(d, vals, model, params, name or f"{params.mode}-{model.name}", pi, info)
    ver = check(gains, plant, params, reference=reference, x0=x0)
    info["margins"] = ver["margins"]
    info["verification"] = {"passed": ver["passed"], "measured": ver["measured"],
                            "eigenvalues": ver["eigenvalues"]}
    if params.certification is not None:
        info["certification"] = analyse(gains, plant, reference=reference, x0=x0,
                                        cert=params.certification)
    info["total_time_s"] = time.perf_counter() - start
    return gains


# ----------------------------------------------------------------------------------------
# certification analysis of given gains
# ----------------------------------------------------------------------------------------
def psi_squared_bound(model: ExogenousParams) -> float:
    """sup |Ψ(ε)|² of the model's activation; inf for ``identity``."""
    if model.activation == "ah":
        return 1.0 + (math.pi / 2.0) ** 2
    if model.activation == "identity":
        return math.inf
    return model.order * PSI_SQUARED_SUP[model.activation]


def _analysis_problem(d: ProblemData, K, G1, L, cert: CertificationParams, s_max: float,
                      psi2: float, *, vertices, minimise: str, ellipsoid: bool, rho0: bool):
    """One analysis LMI problem in P coordinates (P1, P2, w1, w2, λ free: linear).

    Per vertex (θ, θ') with c_e = θ + (1 - θ) g and ℓ = L B*::

        Ω11 = sym(P1 (A* + B*(θ K + (1 - θ) G1))) + β P1
        Ω12 = c_e P1 B* M2 + ((θ - θ') P2 ℓ (K - G1))ᵀ
        Ω22 = sym(P2 (M1 + c_e ℓ M2)) + β P2
        [[Ω11, Ω12, P1 C_r, P1 C*, 0], [*, Ω22, 0, 0, P2], [*, *, -w1, 0, 0],
         [*, *, *, -w2, 0], [*, *, *, *, -(λ/ā) I]] ⪯ t I

    with w1 s_max² + w2 (Mgl)² + λ sup|Ψ|² <= β, so E = {ρᵀP*ρ <= 1} is invariant.
    ``minimise``: ``"t"``, ``"slab"`` (min s² with |Gρ| <= s on E, vertex LMIs ⪯ -margin) or
    ``"x2"`` (min b² with |x2| <= b on E).
    """
    n = d.n
    T = d.T
    Kb, Gb = np.asarray(K) * T, np.asarray(G1) * T  # K χ̄ = K T χ̄_s
    ell = (np.asarray(L) * T[None, :]) @ d.B  # L B* (scale invariant)
    col = lambda a: np.asarray(a, dtype=float).reshape(-1, 1)  # noqa: E731
    B, M2 = col(d.B), d.M2.reshape(1, -1)
    Cr, Cs = col(np.array(RAMP_COLUMN) / T), col(d.C)
    Z = np.zeros
    one = lambda a: cp.reshape(a, (1, 1), order="C")  # noqa: E731
    P1 = cp.Variable((6, 6), symmetric=True)
    P2 = cp.Variable((n, n), symmetric=True)
    w1, w2, lam = (cp.Variable(nonneg=True) for _ in range(3))
    t = cp.Variable()
    g = cert.g2_scale
    cons = [P1 >> cert.margin * np.eye(6), P2 >> cert.margin * np.eye(n),
            P1 << cert.var_max * np.eye(6), P2 << cert.var_max * np.eye(n),
            t >= -T_FLOOR_MARGINS * cert.margin,
            w1 * s_max**2 + w2 * d.gravity_torque**2 + lam * psi2 <= cert.beta]
    for th, thp in vertices:
        ce = th + (1 - th) * g
        Acl = d.A + B @ (th * Kb + (1 - th) * Gb).reshape(1, -1)
        O11 = _sym(P1 @ Acl) + cert.beta * P1
        O12 = ce * P1 @ B @ M2
        if th != thp:
            O12 = O12 + ((th - thp) * P2 @ col(ell) @ (Kb - Gb).reshape(1, -1)).T
        O22 = _sym(P2 @ (d.M1 + ce * np.outer(ell, d.M2))) + cert.beta * P2
        M = cp.bmat([[O11, O12, P1 @ Cr, P1 @ Cs, Z((6, n))],
                     [O12.T, O22, Z((n, 1)), Z((n, 1)), P2],
                     [(P1 @ Cr).T, Z((1, n)), -one(w1), Z((1, 1)), Z((1, n))],
                     [(P1 @ Cs).T, Z((1, n)), Z((1, 1)), -one(w2), Z((1, n))],
                     [Z((n, 6)), P2, Z((n, 1)), Z((n, 1)), -(lam / d.aleph_bar) * np.eye(n)]])
        cons.append(0.5 * (M + M.T) << t * np.eye(M.shape[0]))
    Pst = cp.bmat([[P1, Z((6, n))], [Z((n, 6)), P2]])
    s2, b2 = cp.Variable(nonneg=True), cp.Variable(nonneg=True)
    Grows = [np.concatenate([Gb, g * d.M2]).reshape(1, -1)]
    if minimise in ("slab", "x2"):
        cons.append(t <= -cert.margin)
    if minimise == "slab":
        for G in Grows:
            cons.append(_psd(cp.bmat([[one(s2), G], [G.T, Pst]])))
    if minimise == "x2":
        r = col(np.array(N_ROW) * T)
        cons.append(_psd(cp.bmat([[P1, r], [r.T, one(b2)]])))
    if ellipsoid:
        for G in Grows:
            cons.append(_psd(cp.bmat([[np.ones((1, 1)), G], [G.T, Pst]])))
    r0 = np.concatenate([d.chi0 / T, d.e0])
    if rho0:
        cons.append(r0 @ Pst @ r0 <= 1)
    obj = {"t": t, "slab": s2, "x2": b2}[minimise]
    problem = cp.Problem(cp.Minimize(obj), cons)
    return problem, {"P1": P1, "P2": P2, "t": t, "s2": s2, "b2": b2}, r0


#: The analysis questions: (label, vertices, minimise, E in L(G), ρ0 in E).
ANALYSIS_QUESTIONS = (
    ("vertices_16", ANALYSIS_VERTICES[:2], "t", False, False),
    ("vertices_4", ANALYSIS_VERTICES, "t", False, False),
    ("min_slab_on_invariant_E", ANALYSIS_VERTICES, "slab", False, False),
    ("min_x2_bound_rho0_in_E", ANALYSIS_VERTICES, "x2", False, True),
    ("ellipsoid_and_rho0", ANALYSIS_VERTICES, "t", True, True),
)


def analyse(gains: Gains, plant: PlantParams, *, reference: ReferenceParams | None = None,
            x0=(2.0, -2.0, -3.0, 0.0, 0.0),
            cert: CertificationParams | None = None) -> dict[str, Any]:
    """Certification analysis of given ``error``-coordinate gains (measured, never assumed).

    The closed loop of the recommended design (saturation-aware observer, ℵ̂ ≡ 0, error
    coordinates about the ramp, s = r' <= s_max) has the exact error dynamics
    e' = M1 e + ℓ (sat(Kχ + M2 e) - sat(Kχ)) + ℵ*Ψ(ε). With the Hu-Lin polytopes of both
    saturations (4 vertices; (1, 1), (0, 1) are (16)'s) and the bounded inputs s, h, Ψ, it
    asks with P1, P2 free (see :func:`_analysis_problem`):

    - ``vertices_16``, ``vertices_4``: min t of the vertex LMIs (t < 0: the Lyapunov
      inequalities of the polytopic model hold);
    - ``min_slab_on_invariant_E``: the smallest max |Gρ| on an invariant E (the polytopic
      model is valid on E only if <= 1);
    - ``min_x2_bound_rho0_in_E``: the smallest bound of |x2| on an invariant E containing
      ρ(0), and V(ρ0) (the (30) question: <= x_2d needed);
    - ``ellipsoid_and_rho0``: all 4 vertices + E in L(G) + ρ0 in E (a certificate if t < 0).

    Each question is tried in the scalings :data:`ANALYSIS_SCALINGS` until one returns
    ``optimal``; all statuses are reported. Not covered: ζ > 0 (κ infinite), the sampled
    implementation, the claim lim y = y_d.
    """
    reference = ReferenceParams() if reference is None else reference
    cert = CertificationParams() if cert is None else cert
    model = gains.design_model
    psi2 = psi_squared_bound(model)
    s_max = reference.ramp_rate if cert.ramp_rate_bound is None else cert.ramp_rate_bound
    out: dict[str, Any] = {
        "assumptions": {"beta": cert.beta, "s_max": s_max, "g2_scale": cert.g2_scale,
                        "gravity_torque": plant.gravity_torque,
                        "psi_squared_bound": psi2 if math.isfinite(psi2) else None,
                        "observer": "saturation-aware", "aleph_hat": 0.0,
                        "x2d": reference.x2d},
    }
    if gains.coordinates != "error" or not math.isfinite(psi2) or gains.G1 is None:
        out["applicable"] = False
        out["reason"] = ("the analysis is written for error-coordinate gains with G1 and a "
                         "bounded activation")
        return out
    out["applicable"] = True
    start = time.perf_counter()
    for label, vertices, minimise, ellipsoid, rho0 in ANALYSIS_QUESTIONS:
        statuses = []
        res: dict[str, Any] = {}
        for scale in ANALYSIS_SCALINGS:
            sp = SynthesisParams(scaling="none", varpi=(1.0, 1.0, 1.0), certification=None,
                                 cbar="ramp" if reference.ramp_rate > 0.0 else "none")
            d = problem_data(plant, model, sp, reference, x0)
            d = _rescaled(d, plant, np.array(scale))
            problem, v, r0 = _analysis_problem(d, gains.K, gains.G1, gains.L_matrix, cert,
                                               s_max, psi2, vertices=vertices,
                                               minimise=minimise, ellipsoid=ellipsoid,
                                               rho0=rho0)
            status, _ = _solve(problem, "CLARABEL")
            statuses.append(status)
            if status != ACCEPTED_STATUS:
                continue
            P1, P2 = _value(v["P1"]), _value(v["P2"])
            Nr = np.array(N_ROW) * d.T
            res = {"t": float(v["t"].value),
                   "x2_max_on_E": math.sqrt(float(Nr @ np.linalg.solve(P1, Nr))),
                   "V_rho0": float(r0[:6] @ P1 @ r0[:6] + r0[6:] @ P2 @ r0[6:])}
            if minimise == "slab":
                res["slab"] = math.sqrt(float(v["s2"].value))
            if minimise == "x2":
                res["x2_bound"] = math.sqrt(float(v["b2"].value))
            res["holds"] = res["t"] < 0.0
            break
        res["status"] = statuses[-1]
        res["statuses"] = statuses
        out[label] = res
    out["solve_time_s"] = time.perf_counter() - start
    slab = out["min_slab_on_invariant_E"].get("slab")
    x2b = out["min_x2_bound_rho0_in_E"].get("x2_bound")
    out["summary"] = {
        "lyapunov_4_vertices": bool(out["vertices_4"].get("holds", False)),
        "ellipsoid_in_LG": None if slab is None else slab <= 1.0,
        "max_abs_G_rho_on_E": slab,
        "x2_bound_on_E": x2b,
        "x2_bound_le_x2d": None if x2b is None else x2b <= reference.x2d,
        "theorem2_certificate": bool(out["ellipsoid_and_rho0"].get("holds", False)),
    }
    return out


def _rescaled(d: ProblemData, plant: PlantParams, T: np.ndarray) -> ProblemData:
    """``d`` (built unscaled) expressed in the scaling T."""
    ext = extended_system(make_plant(plant))
    Ti = 1.0 / T
    return ProblemData(
        A=Ti[:, None] * ext.A * T[None, :], B=Ti * ext.B, C=Ti * ext.C, cbar=Ti * d.cbar,
        T=T, M1=d.M1, M2=d.M2, varpi=d.varpi, varpi4=d.varpi4, beta=d.beta,
        pi_eps=d.pi_eps, aleph_bar=d.aleph_bar, lipschitz_row=None, lipschitz_lambda=None,
        chi0=d.chi0, e0=d.e0, level=d.level, y_bound=d.y_bound, x2d=d.x2d,
        gravity_torque=d.gravity_torque, g2_scale=d.g2_scale)
