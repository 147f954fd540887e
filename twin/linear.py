"""The twin as python-control systems: the plant, the extended system (7), the sampled loop.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access: plant (4), extended system (7), observer (9), controller (10); readings per the
project's ``docs/errata.md``.

Every function returns a :class:`control.StateSpace` whose inputs, outputs and states are
named; the units of each name are in :data:`UNITS` (SI). Needs the optional extra
``twin[control]`` (python-control >= 0.10); ``control`` (which loads matplotlib) is imported
inside the functions, so importing this module stays light.

Linearisation. The only nonlinearities of the unsaturated loop are the gravity term
h(x) = -M g l sin(x1) of (4) and the adaptive term ℵ̂Ψ(ε̂) of (9). About a link angle a
(``angle``) the first becomes h ≈ h(a) - M g l cos(a)·(x1 - a): the systems here are in
deviations from that operating point, with A + C*·(-M g l cos a)·e1ᵀ (the constant h(a) is
a bias the integral action removes). The second is a product of two deviations
(ℵ̂(0) = 0, ε̂ = 0 at rest) and has no first-order part. Saturation is assumed inactive.

The sampled loop (:func:`closed_loop`) is the exact discrete counterpart of
:func:`twin.control.controller.dobc_sample` at the control period T: plant x_{k+1} = Φ x_k +
Γ v_k (exact zero-order hold), ∫e by the trapezoid, the observer by the trapezoid and forward
Euler as in :mod:`twin.control.observer`, u_k = K (χ̄_k - χ̄_ref) - M2 ε̂_k. Its state is
[x, ∫e, ε̂] (6 + n_ε); its eigenvalues tend to e^{λT} of the synthesis eigenvalues
eig(A* + B*K) ∪ eig(M1 + L B* M2) (the separation of (12)-(13)) as T -> 0.

Layer 6 (with :mod:`twin.studies`): it may import config, plant, control, io and sim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm

from twin.config import PlantParams, Scenario
from twin.control.gains import Gains
from twin.errors import ConfigError
from twin.plant.model import STATE_NAMES, Plant, extended_system, make_plant

__all__ = [
    "UNITS",
    "LinearReport",
    "closed_loop",
    "extended",
    "linear_report",
    "loop_gain",
    "loop_margins",
    "plant_system",
]

#: Unit of every signal name used by the systems of this module. [SI]
UNITS: dict[str, str] = {
    "q": "rad", "q_dot": "rad/s", "q_m": "rad", "q_m_dot": "rad/s", "i_q": "A",
    "int_e": "rad·s", "v": "V", "y_d": "rad", "r": "rad", "sigma2": "V", "u": "V",
    "sigma_hat": "V",
}


def _control():
    try:
        import control
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise ConfigError("twin.linear must have python-control installed (pip install "
                          "'twin[control]'); got ImportError") from e
    return control


def _check_angle(angle: float) -> float:
    if not (isinstance(angle, int | float) and math.isfinite(angle)):
        raise ConfigError(f"angle must be a finite number; got {angle!r} [rad]")
    return float(angle)


def linearised_A(plant: Plant, angle: float = 0.0) -> np.ndarray:
    """A + C·(-M g l cos a)·e1ᵀ: the A of (4) with gravity linearised about x1 = a [rad]."""
    g = -plant.gravity_torque * math.cos(_check_angle(angle))  # ∂h/∂x1 of h = -M g l sin x1
    A = np.array(plant.A, dtype=float)
    A[:, 0] += np.asarray(plant.C) * g  # eq. (4), C h(x) linearised
    return A


def plant_system(params: PlantParams, *, angle: float = 0.0):
    """The plant (4) of ``params.variant`` as a continuous ``control.StateSpace``.

    ẋ = A x + B v + C h(x) with h linearised about the link angle ``angle`` [rad] (module
    docstring), y = q.

    Returns
    -------
    control.StateSpace
        States q, q_dot, q_m, q_m_dot, i_q [rad, rad/s, rad, rad/s, A]; input v, the applied
        voltage sat(u + σ2) [V]; output q [rad]. Named ``plant-<variant>``.
    """
    control = _control()
    plant = make_plant(params)
    return control.ss(linearised_A(plant, angle), np.asarray(plant.B)[:, None],
                      np.asarray(plant.D)[None, :], np.zeros((1, 1)),
                      states=list(STATE_NAMES), inputs=["v"], outputs=["q"],
                      name=f"plant-{params.variant}")


def extended(params: PlantParams, *, angle: float = 0.0):
    """The extended system (7) as a continuous ``control.StateSpace``.

    χ̄' = A* χ̄ + B* v + C̄ y_d (C* h linearised into A*, module docstring), output χ̄.

    Returns
    -------
    control.StateSpace
        States and outputs q, q_dot, q_m, q_m_dot, i_q, int_e (∫e) [rad, rad/s, rad, rad/s,
        A, rad·s]; inputs v [V] and y_d [rad].
    """
    control = _control()
    plant = make_plant(params)
    ext = extended_system(plant)
    A = np.array(ext.A, dtype=float)
    A[:5, :5] = linearised_A(plant, angle)
    B = np.column_stack([ext.B, ext.Cbar])  # eq. (7): B* v + C̄ y_d
    names = [*STATE_NAMES, "int_e"]
    return control.ss(A, B, np.eye(6), np.zeros((6, 2)), states=names, inputs=["v", "y_d"],
                      outputs=names, name=f"extended-{params.variant}")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class _LoopMatrices:
    """The sampled loop opened at the plant input: s+ = A s + Bv v + Br r, u = Cu s + Dur r."""

    A: np.ndarray
    Bv: np.ndarray
    Br: np.ndarray
    Cu: np.ndarray
    Dur: np.ndarray
    n_eps: int


def _loop_matrices(scenario: Scenario, gains: Gains, angle: float) -> _LoopMatrices:
    """Matrices of the sampled DOBC loop with the plant input cut (module docstring).

    State s_k = [x_k, z_k, ε̂_k] just after the sample at t_k = kT; v is held over the period.
    """
    plant = make_plant(scenario.plant)
    ext = extended_system(plant)
    T = float(scenario.simulation.control_period)
    A = linearised_A(plant, angle)
    M = np.zeros((6, 6))
    M[:5, :5] = A
    M[:5, 5] = plant.B
    E = expm(M * T)
    Phi, Gam = E[:5, :5], E[:5, 5]  # exact ZOH of the plant over T
    g = -plant.gravity_torque * math.cos(angle)  # linearised h = g·x1
    Aext = np.array(ext.A, dtype=float)
    Aext[:5, :5] = A
    n = gains.design_model.order
    L = gains.L_matrix
    M1, M2 = np.asarray(gains.design_model.M1, float), np.asarray(gains.design_model.M2, float)
    LB = L @ ext.B
    Fo = M1 + np.outer(LB, M2)
    Lm = 0.5 * T * (L @ ext.A) - L  # the controller's model uses the printed A* (h separate)
    Lp = 0.5 * T * (L @ ext.A) + L
    LCh = 0.5 * T * (L @ ext.C)
    LCbar = L @ ext.Cbar
    K = gains.K
    chi_ref = np.zeros(6) if gains.coordinates == "raw" else np.array([1, 0, 1, 0, 0, 0.0])
    ns = 6 + n
    # each row block maps (s, v, r) -> next value; columns [s (ns), v, r]
    ix, iz, ie = slice(0, 5), 5, slice(6, ns)
    S = np.eye(ns)
    Xs, Zs, Es = S[ix], S[iz], S[ie]
    zero_v, zero_r = np.zeros((1,)), np.zeros((1,))

    def row(s_part, v_part, r_part):
        return np.concatenate([np.atleast_2d(s_part), np.atleast_2d(v_part).reshape(-1, 1),
                               np.atleast_2d(r_part).reshape(-1, 1)], axis=1)

    chi = np.vstack([Xs, Zs[None, :]])  # χ̄_k = [x_k; z_k] from s_k, (6, ns)
    # u_k = K (χ̄_k - χ̄_ref r) - M2 ε̂_k, eq. (10)
    u = row(K @ chi - M2 @ Es, zero_v, -(K @ chi_ref))
    x_next = row(Phi @ Xs, Gam, np.zeros(5))  # x_{k+1} = Φ x_k + Γ v_k
    e_k = row(Xs[0], zero_v, -1.0)  # e = y - r, eq. (6)
    e_next = x_next[0] + row(np.zeros(ns), zero_v, -1.0)[0]
    z_next = row(Zs, zero_v, zero_r)[0] + 0.5 * T * (e_k[0] + e_next)  # ∫e, trapezoid
    chi_next = np.vstack([x_next, z_next[None, :]])
    chi_k = row(chi, np.zeros(6), np.zeros(6))
    h_sum = g * (chi_k[0] + x_next[0])  # h(χ̄_k) + h(χ̄_{k+1}), linearised
    w = u[0]  # the observer's model input: u (unsaturated, both observer variants)
    # eq. (9), discretised as twin.control.observer: ε̂+ = ε̂ + T(Fo ε̂ + LB w + LC̄ r)
    #   + LCh h_sum + Lm χ̄_{k+1} + Lp χ̄_k
    eps_next = (row(Es, np.zeros(n), np.zeros(n))
                + T * (row(Fo @ Es, np.zeros(n), np.zeros(n)) + np.outer(LB, w)
                       + row(np.zeros((n, ns)), np.zeros(n), LCbar))
                + np.outer(LCh, h_sum) + Lm @ chi_next + Lp @ chi_k)
    full = np.vstack([x_next, z_next[None, :], eps_next])
    return _LoopMatrices(A=full[:, :ns], Bv=full[:, ns], Br=full[:, ns + 1],
                         Cu=u[0, :ns], Dur=u[0, ns + 1:ns + 2], n_eps=n)


def _eps_names(n: int) -> list[str]:
    return [f"eps_hat{i + 1}" for i in range(n)]


def closed_loop(scenario: Scenario, gains: Gains, *, angle: float = 0.0):
    """The DOBC loop of ``scenario`` with ``gains`` as a discrete ``control.StateSpace``.

    Sampled at the control period T (``dt`` of the system), observer (9) included, gravity
    linearised about ``angle`` [rad], saturation inactive (module docstring).

    Returns
    -------
    control.StateSpace
        States q, q_dot, q_m, q_m_dot, i_q, int_e, eps_hat1..n (ε̂, the observer state);
        inputs r (reference) [rad] and sigma2 (the matched disturbance, v = u + σ2) [V];
        outputs q [rad], q_dot [rad/s], u [V], sigma_hat (σ̂2 = M2 ε̂) [V].

    The input r enters as the step or ramp of (10) does (χ̄_ref = [r, 0, r, 0, 0, 0] in error
    coordinates). A planned reference (``reference.kind = "planned"``, the shipped default)
    also feeds its planned state and voltage forward; those are not inputs here. The loop's
    poles and margins do not depend on the reference kind; its response to r is that of a
    step or ramp.
    """
    control = _control()
    m = _loop_matrices(scenario, gains, _check_angle(angle))
    n = m.n_eps
    A = m.A + np.outer(m.Bv, m.Cu)  # close v = u + σ2
    B = np.column_stack([m.Br + m.Bv * m.Dur[0], m.Bv])
    M2 = np.asarray(gains.design_model.M2, float)
    ns = 6 + n
    C = np.zeros((4, ns))
    C[0, 0] = C[1, 1] = 1.0
    C[2] = m.Cu
    C[3, 6:] = M2
    D = np.zeros((4, 2))
    D[2, 0] = m.Dur[0]
    return control.ss(A, B, C, D, scenario.simulation.control_period,
                      states=[*STATE_NAMES, "int_e", *_eps_names(n)], inputs=["r", "sigma2"],
                      outputs=["q", "q_dot", "u", "sigma_hat"], name=f"loop-{scenario.name}")


def loop_gain(scenario: Scenario, gains: Gains, *, angle: float = 0.0):
    """The return ratio at the plant input, L = -(u / v) with the loop cut at v.

    Discrete at the control period; the closed loop is 1/(1 + L) in python-control's
    negative-feedback convention; :func:`loop_margins` gives its gain and phase margins.
    Input v [V], output -u [V] (named ``u_return``).
    """
    control = _control()
    m = _loop_matrices(scenario, gains, _check_angle(angle))
    return control.ss(m.A, m.Bv[:, None], -m.Cu[None, :], np.zeros((1, 1)),
                      scenario.simulation.control_period,
                      states=[*STATE_NAMES, "int_e", *_eps_names(m.n_eps)], inputs=["v"],
                      outputs=["u_return"], name=f"loop-gain-{scenario.name}")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class LinearReport:
    """What ``twin linearize`` writes: the systems and their numbers.

    Attributes
    ----------
    plant, extended, loop, loop_gain
        The systems of :func:`plant_system`, :func:`extended`, :func:`closed_loop`,
        :func:`loop_gain`.
    data
        JSON-able numbers: matrices, margins, closed-loop poles with damping and natural
        frequency, the synthesis eigenvalues, the units of every name.
    """

    plant: Any
    extended: Any
    loop: Any
    loop_gain: Any
    data: dict[str, Any]


def _pole_rows(poles: np.ndarray, T: float) -> list[dict[str, float]]:
    rows = []
    for z in sorted(poles, key=lambda p: (-abs(p), p.imag)):
        s = complex(np.log(complex(z))) / T  # the equivalent continuous pole
        wn = abs(s)
        rows.append({"z_re": float(z.real), "z_im": float(z.imag), "abs_z": float(abs(z)),
                     "s_re": s.real, "s_im": s.imag, "natural_frequency_rad_s": wn,
                     "damping": -s.real / wn if wn > 0 else 1.0})
    return rows


#: Frequency grid of :func:`loop_margins`: points per decade up to the Nyquist frequency.
MARGIN_GRID_PER_DECADE = 400


def _response(system, omega: np.ndarray) -> np.ndarray:
    return np.asarray(system.frequency_response(omega).complex, dtype=complex).reshape(-1)


def loop_margins(loop, *, omega_min: float = 1e-3) -> dict[str, Any]:
    """Gain and phase margins of a discrete SISO return ratio ``loop`` (negative feedback).

    Evaluated from the state-space frequency response on a dense logarithmic grid from
    ``omega_min`` to the Nyquist frequency π/T, each crossing refined by Brent's method
    (``control.margin`` goes through a transfer function, which is ill-conditioned for this
    eighth-order loop with two poles at z = 1, and returned crossings where L is not real).

    Returns
    -------
    dict
        ``phase_crossovers`` [(ω [rad/s], L real)], ``gain_crossovers`` [(ω, phase margin
        [deg])], ``gain_margin_upper`` (the smallest factor > 1 that puts L on -1; None if
        none), ``gain_margin_lower`` (the largest factor < 1; None if none), their dB,
        ``phase_margin_deg`` (the smallest |PM| over the gain crossovers, sign kept).
    """
    from scipy.optimize import brentq

    T = float(loop.dt)
    top = math.pi / T * (1.0 - 1e-9)
    n = max(16, int(MARGIN_GRID_PER_DECADE * math.log10(top / omega_min)))
    w = np.logspace(math.log10(omega_min), math.log10(top), n)
    L = _response(loop, w)

    def at(x: float) -> complex:
        return complex(_response(loop, np.array([x]))[0])

    def roots(f_values: np.ndarray, f) -> list[float]:
        idx = np.nonzero(np.sign(f_values[:-1]) * np.sign(f_values[1:]) < 0)[0]
        return [brentq(f, w[i], w[i + 1], xtol=1e-12, rtol=1e-12) for i in idx]

    phase_x = [(wx, at(wx).real) for wx in roots(L.imag, lambda x: at(x).imag)]
    phase_x = [(wx, re) for wx, re in phase_x if re < 0.0]  # L on the negative real axis
    gain_x = [(wx, math.degrees(math.pi + np.angle(at(wx))))
              for wx in roots(np.abs(L) - 1.0, lambda x: abs(at(x)) - 1.0)]
    gain_x = [(wx, (pm + 180.0) % 360.0 - 180.0) for wx, pm in gain_x]
    factors = [-1.0 / re for _, re in phase_x]
    upper = min((k for k in factors if k > 1.0), default=None)
    lower = max((k for k in factors if k < 1.0), default=None)
    pm = min((p for _, p in gain_x), key=abs, default=None)
    return {"at": "plant input (loop cut at v)",
            "phase_crossovers": [[wx, re] for wx, re in phase_x],
            "gain_crossovers": [[wx, p] for wx, p in gain_x],
            "gain_margin_upper": upper,
            "gain_margin_upper_db": None if upper is None else 20.0 * math.log10(upper),
            "gain_margin_lower": lower,
            "gain_margin_lower_db": None if lower is None else 20.0 * math.log10(lower),
            "phase_margin_deg": pm}


def linear_report(scenario: Scenario, gains: Gains, *, angle: float = 0.0) -> LinearReport:
    """Build every system of this module and the numbers ``linear.json`` holds."""
    from twin.control.synthesis.verification import gain_report

    angle = _check_angle(angle)
    p = plant_system(scenario.plant, angle=angle)
    ext = extended(scenario.plant, angle=angle)
    cl = closed_loop(scenario, gains, angle=angle)
    lg = loop_gain(scenario, gains, angle=angle)
    margins = loop_margins(lg)
    T = scenario.simulation.control_period
    poles = np.linalg.eigvals(cl.A)
    syn = gain_report(gains, scenario.plant)
    data = {
        "format": "twin-linear/1",
        "scenario": scenario.name,
        "gains": gains.name,
        "angle_rad": angle,
        "control_period_s": T,
        "units": UNITS,
        "plant": {"states": list(p.state_labels), "A": p.A.tolist(), "B": p.B.tolist(),
                  "C": p.C.tolist(), "D": p.D.tolist(),
                  "poles": [[z.real, z.imag] for z in np.linalg.eigvals(p.A)]},
        "extended": {"states": list(ext.state_labels), "inputs": list(ext.input_labels),
                     "A": ext.A.tolist(), "B": ext.B.tolist()},
        "margins": margins,
        "closed_loop": {"states": list(cl.state_labels), "poles": _pole_rows(poles, T),
                        "stable": bool(np.abs(poles).max() < 1.0)},
        "synthesis_eigenvalues": {"A_star_plus_B_star_K": syn["eig_AK"],
                                  "observer": syn["eig_observer"]},
    }
    return LinearReport(plant=p, extended=ext, loop=cl, loop_gain=lg, data=data)


def bode_data(system, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|G(jω)| and the unwrapped phase of a SISO ``system`` [-, deg] on ``omega`` [rad/s]."""
    resp = system.frequency_response(omega)
    g = np.asarray(resp.complex).reshape(-1)
    return np.abs(g), np.degrees(np.unwrap(np.angle(g)))
