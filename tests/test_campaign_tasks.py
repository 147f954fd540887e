"""Campaign tasks: runs sharing a σ2 realisation, compiled together, give per-run rows."""

from __future__ import annotations

import os

import pytest
from test_campaign import deterministic, gains_file, write_config  # noqa: F401 (fixture)

from twin.studies.campaign import execute_run, expand, load_campaign
from twin.studies.campaign.executors import _realisation_key, execute_task, tasks

# Five controllers x two disturbances x two seeds x (nominal + one perturbed plant): the DOBC
# family runs batched on the compiled path, PID and ADRC one by one; 0.5 s runs (5000
# steps) exercise every part of a row and keep the default suite short.
CONTROLLERS = '["dobc", "k-only", "lqr", "pid", "adrc"]'
ERRORS = """
[parameter_errors]
parameters = ["spring_stiffness", "flux_linkage"]
nominal = true
random = 1
magnitude = 0.2
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory, gains_file):  # noqa: F811 (the fixture imported above)
    tmp = tmp_path_factory.mktemp("tasks")
    return expand(load_campaign(write_config(tmp, gains_file, controllers=CONTROLLERS,
                                             duration=0.5, tables=ERRORS)))


def test_every_run_is_in_exactly_one_task_with_one_realisation(runs):
    assert len(runs) == 5 * 2 * 2 * 2
    for size, workers in ((8, 1), (3, 2), (1, 1), (100, 4)):
        work = tasks(runs, size=size, workers=workers)
        flat = [r.run_id for t in work for r in t]
        assert sorted(flat) == sorted(r.run_id for r in runs)
        assert all(1 <= len(t) <= size for t in work)
        for t in work:
            assert len({(_realisation_key(r), r.engine) for r in t}) == 1
    # the pool gets at least two tasks per worker when there are enough runs
    assert len(tasks(runs, size=100, workers=4)) >= 8
    # runs with different realisations never share a task (4 realisations: 2 dist x 2 seeds)
    assert len(tasks(runs, size=100, workers=1)) == 4

    def keys(work):
        return [(_realisation_key(t[0]), t[0].engine) for t in work]

    def contiguous(seq):  # each key in one block
        blocks = [k for i, k in enumerate(seq) if i == 0 or seq[i - 1] != k]
        return len(blocks) == len(set(blocks))

    # workers that share realisations start on different ones; others (Dask) and one worker
    # get the groups one after the other (each worker's own cache of two keeps hitting)
    assert not contiguous(keys(tasks(runs, size=3, workers=2)))
    assert contiguous(keys(tasks(runs, size=3, workers=2, shared=False)))
    assert contiguous(keys(tasks(runs, size=3, workers=1)))


def test_task_rows_are_identical_to_single_runs(runs):
    """Compiled together with one shared σ2 or one by one: the same rows, bit for bit."""
    work = tasks(runs, size=8, workers=1)
    batched = [row for t in work for row in execute_task(t)]
    order = [r for t in work for r in t]
    single = [execute_run(r) for r in order]
    assert [r["run_id"] for r in batched] == [r.run_id for r in order]
    assert {r["controller"] for r in batched} == {"dobc", "k-only", "lqr", "pid", "adrc"}
    assert deterministic(batched) == deterministic(single)
    # negative control: the comparison sees the metrics (two runs of another realisation
    # differ in them)
    assert batched[0]["iae"] is not None
    other = next(row for run, row in zip(order, single, strict=True)
                 if run.disturbance != order[0].disturbance
                 and run.controller == order[0].controller)
    assert other["iae"] != batched[0]["iae"]


def test_consecutive_tasks_of_one_realisation_reuse_it_and_others_do_not(runs):
    """A group split into tasks is realised once per process (bounded cache), not per task."""
    import numpy as np

    from twin.sim.trajectory import realize_disturbance
    from twin.studies.campaign.executors import _Realisations

    cache = _Realisations(size=2)
    work = tasks(runs, size=3, workers=1)  # groups of 10 runs: several tasks each
    first, second = work[0][0], work[1][0]
    assert (_realisation_key(first), first.engine) == (_realisation_key(second), second.engine)
    a = cache.get(first)
    assert cache.get(second) is a  # the second task of the group: no new realisation
    fresh = realize_disturbance(second.simulated)
    assert np.array_equal(a.sigma, fresh.sigma)  # and it is what a new one would be
    others = [t[0] for t in work if t[0].disturbance != first.disturbance]
    b = cache.get(others[0])
    assert b is not a
    assert not np.array_equal(a.sigma, b.sigma)
    # bounded: two more keys push the first out
    seen = {(_realisation_key(first), first.engine)}
    for run in others:
        key = (_realisation_key(run), run.engine)
        if key not in seen:
            seen.add(key)
            cache.get(run)
    assert len(cache._items) == 2
    assert cache.get(first) is not a  # evicted: realised again


def _numerics_threads(_item):
    """In a pool worker: its thread-count variables and OpenBLAS's threads (if visible)."""
    import os

    import numpy  # noqa: F401 (loads OpenBLAS)
    import scipy.linalg  # noqa: F401 (scipy's own OpenBLAS)

    from twin.studies.campaign.executors import ONE_THREAD_ENV

    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        blas = None
    else:
        blas = sorted({p["num_threads"] for p in threadpool_info()
                       if p.get("internal_api") == "openblas"})
    return {k: os.environ.get(k) for k in ONE_THREAD_ENV}, blas, os.getpid()


