"""Cross-check of the engines: reference vs MuJoCo vs MuJoCo's dcmotor, open and closed loop.

Source: Zhou, Lin, Yi, IEEE Access: plant (1)-(4), controller
(9), (10), (17). The reference engine (:mod:`twin.plant.engines.reference`) is exact for the linear
part of (4), so it is the oracle; the MuJoCo engines (:mod:`twin.plant.engines.mujoco`) must agree
with it within tolerances that each have a stated reason (:func:`tolerances`).

Cases (all from the scenario's x0, on its physics and record grids):

``open-chirp``
    Applied voltage v(t) = u_max sin(2π (f0 t + (f1 - f0) t² / (2 T))), f0 = 0.2 Hz to
    f1 = 5 Hz over the run: sweeps the mechanical resonance (~1.6 Hz) and beyond.
``open-step``
    v = 0, then u_max from t = T/20 on.
``closed``
    The scenario's closed loop (disturbance, DOBC, saturation) via
    :func:`twin.sim.simulate.simulate`, tracking the ramp (``reference.kind = "ramp"`` for
    any scenario: a planned move would not saturate) to y_d = q(0) + :data:`CLOSED_TARGET_OFFSET`
    instead of the scenario's y_d: with 25 rad the ramp lasts 23 s and a 10 s run never
    leaves saturation (the feedback would not be exercised); with q(0) + 2 rad the ramp ends
    at 2 s and the run leaves saturation (paper-ah: saturated 54 % of 10 s, linear from
    5.4 s on). The report records the saturated fraction and the last saturated time.
``closed-regulation``
    The same controller without disturbance from x0 = [y_d + 0.5, 0, y_d + 0.5, 0, 0]: the
    feedback is active and (for a reasonable design) unsaturated.

Both closed cases pin the reference kind to ``ramp`` (:data:`CLOSED_REFERENCE_KIND`), whatever
the scenario's kind: what they exercise (the saturated ramp, its exit) must not change with the
scenario's default reference.

A closed-loop difference beyond its tolerance on a pair with the dcmotor is judged by its
order (:func:`_first_order`), and, where the engines leave or enter saturation at different
instants, by the timing of that event (:func:`_event_timing`): the instant moves with the
dcmotor's O(h) error in u, and the steep current edge that follows it is compared after
aligning the two edges in time (:func:`event_aligned_max`); docs/physics.md, "How twin
crosscheck judges a difference".

Engines: ``reference``, ``mujoco`` (:class:`~twin.plant.engines.mujoco.MujocoEngine`, reduced q-axis
model), ``dcmotor`` (:class:`~twin.plant.engines.mujoco.DcMotorEngine`) and ``mujoco-dq`` (the
MuJoCo engine with the full dq model of eq. (1), which checks the reduction i_d = 0). The
MuJoCo engines share the ``integrator``; with ``rk4`` the dcmotor pairs fail on i_q for a
documented reason (MuJoCo's dcmotor under RK4 stretches the electrical time constant by 14 %
at dt = 1e-4 s, see :class:`~twin.plant.engines.mujoco.DcMotorEngine`). No I/O here; :mod:`twin.cli`
writes the report and figures.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin.config import NoDisturbanceParams, Scenario
from twin.control.gains import Gains
from twin.plant.engines import Engine, make_engine
from twin.plant.model import Plant, make_plant
from twin.sim.metrics import saturated_mask
from twin.sim.simulate import simulate

__all__ = [
    "CASES",
    "CHANNELS",
    "ENGINES",
    "PAIRS",
    "CrosscheckResult",
    "Run",
    "chirp_voltage",
    "compare",
    "crosscheck",
    "drive",
    "event_aligned_max",
    "mechanical_frequency",
    "saturation_switches",
    "step_voltage",
    "tolerances",
]

CASES = ("open-chirp", "open-step", "closed", "closed-regulation")
ENGINES = ("reference", "mujoco", "dcmotor", "mujoco-dq")
#: Compared channels: the state, then the controller output u (the applied voltage in open loop).
CHANNELS = ("q", "q_dot", "q_m", "q_m_dot", "i_q", "u")
CHANNEL_LABELS = ("q [rad]", "q̇ [rad/s]", "q_m [rad]", "q̇_m [rad/s]", "i_q [A]", "u [V]")
#: Engine pairs compared and the kind of tolerance each gets (see :func:`tolerances`).
PAIRS = (
    ("reference", "mujoco", "acceptance"),
    ("reference", "dcmotor", "dcmotor"),
    ("mujoco", "dcmotor", "dcmotor"),
    ("mujoco", "mujoco-dq", "reduction"),
)

#: Acceptance of the MuJoCo engine: max |Δq| at dt = 1e-4 s. [rad]
POSITION_TOLERANCE = 1e-3
#: Acceptance of the MuJoCo engine: max |Δi_q| as a fraction of max |i_q| (also used for u). [-]
RELATIVE_TOLERANCE = 0.01
#: Chirp band of the open-loop case. [Hz]
CHIRP_BAND = (0.2, 5.0)
#: The open-loop step starts at this fraction of the run. [-]
STEP_START_FRACTION = 0.05
#: Target of the closed case above the initial link angle q(0) (see the module docstring). [rad]
CLOSED_TARGET_OFFSET = 2.0
#: Initial offset from y_d of the closed-regulation case (link and rotor). [rad]
REGULATION_OFFSET = 0.5
#: Reference kind of both closed cases, pinned: the scenario's default kind (planned in the
#: shipped scenarios) would change what they exercise (see the module docstring).
CLOSED_REFERENCE_KIND = "ramp"
#: First-order convergence test of the dcmotor's closed-loop u: the difference at h divided
#: by the difference at h/2 (control period fixed) must lie in this band. An O(h) error
#: gives 2; the band leaves room for the O(h²) remainder at h/τ = 0.24 and excludes an
#: O(1) discrepancy (ratio ~1), which no refinement of h would remove.
FIRST_ORDER_RATIO = (1.6, 2.5)
#: The same band for the shift of a saturation switch between the engines (the instant the
#: applied voltage enters or leaves the limit), measured on the record grid: an O(h) shift
#: halves with h. The grid resolves a shift to one record period, so the ratio of shifts of
#: s and s/2 periods carries an error of about ±2/s; at the default (19 and 9 periods) that
#: is ±0.2 around 2.1, inside the band.
EVENT_SHIFT_RATIO = FIRST_ORDER_RATIO


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Run:
    """One engine's recorded run of a case.

    Attributes
    ----------
    t : (n,)
        Time. [s]
    x : (n, 5)
        State [q, q̇, q_m, q̇_m, i_q].
    u : (n,)
        Controller output u (closed loop) or applied voltage (open loop). [V]
    applied : (n,)
        Voltage the plant received, sat(u + σ2). [V]
    engine
        Engine key (one of :data:`ENGINES`).
    wall_time
        Wall-clock time of the loop. [s]
    info
        Extra per-run numbers, e.g. ``max_abs_i_d`` for ``mujoco-dq``.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    applied: np.ndarray
    engine: str
    wall_time: float = 0.0
    info: dict = field(default_factory=dict)

    def channels(self) -> np.ndarray:
        """[x, u] shaped (n, 6), in the order of :data:`CHANNELS`."""
        return np.column_stack([self.x, self.u])


