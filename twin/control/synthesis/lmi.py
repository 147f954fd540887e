"""The LMIs: (16) per saturation vertex, the set conditions (29), (30), E in L(G), ρ0 in E.

Source: Zhou, Lin, Yi, IEEE Access, Sec. III-V; readings per the project's ``docs/errata.md``,
errata E10-E20.

Built as cvxpy expressions. The matrix of (16) itself lives in :mod:`.lmi16` (numpy or cvxpy),
re-exported here.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Iterator

import cvxpy as cp
import numpy as np

from twin.config import (
    SynthesisParams,
)
from twin.control.synthesis.lmi16 import lmi16_matrix
from twin.control.synthesis.problem import D_ROW, N_ROW, ProblemData

__all__ = [
    "lmi16_matrix",  # from .lmi16
    "set_condition_constraints",
]


# ----------------------------------------------------------------------------------------
# LMI (16), (29), (30) and the set conditions
# ----------------------------------------------------------------------------------------
def _psd(M):
    """cvxpy constraint M ⪰ 0 on the explicitly symmetrised M (``>>`` needs symmetry)."""
    return 0.5 * (M + M.T) >> 0


def set_condition_constraints(d: ProblemData, Q1, P2, V2, conditions) -> list:
    """(29), (30), E in L(G) and ρ0 in E for the fixed level π, as cvxpy constraints.

    Implements, with E = {χ̄ᵀQ1⁻¹χ̄ + e_εᵀP2e_ε <= π}:

    - (29): [[Q1, Q1 D*ᵀ], [D* Q1, y_b²/π]] ⪰ 0, i.e. |D* χ̄| <= y_b on E;
    - (30): the same with N = [0, 1, 0, 0, 0, 0] and x_2d;
    - E in L(G): [[1/π, V2, G2], [V2ᵀ, Q1, 0], [G2ᵀ, 0, P2]] ⪰ 0 with G2 = g·M2, i.e.
      π (G1 Q1 G1ᵀ + G2 P2⁻¹ G2ᵀ) <= 1 (errata E16: needed by (11), never imposed);
    - ρ0 in E: [[π - e0ᵀP2e0, χ0ᵀ], [χ0, Q1]] ⪰ 0.
    """
    out = []
    n = d.n
    for name, row, bound in (("29", D_ROW, d.y_bound), ("30", N_ROW, d.x2d)):
        if name in conditions:
            r = (np.array(row) * d.T).reshape(1, -1)
            out.append(_psd(cp.bmat([[Q1, Q1 @ r.T],
                                     [r @ Q1, np.array([[bound**2 / d.level]])]])))  # (29)/(30)
    if "ellipsoid" in conditions:
        G2 = d.g2_scale * d.M2.reshape(1, -1)
        out.append(_psd(cp.bmat([[np.array([[1.0 / d.level]]), V2, G2],
                                 [V2.T, Q1, np.zeros((6, n))],
                                 [G2.T, np.zeros((n, 6)), P2]])))
    if "rho0" in conditions:
        c0 = (d.chi0 / d.T).reshape(-1, 1)
        e0 = d.e0.reshape(-1, 1)
        top = cp.reshape(d.level - e0.T @ P2 @ e0, (1, 1), order="C")
        out.append(_psd(cp.bmat([[top, c0.T], [c0, Q1]])))
    return out


def _bound_constraints(params: SynthesisParams, v: dict) -> list:
    """Q1 ⪰ q_min I, P2 ⪰ p_min I and the gain bounds [[μ, V], [Vᵀ, Q1]] ⪰ 0."""
    out = []
    if isinstance(v["Q1"], cp.Variable):
        out.append(v["Q1"] >> max(params.q_min, params.margin) * np.eye(6))
    if isinstance(v["P2"], cp.Variable):
        out.append(v["P2"] >> max(params.p_min, params.margin) * np.eye(v["P2"].shape[0]))
    for mu, V in ((params.mu_K, v["V1"]), (params.mu_G, v["V2"])):
        if mu is not None:  # also with V fixed: it then bounds Q1 from below
            out.append(_psd(cp.bmat([[np.array([[mu]]), V], [V.T, v["Q1"]]])))
    return out


# ----------------------------------------------------------------------------------------
# solving one convex problem
# ----------------------------------------------------------------------------------------
@contextlib.contextmanager
def _native_stderr_held() -> Iterator[list[str]]:
    """Hold what native code writes to file descriptor 2 during the block.

    Rust's panic hook prints its message (and, with RUST_BACKTRACE, a backtrace) straight to
    fd 2, past Python's ``sys.stderr``. The block's output is collected in a temporary file;
    the yielded list receives it afterwards (the caller replays it unless it was a panic).
    """
    sys.stderr.flush()
    saved = os.dup(2)
    held: list[str] = []
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield held
        finally:
            with contextlib.suppress(ValueError, OSError):
                sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            held.append(tmp.read().decode("utf-8", "replace"))


def _run_solver(problem: cp.Problem, solver: str) -> str:
    """Solve with the named solver and return cvxpy's status (never raises on failure)."""
    status = None
    with _native_stderr_held() as held:
        try:
            with warnings.catch_warnings():
                # cvxpy warns "Solution may be inaccurate" exactly when the status says so;
                # the status is what is checked, so the warning adds nothing.
                warnings.simplefilter("ignore")
                problem.solve(solver=solver)
        except cp.error.SolverError:
            status = "solver_error"
        except BaseException as e:
            # Clarabel (Rust, via pyo3) turns a panic into pyo3_runtime.PanicException, a
            # BaseException and not an Exception (seen with --margin 1e20): a failed solve,
            # not a crash. Every other BaseException (KeyboardInterrupt, SystemExit)
            # propagates.
            if type(e).__name__ != "PanicException":
                raise
            status = "solver_panic"
    if status != "solver_panic" and held[0]:
        sys.stderr.write(held[0])  # anything else native code printed is not lost
    return str(problem.status) if status is None else status


def _solve(problem: cp.Problem, solver: str) -> tuple[str, float]:
    start = time.perf_counter()
    status = _run_solver(problem, solver)
    return status, time.perf_counter() - start


def _value(a) -> np.ndarray:
    return np.asarray(a.value if hasattr(a, "value") else a, dtype=float)
