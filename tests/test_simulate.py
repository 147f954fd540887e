"""The closed loop: paper gains run to completion, divergence stops cleanly, metrics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import lqr_observer_gains, with_sim

from twin.config import PlantParams, load_scenario
from twin.errors import SimulationError
from twin.plant.engines.reference import ReferenceEngine
from twin.plant.model import make_plant
from twin.sim.metrics import settling_time, summarize
from twin.sim.simulate import simulate


@pytest.mark.parametrize("variant", ["paper", "table1"])
@pytest.mark.parametrize("case", ["ah", "itw", "wn"])
def test_paper_scenarios_with_printed_gains_run_to_completion(variant, case):
    s = load_scenario(f"paper-{case}")
    # the printed plants cannot hold the link at 1 V (no planned move exists): the ramp
    s = with_sim(dataclasses.replace(
        s, plant=PlantParams.for_variant(variant),
        controller=dataclasses.replace(s.controller, gains="paper"),
        reference=dataclasses.replace(s.reference, kind="ramp")), duration=3.0)
    traj = simulate(s)
    assert traj.t[-1] == pytest.approx(3.0)
    assert np.all(np.isfinite(traj.x))
    m = summarize(traj)
    # the reproduction report measures the input saturated > 99 % of the time with the
    # printed gains (errata E21); the
    # 90 % bound leaves room for the first 3 s only, but fails for any design that works
    assert m["saturated_fraction"] > 0.9
    assert m["max_abs_u_applied"] <= s.plant.voltage_limit
    assert np.max(np.abs(traj.sigma_hat)) < 1e-6  # the blind observer (L B* = 0)


def test_trajectory_shapes_and_timing(short_scenario):
    traj = simulate(short_scenario, gains=lqr_observer_gains(short_scenario.plant,
                                                             short_scenario.disturbance))
    n = round(1.0 / 1e-3) + 1
    assert traj.t.shape == (n,)
    assert traj.x.shape == (n, 5)
    assert traj.eps.shape == (n, 2)
    assert traj.eps_hat.shape == (n, 2)
    assert traj.aleph_hat.shape == (n, 2, 2)
    np.testing.assert_allclose(np.diff(traj.t), 1e-3, rtol=1e-9)
    np.testing.assert_array_equal(traj.x[0], short_scenario.simulation.x0)
    assert np.all(np.abs(traj.applied) <= 1.0)
    np.testing.assert_allclose(traj.applied, np.clip(traj.u + traj.sigma, -1, 1), atol=1e-12)


def test_divergence_stops_with_time_state_and_finite_partial_trajectory(short_scenario):
    s = with_sim(short_scenario, divergence_limit=10.0)  # |x2| reaches ~25 rad/s in 0.1 s
    with pytest.raises(SimulationError, match=r"diverged at t = .* s") as info:
        simulate(s, gains=lqr_observer_gains(s.plant, s.disturbance))
    err = info.value
    assert 0.0 < err.time < 1.0
    assert max(abs(v) for v in err.state) >= 10.0
    assert err.trajectory is not None
    assert np.all(np.isfinite(err.trajectory.x))
    assert err.trajectory.t[-1] < err.time


class _NanEngine(ReferenceEngine):
    """Reference engine that produces NaN after 0.2 s (a broken physics step)."""

    def step(self, v):
        super().step(v)
        self._n = getattr(self, "_n", 0) + 1
        if self._n > 2000:
            self._x[1] = float("nan")


def test_non_finite_state_is_divergence_not_a_result(short_scenario):
    s = short_scenario
    engine = _NanEngine(make_plant(s.plant), s.simulation.dt)
    with pytest.raises(SimulationError, match="non-finite"):
        simulate(s, gains=lqr_observer_gains(s.plant, s.disturbance), engine=engine)


def test_settling_time_and_integral_metrics_on_known_signals():
    t = np.linspace(0, 10, 10001)
    e = np.where(t < 4.0, 1.0, 0.0)
    assert settling_time(t, e, 0.5) == pytest.approx(4.0, abs=1e-3)
    assert settling_time(t, np.ones_like(t), 0.5) is None

    class T:
        pass

    tr = T()
    tr.t, tr.x = t, np.zeros((t.size, 5))
    tr.x[:, 0] = 25.0 - np.exp(-t)  # e = -exp(-t)
    tr.y_d = np.full(t.size, 25.0)
    tr.error = tr.x[:, 0] - tr.y_d
    tr.applied = tr.u = np.zeros(t.size)
    tr.sigma = tr.sigma_hat = np.zeros(t.size)
    m = summarize(tr, limit=1.0)
    assert m["iae"] == pytest.approx(1 - np.exp(-10), rel=1e-6)
    assert m["ise"] == pytest.approx((1 - np.exp(-20)) / 2, rel=1e-6)
    assert m["itae"] == pytest.approx(1 - 11 * np.exp(-10), rel=1e-5)
    assert m["settling_time"] == pytest.approx(-np.log(0.5), abs=1e-3)  # |e| < 2 % of 25


def test_streamed_chunks_concatenate_to_the_trajectory(short_scenario):
    chunks = []
    traj = simulate(short_scenario, gains=lqr_observer_gains(short_scenario.plant,
                                                             short_scenario.disturbance),
                    on_chunk=chunks.append, chunk_size=300)
    assert [c["t"].size for c in chunks] == [300, 300, 300, 101]
    for name, full in traj.arrays().items():
        np.testing.assert_array_equal(np.concatenate([c[name] for c in chunks]), full)
