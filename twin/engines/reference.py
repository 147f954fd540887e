"""Analytic reference engine: eq. (4) stepped exactly in its linear part.

Source: Zhou, Lin, Yi, IEEE Access (shared ``paper/paper.md``), eq. (3)-(4).

Over one step of length h with the applied voltage v held (zero-order hold),

    x(t+h) = Φ x(t) + Γ_B v + Γ_C h(x1(t + h/2)),   x1(t + h/2) ≈ x1 + x2 h/2,

where Φ = e^{A h} and Γ_B, Γ_C are the exact ZOH integrals (:func:`twin.model.step_matrices`).
The linear dynamics, including the stiff electrical pole -R_s/L = -2400 1/s and the
spring, are exact; only the gravity term is approximated, by its value at the predicted
midpoint, which makes the scheme second order in h (the first-order error terms cancel).
Works for every plant variant, including the non-physical printed ``paper`` matrices.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from twin.engines import Engine
from twin.model import Plant, step_matrices

__all__ = ["ReferenceEngine"]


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
        m = step_matrices(plant, self.dt)
        self._phi = m.Phi.tolist()
        self._gb = m.Gamma_B.tolist()
        self._gc = m.Gamma_C.tolist()
        self._gravity = float(plant.gravity_torque)
        self._x = [0.0] * 5

    def reset(self, x0: Sequence[float]) -> None:
        self._x = [float(v) for v in x0]

    def step(self, v: float) -> None:
        x = self._x
        x0, x1, x2, x3, x4 = x
        # h at the predicted midpoint of the step (second-order gravity, see module doc)
        g = -self._gravity * math.sin(x0 + 0.5 * self.dt * x1)
        gb, gc = self._gb, self._gc
        for i, r in enumerate(self._phi):
            x[i] = (r[0] * x0 + r[1] * x1 + r[2] * x2 + r[3] * x3 + r[4] * x4
                    + gb[i] * v + gc[i] * g)

    def state(self) -> list[float]:
        return list(self._x)