def chirp_voltage(t: np.ndarray, amplitude: float, duration: float,
                  band: tuple[float, float] = CHIRP_BAND) -> np.ndarray:
    """Linear chirp amplitude·sin(2π (f0 t + (f1 - f0) t² / (2 T))) on the grid ``t``. [V]"""
    f0, f1 = band
    return amplitude * np.sin(2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t * t))


def step_voltage(t: np.ndarray, amplitude: float, start: float) -> np.ndarray:
    """0 before ``start``, ``amplitude`` from then on. [V]"""
    return np.where(t >= start, amplitude, 0.0)


def drive(engine: Engine, x0, voltage: np.ndarray, record_steps: int) -> tuple[np.ndarray, ...]:
    """Open-loop run: hold ``voltage[k]`` over physics step k, record every ``record_steps``.

    The timing is that of :func:`twin.sim.simulate.simulate` (record at t_k before stepping),
    without controller or disturbance: the voltage is already the applied one.

    Parameters
    ----------
    voltage : (n + 1,)
        Applied voltage on the grid t_k = k dt, k = 0..n (the last sample is only recorded).

    Returns
    -------
    t_index : (m,)
        Recorded step indices k.
    x : (m, 5)
        Recorded states.
    wall : float
        Wall-clock time of the loop. [s]
    """
    n = voltage.size - 1
    v = voltage.tolist()
    engine.reset(x0)
    state, step = engine.state, engine.step
    rows = []
    ks = []
    start = time.perf_counter()
    for k in range(n + 1):
        if k % record_steps == 0:
            rows.append(state())
            ks.append(k)
        if k < n:
            step(v[k])
    wall = time.perf_counter() - start
    return np.asarray(ks), np.asarray(rows, dtype=float).reshape(len(rows), 5), wall


