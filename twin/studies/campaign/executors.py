"""Executing runs: the pure worker :func:`execute_run` and the executors that map it.

Source: Zhou, Lin, Yi, IEEE Access; see :mod:`twin.studies.campaign`.
:class:`LocalExecutor` (a process pool) and :class:`DaskExecutor` (a Dask cluster; dask
is optional and imported only there).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from twin.control.baselines import make_controller
from twin.control.controller import Controller
from twin.errors import ConfigError, SimulationError, TwinError
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate
from twin.studies.campaign.spec import (
    COLUMN_NAMES,
    METRICS,
    PERTURBABLE,
    STATUS_DIVERGED,
    STATUS_FAILED,
    STATUS_OK,
    STATUS_REJECTED,
    RunSpec,
)

__all__ = [
    "DaskExecutor",
    "LocalExecutor",
    "controller_for",
    "execute_run",
    "execute_task",
    "tasks",
]

#: Most runs in one task (:func:`tasks`): large enough that a task shares one σ2 realisation
#: and one compiled batch among several runs, small enough that a 60 s run's records
#: (~15 MB each) stay well under a worker's memory and the pool stays balanced.
TASK_SIZE = 8


# ----------------------------------------------------------------------------------------
# one run
# ----------------------------------------------------------------------------------------
def controller_for(run: RunSpec) -> Controller:
    """The run's controller, designed for the NOMINAL plant (:attr:`RunSpec.design`)."""
    return make_controller(run.controller, run.design, run.gains)


