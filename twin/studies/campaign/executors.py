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
]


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
        "disturbance_class": run.disturbance_class, "disturbance_channel": run.channel,
        "reference": run.reference, "reference_kind": run.reference_kind,
        "engine": run.engine, "seed": run.seed,
        "error_set": run.error_set.label,
    }
    for p in PERTURBABLE:
        row[f"error_{p}"] = run.error_set.delta(p)
    row["error_max_abs"] = run.error_set.max_abs
    row.update({"y_d": d.reference.y_d, "x2d": d.reference.x2d,
                "duration_s": d.simulation.duration})
    return row


def execute_run(run: RunSpec) -> dict[str, Any]:
    """Run one campaign run and return its result row (keys :data:`COLUMN_NAMES`).

    The controller is built by :func:`controller_for` (nominal plant) and the perturbed
    :attr:`RunSpec.simulated` scenario is simulated with it. A divergence is a row with
    ``status = "diverged"``; an invalid perturbed plant a row with ``status = "rejected"``;
    another `twin` error (e.g. an engine refusing the plant) ``status = "failed"``. Metrics
    of a run that did not finish are empty (None). Any other exception is a bug and
    propagates.
    """
    row = {name: None for name in COLUMN_NAMES}
    row.update(_input_columns(run))
    row.update(status=STATUS_OK, diverged=False, success=False, simulated_s=0.0,
               wall_time_s=0.0)
    if run.rejection is not None:
        row.update(status=STATUS_REJECTED, error=run.rejection)
        return row
    start = time.perf_counter()
    try:
        traj = simulate(run.simulated, gains=run.gains, controller=controller_for(run))
    except SimulationError as e:
        row.update(status=STATUS_DIVERGED, diverged=True, error=str(e),
                   simulated_s=float(e.time) if e.time is not None else None)
    except TwinError as e:
        row.update(status=STATUS_FAILED, error=f"{type(e).__name__}: {e}")
    else:
        m = summarize(traj)
        for name, _ in METRICS:
            row[name] = _finite_or_none(m.get(name))
        x2d = run.design.reference.x2d
        row["x2_ratio"] = m["max_abs_x2"] / x2d
        row["simulated_s"] = traj.duration
        band = run.success_band * abs(run.design.reference.y_d)
        # a moving reference (sine, trajectory, steps) is judged by the error to r; a step or
        # a ramp (at y_d over the tail) by the error to y_d, as before
        tail = m["tail_max_abs_error"] if run.reference_kind in ("step", "ramp") else \
            m["tail_max_abs_tracking_error"]
        row["success"] = bool(tail <= band and m["max_abs_x2"] <= x2d)
    row["wall_time_s"] = time.perf_counter() - start
    return row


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
            keys = [f"twin-run-{getattr(item, 'run_id', i)}" for i, item in enumerate(items)]
            futures = client.map(fn, list(items), key=keys, pure=False)
            try:
                for f in distributed.as_completed(futures):
                    yield f.result()
            finally:
                client.cancel(futures)
