"""Composite anti-disturbance controller (10), sampled, with its observer and integrator.

Source: Zhou, Lin, Yi, IEEE Access, eq. (6), (9), (10), (17);
readings per ``docs/errata.md``, errata E10-E15.

At each sample t_k = k·T the controller measures x_k, advances ∫e (trapezoid), the observer
(:mod:`twin.control.observer`) and the adaptive weight, and outputs

    u_k = K (χ̄_k - χ̄_ref) - σ̂2_k,    σ̂2 = M2 ε̂,                        eq. (10)

held until the next sample, plus the reference's feedforward v_ff (0 for step and ramp);
χ̄_ref = 0 for the printed ``raw`` coordinates and [x_ref, 0] for ``error`` coordinates (see
:data:`twin.control.gains.COORDINATES`), where x_ref is the reference's state row. The plant
receives sat(u + σ2) (saturation in :func:`twin.plant.model.saturate`).

The reference is sampled before the run (:mod:`twin.control.reference`): a table whose row j
holds r, ṙ, r̈, x_ref and v_ff at sample j (held after its last row). As printed it is the
step r = y_d with x_ref = [y_d, 0, y_d, 0, 0]; ``reference.kind`` selects documented
departures (a ramp, errata E22). ∫e integrates e = y - r.

Like the observer, the sample function is written once in a restricted style and built
either as plain Python (the oracle) or compiled (:func:`build_dobc_sample`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np

from twin.config import ObserverParams, ReferenceParams, Scenario
from twin.control.gains import Gains
from twin.control.observer import build_observer_step
from twin.control.reference import (
    REF_FF,
    REF_R,
    REF_STATE,
    SampledReference,
    ramp_reference,
    reference_value,
    scenario_reference,
)
from twin.errors import ConfigError
from twin.plant.disturbance import ACTIVATION_CODES
from twin.plant.model import Plant, extended_system

__all__ = [
    "MEM_SIZE",
    "Controller",
    "DobcCoefficients",
    "DobcController",
    "build_dobc_sample",
    "dobc_coefficients",
    "dobc_sample",
    "reference_value",
]

# Layout of the controller's scalar memory ``mem``.
MEM_Z = 0  # ∫e at the last sample [rad·s]
MEM_E = 1  # e = y - y_d at the last sample [rad]
MEM_H = 2  # h(x) at the last sample [N·m]
MEM_W = 3  # observer model input w held since the last sample [V]
MEM_U = 4  # u at the last sample [V]
MEM_SIGMA_HAT = 5  # σ̂2 at the last sample [V]
MEM_STARTED = 6  # 0 before the first sample, 1 after
MEM_R = 7  # reference r at the last sample [rad]
MEM_R0 = 8  # unused (was the ramp's start before the reference was sampled); kept in place
MEM_K = 9  # samples taken so far
MEM_ZC = 10  # the controller's integral (∫e unless anti-windup acts) [rad·s]
MEM_EXCESS = 11  # sat(u + σ̂2) - (u + σ̂2) at the last sample [V]
MEM_SIZE = 12

#: Codes of ``controller.anti_windup`` in :class:`DobcCoefficients`.
ANTI_WINDUP_CODES = {"none": 0, "conditional": 1, "back-calculation": 2}


class DobcCoefficients(NamedTuple):
    """Constant coefficients of the sampled controller (precomputed products).

    Sequences are lists (plain Python) or arrays (compiled); n = n_ε.

    Attributes
    ----------
    K : (6,)
        [K_P, K_I].
    chi_ref : (6,)
        Mask of the reference in χ̄_ref = mask ⊙ [x_ref, 0]: zeros (raw) or
        [1, 1, 1, 1, 1, 0] (error coordinates).
    M2 : (n,)
    Fo : (n, n)
        M1 + L B* M2.
    LB : (n,)
        L B*.
    Lm, Lp : (n, 6)
        T/2·L A* - L and T/2·L A* + L.
    LCh : (n,)
        T/2·L C*.
    LCbar : (n,)
        L C̄ (multiplies the reference r in (9)).
    P2 : (n, n)
        Weight of the adaptive law (17).
    zeta
        ζ of (17).
    aleph_sign
        Sign of the ℵ̂Ψ(ε̂) term in ε̂' (-1 as printed in (9)).
    act_code
        Activation code (:data:`twin.plant.disturbance.ACTIVATION_CODES`).
    aware
        1.0 for the saturation-aware observer input, 0.0 for the printed one.
    limit
        Voltage limit of sat(). [V]
    T
        Control period. [s]
    y_d
        Target of the reference (read only by the table-less fallback of
        :class:`DobcController`). [rad]
    ramp_rate
        Rate of the reference ramp; 0 for the printed step (the same fallback). [rad/s]
    gravity_torque
        M g l of the model's h(x). [N·m]
    anti_windup
        :data:`ANTI_WINDUP_CODES` of ``controller.anti_windup`` (0: none, as printed).
    aw_gain
        1/(K_I T_t) of back-calculation (0 when K_I = 0 or another mode). [1/(V·s)]
    """

    K: Any
    chi_ref: Any
    M2: Any
    Fo: Any
    LB: Any
    Lm: Any
    Lp: Any
    LCh: Any
    LCbar: Any
    P2: Any
    zeta: float
    aleph_sign: float
    act_code: int
    aware: float
    limit: float
    T: float
    y_d: float
    ramp_rate: float
    gravity_torque: float
    anti_windup: float = 0.0
    aw_gain: float = 0.0


def dobc_coefficients(plant: Plant, gains: Gains, observer: ObserverParams,
                      reference: ReferenceParams, control_period: float, *,
                      anti_windup: str = "none", tracking_time: float = 0.05
                      ) -> DobcCoefficients:
    """Precompute the controller's coefficients (as nested lists) for one scenario.

    ``anti_windup`` and ``tracking_time`` as ``controller.anti_windup`` and
    ``controller.tracking_time`` (:class:`twin.config.ControllerParams`).
    """
    if anti_windup not in ANTI_WINDUP_CODES:
        raise ConfigError(f"controller.anti_windup must be one of "
                          f"{', '.join(ANTI_WINDUP_CODES)}; got {anti_windup!r}")
    k_i = float(gains.K[5])
    ext = extended_system(plant)
    model = gains.design_model
    L = gains.L_matrix
    M1, M2 = np.asarray(model.M1), np.asarray(model.M2)
    T = float(control_period)
    LB = L @ ext.B
    LA = L @ ext.A
    if observer.adaptation_weight == "gains" and gains.P2 is not None:
        P2 = np.asarray(gains.P2)
    else:
        P2 = np.eye(model.order)
    chi_ref = [0.0] * 6 if gains.coordinates == "raw" else [1.0, 1.0, 1.0, 1.0, 1.0, 0.0]
    return DobcCoefficients(
        K=gains.K.tolist(),
        chi_ref=chi_ref,
        M2=M2.tolist(),
        Fo=(M1 + np.outer(LB, M2)).tolist(),
        LB=LB.tolist(),
        Lm=(0.5 * T * LA - L).tolist(),
        Lp=(0.5 * T * LA + L).tolist(),
        LCh=(0.5 * T * (L @ ext.C)).tolist(),
        LCbar=(L @ ext.Cbar).tolist(),
        P2=P2.tolist(),
        zeta=float(observer.adaptation_rate),
        aleph_sign=-1.0 if observer.aleph_sign == "printed" else 1.0,
        act_code=ACTIVATION_CODES[model.activation],
        aware=1.0 if observer.variant == "saturation-aware" else 0.0,
        limit=float(plant.voltage_limit),
        T=T,
        y_d=float(reference.y_d),
        ramp_rate=float(reference.ramp_rate),
        gravity_torque=float(plant.gravity_torque),
        anti_windup=float(ANTI_WINDUP_CODES[anti_windup]),
        aw_gain=(1.0 / (k_i * tracking_time)
                 if anti_windup == "back-calculation" and k_i != 0.0 else 0.0),
    )


def build_dobc_sample(jit=None):
    """Return ``dobc_sample(x, mem, chi, eps_hat, aleph_hat, work, co, ref) -> u``, maybe jitted.

    One control sample: measure ``x`` (5), advance ∫e, the observer (9) and the adaptive law
    (17) from the previous sample, and return u of (10). State lives in the mutable
    ``mem`` (:data:`MEM_SIZE`), ``chi`` (6, χ̄ at the last sample), ``eps_hat`` (n),
    ``aleph_hat`` (n × n) and ``work`` (2n). ``ref`` is the reference table
    (:meth:`twin.control.reference.SampledReference.table`, rows indexable by sample and
    columns ``REF_*``); sample j reads row min(j, len(ref) - 1).
    """
    observer_step = build_observer_step(jit)

    def dobc_sample(x, mem, chi, eps_hat, aleph_hat, work, co, ref):
        x0 = x[0]
        j = int(mem[MEM_K])
        last = len(ref) - 1
        if j > last:
            j = last
        row = ref[j]  # the reference sampled before the run, held after its last row
        r_new = row[REF_R]
        e_new = x0 - r_new  # e = y - r (r = y_d as printed), eq. (6)
        h_new = -co.gravity_torque * math.sin(x0)  # h = -M g l sin(x1), eq. (4)
        inc = 0.0
        if mem[MEM_STARTED] > 0.0:
            inc = 0.5 * co.T * (mem[MEM_E] + e_new)
            z_new = mem[MEM_Z] + inc  # ∫e, trapezoid: the observer's, always the pure ∫e
            observer_step(eps_hat, aleph_hat, work, chi, x, z_new, mem[MEM_W],
                          mem[MEM_H] + h_new, 0.5 * (mem[MEM_R] + r_new), co)
            if co.anti_windup == 2.0:
                # Departs from (10) as printed (back-calculation): the controller's integral
                # also integrates the last sample's saturation excess / (K_I T_t), so that it
                # stops growing while the command is clipped (errata E25)
                zc_new = mem[MEM_ZC] + inc + co.T * mem[MEM_EXCESS] * co.aw_gain
            else:
                zc_new = mem[MEM_ZC] + inc
        else:
            z_new = mem[MEM_Z]
            zc_new = mem[MEM_ZC]
            mem[MEM_STARTED] = 1.0
        mem[MEM_K] += 1.0
        mem[MEM_R] = r_new
        chi[0] = x0
        chi[1] = x[1]
        chi[2] = x[2]
        chi[3] = x[3]
        chi[4] = x[4]
        chi[5] = z_new
        mem[MEM_Z] = z_new
        mem[MEM_E] = e_new
        mem[MEM_H] = h_new
        M2 = co.M2
        sigma_hat = 0.0
        for i in range(len(eps_hat)):
            sigma_hat += M2[i] * eps_hat[i]  # σ̂2 = M2 ε̂, eq. (9)
        K, c = co.K, co.chi_ref
        s = REF_STATE
        # u = K (χ̄ - χ̄_ref) - σ̂2, eq. (10). Departs from (10) as printed for error
        # coordinates (χ̄_ref = [x_ref, 0], x_ref = [r, 0, r, 0, 0] for step and ramp): the
        # same law about the target equilibrium, equal to (10) with a shifted ∫e(0) in the
        # linear region
        u = (K[0] * (x0 - c[0] * row[s]) + K[1] * (x[1] - c[1] * row[s + 1])
             + K[2] * (x[2] - c[2] * row[s + 2]) + K[3] * (x[3] - c[3] * row[s + 3])
             + K[4] * (x[4] - c[4] * row[s + 4]) + K[5] * (zc_new - c[5] * r_new) - sigma_hat)
        # + v_ff: the reference's feedforward (0 for step and ramp, so (10) as printed)
        u += row[REF_FF]
        if co.anti_windup == 1.0 and inc != 0.0:
            # Departs from (10) as printed (conditional integration): an increment of the
            # controller's integral that pushes a saturated command u + σ̂2 further beyond the
            # limit is skipped (errata E25)
            cmd = u + sigma_hat
            push = K[5] * inc
            if (cmd > co.limit and push > 0.0) or (cmd < -co.limit and push < 0.0):
                u -= push
                zc_new = mem[MEM_ZC]
        mem[MEM_ZC] = zc_new
        w = u
        if co.aware > 0.0:
            # Departs from (9) as printed: the model input is the input the plant receives,
            # sat(u + σ̂2) - σ̂2, so the observer does not wind up under saturation (errata E14).
            sat = u + sigma_hat
            if sat > co.limit:
                sat = co.limit
            elif sat < -co.limit:
                sat = -co.limit
            w = sat - sigma_hat
        cmd = u + sigma_hat
        clipped = cmd
        if clipped > co.limit:
            clipped = co.limit
        elif clipped < -co.limit:
            clipped = -co.limit
        mem[MEM_EXCESS] = clipped - cmd
        mem[MEM_W] = w
        mem[MEM_U] = u
        mem[MEM_SIGMA_HAT] = sigma_hat
        return u

    return dobc_sample if jit is None else jit(dobc_sample)


#: The plain-Python controller sample (the oracle of every compiled path).
dobc_sample = build_dobc_sample()


class Controller(ABC):
    """Interface of every controller the closed loop runs (the DOBC and the baselines).

    ``sample(x)`` is called at each control sample with the measured state (5 floats) and
    returns the voltage command u, held until the next sample; the plant receives
    sat(u + σ2). The properties are recorded after each sample.
    """

    #: Label used in summaries and plots.
    name: str = "controller"
    #: Length of :attr:`eps_hat` (0 for controllers without an exogenous-model observer).
    n_eps: int = 0

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial controller state."""

    @abstractmethod
    def sample(self, x) -> float:
        """One control sample at the measured state ``x``; returns u. [V]"""

    @property
    def integral(self) -> float:
        """∫e at the last sample, if the controller integrates the error. [rad·s]"""
        return 0.0

    @property
    def sigma_hat(self) -> float:
        """Disturbance estimate σ̂2 at the last sample (0 without an observer). [V]"""
        return 0.0

    @property
    def reference(self) -> float:
        """Reference r the controller tracked at the last sample. [rad]"""
        return math.nan

    @property
    def eps_hat(self) -> list[float]:
        """Observer state ε̂ (empty without one)."""
        return []

    @property
    def aleph_hat(self) -> list[list[float]]:
        """Adaptive weight ℵ̂ (empty without one)."""
        return []


