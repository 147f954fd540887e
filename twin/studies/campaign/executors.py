"""Executing runs: the pure worker :func:`execute_run` and the executors that map it.

Source: Zhou, Lin, Yi, IEEE Access; see :mod:`twin.studies.campaign`.
:class:`LocalExecutor` (a process pool) and :class:`DaskExecutor` (a Dask cluster; dask
is optional and imported only there).
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.control.baselines import make_controller
from twin.control.controller import Controller
from twin.errors import ConfigError, SimulationError, TwinError
from twin.io.sidecar import sigint_blocked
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
    "import_for_runs",
    "one_thread_numerics",
    "tasks",
    "tls_security",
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


#: Reference kinds that end at rest at y_d: a run's success is its tail error to y_d.
TO_TARGET_KINDS = ("step", "ramp", "planned")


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
        row[name] = _finite_or_none(m.get(name))
    x2d = run.design.reference.x2d
    row["x2_ratio"] = m["max_abs_x2"] / x2d
    row["simulated_s"] = result.duration
    band = run.success_band * abs(run.design.reference.y_d)
    # a moving reference (sine, trajectory, steps) is judged by the error to r; a move to
    # y_d (step, ramp, planned: r = y_d over the tail of a run that lasts past the move) by
    # the error to y_d, so that a run cut before its move ends is no success
    tail = m["tail_max_abs_error"] if run.reference_kind in TO_TARGET_KINDS else \
        m["tail_max_abs_tracking_error"]
    row["success"] = bool(tail <= band and m["max_abs_x2"] <= x2d)


# ----------------------------------------------------------------------------------------
# tasks: runs that share a σ2 realisation, compiled together
# ----------------------------------------------------------------------------------------
def _realisation_key(run: RunSpec) -> tuple:
    """What σ2 of a run depends on (:func:`twin.sim.trajectory.realize_disturbance`)."""
    sim = run.design.simulation
    # a payload's trace carries the loaded plant (the simulated one): not shared across plants
    plant = repr(run.plant) if getattr(run.design.disturbance, "kind", None) == "payload" \
        else None
    return (run.disturbance, repr(run.design.disturbance), sim.seed, sim.n_steps, sim.dt,
            plant)


class _Realisations:
    """The last few σ2 realisations this process made, by :func:`_realisation_key`.

    A group of runs sharing one realisation is split into tasks of at most :data:`TASK_SIZE`
    (memory, balance); consecutive tasks of a group in the same process take the realisation
    made for the first instead of solving the exogenous system (5) again (a 60 s AH, ITW or
    WN realisation is ~1 s of solve_ivp, a third of the robustness campaign's time). The
    realisation is a pure function of the key, so a hit is the same value a new one would be.
    Bounded: at most :attr:`size` entries (a 60 s σ2 is 4.8 MB).

    In a pool worker, :attr:`shared` is the pool's folder of realisations
    (:class:`_SharedRealisations`): a realisation another worker made is read from it, so
    each is made once per pool, not once per worker.
    """

    def __init__(self, size: int = 2):
        self.size = size
        self._items: dict[tuple, Any] = {}
        self.shared: _SharedRealisations | None = None

    def get(self, run: RunSpec):
        from twin.sim.trajectory import realize_disturbance

        key = (_realisation_key(run), run.engine)
        if key in self._items:
            self._items[key] = self._items.pop(key)  # most recent last
            return self._items[key]
        if self.shared is not None and _shareable(run):
            dist = self.shared.get(key, lambda: realize_disturbance(run.simulated))
        else:
            dist = realize_disturbance(run.simulated)
        self._items[key] = dist
        while len(self._items) > self.size:
            self._items.pop(next(iter(self._items)))
        return dist


def _shareable(run: RunSpec) -> bool:
    """Whether a run's realisation is arrays only (a payload's carries its plant)."""
    return getattr(run.design.disturbance, "kind", None) != "payload"


def realisation_name(key: tuple) -> str:
    """The file name stem of a realisation key in a pool's shared folder."""
    return hashlib.sha256(repr(key).encode("utf-8")).hexdigest()[:32]


