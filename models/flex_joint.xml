<!--
  Single-joint flexible manipulator driven by a PMSM: the mechanics of eq. (1)-(3) of Zhou, Lin,
  Yi, IEEE Access, read as in docs/errata.md, errata E1-E6.

    F q''   + H q'  + M g l sin q = K (q_m - q)     link on hinge "link_hinge"
    J q_m''                       = K (q - q_m) + l_p psi i_q     rotor on hinge "rotor_hinge"

  This file is a TEMPLATE. twin.engines.mujoco writes the scenario's parameters into it (MjSpec)
  before compiling, so twin.params stays the single source of truth; the values below are the
  project default ("consistent" plant: Table 1 with a 0.1 kg uniform-rod link) so that the file
  also loads and behaves sensibly on its own (e.g. `python -m mujoco.viewer`). Names are used by
  the code (twin.engines.mujoco constants): do not rename them.

  Conventions: radians; hinge axes along +y; q = 0 is the link hanging straight down, so gravity
  gives -M g l sin q about the hinge. Both hinges are attached to the world (the motor housing is
  fixed), so the mass matrix is diag(F, J). Geoms are visual only: they collide with nothing and
  the <inertial> elements, not the geoms, carry mass and inertia.

  - Friction the analytic model lacks (PlantParams link_coulomb_friction,
    rotor_coulomb_friction, rotor_friction; 0 by default): joint frictionloss (Coulomb) on both
    hinges and damping on the rotor hinge, written in by twin like every other parameter.
  - Link: explicit inertial, mass M at distance l along the rod, inertia F - M l^2 about its COM
    (uniform rod: F = M (2l)^2 / 3). Viscous friction H is the hinge damping.
  - Rotor: inertia J about its axis; its COM is on the axis, so gravity exerts no torque on it.
  - Torsional spring K: a fixed tendon of length q - q_m with stiffness K and springlength 0
    (passive torque -K (q - q_m) on the link, +K (q - q_m) on the rotor). Not an equality
    constraint: one gave a torque 100x off.
  - Motor: a `motor` actuator on the rotor hinge whose control is the q-axis current i_q [A]
    and whose gear is the torque constant l_p psi [N m / A] (eq. (1): torque l_p psi i_q, no 3/2
    factor). The PMSM's electrical dynamics live in twin (or in MuJoCo's dcmotor actuator, which
    twin swaps in for the `dcmotor` engine).
-->
<mujoco model="flex_joint">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="1e-4" integrator="Euler" gravity="0 0 -9.8"/>

  <visual>
    <global offwidth="800" offheight="600"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0"/>
  </default>

  <worldbody>
    <light name="key" pos="0.5 -2 1.5" dir="-0.25 1 -0.75"/>
    <camera name="front" pos="0 -2.6 -0.2" xyaxes="1 0 0 0 0 1"/>
    <geom name="base" type="box" pos="0 0.05 0" size="0.05 0.02 0.05" rgba="0.4 0.4 0.4 1"/>

    <body name="link">
      <joint name="link_hinge" type="hinge" axis="0 1 0" damping="0.047"/>
      <inertial pos="0 0 -0.41533119314590377" mass="0.1" diaginertia="0.00575 0.00575 0.00575"/>
      <geom name="link_rod" type="capsule" fromto="0 0 0 0 0 -0.8306623862918075" size="0.015"
            rgba="0.2 0.5 0.9 1"/>
      <site name="link_tip" pos="0 0 -0.8306623862918075" size="0.025" rgba="0.9 0.9 0.2 1"/>
    </body>

    <body name="rotor" pos="0 -0.08 0">
      <joint name="rotor_hinge" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01356 0.0226 0.01356"/>
      <geom name="rotor_disc" type="cylinder" fromto="0 -0.02 0 0 0.02 0" size="0.06"
            rgba="0.8 0.3 0.2 1"/>
      <geom name="rotor_mark" type="box" pos="0 -0.021 -0.04" size="0.006 0.002 0.018"
            rgba="1 1 1 1"/>
    </body>
  </worldbody>

  <tendon>
    <fixed name="spring" stiffness="1.15" springlength="0">
      <joint joint="link_hinge" coef="1"/>
      <joint joint="rotor_hinge" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="motor" joint="rotor_hinge" gear="0.486"/>
  </actuator>
</mujoco>
