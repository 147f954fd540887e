"""Sample-rate check: is the control period short enough for the observer and the controller?

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access, eq. (9), (10).

The design is continuous-time; the twin samples the observer (9) and the law (10) every
control period T and holds u in between. The observer's ε̂ update is forward Euler
(:mod:`twin.control.observer`), and a zero-order-hold state feedback only follows its
continuous design while T is short against its fastest closed-loop pole. A pole λ with
|λ|·T above :data:`POLE_PERIOD_LIMIT` is beyond that accuracy: :func:`sample_rate_findings`
names each such pole of M1 + L B* M2 (observer) and A* + B* K (controller). Layer: control.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.config import PlantParams
from twin.control.gains import Gains
from twin.plant.model import extended_system, make_plant

__all__ = ["POLE_PERIOD_LIMIT", "SampleRateFinding", "sample_rate_findings"]

#: Largest |λ|·T accepted. Measured on paper-itw (observer pole -716 rad/s, 60 s run, physics
#: step 1e-4 s): the tail σ̂2 RMS error is 0.011, 0.009, 0.009 V at |λ|T = 0.14, 0.36, 0.72,
#: then 0.019 V at 1.43, 0.058 V at 3.6 and 3.4 V at 7.2 (T = 0.01 s). Up to 1 the sampled
#: observer is as good as the finely sampled one; past it the error grows with T.
POLE_PERIOD_LIMIT = 1.0


@dataclass(frozen=True, slots=True, kw_only=True)
class SampleRateFinding:
    """One pole too fast for the control period."""

    loop: str  # "observer" (M1 + L B* M2) or "controller" (A* + B* K)
    pole: complex  # [rad/s]
    period: float  # [s]

    @property
    def product(self) -> float:
        """|λ|·T (dimensionless)."""
        return abs(self.pole) * self.period

    def as_dict(self) -> dict:
        """The finding as plain JSON values (summary.json's ``sample_rate_warnings``)."""
        return {"loop": self.loop, "pole_re": float(self.pole.real),
                "pole_im": float(self.pole.imag), "period_s": float(self.period),
                "pole_times_period": float(self.product), "limit": POLE_PERIOD_LIMIT,
                "message": self.message()}

    def message(self) -> str:
        z = self.pole
        pole = f"{z.real:.4g}" + (f"{z.imag:+.4g}j" if abs(z.imag) > 0 else "")
        longest = POLE_PERIOD_LIMIT / abs(z)
        return (f"{self.loop} pole {pole} rad/s times the control period {self.period:g} s "
                f"is {self.product:.3g}, beyond the {POLE_PERIOD_LIMIT:g} the sampled "
                f"{self.loop} is accurate to; use --control-period <= {longest:.2g} s")


def sample_rate_findings(gains: Gains, plant: PlantParams,
                         period: float) -> tuple[SampleRateFinding, ...]:
    """Poles of the observer and of the controlled loop with |λ|·``period`` > the limit.

    Parameters
    ----------
    gains
        The gains run (K, L and the design model M1, M2).
    plant
        The plant they run on (A*, B*).
    period
        Control period T. [s]

    Returns
    -------
    tuple of SampleRateFinding
        The fastest offending stable pole of each loop (at most one per loop; conjugate pairs
        once), empty when the period suits both. Poles with Re λ >= 0 are left to the
        Hurwitz check of :mod:`twin.control.integrity`: no period makes them accurate.
    """
    ext = extended_system(make_plant(plant))
    m = gains.design_model
    loops = {
        "observer": np.asarray(m.M1) + np.outer(gains.L_matrix @ ext.B, np.asarray(m.M2)),
        "controller": ext.A + np.outer(ext.B, gains.K),
    }
    found = []
    for loop, M in loops.items():
        with np.errstate(all="ignore"):
            poles = np.linalg.eigvals(M) if np.isfinite(M).all() else np.array([])
        poles = poles[poles.real < 0]  # an unstable pole is the integrity check's finding
        if not poles.size:
            continue
        fastest = complex(poles[int(np.argmax(np.abs(poles)))])
        if fastest.imag < 0:
            fastest = fastest.conjugate()
        if abs(fastest) * period > POLE_PERIOD_LIMIT:
            found.append(SampleRateFinding(loop=loop, pole=fastest, period=period))
    return tuple(found)