def compare(a: Run, b: Run) -> dict[str, dict[str, float]]:
    """Max and RMS of b - a per channel (same grid required)."""
    if a.t.shape != b.t.shape or not np.allclose(a.t, b.t, rtol=0.0, atol=1e-12):
        raise ValueError(f"runs {a.engine} and {b.engine} must share a time grid")
    d = b.channels() - a.channels()
    return {ch: {"max": float(np.max(np.abs(d[:, i]))),
                 "rms": float(np.sqrt(np.mean(d[:, i] ** 2)))}
            for i, ch in enumerate(CHANNELS)}


def saturation_switches(run: Run, limit: float) -> np.ndarray:
    """Record indices k at which the applied voltage enters or leaves saturation.

    k is the first sample of the new state: the saturated mask
    (:func:`twin.sim.metrics.saturated_mask`) differs between samples k - 1 and k.
    """
    sat = saturated_mask(run.applied, limit)
    return np.flatnonzero(sat[1:] != sat[:-1]) + 1


def event_aligned_max(a: np.ndarray, b: np.ndarray, events: np.ndarray, shift: int) -> float:
    """Max |b - a| with a time shift of up to ``shift`` samples allowed near ``events``.

    A local form of the (τ, ε)-closeness of conformance testing (Abbas, Hoxha, Fainekos et
    al., "Conformance testing as falsification for cyber-physical systems", 2014): two
    signals are (τ, ε)-close if each sample of one lies within ε of a sample of the other
    at most τ away in time. Here τ = ``shift`` samples within ``shift`` samples of an event
    (a saturation switch of either run) and τ = 0 elsewhere, so away from the events this is
    the plain max |b - a|; the distance is symmetric (max over both directions).

    Parameters
    ----------
    a, b : (n,)
        One channel of two runs on the same grid.
    events : (m,)
        Sample indices of the events.
    shift
        Largest time shift allowed near an event. [samples]
    """
    n = a.size
    near = np.zeros(n, dtype=bool)
    for e in events:
        near[max(0, int(e) - shift):min(n, int(e) + shift + 1)] = True

    def directed(x: np.ndarray, y: np.ndarray) -> float:
        best = np.abs(y - x)
        for s in range(-shift, shift + 1):
            lo, hi = max(0, -s), min(n, n - s)
            d = np.full(n, np.inf)
            d[lo:hi] = np.abs(y[lo:hi] - x[lo + s:hi + s])
            best = np.where(near, np.minimum(best, d), best)
        return float(np.max(best))

    return max(directed(a, b), directed(b, a))


def mechanical_frequency(plant: Plant) -> float:
    """Largest natural frequency of the linearised mechanics, gravity at its stiffest. [rad/s]

    sqrt of the largest eigenvalue of [[(K + M g l)/F, -K/F], [-K/J, K/J]] (eq. (3) rows 2 and
    4 without friction and motor, sin q ≈ q at cos q = 1).
    """
    p = plant.params
    K, F, J = p.spring_stiffness, p.link_inertia, p.rotor_inertia
    S = np.array([[(K + plant.gravity_torque) / F, -K / F], [-K / J, K / J]])
    return float(math.sqrt(max(np.linalg.eigvals(S).real)))


