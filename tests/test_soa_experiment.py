"""The SoA batch kernel experiment (scripts/bench_soa_kernel.py, docs/performance.md).

docs/performance.md claims the experiment is bit-identical to the product's per-scenario
reference kernel (itself the oracle-tested compiled path); these tests hold it to that claim.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

numba = pytest.importorskip("numba", reason="the experiment is compiled with numba")

from twin.config import load_scenario  # noqa: E402
from twin.control.baselines import lqr_observer_gains  # noqa: E402
from twin.sim import fast, kernels  # noqa: E402
from twin.studies.bench import _batch_scenarios  # noqa: E402

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "bench_soa_kernel.py"


@pytest.fixture(scope="module")
def soa():
    spec = importlib.util.spec_from_file_location("bench_soa_kernel", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def batch():
    base = load_scenario("paper-ah")
    gains = lqr_observer_gains(base.plant, base.disturbance)
    scen = _batch_scenarios(base, 8, 0.01, "reference", np.random.default_rng(3))
    return fast.prepare_reference_batch([fast.prepare_scenario(s, gains=gains) for s in scen])


@pytest.mark.slow  # compiles the experiment's kernel (not cached): ~30 s on a loaded 2-core box
def test_soa_kernel_is_bit_identical_to_the_per_scenario_kernel(soa, batch):
    soa.uniform(batch.bufs)
    ref_rec, soa_rec = batch.recs.copy(), batch.recs.copy()
    ref = batch.bufs.copy()
    kernels.reference_kernel()(ref, batch.sigs, batch.rtabs, ref_rec, 10**9)
    # the batch kernel reads each table by address; the experiment's, from one stacked array
    tables = batch.stacked_tables()
    out = soa.run_blocks(batch.bufs.copy(), batch.sigs, tables, soa_rec, 4)
    assert np.all(ref[:, kernels.H_STATUS] == kernels.STATUS_DONE)
    assert np.array_equal(out, ref)
    assert np.array_equal(soa_rec, ref_rec)
    # negative control: one scenario's σ2 nudged by 1e-9 V must show in its records
    sigs = batch.sigs.copy()
    sigs[5] += 1e-9
    nudged = batch.recs.copy()
    soa.run_blocks(batch.bufs.copy(), sigs, tables, nudged, 4)
    assert not np.array_equal(nudged[5], ref_rec[5])
    assert np.array_equal(nudged[4], ref_rec[4])


@pytest.mark.slow  # prepares a batch and imports the bench module: ~9 s on a loaded box
def test_soa_experiment_refuses_a_group_it_cannot_run_in_lockstep(soa, batch):
    bufs = batch.bufs.copy()
    bufs[3, kernels.H_N] += 1.0  # one scenario one step longer
    with pytest.raises(ValueError, match="must be the same for the whole group"):
        soa.uniform(bufs)
