"""Problem data of the synthesis: the extended system, scalings, vertices, pre-checks.

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V; readings per the project's ``docs/errata.md``,
errata E10-E20.

:class:`ProblemData` gathers the matrices of (16) in solver coordinates (χ̄ = T χ̄_s);
:func:`necessary_conditions` are the pre-checks of (16). The tolerances and constants shared by
the synthesis modules are defined here. numpy only (no cvxpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import matrix_balance, null_space

from twin.config import (
    PAPER_PRESETS,
    ExogenousParams,
    PlantParams,
    ReferenceParams,
    SynthesisParams,
)
from twin.control.gains import paper_gains
from twin.errors import ConfigError
from twin.plant.model import extended_system, make_plant

__all__ = [
    "ACCEPTED_STATUS",
    "ANALYSIS_SCALINGS",
    "ANALYSIS_VERTICES",
    "CLAIM",
    "D_ROW",
    "LIPSCHITZ",
    "N_ROW",
    "PSI_SQUARED_SUP",
    "RAMP_COLUMN",
    "SET_TOLERANCE",
    "SOLVER_TOLERANCE",
    "T_FLOOR_MARGINS",
    "T_PHYSICAL",
    "V3_REGULARISATION",
    "VERTICES_16",
    "ProblemData",
    "initial_state",
    "necessary_conditions",
    "problem_data",
    "solver_scaling",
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
#: back-EMF current, so row 5 of A* is ~2400): the analysis's first scaling.
T_PHYSICAL = (5.0, 25.0, 5.0, 25.0, 20.0, 20.0)
#: Scalings tried in turn by :func:`analyse` until one returns ``optimal``: the analysis LMIs
#: are exact congruences of each other under these, but Clarabel's accuracy is not invariant
#: (single scalings were measured to end ``optimal_inaccurate`` for some cases).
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
#: Rows picking y = x1 (D*) and x2 (N of (30), 1 × 6 per errata E19) from χ̄.
D_ROW = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
N_ROW = (0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
#: Saturation vertices of (11) as (Ξ_i, Ξ_i⁻) for a scalar input (errata E16).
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
# necessary conditions (pre-checks)
# ----------------------------------------------------------------------------------------
def necessary_conditions(model: ExogenousParams, params: SynthesisParams,
                         v3: np.ndarray | None = None, B5: float = 1.0) -> dict[str, Any]:
    """Necessary conditions of (16) (docs/synthesis.md, pre-checks), with their values.

    With c = π_ε² + ϖ4⁻² and a = ℵ̄ (scalar multiples of I), the Φ22 block of (16) after
    the Schur complement of its P2 column is sym(P2 (M1 + ℓ M2)) + β P2 + c I + a P2² < 0,
    ℓ = P2⁻¹ V3 B*. Hence

    - ``blind_v3`` (errata E20, when V3 B* = 0): its trace after the congruence P2^-1/2 needs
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
