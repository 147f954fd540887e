"""Analytic reference engine: eq. (4) stepped exactly in its linear part.

Source: Zhou, Lin, Yi, IEEE Access, eq. (3)-(4).

Over one step of length h with the applied voltage v held (zero-order hold),

    x(t+h) = Φ x(t) + Γ_B v + Γ_C h(x1(t + h/2)),   x1(t + h/2) ≈ x1 + x2 h/2,

where Φ = e^{A h} and Γ_B, Γ_C are the exact ZOH integrals (:func:`twin.plant.model.step_matrices`).
The linear dynamics, including the stiff electrical pole -R_s/L = -2400 1/s and the
spring, are exact; only the gravity term is approximated, by its value at the predicted
midpoint, which makes the scheme second order in h (the first-order error terms cancel).
Works for every plant variant, including the non-physical printed ``paper`` matrices.

The step is written once in the restricted style of :mod:`twin.control.observer` (indexing,
``range`` loops, float arithmetic) and built either as plain Python on lists (the engine below, the
oracle) or compiled on arrays (:func:`build_reference_step`, used by :mod:`twin.sim.fast`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from twin.errors import ConfigError
from twin.plant.engines import Engine
from twin.plant.model import Plant, channel_column, channel_gamma, make_plant, step_matrices

__all__ = [
    "ReferenceEngine",
    "ReferenceStepCoefficients",
    "build_reference_step",
    "build_reference_step_torque",
    "reference_step",
    "reference_step_coefficients",
    "reference_step_torque",
    "rotor_gamma",
]


class ReferenceStepCoefficients(NamedTuple):
    """Constants of one exact-ZOH step (lists in plain Python, arrays when compiled).

    Attributes
    ----------
    Phi : (5, 5)
        e^{A h}.
    Gamma_B, Gamma_C : (5,)
        ZOH integrals of B and C over the step.
    gravity_torque
        M g l of h(x) = -M g l sin(x1). [N·m]
    half_dt
        h/2, the lead of the gravity midpoint. [s]
    """

    Phi: Any
    Gamma_B: Any
    Gamma_C: Any
    gravity_torque: float
    half_dt: float


#: Step matrices computed lately, by (A, B, C, dt) bytes: a campaign runs one perturbed plant
#: with every controller, and the matrix exponential (~10 ms) is a visible share of a run.
_STEP_CACHE: dict[bytes, tuple[list, list, list]] = {}
_STEP_CACHE_SIZE = 64


def reference_step_coefficients(plant: Plant, dt: float) -> ReferenceStepCoefficients:
    """The step constants of ``plant`` at physics step ``dt`` [s], as nested lists (new lists
    on every call; the same numbers for the same A, B, C and dt).

    Raises
    ------
    ConfigError
        The plant has friction eq. (3) lacks (``PlantParams.unmodelled_friction``): this
        engine would silently drop it.
    """
    for name, value in plant.params.unmodelled_friction.items():
        raise ConfigError(f"plant.{name} must be 0 on the reference engine (eq. (3) has no "
                          f"such friction; the mujoco and dcmotor engines model it); got "
                          f"{value:g}")
    key = b"".join(np.ascontiguousarray(a, dtype=float).tobytes()
                   for a in (plant.A, plant.B, plant.C, np.array([float(dt)])))
    hit = _STEP_CACHE.get(key)
    if hit is None:
        m = step_matrices(plant, float(dt))
        hit = (m.Phi.tolist(), m.Gamma_B.tolist(), m.Gamma_C.tolist())
        if len(_STEP_CACHE) >= _STEP_CACHE_SIZE:
            _STEP_CACHE.pop(next(iter(_STEP_CACHE)))  # the oldest entry
        _STEP_CACHE[key] = hit
    phi, gb, gc = hit
    return ReferenceStepCoefficients(Phi=[list(r) for r in phi], Gamma_B=list(gb),
                                     Gamma_C=list(gc),
                                     gravity_torque=float(plant.gravity_torque),
                                     half_dt=0.5 * float(dt))


def build_reference_step(jit=None):
    """Return ``reference_step(x, v, co)``, compiled with ``jit`` if given (e.g. numba.njit).

    Advances the state ``x`` (5, in place) by one step with the voltage ``v`` [V] held:
    x <- Φ x + Γ_B v + Γ_C h(x1 + x2 h/2) (module docstring); ``co`` is a
    :class:`ReferenceStepCoefficients`.
    """

    def reference_step(x, v, co):
        x0, x1, x2, x3, x4 = x[0], x[1], x[2], x[3], x[4]
        # h at the predicted midpoint of the step (second-order gravity, see module doc)
        g = -co.gravity_torque * math.sin(x0 + co.half_dt * x1)  # h = -M g l sin(x1), eq. (4)
        Phi, gb, gc = co.Phi, co.Gamma_B, co.Gamma_C
        for i in range(5):
            r = Phi[i]
            x[i] = (r[0] * x0 + r[1] * x1 + r[2] * x2 + r[3] * x3 + r[4] * x4
                    + gb[i] * v + gc[i] * g)

    return reference_step if jit is None else jit(reference_step)


def build_reference_step_torque(jit=None):
    """Return ``reference_step_torque(x, v, link, rotor, co, gamma_r)``, compiled with ``jit``.

    :func:`build_reference_step`'s step with disturbance torques held over the step: a link
    torque ``link`` [N·m] enters beside the gravity torque through C (Γ_C (h + τ_link)), a
    rotor torque ``rotor`` [N·m] through the rotor column E_R (``gamma_r`` = Γ_R, its ZOH
    integral; :func:`twin.plant.model.channel_column`):

        x <- Φ x + Γ_B v + Γ_C (h(x1 + x2 h/2) + τ_link) + Γ_R τ_rotor.
    """

    def reference_step_torque(x, v, link, rotor, co, gamma_r):
        x0, x1, x2, x3, x4 = x[0], x[1], x[2], x[3], x[4]
        g = -co.gravity_torque * math.sin(x0 + co.half_dt * x1)  # h = -M g l sin(x1), eq. (4)
        g += link  # a link torque enters where h does, through C
        Phi, gb, gc = co.Phi, co.Gamma_B, co.Gamma_C
        for i in range(5):
            r = Phi[i]
            x[i] = (r[0] * x0 + r[1] * x1 + r[2] * x2 + r[3] * x3 + r[4] * x4
                    + gb[i] * v + gc[i] * g + gamma_r[i] * rotor)

    return reference_step_torque if jit is None else jit(reference_step_torque)


#: Γ_R computed lately, by (A, E_R, dt) bytes: every compiled run packs it (a matrix
#: exponential, ~7 ms), and a campaign runs one plant with many controllers and disturbances.
_GAMMA_CACHE: dict[bytes, list[float]] = {}


def rotor_gamma(plant: Plant, dt: float) -> list[float]:
    """Γ_R: the ZOH integral of the rotor-torque column over ``dt`` [s], as a list (5); a new
    list on every call, the same numbers for the same A, column and dt."""
    column = channel_column(plant, "rotor_torque")
    key = b"".join(np.ascontiguousarray(a, dtype=float).tobytes()
                   for a in (plant.A, column, np.array([float(dt)])))
    hit = _GAMMA_CACHE.get(key)
    if hit is None:
        hit = channel_gamma(plant, float(dt), column).tolist()
        if len(_GAMMA_CACHE) >= _STEP_CACHE_SIZE:
            _GAMMA_CACHE.pop(next(iter(_GAMMA_CACHE)))  # the oldest entry
        _GAMMA_CACHE[key] = hit
    return list(hit)


#: The plain-Python reference steps (the oracles of every compiled path).
reference_step = build_reference_step()
reference_step_torque = build_reference_step_torque()


class ReferenceEngine(Engine):
    """Exact-ZOH reference engine (plain Python floats; see the module docstring).

    Parameters
    ----------
    plant
        Any plant variant.
    dt
        Physics step. [s]
    """

    name = "reference"

    def __init__(self, plant: Plant, dt: float):
        self.plant = plant
        self.dt = float(dt)
        #: Constants of :func:`reference_step` (shared with the compiled path).
        self.coefficients = reference_step_coefficients(plant, self.dt)
        #: Γ_R of the rotor-torque channel (:func:`rotor_gamma`).
        self.gamma_rotor = rotor_gamma(plant, self.dt)
        self._nominal = (plant, self.coefficients, self.gamma_rotor)
        self._x = [0.0] * 5

    def reset(self, x0: Sequence[float]) -> None:
        self.plant, self.coefficients, self.gamma_rotor = self._nominal
        self._x = [float(v) for v in x0]

    def step(self, v: float) -> None:
        reference_step(self._x, v, self.coefficients)

    def step_torque(self, v: float, link_torque: float, rotor_torque: float) -> None:
        reference_step_torque(self._x, v, link_torque, rotor_torque, self.coefficients,
                              self.gamma_rotor)

    def change_plant(self, params) -> None:
        """The payload: Φ, Γ of the plant with the new link (F and M g l), state kept."""
        plant = make_plant(params)
        self.plant = plant
        self.coefficients = reference_step_coefficients(plant, self.dt)
        self.gamma_rotor = rotor_gamma(plant, self.dt)

    def state(self) -> list[float]:
        return list(self._x)
