"""The compiled MJCF against the parameters: spring, damping, inertias, gravity, actuators."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from twin.config import PlantParams  # noqa: E402
from twin.errors import ConfigError  # noqa: E402
from twin.plant.engines.mujoco import (  # noqa: E402
    LINK_JOINT,
    MOTOR_ACTUATOR,
    ROTOR_JOINT,
    SPRING_TENDON,
    build_spec,
    compile_model,
    link_inertial,
    model_resource,
)
from twin.plant.model import make_plant  # noqa: E402

pytestmark = pytest.mark.mujoco

REPO = Path(__file__).resolve().parents[1]
DT = 1e-4
# Compiled values are the doubles we wrote, passed through MuJoCo's compiler (products such as
# m·c² of the parallel-axis theorem and the 6x6 spatial inertia): a few ulps, so 1e-12 relative.
EXACT = 1e-12

PLANTS = {
    "consistent": PlantParams(),
    "table1": PlantParams.table1(),
    "consistent-no-gravity": PlantParams(gravity=False),
}


def _forward(m, q, q_m, v=0.0, v_m=0.0, current=0.0):
    d = mujoco.MjData(m)
    link, rotor = m.joint(LINK_JOINT), m.joint(ROTOR_JOINT)
    d.qpos[link.qposadr[0]] = q
    d.qpos[rotor.qposadr[0]] = q_m
    d.qvel[link.dofadr[0]] = v
    d.qvel[rotor.dofadr[0]] = v_m
    d.ctrl[m.actuator(MOTOR_ACTUATOR).id] = current
    mujoco.mj_forward(m, d)
    return d, int(link.dofadr[0]), int(rotor.dofadr[0])


def test_installed_resource_is_the_top_level_model_file():
    shipped = model_resource()
    assert shipped.is_file()
    assert shipped.read_text(encoding="utf-8") == (REPO / "models" / "flex_joint.xml").read_text(
        encoding="utf-8")
    # the resource loads as it is
    m = mujoco.MjModel.from_xml_string(shipped.read_text(encoding="utf-8"))
    assert (m.nq, m.nv, m.nu) == (2, 2, 1)


def test_template_on_its_own_is_the_default_plant():
    """Its numbers are the consistent plant, so the file alone behaves like the default twin."""
    raw = mujoco.MjModel.from_xml_string(model_resource().read_text(encoding="utf-8"))
    built = compile_model(make_plant(PlantParams()), DT)
    for name in ("body_mass", "body_ipos", "dof_damping", "tendon_stiffness", "actuator_gear",
                 "opt.timestep", "opt.gravity"):
        obj_raw, obj_built = raw, built
        for part in name.split("."):
            obj_raw, obj_built = getattr(obj_raw, part), getattr(obj_built, part)
        np.testing.assert_allclose(obj_raw, obj_built, rtol=1e-9, atol=0.0, err_msg=name)
    d_raw, d_built = mujoco.MjData(raw), mujoco.MjData(built)
    M_raw, M_built = np.zeros((2, 2)), np.zeros((2, 2))
    for m, d, M in ((raw, d_raw, M_raw), (built, d_built, M_built)):
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
    # the file prints 0.00575 and 0.0226 (exact decimals of F - M l² and J) but l to 17 digits
    np.testing.assert_allclose(M_raw, M_built, rtol=1e-9)


@pytest.mark.parametrize("key", PLANTS)
def test_compiled_spring_damping_inertia_gravity_and_actuator_equal_params(key):
    p = PLANTS[key]
    m = compile_model(make_plant(p), DT)
    # MuJoCo 4's named tendon view lacks these fields: index the arrays by the named id
    spring = m.tendon(SPRING_TENDON).id
    link, rotor = m.joint(LINK_JOINT), m.joint(ROTOR_JOINT)
    assert m.tendon_stiffness[spring] == p.spring_stiffness
    np.testing.assert_array_equal(m.tendon_lengthspring[spring], [0.0, 0.0])
    # fixed tendon q - q_m: coefficient +1 on the link hinge, -1 on the rotor hinge
    adr, num = int(m.tendon_adr[spring]), int(m.tendon_num[spring])
    coefs = dict(zip(m.wrap_objid[adr:adr + num].tolist(), m.wrap_prm[adr:adr + num].tolist(),
                     strict=True))
    assert coefs == {int(link.id): 1.0, int(rotor.id): -1.0}
    assert m.dof_damping[link.dofadr[0]] == p.link_friction
    assert m.dof_damping[rotor.dofadr[0]] == 0.0
    assert m.dof_armature.tolist() == [0.0, 0.0]
    assert m.opt.timestep == DT

    # mass matrix diag(F, J): world-attached hinges, no inertial coupling
    d, il, ir = _forward(m, 0.7, -0.4)
    M = np.zeros((2, 2))
    mujoco.mj_fullM(m, d, M)
    assert M[il, il] == pytest.approx(p.link_inertia, rel=EXACT)
    assert M[ir, ir] == pytest.approx(p.rotor_inertia, rel=EXACT)
    assert M[il, ir] == 0.0

    # gravity torque -M g l sin q on the link, none on the rotor (qfrc_bias is its negative)
    for q in (0.3, math.pi / 2, -2.0):
        d, il, ir = _forward(m, q, 0.1)
        assert -d.qfrc_bias[il] == pytest.approx(-p.gravity_torque * math.sin(q), rel=1e-10,
                                                 abs=1e-15)
        assert d.qfrc_bias[ir] == pytest.approx(0.0, abs=1e-15)

    # actuator: control = i_q [A], torque l_p ψ i_q on the rotor only
    act = m.actuator(MOTOR_ACTUATOR)
    assert act.gear[0] == p.torque_constant
    assert not m.actuator_ctrllimited[act.id]
    d, il, ir = _forward(m, 0.0, 0.0, current=1.7)
    assert d.qfrc_actuator[ir] == pytest.approx(p.torque_constant * 1.7, rel=EXACT)
    assert d.qfrc_actuator[il] == 0.0


@pytest.mark.parametrize(("q", "q_m", "v", "v_m"),
                         [(0.3, -0.2, 0.0, 0.0), (2.0, -3.0, -2.0, 0.0), (-1.0, 4.0, 0.5, -7.0),
                          (25.0, 24.9, 3.0, 1.0)])
def test_passive_torque_is_spring_minus_K_deflection_plus_link_damping(q, q_m, v, v_m):
    p = PlantParams()
    m = compile_model(make_plant(p), DT)
    d, il, ir = _forward(m, q, q_m, v, v_m)
    K, H = p.spring_stiffness, p.link_friction
    # eq. (3): link gets K (q_m - q) - H q̇, rotor gets K (q - q_m)
    assert d.qfrc_passive[il] == pytest.approx(-K * (q - q_m) - H * v, rel=EXACT, abs=1e-14)
    assert d.qfrc_passive[ir] == pytest.approx(K * (q - q_m), rel=EXACT, abs=1e-14)


def test_table1_link_uses_the_equivalent_mass_encoding():
    p = PlantParams.table1()
    enc = link_inertial(p)
    assert enc.encoding == "equivalent"
    # M l² = 47.2 kg m² could not have inertia F = 0.023 about the joint (errata E6)
    assert p.link_mass * p.link_com**2 > 1000 * p.link_inertia
    assert enc.first_moment == pytest.approx(p.link_mass * p.link_com, rel=EXACT)
    assert enc.hinge_inertia == pytest.approx(p.link_inertia, rel=EXACT)
    assert enc.inertia > 0.0
    direct = link_inertial(PlantParams())
    assert direct.encoding == "direct"
    assert (direct.mass, direct.com) == (PlantParams().link_mass, PlantParams().link_com)


def test_dcmotor_actuator_integrates_the_q_axis_current_and_clips_the_voltage():
    p = PlantParams(gravity=False)
    m = compile_model(make_plant(p), DT, actuator="dcmotor")
    act = m.actuator(MOTOR_ACTUATOR)
    assert m.actuator_ctrllimited[act.id]
    np.testing.assert_array_equal(m.actuator_ctrlrange[act.id], [-p.voltage_limit,
                                                                 p.voltage_limit])
    tau = p.inductance / p.resistance
    results = []
    for volts in (0.8, 5.0):  # 5 V must be clipped to the 1 V limit
        d = mujoco.MjData(m)
        d.ctrl[act.id] = volts
        mujoco.mj_step(m, d)
        results.append(float(d.act[act.actadr[0]]))
    # from rest (ω = 0): i(h) = v/R (1 - e^{-h/τ}) exactly, eq. (3) row 5
    assert results[0] == pytest.approx(0.8 / p.resistance * (1 - math.exp(-DT / tau)), rel=1e-12)
    assert results[1] == pytest.approx(p.voltage_limit / p.resistance
                                       * (1 - math.exp(-DT / tau)), rel=1e-12)


def test_paper_plant_is_refused_because_it_is_not_a_mechanical_system():
    with pytest.raises(ConfigError, match=r"physical plant .*docs/errata.md#e5"):
        build_spec(make_plant(PlantParams.paper()), DT)


def test_bad_integrator_and_actuator_are_refused():
    plant = make_plant(PlantParams())
    with pytest.raises(ConfigError, match="integrator must be one of"):
        build_spec(plant, DT, integrator="verlet")
    with pytest.raises(ConfigError, match="actuator must be"):
        build_spec(plant, DT, actuator="servo")
    with pytest.raises(ConfigError, match="dt must be positive"):
        build_spec(plant, -1.0)
