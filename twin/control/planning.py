"""Minimum-time moves and planned references of the plant (4) under its physical limits.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access: the plant (3)/(4), the input saturation |v| <= 1 V of (1) and the velocity bound
|x2| <= x_2d of Sec. V. The paper plans nothing; this module answers two questions it leaves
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

Scaling (cvxpy FACTS: physical units give inaccurate solves): the solver sees
z = x / s and w = v / v_max with s = [position, speed, position, speed, current] scales,
so every variable is O(1). Only the status ``optimal`` is accepted; ``infeasible`` decides
the bisection; any other status raises :class:`twin.errors.PlanningError`.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import cvxpy as cp
import numpy as np

from twin.errors import ConfigError, ParameterError, PlanningError
from twin.plant.model import N_STATE, Plant, StepMatrices, make_plant, step_matrices

__all__ = [
    "MinTimeResult",
    "MoveSolution",
    "PlannedReference",
    "ReferenceCheck",
    "check_reference",
    "min_time",
    "min_time_discrete",
    "plan_reference",
    "rest_state",
]

#: The only solver status taken as an answer (cvxpy FACTS: never trust another).
ACCEPTED_STATUS = cp.OPTIMAL
#: Solver of every problem here (conic, interior point; accurate on the scaled problem).
SOLVER = cp.CLARABEL
#: SCP stops when the link-angle trajectory changes by less than this between iterations.
#: [rad] 1e-6 rad is far below the 2 % settling band (0.5 rad) and the discretisation error
#: of the gravity term (1e-4 rad at 10 ms), and well above the solver's equality accuracy
#: on the scaled problem (~1e-8 of 25 rad).
SCP_TOLERANCE = 1e-6
#: The SCP's horizon search stops at this multiple of the horizon without gravity: a
#: linearisation that needs more is taken as failed (its linearised h grows without bound
#: with x1 - x̄ while the true |h| <= M g l, so far from the answer it can make every
#: horizon infeasible; measured at v_max = 0.8 V on the default move, where a gravity
#: continuation in steps of λ·M g l also stalled at λ = 0.2).
SCP_HORIZON_GROWTH = 2.0
#: Iteration cap of the SCP; measured convergence takes 4-6 iterations on the default move.
SCP_MAX_ITERATIONS = 25
#: Longest horizon the search tries before calling a move infeasible. [s]
DEFAULT_MAX_DURATION = 600.0
#: Physics step of the verification run on the reference engine. [s]
VERIFY_DT = 1e-4
#: Weight of the voltage-rate term against the link-jerk term in the planned reference's
#: objective (each normalised by its value on the minimum-time move; a small weight keeps v
#: from chattering without changing the link motion visibly).
VOLTAGE_RATE_WEIGHT = 1e-2


# ----------------------------------------------------------------------------------------
# the plant's rest state
# ----------------------------------------------------------------------------------------
def rest_state(plant: Plant, y_d: float) -> tuple[np.ndarray, float]:
    """Rest state x_f at y = y_d and the voltage v_f that holds it.

    Solves 0 = A x_f + B v_f + C h(y_d) of (4) with x1 = y_d, x2 = x4 = 0 for the motor
    angle x3, the current x5 and v_f. For the physical plants (eq. (3)):
    x3 = y_d + M g l sin(y_d)/K, x5 = M g l sin(y_d)/(l_p ψ), v_f = R_s x5.

    Returns
    -------
    x_final : ndarray, shape (5,)
        [y_d, 0, x3, 0, x5]. [rad, rad/s, rad, rad/s, A]
    v_final
        Holding voltage. [V]
    """
    A, B, C = np.asarray(plant.A), np.asarray(plant.B), np.asarray(plant.C)
    rhs = -(A[:, 0] * y_d + C * plant.h(y_d))
    M = np.column_stack([A[:, 2], A[:, 4], B])  # unknowns x3, x5, v
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    residual = float(np.max(np.abs(M @ sol - rhs)))
    if residual > 1e-9 * max(1.0, float(np.max(np.abs(rhs)))):
        raise ConfigError(f"plant must have a rest state at y = y_d; got residual {residual:.3g}")
    x_final = np.array([y_d, 0.0, sol[0], 0.0, sol[1]])
    return x_final, float(sol[2])


# ----------------------------------------------------------------------------------------
# one convex problem on a fixed horizon
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MoveSolution:
    """One solve of the move problem on a fixed horizon.

    Attributes
    ----------
    status
        cvxpy status string.
    states : ndarray, shape (n_steps + 1, n) or None
        Planned x_k at t_k = k·dt (None unless ``status`` is optimal).
    voltage : ndarray, shape (n_steps,) or None
        Planned v_k held over [t_k, t_k+1). [V]
    solve_time
        Wall time of the solve (problem construction included). [s]
    """

    status: str
    states: np.ndarray | None
    voltage: np.ndarray | None
    solve_time: float

    @property
    def feasible(self) -> bool:
        """True when the solver returned the accepted status."""
        return self.status == ACCEPTED_STATUS


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _Move:
    """The data of a move problem (all arrays in physical units)."""

    steps: StepMatrices
    x0: np.ndarray
    x_final: np.ndarray
    v_max: float
    state_limit: np.ndarray  # |x_i| <= state_limit[i] (inf: no bound)
    scale: np.ndarray
    gravity_torque: float = 0.0


def _gravity_terms(m: _Move, x1_bar: np.ndarray | None, n_steps: int):
    """Affine h̄_k = a_k + b_k x1_k + c_k x1_{k+1} (trapezoid h, linearised about x̄1).

    h(x1) ≈ -M g l [sin x̄ + cos x̄ (x1 - x̄)], eq. (4), at both ends of step k.
    """
    if m.gravity_torque == 0.0 or x1_bar is None:
        zeros = np.zeros(n_steps)
        return zeros, zeros, zeros
    mgl = m.gravity_torque
    alpha = -mgl * (np.sin(x1_bar) - x1_bar * np.cos(x1_bar))
    beta = -mgl * np.cos(x1_bar)
    return 0.5 * (alpha[:-1] + alpha[1:]), 0.5 * beta[:-1], 0.5 * beta[1:]


def _solve_move(m: _Move, n_steps: int, *, x1_bar: np.ndarray | None = None,
                objective: str = "energy",
                norms: tuple[float, float] = (1.0, 1.0)) -> MoveSolution:
    """Solve the move on ``n_steps`` steps in scaled variables z = x/s, w = v/v_max.

    ``objective``: ``"energy"`` minimises Σ w² (any feasible move; the minimum-energy one
    makes the answer unique, which the SCP needs), ``"smooth"`` minimises the squared link
    jerk (second difference of x2) plus a small voltage-rate term, each divided by its
    ``norms`` entry.
    """
    n = m.x0.size
    s = m.scale
    Phi = np.asarray(m.steps.Phi) * (1.0 / s)[:, None] * s[None, :]
    gB = np.asarray(m.steps.Gamma_B) * m.v_max / s
    gC = np.asarray(m.steps.Gamma_C) / s
    a, b, c = _gravity_terms(m, x1_bar, n_steps)
    Z = cp.Variable((n_steps + 1, n))
    w = cp.Variable(n_steps)
    rhs = Z[:-1] @ Phi.T + cp.reshape(w, (n_steps, 1), order="C") @ gB[None, :]
    if np.any(b) or np.any(c) or np.any(a):
        x1 = s[0] * Z[:, 0]
        hbar = a + cp.multiply(b, x1[:-1]) + cp.multiply(c, x1[1:])
        rhs = rhs + cp.reshape(hbar, (n_steps, 1), order="C") @ gC[None, :]
    cons = [Z[0] == m.x0 / s, Z[n_steps] == m.x_final / s, Z[1:] == rhs, cp.abs(w) <= 1.0]
    for i in range(n):
        if math.isfinite(m.state_limit[i]):
            cons.append(cp.abs(Z[:, i]) <= m.state_limit[i] / s[i])
    if objective == "energy":
        cost = cp.sum_squares(w) / n_steps
    elif objective == "smooth":
        # Σ (Δ²z2)² and Σ (Δw)², each divided by its value on the minimum-time move
        # (``norms``) so that both terms are O(1) whatever the grid
        jerk_norm, rate_norm = norms
        jerk = Z[2:, 1] - 2.0 * Z[1:-1, 1] + Z[:-2, 1]
        rate = w[1:] - w[:-1]
        cost = (cp.sum_squares(jerk) / jerk_norm
                + VOLTAGE_RATE_WEIGHT * cp.sum_squares(rate) / rate_norm)
    else:
        raise ConfigError(f"objective must be one of energy, smooth; got {objective!r}")
    prob = cp.Problem(cp.Minimize(cost), cons)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            # the status is checked below; cvxpy's warning about it would only repeat it
            warnings.filterwarnings("ignore", message="Solution may be inaccurate",
                                    category=UserWarning)
            prob.solve(solver=SOLVER)
    except cp.SolverError as e:
        raise PlanningError(f"{SOLVER} failed on a {n_steps}-step move: {e}",
                            status="solver_error") from e
    elapsed = time.perf_counter() - start
    status = str(prob.status)
    if status == ACCEPTED_STATUS:
        return MoveSolution(status=status, states=np.asarray(Z.value) * s[None, :],
                            voltage=np.asarray(w.value) * m.v_max, solve_time=elapsed)
    if status == cp.INFEASIBLE:
        return MoveSolution(status=status, states=None, voltage=None, solve_time=elapsed)
    raise PlanningError(f"move solve on {n_steps} steps must end {ACCEPTED_STATUS}; "
                        f"got {status}", status=status)


def _bisect(feasible: Callable[[int], MoveSolution], guess: int, n_max: int,
            log: list[MoveSolution], step: int | None = None) -> tuple[int, MoveSolution]:
    """Smallest N in [1, n_max] with ``feasible(N)`` optimal, searched from ``guess``.

    Brackets by doubling steps (first ``step``, default guess/64) away from ``guess``, then
    bisects; every solve is appended to ``log``. Raises PlanningError (status
    ``infeasible``) when n_max is infeasible.
    """
    def probe(n: int) -> MoveSolution:
        sol = feasible(n)
        log.append(sol)
        return sol

    guess = min(max(1, guess), n_max)
    step = max(1, guess // 64) if step is None else max(1, step)
    first = probe(guess)
    if first.feasible:
        hi, best = guess, first
        lo = guess - step
        while lo >= 1:
            sol = probe(lo)
            if not sol.feasible:
                break
            hi, best = lo, sol
            step *= 2
            lo = hi - step
        lo = max(lo, 0)
    else:
        lo = guess
        while True:
            if lo >= n_max:
                raise PlanningError(
                    f"move must be feasible within {n_max} steps (max_duration); "
                    "it is not", status="infeasible")
            hi = min(lo + step, n_max)
            sol = probe(hi)
            if sol.feasible:
                best = sol
                break
            lo = hi
            step *= 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        sol = probe(mid)
        if sol.feasible:
            hi, best = mid, sol
        else:
            lo = mid
    return hi, best


def min_time_discrete(steps: StepMatrices, x0: Sequence[float], x_final: Sequence[float], *,
                      v_max: float, state_limit: Sequence[float], scale: Sequence[float],
                      guess_steps: int = 16, max_steps: int = 100_000) -> tuple[int, MoveSolution,
                                                                             list[MoveSolution]]:
    """Minimum number of ZOH steps from x0 to x_final of a linear system under |v| <= v_max.

    The plant-independent core of :func:`min_time` (no gravity): x_{k+1} = Φ x_k + Γ_B v_k,
    |v_k| <= v_max, |x_k,i| <= state_limit[i] (``inf`` for none), bisected on N.

    Returns
    -------
    n_steps, solution, solves
        The minimum N, its (minimum-energy) solution, and every solve made.
    """
    x0 = np.asarray(x0, dtype=float)
    move = _Move(steps=steps, x0=x0, x_final=np.asarray(x_final, dtype=float),
                 v_max=float(v_max), state_limit=np.asarray(state_limit, dtype=float),
                 scale=np.asarray(scale, dtype=float))
    log: list[MoveSolution] = []
    n, sol = _bisect(lambda k: _solve_move(move, k), guess_steps, max_steps, log)
    return n, sol, log


# ----------------------------------------------------------------------------------------
# the plant's minimum-time move
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MinTimeResult:
    """The minimum-time move of the plant from x0 to rest at y_d.

    Attributes
    ----------
    time
        Minimum move time N·dt. [s]
    n_steps
        Horizon N on the planning grid.
    dt
        Planning step (the voltage is held over each). [s]
    t : ndarray, shape (n_steps + 1,)
        Knot times k·dt. [s]
    states : ndarray, shape (n_steps + 1, 5)
        Planned state at the knots, x_0 = x0 to x_N = x_final. [rad, rad/s, rad, rad/s, A]
    voltage : ndarray, shape (n_steps,)
        Planned voltage v_k. [V]
    x_final : ndarray, shape (5,)
        Rest state at y_d (:func:`rest_state`).
    v_final
        Voltage holding x_final. [V]
    v_max, x2_max
        The limits of the move. [V], [rad/s]
    gravity
        Whether gravity was part of the problem (SCP) or the bound is without it.
    statuses
        Status of every solve in order (bisection and SCP).
    solve_times
        Wall time of every solve. [s]
    iterations
        SCP iterations (0 without gravity).
    scp_change
        Last change of the link trajectory between SCP iterations (0 without gravity). [rad]
    verification_error
        |y(T) - y_d| when the planned voltage drives the nonlinear reference engine from x0
        (nan when not verified). [rad]
    verification_state_error : ndarray, shape (5,)
        x(T) - x_final of that run.
    verification_path_error
        Largest |x1 - planned x1| at the knots of that run. [rad]
    wall_time
        Total wall time. [s]
    """

    time: float
    n_steps: int
    dt: float
    t: np.ndarray
    states: np.ndarray
    voltage: np.ndarray
    x_final: np.ndarray
    v_final: float
    v_max: float
    x2_max: float
    gravity: bool
    statuses: tuple[str, ...]
    solve_times: tuple[float, ...]
    iterations: int
    scp_change: float
    verification_error: float
    verification_state_error: np.ndarray
    verification_path_error: float
    wall_time: float


def _check_request(plant: Plant, x0: np.ndarray, y_d: float, v_max: float, x2_max: float,
                   dt: float) -> tuple[np.ndarray, float]:
    """Validate a move request; return the rest state and its holding voltage."""
    for name, value, unit in (("v_max", v_max, "V"), ("x2_max", x2_max, "rad/s"),
                              ("dt", dt, "s")):
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(f"{name} must be positive and finite; got {value} [{unit}]")
    if not math.isfinite(y_d):
        raise ParameterError(f"y_d must be finite; got {y_d} [rad]")
    if x0.shape != (N_STATE,) or not np.all(np.isfinite(x0)):
        raise ParameterError(f"x0 must be 5 finite numbers; got {x0.tolist()}")
    if abs(x0[1]) > x2_max:
        raise ParameterError(f"x0[1] must satisfy |x0[1]| <= x2_max = {x2_max:g}; "
                             f"got {x0[1]:g} [rad/s]")
    x_final, v_final = rest_state(plant, y_d)
    if abs(v_final) > v_max:
        raise ParameterError(
            f"v_max must be >= the voltage that holds the link at y_d = {y_d:g} rad against "
            f"gravity, {abs(v_final):.4g} V; got {v_max:g} [V]")
    return x_final, v_final


def _scale(plant: Plant, x0: np.ndarray, x_final: np.ndarray, v_max: float,
           x2_max: float) -> np.ndarray:
    """Variable scales s: positions, the no-load speed, the stall current (module doc)."""
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    position = max(1.0, float(np.max(np.abs(np.r_[x0[[0, 2]], x_final[[0, 2]]]))))
    no_load = v_max * abs(B[4] / A[4, 3]) if A[4, 3] != 0.0 else x2_max  # v/(l_p ψ)
    speed = min(x2_max, no_load)
    current = v_max * abs(B[4] / A[4, 4]) if A[4, 4] != 0.0 else 1.0  # v/R_s
    return np.array([position, speed, position, speed, current])


def _resample(x1: np.ndarray, n_steps: int) -> np.ndarray:
    """A knot trajectory stretched to ``n_steps`` steps (in normalised time k/N)."""
    if x1.size == n_steps + 1:
        return x1
    return np.interp(np.linspace(0.0, 1.0, n_steps + 1), np.linspace(0.0, 1.0, x1.size), x1)


def _substeps(dt: float, fine: float, name: str) -> int:
    """dt / fine as an integer; ParameterError unless dt is an integer multiple of fine."""
    if not (math.isfinite(fine) and fine > 0.0):
        raise ParameterError(f"{name} must be positive and finite; got {fine} [s]")
    sub = round(dt / fine)
    if sub < 1 or abs(sub * fine - dt) > 1e-9 * dt:
        raise ParameterError(f"dt must be an integer multiple of {name} = {fine:g}; "
                             f"got {dt:g} [s]")
    return sub


def _verify(plant: Plant, x0: np.ndarray, voltage: np.ndarray, dt: float,
            verify_dt: float) -> np.ndarray:
    """Knot states of the nonlinear reference engine driven by the held planned voltage."""
    from twin.plant.engines.reference import ReferenceEngine

    sub = _substeps(dt, verify_dt, "verify_dt")
    engine = ReferenceEngine(plant, verify_dt)
    engine.reset(x0.tolist())
    out = np.empty((voltage.size + 1, N_STATE))
    out[0] = x0
    for k, v in enumerate(voltage.tolist()):
        for _ in range(sub):
            engine.step(v)
        out[k + 1] = engine.state()
    return out


def _scp(move: _Move, first: MoveSolution, n_first: int, n_max: int, log: list[MoveSolution],
         *, objective: str = "energy", norms: tuple[float, float] = (1.0, 1.0),
         fixed_horizon: bool = False) -> tuple[int, MoveSolution, int, float]:
    """Sequential convex programming on the gravity term (module doc).

    Starts from ``first`` (a move of ``n_first`` steps with less gravity, or about another
    trajectory) and re-solves with h linearised about the last trajectory. The horizon is
    bisected (unless ``fixed_horizon``; searched up to ``n_max``) until N repeats, then
    kept (one step longer if the problem turns infeasible). Stops when the link trajectory
    changes by less than :data:`SCP_TOLERANCE` with N unchanged and N - 1 infeasible about
    the converged trajectory. Returns N, the solution, the iterations, the change [rad].
    """
    n_prev, prev = n_first, first
    settled = fixed_horizon
    change = math.inf
    for iteration in range(1, SCP_MAX_ITERATIONS + 1):
        x1_prev = prev.states[:, 0]

        def feasible(k: int, x1_prev=x1_prev) -> MoveSolution:
            return _solve_move(move, k, x1_bar=_resample(x1_prev, k), objective=objective,
                               norms=norms)

        if settled:
            n = n_prev
            sol = feasible(n)
            log.append(sol)
            while not sol.feasible:
                if fixed_horizon or n >= n_max:
                    raise PlanningError(
                        f"move on {n} steps must stay feasible during the SCP; it is not",
                        status="scp")
                n += 1
                sol = feasible(n)
                log.append(sol)
        else:
            # the first gravity solve moves the horizon by ~10 %, later ones by a few steps
            n, sol = _bisect(feasible, n_prev, n_max, log, step=None if iteration == 1 else 1)
        change = float(np.max(np.abs(sol.states[:, 0] - _resample(x1_prev, n))))
        if change < SCP_TOLERANCE and n == n_prev:
            if fixed_horizon or n == 1:
                return n, sol, iteration, change
            # converged at N: N - 1 must stay infeasible about the converged trajectory
            shorter = feasible(n - 1, x1_prev=sol.states[:, 0])
            log.append(shorter)
            if not shorter.feasible:
                return n, sol, iteration, change
            n, sol, settled = n - 1, shorter, False
        elif n == n_prev:
            settled = True
        n_prev, prev = n, sol
    raise PlanningError(
        f"SCP on the gravity term must converge within {SCP_MAX_ITERATIONS} iterations; "
        f"last change {change:.3g} rad", status="scp")


def min_time(plant: Plant, x0: Sequence[float], y_d: float, *, v_max: float, x2_max: float,
             dt: float, gravity: bool | None = None, verify: bool = True,
             verify_dt: float = VERIFY_DT,
             max_duration: float = DEFAULT_MAX_DURATION) -> MinTimeResult:
    """Minimum-time move of ``plant`` from ``x0`` to rest at y = ``y_d``.

    Minimise N subject to x_{k+1} = Φ x_k + Γ_B v_k + Γ_C h̄_k (ZOH of eq. (4) on the grid
    dt), x_0 = x0, x_N = x_f (:func:`rest_state`), |v_k| <= v_max, |x2_k| <= x2_max; the
    horizon is bisected, gravity handled by SCP (module docstring).

    Parameters
    ----------
    plant
        Any plant variant (its A, B, C and gravity amplitude M g l).
    x0 : sequence of 5 floats
        Initial state. [rad, rad/s, rad, rad/s, A]
    y_d
        Target link angle. [rad]
    v_max
        Voltage bound |v| <= v_max. [V]
    x2_max
        Link speed bound |x2| <= x2_max (x_2d). [rad/s]
    dt
        Planning step; the voltage is held over each step. [s]
    gravity
        Include h = -M g l sin(x1) (default: whether the plant has gravity); False gives the
        bound without gravity (a plain convex bisection).
    verify
        Drive the nonlinear reference engine with the planned voltage and report the
        terminal error (dt must then be a multiple of ``verify_dt``).
    verify_dt
        Physics step of that run. [s]
    max_duration
        Longest horizon tried before the move is declared infeasible. [s]

    Raises
    ------
    ParameterError
        A bound is not positive, |x0[1]| > x2_max, or v_max cannot hold the link at y_d.
    PlanningError
        No horizon up to ``max_duration`` is feasible, a solve ended neither optimal nor
        infeasible, or the SCP did not converge.
    """
    start = time.perf_counter()
    x0 = np.asarray(x0, dtype=float)
    v_max, x2_max, dt, y_d = float(v_max), float(x2_max), float(dt), float(y_d)
    use_gravity = plant.gravity_torque > 0.0 if gravity is None else bool(gravity)
    if use_gravity:
        x_final, v_final = _check_request(plant, x0, y_d, v_max, x2_max, dt)
    else:
        # the bound without gravity is the bound of the plant with gravity switched off
        flat = make_plant(replace(plant.params, gravity=False))
        x_final, v_final = _check_request(flat, x0, y_d, v_max, x2_max, dt)
    if verify:
        _substeps(dt, verify_dt, "verify_dt")  # before any solve
    steps = step_matrices(plant, dt)
    limit = np.array([math.inf, x2_max, math.inf, math.inf, math.inf])
    scale = _scale(plant, x0, x_final, v_max, x2_max)
    n_max = max(1, math.ceil(max_duration / dt))
    move = _Move(steps=steps, x0=x0, x_final=x_final, v_max=v_max, state_limit=limit,
                 scale=scale, gravity_torque=plant.gravity_torque if use_gravity else 0.0)
    flat_move = _Move(steps=steps, x0=x0, x_final=x_final, v_max=v_max, state_limit=limit,
                      scale=scale)
    # first guess: the distance at the no-load speed, plus a second to accelerate
    guess = math.ceil((abs(y_d - x0[0]) / scale[1] * 1.3 + 1.0) / dt)
    log: list[MoveSolution] = []
    n, sol = _bisect(lambda k: _solve_move(flat_move, k), guess, n_max, log)
    iterations, change = 0, 0.0
    if use_gravity:
        cap = min(n_max, math.ceil(SCP_HORIZON_GROWTH * n))
        try:
            n, sol, iterations, change = _scp(move, sol, n, cap, log)
        except PlanningError as e:
            raise PlanningError(
                f"move with gravity must be found by SCP from the move without it; {e} "
                "(gravity=False gives the bound without gravity)", status=e.status) from e
    if verify:
        sim_plant = plant
        if not use_gravity and plant.gravity_torque > 0.0:
            sim_plant = flat  # the bound without gravity is verified without it
        run = _verify(sim_plant, x0, sol.voltage, dt, verify_dt)
        state_error = run[-1] - x_final
        v_error = float(abs(state_error[0]))
        path_error = float(np.max(np.abs(run[:, 0] - sol.states[:, 0])))
    else:
        state_error = np.full(N_STATE, math.nan)
        v_error = path_error = math.nan
    return MinTimeResult(
        time=n * dt, n_steps=n, dt=dt, t=np.arange(n + 1) * dt, states=sol.states,
        voltage=sol.voltage, x_final=x_final, v_final=v_final, v_max=v_max, x2_max=x2_max,
        gravity=use_gravity, statuses=tuple(s.status for s in log),
        solve_times=tuple(s.solve_time for s in log), iterations=iterations,
        scp_change=change, verification_error=v_error, verification_state_error=state_error,
        verification_path_error=path_error, wall_time=time.perf_counter() - start,
    )


# ----------------------------------------------------------------------------------------
# the planned reference
# ----------------------------------------------------------------------------------------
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


def _fine_grid(plant: Plant, knots: np.ndarray, voltage: np.ndarray, hbar: np.ndarray,
               dt: float, period: float) -> np.ndarray:
    """States at every control sample inside each planning step (exact ZOH sub-steps).

    Within step k, x(t_k + τ) = Φ(τ) x_k + Γ_B(τ) v_k + Γ_C(τ) h̄_k with the step's own held
    gravity term h̄_k, so τ = dt reproduces the next knot of the plan.
    """
    sub = round(dt / period)
    mats = [step_matrices(plant, j * period) for j in range(1, sub)]
    n = voltage.size
    out = np.empty((n * sub + 1, N_STATE))
    out[::sub] = knots
    for j, m in enumerate(mats, start=1):
        out[j:n * sub:sub] = (knots[:-1] @ np.asarray(m.Phi).T
                              + np.outer(voltage, m.Gamma_B) + np.outer(hbar, m.Gamma_C))
    return out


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
    sub = _substeps(dt, control_period, "control_period")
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
    move = _Move(steps=steps, x0=x0, x_final=bound.x_final, v_max=v_lim, state_limit=limit,
                 scale=_scale(plant, x0, bound.x_final, v_lim, x2_lim),
                 gravity_torque=plant.gravity_torque if use_gravity else 0.0)
    log: list[MoveSolution] = []
    x1_bar = _resample(bound.states[:, 0], n) if use_gravity else None
    z2 = bound.states[:, 1] / move.scale[1]
    w = bound.voltage / v_lim
    norms = (max(float(np.sum(np.diff(z2, 2) ** 2)), 1e-12),
             max(float(np.sum(np.diff(w) ** 2)), 1e-12))
    hint = (f"horizon_factor must leave room for the margins (voltage_margin "
            f"{voltage_margin:g}, velocity_margin {velocity_margin:g}) over the bound "
            f"{bound.time:.4g} s; got {horizon_factor:g}")
    try:
        sol = _solve_move(move, n, x1_bar=x1_bar, objective="smooth", norms=norms)
    except PlanningError as e:
        raise PlanningError(f"{hint} (solver: {e})", status=e.status) from e
    log.append(sol)
    if not sol.feasible:
        raise PlanningError(f"{hint} (the planned move is {sol.status})", status=sol.status)
    iterations = 0
    if use_gravity:
        n, sol, iterations, _ = _scp(move, sol, n, n, log, objective="smooth", norms=norms,
                                     fixed_horizon=True)
    a, b, c = _gravity_terms(move, sol.states[:, 0] if use_gravity else None, n)
    hbar = a + b * sol.states[:-1, 0] + c * sol.states[1:, 0]
    fine = _fine_grid(plant, sol.states, sol.voltage, hbar, dt, control_period)
    voltage = np.append(np.repeat(sol.voltage, sub), bound.v_final)
    A, B, C = np.asarray(plant.A), np.asarray(plant.B), np.asarray(plant.C)
    # the planning model's gravity: h̄_k held over step k (what the samples were propagated
    # with), h(y_d) at rest; so r̈ and the jerk are the derivatives of the samples
    h_rest = -move.gravity_torque * math.sin(y_d)  # eq. (4)
    h = np.append(np.repeat(hbar, sub), h_rest)
    xdot = fine @ A.T + np.outer(voltage, B) + np.outer(h, C)  # eq. (4)
    jerk = xdot @ A[1]  # d/dt (A x + C h̄)[1] with h̄ held
    return PlannedReference(
        t=np.arange(fine.shape[0]) * control_period, r=fine[:, 0].copy(),
        r_dot=fine[:, 1].copy(), r_ddot=xdot[:, 1].copy(), states=fine, voltage=voltage,
        jerk=jerk, horizon=n * dt, dt=dt, control_period=control_period, v_limit=v_lim,
        x2_limit=x2_lim, x_final=bound.x_final, v_final=bound.v_final, bound=bound,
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
