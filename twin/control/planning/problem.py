"""The move problem of :mod:`twin.control.planning`: one convex program per horizon.

x_{k+1} = Φ x_k + Γ_B v_k + Γ_C h̄_k (ZOH of eq. (4) of Zhou, Lin, Yi, IEEE Access), x_0 = x0,
x_N = x_f, |v_k| <= v_max, |x_k,i| <= limit_i, in scaled variables; the horizon search
(bracket and bisection) and the sequential convex programming on the gravity term. The
package docstring describes the method; this module is its only importer of cvxpy.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from twin.errors import ConfigError, ParameterError, PlanningError
from twin.plant.model import N_STATE, Plant, StepMatrices

__all__ = [
    "ACCEPTED_STATUS",
    "DEFAULT_MAX_DURATION",
    "SCP_MAX_ITERATIONS",
    "SCP_TOLERANCE",
    "SOLVER",
    "Move",
    "MoveSolution",
    "bisect_horizon",
    "check_request",
    "gravity_terms",
    "min_time_discrete",
    "resample",
    "rest_state",
    "scp",
    "solve_move",
    "substeps",
    "variable_scales",
]

ACCEPTED_STATUS = cp.OPTIMAL
#: Solver of every problem here (conic, interior point; accurate on the scaled problem).
SOLVER = cp.CLARABEL
#: SCP stops when the link-angle trajectory changes by less than this between iterations.
#: [rad] 1e-6 rad is far below the 2 % settling band (0.5 rad) and the discretisation error
#: of the gravity term (1e-4 rad at 10 ms), and well above the solver's equality accuracy
#: on the scaled problem (~1e-8 of 25 rad).
SCP_TOLERANCE = 1e-6
#: Iteration cap of the SCP; measured convergence takes 4-6 iterations on the default move.
SCP_MAX_ITERATIONS = 25
#: Longest horizon the search tries before calling a move infeasible. [s]
DEFAULT_MAX_DURATION = 600.0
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
class Move:
    """The data of a move problem (all arrays in physical units)."""

    steps: StepMatrices
    x0: np.ndarray
    x_final: np.ndarray
    v_max: float
    state_limit: np.ndarray  # |x_i| <= state_limit[i] (inf: no bound)
    scale: np.ndarray
    gravity_torque: float = 0.0


def gravity_terms(m: Move, x1_bar: np.ndarray | None, n_steps: int):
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


def solve_move(m: Move, n_steps: int, *, x1_bar: np.ndarray | None = None,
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
    a, b, c = gravity_terms(m, x1_bar, n_steps)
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


def bisect_horizon(feasible: Callable[[int], MoveSolution], guess: int, n_max: int,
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
    move = Move(steps=steps, x0=x0, x_final=np.asarray(x_final, dtype=float),
                 v_max=float(v_max), state_limit=np.asarray(state_limit, dtype=float),
                 scale=np.asarray(scale, dtype=float))
    log: list[MoveSolution] = []
    n, sol = bisect_horizon(lambda k: solve_move(move, k), guess_steps, max_steps, log)
    return n, sol, log


def check_request(plant: Plant, x0: np.ndarray, y_d: float, v_max: float, x2_max: float,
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


def variable_scales(plant: Plant, x0: np.ndarray, x_final: np.ndarray, v_max: float,
           x2_max: float) -> np.ndarray:
    """Variable scales s: positions, the no-load speed, the stall current (module doc)."""
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    position = max(1.0, float(np.max(np.abs(np.r_[x0[[0, 2]], x_final[[0, 2]]]))))
    no_load = v_max * abs(B[4] / A[4, 3]) if A[4, 3] != 0.0 else x2_max  # v/(l_p ψ)
    speed = min(x2_max, no_load)
    current = v_max * abs(B[4] / A[4, 4]) if A[4, 4] != 0.0 else 1.0  # v/R_s
    return np.array([position, speed, position, speed, current])


def resample(x1: np.ndarray, n_steps: int) -> np.ndarray:
    """A knot trajectory stretched to ``n_steps`` steps (in normalised time k/N)."""
    if x1.size == n_steps + 1:
        return x1
    return np.interp(np.linspace(0.0, 1.0, n_steps + 1), np.linspace(0.0, 1.0, x1.size), x1)


def substeps(dt: float, fine: float, name: str) -> int:
    """dt / fine as an integer; ParameterError unless dt is an integer multiple of fine."""
    if not (math.isfinite(fine) and fine > 0.0):
        raise ParameterError(f"{name} must be positive and finite; got {fine} [s]")
    sub = round(dt / fine)
    if sub < 1 or abs(sub * fine - dt) > 1e-9 * dt:
        raise ParameterError(f"dt must be an integer multiple of {name} = {fine:g}; "
                             f"got {dt:g} [s]")
    return sub


def scp(move: Move, first: MoveSolution, n_first: int, n_max: int, log: list[MoveSolution],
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
            return solve_move(move, k, x1_bar=resample(x1_prev, k), objective=objective,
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
            n, sol = bisect_horizon(feasible, n_prev, n_max, log,
                                    step=None if iteration == 1 else 1)
        change = float(np.max(np.abs(sol.states[:, 0] - resample(x1_prev, n))))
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
