"""The parameter box of the robust synthesis: its vertices, (16) there, and its re-check.

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V, LMI (16) of Theorem 1; readings per the
project's ``docs/errata.md``, errata E10-E20.

Why the vertices suffice (docs/synthesis.md, robust synthesis). For fixed decision variables
(Q1, P2, V1, V2, V3) the matrix of (16) is affine in the plant matrices (A*, B*, C*) (they
enter only through A* Q1, B* V1, B* V2, B* M2, V3 B*, C*, V3 C*). The entries of A, B, C of
eq. (3) are

    K/F, H/F, 1/F, K/J, l_p ψ/J, l_p ψ/L_s, R_s/L_s, 1/L_s,

each a product of at most two of q = (K, H, ψ, R_s, 1/F, 1/J, 1/L_s), every one to the first
power: the map q -> (A, B, C) is multilinear. A parameter box maps onto a box in q (1/p is
monotone), and on a box a multilinear map is the convex combination of its vertex values
with the product weights Π_i (λ_i or 1 - λ_i) (exact multilinear interpolation). Hence the
matrix of (16) at any plant of the box is a convex combination of its values at the 2^k
vertices, and negative definite there when it is at every vertex. No box over the matrix
entries is needed (it would have 2^8 vertices and contain plants the parameter box does
not); the polytope is exact: the convex hull of the plants of the box.

What this covers: (16) for every plant of the box with the observer model equal to that
plant. The controller's observer is built on the nominal model; the mismatch term
L (ΔA* χ̄ + ΔB* u) is not part of (16) (with L structured to its 5th column only the
electrical row of ΔA* and ΔB* enter it): :func:`interior_sample` measures the linear
closed loop with that mismatch on random plants of the box.

numpy only (the re-check on load, :mod:`twin.control.integrity`, runs without cvxpy).
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np

from twin.config import PlantParams, RobustBox
from twin.control.synthesis.lmi16 import lmi16_matrix
from twin.control.synthesis.problem import ProblemData
from twin.errors import ConfigError
from twin.plant.model import eq3_matrices

__all__ = [
    "box_center",
    "box_data",
    "box_lmi_margins",
    "box_vertices",
    "closed_loop_matrix",
    "interior_sample",
    "vertex_extended",
]

#: Fields of :class:`twin.config.PlantParams` that eq. (3)'s A, B, C read.
_EQ3_FIELDS = ("spring_stiffness", "link_inertia", "link_friction", "rotor_inertia",
               "flux_linkage", "resistance", "inductance", "pole_pairs")


def box_center(plant: PlantParams) -> dict[str, float]:
    """The values of eq. (3) of the design plant: the centre of the box (JSON-able)."""
    if plant.variant == "paper":
        raise ConfigError("robust synthesis must use a plant derived from eq. (3) (variant "
                          "table1 or consistent); got variant 'paper' (its printed matrices "
                          "have no parameters to perturb)")
    return {f: float(getattr(plant, f)) for f in _EQ3_FIELDS}


def box_vertices(center: dict[str, float], box: RobustBox) -> list[dict[str, float]]:
    """The 2^k vertices of the box, p = p0 (1 ± f) for each chosen parameter.

    Order: ``itertools.product((-1, +1), repeat=k)`` over ``box.parameters`` (canonical
    order), so vertex 0 has every parameter at its lower end.
    """
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(box.fields)):
        v = dict(center)
        for field, s in zip(box.fields, signs, strict=True):
            v[field] = center[field] * (1.0 + s * box.fraction)
        out.append(v)
    return out


def vertex_extended(values: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A*, B*, C* of (7) for the values of eq. (3) (shapes (6, 6), (6,), (6,))."""
    A, B, C = eq3_matrices(K=values["spring_stiffness"], F=values["link_inertia"],
                           H=values["link_friction"], J=values["rotor_inertia"],
                           kt=values["pole_pairs"] * values["flux_linkage"],
                           R=values["resistance"], L=values["inductance"])
    As = np.zeros((6, 6))
    As[:5, :5] = A
    As[5, 0] = 1.0  # eq. (7): d/dt ∫e = D x - y_d, D = e1
    return As, np.append(B, 0.0), np.append(C, 0.0)


def box_data(d: ProblemData, values: dict[str, float]) -> ProblemData:
    """``d`` with A*, B*, C* of the plant ``values``, in the same solver coordinates T."""
    A, B, C = vertex_extended(values)
    Ti = 1.0 / d.T
    return dataclasses.replace(d, A=Ti[:, None] * A * d.T[None, :], B=Ti * B, C=Ti * C)


