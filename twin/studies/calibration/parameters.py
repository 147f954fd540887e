"""The physical parameters a calibration fits, their scaling, and the map to :class:`PlantParams`.

Source: Zhou, Lin, Yi, IEEE Access, eq. (1)-(4). The model the data see is

    F q̈   = -K (q - q_m) - H q̇ - M g l sin q - τ_c,link          (link, eq. (3))
    J q̈_m =  K (q - q_m) + k_t i_q - τ_c,rotor                    (rotor)
    L_s i̇_q = v - R_s i_q - k_t q̇_m                              (q-axis, eq. (1) with i_d = 0)

with k_t = l_p ψ used twice, as the torque constant and as the back-EMF constant (the identity
the model implies; ψ is fitted once and l_p stays fixed). τ_c are the optional Coulomb frictions
(:data:`FRICTION`).

Identifiable combinations (from v to q, q_m, i_q)
    With i_q logged, all eight of K, F, H, J, R_s, L_s, ψ, M g l are identifiable: the q-axis
    equation pins k_t in absolute units (v is known), the rotor equation then pins J and K, the
    link equation F, H and M g l. Without i_q the current is latent and one scale is lost:
    multiplying K, F, H, J, M g l by one factor c and dividing L_s, R_s by it (the current
    then scales by c, its torque with the mechanics) leaves q and q_m unchanged, so only
    ratios are seen (fix one of them, e.g. J, to the datasheet value).
    M and l are never separated (only M g l acts), nor ψ from l_p (only l_p ψ acts). An input
    that never deflects the spring (slow, gravity off) leaves K unseen; a log without current
    transients leaves L_s unseen. :mod:`twin.studies.calibration.uncertainty` checks this on
    the data rather than trusting these rules.

Scaling
    The optimiser works on z_j = ln(θ_j / θ_j,start) for the positive parameters (positivity is
    then automatic; the bounds keep each within a factor :data:`LOG_BOUND` of its start) and on
    z = τ_c / τ_ref (bounded below by 0) for the frictions, τ_ref = 1 % of the stall torque.
Layer: studies (6).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from twin.config import PlantParams
from twin.errors import ConfigError

__all__ = [
    "FRICTION",
    "LOG_BOUND",
    "PARAMETERS",
    "PHYSICAL",
    "ModelParams",
    "Scaling",
    "from_plant",
    "make_scaling",
    "to_plant",
]

#: The positive physical parameters, by their command-line names: (PlantParams field or
#: derived quantity, unit, description).
PHYSICAL: dict[str, tuple[str, str]] = {
    "K": ("N·m/rad", "spring stiffness"),
    "F": ("kg·m²", "link inertia"),
    "H": ("N·m·s/rad", "link viscous friction"),
    "J": ("kg·m²", "rotor inertia"),
    "R_s": ("Ω", "stator resistance"),
    "L_s": ("H", "stator inductance"),
    "psi": ("Wb", "flux linkage ψ (k_t = l_p ψ)"),
    "mgl": ("N·m", "gravity torque amplitude M g l"),
}
#: The Coulomb frictions (on with ``--friction link,rotor``). [N·m]
FRICTION: dict[str, tuple[str, str]] = {
    "Fc_link": ("N·m", "Coulomb friction torque on the link"),
    "Fc_rotor": ("N·m", "Coulomb friction torque on the rotor"),
}
PARAMETERS = (*PHYSICAL, *FRICTION)
#: Each positive parameter stays within this factor of its start. [-]
LOG_BOUND = 20.0


class ModelParams(NamedTuple):
    """One parameter set of the open-loop model (SI units; see the module docstring)."""

    K: float
    F: float
    H: float
    J: float
    R_s: float
    L_s: float
    psi: float
    mgl: float
    Fc_link: float = 0.0
    Fc_rotor: float = 0.0


def from_plant(p: PlantParams) -> ModelParams:
    """The model parameters of a physical plant (``paper`` has no physical parameters)."""
    if p.variant == "paper":
        raise ConfigError("the start plant must be a physical variant (consistent or table1); "
                          "got 'paper' (printed matrices, no K, F, H, J to fit)")
    return ModelParams(K=p.spring_stiffness, F=p.link_inertia, H=p.link_friction,
                       J=p.rotor_inertia, R_s=p.resistance, L_s=p.inductance,
                       psi=p.flux_linkage, mgl=p.gravity_torque,
                       Fc_link=float(getattr(p, "link_coulomb_friction", 0.0)),
                       Fc_rotor=float(getattr(p, "rotor_coulomb_friction", 0.0)))


def to_plant(m: ModelParams, start: PlantParams) -> PlantParams:
    """``start`` with the fitted values of ``m`` (the frictions are not PlantParams fields).

    Only M g l is seen, not M and l: the link is written as the consistent plant's uniform
    rod of inertia F and gravity torque M g l, i.e. l = (3/4) F g / (M g l) and
    M = (M g l)/(g l) (M l² = 3F/4 satisfies the parallel-axis bound M l² <= F and gives back
    the consistent plant's 0.1 kg at 0.415 m). With gravity off the start's M and l stay.
    The MuJoCo-only frictions of the start (``link_coulomb_friction``,
    ``rotor_coulomb_friction``, ``rotor_friction``) are set to 0: the fitted model has no such
    terms (a fitted Coulomb friction is the smoothed model's, reported beside the plant by
    :mod:`.outputs`), and the reference engine refuses them.
    """
    changes = dict(spring_stiffness=m.K, link_inertia=m.F, link_friction=m.H,
                   rotor_inertia=m.J, resistance=m.R_s, inductance=m.L_s, flux_linkage=m.psi)
    for name in ("link_coulomb_friction", "rotor_coulomb_friction", "rotor_friction"):
        if hasattr(start, name):
            changes[name] = 0.0
    if start.gravity and m.mgl > 0.0:
        g = start.gravity_accel
        com = 0.75 * m.F * g / m.mgl
        changes.update(link_com=com, link_mass=m.mgl / (g * com))
    return dataclasses.replace(start, **changes)


@dataclass(frozen=True, slots=True, kw_only=True)
class Scaling:
    """The map between the optimiser's vector z and the model parameters (module docstring).

    Attributes
    ----------
    start
        The start values (fixed parameters keep them).
    free
        Names of the free parameters, in the order of z.
    friction_ref
        τ_ref of the friction scaling. [N·m]
    """

    start: ModelParams
    free: tuple[str, ...]
    friction_ref: float

    def __post_init__(self) -> None:
        for name in self.free:
            if name not in PARAMETERS:
                raise ConfigError(f"--free must name parameters among {', '.join(PARAMETERS)}; "
                                  f"got {name!r}")
            if name in PHYSICAL and not getattr(self.start, name) > 0.0:
                raise ConfigError(f"free parameter {name} must start positive (it is fitted "
                                  f"on a log scale); got {getattr(self.start, name)!r} "
                                  f"[{PHYSICAL[name][0]}]"
                                  + (" (gravity is off in the start plant)"
                                     if name == "mgl" else ""))
        if len(set(self.free)) != len(self.free):
            raise ConfigError(f"--free must name each parameter once; got {','.join(self.free)}")

    def is_log(self, name: str) -> bool:
        return name in PHYSICAL

    def to_z(self, m: ModelParams) -> list[float]:
        """z of the parameter set ``m``."""
        return [math.log(getattr(m, n) / getattr(self.start, n)) if self.is_log(n)
                else getattr(m, n) / self.friction_ref for n in self.free]

    def to_params(self, z: Sequence[float]) -> ModelParams:
        """The parameter set of ``z``."""
        values = self.start._asdict()
        for n, zj in zip(self.free, z, strict=True):
            values[n] = (getattr(self.start, n) * math.exp(zj) if self.is_log(n)
                         else self.friction_ref * zj)
        return ModelParams(**values)

    def bounds(self) -> tuple[list[float], list[float]]:
        """Lower and upper bounds of z."""
        b = math.log(LOG_BOUND)
        lo = [-b if self.is_log(n) else 0.0 for n in self.free]
        hi = [b if self.is_log(n) else math.inf for n in self.free]
        return lo, hi

    def value_scale(self, name: str, value: float) -> float:
        """dθ/dz at ``value``: θ for a log parameter, τ_ref for a friction."""
        return value if self.is_log(name) else self.friction_ref


def make_scaling(start: ModelParams, free: Sequence[str], stall_torque: float) -> Scaling:
    """The :class:`Scaling` of ``free`` around ``start``; τ_ref = 1 % of the stall torque."""
    return Scaling(start=start, free=tuple(free), friction_ref=0.01 * stall_torque)