def _finite_or_none(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _input_columns(run: RunSpec) -> dict[str, Any]:
    d = run.design
    row: dict[str, Any] = {
        "run_id": run.run_id, "index": run.index, "campaign": run.campaign,
        "controller": run.controller, "disturbance": run.disturbance,
        "disturbance_class": run.disturbance_class, "engine": run.engine, "seed": run.seed,
        "error_set": run.error_set.label,
    }
    for p in PERTURBABLE:
        row[f"error_{p}"] = run.error_set.delta(p)
    row["error_max_abs"] = run.error_set.max_abs
    row.update({"y_d": d.reference.y_d, "x2d": d.reference.x2d,
                "duration_s": d.simulation.duration})
    return row


def execute_run(run: RunSpec, disturbance=None) -> dict[str, Any]:
    """Run one campaign run and return its result row (keys :data:`COLUMN_NAMES`).

    The controller is built by :func:`controller_for` (nominal plant) and the perturbed
    :attr:`RunSpec.simulated` scenario is simulated with it. A divergence is a row with
    ``status = "diverged"``; an invalid perturbed plant a row with ``status = "rejected"``;
    another `twin` error (e.g. an engine refusing the plant) ``status = "failed"``. Metrics
    of a run that did not finish are empty (None). Any other exception is a bug and
    propagates. ``disturbance``: σ2 already realised for the run (see :func:`execute_task`).
    """
    row = _blank_row(run)
    if run.rejection is not None:
        return row
    start = time.perf_counter()
    try:
        traj = simulate(run.simulated, gains=run.gains, controller=controller_for(run),
                        disturbance=disturbance)
    except TwinError as e:
        _fill_row(row, run, e)
    else:
        _fill_row(row, run, traj)
    row["wall_time_s"] = time.perf_counter() - start
    return row


def _blank_row(run: RunSpec) -> dict[str, Any]:
    row = {name: None for name in COLUMN_NAMES}
    row.update(_input_columns(run))
    row.update(status=STATUS_OK, diverged=False, success=False, simulated_s=0.0,
               wall_time_s=0.0)
    if run.rejection is not None:
        row.update(status=STATUS_REJECTED, error=run.rejection)
    return row


def _fill_row(row: dict[str, Any], run: RunSpec, result) -> None:
    """The outcome columns of ``row`` from a Trajectory or the TwinError of the run."""
    if isinstance(result, SimulationError):
        row.update(status=STATUS_DIVERGED, diverged=True, error=str(result),
                   simulated_s=float(result.time) if result.time is not None else None)
        return
    if isinstance(result, TwinError):
        row.update(status=STATUS_FAILED, error=f"{type(result).__name__}: {result}")
        return
    m = summarize(result)
    for name, _ in METRICS:
        row[name] = _finite_or_none(m[name])
    x2d = run.design.reference.x2d
    row["x2_ratio"] = m["max_abs_x2"] / x2d
    row["simulated_s"] = result.duration
    band = run.success_band * abs(run.design.reference.y_d)
    row["success"] = bool(m["tail_max_abs_error"] <= band and m["max_abs_x2"] <= x2d)


# ----------------------------------------------------------------------------------------
# tasks: runs that share a σ2 realisation, compiled together
# ----------------------------------------------------------------------------------------
def _realisation_key(run: RunSpec) -> tuple:
    """What σ2 of a run depends on (:func:`twin.sim.trajectory.realize_disturbance`)."""
    sim = run.design.simulation
    return (run.disturbance, repr(run.design.disturbance), sim.seed, sim.n_steps, sim.dt)


def tasks(runs: Sequence[RunSpec], size: int = TASK_SIZE, workers: int = 1
          ) -> list[tuple[RunSpec, ...]]:
    """Group ``runs`` into tasks for :func:`execute_task`.

    Runs with the same σ2 realisation (disturbance, seed, grid) and engine go together, at
    most ``size`` per task, and fewer when that is needed to give each of ``workers`` at least
    two tasks (so the pool stays busy to the end). Every run is in exactly one task; the
    order inside a task follows ``runs``.
    """
    groups: dict[tuple, list[RunSpec]] = {}
    for r in runs:
        groups.setdefault((_realisation_key(r), r.engine), []).append(r)
    per_task = max(1, min(int(size), math.ceil(len(runs) / max(1, 2 * int(workers)))))
    out: list[tuple[RunSpec, ...]] = []
    for members in groups.values():
        for i in range(0, len(members), per_task):
            out.append(tuple(members[i:i + per_task]))
    return out


def _compiled_together(run: RunSpec) -> bool:
    from twin.sim.fast import COMPILED_ENGINES, numba_available

    return (run.rejection is None and run.controller in ("dobc", "k-only", "lqr")
            and run.engine in COMPILED_ENGINES and numba_available())


def execute_task(task: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """Run the runs of one task (:func:`tasks`) and return their rows, in task order.

    σ2 is realised once for the task (every run in it has the same realisation). The DOBC,
    k-only and LQR runs on a compiled engine run together in one compiled batch
    (:func:`twin.sim.fast.simulate_batch`, results identical to single runs); PID and ADRC on
    the reference engine in the compiled baseline loop (:mod:`twin.sim.baseline_kernels`,
    identical to the Python loop); the others one by one with :func:`execute_run`. A
    batched row's ``wall_time_s`` is its share of the batch (the batch wall time divided by
    the number of runs in it).
    """
    from twin.sim.trajectory import realize_disturbance

    valid = [r for r in task if r.rejection is None]
    dist = realize_disturbance(valid[0].simulated) if valid else None
    rows: dict[int, dict[str, Any]] = {}
    batched = [i for i, r in enumerate(task) if _compiled_together(r)]
    if batched:
        from twin.sim.fast import simulate_batch

        start = time.perf_counter()
        try:
            results = simulate_batch([task[i].simulated for i in batched],
                                     gains=[task[i].gains for i in batched],
                                     controllers=[controller_for(task[i]) for i in batched],
                                     disturbances=[dist] * len(batched), errors="return")
        except TwinError as e:  # a run the batch refused as a whole: each on its own
            results = [e] * len(batched)
            batched_ok = False
        else:
            batched_ok = True
        share = (time.perf_counter() - start) / len(batched)
        for i, result in zip(batched, results, strict=True):
            if not batched_ok:
                rows[i] = execute_run(task[i], dist)
                continue
            row = _blank_row(task[i])
            _fill_row(row, task[i], result)
            row["wall_time_s"] = share
            rows[i] = row
    _baselines(task, dist, rows)
    for i, r in enumerate(task):
        if i not in rows:
            rows[i] = execute_run(r, dist if r.rejection is None else None)
    return [rows[i] for i in range(len(task))]


def _baselines(task: Sequence[RunSpec], dist, rows: dict[int, dict[str, Any]]) -> None:
    """The PID and ADRC runs of ``task`` that the compiled baseline loop reproduces."""
    if dist is None or not any(r.controller in ("pid", "adrc") for r in task):
        return
    from twin.sim.baseline_kernels import simulate_baselines, supported

    picked, controllers = [], []
    for i, r in enumerate(task):
        if i in rows or r.rejection is not None or r.controller not in ("pid", "adrc"):
            continue
        ctl = controller_for(r)
        if supported(r.simulated, ctl) is None:
            picked.append(i)
            controllers.append(ctl)
    if not picked:
        return
    start = time.perf_counter()
    results = simulate_baselines([task[i].simulated for i in picked], controllers,
                                 [dist] * len(picked), [task[i].gains for i in picked])
    share = (time.perf_counter() - start) / len(picked)
    for i, result in zip(picked, results, strict=True):
        row = _blank_row(task[i])
        _fill_row(row, task[i], result)
        row["wall_time_s"] = share
        rows[i] = row


# ----------------------------------------------------------------------------------------
# executors
# ----------------------------------------------------------------------------------------
class LocalExecutor:
    """A process pool on this machine (``spawn`` workers; every core by default).

    With one worker the runs execute in this process, one after the other (no pool).

    Parameters
    ----------
    workers
        Number of worker processes; default ``os.cpu_count()``.
    """

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = int(workers) if workers else (os.cpu_count() or 1)
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1; got {workers}")

    @property
    def label(self) -> str:
        """What ran the campaign, for the summary."""
        return f"a local pool of {self.workers} processes" if self.workers > 1 else \
            "this process"

    def imap_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """Yield ``fn(item)`` for every item as each finishes (any order)."""
        if self.workers == 1 or len(items) <= 1:
            for item in items:
                yield fn(item)
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(items)),
                                   mp_context=multiprocessing.get_context("spawn"))
        try:
            futures = [pool.submit(fn, item) for item in items]
            for f in as_completed(futures):
                yield f.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _task_key(item: Any, i: int) -> str:
    """A unique, stable name of a task: its (first) run's id."""
    if isinstance(item, tuple) and item and hasattr(item[0], "run_id"):
        return f"{item[0].run_id}+{len(item) - 1}"
    return str(getattr(item, "run_id", i))


