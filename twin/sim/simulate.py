"""The entry point :func:`simulate`: one closed-loop scenario, on the compiled or the Python loop.

Source: Zhou, Lin, Yi, "Anti-Disturbance Tracking Control for a Class of PMSM Driven-Based
Flexible Manipulator Systems With Input Saturation and Angular Velocity Constraint", IEEE
Access: plant (4), disturbance (5), observer (9), controller (10), adaptive law (17).

:func:`simulate` resolves the gains, builds the plant, asks :func:`twin.sim.fast.choose_path`
which loop runs the case, and runs :func:`twin.sim.fast.run` (compiled) or
:func:`twin.sim.loop.run_loop` (Python, the oracle); the timing contract of both is described
in :mod:`twin.sim.loop`. No I/O.
"""

from __future__ import annotations

from twin.config import Scenario
from twin.control.controller import Controller, DobcController, dobc_coefficients
from twin.control.gains import Gains
from twin.control.integrity import load_checked_gains
from twin.errors import ConfigError
from twin.plant.engines import Engine, make_engine
from twin.plant.model import make_plant
from twin.plant.sensors import SensorModel, SensorParams, draw_current_noise, noise_generator
from twin.sim import fast as compiled
from twin.sim import loop
from twin.sim.trajectory import (
    ChunkFn,
    ProgressFn,
    Trajectory,
    realize_disturbance,
    realize_reference,
)

__all__ = ["simulate"]


def simulate(scenario: Scenario, *, gains: Gains | None = None, engine: Engine | None = None,
             controller: Controller | None = None, progress: ProgressFn | None = None,
             on_chunk: ChunkFn | None = None, chunk_size: int = 2000,
             fast: bool | None = None, sensors: SensorParams | None = None) -> Trajectory:
    """Run one closed-loop scenario.

    Parameters
    ----------
    scenario
        What to run.
    gains
        Gains of the DOBC; default: resolved from ``scenario.controller.gains`` and
        re-verified on the scenario's plant (:func:`twin.control.integrity.load_checked_gains`;
        a file that fails raises SynthesisError). Given gains are used as they are.
    controller
        Another controller to run instead of the DOBC (e.g. a baseline); ``gains`` is then
        only recorded.
    engine
        A ready engine; default: built from ``scenario.simulation.engine``.
    progress
        Called with the completed fraction (0..1) about a hundred times per run.
    on_chunk
        Called with every ``chunk_size`` newly recorded samples (and the remainder at the
        end), e.g. to stream a live recording; see :data:`ChunkFn`.
    fast
        Run the compiled path of :mod:`twin.sim.fast` (the same loop without Python per step):
        ``True`` requires it, ``False`` runs this module's Python loop (the oracle), ``None``
        (default) compiles when numba is installed, the controller is a
        :class:`twin.control.controller.DobcController` (the DOBC, ``k-only``, ``lqr``; not PID or
        ADRC), the engine supports it, and the run has at least
        :data:`twin.sim.fast.AUTO_MIN_STEPS` steps (shorter ones finish sooner in Python).
        ``trajectory.extras["path"]`` says which ran, ``["path_reason"]`` why.

    sensors
        The sensor model (:mod:`twin.plant.sensors`). When ``enabled``, the controller samples
        the measured signals instead of the true state and the Trajectory records them in
        ``measured``; the run takes the Python loop (the compiled path does not model sensors
        yet). Default: none (the exact state, as printed).

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationError
        The state left ``divergence_limit`` or became non-finite; ``.trajectory`` holds the
        finite part recorded before.
    ConfigError
        ``fast=True`` but the compiled path cannot run this case (the message says why).
    """
    sim = scenario.simulation
    sensor = None
    if sensors is not None and sensors.enabled:
        if fast:
            raise ConfigError("the compiled path (--fast) must be able to run this case; the "
                              "sensor model runs only in the Python loop so far; got "
                              "sensors.enabled = true")
        n_samples = sim.n_steps // sim.control_steps + 1
        sensor = SensorModel(sensors, sim.control_period,
                             draw_current_noise(sensors, n_samples, noise_generator(sim.seed)))
        fast = False
    plant = make_plant(scenario.plant)
    if gains is None and controller is None:
        gains = load_checked_gains(scenario.controller.gains,
                                   disturbance=scenario.disturbance.name, plant=scenario.plant)
    choice = compiled.choose_path(scenario, engine=engine, controller=controller, fast=fast,
                                  n_eps=None if gains is None else gains.design_model.order)
    dist = realize_disturbance(scenario)
    # the reference the DOBC tracks, sampled before the run like σ2 (a given controller
    # carries its own)
    reference = None if controller is not None else realize_reference(scenario, plant)
    if choice.compiled:
        if controller is not None:
            controller.reset()
        traj = compiled.run(scenario, plant=plant, gains=gains, disturbance=dist,
                            engine=engine, controller=controller, progress=progress,
                            on_chunk=on_chunk, chunk_size=max(1, int(chunk_size)),
                            reason=choice.reason, reference=reference)
        return _with_reference_info(traj, reference, controller, plant)
    if controller is None:
        c = scenario.controller
        co = dobc_coefficients(plant, gains, c.observer, scenario.reference,
                               sim.control_period, anti_windup=c.anti_windup,
                               tracking_time=c.tracking_time)
        controller = DobcController(co, gains.design_model.order, name=f"dobc:{gains.name}",
                                    reference_samples=reference)
    else:
        controller.reset()
    own_engine = engine is None
    if engine is None:
        engine = make_engine(sim.engine, plant, sim.dt)
    try:
        traj = loop.run_loop(scenario, gains, plant.voltage_limit, engine, controller, dist,
                             progress, on_chunk, max(1, int(chunk_size)), sensor)
    finally:
        if own_engine:
            engine.close()
    reason = choice.reason if sensor is None else "sensors are on (Python loop only so far)"
    traj.extras.update(path="python", path_reason=reason)
    return _with_reference_info(traj, reference, controller, plant)


def _with_reference_info(traj: Trajectory, reference, controller, plant) -> Trajectory:
    """Record what the controller tracked in ``traj.extras["reference"]`` (kind, plan facts).

    The minimum-time bound comes with a planned reference; for other kinds it is taken
    from a shipped plan of the same move when there is one
    (:func:`twin.control.reference.shipped_bound`).
    """
    from twin.control.reference import shipped_bound

    ref = reference if reference is not None else getattr(controller, "reference_samples",
                                                           None)
    if ref is None:
        return traj
    info = {"kind": ref.kind, **ref.info}
    if "min_time_bound" not in info:
        s = traj.scenario
        info["min_time_bound"] = shipped_bound(plant, s.simulation.x0, s.reference.y_d,
                                               s.reference.x2d)
    traj.extras["reference"] = info
    return traj








