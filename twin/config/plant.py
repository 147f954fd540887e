"""Physical parameters of the plant: :class:`PlantParams` (Table 1 and its variants).

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access; readings of its misprints follow the project's ``docs/errata.md`` (cited as
"errata E<n>").

A frozen dataclass validated in ``__post_init__``; variants via :func:`dataclasses.replace` or
:meth:`PlantParams.for_variant`. SI units throughout. Layer: config.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, get_args

from twin.config.schema import _choice, nonnegative, positive, schema_dataclass, spec
from twin.errors import ParameterError

__all__ = [
    "CONSISTENT_LINK_MASS",
    "PLANT_VARIANTS",
    "UNMODELLED_FRICTION",
    "PlantParams",
    "uniform_rod_com",
]

PlantVariant = Literal["paper", "table1", "consistent"]
#: Fields of the friction only the MuJoCo engines model (not in eq. (3)).
UNMODELLED_FRICTION = ("link_coulomb_friction", "rotor_coulomb_friction", "rotor_friction")
PLANT_VARIANTS: tuple[str, ...] = get_args(PlantVariant)


def uniform_rod_com(mass: float, inertia_about_joint: float) -> float:
    """COM distance of a uniform slender rod pivoted at one end with the given inertia.

    For a rod of mass ``m`` and length ``l``, ``F = m l^2 / 3`` about its end and the COM is
    at ``l / 2``, so ``l_c = sqrt(3 F / m) / 2``. [m]
    """
    return 0.5 * math.sqrt(3.0 * inertia_about_joint / mass)


# ----------------------------------------------------------------------------------------
# plant
# ----------------------------------------------------------------------------------------
#: Link mass of the `consistent` plant: light enough for the motor to hold it. [kg]
CONSISTENT_LINK_MASS = 0.1
_F = 2.3e-2  # Table 1 link inertia [kg·m²], the default of link_inertia and of link_com's rod


@schema_dataclass("plant")
class PlantParams:
    """Single-joint flexible manipulator with a surface-mounted PMSM, eq. (1)-(3), Table 1.

    Defaults are Table 1 (errata E4 for the units printed wrongly there). Three variants:

    ``paper``
        The numeric A, B, C printed in Sec. V, used exactly as printed (not a mechanical
        system; errata E5). Only ``link_mass``, ``link_com``, ``gravity_accel`` (for the
        gravity amplitude Mgl) and ``voltage_limit`` are read.
    ``table1``
        A, B, C derived from eq. (3) with these values. Table 1's link (M = 19.39 kg at
        l = 1.56 m) is inconsistent with F = 0.023 kg m^2 and too heavy for the motor
        (errata E6); this variant keeps it as printed.
    ``consistent`` (default)
        Eq. (3) with Table 1's motor, spring, friction and link inertia F, but the link is a
        uniform slender rod of mass 0.1 kg whose inertia about the joint is F: length
        sqrt(3F/m) = 0.831 m, COM at 0.415 m, gravity torque amplitude m g l_c = 0.407 N m,
        half of the 0.81 N m the motor holds at |u| <= 1 V. Validation enforces the
        parallel-axis bound m l_c^2 <= F and that the motor can hold the link.

    Fields (type, unit, default, rule, description) are declared once below; the
    reference page ``docs/scenario-schema.md`` is generated from them.
    """

    variant: Annotated[PlantVariant, spec(
        description="Which A, B, C: the printed Sec. V matrices (paper), eq. (3) with Table 1 "
                    "as printed (table1), or eq. (3) with a uniform-rod link (consistent).")] = \
        "consistent"
    spring_stiffness: Annotated[float, positive("N·m/rad", "Joint spring elasticity K.",
                                                toml="optional")] = 1.15
    link_inertia: Annotated[float, positive(
        "kg·m²", "Link moment of inertia about the joint F (Table 1 \"I\").",
        toml="optional")] = _F
    link_friction: Annotated[float, nonnegative(
        "N·m·s/rad", "Link viscous friction H (Table 1 \"B\").", toml="optional")] = 4.7e-2
    rotor_inertia: Annotated[float, positive("kg·m²", "Motor rotor inertia J.",
                                             toml="optional")] = 2.26e-2
    pole_pairs: Annotated[int, spec(description="Number of pole pairs l_p.", ge=1,
                                    toml="optional")] = 6
    flux_linkage: Annotated[float, positive(
        "Wb", "Rotor flux linkage ψ. Torque = l_p·ψ·i_q as in eq. (1), without the 3/2 factor "
        "of the amplitude-invariant dq transform of most datasheets: a datasheet's ψ is used as "
        "it is, its R_s and L_s divided by 1.5 (docs/conventions.md).",
        toml="optional")] = 8.1e-2
    resistance: Annotated[float, positive(
        "Ω", "Stator resistance R_s, in the paper's convention (a datasheet's value / 1.5).",
        toml="optional")] = 0.6
    inductance: Annotated[float, positive(
        "H", "Stator inductance L_s, in the paper's convention (a datasheet's value / 1.5).",
        toml="optional")] = 2.5e-4
    link_mass: Annotated[float, nonnegative("kg", "Link and load mass M.",
                                            toml="optional")] = CONSISTENT_LINK_MASS
    link_com: Annotated[float, nonnegative(
        "m", "Distance l from the joint to the link's centre of mass.",
        toml="optional")] = uniform_rod_com(CONSISTENT_LINK_MASS, _F)
    gravity_accel: Annotated[float, nonnegative("m/s²", "Gravitational acceleration g.",
                                                toml="optional")] = 9.8
    gravity: Annotated[bool, spec(description="Whether the gravity term h = -M g l sin(x1) acts.",
                                  toml="optional")] = True
    reduction_ratio: Annotated[float, positive(
        "", "Gear ratio r (Table 1: 1; other values are not modelled, eq. (1) has no r).",
        toml="optional")] = 1.0
    voltage_limit: Annotated[float, positive(
        "V", "Saturation limit of the q-axis voltage; the paper's sat() clips to ±1.",
        toml="optional")] = 1.0
    # Friction the analytic model (3) lacks: MuJoCo engines only (joint frictionloss and
    # damping); 0 by default, so every plant is the printed one
    link_coulomb_friction: Annotated[float, nonnegative(
        "N·m", "Coulomb (dry) friction on the link hinge, MuJoCo's frictionloss; not in eq. "
               "(3): only the mujoco and dcmotor engines model it (the reference engine "
               "refuses a non-zero value).", toml="optional")] = 0.0
    rotor_coulomb_friction: Annotated[float, nonnegative(
        "N·m", "Coulomb (dry) friction on the rotor hinge, MuJoCo's frictionloss; mujoco and "
               "dcmotor engines only.", toml="optional")] = 0.0
    rotor_friction: Annotated[float, nonnegative(
        "N·m·s/rad", "Viscous friction on the rotor hinge, MuJoCo's damping (eq. (3) has none "
                     "on the rotor); mujoco and dcmotor engines only.",
        toml="optional")] = 0.0

    def __post_init__(self) -> None:
        ratio = self.reduction_ratio
        if ratio != 1.0:
            raise ParameterError(
                f"plant.reduction_ratio must equal 1 (eq. (1) has no gear ratio); got {ratio}"
            )
        if self.variant == "consistent":
            self._check_consistent()

    def _check_consistent(self) -> None:
        point_inertia = self.link_mass * self.link_com**2
        if point_inertia > self.link_inertia * (1.0 + 1e-12):
            raise ParameterError(
                "plant.link_mass·link_com² must be <= plant.link_inertia for the consistent "
                f"plant (parallel-axis theorem); got {point_inertia:.6g} > "
                f"{self.link_inertia:.6g} kg·m²"
            )
        if self.gravity and self.gravity_torque >= self.stall_torque:
            raise ParameterError(
                "plant gravity torque amplitude m·g·l must be < the stall torque "
                f"l_p·ψ·u_max/R_s for the consistent plant; got {self.gravity_torque:.4g} >= "
                f"{self.stall_torque:.4g} N·m"
            )

    @property
    def unmodelled_friction(self) -> dict[str, float]:
        """The friction coefficients eq. (3) lacks that are non-zero, by field name."""
        return {name: getattr(self, name) for name in UNMODELLED_FRICTION
                if getattr(self, name) != 0.0}

    @property
    def torque_constant(self) -> float:
        """Torque per q-axis ampere l_p·ψ (eq. (1), no 3/2 factor). [N·m/A]"""
        return self.pole_pairs * self.flux_linkage

    @property
    def gravity_torque(self) -> float:
        """Gravity torque amplitude M·g·l, zero when gravity is off. [N·m]"""
        return self.link_mass * self.gravity_accel * self.link_com if self.gravity else 0.0

    @property
    def stall_torque(self) -> float:
        """Largest steady motor torque under the voltage limit, l_p·ψ·u_max/R_s. [N·m]"""
        return self.torque_constant * self.voltage_limit / self.resistance

    @classmethod
    def table1(cls, **overrides: Any) -> PlantParams:
        """Table 1 exactly (M = 19.39 kg, l = 1.56 m), variant ``table1``."""
        base = {"variant": "table1", "link_mass": 19.39, "link_com": 1.56}
        return cls(**{**base, **overrides})

    @classmethod
    def paper(cls, **overrides: Any) -> PlantParams:
        """The printed Sec. V matrices; gravity amplitude from Table 1's M, l, g."""
        base = {"variant": "paper", "link_mass": 19.39, "link_com": 1.56}
        return cls(**{**base, **overrides})

    @classmethod
    def consistent(cls, **overrides: Any) -> PlantParams:
        """The project default: Table 1 with a 0.1 kg uniform-rod link of inertia F."""
        return cls(**overrides)

    @classmethod
    def for_variant(cls, variant: str, **overrides: Any) -> PlantParams:
        """Preset of the named variant with optional field overrides."""
        _choice("plant.variant", variant, PLANT_VARIANTS)
        return getattr(cls, variant)(**overrides)