class _SharedRealisations:
    """The σ2 realisations of one local pool, in a private temporary folder.

    ``<name>.npz`` holds a realisation's arrays (no pickle) and its key's text, checked on
    reading; it is written under another name and renamed, so a reader never sees part of
    one. ``<name>.lock`` serialises its making: a worker that needs a realisation another is
    making waits for it (where ``fcntl`` exists; elsewhere both may make it, the same values).
    The parent removes a file once the last task of its group is done
    (:meth:`LocalExecutor.imap_unordered`), so the folder holds about one realisation per
    worker, and the whole folder when the pool ends.

    Why: with two workers both made every realisation of the robustness campaign (eight 60 s
    realisations, ~0.5 s each), which cost the pool ~0.6 s of its 6.3 s.
    """

    def __init__(self, folder: str):
        self.folder = Path(folder)

    def get(self, key: tuple, make: Callable[[], Any]):
        """The realisation of ``key``: read from the folder, or made (``make()``) and stored.

        The folder only saves time: when it cannot be used (full, removed, not writable), the
        realisation is made here, as a worker without the folder would.
        """
        name = realisation_name(key)
        path = self.folder / f"{name}.npz"
        try:
            lock = open(self.folder / f"{name}.lock", "a+b")  # noqa: SIM115 - closed below
        except OSError:
            return make()
        with lock:
            _lock(lock)
            dist = _read_trace(path, repr(key))
            if dist is None:
                dist = make()
                with contextlib.suppress(OSError):
                    _write_trace(path, dist, repr(key))
            return dist


def _lock(f) -> None:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock, at worst made twice
        return
    with contextlib.suppress(OSError):  # no locks here (e.g. some network filesystems)
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)  # released when the file is closed


