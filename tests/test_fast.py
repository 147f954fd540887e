"""Compiled path (twin.sim.fast, .kernels, twin.plant.engines.native) against the Python oracle.

The compiled kernels are built from the same restricted-style sources as the Python path and
perform the same IEEE operations in the same order (numba calls the same libm), so the
trajectories are expected to be bit-identical. The comparisons allow
``ORACLE_RTOL`` = 1e-12 relative (on the scale of each signal): a thousandth of the issue's
1e-9, and enough for a future compiler that reorders one addition; a real defect (a wrong
index, a missed sample, a step applied twice) moves the signals by far more, as the negative
controls show.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import lqr_observer_gains, with_sim

numba = pytest.importorskip("numba", reason="the compiled path needs numba (twin[fast])")

from twin.config import SineParams, default_disturbance, load_scenario, paper_exogenous  # noqa: E402
from twin.control.baselines import make_controller  # noqa: E402
from twin.errors import ConfigError, SimulationError  # noqa: E402
from twin.plant.engines import native  # noqa: E402
from twin.plant.engines.mujoco import MujocoEngine  # noqa: E402
from twin.plant.model import make_plant  # noqa: E402
from twin.sim import fast, kernels  # noqa: E402
from twin.sim.simulate import simulate  # noqa: E402

#: Relative tolerance of the oracle comparisons (module docstring).
ORACLE_RTOL = 1e-12


def _max_rel_diff(a, b) -> float:
    """max |a - b| / (1 + max |a|) over every recorded signal of two trajectories."""
    worst = 0.0
    for name, x in a.arrays().items():
        y = b.arrays()[name]
        assert x.shape == y.shape, name
        if x.size:
            worst = max(worst, float(np.max(np.abs(x - y)) / (1.0 + np.max(np.abs(x)))))
    return worst


@pytest.fixture(scope="module")
def base():
    s = load_scenario("paper-ah")
    return with_sim(s, duration=1.0)


@pytest.fixture(scope="module")
def gains(base):
    return lqr_observer_gains(base.plant, base.disturbance)


@pytest.mark.parametrize("engine", ["reference", "mujoco"])
def test_compiled_path_reproduces_the_python_loop(base, gains, engine):
    s = with_sim(base, engine=engine)
    py = simulate(s, gains=gains, fast=False)
    cc = simulate(s, gains=gains, fast=True)
    assert (py.extras["path"], cc.extras["path"]) == ("python", "compiled")
    assert _max_rel_diff(py, cc) <= ORACLE_RTOL
    assert cc.engine == py.engine
    assert cc.controller == py.controller


def test_negative_control_a_changed_gain_breaks_the_oracle_comparison(base, gains):
    s = with_sim(base, engine="mujoco")
    py = simulate(s, gains=gains, fast=False)
    nudged = dataclasses.replace(gains, K_P=(gains.K_P[0] * (1 + 1e-6), *gains.K_P[1:]))
    cc = simulate(s, gains=nudged, fast=True)
    # a 1e-6 relative change of one gain moves u by ~1e-6 V within the first sample
    assert _max_rel_diff(py, cc) > 1e3 * ORACLE_RTOL


@pytest.mark.parametrize("options", [{"integrator": "rk4"},
                                     {"integrator": "implicitfast", "current_sample": "mean"},
                                     {"integrator": "implicit", "current_sample": "end"}])
def test_callback_advances_once_per_step_under_every_integrator(base, gains, options):
    # RK4 calls mjcb_control four times per step: advancing on a stage call would change
    # the trajectory at the first step
    s = with_sim(base, engine="mujoco", duration=0.3)
    plant = make_plant(s.plant)
    py = simulate(s, gains=gains, engine=MujocoEngine(plant, s.simulation.dt, **options),
                  fast=False)
    cc = simulate(s, gains=gains, engine=fast.mujoco_engine(plant, s.simulation.dt, **options),
                  fast=True)
    assert cc.extras["path"] == "compiled"
    assert _max_rel_diff(py, cc) <= ORACLE_RTOL


def test_guard_stops_a_run_whose_call_count_is_wrong(base, gains):
    # Tell the callback "one call per step" on an RK4 model: the second call of the first
    # step (an RK4 stage at t = h/2) then looks like step 1, and the time check must catch it.
    s = with_sim(base, engine="mujoco", duration=0.01)
    eng = fast.mujoco_engine(make_plant(s.plant), s.simulation.dt, integrator="rk4")
    eng.integrator = "euler"
    with pytest.raises(SimulationError, match="once-per-step guard"):
        simulate(s, gains=gains, engine=eng, fast=True)


def test_unarmed_callback_leaves_other_models_and_mj_forward_alone(base, gains):
    import mujoco

    plant = make_plant(base.plant)
    eng = fast.mujoco_engine(plant, base.simulation.dt)
    eng.reset(base.simulation.x0)
    cb = kernels.control_callback(native.native_layout(eng.model, eng.data))
    s = with_sim(base, engine="mujoco", duration=0.2)
    plain = simulate(s, gains=gains, engine=MujocoEngine(plant, s.simulation.dt), fast=False)
    with native.control_callback(cb.ctypes):
        # a model without userdata (the Python engine) steps as if no callback were installed
        again = simulate(s, gains=gains, engine=MujocoEngine(plant, s.simulation.dt),
                         fast=False)
        # a packed but unarmed run does not advance in mj_forward or mj_step
        ud = eng.data.userdata
        ud[kernels.H_MAGIC] = kernels.MAGIC
        ud[kernels.H_SIZE] = kernels.buffer_size(2)
        ud[kernels.H_CALLS_PER_STEP] = 1.0
        before = ud.copy()
        mujoco.mj_forward(eng.model, eng.data)
        mujoco.mj_step(eng.model, eng.data)
        np.testing.assert_array_equal(eng.data.userdata, before)
    assert _max_rel_diff(plain, again) == 0.0


def test_native_layout_is_verified_against_the_bound_arrays(base):
    plant = make_plant(base.plant)
    eng = fast.mujoco_engine(plant, base.simulation.dt)
    lay = native.native_layout(eng.model, eng.data)
    assert lay.qvel == lay.qpos + 8  # adjacent mjtNum* fields of mjData
    no_room = MujocoEngine(plant, base.simulation.dt)
    with pytest.raises(ConfigError, match="nuserdata"):
        native.native_layout(no_room.model, no_room.data)


def test_packed_coefficients_read_back_exactly(base, gains):
    s = fast.prepare_scenario(base, gains=gains)
    buf = np.zeros(kernels.buffer_size(s.n))
    fast._pack(buf, s)
    _, _, _, _, _, co = kernels.build_views(kernels.jit)(buf)
    for name, want in s.co._asdict().items():
        got = getattr(co, name)
        np.testing.assert_array_equal(np.asarray(got, dtype=float),
                                      np.asarray(want, dtype=float), err_msg=name)


def test_chunks_and_progress_match_the_python_loop(base, gains):
    s = with_sim(base, engine="mujoco", duration=0.5)
    got, want, prog = [], [], []
    simulate(s, gains=gains, fast=True, on_chunk=got.append, chunk_size=70,
             progress=prog.append)
    simulate(s, gains=gains, fast=False, on_chunk=want.append, chunk_size=70)
    assert [len(c["t"]) for c in got] == [len(c["t"]) for c in want]
    for a, b in zip(got, want, strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert prog[-1] == 1.0
    assert prog == sorted(prog)


@pytest.mark.parametrize("engine", ["reference", "mujoco"])
def test_divergence_stops_both_paths_alike(base, gains, engine):
    s = with_sim(base, engine=engine, divergence_limit=10.0)
    errs = []
    for compiled in (False, True):
        with pytest.raises(SimulationError, match="diverged at t = ") as info:
            simulate(s, gains=gains, fast=compiled)
        errs.append(info.value)
    py, cc = errs
    assert (str(py), py.time, py.state) == (str(cc), cc.time, cc.state)
    assert _max_rel_diff(py.trajectory, cc.trajectory) <= ORACLE_RTOL


@pytest.mark.parametrize("name", ["k-only", "lqr"])
def test_dobc_controller_baselines_compile_too(base, gains, name):
    s = with_sim(base, duration=0.5)
    py = simulate(s, gains=gains, controller=make_controller(name, s, gains), fast=False)
    cc = simulate(s, gains=gains, controller=make_controller(name, s, gains), fast=True)
    assert cc.extras["path"] == "compiled"
    assert cc.controller == name
    assert _max_rel_diff(py, cc) <= ORACLE_RTOL


def test_other_controllers_and_engines_fall_back_or_refuse(base, gains):
    pid = make_controller("pid", base, gains)
    assert not fast.choose_path(base, controller=pid).compiled
    with pytest.raises(ConfigError, match=r"compiled path \(--fast\) must be able to run"):
        simulate(with_sim(base, duration=0.01), gains=gains, controller=pid, fast=True)
    dc = with_sim(base, engine="dcmotor", duration=0.01)
    choice = fast.choose_path(dc)
    assert not choice.compiled
    assert "dcmotor" in choice.reason
    assert simulate(dc, gains=gains).extras["path"] == "python"


def test_auto_mode_compiles_long_runs_only(base):
    long = with_sim(base, duration=fast.AUTO_MIN_STEPS * base.simulation.dt)
    short = with_sim(base, duration=0.5 * fast.AUTO_MIN_STEPS * base.simulation.dt)
    assert fast.choose_path(long).compiled
    choice = fast.choose_path(short)
    assert not choice.compiled
    assert "short run" in choice.reason
    assert fast.choose_path(short, fast=True).compiled


def test_without_numba_the_python_path_runs_with_the_reason(base, gains, monkeypatch):
    monkeypatch.setattr(fast, "numba_available", lambda: False)
    traj = simulate(with_sim(base, duration=0.05), gains=gains)
    assert traj.extras["path"] == "python"
    assert "numba is not installed" in traj.extras["path_reason"]
    with pytest.raises(ConfigError, match="numba is not installed"):
        simulate(with_sim(base, duration=0.05), gains=gains, fast=True)


def _varied(base, n, engine):
    """Scenarios differing in disturbance, seed, link friction, initial state and duration."""
    rng = np.random.default_rng(7)
    dists = [paper_exogenous("ah", eps0=(0.5, -1.0)), default_disturbance("noise"),
             SineParams(amplitude=0.3, frequency_hz=1.3, phase=0.4), paper_exogenous("ah")]
    out = []
    for i in range(n):
        plant = dataclasses.replace(base.plant, link_friction=base.plant.link_friction
                                    * float(rng.uniform(0.9, 1.1)))
        s = dataclasses.replace(base, disturbance=dists[i % len(dists)], plant=plant)
        out.append(with_sim(s, engine=engine, seed=i, duration=0.2 + 0.05 * i,
                            x0=(2.0 + 0.1 * i, -2.0, -3.0, 0.1 * i, 0.0)))
    return out


@pytest.mark.parametrize("engine", ["reference", "mujoco"])
def test_batch_runs_equal_single_python_runs(base, gains, engine):
    scen = _varied(base, 4, engine)
    batch = fast.simulate_batch(scen, gains=gains, threads=2)
    for s, b in zip(scen, batch, strict=True):
        single = simulate(s, gains=gains, fast=False)
        assert _max_rel_diff(single, b) <= ORACLE_RTOL
        assert b.extras["batch_size"] == len(scen)


def test_batch_negative_control_scenarios_are_not_interchangeable(base, gains):
    a, b = fast.simulate_batch(_varied(base, 2, "reference"), gains=gains)
    assert np.max(np.abs(a.x[:40] - b.x[:40])) > 1e-3  # different x0 and disturbance


def test_batch_threads_do_not_change_results_and_errors_can_be_returned(base, gains):
    scen = _varied(base, 3, "reference")
    scen.append(with_sim(scen[0], divergence_limit=10.0))
    one = fast.simulate_batch(scen, gains=gains, threads=1, errors="return")
    two = fast.simulate_batch(scen, gains=gains, threads=2, errors="return")
    assert isinstance(one[-1], SimulationError)
    assert isinstance(two[-1], SimulationError)
    for a, b in zip(one[:-1], two[:-1], strict=True):
        assert _max_rel_diff(a, b) == 0.0
    with pytest.raises(SimulationError, match="diverged"):
        fast.simulate_batch(scen, gains=gains)


def test_content_digest_is_stable_and_follows_closure_constants():
    def build(c):
        def f(x):
            return x + c
        return f

    assert kernels._content_digest(build(1.0)) == kernels._content_digest(build(1.0))
    assert kernels._content_digest(build(1.0)) != kernels._content_digest(build(2.0))


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["reference", "mujoco"])
def test_compiled_path_reproduces_a_long_python_run(gains, engine):
    s = with_sim(load_scenario("paper-ah"), engine=engine, duration=20.0)
    assert _max_rel_diff(simulate(s, gains=gains, fast=False),
                         simulate(s, gains=gains, fast=True)) <= ORACLE_RTOL


def test_concurrent_compiled_mujoco_runs_share_the_callback(base, gains):
    from concurrent.futures import ThreadPoolExecutor

    s = with_sim(base, engine="mujoco", duration=0.3)
    alone = simulate(s, gains=gains, fast=True)
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda _i: simulate(s, gains=gains, fast=True), range(4)))
    for r in runs:
        assert _max_rel_diff(alone, r) == 0.0
    import mujoco

    assert mujoco.get_mjcb_control() is None  # the last run uninstalled it


def test_a_short_run_carries_only_the_reference_rows_it_can_read(base, gains):
    """A 23 s ramp sampled at 10 kHz is 230,001 rows; a 0.02 s run reads at most 202 of them.

    Before the table was cut to the run, ``twin bench --quick`` (1000 runs of 0.02 s) packed
    16 GB of reference rows and CI's machine killed it.
    """
    short = with_sim(base, duration=0.02)
    full = fast.realize_reference(short, make_plant(short.plant))
    prepared = fast.prepare_scenario(short, gains=gains)
    assert full.n_samples > 100_000  # the ramp itself is long
    assert prepared.rtab.shape[0] == 202
    np.testing.assert_array_equal(prepared.rtab, full.table()[:202])
    batch = fast.prepare_reference_batch([prepared] * 50)
    assert batch.rtabs.nbytes < 1_000_000
    # and a batch copies no table: each run reads its own (shared here) by address
    assert all(np.shares_memory(t, prepared.rtab) for t in batch.tables)
    assert np.all(batch.bufs[:, kernels.H_RTAB_ADDR] == prepared.rtab.ctypes.data)
    single = simulate(short, gains=gains, fast=False)
    assert _max_rel_diff(single, fast.simulate_batch([short], gains=gains)[0]) <= ORACLE_RTOL


def test_a_batch_table_must_be_the_runs_own_contiguous_rows():
    buf = np.zeros(kernels.buffer_size(2))
    buf[kernels.H_RTAB_ROWS] = 4
    table = np.zeros((4, 9))
    kernels.pack_table_address(buf, table)
    assert buf[kernels.H_RTAB_ADDR] == table.ctypes.data
    for bad, match in ((np.zeros((8, 9))[::2], "C-contiguous"), (np.zeros((4, 8)), "shape"),
                       (np.zeros((5, 9)), "the run's 4 rows")):
        with pytest.raises(ValueError, match=match):
            kernels.pack_table_address(buf, bad)
