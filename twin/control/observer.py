"""Disturbance observer (9) with the adaptive law (17), sampled.

Source: Zhou, Lin, Yi, IEEE Access, eq. (9), (13), (17); readings
per ``docs/errata.md``, errata E11-E14. With the reading ε̂ = ξ - L χ̄ (errata E11), (9) is

    ξ'  = (M1 + L B* M2)(ξ - L χ̄) + L (A* χ̄ + B* w + C* h(χ̄) + C̄ y_d) + s ℵ̂ Ψ(ε̂),
    σ̂2 = M2 ε̂,

with w = u as printed (``printed``) or w = sat(u + σ̂2) - σ̂2 (``saturation-aware``,
errata E14), and s = -1 as printed or s = +1 (``consistent`` sign, under which ℵ̂ estimates
+ℵ*; errata E13). Along the plant ẋ = A x + B v + C h this is exactly (errata E12)

    ε̂'  = (M1 + L B* M2) ε̂ + L B* (w - v) + s ℵ̂ Ψ(ε̂),
    ℵ̂'  = ζ P2 ε̂ Ψ(ε̂)^T - ‖ε̂‖ ℵ̂.                                       eq. (17)

Discretisation over one control period T (the controller holds u between samples): ξ is not
stored, ε̂ = ξ - L χ̄ is propagated; the χ̄ terms L A* χ̄ and L C* h are integrated by the
trapezoidal rule between the previous and the new measurement (so the innovation
L(∫χ̄' - Δχ̄) is O(T³) apart from the input term), the ε̂ and ℵ̂ terms by forward Euler.

The step functions below are written in a restricted style (indexing, ``range`` loops, float
arithmetic, math functions) so that the same source runs as plain Python on lists and
compiles with numba on arrays (see :func:`build_observer_step`).
"""

from __future__ import annotations

import math

import numpy as np

from twin.plant.disturbance import activation

__all__ = [
    "build_observer_step",
    "observer_error_rhs",
    "observer_step",
]


def build_observer_step(jit=None):
    """Return the observer step function, compiled with ``jit`` if given (e.g. numba.njit).

    The returned ``observer_step(eps_hat, aleph_hat, work, chi_prev, x_new, z_new, w_prev,
    h_sum, r_mid, co)`` advances ε̂ and ℵ̂ in place by one control period ``co.T``:

    - ``eps_hat`` (n) ε̂ at the previous sample, ``aleph_hat`` (n × n) ℵ̂, ``work`` (2n)
      scratch;
    - ``chi_prev`` (6) χ̄ at the previous sample; ``x_new`` (5) and ``z_new`` the new χ̄;
    - ``w_prev`` the observer's model input held over the period;
    - ``h_sum`` h(χ̄_prev) + h(χ̄_new) [N·m];
    - ``r_mid`` the reference at the middle of the period, (r_prev + r_new)/2 [rad];
    - ``co`` the coefficients (:class:`twin.control.controller.DobcCoefficients`).
    """
    from twin.plant.disturbance import activation_scalar

    act = activation_scalar if jit is None else jit(activation_scalar)

    def observer_step(eps_hat, aleph_hat, work, chi_prev, x_new, z_new, w_prev, h_sum, r_mid,
                      co):
        n = len(eps_hat)
        T, Fo, Lm, Lp, LCh, P2 = co.T, co.Fo, co.Lm, co.Lp, co.LCh, co.P2
        sign, zeta, code = co.aleph_sign, co.zeta, co.act_code
        norm = 0.0
        for j in range(n):
            e = eps_hat[j]
            work[j] = act(code, j, e)  # Ψ(ε̂) at the previous sample
            norm += e * e
        norm = math.sqrt(norm)
        x0, x1, x2, x3, x4 = x_new[0], x_new[1], x_new[2], x_new[3], x_new[4]
        c0, c1, c2, c3, c4, c5 = (chi_prev[0], chi_prev[1], chi_prev[2], chi_prev[3],
                                  chi_prev[4], chi_prev[5])
        for i in range(n):
            # L B* w + L C̄ r (r = y_d as printed), eq. (9)
            rate = co.LB[i] * w_prev + co.LCbar[i] * r_mid
            Fo_i = Fo[i]
            al_i = aleph_hat[i]
            for j in range(n):
                rate += Fo_i[j] * eps_hat[j] + sign * al_i[j] * work[j]
            # trapezoid for L A* χ̄ and L C* h, minus L Δχ̄ (ε̂ = ξ - L χ̄): Lm χ̄_new + Lp χ̄_prev
            m = Lm[i]
            p = Lp[i]
            work[n + i] = (eps_hat[i] + T * rate + LCh[i] * h_sum
                           + m[0] * x0 + m[1] * x1 + m[2] * x2 + m[3] * x3 + m[4] * x4
                           + m[5] * z_new
                           + p[0] * c0 + p[1] * c1 + p[2] * c2 + p[3] * c3 + p[4] * c4
                           + p[5] * c5)
        for i in range(n):
            p2e = 0.0
            P2_i = P2[i]
            for k in range(n):
                p2e += P2_i[k] * eps_hat[k]
            p2e *= zeta
            al_i = aleph_hat[i]
            for j in range(n):
                # eq. (17): ℵ̂' = ζ P2 ε̂ Ψ(ε̂)^T - ‖ε̂‖ ℵ̂ (errata E13: σ^T read as Ψ^T)
                al_i[j] += T * (p2e * work[j] - norm * al_i[j])
        for i in range(n):
            eps_hat[i] = work[n + i]

    return observer_step if jit is None else jit(observer_step)


#: The plain-Python observer step (the oracle of every compiled path).
observer_step = build_observer_step()


def observer_error_rhs(eps_hat: np.ndarray, aleph_hat: np.ndarray, w: float, v: float, *,
                       M1: np.ndarray, M2: np.ndarray, LB: np.ndarray, activation_name: str,
                       aleph_sign: float) -> np.ndarray:
    """Continuous-time ε̂' = (M1 + L B* M2) ε̂ + L B* (w - v) + aleph_sign·ℵ̂ Ψ(ε̂).

    The exact consequence of (9) along the plant (errata E12); ``aleph_sign`` is -1 for the
    printed (9). Used by tests as the continuous reference of the sampled observer.
    """
    Fo = M1 + np.outer(LB, M2)
    return Fo @ eps_hat + LB * (w - v) + aleph_sign * aleph_hat @ activation(
        activation_name, eps_hat)