class _Rows:
    """Rows of a reference table as lists of Python floats, converted on access.

    The plain-Python sample reads one row per control sample; converting the whole table
    up front would hold ~30 bytes per number as Python floats.
    """

    __slots__ = ("_table",)

    def __init__(self, table: np.ndarray):
        self._table = table

    def __len__(self) -> int:
        return self._table.shape[0]

    def __getitem__(self, j: int) -> list[float]:
        return self._table[j].tolist()


class DobcController(Controller):
    """Thin stateful wrapper around :func:`dobc_sample` (plain Python floats).

    Parameters
    ----------
    co
        Coefficients from :func:`dobc_coefficients`.
    n_eps
        Observer order n_ε.
    z0
        Initial ∫e. [rad·s]
    reference_samples
        The reference sampled before the run (:func:`twin.control.reference.sample_reference`;
        :func:`twin.sim.simulate.simulate` passes the scenario's). None: the step or ramp of
        ``co`` (``y_d``, ``ramp_rate``), the ramp starting at the angle of the first sample.
    """

    def __init__(self, co: DobcCoefficients, n_eps: int, *, z0: float = 0.0,
                 name: str = "dobc", reference_samples: SampledReference | None = None):
        self.co = co
        self.n_eps = n_eps
        self.z0 = float(z0)
        self.name = name
        self.reference_samples = reference_samples
        self.reset()

    def reset(self) -> None:
        """Zero the observer (ε̂(0) = 0, ℵ̂(0) = 0) and set ∫e to z0."""
        n = self.n_eps
        self.mem = [0.0] * MEM_SIZE
        self.mem[MEM_Z] = self.z0
        self.mem[MEM_ZC] = self.z0
        self.chi = [0.0] * 6
        self._eps_hat = [0.0] * n
        self._aleph_hat = [[0.0] * n for _ in range(n)]
        self.work = [0.0] * (2 * n)
        ref = self.reference_samples
        self._ref = None if ref is None else _Rows(ref.table())

    def sample(self, x) -> float:
        """One control sample at the measured state ``x`` (5 floats); returns u. [V]"""
        if self._ref is None:
            self._ref = _Rows(ramp_reference(x[0], self.co.y_d, self.co.ramp_rate,
                                             self.co.T).table())
        return dobc_sample(x, self.mem, self.chi, self._eps_hat, self._aleph_hat, self.work,
                           self.co, self._ref)

    @property
    def eps_hat(self) -> list[float]:
        """ε̂ at the last sample."""
        return self._eps_hat

    @property
    def aleph_hat(self) -> list[list[float]]:
        """ℵ̂ at the last sample."""
        return self._aleph_hat

    @property
    def sigma_hat(self) -> float:
        """σ̂2 at the last sample. [V]"""
        return self.mem[MEM_SIGMA_HAT]

    @property
    def integral(self) -> float:
        """The controller's integral at the last sample (∫e without anti-windup). [rad·s]"""
        return self.mem[MEM_ZC]

    @property
    def reference(self) -> float:
        """Reference r at the last sample. [rad]"""
        return self.mem[MEM_R]


def scenario_dobc(scenario: Scenario, gains: Gains, plant: Plant, *,
                  name: str | None = None) -> DobcController:
    """The DOBC (10) of ``scenario`` as ``twin simulate`` runs it.

    Its observer, ``controller.anti_windup`` and ``tracking_time``, and the scenario's
    reference (any ``reference.kind``) sampled before the run from ``simulation.x0``, a
    planned one designed on ``plant`` (the controller's nominal model). Every consumer that
    runs the scenario's DOBC outside :func:`twin.sim.simulate.simulate` (the gym env, the FMU,
    the baselines) builds it here, so that none falls back to the ramp of
    :class:`DobcController` without ``reference_samples``.
    """
    c = scenario.controller
    co = dobc_coefficients(plant, gains, c.observer, scenario.reference,
                           scenario.simulation.control_period, anti_windup=c.anti_windup,
                           tracking_time=c.tracking_time)
    return DobcController(co, gains.design_model.order,
                          name=f"dobc:{gains.name}" if name is None else name,
                          reference_samples=scenario_reference(scenario, plant))
