"""MuJoCo engines: the flexible joint's mechanics in MuJoCo, the PMSM advanced per physics step.

Source: Zhou, Lin, Yi, IEEE Access, eq. (1)-(3); readings of its
misprints per ``docs/errata.md``, errata E1-E6. This is the only module of `twin` that imports
``mujoco``.

Model
    ``models/flex_joint.xml`` (shipped as ``twin/plant/models/flex_joint.xml``) is a template: link
    and rotor on two world-attached hinges, the torsional spring K as a fixed tendon of length
    q - q_m, the link friction H as hinge damping, a ``motor`` actuator on the rotor whose
    control is i_q and whose gear is l_p ψ. :func:`build_spec` writes a plant's parameters into
    it, so :class:`twin.config.PlantParams` stays the single source of truth.

Engines (the :class:`twin.plant.engines.Engine` interface; state [q, q̇, q_m, q̇_m, i_q])
    :class:`MujocoEngine`
        MuJoCo holds the mechanics; a Python PMSM component advances the q-axis current of
        eq. (3) row 5 exactly over each physics step, from the applied (saturated) voltage v
        and the rotor speed held at its mid-step value,

            i(t_k + s) = i_∞ + (i_k - i_∞) e^{-s/τ},   i_∞ = (v - l_p ψ q̇_m)/R_s,  τ = L_s/R_s,

        and applies the torque l_p ψ i_q. Optionally the full dq model of eq. (1) with a PI
        loop holding i_d* = 0 (``electrical="dq"``).
    :class:`DcMotorEngine`
        MuJoCo 4's native ``dcmotor`` actuator integrates the same q-axis equation (motorconst
        = l_p ψ, resistance R_s, inductance L_s, ctrlrange = the voltage limit); an independent
        second opinion with a documented first-order error (see the class).

Timing and integrators
    No MuJoCo callback is installed. The outer loop (:mod:`twin.sim.simulate`) holds v over each
    step; the engine advances the current and writes ``ctrl`` *before* ``mj_step``, so the
    torque is held over the step for every integrator — RK4's four stages and any
    ``mj_forward`` see the same control and cannot advance the PMSM twice.

    MuJoCo's ``Euler``, ``implicit`` and ``implicitfast`` are semi-implicit: v_{k+1} = v_k +
    h a(q_k, v_k), q_{k+1} = q_k + h v_{k+1}. That is the leapfrog (Störmer-Verlet) scheme with
    the stored velocity living half a step early, v_k ≈ v(t_k - h/2). The engine uses that
    reading throughout ("staggered" velocity): :meth:`reset` stores v(-h/2) = v_0 - (h/2) a_0,
    :meth:`state` reports v(t_k) = v_k + (h/2) a (a: the acceleration MuJoCo computed for the
    last step, an O(h²) stand-in for a(t_k)), and the torque of a step is the current
    averaged over the impulse window of the velocity update, [t_k - h/2, t_k + h/2]. Read
    naively, the Euler velocity is off by h a / 2 (0.013 rad/s at the default x0) and that
    initial-condition error leaves ~1e-3 rad of position error; read staggered, everything but
    MuJoCo's implicit joint damping is second order. RK4 states are read as they are; its
    impulse window is the step itself.

Length (about 780 lines): the MJCF built from the plant parameters, the restricted-style
per-step PMSM math that the compiled path also builds, and the engines share the model's
names and layout; a split into mjcf.py and the engine is possible later.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from typing import NamedTuple

import mujoco

from twin.config import PlantParams
from twin.errors import ConfigError, PhysicsError
from twin.plant.engines import Engine
from twin.plant.model import Plant


def _no_log_file() -> None:
    """Switch off MuJoCo's log file (``MUJOCO_LOG.TXT`` in the working directory) and its
    console copy.

    MuJoCo's default log handler appends every warning to that file wherever the process
    runs and prints it (``WARNING: Nan, Inf or huge value in QACC ...``, once per step it
    recurs). `twin` raises each warning as a :class:`PhysicsError` whose one-line message
    names it and its time, so both copies add nothing: they are disabled once, process-wide,
    when this module is imported (``mjLogConfig.logto_file``/``logto_console``, see MuJoCo's
    ``mju_setLogConfig``). MuJoCo builds without ``MjLogConfig`` keep both.
    """
    config_type = getattr(mujoco, "MjLogConfig", None)
    if config_type is None:
        return
    config = config_type.get()
    if config.logto_file or config.logto_console:
        config.logto_file = False
        config.logto_console = False
        config.set()


_no_log_file()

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

# ----------------------------------------------------------------------------------------
# names in models/flex_joint.xml (used only through named access)
# ----------------------------------------------------------------------------------------
LINK_BODY = "link"
LINK_JOINT = "link_hinge"
LINK_GEOM = "link_rod"
LINK_TIP_SITE = "link_tip"
ROTOR_BODY = "rotor"
ROTOR_JOINT = "rotor_hinge"
SPRING_TENDON = "spring"
MOTOR_ACTUATOR = "motor"

_MODEL_PACKAGE = "twin.plant"
_MODEL_FILE = "models/flex_joint.xml"

#: MuJoCo integrators the engines accept, by lower-case MJCF name.
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
#: Semi-implicit integrators: their stored velocity lives half a step early (module doc).
_STAGGERED = frozenset({"euler", "implicitfast", "implicit"})

#: Which current drives MuJoCo's step (see :class:`MujocoEngine`).
CURRENT_SAMPLES = ("impulse", "mean", "end")
#: ``q``: the reduced q-axis model (2)-(3) with i_d ≡ 0; ``dq``: the full eq. (1).
ELECTRICAL_MODELS = ("q", "dq")
#: Bandwidth of the d-axis current loop of the dq model: 500 Hz, 1/20 of the 10 kHz rate at
#: which it is sampled at the default dt, a usual choice for a PWM current loop. [rad/s]
D_AXIS_BANDWIDTH = 2.0 * math.pi * 500.0

# A link whose inertia about its own COM would be below this fraction of F is encoded by
# the equivalent mass (see link_inertial): MuJoCo needs a positive body inertia, and a point
# mass would make the split F = I_c + M l² ill-conditioned.
_MIN_COM_INERTIA_FRACTION = 1e-6
# Rotor: inertia about the axes normal to the hinge, as a fraction of J (a disc has 1/2; any
# value in [1/2, ∞) is a valid tensor, and only the hinge axis matters for a fixed hinge).
_ROTOR_TRANSVERSE_FRACTION = 0.6


def model_resource() -> Traversable:
    """The shipped MJCF template ``twin/plant/models/flex_joint.xml`` as a package resource."""
    return resources.files(_MODEL_PACKAGE).joinpath(_MODEL_FILE)


# ----------------------------------------------------------------------------------------
# plant -> MJCF
# ----------------------------------------------------------------------------------------
def check_physical(plant: Plant, engine: str = "mujoco") -> None:
    """Refuse plants MuJoCo cannot represent (the printed ``paper`` matrices, errata E5).

    Raises
    ------
    ConfigError
        ``plant.physical`` is False.
    """
    if not plant.physical:
        raise ConfigError(
            f"engine {engine} must be given a physical plant (table1 or consistent); got plant "
            f"{plant.name!r}, whose printed Sec. V matrices are not a spring-coupled two-inertia "
            "system (A(2,1) = +50 pushes the link away from the rotor and the coupling is "
            "asymmetric, K/F·F != 150·J; see docs/errata.md#e5), so MuJoCo cannot represent it; "
            "use "
            "--engine reference for that plant"
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class LinkInertial:
    """Mass properties MuJoCo's link body gets for a plant.

    Attributes
    ----------
    mass
        Body mass. [kg]
    com
        Distance of the COM from the hinge, along the rod. [m]
    inertia
        Inertia about the COM, about the hinge axis (also used for the other two axes). [kg·m²]
    encoding
        ``"direct"``: the plant's link mass M at its COM distance l; ``"equivalent"``: a body
        with the same first moment M·l and the same inertia F about the hinge but not the same
        mass (see :func:`link_inertial`).
    """

    mass: float
    com: float
    inertia: float
    encoding: str

    @property
    def hinge_inertia(self) -> float:
        """Inertia about the hinge, I_c + m·c² (parallel-axis theorem). [kg·m²]"""
        return self.inertia + self.mass * self.com**2

    @property
    def first_moment(self) -> float:
        """m·c, which sets the gravity torque amplitude m·g·c. [kg·m]"""
        return self.mass * self.com


def link_inertial(p: PlantParams) -> LinkInertial:
    """Mass, COM and COM inertia of the MuJoCo link so that it matches (3) exactly.

    Eq. (3) needs only two numbers of the link: its inertia about the joint F and its
    gravity torque amplitude M g l, i.e. the first moment M l. On a fixed hinge nothing else
    of the body's mass distribution enters the dynamics.

    ``direct`` (the ``consistent`` plant): mass M at distance l, inertia F - M l² about the
    COM (a uniform rod of length 2l when F = M (2l)²/3).

    ``equivalent`` (``table1``, whose M = 19.39 kg at l = 1.56 m would have M l² = 47.2 kg·m²,
    not F = 0.023; errata E6): a body with the same first moment and the same F, split evenly,
    m_eq c_eq² = F/2: m_eq = 2 (M l)²/F = 7.96e4 kg at c_eq = F/(2 M l) = 0.38 mm, inertia F/2
    about the COM. Gravity torque m_eq g c_eq = M g l and hinge inertia F/2 + F/2 = F are
    exact; the huge mass is harmless on a hinge attached to the world (no free motion, no
    contacts).

    A link without first moment (M l = 0) becomes a 1 kg body centred on the axis with
    inertia F (also ``equivalent``).
    """
    F, M, lc = p.link_inertia, p.link_mass, p.link_com
    if M > 0.0 and F - M * lc * lc > _MIN_COM_INERTIA_FRACTION * F:
        return LinkInertial(mass=M, com=lc, inertia=F - M * lc * lc, encoding="direct")
    moment = M * lc
    if moment == 0.0:
        return LinkInertial(mass=1.0, com=0.0, inertia=F, encoding="equivalent")
    mass = 2.0 * moment * moment / F
    return LinkInertial(mass=mass, com=moment / mass, inertia=0.5 * F, encoding="equivalent")


def _element(spec: mujoco.MjSpec, kind: str, name: str):
    element = getattr(spec, kind)(name)
    if element is None:
        raise ConfigError(f"{_MODEL_FILE} must define {kind} {name!r}; it is missing")
    return element


def build_spec(plant: Plant, dt: float, *, integrator: str = "euler",
               actuator: str = "motor", nuserdata: int = 0) -> mujoco.MjSpec:
    """The MJCF template with ``plant``'s parameters written in, ready to compile.

    Parameters
    ----------
    plant
        A physical plant variant (``table1`` or ``consistent``).
    dt
        Physics step, MuJoCo's ``timestep``. [s]
    integrator
        One of :data:`INTEGRATORS`.
    actuator
        ``"motor"``: control = i_q [A], gear = l_p ψ (torque l_p ψ i_q, eq. (1));
        ``"dcmotor"``: MuJoCo's dcmotor with control = terminal voltage [V], clipped by
        ``ctrlrange`` to ±voltage_limit (the sat() of eq. (1)), current as its activation.
    nuserdata
        Size of ``MjData.userdata`` (the compiled path of :mod:`twin.sim.fast` keeps its state
        there; MuJoCo never touches it).
    """
    check_physical(plant, "dcmotor" if actuator == "dcmotor" else "mujoco")
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ConfigError(f"dt must be positive and finite; got {dt} s")
    if integrator not in INTEGRATORS:
        raise ConfigError(
            f"integrator must be one of {', '.join(INTEGRATORS)}; got {integrator!r}")
    if actuator not in ("motor", "dcmotor"):
        raise ConfigError(f"actuator must be motor or dcmotor; got {actuator!r}")
    if isinstance(nuserdata, bool) or not isinstance(nuserdata, int) or nuserdata < 0:
        raise ConfigError(f"nuserdata must be an integer >= 0; got {nuserdata!r}")
    p = plant.params
    spec = mujoco.MjSpec.from_string(model_resource().read_text(encoding="utf-8"))
    spec.option.timestep = float(dt)
    spec.nuserdata = nuserdata
    spec.option.integrator = int(INTEGRATORS[integrator])
    g = p.gravity_accel if p.gravity else 0.0
    spec.option.gravity = [0.0, 0.0, -g]  # h = -M g l sin(q) with q = 0 hanging down, eq. (3)

    link = _element(spec, "body", LINK_BODY)
    enc = link_inertial(p)
    link.mass = enc.mass
    link.ipos = [0.0, 0.0, -enc.com]
    link.inertia = [enc.inertia] * 3
    link.explicitinertial = True
    # visual only: a rod of length 2l (the uniform-rod picture of the plant's COM distance)
    length = 2.0 * p.link_com if p.link_com > 0.0 else 0.5
    _element(spec, "geom", LINK_GEOM).fromto = [0.0, 0.0, 0.0, 0.0, 0.0, -length]
    _element(spec, "site", LINK_TIP_SITE).pos = [0.0, 0.0, -length]
    link_joint = _element(spec, "joint", LINK_JOINT)
    link_joint.damping = [p.link_friction, 0.0, 0.0]  # H q̇, eq. (3)
    # Departs from eq. (3) when the plant asks for it (default 0, as printed): Coulomb
    # friction as MuJoCo's frictionloss (a soft dry-friction constraint) and rotor damping,
    # physics the analytic model lacks (a "true" plant for twin experiment)
    link_joint.frictionloss = p.link_coulomb_friction

    rotor = _element(spec, "body", ROTOR_BODY)
    J = p.rotor_inertia
    side = _ROTOR_TRANSVERSE_FRACTION * J
    rotor.inertia = [side, J, side]  # hinge axis is y
    rotor.explicitinertial = True
    rotor_joint = _element(spec, "joint", ROTOR_JOINT)
    rotor_joint.damping = [p.rotor_friction, 0.0, 0.0]  # 0 in eq. (3)
    rotor_joint.frictionloss = p.rotor_coulomb_friction

    spring = _element(spec, "tendon", SPRING_TENDON)
    spring.stiffness = [p.spring_stiffness, 0.0, 0.0]  # K (q - q_m), eq. (3)
    spring.springlength = [0.0, 0.0]

    act = _element(spec, "actuator", MOTOR_ACTUATOR)
    kt = p.torque_constant
    if actuator == "motor":
        act.set_to_motor()
        act.gear = [kt, 0.0, 0.0, 0.0, 0.0, 0.0]  # torque = l_p ψ i_q, eq. (1)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    else:
        act.set_to_dcmotor(motorconst=[kt, kt], resistance=p.resistance,
                           inductance=[p.inductance, 0.0])
        act.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-plant.voltage_limit, plant.voltage_limit]  # sat(), errata E2
    return spec


def compile_model(plant: Plant, dt: float, *, integrator: str = "euler",
                  actuator: str = "motor", nuserdata: int = 0) -> mujoco.MjModel:
    """Compile :func:`build_spec`; MuJoCo's compile errors become ConfigError."""
    spec = build_spec(plant, dt, integrator=integrator, actuator=actuator, nuserdata=nuserdata)
    try:
        return spec.compile()
    except ValueError as e:
        raise ConfigError(f"{_MODEL_FILE} must compile with the plant's parameters; "
                          f"MuJoCo said: {e}") from e


