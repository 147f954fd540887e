"""The sampled reference (twin.control.reference) and the seam through both loops."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import lqr_observer_gains, with_sim

from twin.config import ReferenceParams, load_scenario
from twin.control.controller import DobcController, dobc_coefficients
from twin.control.reference import (
    REF_FF,
    REF_R,
    REF_STATE,
    REF_WIDTH,
    SampledReference,
    ramp_reference,
    reference_value,
    sample_reference,
    step_reference,
)
from twin.errors import ConfigError
from twin.plant.model import make_plant
from twin.sim.simulate import simulate
from twin.sim.trajectory import realize_reference


def test_ramp_table_equals_reference_value_bit_for_bit():
    T = 1e-4
    ref = ramp_reference(2.0, 25.0, 1.0, T)
    want = [reference_value(j * T, 2.0, 25.0, 1.0) for j in range(ref.n_samples + 5)]
    got = ref.r.tolist() + [ref.r[-1]] * 5  # held after the last row
    assert got == want
    assert ref.r[-1] == 25.0
    assert ref.r[-2] < 25.0
    assert ref.r_dot[0] == 1.0
    assert ref.r_dot[-1] == 0.0


def test_a_ramp_longer_than_the_run_is_sampled_only_while_the_run_lasts():
    """A slow ramp to a far y_d (1e6 rad at 1e-3 rad/s: 1e13 samples) in a 1 s run.

    Unbounded, the table would not fit in memory (a property test met 23 GB); capped at the
    run's samples, every row the run reads is the uncapped ramp's, and end_time is the ramp's.
    """
    T = 1e-4
    capped = ramp_reference(2.0, 1e6, 1e-3, T, n_max=10_001)
    assert capped.n_samples == 10_001
    want = [reference_value(j * T, 2.0, 1e6, 1e-3) for j in range(0, 10_001, 997)]
    assert capped.r[::997].tolist() == want
    assert capped.r_dot[-1] == 1e-3  # still moving when the run ends
    assert capped.info["end_time"] == pytest.approx((1e6 - 2.0) / 1e-3, rel=1e-12)
    # a cap the ramp ends within changes nothing, end_time included
    full = ramp_reference(2.0, 25.0, 1.0, T)
    same = ramp_reference(2.0, 25.0, 1.0, T, n_max=full.n_samples + 10)
    assert np.array_equal(full.table(), same.table())
    assert full.info == same.info
    cut = ramp_reference(2.0, 25.0, 1.0, T, n_max=1000)
    assert np.array_equal(cut.table(), full.table()[:1000])
    assert cut.info["end_time"] == full.info["end_time"]
    # through a scenario: the rows follow the run's length, not the ramp's
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, reference=dataclasses.replace(s.reference, kind="ramp", y_d=1e6,
                                                             ramp_rate=1e-3))
    s = with_sim(s, duration=0.5)
    ref = realize_reference(s)
    assert ref.n_samples <= s.simulation.n_steps // s.simulation.control_steps + 1


def test_downward_ramp_and_the_step():
    down = ramp_reference(5.0, -1.0, 2.0, 1e-3)
    assert down.r_dot[0] == -2.0
    assert down.r[1] == pytest.approx(5.0 - 2e-3, abs=1e-15)  # one sample down at 2 rad/s
    step = step_reference(25.0, 1e-4)
    assert step.n_samples == 1
    assert step.table()[0, REF_R] == 25.0
    assert step.table()[0, REF_STATE:REF_STATE + 5].tolist() == [25.0, 0.0, 25.0, 0.0, 0.0]
    assert ramp_reference(2.0, 25.0, 0.0, 1e-4).kind == "step"  # rate 0 is the step


def test_table_layout_and_shape_checks():
    ref = ramp_reference(0.0, 1.0, 1.0, 0.1)
    tab = ref.table()
    assert tab.shape == (ref.n_samples, REF_WIDTH)
    assert tab.flags.c_contiguous
    assert np.array_equal(tab[:, REF_FF], np.zeros(ref.n_samples))
    with pytest.raises(ConfigError, match="r_dot must have shape"):
        SampledReference(kind="x", period=0.1, r=np.zeros(3), r_dot=np.zeros(2),
                         r_ddot=np.zeros(3), state=np.zeros((3, 5)), feedforward=np.zeros(3))


def test_scenario_kinds_dispatch():
    s = load_scenario("paper-ah")
    plant = make_plant(s.plant)
    step = dataclasses.replace(s, reference=dataclasses.replace(s.reference, kind="step"))
    assert realize_reference(step, plant).kind == "step"
    ramp = realize_reference(dataclasses.replace(
        s, reference=dataclasses.replace(s.reference, kind="ramp")), plant)
    assert ramp.kind == "ramp"
    assert ramp.r[0] == s.simulation.x0[0]
    with pytest.raises(ConfigError, match=r"reference\.kind must be one of"):
        sample_reference(dataclasses.replace(ReferenceParams(), kind="nope"), x0=[0.0] * 5,
                         period=1e-4, n_samples=10, plant=plant)


def _custom_reference(s):
    """A reference no builder makes: a ramp with a state x2 reference and a feedforward."""
    ramp = ramp_reference(s.simulation.x0[0], s.reference.y_d, 1.0, s.simulation.control_period)
    state = ramp.state.copy()
    state[:, 1] = ramp.r_dot
    ff = 0.05 * np.sin(np.arange(ramp.n_samples) * 1e-3)
    return dataclasses.replace(ramp, kind="custom", state=state, feedforward=ff)


def test_the_table_drives_the_law_of_eq10():
    s = with_sim(load_scenario("paper-ah"), duration=0.5)
    gains = lqr_observer_gains(s.plant, s.disturbance)
    co = dobc_coefficients(make_plant(s.plant), gains, s.controller.observer, s.reference,
                           s.simulation.control_period)
    ref = _custom_reference(s)
    plain = DobcController(co, gains.design_model.order)
    custom = DobcController(co, gains.design_model.order, reference_samples=ref)
    x = list(s.simulation.x0)
    u_plain, u_custom = plain.sample(x), custom.sample(x)
    # first sample: same r, so the difference is K_2 (0 - ṙ_0) + v_ff,0 = -K_2·1 + 0
    assert u_custom - u_plain == pytest.approx(-gains.K[1] * 1.0, rel=1e-12)


def test_a_given_reference_runs_identically_on_both_loops():
    pytest.importorskip("numba", reason="the compiled path needs numba (twin[fast])")
    s = with_sim(load_scenario("paper-ah"), duration=1.0)
    gains = lqr_observer_gains(s.plant, s.disturbance)
    co = dobc_coefficients(make_plant(s.plant), gains, s.controller.observer, s.reference,
                           s.simulation.control_period)
    ref = _custom_reference(s)
    ctl = DobcController(co, gains.design_model.order, reference_samples=ref)
    py = simulate(s, gains=gains, controller=ctl, fast=False)
    for engine in ("reference", "mujoco"):
        fa = simulate(with_sim(s, engine=engine), gains=gains, controller=ctl, fast=True)
        assert fa.extras["path"] == "compiled"
        if engine == "reference":
            # bit-identical: same IEEE operations in the same order (see tests/test_fast.py)
            assert np.array_equal(fa.x, py.x)
            assert np.array_equal(fa.u, py.u)
        assert np.array_equal(fa.reference, np.asarray(ref.at(fa.t)))
    # negative control: the plain ramp (no x2 reference, no feedforward) differs
    plain = simulate(s, gains=gains, fast=False)
    assert np.max(np.abs(plain.u - py.u)) > 1e-3


# ----------------------------------------------------------------------------------------
# the planned reference
# ----------------------------------------------------------------------------------------
#: Margin on the plan's own limits: the convex solve meets |v| <= v_limit to its
#: feasibility tolerance (~1e-9 relative on the scaled problem); 1e-7 V / rad/s is far
#: below any physical effect and far above that round-off.
PLAN_LIMIT_TOL = 1e-7


@pytest.mark.parametrize("case", ["ah", "itw", "wn"])
def test_shipped_scenarios_track_a_shipped_plan_inside_its_limits(case):
    s = load_scenario(f"paper-{case}")
    assert s.reference.kind == "planned"  # the shipped default
    ref = realize_reference(s)
    assert ref.kind == "planned"
    assert ref.info["source"] == "shipped"  # no solve: scripts/ship_plans.py wrote it
    # every control sample inside the margined limits the plan was solved under
    assert np.max(np.abs(ref.feedforward)) <= ref.info["v_limit"] + PLAN_LIMIT_TOL
    assert ref.info["v_limit"] == pytest.approx(s.reference.voltage_margin * 1.0)
    assert np.max(np.abs(ref.r_dot)) <= ref.info["x2_limit"] + PLAN_LIMIT_TOL
    assert np.array_equal(ref.r_dot, ref.state[:, 1])
    # it starts at x0 and ends at rest at y_d (the table then holds its last row)
    assert np.allclose(ref.state[0], s.simulation.x0, atol=1e-9)  # solver equality accuracy
    assert ref.r[-1] == pytest.approx(s.reference.y_d, abs=1e-7)
    assert ref.n_samples == round(ref.info["horizon"] / s.simulation.control_period) + 1
    # the horizon is horizon_factor times the bound, on the planning grid
    assert ref.info["horizon"] == pytest.approx(
        s.reference.horizon_factor * ref.info["min_time_bound"], abs=s.reference.planning_dt)


def test_a_planned_reference_on_a_plant_that_cannot_hold_the_link_is_one_clear_error():
    from twin.config import PlantParams

    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, plant=PlantParams.for_variant("paper"))
    with pytest.raises(ConfigError, match=r"holds the link .* \(reference\.kind = .planned.;"):
        realize_reference(s)