def test_pool_workers_run_their_blas_on_one_thread_and_the_parent_env_is_unchanged(
        monkeypatch):
    """Two workers whose BLAS each starts a thread per core spin against each other (a 7 x 7
    expm took 2.2 ms instead of 9 us): the pool spawns them with one thread each, leaves a
    variable the user set alone, and does not change this process's environment."""
    import os

    from twin.studies.campaign import LocalExecutor
    from twin.studies.campaign.executors import ONE_THREAD_ENV

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")  # the user's own choice
    before = {k: os.environ.get(k) for k in ONE_THREAD_ENV}
    out = list(LocalExecutor(2).imap_unordered(_numerics_threads, [0, 1, 2, 3]))
    assert {k: os.environ.get(k) for k in ONE_THREAD_ENV} == before
    assert all(pid != os.getpid() for _, _, pid in out)  # they ran in workers
    for env, blas, _ in out:
        assert env["OPENBLAS_NUM_THREADS"] == "1"
        assert env["OMP_NUM_THREADS"] == "1"
        assert env["MKL_NUM_THREADS"] == "3"
        if blas is not None:
            assert blas == [1]


def _pool_children() -> list:
    psutil = pytest.importorskip("psutil")
    return [p for p in psutil.Process().children(recursive=True)
            if "multiprocessing.spawn" in " ".join(p.cmdline())
            and "resource_tracker" not in " ".join(p.cmdline())]


def _wait_children(n: int, timeout: float = 60.0) -> list:
    """The pool's workers once ``n`` are visible: a child that is still between fork and
    exec shows its parent's command line, not multiprocessing.spawn's."""
    import time

    deadline = time.monotonic() + timeout
    kids = _pool_children()
    while len(kids) < n and time.monotonic() < deadline:
        time.sleep(0.05)
        kids = _pool_children()
    return kids


def _gone(procs, timeout: float = 20.0) -> bool:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(p.is_running() and p.status() != "zombie" for p in procs):
            return True
        time.sleep(0.05)
    return False