def rotor_acceleration(plant: Plant, x: np.ndarray) -> np.ndarray:
    """q̈_m = (K (q - q_m) + l_p ψ i_q) / J on recorded states, eq. (3) row 4. [rad/s²]"""
    p = plant.params
    return (p.spring_stiffness * (x[:, 0] - x[:, 2]) + p.torque_constant * x[:, 4]) / (
        p.rotor_inertia)


def tolerances(kind: str, plant: Plant, dt: float, base: Run) -> dict[str, dict[str, Any]]:
    """Tolerance of each channel for a pair of engines, with the reason for its size.

    ``acceptance`` (reference vs mujoco): the engine's acceptance, max |Δq|, |Δq_m| <= 1e-3 rad and
    max |Δi_q| <= 1 % of max |i_q|; velocities ω_max·1e-3 rad/s (a position error δ on a mode
    of frequency ω is a velocity error ω δ; ω_max from :func:`mechanical_frequency`); u 1 % of
    max |u| (u is a linear map of the measured states, the same relative standard as i_q).

    ``dcmotor`` (a pair with the dcmotor engine): as ``acceptance``, but i_q gets the
    dcmotor's documented first-order error: its back-EMF uses the rotor speed one step early,
    a speed error h·q̈_m, which the first-order current lag (positive impulse response, DC
    gain l_p ψ / R_s) passes at most as l_p ψ h max|q̈_m| / R_s; times (1 + h/τ) for the next
    order (the expansion parameter is h/τ = 0.24 at the default dt). q̈_m from ``base``'s
    states via eq. (3) row 4.

    ``reduction`` (mujoco vs mujoco-dq): the acceptance tolerances (the reduction i_d = 0 of
    eq. (2) is valid if it changes nothing at the twin's accuracy), plus max |i_d| <= 1 % of
    max |i_q|.
    """
    p = plant.params
    omega = mechanical_frequency(plant)
    i_max = float(np.max(np.abs(base.x[:, 4])))
    u_max = float(np.max(np.abs(base.u)))
    pos = f"acceptance of the MuJoCo engine, {POSITION_TOLERANCE:g} rad"
    vel = (f"omega_max·{POSITION_TOLERANCE:g} rad with omega_max = {omega:.4g} rad/s, the "
           "fastest mechanical mode")
    out = {
        "q": {"value": POSITION_TOLERANCE, "reason": pos},
        "q_dot": {"value": omega * POSITION_TOLERANCE, "reason": vel},
        "q_m": {"value": POSITION_TOLERANCE, "reason": pos},
        "q_m_dot": {"value": omega * POSITION_TOLERANCE, "reason": vel},
        "i_q": {"value": RELATIVE_TOLERANCE * i_max,
                "reason": f"acceptance of the MuJoCo engine, 1 % of max |i_q| = {i_max:.4g} A"},
        "u": {"value": RELATIVE_TOLERANCE * u_max,
              "reason": f"1 % of max |u| = {u_max:.4g} V (u is linear in the states)"},
    }
    if kind == "dcmotor":
        tau = p.inductance / p.resistance
        acc = float(np.max(np.abs(rotor_acceleration(plant, base.x))))
        bound = p.torque_constant * dt * acc / p.resistance * (1.0 + dt / tau)
        out["i_q"] = {"value": bound, "reason": (
            f"dcmotor first-order error l_p ψ h max|q̈_m| / R_s · (1 + h/τ) with max|q̈_m| = "
            f"{acc:.4g} rad/s², h = {dt:g} s, τ = {tau:.4g} s")}
    elif kind == "reduction":
        out["i_d"] = {"value": RELATIVE_TOLERANCE * i_max,
                      "reason": f"1 % of max |i_q| = {i_max:.4g} A: i_d negligible next to i_q"}
    elif kind != "acceptance":
        raise ValueError(f"tolerance kind must be acceptance, dcmotor or reduction; got {kind!r}")
    return out


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class CrosscheckResult:
    """Outcome of :func:`crosscheck`.

    Attributes
    ----------
    report
        JSON-able: setup, per case and pair the max/RMS differences with tolerance and
        pass/fail, the dq reduction numbers, ``passed`` and ``failures``.
    runs
        ``runs[case][engine]`` the recorded :class:`Run`.
    """

    report: dict[str, Any]
    runs: dict[str, dict[str, Run]]

    @property
    def passed(self) -> bool:
        """True if every tolerance held."""
        return bool(self.report["passed"])


