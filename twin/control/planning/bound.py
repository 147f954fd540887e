"""The minimum-time bound of the plant: :func:`min_time` (see :mod:`twin.control.planning`)."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from twin.control.planning.problem import (
    DEFAULT_MAX_DURATION,
    Move,
    MoveSolution,
    bisect_horizon,
    check_request,
    scp,
    solve_move,
    substeps,
    variable_scales,
)
from twin.errors import PlanningError
from twin.plant.model import N_STATE, Plant, make_plant, step_matrices

__all__ = ["SCP_HORIZON_GROWTH", "VERIFY_DT", "MinTimeResult", "min_time"]

#: Physics step of the verification run on the reference engine. [s]
VERIFY_DT = 1e-4
#: The SCP's horizon search stops at this multiple of the horizon without gravity: a
#: linearisation that needs more is taken as failed (its linearised h grows without bound
#: with x1 - x̄ while the true |h| <= M g l, so far from the answer it can make every
#: horizon infeasible; measured at v_max = 0.8 V on the default move, where a gravity
#: continuation in steps of λ·M g l also stalled at λ = 0.2).
SCP_HORIZON_GROWTH = 2.0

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


def verify_move(plant: Plant, x0: np.ndarray, voltage: np.ndarray, dt: float,
            verify_dt: float) -> np.ndarray:
    """Knot states of the nonlinear reference engine driven by the held planned voltage."""
    from twin.plant.engines.reference import ReferenceEngine

    sub = substeps(dt, verify_dt, "verify_dt")
    engine = ReferenceEngine(plant, verify_dt)
    engine.reset(x0.tolist())
    out = np.empty((voltage.size + 1, N_STATE))
    out[0] = x0
    for k, v in enumerate(voltage.tolist()):
        for _ in range(sub):
            engine.step(v)
        out[k + 1] = engine.state()
    return out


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
        x_final, v_final = check_request(plant, x0, y_d, v_max, x2_max, dt)
    else:
        # the bound without gravity is the bound of the plant with gravity switched off
        flat = make_plant(replace(plant.params, gravity=False))
        x_final, v_final = check_request(flat, x0, y_d, v_max, x2_max, dt)
    if verify:
        substeps(dt, verify_dt, "verify_dt")  # before any solve
    steps = step_matrices(plant, dt)
    limit = np.array([math.inf, x2_max, math.inf, math.inf, math.inf])
    scale = variable_scales(plant, x0, x_final, v_max, x2_max)
    n_max = max(1, math.ceil(max_duration / dt))
    move = Move(steps=steps, x0=x0, x_final=x_final, v_max=v_max, state_limit=limit,
                 scale=scale, gravity_torque=plant.gravity_torque if use_gravity else 0.0)
    flat_move = Move(steps=steps, x0=x0, x_final=x_final, v_max=v_max, state_limit=limit,
                      scale=scale)
    # first guess: the distance at the no-load speed, plus a second to accelerate
    guess = math.ceil((abs(y_d - x0[0]) / scale[1] * 1.3 + 1.0) / dt)
    log: list[MoveSolution] = []
    n, sol = bisect_horizon(lambda k: solve_move(flat_move, k), guess, n_max, log)
    iterations, change = 0, 0.0
    if use_gravity:
        cap = min(n_max, math.ceil(SCP_HORIZON_GROWTH * n))
        try:
            n, sol, iterations, change = scp(move, sol, n, cap, log)
        except PlanningError as e:
            raise PlanningError(
                f"move with gravity must be found by SCP from the move without it; {e} "
                "(gravity=False gives the bound without gravity)", status=e.status) from e
    if verify:
        sim_plant = plant
        if not use_gravity and plant.gravity_torque > 0.0:
            sim_plant = flat  # the bound without gravity is verified without it
        run = verify_move(sim_plant, x0, sol.voltage, dt, verify_dt)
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
