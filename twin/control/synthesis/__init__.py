"""Gain synthesis: LMI (16) of Theorem 1, (29) and (30) of Theorem 2 and the polytopic
validity condition, solved with cvxpy + Clarabel; every accepted solution re-verified with
numpy. This package is the only place in `twin` that
imports cvxpy.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access, Sec. III-V; readings per the project's ``docs/errata.md``, errata E10-E20.
Symbols: χ̄ = [x; ∫e] (6), ρ = [χ̄; e_ε] (6 + n_ε), K = [K_P, K_I] = V1 Q1⁻¹, L = P2⁻¹ V3,
G1 = V2 Q1⁻¹, P1 = Q1⁻¹.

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

Departures from (16) as printed, each a parameter of :class:`twin.config.SynthesisParams`:
row 1 column 4 is C* (printed V3 C*, dimensionally wrong, errata E19); ϑ_i read as vertex
weights, one LMI per vertex (errata E17); the "+Q1", "+P2" decay made β; the ϖ1 column c̄ is
C̄ (printed), 0 or the ramp column of error coordinates; V3 may be fixed (printed), given, or
free (the bilinear problem, solved by alternating convex steps). The solve runs in scaled
coordinates χ̄ = T χ̄_s (an exact congruence; physical units can give inaccurate solves).

Claims. A result of :func:`synthesize` is "(16)-verified": numpy finds every vertex matrix of
(16) negative definite and A* + B*K, A* + B*G1, M1 + L B* M2 Hurwitz with the returned
numbers. It is *not* Theorem-2 certified: (16) holds only where the polytopic model is valid
(the ellipsoid inside L(G)), which the default design does not impose and the analysis of
:func:`analyse` measures to fail (max |Gρ| on an invariant ellipsoid is 8-17, not <= 1).

Modules: :mod:`.problem` (problem data, scalings, constants, pre-checks), :mod:`.lmi` (the
LMIs as cvxpy or numpy expressions, the solver call), :mod:`.solve` (:func:`synthesize`),
:mod:`.verification` (numpy re-check, :func:`gain_report`), :mod:`.analysis` (:func:`analyse`),
:mod:`.box` (the parameter box of the robust synthesis: vertices, re-check; numpy) and
:mod:`.robust` (:func:`synthesize_robust`, :func:`largest_box`: (16) at every vertex).
This package re-exports their public API. Layer 3 (control): it may import :mod:`twin.config`,
:mod:`twin.plant` and :mod:`twin.control`, never :mod:`twin.sim` or above.
"""

import importlib

#: Public name -> defining module. Loaded on first access (PEP 562), so that the numpy-only
#: modules (:mod:`.problem`, :mod:`.verification`, :mod:`.lmi16`) import without cvxpy: the
#: gains re-check on load (:mod:`twin.control.integrity`) runs on the simulate path.
_EXPORTS = {
    "analyse": "analysis",
    "lmi16_matrix": "lmi16",
    "ACCEPTED_STATUS": "problem",
    "CLAIM": "problem",
    "ProblemData": "problem",
    "necessary_conditions": "problem",
    "problem_data": "problem",
    "synthesize": "solve",
    "synthesize_robust": "robust",
    "largest_box": "robust",
    "relaxation_certificate": "robust",
    "box_vertices": "box",
    "interior_sample": "box",
    "check": "verification",
    "fixed_gains_lmi16": "verification",
    "gain_report": "verification",
    "verify": "verification",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "ACCEPTED_STATUS",
    "CLAIM",
    "ProblemData",
    "analyse",
    "box_vertices",
    "check",
    "fixed_gains_lmi16",
    "gain_report",
    "interior_sample",
    "largest_box",
    "lmi16_matrix",
    "necessary_conditions",
    "problem_data",
    "relaxation_certificate",
    "synthesize",
    "synthesize_robust",
    "verify",
]