def _distributed():
    try:
        import distributed
    except ImportError as e:
        raise ConfigError("--executor dask needs the optional dask extra "
                          "(pip install 'twin[dask]'); got: dask.distributed is not "
                          "installed") from e
    return distributed


class DaskExecutor:
    """A Dask distributed cluster: the scheduler at ``address``, or a new LocalCluster.

    The workers must be able to import this version of `twin`. A LocalCluster gets
    ``workers`` single-threaded worker processes (the runs are pure Python, so threads would
    share one GIL) and no dashboard.

    Parameters
    ----------
    address
        Scheduler address (``tcp://host:8786``); None starts a LocalCluster.
    workers
        Worker processes of the LocalCluster; default ``os.cpu_count()``.
    """

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None):
        self.address = address
        self.workers = int(workers) if workers else (os.cpu_count() or 1)
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1; got {workers}")
        _distributed()  # fail early, with one line, when the extra is missing

    @property
    def label(self) -> str:
        """What ran the campaign, for the summary."""
        if self.address is not None:
            return f"the Dask cluster at {self.address}"
        return f"a Dask LocalCluster of {self.workers} workers"

    def imap_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """Yield ``fn(item)`` for every item as each finishes (any order)."""
        if not items:
            return
        distributed = _distributed()
        with contextlib.ExitStack() as stack:
            if self.address is None:
                cluster = stack.enter_context(distributed.LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    dashboard_address=None))
                client = stack.enter_context(distributed.Client(cluster))
            else:
                try:
                    client = stack.enter_context(distributed.Client(self.address))
                except OSError as e:
                    raise ConfigError(f"--address must be a reachable Dask scheduler; got "
                                      f"{self.address!r} ({e})") from e
            keys = [f"twin-run-{_task_key(item, i)}" for i, item in enumerate(items)]
            futures = client.map(fn, list(items), key=keys, pure=False)
            try:
                for f in distributed.as_completed(futures):
                    yield f.result()
            finally:
                client.cancel(futures)