def d_axis_pi_gains(p: PlantParams, dt: float, bandwidth: float) -> tuple[float, float]:
    """PI gains (k_p [V/A], k_i [V/(A·s)]) of the sampled d-axis loop u_d = -k_p i_d - k_i ∫i_d.

    Designed on the exact discretisation of L_s i_d' = -R_s i_d + u_d (sample period dt,
    zero-order hold): the PI zero cancels the plant pole e^{-dt/τ} and the closed-loop pole
    is placed at e^{-bandwidth·dt}, a first-order loop of the given bandwidth:

        k_p = R_s (1 - e^{-ω_c dt}) / (1 - e^{-dt/τ}),   k_i = R_s (1 - e^{-ω_c dt}) / dt,

    which tend to the continuous pole-zero-cancelling design k_p = L_s ω_c, k_i = R_s ω_c
    as dt -> 0 and stay stable for any dt. The cross-coupling l_p q̇_m L_s i_q of eq. (1)
    is the disturbance the loop rejects.
    """
    if not (bandwidth > 0.0 and math.isfinite(bandwidth)):
        raise ConfigError(f"d_axis_bandwidth must be positive; got {bandwidth} rad/s")
    R, tau = p.resistance, p.inductance / p.resistance
    closed = 1.0 - math.exp(-bandwidth * dt)
    return R * closed / (1.0 - math.exp(-dt / tau)), R * closed / dt



