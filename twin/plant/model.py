"""Plant model: eq. (1)-(4) and the extended system (7). Pure math, no I/O.

Source: Zhou, Lin, Yi, IEEE Access; readings of misprints follow
``docs/errata.md``. State x = [x1, x2, x3, x4, x5] = [q, q̇, q_m, q̇_m, i_q]
[rad, rad/s, rad, rad/s, A]; the plant input is the saturated q-axis voltage
v = sat(u_q + σ2) [V].

Every variant is written in the form (4),

    ẋ = A x + B v + C h(x),   h(x) = -M g l sin(x1),   y = D x,

so that one integrator serves all of them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from twin.config import PayloadParams, PlantParams
from twin.errors import ConfigError, ParameterError

__all__ = [
    "N_STATE",
    "ExtendedSystem",
    "Plant",
    "StepMatrices",
    "channel_column",
    "channel_gamma",
    "derived_matrices",
    "eq3_matrices",
    "extended_system",
    "make_plant",
    "paper_matrices",
    "payload_params",
    "saturate",
    "state_derivative",
    "step_matrices",
]

N_STATE = 5
#: Names of the state components, in order.
STATE_NAMES = ("q", "q_dot", "q_m", "q_m_dot", "i_q")


def saturate(w: float, limit: float = 1.0) -> float:
    """Saturation sat(w) = sign(w)·min{limit, |w|}.

    Implements the sat() of eq. (1) with the absolute value the print lacks and a
    configurable limit (errata E2; the paper's limit is 1).
    """
    if w > limit:
        return limit
    if w < -limit:
        return -limit
    return w


def _frozen(a) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


def derived_matrices(p: PlantParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C of (4) derived symbolically from eq. (3) (errata E3).

    Returns
    -------
    A : ndarray, shape (5, 5)
        [[0, 1, 0, 0, 0], [-K/F, -H/F, K/F, 0, 0], [0, 0, 0, 1, 0],
        [K/J, 0, -K/J, 0, l_p ψ/J], [0, 0, 0, -l_p ψ/L, -R_s/L]].
    B : ndarray, shape (5,)
        [0, 0, 0, 0, 1/L]. [A/(V·s)]
    C : ndarray, shape (5,)
        [0, 1/F, 0, 0, 0]; h = -M g l sin(x1) is a torque. [1/(kg·m²)]
    """
    return eq3_matrices(K=p.spring_stiffness, F=p.link_inertia, H=p.link_friction,
                        J=p.rotor_inertia, kt=p.torque_constant, R=p.resistance, L=p.inductance)


def eq3_matrices(*, K: float, F: float, H: float, J: float, kt: float, R: float,
                 L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C of (4) from the values of eq. (3) (see :func:`derived_matrices`).

    K [N·m/rad], F [kg·m²], H [N·m·s/rad], J [kg·m²], kt = l_p ψ [N·m/A], R [Ω], L [H]; no
    validation (the robust synthesis evaluates it at the vertices of a parameter box).
    """
    A = np.array([
        [0.0, 1.0, 0.0, 0.0, 0.0],
        [-K / F, -H / F, K / F, 0.0, 0.0],  # eq. (3), restoring spring sign (errata E1)
        [0.0, 0.0, 0.0, 1.0, 0.0],
        [K / J, 0.0, -K / J, 0.0, kt / J],
        [0.0, 0.0, 0.0, -kt / L, -R / L],  # Departs from (4) as printed: -l_p ψ/L, not -l_p ψ
    ])
    B = np.array([0.0, 0.0, 0.0, 0.0, 1.0 / L])
    C = np.array([0.0, 1.0 / F, 0.0, 0.0, 0.0])  # Departs from (4) as printed: 1/F (errata E3)
    return A, B, C


def paper_matrices() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The numeric A, B, C printed in Sec. V, digit for digit (errata E5).

    They are not the matrices eq. (3) gives with Table 1 (signs, -0.047, 150, -0.486, 40,
    C = e2); kept for reproduction only.
    """
    A = np.array([
        [0.0, 1.0, 0.0, 0.0, 0.0],
        [50.0, -0.047, -50.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0, 0.0],
        [150.0, 0.0, -150.0, 0.0, 21.504],
        [0.0, 0.0, 0.0, -0.486, -2400.0],
    ])
    B = np.array([0.0, 0.0, 0.0, 0.0, 40.0])
    C = np.array([0.0, 1.0, 0.0, 0.0, 0.0])
    return A, B, C


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Plant:
    """A plant variant in the form (4): ẋ = A x + B v + C h(x), h = -gravity_torque·sin(x1).

    Attributes
    ----------
    params
        The parameters it was built from.
    A, B, C, D
        System matrices, shapes (5, 5), (5,), (5,), (5,).
    gravity_torque
        Amplitude M g l of h; zero when gravity is off. [N·m]
    voltage_limit
        Saturation limit of the applied voltage. [V]
    physical
        True when the matrices come from eq. (3), i.e. a real spring-coupled two-inertia
        system MuJoCo can represent; False for the printed ``paper`` matrices.
    """

    params: PlantParams
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    gravity_torque: float
    voltage_limit: float
    physical: bool

    @property
    def name(self) -> str:
        """The variant name (``paper``, ``table1``, ``consistent``)."""
        return self.params.variant

    def h(self, x1: float) -> float:
        """Gravity term h(x) = -M g l sin(x1) of (4). [N·m]"""
        return -self.gravity_torque * math.sin(x1)


def make_plant(params: PlantParams) -> Plant:
    """Build the plant variant named by ``params.variant``."""
    if params.variant == "paper":
        A, B, C = paper_matrices()
    else:
        A, B, C = derived_matrices(params)
    D = np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    return Plant(
        params=params, A=_frozen(A), B=_frozen(B), C=_frozen(C), D=_frozen(D),
        gravity_torque=params.gravity_torque, voltage_limit=params.voltage_limit,
        physical=params.variant != "paper",
    )


def state_derivative(plant: Plant, x: np.ndarray, v: float) -> np.ndarray:
    """ẋ = A x + B v + C h(x) of (4), with v the applied (already saturated) voltage.

    Parameters
    ----------
    x : ndarray, shape (5,)
        Plant state.
    v
        Applied q-axis voltage sat(u_q + σ2). [V]
    """
    x = np.asarray(x, dtype=float)
    return plant.A @ x + plant.B * v + plant.C * plant.h(x[0])


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ExtendedSystem:
    """Extended system (7) with χ̄ = [x; ∫e], e = y - y_d (errata E10).

    Attributes
    ----------
    A, B, C, Cbar, D
        A* = [[A, 0], [D, 0]] (6, 6); B* = [B; 0] (6,); C* = [C; 0] (6,);
        C̄ = [0, 0, 0, 0, 0, -1] (6,); D* = [D, 0] (6,).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Cbar: np.ndarray
    D: np.ndarray


def extended_system(plant: Plant) -> ExtendedSystem:
    """A*, B*, C*, C̄, D* of eq. (7)."""
    A = np.zeros((6, 6))
    A[:5, :5] = plant.A
    A[5, :5] = plant.D  # eq. (7): d/dt ∫e = D x - y_d
    B = np.append(plant.B, 0.0)
    C = np.append(plant.C, 0.0)
    Cbar = np.zeros(6)
    Cbar[5] = -1.0
    D = np.append(plant.D, 0.0)
    return ExtendedSystem(A=_frozen(A), B=_frozen(B), C=_frozen(C), Cbar=_frozen(Cbar),
                          D=_frozen(D))


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class StepMatrices:
    """Exact zero-order-hold discretisation of the linear part of (4) over one step.

    x(t+h) = Phi x(t) + Gamma_B v + Gamma_C h̄ holds exactly when v and the gravity term h̄
    are constant over the step; the stiff electrical pole -R_s/L is integrated exactly.

    Attributes
    ----------
    dt
        Step. [s]
    Phi : ndarray, shape (5, 5)
        e^{A h}.
    Gamma_B, Gamma_C : ndarray, shape (5,)
        ∫_0^h e^{A s} ds B and the same for C.
    """

    dt: float
    Phi: np.ndarray
    Gamma_B: np.ndarray
    Gamma_C: np.ndarray


def step_matrices(plant: Plant, dt: float) -> StepMatrices:
    """Matrix exponential of the augmented matrix [[A, B, C], [0, 0, 0]] times dt."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ConfigError(f"dt must be positive and finite; got {dt}")
    n = N_STATE
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = plant.A
    M[:n, n] = plant.B
    M[:n, n + 1] = plant.C
    E = expm(M * dt)
    return StepMatrices(dt=dt, Phi=_frozen(E[:n, :n]), Gamma_B=_frozen(E[:n, n]),
                        Gamma_C=_frozen(E[:n, n + 1]))


# ----------------------------------------------------------------------------------------
# disturbance channels and payloads
# ----------------------------------------------------------------------------------------
def channel_column(plant: Plant, channel: str) -> np.ndarray:
    """The input column E of a torque disturbance τ_d: ẋ = A x + B v + C h(x) + E τ_d.

    ``link_torque``: E = C, the column of the gravity torque h of (4) (a torque on the link
    enters exactly where h does: [0, 1/F, 0, 0, 0] for eq. (3), e2 for the printed
    matrices). ``rotor_torque``: E = e4·A[3, 4]/(l_p ψ), the motor-torque column of A per
    N·m ([0, 0, 0, 1/J, 0] for eq. (3); 21.504/0.486 = 44.2 for the printed matrices). [1/(kg·m²)]
    """
    if channel == "link_torque":
        return np.array(plant.C, dtype=float)
    if channel == "rotor_torque":
        e = np.zeros(N_STATE)
        e[3] = plant.A[3, 4] / plant.params.torque_constant
        return e
    raise ConfigError(f"disturbance.channel must be link_torque or rotor_torque for a torque "
                      f"column; got {channel!r}")


def channel_gamma(plant: Plant, dt: float, column: np.ndarray) -> np.ndarray:
    """ZOH integral ∫_0^h e^{A s} ds E of an input column over one step ``dt`` [s], shape (5,)."""
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ConfigError(f"dt must be positive and finite; got {dt}")
    n = N_STATE
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = plant.A
    M[:n, n] = column
    return _frozen(expm(M * dt)[:n, n])


def payload_params(p: PlantParams, payload: PayloadParams) -> PlantParams:
    """The plant parameters with the payload's point mass on the link.

    A point mass m at distance d from the joint (d = 2·link_com, the tip of the uniform rod,
    when ``payload.distance`` is 0) changes the link's inertia about the joint and its first
    moment together, eq. (3) with

        F' = F + m d²,   M' = M + m,   l' = (M l + m d) / (M + m),

    so the gravity torque becomes (M l + m d) g. Motor, spring and friction are kept.

    Raises
    ------
    ConfigError
        The ``paper`` plant (its printed matrices do not contain F), or no distance (link_com
        = 0 and distance = 0).
    ParameterError
        The loaded plant breaks a rule of :class:`PlantParams` (the motor cannot hold it).
    """
    if p.variant == "paper":
        raise ConfigError("disturbance.kind payload must be given a physical plant (table1 or "
                          "consistent); got plant 'paper', whose printed Sec. V matrices have "
                          "no link inertia F to change (docs/errata.md#e5)")
    d = payload.distance if payload.distance > 0.0 else 2.0 * p.link_com
    if not d > 0.0:
        raise ConfigError("disturbance.distance must be > 0 when plant.link_com is 0 (there "
                          "is no rod tip to put the payload at); got 0 m")
    m, M, lc, F = payload.mass, p.link_mass, p.link_com, p.link_inertia
    try:
        return dataclasses.replace(p, link_mass=M + m, link_com=(M * lc + m * d) / (M + m),
                                   link_inertia=F + m * d * d)
    except ParameterError as e:
        raise ParameterError(f"disturbance.mass must leave a plant within the plant's rules "
                             f"once picked up; got {m:g} kg at {d:g} m: {e}") from e
