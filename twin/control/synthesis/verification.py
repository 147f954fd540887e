"""Verification of gains: numpy re-check of (16) and the Hurwitz conditions, the report.

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V; readings per the project's ``docs/errata.md``,
errata E10-E20.

Every accepted solver result is re-verified here with the returned numbers; nothing is
trusted from the solver status alone. numpy only at import (cvxpy is loaded by
:func:`fixed_gains_lmi16` alone): :func:`verify` also re-checks every gains file on load.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from twin.config import (
    PlantParams,
    ReferenceParams,
    RobustBox,
    SynthesisParams,
)
from twin.control.gains import Gains
from twin.control.synthesis.box import box_data, box_lmi_margins, box_vertices, vertex_extended
from twin.control.synthesis.lmi16 import lmi16_matrix
from twin.control.synthesis.problem import (
    ACCEPTED_STATUS,
    D_ROW,
    N_ROW,
    SET_TOLERANCE,
    T_FLOOR_MARGINS,
    _vertex_name,
    _vertices,
    problem_data,
)
from twin.errors import SynthesisError
from twin.plant.model import extended_system, make_plant

__all__ = [
    "check",
    "fixed_gains_lmi16",
    "gain_report",
    "verify",
]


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


def _box_margins(gains: Gains, d, params: SynthesisParams, variables) -> dict[str, float]:
    """Margins of robust gains over the vertices of their box (``info["robust"]``).

    ``box_lmi16``: the smallest -λ_max of (16) over every vertex of the box and saturation
    vertex (it covers every plant of the box, :mod:`.box`); ``box_hurwitz_AK``,
    ``box_hurwitz_AG``, ``box_hurwitz_observer``: the smallest -max Re eig over the vertices.
    The box (fraction, parameters, centre values) is the one stored with the gains, not the
    plant they are loaded on.
    """
    robust = gains.info["robust"]
    box = RobustBox.from_dict(robust["box"])
    vertices = box_vertices({k: float(v) for k, v in robust["center"].items()}, box)
    datas = [box_data(d, v) for v in vertices]
    m = box_lmi_margins(datas, _vertices(params), *variables)
    m1, m2 = np.asarray(gains.design_model.M1), np.asarray(gains.design_model.M2)
    G1 = None if gains.G1 is None else np.asarray(gains.G1, dtype=float)
    worst = {"AK": math.inf, "AG": math.inf if G1 is not None else math.nan,
             "observer": math.inf}
    for v in vertices:
        A, B, _ = vertex_extended(v)
        worst["AK"] = min(worst["AK"], -_max_re(A + np.outer(B, gains.K)))
        if G1 is not None:
            worst["AG"] = min(worst["AG"], -_max_re(A + np.outer(B, G1)))
        worst["observer"] = min(worst["observer"],
                                -_max_re(m1 + np.outer(gains.L_matrix @ B, m2)))
    return {"box_lmi16": float(m.min()), **{f"box_hurwitz_{k}": float(v)
                                             for k, v in worst.items()}}


def _max_re(M: np.ndarray) -> float:
    return float(np.linalg.eigvals(M).real.max())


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
      ``cond_ellipsoid`` 1 - max|Gρ|, ``cond_rho0`` π - V(ρ0);
    - for robust gains (``info["robust"]``), the box margins of :func:`_box_margins`
      (strict): (16) and the Hurwitz conditions at every vertex of the stored box.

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
    if "robust" in gains.info:
        margins.update(_box_margins(gains, d, params, (Q1s, P2, V1s, V2s, V3s)))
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
    import cvxpy as cp

    from twin.control.synthesis.lmi import _solve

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