# ----------------------------------------------------------------------------------------
# per-step math in the restricted style (plain Python on lists, compiled on arrays)
# ----------------------------------------------------------------------------------------
#: Layout of the PMSM state ``s`` of :func:`pmsm_step`.
PMSM_CURRENT = 0  # i_q at the start of the step [A]
PMSM_TAIL = 1  # mean current over the second half of the previous step [A]
PMSM_SPEED = 2  # stored rotor speed of the previous step [rad/s]
PMSM_SIZE = 3


class PmsmCoefficients(NamedTuple):
    """Constants of :func:`pmsm_step` (see :class:`MujocoEngine`).

    Attributes
    ----------
    torque_constant
        l_p ψ. [N·m/A = V·s/rad]
    inv_resistance
        1/R_s. [1/Ω]
    extrap
        Mid-step speed extrapolation: ω = w + extrap·(w - w_prev) (1 staggered, 1/2 RK4).
    alpha, beta, gamma
        Torque current = alpha·tail_prev + beta·i_∞ + gamma·(i - i_∞).
    tail_coef
        Mean of e^{-s/τ} over the second half step, times e^{-h/2τ}.
    decay
        e^{-h/τ}.
    """

    torque_constant: float
    inv_resistance: float
    extrap: float
    alpha: float
    beta: float
    gamma: float
    tail_coef: float
    decay: float


