"""Solving the synthesis: fixed-V3 (printed) and the bilinear problem by alternating steps.

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V; readings per the project's ``docs/errata.md``,
errata E10-E20. :func:`synthesize` solves LMI (16) (and the set conditions it is
asked to impose) in scaled coordinates, accepts only ``optimal``, converts the variables to
gains in physical units, re-verifies them with numpy (:mod:`.verification`) and attaches the
certification analysis (:mod:`.analysis`).
"""

from __future__ import annotations

import time
from typing import Any

import cvxpy as cp
import numpy as np

from twin.config import (
    ExogenousParams,
    PlantParams,
    ReferenceParams,
    SynthesisParams,
)
from twin.control.gains import PAPER_V3, Gains
from twin.control.synthesis.analysis import analyse
from twin.control.synthesis.lmi import (
    _bound_constraints,
    _psd,
    _solve,
    _value,
    lmi16_matrix,
    set_condition_constraints,
)
from twin.control.synthesis.problem import (
    ACCEPTED_STATUS,
    CLAIM,
    T_FLOOR_MARGINS,
    V3_REGULARISATION,
    VERTICES_16,
    ProblemData,
    _vertices,
    necessary_conditions,
    problem_data,
)
from twin.control.synthesis.verification import check
from twin.errors import ConfigError, SynthesisError
from twin.plant.model import extended_system, make_plant
from twin.versions import dependency_versions

__all__ = [
    "synthesize",
]

# ----------------------------------------------------------------------------------------
# solving
# ----------------------------------------------------------------------------------------
def _step(d: ProblemData, params: SynthesisParams, fixed: dict, *, vertices,
          objective: str = "margin", conditions=(), regularise_v3: bool = False,
          plants: tuple[ProblemData, ...] | None = None,
          observer_bound: float | None = None):
    """One convex problem of (16): the variables not in ``fixed`` (solver coordinates) free.

    ``plants``: the problem data (same solver coordinates as ``d``) of every plant at which
    (16) is imposed, one LMI per plant and saturation vertex; None: ``d`` alone.
    ``observer_bound``: ℓ with [[ℓ² p_min, (V3 B*)ᵀ], [V3 B*, P2]] ⪰ 0 at each of those
    plants, which with P2 ⪰ p_min I gives ‖L B*‖ <= ℓ (‖P2⁻¹v‖² <= vᵀP2⁻¹v / p_min); None:
    no bound.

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
        w = cp.Variable((n, 1))  # V3 = [0, 0, 0, 0, w, 0]: only L B* enters (errata E12)
        v["V3"] = cp.hstack([np.zeros((n, 4)), w, np.zeros((n, 1))])
    else:
        v["V3"] = cp.Variable((n, 6))
    t = cp.Variable()
    cons = _bound_constraints(params, v)
    for dp in (d,) if plants is None else plants:
        for xi, xim in vertices:
            M = lmi16_matrix(dp, v["Q1"], v["P2"], v["V1"], v["V2"], v["V3"], xi, xim, cp)
            M = 0.5 * (M + M.T)  # symmetrise before the LMI constraint
            k = M.shape[0]
            cons.append(M << (t * np.eye(k) if objective == "margin"
                              else -params.margin * np.eye(k)))
    if observer_bound is not None:
        # divided by ℓ (an equivalent LMI): entries of order p_min instead of ℓ² p_min,
        # which Clarabel solved only to optimal_inaccurate
        top = np.array([[max(params.p_min, params.margin)]])
        for dp in (d,) if plants is None else plants:
            vb = cp.reshape(v["V3"] @ dp.B, (n, 1), order="C") / observer_bound
            cons.append(_psd(cp.bmat([[top, vb.T], [vb, v["P2"]]])))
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
    why = (f"; necessary condition (errata E20, V3 B* = 0): 2 tr M1 + n β + 2n sqrt(c a) = "
           f"{blind['lhs']:.4g} must be < 0" if blind["applies"] else "")
    raise SynthesisError(
        f"LMI (16) with {label} is infeasible: solver status {f_status!r} on the feasibility "
        f"problem; min t s.t. (16) <= t I is {vals['t']:+.4g} (status {status!r}), a "
        f"certificate up to the solver tolerance{why}",
        status=f_status if f_status != ACCEPTED_STATUS else "not_strictly_feasible",
        margin=-vals["t"])


def _blmi(d: ProblemData, params: SynthesisParams, history: list,
          plants: tuple[ProblemData, ...] | None = None) -> dict:
    """Mode ``blmi``: V3 free, (16) bilinear (V3 multiplies V2 - V1 in Φ12, errata E18).

    ``plants``: impose (16) at each of these plants (see :func:`_step`); None: ``d`` alone.

    Alternating convex steps, each minimising t s.t. (16) ⪯ t I:

    - step 0: vertex 1 alone (Φ12 = B* M2 there, so jointly convex) with ‖V3‖ regularised
      gives the initial V3;
    - step A: V3 fixed, (Q1, P2, V1, V2) free; step B: V1, V2 fixed, (Q1, P2, V3) free.

    Each step keeps the previous point feasible, so t does not increase. Stops at the first
    t < -margin (strictly feasible), or raises when t stalls or max_iter is reached.
    """
    status, secs, vals = _step(d, params, {}, vertices=(VERTICES_16[0],),
                               regularise_v3=True, plants=plants)
    _record(history, "0", status, secs, vals)
    if vals is None:
        raise _reject("0 (vertex 1)", status, history)
    V3 = vals["V3"]
    vertices = _vertices(params)
    t_b = []
    for _ in range(params.max_iter):
        status, secs, vals = _step(d, params, {"V3": V3}, vertices=vertices,
                                   conditions=params.conditions, plants=plants)
        _record(history, "A", status, secs, vals)
        if vals is None:
            raise _reject("A (V3 fixed)", status, history)
        if vals["t"] < -params.margin:
            return vals
        status, secs, vals = _step(d, params, {"V1": vals["V1"], "V2": vals["V2"]},
                                   vertices=vertices, conditions=params.conditions,
                                   plants=plants)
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
        "source": "twin.control.synthesis",
        "claim": CLAIM,
        "mode": params.mode,
        "status": ACCEPTED_STATUS,
        "solver": params.solver,
        "cvxpy_version": cp.__version__,
        "dependencies": dependency_versions(),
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