def test_a_started_pool_has_its_workers_before_any_run_and_ends_them_on_close():
    """``with LocalExecutor(2):`` spawns both workers at once (twin campaign starts them before
    it reads the campaign); the runs go to those workers; the block's end ends them."""
    from twin.studies.campaign import LocalExecutor

    assert _pool_children() == []
    with LocalExecutor(2) as ex:
        kids = _wait_children(2)
        assert len(kids) == 2
        out = list(ex.imap_unordered(_numerics_threads, [0, 1, 2, 3]))
        assert {pid for _, _, pid in out} <= {k.pid for k in kids}
        again = list(ex.imap_unordered(_numerics_threads, [0, 1]))  # the same pool again
        assert {pid for _, _, pid in again} <= {k.pid for k in kids}
    assert _gone(kids)
    assert _pool_children() == []


def test_an_error_inside_a_started_pool_ends_its_workers_at_once():
    from twin.studies.campaign import LocalExecutor

    ex = LocalExecutor(2)
    seen: list = []

    def fail_inside() -> None:
        with ex:
            seen.extend(_wait_children(2))
            raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        fail_inside()
    assert len(seen) == 2
    assert ex._pool is None
    assert _gone(seen)


def test_a_realisation_shared_through_the_pool_folder_is_the_one_made_here(runs, tmp_path):
    """A worker reads a realisation another made from the pool's folder: every array equal to
    a fresh realisation, bit for bit; a file of another key is not taken for it."""
    import numpy as np

    from twin.sim.trajectory import realize_disturbance
    from twin.studies.campaign.executors import (
        _Realisations,
        _SharedRealisations,
        realisation_name,
    )

    run = runs[0]
    key = (_realisation_key(run), run.engine)
    maker, reader = _Realisations(), _Realisations()
    maker.shared = reader.shared = _SharedRealisations(str(tmp_path))
    made = maker.get(run)
    assert (tmp_path / f"{realisation_name(key)}.npz").is_file()
    calls = []
    got = reader.shared.get(key, lambda: calls.append(1))
    assert calls == []  # read, not made again
    fresh = realize_disturbance(run.simulated)
    for name in ("t", "sigma", "eps", "torque_samples"):
        assert np.array_equal(getattr(got, name), getattr(fresh, name)), name
        assert getattr(got, name).dtype == getattr(made, name).dtype
    assert (got.channel, got.payload, got.payload_step) == \
        (fresh.channel, fresh.payload, fresh.payload_step)
    # a file whose stored key differs is not trusted for this key: the realisation is made
    other = (("another",), run.engine)
    (tmp_path / f"{realisation_name(other)}.npz").write_bytes(
        (tmp_path / f"{realisation_name(key)}.npz").read_bytes())
    remade = reader.shared.get(other, lambda: fresh)
    assert remade is fresh
    # a damaged file is not taken either: the realisation is made again and the file replaced
    path = tmp_path / f"{realisation_name(key)}.npz"
    path.write_bytes(b"not an npz")
    assert reader.shared.get(key, lambda: fresh) is fresh
    again = _SharedRealisations(str(tmp_path)).get(key, lambda: calls.append(2))
    assert calls == []
    assert np.array_equal(again.sigma, fresh.sigma)


def test_pool_tasks_start_on_different_realisations_and_the_folder_is_emptied(runs):
    """With two workers the first two tasks read different realisations (each worker makes
    its own first); a group's file goes when its last task is done, the folder with the
    pool; the rows are those of the in-process run."""
    import os

    from twin.studies.campaign import LocalExecutor
    from twin.studies.campaign.executors import task_realisation

    work = tasks(runs, size=3, workers=2)
    assert task_realisation(work[0]) != task_realisation(work[1])
    assert sorted(r.run_id for t in work for r in t) == sorted(r.run_id for r in runs)
    with LocalExecutor(2) as ex:
        folder = ex._pool[1]
        pooled = [row for rows in ex.imap_unordered(execute_task, work) for row in rows]
        assert os.listdir(folder) == []  # every group done: no realisation kept
    assert not os.path.exists(folder)
    here = [row for t in tasks(runs, size=3, workers=1) for row in execute_task(t)]
    assert sorted(deterministic(pooled), key=lambda r: r["run_id"]) == \
        sorted(deterministic(here), key=lambda r: r["run_id"])


