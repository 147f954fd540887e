"""Minimum-time moves and planned references of the plant (4) under its physical limits.

Modules: :mod:`.problem` (the convex move problem, horizon search, SCP; the only importer of
cvxpy), :mod:`.bound` (:func:`min_time`), :mod:`.reference` (:func:`plan_reference`,
:func:`check_reference`), :mod:`.sampling` (a plan's knots on the control grid, numpy
only). Names load on first access, so :mod:`.sampling` alone does not import cvxpy. Layer 3
(control): imports :mod:`twin.plant` and :mod:`twin.errors`.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access: the plant (3)/(4), the input saturation |v| <= 1 V of (1) and the velocity bound
|x2| <= x_2d of Sec. V. The paper plans nothing; this package answers two questions it leaves
open:

1. How fast can the plant move at all? :func:`min_time` computes the minimum-time move from
   x0 to the rest state at y = y_d under |v| <= v_max and |x2| <= x2_max. On the grid
   t_k = k·dt with v held over each step the linear part of (4) is exact,

       x_{k+1} = Φ x_k + Γ_B v_k + Γ_C h̄_k,                                (ZOH of eq. (4))

   (:func:`twin.plant.model.step_matrices`), and for a horizon N "is there a v that reaches x_f
   at k = N inside the limits" is a convex feasibility problem; N is bisected (feasibility
   is monotone in N: the rest state is an equilibrium, so a move that arrives early can
   wait). Gravity h = -M g l sin(x1) enters through h̄_k = (h(x1_k) + h(x1_{k+1}))/2
   (trapezoid, second order), linearised around the previous iterate's trajectory:
   sequential convex programming (SCP) until the trajectory stops changing, then the move
   is verified by running the planned voltage through the nonlinear reference engine.
   The SCP bound is a local minimum time of the nonlinear problem (exact for the linear
   plant, gravity off); it is not a certificate that no faster move exists.

2. What should the controller track? :func:`plan_reference` solves the same problem with
   margins (|v| <= margin·v_max so that the feedback keeps authority, on a horizon a stated
   factor above the physical bound) and the smoothest link motion (least squared link jerk),
   and returns r(t), ṙ(t), r̈(t), the planned state and the feedforward voltage on the
   control grid; :func:`check_reference` verifies it against its own constraints at every
   control sample.

Scaling (in physical units these problems solve inaccurately with Clarabel): the solver sees
z = x / s and w = v / v_max with s = [position, speed, position, speed, current] scales,
so every variable is O(1). Only the status ``optimal`` is accepted; ``infeasible`` decides
the bisection; any other status raises :class:`twin.errors.PlanningError`.
"""

import importlib

#: Public names -> the submodule that defines them. Loaded on first access (PEP 562), so that
#: ``twin.control.planning.sampling`` (a shipped plan resampled when a run starts) does not
#: import cvxpy through this package.
_EXPORTS = {
    "MinTimeResult": "bound", "min_time": "bound",
    "SCP_TOLERANCE": "problem", "MoveSolution": "problem", "min_time_discrete": "problem",
    "rest_state": "problem",
    "PlannedReference": "reference", "ReferenceCheck": "reference",
    "check_reference": "reference", "plan_reference": "reference",
    "sample_knots": "sampling",
}


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


__all__ = [
    "SCP_TOLERANCE",
    "MinTimeResult",
    "MoveSolution",
    "PlannedReference",
    "ReferenceCheck",
    "check_reference",
    "min_time",
    "min_time_discrete",
    "plan_reference",
    "rest_state",
    "sample_knots",
]