def build_pmsm_step(jit=None):
    """Return ``pmsm_step(s, w, v, co) -> drive``, compiled with ``jit`` if given.

    Implements eq. (3) row 5 over one physics step with the voltage ``v`` [V] and the
    rotor speed held at its mid-step estimate (extrapolated from the stored speed ``w``
    [rad/s] and the previous one): i(t_k + s) = i_∞ + (i_k - i_∞) e^{-s/τ},
    i_∞ = (v - l_p ψ ω)/R_s. Advances the state ``s`` (:data:`PMSM_SIZE`: current, tail
    mean, previous speed) in place and returns the current that drives MuJoCo's step [A]
    (``current_sample`` of :class:`MujocoEngine`); ``co`` is a :class:`PmsmCoefficients`.
    """

    def pmsm_step(s, w, v, co):
        w_mid = w + co.extrap * (w - s[2])  # rotor speed held at mid-step
        s[2] = w
        i_inf = (v - co.torque_constant * w_mid) * co.inv_resistance  # eq. (3) row 5, i' = 0
        dev = s[0] - i_inf
        drive = co.alpha * s[1] + co.beta * i_inf + co.gamma * dev
        s[1] = i_inf + co.tail_coef * dev
        s[0] = i_inf + co.decay * dev  # i(t+h) = i_inf + (i - i_inf) e^{-h/τ}
        return drive

    return pmsm_step if jit is None else jit(pmsm_step)


