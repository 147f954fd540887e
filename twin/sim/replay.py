"""The twin beside a log: the open-loop model on the logged input, and the observer (9) on the
logged signals. No I/O; the statistics and reports are :mod:`twin.studies.replay`.

Source: Zhou, Lin, Yi, IEEE Access: plant (4) (the reference engine's exact-ZOH step), the
observer (9) with the adaptive law (17); sensors as in :mod:`twin.plant.sensors`.

Two passes over a log of n rows at a uniform period T (row k: time t_k, the voltage v_k held
over [t_k, t_k + T), the measurement y_k):

- **open loop** (:func:`build_open_loop`): x̂_0 from the log (see
  :func:`twin.studies.replay.initial_state`), x̂_k+1 = step(x̂_k, v_k) (eq. (4)); with sensors
  described, the twin's *predicted measurement* ŷ_k = measure(x̂_k) with the noise left out
  (quantisation, velocity estimate, offset and latency as the drive applies them), so that
  measured minus predicted is, for a perfect model, the sensor noise alone;
- **observer** (:func:`build_log_observer`): ε̂ and ℵ̂ of (9), (17) advanced between rows with
  χ̄ = [y_k, z_k] from the log (z = ∫q by the trapezoid, reference r = 0, so that z' = x1 is
  the integrator row of χ̄ exactly), h from the logged q, and the model input w = v, the
  voltage the plant received: along a plant equal to the model ε̂ then decays and σ̂2 = M2 ε̂
  tends to 0; what it does not decay to is what acts on the joint that the model lacks. The
  same pass runs a second observer fed the twin's current instead of the logged one (both
  share z and h; one pass over the log instead of two).

Each pass is written once in the restricted style of the engines and built as plain Python
(the oracle, on lists) or compiled with :func:`twin.sim.kernels.jit` (arrays); the two are
bit-identical (tested).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from twin.control.controller import DobcCoefficients
from twin.control.observer import build_observer_step
from twin.plant.engines.reference import ReferenceStepCoefficients, build_reference_step
from twin.plant.sensors import MeasureCoefficients, build_measure, state_size

__all__ = [
    "build_log_observer",
    "build_open_loop",
    "log_observer",
    "open_loop",
]


def build_open_loop(jit=None):
    """Return ``open_loop(v, x0, rco, sensed, mco, mstate, x_out, y_out)``, optionally jitted.

    ``v`` (n) the logged voltage [V]; ``x0`` (5) the start, overwritten with the last state;
    ``rco`` :class:`ReferenceStepCoefficients`; ``sensed`` 1 to pass x̂ through the sensor
    model (``mco``, its state ``mstate`` zeroed) with no noise, 0 for ŷ = x̂; ``x_out`` and
    ``y_out`` (n × 5) receive x̂_k and ŷ_k.
    """
    step = build_reference_step(jit)
    measure = build_measure(jit)

    def open_loop(v, x0, rco, sensed, mco, mstate, x_out, y_out):
        n = len(v)
        x = x0
        for k in range(n):
            row = x_out[k]
            for i in range(5):
                row[i] = x[i]
            out = y_out[k]
            if sensed == 1:
                m = measure(x, k * mco.period, mstate, 0.0, mco)
                for i in range(5):
                    out[i] = m[i]
            else:
                for i in range(5):
                    out[i] = x[i]
            if k < n - 1:
                step(x, v[k], rco)  # eq. (4), v held over the row

    return open_loop if jit is None else jit(open_loop)


def build_log_observer(jit=None):
    """Return ``log_observer(v, y, i_alt, co, eps_hat, aleph_hat, work, chi, row_alt,
    sigma_out)``, optionally jitted: two observers (9) over the log in one pass.

    ``v`` (n) the logged voltage [V]; ``y`` (n × 5) the logged [q, q̇, q_m, q̇_m, i_q];
    ``i_alt`` (n) another current the second observer is fed instead of ``y[:, 4]`` (the
    twin's own, :func:`run_log_observer`) [A]; ``co`` :class:`DobcCoefficients` of the twin's
    plant and gains (the reference terms are unused: r = 0); ``eps_hat`` (2, n_ε) and
    ``aleph_hat`` (2, n_ε, n_ε) start at zero (as the controller's reset) and end at the last
    row; ``work`` (2 n_ε) scratch; ``chi`` (2, 6) and ``row_alt`` (5) scratch; ``sigma_out``
    (2, n) receives σ̂2 = M2 ε̂ of each observer at every row. [V]

    The two observers share everything but χ̄'s current (the same z = ∫q and h(q)), so one
    pass computes them once; each observer's arithmetic is that of a pass of its own, in the
    same order (bit-identical to two separate passes).
    """
    observer_step = build_observer_step(jit)

    def log_observer(v, y, i_alt, co, eps_hat, aleph_hat, work, chi, row_alt, sigma_out):
        n = len(v)
        n_eps = len(eps_hat[0])
        z = 0.0
        h_prev = 0.0
        for k in range(n):
            row = y[k]
            for i in range(5):
                row_alt[i] = row[i]
            row_alt[4] = i_alt[k]
            h_new = -co.gravity_torque * math.sin(row[0])  # h = -M g l sin(x1), eq. (4)
            if k > 0:
                z_new = z + 0.5 * co.T * (chi[0][0] + row[0])  # ∫q, trapezoid (r = 0)
                # eq. (9) between rows k-1 and k: model input w = v_{k-1}, the applied voltage
                observer_step(eps_hat[0], aleph_hat[0], work, chi[0], row, z_new, v[k - 1],
                              h_prev + h_new, 0.0, co)
                observer_step(eps_hat[1], aleph_hat[1], work, chi[1], row_alt, z_new,
                              v[k - 1], h_prev + h_new, 0.0, co)
                z = z_new
            for i in range(5):
                chi[0][i] = row[i]
                chi[1][i] = row_alt[i]
            chi[0][5] = z
            chi[1][5] = z
            h_prev = h_new
            for o in range(2):
                e = eps_hat[o]
                s = 0.0
                for j in range(n_eps):
                    s += co.M2[j] * e[j]  # σ̂2 = M2 ε̂, eq. (9)
                sigma_out[o][k] = s

    return log_observer if jit is None else jit(log_observer)


#: The plain-Python passes (the oracles).
open_loop = build_open_loop()
log_observer = build_log_observer()


@functools.cache
def _compiled() -> tuple[Any, Any]:
    from twin.sim.kernels import jit

    return build_open_loop(jit), build_log_observer(jit)


def _array_coefficients(co):
    """A coefficients NamedTuple with its sequences as float arrays (for the compiled pass)."""
    out = []
    for v in co:
        if isinstance(v, list | tuple | np.ndarray):
            out.append(np.ascontiguousarray(v, dtype=float))
        else:
            out.append(v)
    return type(co)(*out)


def run_open_loop(v: np.ndarray, x0, rco: ReferenceStepCoefficients,
                  mco: MeasureCoefficients | None, *, fast: bool) -> tuple[np.ndarray, np.ndarray]:
    """The open-loop pass; returns (x̂, ŷ), each (n × 5). ``mco`` None: ŷ = x̂."""
    n = int(np.asarray(v).size)
    sensed = 0 if mco is None else 1
    mco_used = mco if mco is not None else MeasureCoefficients(1.0, 1.0, 0, 1.0, 1.0, 0, 0.0,
                                                               1.0, 1.0, 0)
    if fast:
        fn, _ = _compiled()
        x_out, y_out = np.zeros((n, 5)), np.zeros((n, 5))
        fn(np.ascontiguousarray(v, dtype=float), np.array(x0, dtype=float),
           _array_coefficients(rco), sensed, mco_used,
           np.zeros(state_size(mco_used.latency)), x_out, y_out)
        return x_out, y_out
    x_rows = [[0.0] * 5 for _ in range(n)]
    y_rows = [[0.0] * 5 for _ in range(n)]
    open_loop(np.asarray(v, dtype=float).tolist(), [float(a) for a in x0], rco, sensed,
              mco_used, [0.0] * state_size(mco_used.latency), x_rows, y_rows)
    return np.array(x_rows, dtype=float).reshape(n, 5), np.array(y_rows, dtype=float).reshape(n, 5)


def run_log_observer(v: np.ndarray, y: np.ndarray, i_alt: np.ndarray, co: DobcCoefficients,
                     n_eps: int, *, fast: bool) -> tuple[np.ndarray, np.ndarray]:
    """The observer pass: σ̂2 at every row of the observer fed ``y`` and of the one fed ``y``
    with its current replaced by ``i_alt``; two arrays shaped (n,). [V]"""
    n = int(np.asarray(v).size)
    if fast:
        _, fn = _compiled()
        out = np.zeros((2, n))
        fn(np.ascontiguousarray(v, dtype=float), np.ascontiguousarray(y, dtype=float),
           np.ascontiguousarray(i_alt, dtype=float), _array_coefficients(co),
           np.zeros((2, n_eps)), np.zeros((2, n_eps, n_eps)), np.zeros(2 * n_eps),
           np.zeros((2, 6)), np.zeros(5), out)
        return out[0], out[1]
    out_lists = [[0.0] * n, [0.0] * n]
    log_observer(np.asarray(v, dtype=float).tolist(), np.asarray(y, dtype=float).tolist(),
                 np.asarray(i_alt, dtype=float).tolist(), co,
                 [[0.0] * n_eps for _ in range(2)],
                 [[[0.0] * n_eps for _ in range(n_eps)] for _ in range(2)],
                 [0.0] * (2 * n_eps), [[0.0] * 6 for _ in range(2)], [0.0] * 5, out_lists)
    return np.array(out_lists[0], dtype=float), np.array(out_lists[1], dtype=float)