def _write_trace(path: Path, dist, key_text: str) -> None:
    arrays = {"key": np.array(key_text), "t": dist.t, "sigma": dist.sigma, "eps": dist.eps,
              "channel": np.array(dist.channel), "payload_step": np.array(dist.payload_step)}
    if dist.torque is not None:
        arrays["torque"] = dist.torque
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _read_trace(path: Path, key_text: str):
    """The realisation in ``path``, or None when there is none for ``key_text``: no file, a
    file of another key, or one that is not such a file (then it is made again here and the
    file replaced; nothing in the folder is taken on trust)."""
    import zipfile

    from twin.plant.disturbance import DisturbanceTrace

    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key_text:
                return None  # another key with the same name stem: make it here
            return DisturbanceTrace(t=z["t"], sigma=z["sigma"], eps=z["eps"],
                                    channel=str(z["channel"]),
                                    torque=z["torque"] if "torque" in z.files else None,
                                    payload=None, payload_step=int(z["payload_step"]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None


#: This process's realisations (each pool worker has its own).
_REALISATIONS = _Realisations()


def tasks(runs: Sequence[RunSpec], size: int = TASK_SIZE, workers: int = 1, *,
          shared: bool = True) -> list[tuple[RunSpec, ...]]:
    """Group ``runs`` into tasks for :func:`execute_task`.

    Runs with the same σ2 realisation (disturbance, seed, grid) and engine go together, at
    most ``size`` per task, and fewer when that is needed to give each of ``workers`` at least
    two tasks (so the pool stays busy to the end). Every run is in exactly one task; the
    order inside a task follows ``runs``.

    The groups come one after the other. With several workers that share realisations
    (``shared``: a :class:`LocalExecutor` pool, :class:`_SharedRealisations`), ``workers``
    groups at a time, their tasks taken in turn: the workers start on different
    realisations, each made once, instead of all making the first at once. Workers that do
    not share them (Dask) get the groups one after the other, so that each worker's own
    cache of two realisations keeps hitting.
    """
    groups: dict[tuple, list[RunSpec]] = {}
    for r in runs:
        groups.setdefault((_realisation_key(r), r.engine), []).append(r)
    per_task = max(1, min(int(size), math.ceil(len(runs) / max(1, 2 * int(workers)))))
    split = [[tuple(members[i:i + per_task]) for i in range(0, len(members), per_task)]
             for members in groups.values()]
    step = max(1, int(workers)) if shared else 1
    out: list[tuple[RunSpec, ...]] = []
    for b in range(0, len(split), step):
        block = split[b:b + step]
        for j in range(max(len(g) for g in block)):
            out.extend(g[j] for g in block if j < len(g))
    return out


def task_realisation(task: Sequence[RunSpec]) -> str | None:
    """The shared-folder name of the realisation a task's runs read, if it is shared."""
    valid = [r for r in task if r.rejection is None]
    if not valid or not _shareable(valid[0]):
        return None
    return realisation_name((_realisation_key(valid[0]), valid[0].engine))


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
    valid = [r for r in task if r.rejection is None]
    dist = _REALISATIONS.get(valid[0]) if valid else None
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
#: Linux prctl option: the signal a process gets when its parent dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1
#: How often a pool worker's watchdog looks for its parent. [s]
WATCHDOG_PERIOD = 0.5


def _die_with_parent(parent: int) -> None:
    """Make this process end when process ``parent`` ends (SIGTERM or SIGKILL of it too).

    Linux: the kernel's parent-death signal (``prctl(PR_SET_PDEATHSIG, SIGKILL)`` through
    ctypes). Everywhere, as well: a daemon thread that polls the parent id every
    :data:`WATCHDOG_PERIOD` and exits the process once it was re-parented.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(WATCHDOG_PERIOD)
        os._exit(1)

    if os.getppid() != parent:  # it died before the signal was armed
        os._exit(1)
    threading.Thread(target=watch, name="twin-parent-watchdog", daemon=True).start()


def _worker_init(parent: int, shared: str | None = None) -> None:
    """Initializer of a :class:`LocalExecutor` pool worker.

    Ctrl-C reaches the whole process group: the worker ignores it (no KeyboardInterrupt
    traceback per worker) and the parent stops the pool. SIGTERM keeps its default (the
    worker ends). The worker dies with its parent (:func:`_die_with_parent`). ``shared``:
    the pool's folder of realisations (:class:`_SharedRealisations`).
    """
    if shared is not None:
        _REALISATIONS.shared = _SharedRealisations(shared)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # see sigint_blocked
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent)
    atexit.register(_exit_without_teardown)
    import_for_runs()


def import_for_runs() -> None:
    """Import what the first run would import (the compiled paths, scipy's ODE solvers for
    σ2, the metrics): a pool worker started early does it while its parent loads the
    campaign (a Dask worker with :mod:`twin.studies.campaign.preload` at its start). The
    kernels themselves load on first use in a pool (a campaign may need none of them)."""
    import scipy.integrate  # noqa: F401

    import twin.plant.disturbance
    import twin.sim.fast
    import twin.sim.trajectory

    with contextlib.suppress(ImportError):  # numba is optional
        import twin.sim.kernels  # noqa: F401


def _exit_without_teardown() -> None:
    """A pool worker's last act: flush its output and end the process, skipping the
    interpreter's teardown of its modules.

    A worker exits when the pool sends it the end sentinel, after its last result was sent
    (the result queue writes synchronously), so nothing of the campaign is left in it. The
    teardown of its modules (numba and LLVM among them) took ~0.35 s, which the campaign
    waited for at every pool shutdown. A worker started with ``fork`` ends this way already
    (``os._exit``); ``spawn`` workers otherwise go through ``sys.exit``.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(0)


#: Thread-count variables of the numerical libraries a worker loads (OpenBLAS in numpy and
#: scipy, OpenMP, MKL, Accelerate, numexpr), set to 1 for the workers a pool spawns.
ONE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                  "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


@contextlib.contextmanager
def one_thread_numerics() -> Iterator[None]:
    """Processes spawned inside this block run their BLAS and OpenMP on one thread.

    A pool worker is one core's worth of compute. Left to their defaults, the BLAS of two
    workers start a thread per core each and spin against each other: a 7 × 7 matrix
    exponential (the per-run step matrices) took 2.2 ms instead of 9 µs, and the campaign
    ran no faster on two workers than on one (measured; docs/performance.md). Dask's nanny
    does the same for its workers. A variable the user has set is left as it is. The
    variables are read when a library loads, so this changes nothing in this process.
    """
    saved = {k: os.environ.get(k) for k in ONE_THREAD_ENV}
    for k, v in saved.items():
        if v is None:
            os.environ[k] = "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)


def _stop_workers(pool) -> None:
    """End the worker processes of a ProcessPoolExecutor now (runs in progress are lost)."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, AttributeError, ValueError):
            proc.terminate()


class LocalExecutor:
    """A process pool on this machine (``spawn`` workers; every core by default).

    With one worker the runs execute in this process, one after the other (no pool). The
    workers ignore Ctrl-C (the parent stops them) and die with the parent, also when it is
    killed (:func:`_worker_init`): no worker outlives a campaign.

    The pool is made for each :meth:`imap_unordered` call, or once by :meth:`start` (also
    ``with executor:``), which spawns the workers at once: they import what a run needs while
    this process is still preparing the campaign, instead of after it (the ``twin campaign``
    command starts them as soon as it has read the campaign, no more than it has runs).
    :meth:`close` (the end of the ``with``) ends them.

    Parameters
    ----------
    workers
        Number of worker processes; default ``os.cpu_count()``.
    """

    name = "local"
    #: The pool's workers share σ2 realisations (:class:`_SharedRealisations`).
    shares_realisations = True

    def __init__(self, workers: int | None = None):
        self.workers = int(workers) if workers else (os.cpu_count() or 1)
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1; got {workers}")
        self._pool = None

    @property
    def label(self) -> str:
        """What ran the campaign, for the summary."""
        return f"a local pool of {self.workers} processes" if self.workers > 1 else \
            "this process"

    def _new_pool(self, workers: int):
        """A started pool and its folder of shared realisations (:class:`_SharedRealisations`)."""
        import multiprocessing
        import tempfile
        from concurrent.futures import ProcessPoolExecutor

        _sweep_realisation_folders(tempfile.gettempdir())
        # private to this user; the pid names the owner for a later sweep
        folder = tempfile.mkdtemp(prefix=f"{_FOLDER_PREFIX}{os.getpid()}-")
        pool = ProcessPoolExecutor(max_workers=workers,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_worker_init, initargs=(os.getpid(), folder))
        # a submit spawns a worker while none is idle: one no-op per worker starts them all
        # now. They start with SIGINT blocked (a Ctrl-C during their imports waits until
        # _worker_init ignores it), with one thread of BLAS each.
        with sigint_blocked(), one_thread_numerics():
            for _ in range(workers):
                pool.submit(_ready)
        return pool, folder

    @staticmethod
    def _end(started, *, now: bool) -> None:
        import shutil

        pool, folder = started
        if now:
            _stop_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(folder, ignore_errors=True)

    def start(self, at_most: int | None = None) -> LocalExecutor:
        """Spawn the workers now, at most ``at_most`` (e.g. the campaign's runs; no pool with
        one worker); :meth:`close` ends them."""
        workers = self.workers if at_most is None else min(self.workers, max(1, at_most))
        if workers > 1 and self._pool is None:
            self._pool = self._new_pool(workers)
        return self

    def close(self, *, now: bool = False) -> None:
        """End the workers of :meth:`start` (``now``: without waiting for runs in progress)."""
        started, self._pool = self._pool, None
        if started is not None:
            self._end(started, now=now)

    def __enter__(self) -> LocalExecutor:
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(now=exc_type is not None)

    def imap_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """Yield ``fn(item)`` for every item as each finishes (any order)."""
        if self.workers == 1 or len(items) <= 1:
            for item in items:
                yield fn(item)
            return
        from concurrent.futures import as_completed

        own = self._pool is None
        started = self._new_pool(min(self.workers, len(items))) if own else self._pool
        pool, folder = started
        # tasks left per shared realisation: its file goes once the last of them is done
        names = [_shared_name(item) for item in items]
        left: dict[str, int] = {}
        for name in names:
            if name is not None:
                left[name] = left.get(name, 0) + 1
        try:
            with sigint_blocked():
                futures = {pool.submit(fn, item): name for item, name in zip(items, names,
                                                                             strict=True)}
            for f in as_completed(futures):
                result = f.result()
                name = futures[f]
                if name is not None:
                    left[name] -= 1
                    if left[name] == 0:
                        for suffix in (".npz", ".lock"):
                            with contextlib.suppress(OSError):
                                os.unlink(os.path.join(folder, name + suffix))
                yield result
        except BaseException:
            # Ctrl-C, SIGTERM (twin.errors.Terminated) or an early close: the runs in
            # progress are not waited for; the caller writes the finished rows.
            if own:
                self._end(started, now=True)
            else:
                self.close(now=True)
            raise
        finally:
            if own:
                self._end(started, now=False)  # a second end is a no-op


#: Name prefix of a pool's realisation folder in the temporary directory.
_FOLDER_PREFIX = "twin-realisations-"


def _sweep_realisation_folders(tmp: str) -> None:
    """Remove the realisation folders of campaigns that were killed (SIGKILL: no clean-up).

    A folder is ``twin-realisations-<pid>-<random>``; it is removed when it is this user's
    and process ``pid`` no longer exists (a live or foreign process's folder is left alone).
    """
    import shutil

    try:
        entries = list(os.scandir(tmp))
    except OSError:
        return
    for e in entries:
        if not e.name.startswith(_FOLDER_PREFIX):
            continue
        pid_text = e.name[len(_FOLDER_PREFIX):].split("-", 1)[0]
        try:
            pid = int(pid_text)
            if hasattr(os, "getuid") and e.stat(follow_symlinks=False).st_uid != os.getuid():
                continue
            if not e.is_dir(follow_symlinks=False) or _alive(pid):
                continue
        except (ValueError, OSError):
            continue
        shutil.rmtree(e.path, ignore_errors=True)


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists; True where that cannot be probed safely (on Windows
    ``os.kill`` terminates the process, so nothing is swept there)."""
    if os.name != "posix":
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. PermissionError: it exists
        return True
    return True


def _shared_name(item: Any) -> str | None:
    """:func:`task_realisation` of a campaign task; None for any other item."""
    if isinstance(item, tuple) and item and all(isinstance(r, RunSpec) for r in item):
        return task_realisation(item)
    return None


def _ready() -> None:
    """The no-op task that makes a pool spawn a worker (see :meth:`LocalExecutor._new_pool`)."""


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


#: dask config during a LocalCluster without ``--dashboard``: the scheduler's and workers'
#: HTTP servers (which distributed always starts) serve no route at all.
_NO_HTTP_ROUTES = {"distributed.scheduler.http.routes": [],
                   "distributed.worker.http.routes": []}


def tls_security(*, ca_file: str, cert: str, key: str | None = None):
    """A ``distributed.security.Security`` for a remote scheduler: TLS with these files.

    Every file must exist (checked here, exit 2); encryption is required, so a ``tcp://``
    address is refused by distributed itself.
    """
    from pathlib import Path

    for flag, f in (("--tls-ca", ca_file), ("--tls-cert", cert), ("--tls-key", key)):
        if f is not None and not Path(f).is_file():
            raise ConfigError(f"{flag} must name a readable PEM file; got {f!r}")
    return _distributed().security.Security(
        tls_ca_file=ca_file, tls_client_cert=cert, tls_client_key=key,
        require_encryption=True)


class DaskExecutor:
    """A Dask distributed cluster: the scheduler at ``address``, or a new LocalCluster.

    The workers must be able to import this version of `twin`. A LocalCluster gets
    ``workers`` single-threaded worker processes (the runs are pure Python, so threads would
    share one GIL), listens on 127.0.0.1 only and is authenticated: every connection is TLS
    with a temporary certificate authority made for this cluster
    (``Security.temporary()``, in memory; needs ``cryptography``), so a process without
    the certificates can neither connect to the scheduler nor run code in the workers. Its
    HTTP servers serve nothing (no dashboard, no info pages) unless ``dashboard`` is True.

    A remote ``address`` needs ``security`` (:func:`tls_security`) or ``insecure=True``
    (a plain ``tcp://`` connection, said so in the label).

    Parameters
    ----------
    address
        Scheduler address (``tls://host:8786``); None starts a LocalCluster.
    workers
        Worker processes of the LocalCluster; default ``os.cpu_count()``.
    security
        ``distributed.security.Security`` for a remote scheduler.
    insecure
        Connect to a remote scheduler without TLS.
    dashboard
        Serve the LocalCluster's dashboard on 127.0.0.1:8787 (or a free port).
    """

    name = "dask"
    #: Each worker keeps its own realisations (workers may be on other hosts).
    shares_realisations = False

    def __init__(self, address: str | None = None, workers: int | None = None, *,
                 security=None, insecure: bool = False, dashboard: bool = False):
        self.address = address
        self.workers = int(workers) if workers else (os.cpu_count() or 1)
        if self.workers < 1:
            raise ConfigError(f"--workers must be >= 1; got {workers}")
        if address is not None and security is None and not insecure:
            raise ConfigError(f"--address must come with TLS credentials (--tls-ca, "
                              f"--tls-cert, --tls-key) or an explicit --insecure; got "
                              f"--address {address} without either")
        if address is not None and security is not None and insecure:
            raise ConfigError("--insecure must not be given with TLS credentials; got both")
        if address is None and (security is not None or insecure):
            raise ConfigError("--tls-*/--insecure apply to a remote --address only; the "
                              "LocalCluster makes its own temporary certificates")
        self.security = security
        self.insecure = insecure
        self.dashboard = dashboard
        _distributed()  # fail early, with one line, when the extra is missing

    @property
    def label(self) -> str:
        """What ran the campaign, for the summary."""
        if self.address is not None:
            how = "without TLS (--insecure)" if self.insecure else "over TLS"
            return f"the Dask cluster at {self.address} ({how})"
        return f"a Dask LocalCluster of {self.workers} workers (TLS)"

    def start(self, at_most: int | None = None) -> DaskExecutor:
        """Nothing to start ahead: the cluster is reached (or made) by :meth:`imap_unordered`."""
        return self

    def close(self, *, now: bool = False) -> None:
        """Nothing to end: :meth:`imap_unordered` leaves no client or cluster behind."""

    def __enter__(self) -> DaskExecutor:
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(now=exc_type is not None)

    def local_cluster(self):
        """The secured LocalCluster (a context manager); see the class docstring."""
        distributed = _distributed()
        try:
            security = distributed.security.Security.temporary()
        except ImportError as e:
            raise ConfigError("--executor dask needs the package cryptography for the "
                              "cluster's temporary TLS certificates (pip install "
                              "'twin[dask]'); got: it is not installed") from e
        # distributed starts the scheduler's HTTP server even without a dashboard, on 8787 by
        # default: without --dashboard it gets a free loopback port and (with
        # _NO_HTTP_ROUTES) no route
        http = ({"dashboard": True, "dashboard_address": "127.0.0.1:8787"} if self.dashboard
                else {"dashboard": False, "dashboard_address": "127.0.0.1:0"})
        return distributed.LocalCluster(
            n_workers=self.workers, threads_per_worker=1, processes=True,
            host="127.0.0.1", protocol="tls://", security=security,
            dashboard_address=http["dashboard_address"], scheduler_kwargs=http)

    def imap_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[Any]:
        """Yield ``fn(item)`` for every item as each finishes (any order)."""
        if not items:
            return
        distributed = _distributed()
        import dask

        with contextlib.ExitStack() as stack:
            if self.address is None:
                if not self.dashboard:
                    stack.enter_context(dask.config.set(_NO_HTTP_ROUTES))
                cluster = stack.enter_context(self.local_cluster())
                client = stack.enter_context(distributed.Client(cluster,
                                                                security=cluster.security))
            else:
                try:
                    client = stack.enter_context(distributed.Client(
                        self.address, security=self.security, timeout="20s"))
                except (OSError, TypeError, ValueError) as e:  # unreachable; TLS refused
                    raise ConfigError(f"--address must be a reachable Dask scheduler that "
                                      f"accepts these credentials; got {self.address!r} "
                                      f"({type(e).__name__}: {e})") from e
            keys = [f"twin-run-{_task_key(item, i)}" for i, item in enumerate(items)]
            futures = client.map(fn, list(items), key=keys, pure=False)
            try:
                for f in distributed.as_completed(futures):
                    yield f.result()
            finally:
                client.cancel(futures)