class StateReadout(NamedTuple):
    """Where the plant state lives in MuJoCo's arrays, and the staggered half step.

    Attributes
    ----------
    link_q, link_v, rotor_q, rotor_v
        Addresses of the link and rotor hinges in ``qpos`` / ``qvel``.
    half
        h/2 for the staggered integrators, 0 for RK4 (module docstring). [s]
    """

    link_q: int
    link_v: int
    rotor_q: int
    rotor_v: int
    half: float


def build_state_readout(jit=None):
    """Return ``state_readout(x, qpos, qvel, qacc, current, ix)``, compiled with ``jit``.

    Writes the plant state [q, q̇, q_m, q̇_m, i_q] into ``x`` (5): positions as stored,
    velocities read at t_k as v_k + (h/2)·a (the staggered reading of the module
    docstring; ``ix.half`` = 0 for RK4), the current as given [A].
    """

    def state_readout(x, qpos, qvel, qacc, current, ix):
        lv, rv, h = ix.link_v, ix.rotor_v, ix.half
        x[0] = qpos[ix.link_q]
        x[1] = qvel[lv] + h * qacc[lv]
        x[2] = qpos[ix.rotor_q]
        x[3] = qvel[rv] + h * qacc[rv]
        x[4] = current

    return state_readout if jit is None else jit(state_readout)


#: The plain-Python PMSM step and state read-out (oracles of the compiled path).
pmsm_step = build_pmsm_step()
state_readout = build_state_readout()


# ----------------------------------------------------------------------------------------
# engines
# ----------------------------------------------------------------------------------------
class _MujocoMechanics(Engine):
    """Shared part: compiled model, cached views, staggered state mapping, warnings."""

    def __init__(self, plant: Plant, dt: float, *, integrator: str, actuator: str,
                 nuserdata: int = 0):
        self.plant = plant
        self.dt = float(dt)
        self.integrator = integrator
        #: How the link's mass properties were encoded (:func:`link_inertial`).
        self.link_inertial = link_inertial(plant.params)
        self.model = compile_model(plant, self.dt, integrator=integrator, actuator=actuator,
                                   nuserdata=nuserdata)
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        link, rotor = m.joint(LINK_JOINT), m.joint(ROTOR_JOINT)
        self._link_q, self._link_v = int(link.qposadr[0]), int(link.dofadr[0])
        self._rotor_q, self._rotor_v = int(rotor.qposadr[0]), int(rotor.dofadr[0])
        self._act = int(m.actuator(MOTOR_ACTUATOR).id)
        # cached views (each attribute access of MjData builds a new one)
        self._qpos, self._qvel, self._qacc = d.qpos, d.qvel, d.qacc
        self._ctrl, self._actstate = d.ctrl, d.act
        self._warnings = d.warning.number
        self.staggered = integrator in _STAGGERED
        # v(t_k) = v_stored + half·a for the semi-implicit integrators (module doc)
        self._half = 0.5 * self.dt if self.staggered else 0.0
        # mid-step rotor speed = w + extrap·(w - w_prev): one step ahead of the staggered
        # velocity v(t_k - h/2), half a step ahead of an RK4 velocity v(t_k)
        self._extrap = 1.0 if self.staggered else 0.5
        self._w_prev = 0.0
        #: Addresses and half step of :func:`state_readout` (shared with the compiled path).
        self.readout = StateReadout(link_q=self._link_q, link_v=self._link_v,
                                    rotor_q=self._rotor_q, rotor_v=self._rotor_v,
                                    half=self._half)
        #: Index of the motor in ``ctrl``.
        self.actuator_index = self._act
        self._link_body = int(m.body(LINK_BODY).id)
        self._nominal_link = (m.body_mass[self._link_body].copy(),
                              m.body_ipos[self._link_body].copy(),
                              m.body_inertia[self._link_body].copy())
        self._qfrc = d.qfrc_applied

    def _set_link(self, mass, ipos, inertia) -> None:
        b = self._link_body
        self.model.body_mass[b] = mass
        self.model.body_ipos[b] = ipos
        self.model.body_inertia[b] = inertia

    def change_plant(self, params: PlantParams) -> None:
        """The payload: the link body's mass, COM and inertia of ``params`` (F and M g l).

        MuJoCo reads ``body_mass``, ``body_ipos`` and ``body_inertia`` at every step, so the
        change acts from the next step on; :meth:`reset` restores the nominal link.
        """
        enc = link_inertial(params)
        self._set_link(enc.mass, [0.0, 0.0, -enc.com], [enc.inertia] * 3)

    def step_torque(self, v: float, link_torque: float, rotor_torque: float) -> None:
        """:meth:`step` with the disturbance torques in ``qfrc_applied`` on the two hinges."""
        q = self._qfrc
        q[self._link_v] = link_torque
        q[self._rotor_v] = rotor_torque
        self.step(v)

    def _reset_mechanics(self, x0: Sequence[float]) -> None:
        """Write q, q̇, q_m, q̇_m; ``ctrl``/``act`` must already hold the initial drive."""
        m, d = self.model, self.data
        self._set_link(*self._nominal_link)
        qpos, qvel, qacc = self._qpos, self._qvel, self._qacc
        qpos[self._link_q] = x0[0]
        qvel[self._link_v] = x0[1]
        qpos[self._rotor_q] = x0[2]
        qvel[self._rotor_v] = x0[3]
        #: qvel at which the reset ran mj_forward (before staggering), for batched copies.
        self.reset_qvel = qvel.copy()
        mujoco.mj_forward(m, d)
        self._check_warnings()
        # store v(-h/2) = v(0) - (h/2) a(0) for the staggered integrators (module doc)
        qvel[self._link_v] -= self._half * qacc[self._link_v]
        qvel[self._rotor_v] -= self._half * qacc[self._rotor_v]
        # the rotor speed one step before, so that the first mid-step estimate is right too
        self._w_prev = float(qvel[self._rotor_v] - self.dt * qacc[self._rotor_v])

    def _mechanics(self, current: float) -> list[float]:
        if any(self._warnings.tolist()):
            self._check_warnings()
        x = [0.0] * 5
        state_readout(x, self._qpos.tolist(), self._qvel.tolist(), self._qacc.tolist(), current,
                      self.readout)
        return x

    def check_warnings(self) -> None:
        """Raise :class:`PhysicsError` if MuJoCo has warned since the reset (unstable run)."""
        self._check_warnings()

    def _check_warnings(self) -> None:
        counts = self._warnings.tolist()
        if not any(counts):
            return
        names = [name.removeprefix("mjWARN_") for name, w in mujoco.mjtWarning.__members__.items()
                 if name != "mjNWARNING" and counts[int(w)]]
        raise PhysicsError(
            f"MuJoCo warned {', '.join(names)} by t = {self.data.time:.6g} s (integrator "
            f"{self.integrator}, dt = {self.dt:g} s): a non-finite or huge position, velocity, "
            "acceleration or control, i.e. an unstable simulation; MuJoCo has reset or zeroed "
            "that part of its data, so the run cannot continue",
            time=float(self.data.time),
        )

    def close(self) -> None:
        """Nothing native to release (no callbacks are installed); drops the views."""
        self._qpos = self._qvel = self._qacc = self._ctrl = self._actstate = None
        self._qfrc = None


