"""Deprecated import path ``twin.engines.mujoco``: use ``twin.plant.engines.mujoco``.

Kept for one release; importing it warns (DeprecationWarning) and re-exports the
public names from their new place.
"""

import warnings

from twin.plant.engines.mujoco import (
    CURRENT_SAMPLES,
    D_AXIS_BANDWIDTH,
    ELECTRICAL_MODELS,
    INTEGRATORS,
    LINK_BODY,
    LINK_GEOM,
    LINK_JOINT,
    LINK_TIP_SITE,
    MOTOR_ACTUATOR,
    PMSM_CURRENT,
    PMSM_SIZE,
    PMSM_SPEED,
    PMSM_TAIL,
    ROTOR_BODY,
    ROTOR_JOINT,
    SPRING_TENDON,
    DcMotorEngine,
    LinkInertial,
    MujocoEngine,
    PmsmCoefficients,
    StateReadout,
    build_pmsm_step,
    build_spec,
    build_state_readout,
    check_physical,
    compile_model,
    d_axis_pi_gains,
    link_inertial,
    make_mujoco_engine,
    model_resource,
    pmsm_step,
    state_readout,
)

__all__ = [
    "CURRENT_SAMPLES",
    "D_AXIS_BANDWIDTH",
    "ELECTRICAL_MODELS",
    "INTEGRATORS",
    "LINK_BODY",
    "LINK_GEOM",
    "LINK_JOINT",
    "LINK_TIP_SITE",
    "MOTOR_ACTUATOR",
    "PMSM_CURRENT",
    "PMSM_SIZE",
    "PMSM_SPEED",
    "PMSM_TAIL",
    "ROTOR_BODY",
    "ROTOR_JOINT",
    "SPRING_TENDON",
    "DcMotorEngine",
    "LinkInertial",
    "MujocoEngine",
    "PmsmCoefficients",
    "StateReadout",
    "build_pmsm_step",
    "build_spec",
    "build_state_readout",
    "check_physical",
    "compile_model",
    "d_axis_pi_gains",
    "link_inertial",
    "make_mujoco_engine",
    "model_resource",
    "pmsm_step",
    "state_readout",
]

warnings.warn(f"{__name__} is deprecated and will be removed in the next release; import from "
              "twin.plant.engines.mujoco instead", DeprecationWarning, stacklevel=2)
