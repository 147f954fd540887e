"""Robust synthesis: LMI (16) with one set of decision variables at every vertex of a box.

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V, LMI (16) of Theorem 1; readings per the
project's ``docs/errata.md``, errata E10-E20.

Departs from (16) as printed: (16) is imposed at the 2^k vertices of a box of plant
parameters (:class:`twin.config.RobustBox`) with common Q1, P2, V1, V2, V3, so that the
gains satisfy (16) for every plant of the box (:mod:`.box` says why the vertices suffice).
The paper designs for one plant; selectable by ``twin synthesize --robust FRACTION``.

Reading G1 = K (V2 = V1). At saturation vertex 2 of (16) Φ11 = sym(A* Q1 + B* V2) + β Q1
and Φ12 = B* M2 + (V3 B* (V2 - V1))ᵀ: with V2 = V1 the vertex-2 matrix *equals* the
vertex-1 matrix. Vertex 1 does not contain V2 at all, so every solution of (16) at vertex
1 becomes a solution at both vertices with V2 := V1, and every solution at both vertices
solves vertex 1: (16) is feasible iff its vertex-1 LMI is, which is jointly an LMI in
(Q1, P2, V1, V3) with V3 free (no bilinear term, no alternating scheme). The price is in
the polytopic model of the saturation, whose slab L(G) becomes |K χ̄ + M2 e_ε| <= 1; the
default design imposes no set condition on it (docs/synthesis.md), and the robust
synthesis refuses set conditions.

The method is constraint generation. (16) at a subset S of the vertices is a relaxation of
(16) at all of them, so

- a solution on S is accepted only when numpy finds (16) negative definite, with the
  strictness margin, at *every* vertex and both saturation vertices (else the worst
  vertices join S and the solve repeats);
- infeasibility on S is infeasibility of the box, and by the reading above of (16) at
  both saturation vertices with any G1 (and any observer gain): the certificate is
  min t s.t. (16) at vertex 1 ⪯ t I at every plant of S without :data:`OBSERVER_BOUND`,
  solved with status ``optimal``, t* > margin.

:func:`largest_box` bisects on the fraction.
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
    RobustBox,
    SynthesisParams,
)
from twin.control.gains import Gains
from twin.control.synthesis.analysis import analyse
from twin.control.synthesis.box import (
    box_center,
    box_data,
    box_lmi_margins,
    box_vertices,
    interior_sample,
    vertex_extended,
)
from twin.control.synthesis.problem import (
    ACCEPTED_STATUS,
    CLAIM,
    VERTICES_16,
    ProblemData,
    necessary_conditions,
    problem_data,
)
from twin.control.synthesis.solve import _gains, _step
from twin.control.synthesis.verification import check
from twin.errors import ConfigError, SynthesisError
from twin.plant.model import extended_system, make_plant
from twin.versions import dependency_versions

__all__ = [
    "INITIAL_VERTICES",
    "INTERIOR_SAMPLE",
    "MAX_ROUNDS",
    "OBSERVER_BOUND",
    "ROBUST_CLAIM",
    "VERTICES_PER_ROUND",
    "largest_box",
    "relaxation_certificate",
    "synthesize_robust",
]

#: Vertices in the first subset S: the worst ones for the nominal design (measured: 2-6
#: vertices are active at the solution, so a handful starts close to it).
INITIAL_VERTICES = 4
#: Vertices added to S per round (the worst violated ones).
VERTICES_PER_ROUND = 4
#: Rounds of constraint generation before giving up (S then holds <= 4 + 4·12 vertices).
MAX_ROUNDS = 12
#: Bound ℓ on the observer gain ‖L B*‖ at every imposed plant [1/s]. Without it the robust
#: optimum put an observer pole at -6.8e5 1/s (L B* ~ 3e5), which the 10 kHz forward-Euler
#: observer cannot integrate (|1 + λT| = 67); 1000 keeps |λ| T below ~0.1·‖M2‖ at T = 1e-4 s
#: (the shipped nominal AH gain has ‖L B*‖ = 187).
OBSERVER_BOUND = 1000.0
#: Random plants inside the box checked with numpy after a solve, seed 0 (recorded).
INTERIOR_SAMPLE = 500
ROBUST_CLAIM = ("robust (16)-verified: numpy re-checked (16) at every vertex of the parameter "
                "box (which covers every plant of the box: the matrices of (16) are "
                "multilinear in K, H, psi, R_s, 1/F, 1/J, 1/L_s) and the Hurwitz conditions; "
                "the nominal observer's model mismatch is not part of (16); NOT Theorem-2 "
                "certified")


def relaxation_certificate(d: ProblemData, params: SynthesisParams,
                           plants: list[ProblemData]) -> dict[str, Any]:
    """min t s.t. (16) at saturation vertex 1 ⪯ t I at every plant of ``plants``, V3 free.

    Jointly convex (an LMI), and a relaxation of (16) at both saturation vertices: t* > margin
    with status ``optimal`` proves that no common decision variables, whatever G1, satisfy
    (16) at these plants (nor, a fortiori, on any box that contains them). Same bounds as
    the synthesis (gain bounds, Q1 ⪰ q_min I, P2 ⪰ p_min I) but without
    :data:`OBSERVER_BOUND`: the verdict holds for every observer gain.
    """
    status, secs, vals = _step(d, params, {}, vertices=(VERTICES_16[0],), plants=plants)
    t = None if vals is None else vals["t"]
    return {"status": status, "seconds": secs, "t": t, "plants": len(plants),
            "proves_infeasible": status == ACCEPTED_STATUS and t is not None
            and t > params.margin}


def _solver_variables(vals: dict) -> tuple:
    return tuple(vals[k] for k in ("Q1", "P2", "V1", "V2", "V3"))


def _robust_step(d: ProblemData, params: SynthesisParams, plants: tuple[ProblemData, ...],
                 history: list, step: str) -> dict | None:
    """min t + 1e-3 ‖V3‖_F s.t. (16) at vertex 1 ⪯ t I at ``plants``; V2 := V1 (G1 = K)."""
    status, secs, vals = _step(d, params, {}, vertices=(VERTICES_16[0],),
                               regularise_v3=True, plants=plants,
                               observer_bound=OBSERVER_BOUND)
    history.append({"step": step, "status": status, "seconds": secs,
                    "t": None if vals is None else vals["t"]})
    if vals is None:
        raise SynthesisError(f"robust synthesis step {step} ended with solver status "
                             f"{status!r} (only {ACCEPTED_STATUS!r} is accepted)",
                             status=status)
    vals["V2"] = vals["V1"].copy()  # the reading G1 = K (module docstring)
    return vals


def _solve_box(d: ProblemData, params: SynthesisParams, datas: list[ProblemData],
               history: list, initial: list[int]) -> tuple[dict | None, dict]:
    """Constraint generation over the vertices ``datas``; returns (values or None, record)."""
    active = list(dict.fromkeys(initial))
    rounds = []
    for r in range(MAX_ROUNDS):
        plants = tuple(datas[i] for i in active)
        try:
            vals = _robust_step(d, params, plants, history, f"round {r + 1}")
        except SynthesisError as e:  # e.g. optimal_inaccurate: ask the plain min-t problem
            cert = relaxation_certificate(d, params, list(plants))
            history.append({"step": "certificate", "status": cert["status"],
                            "seconds": cert["seconds"], "t": cert["t"]})
            rounds.append({"active": list(active), "failed": e.status})
            return None, {"rounds": rounds, "active": active, "certificate": cert,
                          "message": f"round {r + 1} ended {e.status!r}"}
        if not vals["t"] < -params.margin:
            # not strictly feasible on S: the solver's verdict without the regulariser
            cert = relaxation_certificate(d, params, list(plants))
            history.append({"step": "certificate", "status": cert["status"],
                            "seconds": cert["seconds"], "t": cert["t"]})
            rounds.append({"active": list(active), "t": vals["t"]})
            return None, {"rounds": rounds, "active": active, "certificate": cert,
                          "message": f"min t = {vals['t']:+.4g} on {len(active)} vertices"}
        m = box_lmi_margins(datas, VERTICES_16, *_solver_variables(vals))
        worst = m.min(axis=1)
        rounds.append({"active": list(active), "t": vals["t"],
                       "worst_margin": float(worst.min()), "worst_vertex": int(worst.argmin())})
        if worst.min() > params.margin:
            return vals, {"rounds": rounds, "active": active, "margins": m}
        new = [int(i) for i in np.argsort(worst) if worst[i] <= params.margin
               and int(i) not in active][:VERTICES_PER_ROUND]
        if not new:  # the active vertices hold with t < -margin; numpy and solver disagree
            raise SynthesisError("robust synthesis: only vertices already imposed are "
                                 "violated; the solver and numpy disagree",
                                 status="inconsistent")
        active += new
    return None, {"rounds": rounds, "active": active, "certificate": None,
                  "message": f"no verified solution after {MAX_ROUNDS} rounds"}


def _initial_vertices(d: ProblemData, params: SynthesisParams, datas: list[ProblemData],
                      history: list) -> list[int]:
    """The :data:`INITIAL_VERTICES` worst vertices for the nominal solution of (16)."""
    vals = _robust_step(d, params, (d,), history, "nominal")
    m = box_lmi_margins(datas, VERTICES_16, *_solver_variables(vals)).min(axis=1)
    return [int(i) for i in np.argsort(m)[:INITIAL_VERTICES]]


def synthesize_robust(plant: PlantParams, model: ExogenousParams, box: RobustBox,
                      params: SynthesisParams | None = None, *,
                      reference: ReferenceParams | None = None,
                      x0=(2.0, -2.0, -3.0, 0.0, 0.0), name: str | None = None) -> Gains:
    """Synthesize K, L, G1 satisfying (16) at every vertex of ``box`` around ``plant``.

    Parameters as :func:`twin.control.synthesis.synthesize` (mode ``blmi``, V3 free, no
    set conditions; G1 = K, module docstring), plus the box. The result's
    ``info["robust"]`` records the box (fraction, parameters, centre values), the number of
    vertices, the worst vertex margin of (16) and its vertex, the rounds of constraint
    generation and the check on :data:`INTERIOR_SAMPLE` random interior plants;
    ``info["margins"]`` holds the box margins of :func:`twin.control.synthesis.verify` too.

    Raises
    ------
    SynthesisError
        ``status="infeasible_box"`` with the relaxation certificate (t* > 0) in the
        message, ``"not_found"`` when the alternating scheme failed but infeasibility is not
        proven, or a failed numpy verification.
    ConfigError
        A mode other than ``blmi`` or the ``paper`` plant variant.
    """
    params = SynthesisParams() if params is None else params
    reference = ReferenceParams() if reference is None else reference
    if params.mode != "blmi":
        raise ConfigError(f"synthesis.mode must be 'blmi' (V3 free) for a robust synthesis; "
                          f"got {params.mode!r}")
    if params.conditions:
        raise ConfigError("synthesis.conditions must be empty for a robust synthesis (the "
                          f"reading G1 = K changes the slab L(G)); got {list(params.conditions)}")
    start = time.perf_counter()
    center = box_center(plant)
    d = problem_data(plant, model, params, reference, x0)
    ext = extended_system(make_plant(plant))
    pre = necessary_conditions(model, params, None, float(ext.B[4]))
    if not pre["any_v3"]["holds"]:
        raise SynthesisError("(16) is infeasible for every V3 already on the nominal plant "
                             "(necessary condition any_v3 fails)", status="precheck_any_v3")
    vertices = box_vertices(center, box)
    datas = [box_data(d, v) for v in vertices]
    history: list[dict] = []
    initial = _initial_vertices(d, params, datas, history)
    vals, record = _solve_box(d, params, datas, history, initial)
    spent = time.perf_counter() - start
    label = (f"box ±{100 * box.fraction:g} % on {', '.join(box.parameters)} "
             f"({len(vertices)} vertices)")
    if vals is None:
        cert = record["certificate"]
        if cert is not None and cert["proves_infeasible"]:
            raise SynthesisError(
                f"robust (16) on the {label} is infeasible: the convex relaxation (saturation "
                f"vertex 1 at {cert['plants']} of its vertices, V3 free) has min t = "
                f"{cert['t']:+.4g} > 0 with status {cert['status']!r}, a certificate up to "
                f"the solver tolerance ({spent:.1f} s)", status="infeasible_box",
                margin=-cert["t"])
        why = ("" if cert is None else f"; the relaxation is not a certificate (status "
               f"{cert['status']!r}, t = {cert['t']})")
        raise SynthesisError(f"robust (16) on the {label}: no solution found "
                             f"({record['message']}){why} ({spent:.1f} s)",
                             status="not_found")
    margins = record["margins"]
    worst = int(margins.min(axis=1).argmin())
    robust_info = {
        "box": box.to_dict(),
        "center": center,
        "n_vertices": len(vertices),
        "worst_vertex_margin": float(margins.min()),
        "worst_vertex": worst,
        "worst_vertex_values": vertices[worst],
        "vertex_margins_by_saturation_vertex": margins.min(axis=0).tolist(),
        "reading": "G1 = K (V2 = V1): saturation vertex 2 of (16) equals vertex 1",
        "observer_bound": OBSERVER_BOUND,
        "active_vertices": record["active"],
        "rounds": record["rounds"],
    }
    info: dict[str, Any] = {
        "source": "twin.control.synthesis.robust",
        "claim": CLAIM,
        "mode": params.mode,
        "status": ACCEPTED_STATUS,
        "solver": params.solver,
        "cvxpy_version": cp.__version__,
        "dependencies": dependency_versions(),
        "iterations": len(history),
        "history": history,
        "t": None,
        "solve_time_s": sum(h["seconds"] for h in history),
        "necessary_conditions": pre,
        "synthesis_params": params.to_dict(),
        "plant": {"variant": plant.variant, "gravity": plant.gravity},
        "reference": {"y_d": reference.y_d, "x2d": reference.x2d,
                      "ramp_rate": reference.ramp_rate},
        "x0": [float(v) for v in x0],
        "scaling": d.T.tolist(),
        "robust": robust_info,
    }
    case = name or f"robust-{model.name}"
    gains = _gains(d, vals, model, params, case, d.level if params.conditions else None,
                   info)
    ver = check(gains, plant, params, reference=reference, x0=x0)
    info["claim"] = ROBUST_CLAIM
    info["margins"] = ver["margins"]
    info["verification"] = {"passed": ver["passed"], "measured": ver["measured"],
                            "eigenvalues": ver["eigenvalues"]}
    robust_info["max_observer_gain_on_vertices"] = max(
        float(np.linalg.norm(gains.L_matrix @ vertex_extended(v)[1])) for v in vertices)
    sample = interior_sample(gains, center, box, d, VERTICES_16,
                             np.random.default_rng(0), INTERIOR_SAMPLE)
    robust_info["interior_sample"] = {"seed": 0, **sample}
    bad = {k: v for k, v in sample["worst_margins"].items()
           if k != "closed_loop_nominal_observer" and not v > 0.0}
    if bad:
        k = next(iter(bad))
        raise SynthesisError(f"robust gains failed the interior sample: {k} margin "
                             f"{bad[k]:.4g} (must be > 0)", status=f"interior_{k}",
                             margin=bad[k])
    if params.certification is not None:
        info["certification"] = analyse(gains, plant, reference=reference, x0=x0,
                                        cert=params.certification)
    info["total_time_s"] = time.perf_counter() - start
    return gains


def largest_box(plant: PlantParams, model: ExogenousParams, parameters: tuple[str, ...],
                params: SynthesisParams | None = None, *, hi: float = 0.2,
                tol: float = 0.01, reference: ReferenceParams | None = None,
                x0=(2.0, -2.0, -3.0, 0.0, 0.0)) -> dict[str, Any]:
    """Bisect on the fraction for the largest box on ``parameters`` that gives gains.

    Starts with ``hi`` (returned at once when feasible) and halves [0, hi] until the bracket
    is narrower than ``tol``. Returns ``feasible`` (largest fraction with verified gains,
    0.0 when none was found), ``infeasible`` (smallest fraction tried that failed) and its
    status (``infeasible_box`` = proven, ``not_found`` = not proven), every trial and the
    gains at ``feasible`` (or None).
    """
    trials = []
    best: Gains | None = None

    def attempt(f: float) -> bool:
        nonlocal best
        t0 = time.perf_counter()
        try:
            g = synthesize_robust(plant, model, RobustBox(fraction=f, parameters=parameters),
                                  params, reference=reference, x0=x0)
        except SynthesisError as e:
            trials.append({"fraction": f, "status": e.status,
                           "seconds": time.perf_counter() - t0})
            return False
        trials.append({"fraction": f, "status": "feasible",
                       "worst_vertex_margin": g.info["robust"]["worst_vertex_margin"],
                       "seconds": time.perf_counter() - t0})
        best = g
        return True

    if attempt(hi):
        return {"parameters": list(parameters), "feasible": hi, "infeasible": None,
                "infeasible_status": None, "trials": trials, "gains": best}
    lo, up = 0.0, hi
    while up - lo > tol:
        mid = 0.5 * (lo + up)
        if attempt(mid):
            lo = mid
        else:
            up = mid
    status = next(t["status"] for t in trials if t["fraction"] == up)
    return {"parameters": list(parameters), "feasible": lo, "infeasible": up,
            "infeasible_status": status, "trials": trials, "gains": best}
