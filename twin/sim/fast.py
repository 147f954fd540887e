"""Compiled closed loop: :func:`twin.sim.simulate.simulate` without Python per step, and batches.

Source: Zhou, Lin, Yi, IEEE Access: the loop runs the plant (4)
(reference engine) or MuJoCo with the PMSM q-axis equation (3), the disturbance (5), the
observer (9), the controller (10) and the adaptive law (17) — all built from the same
restricted-style sources as the Python oracles (see :mod:`twin.sim.kernels`); the timing contract
is that of :func:`twin.sim.loop.run_loop`.

Paths (the optional extra ``fast``, i.e. numba; without it everything runs in Python)
    reference engine
        A compiled loop over scenarios and steps (:func:`twin.sim.kernels.reference_kernel`);
        a single run is a batch of one. Scenario-major: each scenario's state stays in
        cache while it runs, and σ2 is read sequentially.
    MuJoCo engine
        A numba ``@cfunc`` installed as MuJoCo's native ``mjcb_control`` callback, with the
        run's state in ``MjData.userdata``; ``mj_step(m, d, nstep)`` then runs whole
        segments in C (:mod:`twin.plant.engines.native`). Batches use ``mujoco.batch.Batch``
        (persistent, one ``MjData`` per simulation) with the same callback on the batch's
        threads.

Results are identical to the Python path: the compiled kernels perform the same IEEE
operations in the same order, and numba calls the same libm for sin, tanh, atan and exp, so
trajectories agree bit for bit (the tests require <= 1e-12 relative and measure 0).

What runs compiled: the DOBC (the default controller) on the ``reference`` engine or on the
``mujoco`` engine's reduced q-axis model (every integrator and current sample), with or
without the sensor model of the scenario's ``[sensors]`` table (:func:`_pack` packs it). Baseline
controllers, the ``dcmotor`` engine, the dq electrical model and caller-built engines without
room in ``userdata`` run on the Python path, with the reason in
``trajectory.extras["path_reason"]``.

Length (about 700 lines, past the ~600 at which a module is usually two concepts): one
concept, the compiled driver, in four sections (kernel timing, scenario preparation, single
runs, batches) that share the buffer packing and the segment loop of both engines; splitting
them would export those internals between modules.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import itertools
import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.config import Scenario
from twin.control.controller import DobcCoefficients, dobc_coefficients
from twin.control.gains import Gains
from twin.control.integrity import load_checked_gains
from twin.control.reference import REF_WIDTH, SampledReference, ramp_reference
from twin.errors import ConfigError, SimulationError
from twin.plant.model import Plant, make_plant
from twin.sim.trajectory import (
    Trajectory,
    columns_from_array,
    divergence_error,
    realize_disturbance,
    realize_reference,
    with_disturbance_channel,
    with_reference_info,
)

__all__ = [
    "COMPILED_ENGINES",
    "PathChoice",
    "choose_path",
    "jit_seconds",
    "mujoco_engine",
    "numba_available",
    "prepare_reference_batch",
    "prepare_scenario",
    "run",
    "simulate_batch",
    "warm_up",
]

#: Engines with a compiled path.
COMPILED_ENGINES = ("reference", "mujoco")
#: Progress and chunk callbacks are served between segments of about this fraction of a run.
_SEGMENT_FRACTION = 0.01
#: ``fast=None`` compiles only runs of at least this many physics steps: below it the Python
#: loop (~10 µs a step) finishes before numba is imported and the cached kernels are loaded
#: (~0.5 s measured; a first, uncached compile takes ~8 s).
AUTO_MIN_STEPS = 50_000
#: Memory a batch group may take for σ2 and the records (groups run one after another). [B]
_GROUP_BYTES = 256 * 2**20

#: Seconds this process spent importing numba and compiling (or loading from numba's cache)
#: each kernel, by kernel name (``reference``, ``mujoco``).
_JIT_SECONDS: dict[str, float] = {}


def numba_available() -> bool:
    """Whether numba (the optional extra ``fast``) can be imported."""
    return importlib.util.find_spec("numba") is not None


def jit_seconds() -> dict[str, float]:
    """Compile (or cache-load) time of each kernel used so far in this process. [s]"""
    return dict(_JIT_SECONDS)


@dataclass(frozen=True, slots=True)
class PathChoice:
    """Which loop runs a scenario: ``compiled`` or not, and why."""

    compiled: bool
    reason: str


def _unsupported(scenario: Scenario, engine, controller, n_eps: int | None) -> str | None:
    if not numba_available():
        return "numba is not installed (optional extra: pip install 'twin[fast]')"
    from twin.control.controller import DobcController

    if controller is not None and type(controller) is not DobcController:
        return (f"controller {getattr(controller, 'name', type(controller).__name__)!r} is not "
                "a DobcController (the DOBC, k-only, lqr); only those are compiled")
    if engine is None:
        name = scenario.simulation.engine
        if name not in COMPILED_ENGINES:
            return (f"engine {name} has no compiled path (only {', '.join(COMPILED_ENGINES)})")
        return None
    from twin.plant.engines.reference import ReferenceEngine

    # exact types: a subclass may override step() or state(), which the kernels do not call
    if type(engine) is ReferenceEngine:
        return None
    if type(engine).__name__ == "MujocoEngine" and type(engine).__module__ == \
            "twin.plant.engines.mujoco":
        if getattr(engine, "electrical", "q") != "q":
            return "the MuJoCo engine's dq electrical model has no compiled path"
        from twin.sim.kernels import buffer_size

        need = buffer_size(n_eps if n_eps is not None else 2)
        if engine.model.nuserdata < need:
            return (f"a caller-built mujoco engine needs nuserdata >= {need} for the compiled "
                    "path (build it with twin.sim.fast.mujoco_engine)")
        return None
    return f"engine {getattr(engine, 'name', type(engine).__name__)} has no compiled path"


def choose_path(scenario: Scenario, *, engine=None, controller=None, fast: bool | None = None,
                n_eps: int | None = None) -> PathChoice:
    """Decide between the compiled and the Python loop (see :func:`twin.sim.simulate.simulate`).

    Raises
    ------
    ConfigError
        ``fast=True`` and the compiled path cannot run this case.
    """
    if fast is False:
        return PathChoice(False, "the Python path was requested (fast=False)")
    if controller is not None:
        n_eps = controller.n_eps
    why = _unsupported(scenario, engine, controller, n_eps)
    if why is not None:
        if fast:
            raise ConfigError(f"the compiled path (--fast) must be able to run this case; {why}")
        return PathChoice(False, why)
    n_steps = scenario.simulation.n_steps
    if fast is None and n_steps < AUTO_MIN_STEPS:
        return PathChoice(False, f"a short run ({n_steps} < {AUTO_MIN_STEPS} steps) finishes "
                                 "sooner in Python than the compiled kernels load; --fast "
                                 "forces them")
    return PathChoice(True, "numba is installed, the controller is a DobcController and the "
                            "engine has a compiled path")


def mujoco_engine(plant: Plant, dt: float, n_eps: int = 2, **options):
    """A :class:`twin.plant.engines.mujoco.MujocoEngine` with room for the compiled path's state.

    ``options`` as for the engine (``integrator``, ``current_sample``); ``n_eps`` is the
    observer order of the gains it will run with.
    """
    from twin.plant.engines.mujoco import MujocoEngine
    from twin.sim.kernels import buffer_size

    return MujocoEngine(plant, dt, nuserdata=buffer_size(n_eps), **options)


# ----------------------------------------------------------------------------------------
# kernels, timed
# ----------------------------------------------------------------------------------------
#: _JIT_SECONDS keys of the reference kernel without and with sensors.
_REFERENCE_JIT_KEYS = {False: "reference", True: "reference, sensors on"}


def _reference_kernel(bufs: np.ndarray | None = None):
    """The reference kernel, with the variants that the runs in ``bufs`` need compiled (or
    loaded) now and timed (all of them when ``bufs`` is None)."""
    from twin.sim import kernels

    needed = (False, True) if bufs is None else \
        sorted(set((bufs[:, kernels.H_SENSORS] != 0.0).tolist()))
    for on in needed:
        key = _REFERENCE_JIT_KEYS[on]
        if key not in _JIT_SECONDS:
            start = time.perf_counter()
            # for the argument types of every real call (a finished run: nothing runs)
            dummy = np.zeros((1, kernels.buffer_size(2)))
            dummy[0, kernels.H_STATUS] = kernels.STATUS_DONE
            kernels.reference_kernel_for(on)(dummy, np.zeros((1, 1)),
                                             np.zeros((1, 1, REF_WIDTH)), np.zeros((1, 1, 1)),
                                             0)
            _JIT_SECONDS[key] = time.perf_counter() - start
    return kernels.reference_kernel()


def _control_callback(layout):
    start = time.perf_counter()
    from twin.sim import kernels

    cb = kernels.control_callback(layout)
    _JIT_SECONDS.setdefault("mujoco", time.perf_counter() - start)
    return cb


def warm_up(engines: Sequence[str] = COMPILED_ENGINES) -> dict[str, float]:
    """Compile (or load from numba's cache) the kernels of ``engines``; seconds per kernel."""
    if not numba_available():
        raise ConfigError("twin.sim.fast.warm_up must have numba installed (pip install "
                          "'twin[fast]'); it is not")
    if "reference" in engines:
        _reference_kernel()
    if "mujoco" in engines:
        from twin.config import PlantParams
        from twin.plant.engines import native

        eng = mujoco_engine(make_plant(PlantParams()), 1e-4)
        _control_callback(native.native_layout(eng.model, eng.data))
    return jit_seconds()


# ----------------------------------------------------------------------------------------
# one scenario, prepared
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class PreparedScenario:
    """A scenario ready for the compiled path (see :func:`prepare_scenario`)."""

    scenario: Scenario
    plant: Plant
    gains: Gains | None
    dist: Any  # twin.plant.disturbance.DisturbanceTrace
    co: DobcCoefficients
    n: int
    label: str
    z0: float
    rtab: np.ndarray  # the reference table (n_rows × REF_WIDTH), twin.control.reference

    @property
    def n_steps(self) -> int:
        return self.scenario.simulation.n_steps

    @property
    def rec_cap(self) -> int:
        return self.n_steps // self.scenario.simulation.record_steps + 1


def _run_table(ref: SampledReference, sim) -> np.ndarray:
    """The rows of ``ref`` a run of ``sim`` can read (the kernels hold the last row after).

    A ramp or plan is sampled to its own end, which may lie far beyond a short run's: a
    0.02 s run of a 23 s ramp would carry 230,001 rows (16 MB), and a batch of a thousand
    such runs 16 GB. Sample j of a run reads row min(j, rows - 1), and j never exceeds the
    run's last control sample, so the rows after it are never read. The cut is a view of
    the reference's own table (read-only, kept by the reference; the leading rows of a
    C-contiguous table are C-contiguous), not a copy: copying the rows of a 10 s run was 5 %
    of a campaign's time.
    """
    rows = math.ceil(sim.duration / sim.control_period) + 2
    table = ref.table()
    return table if ref.n_samples <= rows else table[:rows]


def prepare_scenario(scenario: Scenario, *, plant: Plant | None = None,
                     gains: Gains | None = None, disturbance=None,
                     controller=None, reference: SampledReference | None = None
                     ) -> PreparedScenario:
    """Everything a compiled run of ``scenario`` needs: plant, gains, σ2, reference, coefficients.

    ``controller`` may be a :class:`twin.control.controller.DobcController` (its coefficients and
    reference are used); otherwise the DOBC of ``gains`` (default: the scenario's).
    ``reference`` (default: the scenario's, :func:`twin.sim.trajectory.realize_reference`) is
    what that DOBC tracks.
    """
    sim = scenario.simulation
    plant = make_plant(scenario.plant) if plant is None else plant
    dist = realize_disturbance(scenario) if disturbance is None else disturbance
    if controller is not None:  # a DobcController: its coefficients, as the Python loop
        ref = controller.reference_samples
        if ref is None:  # the controller's own step or ramp, from the first sample's angle
            ref = ramp_reference(sim.x0[0], controller.co.y_d, controller.co.ramp_rate,
                                 controller.co.T, sim.n_steps // sim.control_steps + 1)
        return PreparedScenario(scenario=scenario, plant=plant, gains=gains, dist=dist,
                                co=controller.co, n=controller.n_eps, label=controller.name,
                                z0=controller.z0, rtab=_run_table(ref, sim))
    if gains is None:
        gains = load_checked_gains(scenario.controller.gains,
                                   disturbance=scenario.disturbance.name, plant=scenario.plant)
    c = scenario.controller
    co = dobc_coefficients(plant, gains, c.observer, scenario.reference, sim.control_period,
                           anti_windup=c.anti_windup, tracking_time=c.tracking_time)
    if reference is None:
        reference = realize_reference(scenario, plant)
    return PreparedScenario(scenario=scenario, plant=plant, gains=gains, dist=dist, co=co,
                            n=gains.design_model.order, label=f"dobc:{gains.name}", z0=0.0,
                            rtab=_run_table(reference, sim))


@dataclass(frozen=True, slots=True, eq=False)
class SensorArrays:
    """What a compiled run with sensors on owns besides its buffer (see
    :func:`twin.sim.kernels.pack_sensors`): the sensor block, the current noise (one per
    control sample) [A] and the measured records (rec_cap × 5)."""

    block: np.ndarray
    noise: np.ndarray
    measured: np.ndarray


def _pack(buf: np.ndarray, s: PreparedScenario) -> SensorArrays | None:
    """Pack the loop header and the DOBC; with sensors on also the sensors (their arrays
    are returned: the caller keeps them alive while the run uses their addresses)."""
    from twin.plant.sensors import draw_current_noise, measure_coefficients, noise_generator
    from twin.sim import kernels

    sim = s.scenario.simulation
    kernels.pack_common(buf, co=s.co, n=s.n, n_steps=sim.n_steps, dt=sim.dt,
                        control_steps=sim.control_steps, record_steps=sim.record_steps,
                        limit=float(s.plant.voltage_limit), bound=sim.divergence_limit,
                        rec_cap=s.rec_cap, x0=sim.x0, z0=s.z0, ref_rows=s.rtab.shape[0])
    torque = s.dist.torque  # on a torque channel: C-contiguous, kept alive by the trace
    kernels.pack_disturbance(buf, channel=s.dist.channel,
                             torque_addr=0 if torque is None else torque.ctypes.data,
                             payload_step=s.dist.payload_step if s.dist.payload is not None
                             else -1)
    p = s.scenario.sensors
    if not p.enabled:
        return None
    mco = measure_coefficients(p, sim.control_period)
    # the same numbers as the Python loop's SensorModel (twin.sim.simulate)
    noise = draw_current_noise(p, sim.n_steps // sim.control_steps + 1,
                               noise_generator(sim.seed))
    arrays = SensorArrays(block=np.zeros(kernels.sensor_block_size(mco.latency)),
                          noise=np.ascontiguousarray(noise, dtype=float),
                          measured=np.zeros((s.rec_cap, 5)))
    kernels.pack_sensors(buf, coefficients=mco, block=arrays.block, noise=arrays.noise,
                         measured=arrays.measured)
    return arrays


def _pack_reference(buf: np.ndarray, s: PreparedScenario, plant: Plant, dt: float) -> None:
    """The reference engine's constants (nominal and, with a payload, after the pickup)."""
    from twin.plant.engines.reference import reference_step_coefficients, rotor_gamma
    from twin.sim import kernels

    payload = gamma_payload = None
    if s.dist.payload is not None:
        loaded = make_plant(s.dist.payload)
        payload = reference_step_coefficients(loaded, dt)
        gamma_payload = rotor_gamma(loaded, dt)
    kernels.pack_reference(buf, reference_step_coefficients(plant, dt), rotor_gamma(plant, dt),
                           payload, gamma_payload)


def _trajectory(s: PreparedScenario, rows: np.ndarray, engine: str, wall: float, extras: dict,
                start: int = 0, sensors: SensorArrays | None = None) -> Trajectory:
    """Rows ``start:`` as a Trajectory (with the measured records when sensors were on)."""
    n = s.n
    cols = columns_from_array(rows[start:, :12 + n + n * n], s.dist.eps,
                              s.scenario.simulation.record_steps, s.scenario, n, start)
    measured = None if sensors is None else \
        sensors.measured[start:rows.shape[0]].copy()
    return Trajectory(**cols, scenario=s.scenario, gains=s.gains, engine=engine,
                      controller=s.label, wall_time=wall, extras=dict(extras),
                      measured=measured)


def _chunks(s: PreparedScenario, rows: np.ndarray, count: int, sent: int, chunk_size: int,
            on_chunk, final: bool) -> int:
    """Send the rows recorded since ``sent`` in chunks of ``chunk_size`` (as the Python loop)."""
    n = s.n
    while count - sent >= chunk_size or (final and count > sent):
        end = min(count, sent + chunk_size)
        on_chunk(columns_from_array(rows[sent:end, :12 + n + n * n], s.dist.eps,
                                    s.scenario.simulation.record_steps, s.scenario, n, sent))
        sent = end
    return sent


def _segment(n_total: int, served: bool) -> int:
    return max(1, math.ceil(n_total * _SEGMENT_FRACTION)) if served else n_total


# ----------------------------------------------------------------------------------------
# single runs
# ----------------------------------------------------------------------------------------
def run(scenario: Scenario, *, plant: Plant | None = None, gains: Gains | None = None,
        disturbance=None, engine=None, controller=None,
        progress: Callable[[float], None] | None = None, on_chunk=None, chunk_size: int = 2000,
        reason: str = "", reference: SampledReference | None = None) -> Trajectory:
    """One scenario on the compiled path (called by :func:`twin.sim.simulate.simulate`).

    Arguments as for :func:`twin.sim.simulate.simulate`; ``plant``, ``gains``,
    ``disturbance`` and ``reference`` may be given precomputed. ``engine`` is None (built
    from the scenario), a ReferenceEngine (its plant and dt are used) or a MuJoCo engine from
    :func:`mujoco_engine`; ``controller`` None (the DOBC of ``gains``) or a
    :class:`twin.control.controller.DobcController`.
    """
    from twin.plant.engines.reference import ReferenceEngine

    s = prepare_scenario(scenario, plant=plant, gains=gains, disturbance=disturbance,
                         controller=controller, reference=reference)
    extras = {"path": "compiled", "path_reason": reason}
    if type(engine) is ReferenceEngine or (engine is None
                                           and scenario.simulation.engine == "reference"):
        dt = scenario.simulation.dt if engine is None else engine.dt
        p = s.plant if engine is None else engine.plant
        return _run_reference(s, p, dt, progress, on_chunk, chunk_size, extras)
    return _run_mujoco(s, engine, progress, on_chunk, chunk_size, extras)


def _run_reference(s: PreparedScenario, plant: Plant, dt: float, progress, on_chunk, chunk_size,
                   extras) -> Trajectory:
    from twin.sim import kernels

    bufs = np.zeros((1, kernels.buffer_size(s.n)))
    sensors = _pack(bufs[0], s)
    _pack_reference(bufs[0], s, plant, dt)
    kernel = _reference_kernel(bufs)
    extras["jit_s"] = _JIT_SECONDS[_REFERENCE_JIT_KEYS[sensors is not None]]
    sigs = np.ascontiguousarray(s.dist.sigma, dtype=float).reshape(1, -1)
    rtabs = np.ascontiguousarray(s.rtab).reshape(1, *s.rtab.shape)
    recs = np.zeros((1, s.rec_cap, kernels.row_length(s.n)))
    total = s.n_steps + 1
    seg = _segment(total, progress is not None or on_chunk is not None)
    sent = 0
    start = time.perf_counter()
    k = 0
    while k < total and bufs[0, kernels.H_STATUS] == kernels.STATUS_RUNNING:
        k = min(total, k + seg)
        kernel(bufs, sigs, rtabs, recs, k)
        if on_chunk is not None:
            sent = _chunks(s, recs[0], int(bufs[0, kernels.H_REC_COUNT]), sent, chunk_size,
                           on_chunk, final=False)
        if progress is not None:
            progress(min(1.0, int(bufs[0, kernels.H_K]) / s.n_steps))
    wall = time.perf_counter() - start
    count = int(bufs[0, kernels.H_REC_COUNT])
    if bufs[0, kernels.H_STATUS] == kernels.STATUS_DIVERGED:
        partial = _trajectory(s, recs[0, :count], "reference", wall, extras, sensors=sensors)
        raise divergence_error(int(bufs[0, kernels.H_K]), dt, s.scenario.simulation
                               .divergence_limit, bufs[0, kernels.H_X:kernels.H_X + 5].tolist(),
                               partial)
    if on_chunk is not None:
        _chunks(s, recs[0], count, sent, chunk_size, on_chunk, final=True)
    if progress is not None:
        progress(1.0)
    return _trajectory(s, recs[0, :count], "reference", wall, extras, sensors=sensors)


def _run_mujoco(s: PreparedScenario, engine, progress, on_chunk, chunk_size, extras) -> Trajectory:
    from twin.plant.engines import native
    from twin.sim import kernels

    sim = s.scenario.simulation
    own = engine is None
    if own:
        engine = mujoco_engine(s.plant, sim.dt, s.n)
    try:
        engine.reset(sim.x0)
        layout = native.native_layout(engine.model, engine.data)
        cb = _control_callback(layout)
        extras["jit_s"] = _JIT_SECONDS["mujoco"]
        sig = np.ascontiguousarray(s.dist.sigma, dtype=float)
        rec = np.zeros((s.rec_cap, kernels.row_length(s.n)))
        out = np.zeros(kernels.OUT_SIZE)
        ud = engine.data.userdata
        ud[:] = 0.0
        sensors = _pack_mujoco(ud, s, engine, sig, rec, out)
        total = s.n_steps + 1  # the last step only serves the tick at k = n_steps
        seg = _segment(total, progress is not None or on_chunk is not None)
        sent = 0
        done = 0
        start = time.perf_counter()
        with native.control_callback(cb.ctypes):
            ud[kernels.H_CALLS] = 0.0
            ud[kernels.H_ARMED] = 1.0
            try:
                k_payload = s.dist.payload_step if s.dist.payload is not None else -1
                while done < total and out[kernels.OUT_STATUS] == kernels.STATUS_RUNNING:
                    nstep = min(seg, total - done)
                    if done < k_payload:  # a segment ends where the payload is picked up
                        nstep = min(nstep, k_payload - done)
                    elif done == k_payload:
                        engine.change_plant(s.dist.payload)  # before step k_p, as the loop
                    native.step(engine, nstep)
                    done += nstep
                    if out[kernels.OUT_STATUS] == kernels.STATUS_DIVERGED:
                        break
                    engine.check_warnings()  # PhysicsError, as the Python engine's state()
                    if on_chunk is not None:
                        sent = _chunks(s, rec, int(out[kernels.OUT_REC_COUNT]), sent,
                                       chunk_size, on_chunk, final=False)
                    if progress is not None:
                        progress(min(1.0, done / s.n_steps))
            finally:
                engine.data.userdata[kernels.H_ARMED] = 0.0
        wall = time.perf_counter() - start
        status = out[kernels.OUT_STATUS]
        count = int(out[kernels.OUT_REC_COUNT])
        if status == kernels.STATUS_DIVERGED:
            # a MuJoCo warning before the divergence is the first failure, as on the Python
            # path (PhysicsError; twin.sim.simulate replays the run for its exact time)
            engine.check_warnings()
            partial = _trajectory(s, rec[:count], "mujoco", wall, extras, sensors=sensors)
            raise divergence_error(int(out[kernels.OUT_K]), sim.dt, sim.divergence_limit,
                                   out[kernels.OUT_X:kernels.OUT_X + 5].tolist(), partial)
        _check_finished(status, out, sim.dt)
        if on_chunk is not None:
            _chunks(s, rec, count, sent, chunk_size, on_chunk, final=True)
        if progress is not None:
            progress(1.0)
        return _trajectory(s, rec[:count], "mujoco", wall, extras, sensors=sensors)
    finally:
        if own:
            engine.close()


def _pack_mujoco(ud: np.ndarray, s: PreparedScenario, engine, sig: np.ndarray, rec: np.ndarray,
                 out: np.ndarray) -> SensorArrays | None:
    from twin.sim import kernels

    sensors = _pack(ud, s)
    m = engine.model
    kernels.pack_mujoco(ud, pmsm_state=engine.pmsm_state, pmsm=engine.pmsm,
                        readout=engine.readout, actuator=engine.actuator_index, nq=m.nq,
                        nv=m.nv, nu=m.nu, calls_per_step=4 if engine.integrator == "rk4" else 1,
                        sig_addr=sig.ctypes.data, rec_addr=rec.ctypes.data,
                        out_addr=out.ctypes.data, rtab_addr=s.rtab.ctypes.data)
    return sensors


def _check_finished(status: float, out: np.ndarray, dt: float) -> None:
    from twin.sim import kernels

    if status == kernels.STATUS_DONE:
        return
    if status == kernels.STATUS_GUARD:
        raise SimulationError(
            f"the compiled MuJoCo callback saw t = {out[kernels.OUT_TIME]:.9g} s at step "
            f"{int(out[kernels.OUT_K])}, expected k·dt = {out[kernels.OUT_K] * dt:.9g} s: its "
            "once-per-step guard must match MuJoCo's callback calls and did not")
    raise SimulationError("the compiled MuJoCo run must finish; it stopped at step "
                          f"{int(out[kernels.OUT_K])} without a warning or a divergence")


# ----------------------------------------------------------------------------------------
# batches
# ----------------------------------------------------------------------------------------
@dataclass(eq=False)
class ReferenceBatch:
    """Packed scenarios ready for the reference kernel (see :func:`prepare_reference_batch`).

    Attributes
    ----------
    setups
        The prepared scenarios.
    bufs : (N, S)
        Run buffers (:mod:`twin.sim.kernels`); :meth:`run` advances a copy.
    sigs : (N, n_steps_max + 1)
        σ2 on each scenario's physics grid. [V]
    rtabs : (N, 1, REF_WIDTH)
        A placeholder of the kernel's signature: scenario i reads its own table,
        ``tables[i]``, at the address in ``bufs[i, H_RTAB_ADDR]``, so a batch copies no
        reference rows (a planned 60 s move is 43 MB a run).
    tables
        Each scenario's reference table (``rows_i`` × REF_WIDTH, C-contiguous;
        :mod:`twin.control.reference`); held here so the addresses stay valid.
    recs : (N, rec_cap_max, row_length_max)
        Record rows, filled by :meth:`run`.
    sensors
        Per scenario, its :class:`SensorArrays` (sensors on) or None; their addresses are in
        ``bufs``, so :meth:`run` resets and reuses them (one run at a time per batch).
    """

    setups: list
    bufs: np.ndarray
    sigs: np.ndarray
    rtabs: np.ndarray
    recs: np.ndarray
    sensors: list = dataclasses.field(default_factory=list)
    tables: list = dataclasses.field(default_factory=list)

    def stacked_tables(self) -> np.ndarray:
        """The tables as one (N, rows_max, REF_WIDTH) array, each padded with zeros (a copy;
        for kernels that index the tables directly, e.g. scripts/bench_soa_kernel.py)."""
        out = np.zeros((len(self.tables), max(t.shape[0] for t in self.tables), REF_WIDTH))
        for i, t in enumerate(self.tables):
            out[i, :t.shape[0]] = t
        return out

    @property
    def scenario_steps(self) -> int:
        """Physics steps summed over the scenarios (each runs n_steps + 1 ticks)."""
        return sum(s.n_steps + 1 for s in self.setups)

    def run(self, threads: int = 1, progress=None) -> tuple[np.ndarray, float]:
        """Run every scenario from the start; returns (final buffers, wall time [s])."""
        from twin.sim import kernels

        kernel = _reference_kernel(self.bufs)
        bufs = self.bufs.copy()
        for a in self.sensors:
            if a is not None:  # the sensors start from zero state, as packed
                a.block[kernels.SB_STATE:] = 0.0
                a.measured[:] = 0.0
        total = max(s.n_steps for s in self.setups) + 1
        seg = _segment(total, progress is not None)
        n = len(self.setups)
        threads = max(1, min(int(threads), n))
        edges = np.linspace(0, n, threads + 1).astype(int)
        pool = ThreadPoolExecutor(threads) if threads > 1 else None
        start = time.perf_counter()
        try:
            k = 0
            while k < total:
                k = min(total, k + seg)
                if pool is None:
                    kernel(bufs, self.sigs, self.rtabs, self.recs, k)
                else:
                    jobs = [pool.submit(kernel, bufs[a:b], self.sigs[a:b], self.rtabs[a:b],
                                        self.recs[a:b], k)
                            for a, b in itertools.pairwise(edges) if b > a]
                    for j in jobs:
                        j.result()
                if progress is not None:
                    progress(k / total)
                if not np.any(bufs[:, kernels.H_STATUS] == kernels.STATUS_RUNNING):
                    break
        finally:
            if pool is not None:
                pool.shutdown()
        return bufs, time.perf_counter() - start


def prepare_reference_batch(setups: Sequence[PreparedScenario]) -> ReferenceBatch:
    """Pack prepared scenarios for the reference kernel (σ2, references, records).

    τ_d of a torque channel stays in each setup's trace (its address is in the buffer), so
    the setups must outlive the batch's runs (:class:`ReferenceBatch` holds them).
    """
    from twin.sim import kernels

    n_max = max(s.n for s in setups)
    bufs = np.zeros((len(setups), kernels.buffer_size(n_max)))
    sigs = np.zeros((len(setups), max(s.n_steps for s in setups) + 1))
    rtabs = np.zeros((len(setups), 1, REF_WIDTH))
    recs = np.zeros((len(setups), max(s.rec_cap for s in setups), kernels.row_length(n_max)))
    sensors, tables = [], []
    for i, s in enumerate(setups):
        sensors.append(_pack(bufs[i], s))
        _pack_reference(bufs[i], s, s.plant, s.scenario.simulation.dt)
        sigs[i, :s.n_steps + 1] = s.dist.sigma
        tables.append(np.ascontiguousarray(s.rtab, dtype=float))
        kernels.pack_table_address(bufs[i], tables[-1])
    return ReferenceBatch(setups=list(setups), bufs=bufs, sigs=sigs, rtabs=rtabs, recs=recs,
                          sensors=sensors, tables=tables)


def _reference_results(batch: ReferenceBatch, bufs: np.ndarray, wall: float) -> list:
    from twin.sim import kernels

    out = []
    extras = {"path": "compiled", "path_reason": "simulate_batch", "batch_size":
              len(batch.setups), "batch_wall_s": wall}
    for i, s in enumerate(batch.setups):
        count = int(bufs[i, kernels.H_REC_COUNT])
        # a view where it is contiguous: the batch is this call's own and is not run again
        # (copying every run's records was 3 % of a campaign's time)
        rows = np.ascontiguousarray(batch.recs[i, :count, :kernels.row_length(s.n)])
        traj = _trajectory(s, rows, "reference", wall, extras,
                           sensors=batch.sensors[i] if batch.sensors else None)
        if bufs[i, kernels.H_STATUS] == kernels.STATUS_DIVERGED:
            sim = s.scenario.simulation
            out.append(divergence_error(int(bufs[i, kernels.H_K]), sim.dt, sim.divergence_limit,
                                        bufs[i, kernels.H_X:kernels.H_X + 5].tolist(), traj))
        else:
            out.append(traj)
    return out


def _mujoco_results(setups: Sequence[PreparedScenario], threads: int, progress) -> list:
    from twin.plant.engines import native
    from twin.sim import kernels

    n_max = max(s.n for s in setups)
    engines: dict[Any, Any] = {}
    per_sim = []
    for s in setups:
        if s.dist.payload is not None:
            raise ConfigError(f"simulate_batch must be given MuJoCo scenarios without a "
                              f"payload (its batch shares models); got disturbance.kind "
                              f"payload in scenario {s.scenario.name!r} (run it alone)")
        key = (s.scenario.plant, s.scenario.simulation.dt)
        if key not in engines:
            engines[key] = mujoco_engine(s.plant, s.scenario.simulation.dt, n_max)
        per_sim.append(engines[key])
    nb = native.NativeBatch([e.model for e in per_sim], threads)
    sigs, recs, outs, sensors = [], [], [], []
    for i, (s, e) in enumerate(zip(setups, per_sim, strict=True)):
        e.reset(s.scenario.simulation.x0)
        nb.load(i, e)
        sigs.append(np.ascontiguousarray(s.dist.sigma, dtype=float))
        recs.append(np.zeros((s.rec_cap, kernels.row_length(s.n))))
        outs.append(np.zeros(kernels.OUT_SIZE))
        ud = nb.userdata[i]
        ud[:] = 0.0
        sensors.append(_pack_mujoco(ud, s, e, sigs[i], recs[i], outs[i]))
    nb.start()
    first = per_sim[0]
    cb = _control_callback(native.native_layout(first.model, first.data))
    total = max(s.n_steps for s in setups) + 1
    seg = _segment(total, True)
    start = time.perf_counter()
    with native.control_callback(cb.ctypes):
        nb.userdata[:, kernels.H_CALLS] = 0.0
        nb.userdata[:, kernels.H_ARMED] = 1.0
        try:
            done = 0
            while done < total:
                nstep = min(seg, total - done)
                nb.step(nstep)
                done += nstep
                if progress is not None:
                    progress(done / total)
                if all(o[kernels.OUT_STATUS] != kernels.STATUS_RUNNING for o in outs):
                    break
        finally:
            nb.userdata[:, kernels.H_ARMED] = 0.0
    wall = time.perf_counter() - start
    extras = {"path": "compiled", "path_reason": "simulate_batch (mujoco.batch)",
              "batch_size": len(setups), "batch_wall_s": wall, "threads": nb.batch.nthread}
    results = []
    for i, s in enumerate(setups):
        o = outs[i]
        sim = s.scenario.simulation
        count = int(o[kernels.OUT_REC_COUNT])
        traj = _trajectory(s, recs[i][:count], "mujoco", wall, extras, sensors=sensors[i])
        if o[kernels.OUT_STATUS] == kernels.STATUS_DIVERGED:
            results.append(divergence_error(int(o[kernels.OUT_K]), sim.dt, sim.divergence_limit,
                                            o[kernels.OUT_X:kernels.OUT_X + 5].tolist(), traj))
            continue
        warned = nb.warnings(i)
        if warned:
            from twin.errors import PhysicsError

            results.append(PhysicsError(f"MuJoCo warned {', '.join(warned)} in batched "
                                        f"simulation {i}: an unstable simulation", time=None))
            continue
        try:
            _check_finished(o[kernels.OUT_STATUS], o, sim.dt)
        except SimulationError as e:
            results.append(e)
            continue
        results.append(traj)
    return results


def simulate_batch(scenarios: Sequence[Scenario], *, gains: Gains | Sequence[Gains] | None = None,
                   threads: int = 1, errors: str = "raise",
                   progress: Callable[[float], None] | None = None,
                   controllers: Sequence[Any] | None = None,
                   disturbances: Sequence[Any] | None = None) -> list:
    """Run many scenarios on the compiled path; results identical to single runs.

    Scenarios may differ in anything (plant parameters, disturbance, seed, initial state,
    duration, gains); each runs on its ``simulation.engine``: ``reference`` scenarios in the
    compiled loop over scenarios, ``mujoco`` scenarios in one ``mujoco.batch.Batch`` with the
    native callback. Scenarios are processed in groups that bound the memory of σ2 and records.

    Parameters
    ----------
    scenarios
        What to run.
    gains
        None (each scenario's own), one Gains for all, or one per scenario.
    threads
        Threads (the kernels release the GIL; MuJoCo batches use their own pool).
    errors
        ``"raise"``: raise the first scenario's SimulationError after all have run;
        ``"return"``: put the SimulationError (with its partial ``.trajectory``) in its place.
    progress
        Called with the completed fraction of each group.
    controllers
        None, or one :class:`twin.control.controller.DobcController` (or None: the DOBC of the
        scenario's gains) per scenario — e.g. a controller designed for a nominal plant run
        on a perturbed one, as :func:`twin.sim.simulate.simulate` takes it.
    disturbances
        None, or one realised σ2 (:func:`twin.sim.trajectory.realize_disturbance` of the
        scenario, or None) per scenario, e.g. one realisation shared by many runs.

    Returns
    -------
    list of Trajectory (or SimulationError with ``errors="return"``), in input order. The
    reference engine's trajectories of one batch view one record array (no copy per run),
    so keeping one of them keeps the records of the whole batch.
    """
    if errors not in ("raise", "return"):
        raise ConfigError(f"errors must be 'raise' or 'return'; got {errors!r}")
    if not numba_available():
        raise ConfigError("simulate_batch must have numba installed (pip install "
                          "'twin[fast]'); it is not")
    scenarios = list(scenarios)
    if isinstance(gains, Gains) or gains is None:
        gains_list = [gains] * len(scenarios)
    else:
        gains_list = list(gains)
        if len(gains_list) != len(scenarios):
            raise ConfigError(f"gains must be one Gains or one per scenario; got "
                              f"{len(gains_list)} for {len(scenarios)} scenarios")
    controllers = _per_scenario("controllers", controllers, len(scenarios))
    disturbances = _per_scenario("disturbances", disturbances, len(scenarios))
    from twin.control.controller import DobcController

    for c in controllers:
        if c is not None and type(c) is not DobcController:
            raise ConfigError(f"simulate_batch must be given DobcControllers (the DOBC, k-only, "
                              f"lqr); got {getattr(c, 'name', type(c).__name__)!r}")
    for s in scenarios:
        if s.simulation.engine not in COMPILED_ENGINES:
            raise ConfigError(f"simulate_batch must be given engines among "
                              f"{', '.join(COMPILED_ENGINES)}; got {s.simulation.engine!r} "
                              f"in scenario {s.name!r}")
    results: list = [None] * len(scenarios)
    for engine in COMPILED_ENGINES:
        idx = [i for i, s in enumerate(scenarios) if s.simulation.engine == engine]
        for group in _groups(idx, scenarios):
            # as simulate(): the DOBC of the gains tracks the scenario's reference; a given
            # controller carries its own
            plants = [make_plant(scenarios[i].plant) for i in group]
            refs = [None if controllers[i] is not None else realize_reference(scenarios[i], p)
                    for i, p in zip(group, plants, strict=True)]
            setups = [prepare_scenario(scenarios[i], plant=p, gains=gains_list[i],
                                       controller=controllers[i], disturbance=disturbances[i],
                                       reference=ref)
                      for i, p, ref in zip(group, plants, refs, strict=True)]
            if engine == "reference":
                batch = prepare_reference_batch(setups)
                bufs, wall = batch.run(threads, progress)
                outs = _reference_results(batch, bufs, wall)
            else:
                outs = _mujoco_results(setups, threads, progress)
            for i, r, s, ref in zip(group, outs, setups, refs, strict=True):
                if isinstance(r, Trajectory):  # what simulate() adds to a finished run
                    r = with_reference_info(with_disturbance_channel(r, s.dist), ref,
                                            controllers[i], s.plant)
                results[i] = r
    if errors == "raise":
        for r in results:
            if isinstance(r, SimulationError):
                raise r
    return results


def _per_scenario(name: str, values: Sequence[Any] | None, n: int) -> list:
    if values is None:
        return [None] * n
    values = list(values)
    if len(values) != n:
        raise ConfigError(f"{name} must be None or one per scenario; got {len(values)} for "
                          f"{n} scenarios")
    return values


def _groups(idx: list[int], scenarios: Sequence[Scenario]) -> list[list[int]]:
    """Split ``idx`` so that each group's σ2 and records stay under the memory budget."""
    groups, cur, used = [], [], 0
    for i in idx:
        sim = scenarios[i].simulation
        # σ2, the reference table at its longest (one row per control sample) and the
        # records (n ≤ 4 assumed for the estimate: 12 + 4 + 16 columns)
        cost = (8 * (sim.n_steps + 1) + 8 * REF_WIDTH * (sim.n_steps // sim.control_steps + 1)
                + 8 * 32 * (sim.n_steps // sim.record_steps + 1))
        if cur and used + cost > _GROUP_BYTES:
            groups.append(cur)
            cur, used = [], 0
        cur.append(i)
        used += cost
    if cur:
        groups.append(cur)
    return groups
