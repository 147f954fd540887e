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

import dataclasses

from twin.config import Scenario
from twin.control.controller import Controller, DobcController, dobc_coefficients
from twin.control.gains import Gains
from twin.control.integrity import load_checked_gains
from twin.errors import ConfigError, PhysicsError
from twin.plant.disturbance import DisturbanceTrace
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
    with_disturbance_channel,
    with_reference_info,
)

__all__ = ["simulate"]


def simulate(scenario: Scenario, *, gains: Gains | None = None, engine: Engine | None = None,
             controller: Controller | None = None, progress: ProgressFn | None = None,
             on_chunk: ChunkFn | None = None, chunk_size: int = 2000,
             fast: bool | None = None, sensors: SensorParams | None = None,
             disturbance: DisturbanceTrace | None = None) -> Trajectory:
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
        The sensor model (:mod:`twin.plant.sensors`); default: the scenario's ``[sensors]``
        table (``scenario.sensors``, off unless the scenario enables it). Given, it replaces
        the scenario's (and the Trajectory's scenario records it). When ``enabled``, the
        controller samples the measured signals instead of the true state and the Trajectory
        records them in ``measured``.
    disturbance
        σ2 already realised on the physics grid k·dt, k = 0..n_steps (e.g. an excitation
        signal, :mod:`twin.studies.experiment`), instead of the scenario's ``[disturbance]``;
        it is added to u before the saturation like any σ2. A campaign passes one
        realisation to all the runs that share it; it is read, never modified.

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
    if sensors is not None and sensors != scenario.sensors:
        scenario = dataclasses.replace(scenario, sensors=sensors)
    sensors = scenario.sensors
    sim = scenario.simulation
    plant = make_plant(scenario.plant)
    if gains is None and controller is None:
        gains = load_checked_gains(scenario.controller.gains,
                                   disturbance=scenario.disturbance.name, plant=scenario.plant)
    choice = compiled.choose_path(scenario, engine=engine, controller=controller, fast=fast,
                                  n_eps=None if gains is None else gains.design_model.order)
    if disturbance is None:
        dist = realize_disturbance(scenario)
    else:
        dist = disturbance
        if dist.sigma.shape != (sim.n_steps + 1,):
            raise ConfigError(f"disturbance must be sampled at the {sim.n_steps + 1} physics "
                              f"steps k·dt, k = 0..n_steps; got shape {dist.sigma.shape}")
    # the reference the DOBC tracks, sampled before the run like σ2 (a given controller
    # carries its own)
    reference = None if controller is not None else realize_reference(scenario, plant)
    replay = None
    if choice.compiled:
        if controller is not None:
            controller.reset()
        kernel = "reference" if (engine is None and sim.engine == "reference") \
            or type(engine).__name__ == "ReferenceEngine" else "mujoco"
        if kernel not in compiled.jit_seconds() and hasattr(progress, "note"):
            # the first compiled run of a process compiles (or cache-loads) its kernel
            progress.note("compiling the loop with numba (first run of this process: about "
                          "1 s from numba's cache, 5-10 s without it)")
        try:
            traj = compiled.run(scenario, plant=plant, gains=gains, disturbance=dist,
                                engine=engine, controller=controller, progress=progress,
                                on_chunk=on_chunk, chunk_size=max(1, int(chunk_size)),
                                reason=choice.reason, reference=reference)
            return with_reference_info(with_disturbance_channel(traj, dist),
                                        reference, controller, plant)
        except PhysicsError as e:
            if e.trajectory is not None:
                raise
            # The compiled MuJoCo path sees a warning only at the end of a segment (MuJoCo
            # has reset its data by then). Replayed on the Python loop, the same run stops at
            # the warning itself with the rows before it: the same time and partial outputs
            # as a Python run. The chunks already streamed were all before the warning.
            replay = ("replayed on the Python loop after MuJoCo warned in the compiled run "
                      "(for the warning's exact time and the rows before it)")
            on_chunk = None
    sensor = None  # the compiled path packs its own (twin.sim.fast)
    if sensors.enabled:
        n_samples = sim.n_steps // sim.control_steps + 1
        sensor = SensorModel(sensors, sim.control_period,
                             draw_current_noise(sensors, n_samples, noise_generator(sim.seed)))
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
    except PhysicsError as e:
        if replay is not None and e.trajectory is not None:
            e.trajectory.extras.update(path_reason=replay)
        raise
    finally:
        if own_engine:
            engine.close()
    traj.extras.update(path="python", path_reason=choice.reason)
    return with_reference_info(with_disturbance_channel(traj, dist), reference,
                                controller, plant)