def box_lmi_margins(datas: list[ProblemData], vertices, Q1, P2, V1, V2, V3) -> np.ndarray:
    """-λ_max of (16) for every plant (rows) and saturation vertex (columns), numpy.

    Variables in solver coordinates. Shape (len(datas), len(vertices)).
    """
    out = np.empty((len(datas), len(vertices)))
    for i, dv in enumerate(datas):
        for j, (xi, xim) in enumerate(vertices):
            M = lmi16_matrix(dv, Q1, P2, V1, V2, V3, xi, xim, np)
            out[i, j] = -float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())
    return out


def closed_loop_matrix(A, B, A0, B0, K, L, M1, M2) -> np.ndarray:
    """Linear closed loop (no saturation) of a plant (A*, B*) under the DOBC built on (A0, B0).

    With u = K χ̄ - M2 ε̂ (10) and the observer (9) on the nominal model, along the plant
    χ̄' = A* χ̄ + B* (u + M2 ε):

        χ̄' = (A* + B* K) χ̄ - B* M2 ε̂ + B* M2 ε
        ε̂' = L (ΔA + ΔB K) χ̄ + (M1 + L B* M2) ε̂ - L B* M2 ε,   ΔA = A0 - A*, ΔB = B0 - B*,

    (the ℵ̂ and gravity terms left out). Returns the 8 × 8 matrix acting on (χ̄, ε̂); with
    A0 = A*, B0 = B* it is block triangular with eig(A* + B* K) and eig(M1 + L B* M2).
    """
    B, B0, K = np.asarray(B), np.asarray(B0), np.asarray(K)
    M1, M2 = np.asarray(M1), np.asarray(M2)
    L = np.asarray(L)
    top = np.hstack([A + np.outer(B, K), -np.outer(B, M2)])
    bottom = np.hstack([L @ (A0 - A + np.outer(B0 - B, K)), M1 + np.outer(L @ B, M2)])
    return np.vstack([top, bottom])


def interior_sample(gains, center: dict[str, float], box: RobustBox, d: ProblemData,
                    vertices, rng: np.random.Generator, n: int) -> dict[str, Any]:
    """Check robust gains on ``n`` plants drawn uniformly inside the box.

    For each plant: -λ_max of every saturation vertex of (16) with the gains' certificate
    (solver coordinates of ``d``), -max Re eig of A* + B*K, A* + B*G1, M1 + L B* M2, and of
    the closed loop with the nominal observer (:func:`closed_loop_matrix`). Returns the
    worst (smallest) of each over the sample and the number of plants.
    """
    T = d.T
    Q1 = np.linalg.inv(np.asarray(gains.P1, dtype=float))
    P2 = np.asarray(gains.P2, dtype=float)
    K = gains.K
    G1 = np.asarray(gains.G1, dtype=float)
    Lm = gains.L_matrix
    Q1s, V1s = Q1 / np.outer(T, T), (K @ Q1).reshape(1, -1) / T[None, :]
    V2s, V3s = (G1 @ Q1).reshape(1, -1) / T[None, :], P2 @ Lm * T[None, :]
    M1, M2 = np.asarray(gains.design_model.M1), np.asarray(gains.design_model.M2)
    A0, B0, _ = vertex_extended(center)
    worst = {"lmi16": np.inf, "hurwitz_AK": np.inf, "hurwitz_AG": np.inf,
             "hurwitz_observer": np.inf, "closed_loop_nominal_observer": np.inf}
    for _ in range(n):
        values = dict(center)
        for field in box.fields:
            values[field] = center[field] * (1.0 + box.fraction * rng.uniform(-1.0, 1.0))
        dv = box_data(d, values)
        m = box_lmi_margins([dv], vertices, Q1s, P2, V1s, V2s, V3s).min()
        A, B, _ = vertex_extended(values)
        checks = {
            "lmi16": m,
            "hurwitz_AK": -np.linalg.eigvals(A + np.outer(B, K)).real.max(),
            "hurwitz_AG": -np.linalg.eigvals(A + np.outer(B, G1)).real.max(),
            "hurwitz_observer": -np.linalg.eigvals(M1 + np.outer(Lm @ B, M2)).real.max(),
            "closed_loop_nominal_observer": -np.linalg.eigvals(
                closed_loop_matrix(A, B, A0, B0, K, Lm, M1, M2)).real.max(),
        }
        for k, v in checks.items():
            worst[k] = min(worst[k], float(v))
    return {"n": n, "worst_margins": worst}