def _engine(key: str, plant: Plant, dt: float, integrator: str) -> Engine:
    if key == "reference":
        return make_engine("reference", plant, dt)
    if key == "mujoco-dq":
        return make_engine("mujoco", plant, dt, integrator=integrator, electrical="dq")
    return make_engine(key, plant, dt, integrator=integrator)


def _run_info(engine: Engine) -> dict[str, float]:
    d = getattr(engine, "max_abs_d_current", None)
    return {} if d is None or getattr(engine, "electrical", "q") != "dq" else {
        "max_abs_i_d": float(d)}


def _half_step_runs(s: Scenario, gains: Gains, plant: Plant, dt: float, integrator: str,
                    progress) -> dict[str, Run]:
    """The closed-loop case again at physics step dt/2, same control period and recording."""
    sim = s.simulation
    half = dataclasses.replace(s, simulation=dataclasses.replace(
        sim, dt=dt / 2, record_period=sim.record_period, control_period=sim.control_period))
    out = {}
    for key in ("reference", "mujoco", "dcmotor"):
        if progress is not None:
            progress(f"{s.name} {key} at dt/2")
        engine = _engine(key, plant, dt / 2, integrator)
        try:
            traj = simulate(half, gains=gains, engine=engine)
        finally:
            engine.close()
        out[key] = Run(t=traj.t, x=traj.x, u=traj.u, applied=traj.applied, engine=key,
                       wall_time=traj.wall_time)
    return out


def _first_order(at_h: float, at_half: dict[str, float], channel: str = "u") -> dict[str, Any]:
    """Convergence verdict for a dcmotor closed-loop difference beyond its tolerance.

    The tolerances of :func:`tolerances` are open-loop bounds; in closed loop the controller
    feeds the dcmotor's O(h) current error back (through u and the observer), so a channel
    beyond its bound is checked for the order of its error instead.
    """
    ratio = at_h / at_half["max"] if at_half["max"] > 0 else math.inf
    lo, hi = FIRST_ORDER_RATIO
    return {
        "max_at_half_dt": at_half["max"],
        "first_order_ratio": ratio,
        "pass": bool(lo <= ratio <= hi),
        "reason": (
            f"beyond its open-loop bound, so {channel} is checked as the dcmotor's first-order "
            "error: the controller feeds its O(h) current error back, so the difference must "
            f"halve with dt (ratio {ratio:.3g}, required {lo:g}..{hi:g})"),
    }


def _event_timing(channel: str, tolerance: float, at_h: tuple[Run, Run],
                  at_half: tuple[Run, Run], limit: float) -> dict[str, Any] | None:
    """Event-timing verdict for a dcmotor closed-loop difference that fails its order test.

    Where the two runs enter or leave saturation at different instants, the steep current
    edge after the switch is compared at different phases, and once the shift exceeds the
    edge's width the max |difference| is the edge's height at every h (ratio ~1 under
    :func:`_first_order`) although the shift itself is the dcmotor's O(h) error in u. The
    difference is then accepted if (1) both runs switch as often at h and at h/2, (2) the
    largest shift between matched switches halves with h (ratio in
    :data:`EVENT_SHIFT_RATIO`) and (3) at h, the channel aligned over that shift near the
    switches (:func:`event_aligned_max`) is within ``tolerance``.
    """
    shifts = []
    for step, (a, b) in (("dt", at_h), ("dt/2", at_half)):
        sa, sb = saturation_switches(a, limit), saturation_switches(b, limit)
        if sa.size == sb.size == 0 and step == "dt":
            return None  # no switch: the order verdict stands
        if sa.size == 0 or sa.size != sb.size:
            return {"pass": False, "reason": (
                f"{channel} differs beyond its bound and does not halve with dt, and at "
                f"{step} {a.engine} switches saturation {sa.size}x and {b.engine} "
                f"{sb.size}x: no matched switch explains the difference")}
        shifts.append((int(np.max(np.abs(sa - sb))), np.concatenate([sa, sb])))
    (shift, events), (shift_half, _) = shifts
    period = float(at_h[0].t[1] - at_h[0].t[0])
    ratio = shift / shift_half if shift_half > 0 else math.inf
    aligned = event_aligned_max(at_h[0].channels()[:, CHANNELS.index(channel)],
                                at_h[1].channels()[:, CHANNELS.index(channel)], events, shift)
    lo, hi = EVENT_SHIFT_RATIO
    ok = bool(shift > 0 and lo <= ratio <= hi and aligned <= tolerance)
    return {
        "event_shift_s": shift * period,
        "event_shift_at_half_dt_s": shift_half * period,
        "event_shift_ratio": ratio,
        "event_aligned_max": aligned,
        "pass": ok,
        "reason": (
            f"{channel} does not converge in max |difference| because a saturation switch "
            f"moves by {shift * period:.3g} s at dt ({shift_half * period:.3g} s at dt/2, ratio "
            f"{ratio:.3g}, required {lo:g}..{hi:g}: the dcmotor's O(h) error in u moves the "
            f"instant); aligned over that shift near the switches, max |difference| = "
            f"{aligned:.3g} (tolerance {tolerance:.3g})"),
    }