class MujocoEngine(_MujocoMechanics):
    """MuJoCo mechanics + Python PMSM component advanced exactly per physics step.

    Implements eq. (3) (reduced q-axis model, ``electrical="q"``) or eq. (1) (full dq model
    with a d-axis PI loop, ``electrical="dq"``) with MuJoCo for the mechanical part; see the
    module docstring for timing and the staggered state reading.

    Per step, with the applied voltage v held and the rotor speed held at its mid-step
    estimate ω (linear extrapolation from the last two stored speeds; holding the speed at
    its start value instead leaves a first-order back-EMF error of l_p ψ h q̈_m / (2 R_s),
    up to 0.01 A here), the current follows the exact exponential of the module docstring.
    Which current drives MuJoCo's step (``current_sample``):

    ``impulse`` (default)
        The mean current over the impulse window of the integrator's velocity update, so
        that the torque impulse is exact: [t_k - h/2, t_k + h/2] for the staggered
        integrators (half the previous step's tail mean plus half this step's head mean,
        both exact), the step [t_k, t_k + h] for RK4.
    ``mean``
        The mean over [t_k, t_k + h]. Right for RK4; for the staggered integrators it
        applies the impulse half a step late.
    ``end``
        The end-of-step current i_{k+1}, as MuJoCo's dcmotor does: half a step late for
        RK4, a full step for the staggered integrators.

    Measured on the default plant, 2 s open loop (1 V chirp 0.2-5 Hz and a 1 V step from the
    default x0), dt = 1e-4, Euler, against the reference engine: ``impulse`` max |Δq_m| =
    1.3e-4 rad, |Δi_q| = 7e-4 A; ``mean`` 3.5e-4 rad, 3.5e-3 A; ``end`` is worse still.

    Parameters
    ----------
    plant
        A physical plant variant.
    dt
        Physics step. [s]
    integrator
        One of :data:`INTEGRATORS` (``euler`` default).
    current_sample
        One of :data:`CURRENT_SAMPLES`.
    electrical
        ``"q"`` or ``"dq"`` (:data:`ELECTRICAL_MODELS`).
    d_axis_bandwidth
        Bandwidth of the d-axis PI loop of the dq model (:func:`d_axis_pi_gains`). [rad/s]
    """

    name = "mujoco"

    def __init__(self, plant: Plant, dt: float, *, integrator: str = "euler",
                 current_sample: str = "impulse", electrical: str = "q",
                 d_axis_bandwidth: float = D_AXIS_BANDWIDTH, nuserdata: int = 0):
        if current_sample not in CURRENT_SAMPLES:
            raise ConfigError(f"current_sample must be one of {', '.join(CURRENT_SAMPLES)}; "
                              f"got {current_sample!r}")
        if electrical not in ELECTRICAL_MODELS:
            raise ConfigError(f"electrical must be one of {', '.join(ELECTRICAL_MODELS)}; "
                              f"got {electrical!r}")
        super().__init__(plant, dt, integrator=integrator, actuator="motor",
                         nuserdata=nuserdata)
        p = plant.params
        h = self.dt
        tau = p.inductance / p.resistance
        self.current_sample = current_sample
        self.electrical = electrical
        self._kt = p.torque_constant
        self._inv_r = 1.0 / p.resistance
        self._limit = float(plant.voltage_limit)
        # Exact step of L i' = -R i + v - kt ω with v, ω held: i(s) = i_inf + dev e^{-s/τ}.
        decay = math.exp(-h / tau)  # e^{-h/τ}
        half = math.exp(-0.5 * h / tau)  # e^{-h/2τ}
        half_mean = (2.0 * tau / h) * (1.0 - half)  # mean of e^{-s/τ} over a half step
        full_mean = (tau / h) * (1.0 - decay)  # mean of e^{-s/τ} over the step
        self._decay = decay
        self._tail_coef = half * half_mean  # mean over the second half: i_inf + dev·this
        # torque current = alpha·tail_prev + beta·i_inf + gamma·dev
        if current_sample == "impulse" and self.staggered:
            self._alpha, self._beta, self._gamma = 0.5, 0.5, 0.5 * half_mean
        elif current_sample == "end":
            self._alpha, self._beta, self._gamma = 0.0, 1.0, decay
        else:  # "mean", and "impulse" for RK4 (its impulse window is the step)
            self._alpha, self._beta, self._gamma = 0.0, 1.0, full_mean
        #: Constants of :func:`pmsm_step` (shared with the compiled path).
        self.pmsm = PmsmCoefficients(torque_constant=self._kt, inv_resistance=self._inv_r,
                                     extrap=self._extrap, alpha=self._alpha, beta=self._beta,
                                     gamma=self._gamma, tail_coef=self._tail_coef,
                                     decay=decay)
        #: State of :func:`pmsm_step` ([i_q, tail mean, previous speed], q model).
        self.pmsm_state = [0.0] * PMSM_SIZE
        self._i = 0.0
        # dq model, eq. (1): c = i_d + j i_q obeys c' = λ c + β with λ = -R/L - j l_p ω
        self._dq = electrical == "dq"
        self._pole_pairs = float(p.pole_pairs)
        self._r_over_l = p.resistance / p.inductance
        self._inv_l = 1.0 / p.inductance
        self._half_h = 0.5 * h
        self.d_axis_bandwidth = float(d_axis_bandwidth)
        self._kp, self._ki = (d_axis_pi_gains(p, h, self.d_axis_bandwidth) if self._dq
                              else (0.0, 0.0))
        self._c = 0j
        self._c_tail = 0j
        self._z = 0.0
        self.max_abs_d_current = 0.0

    def reset(self, x0: Sequence[float]) -> None:
        x0 = [float(v) for v in x0]
        mujoco.mj_resetData(self.model, self.data)
        self._i = x0[4]
        self._c = self._c_tail = complex(0.0, x0[4])
        self._z = 0.0
        self.max_abs_d_current = 0.0
        self._ctrl[self._act] = x0[4]
        self._reset_mechanics(x0)
        self.pmsm_state = [x0[4], x0[4], self._w_prev]

    def step(self, v: float) -> None:
        if self._dq:
            self._step_dq(v)
            return
        self._ctrl[self._act] = pmsm_step(self.pmsm_state, self._qvel.item(self._rotor_v), v,
                                          self.pmsm)
        mujoco.mj_step(self.model, self.data)

    def _step_dq(self, v: float) -> None:
        """One step of eq. (1): d and q currents with cross-coupling, d-axis PI, i_d* = 0."""
        w = self._qvel.item(self._rotor_v)
        w_mid = w + self._extrap * (w - self._w_prev)
        self._w_prev = w
        c = self._c
        i_d = c.real
        # PI sampled at the physics step, u_d = -k_p i_d - k_i ∫i_d, held over the step;
        # sat(u_d + σ1) with σ1 = 0 (the paper gives no d-axis disturbance); the integrator
        # stops while the output saturates (anti-windup).
        u_d = -self._kp * i_d - self._ki * self._z
        if u_d > self._limit:
            u_d = self._limit
        elif u_d < -self._limit:
            u_d = -self._limit
        else:
            self._z += self.dt * i_d
        # eq. (1): L i_d' = -R i_d + l_p ω L i_q + u_d,
        #          L i_q' = -R i_q - l_p ω L i_d - l_p ψ ω + v   =>  c' = λ c + β
        lam = complex(-self._r_over_l, -self._pole_pairs * w_mid)
        beta = complex(u_d, v - self._kt * w_mid) * self._inv_l
        c_inf = -beta / lam
        dev = c - c_inf
        lh = lam * self._half_h
        e_half = cmath.exp(lh)
        f = (e_half - 1.0) / lh  # mean of e^{λ s} over a half step
        head = c_inf + dev * f
        tail = c_inf + dev * (e_half * f)
        end = c_inf + dev * (e_half * e_half)
        if self._alpha:  # staggered impulse window [t_k - h/2, t_k + h/2]
            drive = 0.5 * (self._c_tail.imag + head.imag)
        elif self.current_sample == "end":
            drive = end.imag
        else:
            drive = 0.5 * (head.imag + tail.imag)
        self._ctrl[self._act] = drive  # torque l_p ψ i_q (surface-mounted: no reluctance term)
        self._c_tail = tail
        self._c = end
        self._i = end.imag
        a = abs(end.real)
        if a > self.max_abs_d_current:
            self.max_abs_d_current = a
        mujoco.mj_step(self.model, self.data)

    @property
    def d_current(self) -> float:
        """d-axis current i_d (always 0 for the reduced model). [A]"""
        return self._c.real if self._dq else 0.0

    def state(self) -> list[float]:
        return self._mechanics(self._i if self._dq else self.pmsm_state[PMSM_CURRENT])


