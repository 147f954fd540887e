"""Certification analysis of given gains: invariant ellipsoids, L(G) and ρ0 (Theorem 2).

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V; readings per the project's ``docs/errata.md``,
errata E10-E20.

Measures, for fixed gains, how far the polytopic model of (16) is valid (max |Gρ| on an
invariant ellipsoid) under the scalings of :data:`ANALYSIS_SCALINGS`.
"""

from __future__ import annotations

import math
import time
from typing import Any

import cvxpy as cp
import numpy as np

from twin.config import (
    CertificationParams,
    ExogenousParams,
    PlantParams,
    ReferenceParams,
    SynthesisParams,
)
from twin.control.gains import Gains
from twin.control.synthesis.lmi import _psd, _solve, _value
from twin.control.synthesis.lmi16 import _sym
from twin.control.synthesis.problem import (
    ACCEPTED_STATUS,
    ANALYSIS_SCALINGS,
    ANALYSIS_VERTICES,
    N_ROW,
    PSI_SQUARED_SUP,
    RAMP_COLUMN,
    T_FLOOR_MARGINS,
    ProblemData,
    problem_data,
)
from twin.plant.model import extended_system, make_plant

__all__ = [
    "ANALYSIS_QUESTIONS",
    "analyse",
    "psi_squared_bound",
]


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