def _closed_scenario(scenario: Scenario, case: str, duration: float) -> Scenario:
    sim = dataclasses.replace(scenario.simulation, duration=duration)
    # The ramp (CLOSED_REFERENCE_KIND), whatever the scenario's reference.kind (the shipped
    # default plans its move): the closed case must start saturated and then leave saturation
    # to test the engines under both, which a planned move inside margined limits avoids by
    # design; the engines are compared, not the reference. The controller (gains, observer,
    # anti-windup) stays the scenario's.
    if case == "closed":
        target = dataclasses.replace(scenario.reference, kind=CLOSED_REFERENCE_KIND,
                                     y_d=scenario.simulation.x0[0] + CLOSED_TARGET_OFFSET)
        return dataclasses.replace(scenario, reference=target, simulation=sim)
    y = scenario.reference.y_d + REGULATION_OFFSET
    sim = dataclasses.replace(sim, x0=(y, 0.0, y, 0.0, 0.0))
    return dataclasses.replace(scenario, disturbance=NoDisturbanceParams(), simulation=sim,
                               reference=dataclasses.replace(scenario.reference,
                                                             kind=CLOSED_REFERENCE_KIND))


def crosscheck(scenario: Scenario, gains: Gains, *, open_duration: float = 2.0,
               closed_duration: float = 10.0, integrator: str = "euler",
               cases: tuple[str, ...] = CASES,
               progress: Callable[[str], None] | None = None) -> CrosscheckResult:
    """Run every case on every engine and compare the pairs of :data:`PAIRS`.

    Parameters
    ----------
    scenario
        Plant, disturbance, controller, reference and time grid (dt, record period, x0).
    gains
        Controller gains of the closed-loop cases.
    open_duration, closed_duration
        Lengths of the open-loop and closed-loop runs. [s]
    integrator
        MuJoCo integrator of the MuJoCo engines.
    cases
        Subset of :data:`CASES` to run.
    progress
        Called with a short label before each run.
    """
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        raise ValueError(f"cases must be among {', '.join(CASES)}; got {unknown[0]!r}")
    plant = make_plant(scenario.plant)
    sim = scenario.simulation
    dt, r_steps = sim.dt, sim.record_steps
    runs: dict[str, dict[str, Run]] = {}
    report_cases: dict[str, Any] = {}
    failures: list[str] = []
    for case in cases:
        runs[case] = {}
        if case.startswith("open"):
            n = round(open_duration / dt)
            t_grid = np.arange(n + 1) * dt
            limit = plant.voltage_limit
            if case == "open-chirp":
                volt = chirp_voltage(t_grid, limit, open_duration)
                signal = {"kind": "chirp", "amplitude_V": limit, "band_Hz": list(CHIRP_BAND)}
            else:
                start = STEP_START_FRACTION * open_duration
                volt = step_voltage(t_grid, limit, start)
                signal = {"kind": "step", "amplitude_V": limit, "start_s": start}
            for key in ENGINES:
                if progress is not None:
                    progress(f"{case} {key}")
                engine = _engine(key, plant, dt, integrator)
                try:
                    ks, x, wall = drive(engine, sim.x0, volt, r_steps)
                    info = _run_info(engine)
                finally:
                    engine.close()
                runs[case][key] = Run(t=ks * dt, x=x, u=volt[ks], applied=volt[ks],
                                      engine=key, wall_time=wall, info=info)
            setup = {"duration_s": open_duration, "signal": signal, "x0": list(sim.x0)}
        else:
            s = _closed_scenario(scenario, case, closed_duration)
            for key in ENGINES:
                if progress is not None:
                    progress(f"{case} {key}")
                engine = _engine(key, plant, dt, integrator)
                try:
                    traj = simulate(s, gains=gains, engine=engine)
                    info = _run_info(engine)
                finally:
                    engine.close()
                runs[case][key] = Run(t=traj.t, x=traj.x, u=traj.u, applied=traj.applied,
                                      engine=key, wall_time=traj.wall_time, info=info)
            ref = runs[case]["reference"]
            sat = saturated_mask(ref.applied, plant.voltage_limit)
            setup = {"duration_s": closed_duration, "x0": list(s.simulation.x0),
                     "y_d": s.reference.y_d,
                     "disturbance": s.disturbance.name, "gains": gains.name,
                     "saturated_fraction": float(np.mean(sat)),
                     "last_saturated_s": float(ref.t[sat][-1]) if sat.any() else None}
        half: dict[str, Run] | None = None  # the closed case at dt/2, run only when needed
        pairs = {}
        for a, b, kind in PAIRS:
            diff = compare(runs[case][a], runs[case][b])
            tol = tolerances(kind, plant, dt, runs[case][a])
            if kind == "reduction":
                diff["i_d"] = {"max": runs[case][b].info["max_abs_i_d"], "rms": None}
            entry = {}
            for ch, d in diff.items():
                ok = d["max"] <= tol[ch]["value"]
                entry[ch] = {**d, "tolerance": tol[ch]["value"], "pass": ok,
                             "reason": tol[ch]["reason"]}
                if kind == "dcmotor" and not ok and not case.startswith("open"):
                    if half is None:
                        half = _half_step_runs(s, gains, plant, dt, integrator, progress)
                    entry[ch].update(_first_order(d["max"], compare(half[a], half[b])[ch],
                                                  ch))
                    if not entry[ch]["pass"]:
                        entry[ch].update(_event_timing(
                            ch, tol[ch]["value"], (runs[case][a], runs[case][b]),
                            (half[a], half[b]), plant.voltage_limit) or {})
                    ok = entry[ch]["pass"]
                if not ok:
                    failures.append(f"{case}/{a}-vs-{b}/{ch}")
            pairs[f"{a}-vs-{b}"] = {"kind": kind, "channels": entry}
        report_cases[case] = {**setup, "wall_time_s": {k: r.wall_time
                                                       for k, r in runs[case].items()},
                              "pairs": pairs}
    report = {
        "scenario": scenario.name,
        "plant": scenario.plant.variant,
        "gravity": scenario.plant.gravity,
        "dt_s": dt,
        "record_period_s": sim.record_period,
        "control_period_s": sim.control_period,
        "integrator": integrator,
        "engines": list(ENGINES),
        "mechanical_frequency_rad_s": mechanical_frequency(plant),
        "cases": report_cases,
        "passed": not failures,
        "failures": failures,
    }
    return CrosscheckResult(report=report, runs=runs)


def overlay_series(runs: Mapping[str, Run]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{engine: (t, [x, u])}`` for :func:`twin.io.figures.overlay_figure`."""
    return {k: (r.t, r.channels()) for k, r in runs.items()}


def difference_series(runs: Mapping[str, Run]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{"b - a": (t, [x, u]_b - [x, u]_a)}`` for each pair of :data:`PAIRS`."""
    return {f"{b} - {a}": (runs[a].t, runs[b].channels() - runs[a].channels())
            for a, b, _ in PAIRS if a in runs and b in runs}
