"""The planned reference: :func:`plan_reference` and :func:`check_reference`.

See :mod:`twin.control.planning` for the method.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from twin.control.planning.bound import MinTimeResult, min_time
from twin.control.planning.problem import (
    DEFAULT_MAX_DURATION,
    Move,
    MoveSolution,
    gravity_terms,
    resample,
    scp,
    solve_move,
    substeps,
    variable_scales,
)
from twin.control.planning.sampling import sample_knots
from twin.errors import ParameterError, PlanningError
from twin.plant.model import Plant, step_matrices

__all__ = ["PlannedReference", "ReferenceCheck", "check_reference", "plan_reference",
           "sample_knots"]

@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PlannedReference:
    """A smooth move inside margins, sampled on the control grid.

    Sample j is at t_j = j·control_period for j = 0..n (n = horizon / control_period); after
    the horizon the reference stays at the rest state (hold :attr:`x_final` and
    :attr:`v_final`).

    Attributes
    ----------
    t : ndarray, shape (n + 1,)
        Control-grid times. [s]
    r, r_dot, r_ddot : ndarray, shape (n + 1,)
        Link angle reference, its rate and acceleration (r̈ = ẋ2 of (4) along the plan, with
        the planning model's gravity h̄_k held over each planning step). [rad, rad/s, rad/s²]
    states : ndarray, shape (n + 1, 5)
        Planned plant state (r = states[:, 0], ṙ = states[:, 1]).
    voltage : ndarray, shape (n + 1,)
        Feedforward voltage held from t_j (the last entry is v_final). [V]
    jerk : ndarray, shape (n + 1,)
        Link jerk d³r/dt³ along the plan (same model). [rad/s³]
    horizon
        Duration of the move. [s]
    dt
        Planning step. [s]
    control_period
        Spacing of the samples. [s]
    v_limit, x2_limit
        The margined limits the plan was solved under. [V], [rad/s]
    x_final, v_final
        Rest state at y_d and its holding voltage.
    bound
        The minimum-time move under the full limits (its time times the horizon factor,
        rounded up to the planning grid, is the horizon).
    horizon_factor
        Horizon / bound.
    statuses
        Status of every solve of the planned move (after the bound's own).
    iterations
        SCP iterations of the planned move (0 without gravity).
    knots, knot_voltage, knot_gravity : ndarray, shapes (N + 1, 5), (N,), (N,)
        The solved move on the planning grid (what :func:`sample_knots` samples). [SI], [V],
        [N·m]
    rest_gravity
        h at rest at y_d under the planning model (0 when planned without gravity). [N·m]
    """

    t: np.ndarray
    r: np.ndarray
    r_dot: np.ndarray
    r_ddot: np.ndarray
    states: np.ndarray
    voltage: np.ndarray
    jerk: np.ndarray
    horizon: float
    dt: float
    control_period: float
    v_limit: float
    x2_limit: float
    x_final: np.ndarray
    v_final: float
    bound: MinTimeResult
    horizon_factor: float
    statuses: tuple[str, ...]
    iterations: int
    knots: np.ndarray
    knot_voltage: np.ndarray
    knot_gravity: np.ndarray
    rest_gravity: float


def plan_reference(plant: Plant, x0: Sequence[float], y_d: float, *, v_max: float,
                   x2_max: float, dt: float, control_period: float,
                   voltage_margin: float = 0.8, velocity_margin: float = 0.8,
                   horizon_factor: float = 1.25, gravity: bool | None = None,
                   bound: MinTimeResult | None = None,
                   max_duration: float = DEFAULT_MAX_DURATION) -> PlannedReference:
    """A smooth reference move from ``x0`` to rest at ``y_d`` inside margined limits.

    Solves, on the horizon ceil(horizon_factor · N_b) where N_b is the minimum-time horizon
    under the full limits (:func:`min_time`, the physical bound), the move of least squared
    link jerk (plus a small voltage-rate term) under the margined limits
    |v| <= voltage_margin·v_max, |x2| <= velocity_margin·x2_max; gravity by SCP at that
    fixed horizon, linearised first about the bound's trajectory. The plan is then sampled
    on the control grid by exact ZOH sub-steps of the planning model.

    Parameters
    ----------
    voltage_margin, velocity_margin
        Fractions of v_max and x2_max the plan may use (0 < margin <= 1); the rest is the
        feedback's authority.
    horizon_factor
        Horizon over the physical minimum time (>= 1). The margins need room: the plan is
        infeasible (PlanningError) when the factor is too small for them.
    control_period
        Spacing of the returned samples; dt must be an integer multiple of it. [s]
    bound
        The physical bound if already computed (:func:`min_time` of the same request);
        its dt must equal ``dt``.

    Other parameters are those of :func:`min_time`.
    """
    for name, value, lo in (("voltage_margin", voltage_margin, 0.0),
                            ("velocity_margin", velocity_margin, 0.0)):
        if not (math.isfinite(value) and lo < value <= 1.0):
            raise ParameterError(f"{name} must be in (0, 1]; got {value}")
    if not (math.isfinite(horizon_factor) and horizon_factor >= 1.0):
        raise ParameterError(f"horizon_factor must be >= 1; got {horizon_factor}")
    substeps(dt, control_period, "control_period")  # dt must be a multiple of it
    v_lim, x2_lim = v_max * voltage_margin, x2_max * velocity_margin
    if bound is None:
        bound = min_time(plant, x0, y_d, v_max=v_max, x2_max=x2_max, dt=dt, gravity=gravity,
                         verify=False, max_duration=max_duration)
    elif bound.dt != dt or bound.v_max != v_max or bound.x2_max != x2_max:
        raise ParameterError(f"bound must be the bound of this request (dt {dt:g} s, v_max "
                             f"{v_max:g} V, x2_max {x2_max:g} rad/s); got dt {bound.dt:g} s, "
                             f"v_max {bound.v_max:g} V, x2_max {bound.x2_max:g} rad/s")
    use_gravity = bound.gravity
    x0 = np.asarray(x0, dtype=float)
    n = math.ceil(horizon_factor * bound.n_steps - 1e-9)
    steps = step_matrices(plant, dt)
    limit = np.array([math.inf, x2_lim, math.inf, math.inf, math.inf])
    move = Move(steps=steps, x0=x0, x_final=bound.x_final, v_max=v_lim, state_limit=limit,
                 scale=variable_scales(plant, x0, bound.x_final, v_lim, x2_lim),
                 gravity_torque=plant.gravity_torque if use_gravity else 0.0)
    log: list[MoveSolution] = []
    x1_bar = resample(bound.states[:, 0], n) if use_gravity else None
    z2 = bound.states[:, 1] / move.scale[1]
    w = bound.voltage / v_lim
    norms = (max(float(np.sum(np.diff(z2, 2) ** 2)), 1e-12),
             max(float(np.sum(np.diff(w) ** 2)), 1e-12))
    hint = (f"horizon_factor must leave room for the margins (voltage_margin "
            f"{voltage_margin:g}, velocity_margin {velocity_margin:g}) over the bound "
            f"{bound.time:.4g} s; got {horizon_factor:g}")
    try:
        sol = solve_move(move, n, x1_bar=x1_bar, objective="smooth", norms=norms)
    except PlanningError as e:
        raise PlanningError(f"{hint} (solver: {e})", status=e.status) from e
    log.append(sol)
    if not sol.feasible:
        raise PlanningError(f"{hint} (the planned move is {sol.status})", status=sol.status)
    iterations = 0
    if use_gravity:
        n, sol, iterations, _ = scp(move, sol, n, n, log, objective="smooth", norms=norms,
                                     fixed_horizon=True)
    a, b, c = gravity_terms(move, sol.states[:, 0] if use_gravity else None, n)
    hbar = a + b * sol.states[:-1, 0] + c * sol.states[1:, 0]
    h_rest = -move.gravity_torque * math.sin(y_d)  # eq. (4)
    fine, voltage, r_ddot, jerk = sample_knots(plant, sol.states, sol.voltage, hbar, dt=dt,
                                               control_period=control_period,
                                               v_final=bound.v_final, h_rest=h_rest)
    return PlannedReference(
        t=np.arange(fine.shape[0]) * control_period, r=fine[:, 0].copy(),
        r_dot=fine[:, 1].copy(), r_ddot=r_ddot, states=fine, voltage=voltage, jerk=jerk,
        knots=sol.states, knot_voltage=sol.voltage, knot_gravity=hbar, rest_gravity=h_rest,
        horizon=n * dt, dt=dt,
        control_period=control_period, v_limit=v_lim, x2_limit=x2_lim, x_final=bound.x_final,
        v_final=bound.v_final, bound=bound,
        horizon_factor=horizon_factor, statuses=tuple(s.status for s in log),
        iterations=iterations,
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class ReferenceCheck:
    """How a planned reference meets its own constraints (positive excess = violated).

    Attributes
    ----------
    voltage_excess
        max_j |v_j| - v_limit over the control samples. [V]
    velocity_excess
        max_j |ṙ_j| - x2_limit. [rad/s]
    terminal_error
        max |x_n - x_final| over the state components at the horizon (mixed units, each
        component in its SI unit).
    dynamics_residual
        max_j |r̈_j - (ṙ_{j+1} - ṙ_{j-1})/(2T)| relative to max|r̈|: r̈ is the derivative
        of ṙ along the samples (central difference, second order in T). Taken inside the
        planning steps: at a knot r̈ jumps with the held gravity term h̄_k (by C_2·Δh̄).
    """

    voltage_excess: float
    velocity_excess: float
    terminal_error: float
    dynamics_residual: float

    def ok(self, *, limit_tol: float, terminal_tol: float, dynamics_tol: float) -> bool:
        """True when every excess and error is within its tolerance."""
        return (self.voltage_excess <= limit_tol and self.velocity_excess <= limit_tol
                and self.terminal_error <= terminal_tol
                and not self.dynamics_residual > dynamics_tol)  # nan: no step interior


def check_reference(ref: PlannedReference) -> ReferenceCheck:
    """Check ``ref`` against its own constraints at every control sample."""
    T = ref.control_period
    central = (ref.r_dot[2:] - ref.r_dot[:-2]) / (2.0 * T)
    scale = max(float(np.max(np.abs(ref.r_ddot))), 1e-12)
    sub = round(ref.dt / T)
    inside = (np.arange(1, ref.r.size - 1) % sub) != 0  # central difference within a step
    residual = np.abs(ref.r_ddot[1:-1] - central)[inside]
    return ReferenceCheck(
        voltage_excess=float(np.max(np.abs(ref.voltage)) - ref.v_limit),
        velocity_excess=float(np.max(np.abs(ref.r_dot)) - ref.x2_limit),
        terminal_error=float(np.max(np.abs(ref.states[-1] - ref.x_final))),
        dynamics_residual=float(np.max(residual)) / scale if residual.size else math.nan,
    )
