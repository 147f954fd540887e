"""Open-loop prediction of the measured outputs: the plant on a log's voltage, a batch at a time.

Source: Zhou, Lin, Yi, IEEE Access, eq. (3)-(4). The step is the reference engine's
(:mod:`twin.plant.engines.reference`): over one sample of length h with v held,

    x(t+h) = Φ x + Γ_B v + Γ_L (h(x1 + x2 h/2) - τ_c,link) + Γ_R (-τ_c,rotor),

Φ = e^{A h}, Γ_B, Γ_L = Γ_C, Γ_R the exact ZOH integrals of B, of the link-torque column
[0, 1/F, 0, 0, 0] and of the rotor-torque column [0, 0, 0, 1/J, 0] (one matrix exponential of
the augmented [[A, B, C, e4/J], [0]]). Without friction it is the reference engine's step (tested
to round-off). The Coulomb frictions are smoothed,

    τ_c = F_c tanh(ω / ω_ε),   ω_ε = :data:`FRICTION_SMOOTHING` (0.01 rad/s),

evaluated at the start-of-step velocity (explicit; stable while F_c h / (ω_ε F) < 2, i.e.
F_c < 4.6 N·m for the consistent link at h = 0.1 ms): a differentiable stand-in for the
discontinuous friction, which least squares needs. Below |ω| ~ 3 ω_ε it is a steep viscous
friction, not a stick.

The outputs are y_k = [q, q_m, i_q] at the log's sample times t_k, with a measurement latency of
L samples (y_k = x(t_k-L), the first state before that), matching :mod:`twin.plant.sensors`.

The kernel is written once in the restricted style of the engines and run compiled
(``twin.sim.kernels.jit``, when numba is installed) or as plain Python (the oracle, slow).
Layer: studies (6).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from twin.plant.model import derived_matrices
from twin.studies.calibration.parameters import ModelParams

__all__ = [
    "FRICTION_SMOOTHING",
    "StepCoefficients",
    "build_predict",
    "predict_batch",
    "step_coefficients",
]

#: Velocity scale ω_ε of the smoothed Coulomb friction tanh(ω/ω_ε). [rad/s]
FRICTION_SMOOTHING = 0.01


class _Physical(NamedTuple):
    """The attributes :func:`twin.plant.model.derived_matrices` reads."""

    spring_stiffness: float
    link_inertia: float
    link_friction: float
    rotor_inertia: float
    torque_constant: float
    resistance: float
    inductance: float


class StepCoefficients(NamedTuple):
    """Φ (5, 5), Γ_B, Γ_L, Γ_R (5,) and the gravity and friction constants of one set."""

    Phi: np.ndarray
    Gamma_B: np.ndarray
    Gamma_L: np.ndarray
    Gamma_R: np.ndarray
    gravity_torque: float
    friction_link: float
    friction_rotor: float


def step_coefficients(m: ModelParams, pole_pairs: int, dt: float) -> StepCoefficients:
    """Exact-ZOH step constants of the parameter set ``m`` at sample period ``dt`` [s]."""
    A, B, C = derived_matrices(_Physical(m.K, m.F, m.H, m.J, pole_pairs * m.psi, m.R_s, m.L_s))
    M = np.zeros((8, 8))
    M[:5, :5] = A
    M[:5, 5] = B
    M[:5, 6] = C  # link torque column [0, 1/F, 0, 0, 0], eq. (4)
    M[3, 7] = 1.0 / m.J  # rotor torque column
    E = expm(M * dt)
    return StepCoefficients(E[:5, :5].copy(), E[:5, 5].copy(), E[:5, 6].copy(), E[:5, 7].copy(),
                            float(m.mgl), float(m.Fc_link), float(m.Fc_rotor))


def build_predict(jit=None):
    """Return ``predict(Phi, GB, GL, GR, consts, x0, v, half_dt, w_eps, latency, out)``.

    For each set b of the batch: start at ``x0[b]`` (5), step through the voltages ``v`` (n)
    and write out[b, k] = [q, q_m, i_q] of the state ``latency`` samples before sample k.
    ``consts[b]`` = [M g l, F_c,link, F_c,rotor]. Shapes: Phi (B, 5, 5), GB/GL/GR (B, 5),
    consts (B, 3), x0 (B, 5), out (B, n, 3). Returns 0, or the first sample + 1 at which the
    state became non-finite (the rest of ``out`` is then undefined).
    """

    def predict(Phi, GB, GL, GR, consts, x0, v, half_dt, w_eps, latency, out):
        n = v.shape[0]
        bad = 0
        for b in range(Phi.shape[0]):
            x0_, x1, x2, x3, x4 = x0[b, 0], x0[b, 1], x0[b, 2], x0[b, 3], x0[b, 4]
            mgl, fl, fr = consts[b, 0], consts[b, 1], consts[b, 2]
            # the constants as locals: the compiled loop then keeps them in registers
            p00, p01, p02, p03, p04 = Phi[b, 0, 0], Phi[b, 0, 1], Phi[b, 0, 2], Phi[b, 0, 3], \
                Phi[b, 0, 4]
            p10, p11, p12, p13, p14 = Phi[b, 1, 0], Phi[b, 1, 1], Phi[b, 1, 2], Phi[b, 1, 3], \
                Phi[b, 1, 4]
            p20, p21, p22, p23, p24 = Phi[b, 2, 0], Phi[b, 2, 1], Phi[b, 2, 2], Phi[b, 2, 3], \
                Phi[b, 2, 4]
            p30, p31, p32, p33, p34 = Phi[b, 3, 0], Phi[b, 3, 1], Phi[b, 3, 2], Phi[b, 3, 3], \
                Phi[b, 3, 4]
            p40, p41, p42, p43, p44 = Phi[b, 4, 0], Phi[b, 4, 1], Phi[b, 4, 2], Phi[b, 4, 3], \
                Phi[b, 4, 4]
            b0, b1, b2, b3, b4 = GB[b, 0], GB[b, 1], GB[b, 2], GB[b, 3], GB[b, 4]
            l0, l1, l2, l3, l4 = GL[b, 0], GL[b, 1], GL[b, 2], GL[b, 3], GL[b, 4]
            r0, r1, r2, r3, r4 = GR[b, 0], GR[b, 1], GR[b, 2], GR[b, 3], GR[b, 4]
            for k in range(min(latency, n)):
                out[b, k, 0] = x0_
                out[b, k, 1] = x2
                out[b, k, 2] = x4
            for k in range(n):
                j = k + latency
                if j < n:
                    out[b, j, 0] = x0_
                    out[b, j, 1] = x2
                    out[b, j, 2] = x4
                vk = v[k]
                # h at the predicted midpoint of the step, as the reference engine; eq. (4)
                tl = -mgl * math.sin(x0_ + half_dt * x1)
                if fl != 0.0:
                    tl -= fl * math.tanh(x1 / w_eps)  # smoothed Coulomb friction, link
                tr = 0.0
                if fr != 0.0:
                    tr = -fr * math.tanh(x3 / w_eps)  # smoothed Coulomb friction, rotor
                y0 = p00 * x0_ + p01 * x1 + p02 * x2 + p03 * x3 + p04 * x4 + b0 * vk + l0 * tl \
                    + r0 * tr
                y1 = p10 * x0_ + p11 * x1 + p12 * x2 + p13 * x3 + p14 * x4 + b1 * vk + l1 * tl \
                    + r1 * tr
                y2 = p20 * x0_ + p21 * x1 + p22 * x2 + p23 * x3 + p24 * x4 + b2 * vk + l2 * tl \
                    + r2 * tr
                y3 = p30 * x0_ + p31 * x1 + p32 * x2 + p33 * x3 + p34 * x4 + b3 * vk + l3 * tl \
                    + r3 * tr
                y4 = p40 * x0_ + p41 * x1 + p42 * x2 + p43 * x3 + p44 * x4 + b4 * vk + l4 * tl \
                    + r4 * tr
                x0_, x1, x2, x3, x4 = y0, y1, y2, y3, y4
                if not (abs(x0_) < 1e12 and abs(x4) < 1e12):  # also false for NaN
                    if bad == 0:
                        bad = k + 1
                    break
        return bad

    return predict if jit is None else jit(predict)


_COMPILED = None


def _kernel(compiled: bool):
    global _COMPILED
    if not compiled:
        return _PLAIN
    if _COMPILED is None:
        from twin.sim.kernels import jit  # numba: an optional dependency

        _COMPILED = build_predict(jit)
    return _COMPILED


#: The plain-Python predictor (the oracle of the compiled one).
_PLAIN = build_predict()


def numba_available() -> bool:
    """Whether numba can be imported (the compiled predictor)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def predict_batch(sets: list[ModelParams], *, pole_pairs: int, dt: float, v: np.ndarray,
                  x0: np.ndarray, latency: int = 0, compiled: bool | None = None,
                  friction_smoothing: float = FRICTION_SMOOTHING) -> np.ndarray:
    """Outputs [q, q_m, i_q] of each parameter set on the voltage ``v``, shape (B, n, 3).

    Parameters
    ----------
    sets
        The parameter sets (B).
    pole_pairs
        l_p (k_t = l_p ψ).
    dt
        Sample period of ``v``, the ZOH step. [s]
    v : ndarray, shape (n,)
        Applied voltage, held over each sample. [V]
    x0 : ndarray, shape (5,) or (B, 5)
        Initial state(s).
    latency
        Measurement latency in samples.
    compiled
        Use the numba kernel (default: when numba is installed).
    friction_smoothing
        ω_ε of the Coulomb friction. [rad/s]

    Returns
    -------
    ndarray, shape (B, n, 3)
        NaN rows from the first non-finite state on.
    """
    if compiled is None:
        compiled = numba_available()
    co = [step_coefficients(m, pole_pairs, dt) for m in sets]
    Phi = np.array([c.Phi for c in co])
    GB = np.array([c.Gamma_B for c in co])
    GL = np.array([c.Gamma_L for c in co])
    GR = np.array([c.Gamma_R for c in co])
    consts = np.array([[c.gravity_torque, c.friction_link, c.friction_rotor] for c in co])
    x0 = np.broadcast_to(np.asarray(x0, dtype=float), (len(sets), 5)).copy()
    v = np.ascontiguousarray(v, dtype=float)
    out = np.full((len(sets), v.size, 3), np.nan)  # a diverged set keeps NaN from there on
    _kernel(compiled)(Phi, GB, GL, GR, consts, x0, v, 0.5 * dt, float(friction_smoothing),
                      int(latency), out)
    return out