def test_a_killed_campaigns_realisation_folder_is_swept_and_a_live_ones_kept(tmp_path):
    """SIGKILL leaves a pool's folder behind; the next pool removes it (its pid is gone),
    never the folder of a process that still runs."""
    import subprocess
    import sys

    from twin.studies.campaign.executors import _sweep_realisation_folders

    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    dead = tmp_path / f"twin-realisations-{int(done.stdout)}-abc"
    live = tmp_path / f"twin-realisations-{os.getpid()}-def"
    other = tmp_path / "twin-realisations-notapid-x"
    for d in (dead, live, other):
        d.mkdir()
        (d / ".x.npz.1.part").write_bytes(b"partial")
    _sweep_realisation_folders(str(tmp_path))
    assert not dead.exists()
    assert live.is_dir()
    assert other.is_dir()


def test_the_dask_preload_loads_the_reference_kernels_and_the_run_path():
    """``dask worker --preload twin.studies.campaign.preload`` calls dask_setup at the
    worker's start: afterwards, in a fresh interpreter, the run path is imported and both
    reference kernels are loaded (a fresh worker's first task no longer waits for them);
    without it, nothing is."""
    import json
    import subprocess
    import sys

    pytest.importorskip("numba")
    probe = ("import json, sys; from twin.studies.campaign import preload; {call}"
             "from twin.sim import fast; print(json.dumps([sorted(fast.jit_seconds()), "
             "'scipy.integrate' in sys.modules, 'twin.sim.kernels' in sys.modules]))")

    def state(call: str):
        done = subprocess.run([sys.executable, "-c", probe.format(call=call)],
                              capture_output=True, text=True, timeout=600, check=True)
        return json.loads(done.stdout.strip().splitlines()[-1])

    assert state("preload.dask_setup(None); ") == \
        [["reference", "reference, sensors on"], True, True]
    assert state("") == [[], False, False]


def test_an_unusable_realisation_folder_falls_back_to_making_it_here(runs, tmp_path,
                                                                     monkeypatch):
    """The shared folder only saves time: gone or unwritable, a worker makes the realisation
    itself (before: the campaign ended with an OSError)."""
    import numpy as np

    from twin.sim.trajectory import realize_disturbance
    from twin.studies.campaign.executors import _Realisations, _SharedRealisations

    run = runs[0]
    fresh = realize_disturbance(run.simulated)
    gone = _Realisations()
    gone.shared = _SharedRealisations(str(tmp_path / "removed"))  # no such folder
    assert np.array_equal(gone.get(run).sigma, fresh.sigma)
    # a folder where the file cannot be written (a file-size limit, a full disk): the
    # realisation is still returned, and no partial file is left behind
    folder = tmp_path / "full"
    folder.mkdir()
    full = _Realisations()
    full.shared = _SharedRealisations(str(folder))
    def no_space(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", no_space)
    assert np.array_equal(full.get(run).sigma, fresh.sigma)
    monkeypatch.undo()
    assert [p.name for p in folder.iterdir() if not p.name.endswith(".lock")] == []


def test_start_spawns_no_more_workers_than_asked_for():
    """twin campaign starts the pool once it knows the campaign's runs: no more workers than
    runs, and none for a single run (it runs in this process)."""
    from twin.studies.campaign import LocalExecutor

    one = LocalExecutor(2).start(at_most=1)
    assert one._pool is None
    one.close()
    with LocalExecutor(2) as ex:
        assert ex._pool is not None
    two = LocalExecutor(4).start(at_most=2)
    try:
        assert len(_wait_children(2)) == 2
        assert len(_wait_children(3, timeout=1.0)) == 2  # and no third comes
    finally:
        two.close()
    assert _pool_children() == []