class DcMotorEngine(_MujocoMechanics):
    """MuJoCo mechanics + MuJoCo 4's native ``dcmotor`` actuator for the q-axis equation (3).

    Control = terminal voltage v, clipped by ``ctrlrange`` to ±voltage_limit (sat of eq. (1);
    the loop already saturates, so the clip is a no-op safeguard); activation = current i_q;
    motorconst = l_p ψ (both torque and back-EMF constant, so no 3/2 factor, as in (3)).

    Under the staggered integrators (``euler`` default, ``implicit``, ``implicitfast``)
    MuJoCo integrates the current exactly over a step with the rotor speed held at its
    *stored* value and, the actuator being ``actearly``, applies the *end-of-step* current.
    Against :class:`MujocoEngine` (same mechanics) that gives two first-order errors:

    - the back-EMF speed lags the mid-step speed by one step: Δi_q ≈ l_p ψ h |q̈_m| / R_s in
      a transient, 0.02 A at the default x0 (q̈_m ≈ 250 rad/s²), decaying with the electrical
      time constant once q̈_m does;
    - the torque is the current one step late: an impulse error l_p ψ h Δi_q per current
      change Δi_q.

    Both halve when dt halves; the tests check that order and the Δi_q bound.

    Under ``rk4`` the activation's derivative (the per-step exact secant, made for Euler) is
    recombined by the RK4 stages, which stretches the electrical time constant: measured
    τ_eff/τ = 1.14 at dt = 1e-4 s, 1.065 at 5e-5 s (first order in h/τ with a large
    constant); the current then misses the 1 % tolerance in voltage transients. Use the
    dcmotor engine with a staggered integrator.
    """

    name = "dcmotor"

    def __init__(self, plant: Plant, dt: float, *, integrator: str = "euler"):
        super().__init__(plant, dt, integrator=integrator, actuator="dcmotor")
        self._act_adr = int(self.model.actuator(MOTOR_ACTUATOR).actadr[0])
        if self._act_adr < 0:
            raise ConfigError("the dcmotor actuator must have an activation (its inductance "
                              "must be positive); it has none")

    def reset(self, x0: Sequence[float]) -> None:
        x0 = [float(v) for v in x0]
        mujoco.mj_resetData(self.model, self.data)
        self._actstate[self._act_adr] = x0[4]
        self._ctrl[self._act] = 0.0
        self._reset_mechanics(x0)

    def step(self, v: float) -> None:
        self._ctrl[self._act] = v
        mujoco.mj_step(self.model, self.data)

    def state(self) -> list[float]:
        return self._mechanics(self._actstate.item(self._act_adr))


def make_mujoco_engine(name: str, plant: Plant, dt: float, **options) -> Engine:
    """Build the ``mujoco`` (:class:`MujocoEngine`) or ``dcmotor`` (:class:`DcMotorEngine`) engine.

    Raises
    ------
    ConfigError
        Unknown name or option, a non-physical plant (``paper``), bad option values.
    """
    if name not in _ENGINE_OPTIONS:
        raise ConfigError(f"engine must be mujoco or dcmotor; got {name!r}")
    check_physical(plant, name)
    cls, allowed = _ENGINE_OPTIONS[name]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ConfigError(f"engine {name} options must be among {', '.join(allowed)}; "
                          f"got {unknown[0]!r}")
    return cls(plant, dt, **options)


_ENGINE_OPTIONS = {
    "mujoco": (MujocoEngine, ("integrator", "current_sample", "electrical", "d_axis_bandwidth")),
    "dcmotor": (DcMotorEngine, ("integrator",)),
}
