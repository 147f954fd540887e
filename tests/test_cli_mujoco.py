"""CLI: `twin simulate --engine mujoco|dcmotor` and `twin crosscheck` (short runs)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from helpers import load_npz, lqr_observer_gains

from twin.cli import EXIT_CHECK_FAILED, main
from twin.config import PlantParams, paper_exogenous
from twin.control.gains import gains_to_dict
from twin.plant.model import make_plant
from twin.studies.crosscheck import CASES, mechanical_frequency

pytestmark = pytest.mark.mujoco


@pytest.fixture(scope="module")
def gains_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("gains") / "lqr.json"
    gains = lqr_observer_gains(PlantParams(), paper_exogenous("ah"))
    path.write_text(json.dumps(gains_to_dict(gains)))
    return str(path)


@pytest.mark.parametrize("engine", ["mujoco", "dcmotor"])
def test_simulate_with_mujoco_engines_writes_the_reference_files(tmp_path, gains_file, engine):
    common = ["simulate", "--duration", "0.3", "--gains", gains_file, "--quiet"]
    assert main([*common, "--out", str(tmp_path / "ref")]) == 0
    assert main([*common, "--engine", engine, "--out", str(tmp_path / engine)]) == 0
    names = sorted(p.name for p in (tmp_path / "ref").iterdir())
    assert names == sorted(p.name for p in (tmp_path / engine).iterdir())
    assert "trajectory.npz" in names
    assert "states.png" in names
    summary = json.loads((tmp_path / engine / "summary.json").read_text())
    assert summary["engine"] == engine
    ref = load_npz(tmp_path / "ref" / "trajectory.npz")
    got = load_npz(tmp_path / engine / "trajectory.npz")
    assert set(ref) == set(got)
    # same physics: the acceptance position tolerance (1e-3 rad) holds over the short run
    assert np.max(np.abs(got["x"][:, 0] - ref["x"][:, 0])) <= 1e-3


def test_mujoco_engine_refuses_the_paper_plant_with_one_line(capsys):
    # --reference step: the printed case (the default's planned move is refused on the paper
    # plant before the engine is built: it cannot hold the link at y_d with 1 V)
    assert main(["simulate", "--engine", "mujoco", "--plant", "paper", "--duration", "0.01",
                 "--gains", "paper", "--reference", "step", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "physical plant" in err[0]
    assert "docs/errata.md#e5" in err[0]


@pytest.mark.slow  # 15-40 s: keeps the default suite near 5 min; CI runs it (pytest -m slow)
def test_crosscheck_writes_its_files_and_passes(tmp_path, gains_file):
    out = tmp_path / "cc"
    assert main(["crosscheck", "--gains", gains_file, "--open-duration", "0.2",
                 "--closed-duration", "0.3", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "crosscheck.json").read_text())
    assert report["passed"] is True
    assert report["failures"] == []
    assert set(report["cases"]) == set(CASES)
    pair = report["cases"]["open-chirp"]["pairs"]["reference-vs-mujoco"]["channels"]
    assert set(pair) == {"q", "q_dot", "q_m", "q_m_dot", "i_q", "u"}
    for entry in pair.values():
        assert {"max", "rms", "tolerance", "pass", "reason"} <= set(entry)
    # velocity tolerance = ω_max · 1e-3 rad, ω_max the fastest mechanical mode
    assert pair["q_dot"]["tolerance"] == pytest.approx(
        mechanical_frequency(make_plant(PlantParams())) * 1e-3)
    dq = report["cases"]["open-step"]["pairs"]["mujoco-vs-mujoco-dq"]["channels"]
    assert 0.0 < dq["i_d"]["max"] <= dq["i_d"]["tolerance"]
    for case in CASES:
        assert (out / f"crosscheck-{case}.png").stat().st_size > 0
        assert (out / f"crosscheck-{case}-diff.png").stat().st_size > 0
    arrays = load_npz(out / "crosscheck.npz")
    assert arrays["closed/mujoco/x"].shape == arrays["closed/reference/x"].shape


def test_crosscheck_fails_with_exit_5_when_dt_is_too_coarse(tmp_path, gains_file, capsys):
    """Negative control: at dt = 1e-3 the Euler engine's first-order error is ~10x larger."""
    out = tmp_path / "coarse"
    code = main(["crosscheck", "--gains", gains_file, "--dt", "1e-3", "--control-period",
                 "1e-3", "--open-duration", "0.5", "--cases", "open-step", "--out", str(out),
                 "--quiet", "--no-plots"])
    assert code == EXIT_CHECK_FAILED
    report = json.loads((out / "crosscheck.json").read_text())
    assert report["passed"] is False
    assert "open-step/reference-vs-mujoco/q" in report["failures"]
    assert "crosscheck failed" in capsys.readouterr().err


def test_crosscheck_rejects_engine_and_duration_flags(capsys):
    assert main(["crosscheck", "--engine", "mujoco"]) == 2
    assert "unrecognized arguments: --engine" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["crosscheck", "--help"])
    listed = capsys.readouterr().out
    assert "--engine" not in listed  # --help lists only the flags it accepts
    assert "--duration" not in listed  # (--open-duration and --closed-duration are its own)
    assert main(["crosscheck", "--plant", "paper", "--gains", "paper", "--cases",
                 "open-step"]) == 2
    assert "physical plant" in capsys.readouterr().err


def test_first_order_verdict_rejects_a_difference_that_does_not_shrink_with_dt():
    from twin.studies.crosscheck import _first_order

    assert _first_order(0.05, {"max": 0.025})["pass"] is True  # O(h): halves with dt
    assert _first_order(0.05, {"max": 0.049})["pass"] is False  # O(1): refinement is useless
    assert _first_order(0.05, {"max": 0.005})["pass"] is False  # faster than O(h): not the model


@pytest.mark.slow  # ~80 s (nine closed-loop runs of 10 s, three of them at dt/2)
def test_default_crosscheck_passes_with_the_shipped_gains(tmp_path):
    """The shipped design feeds the dcmotor's O(h) current error back: checked by its order,
    and the closed case's current edge at the saturation exit by the exit's timing."""
    from twin.studies.crosscheck import EVENT_SHIFT_RATIO, FIRST_ORDER_RATIO

    assert main(["crosscheck", "--no-plots", "--quiet", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "crosscheck.json").read_text())
    checked = [(case, pair, ch, e) for case, c in report["cases"].items()
               for pair, p in c["pairs"].items() for ch, e in p["channels"].items()
               if "first_order_ratio" in e]
    assert checked  # the convergence path was exercised
    lo, hi = FIRST_ORDER_RATIO
    for case, pair, ch, e in checked:
        if "event_shift_ratio" in e:  # passed by the timing of the saturation switch
            assert EVENT_SHIFT_RATIO[0] <= e["event_shift_ratio"] <= EVENT_SHIFT_RATIO[1]
            assert e["event_aligned_max"] <= e["tolerance"]
        else:
            assert lo <= e["first_order_ratio"] <= hi, (case, pair, ch)
    # the closed case's i_q edge moves with the saturation exit: the max |difference| does
    # not halve with dt, the exit instant does (the open finding this test recorded as xfail)
    closed = report["cases"]["closed"]["pairs"]["reference-vs-dcmotor"]["channels"]["i_q"]
    assert closed["first_order_ratio"] < lo
    assert closed["pass"]
    assert closed["event_shift_s"] > closed["event_shift_at_half_dt_s"] > 0


def test_the_closed_case_leaves_saturation():
    """The closed case exercises the feedback: saturated at first, linear before its end."""
    from twin.config import load_scenario
    from twin.sim.metrics import saturated_mask
    from twin.sim.simulate import simulate
    from twin.studies.crosscheck import _closed_scenario

    s = _closed_scenario(load_scenario("paper-ah"), "closed", 10.0)
    traj = simulate(s)
    sat = saturated_mask(traj.applied, s.plant.voltage_limit)
    assert sat[:100].all()  # it starts saturated (0.1 s)
    # ... and the last 20 % of the run (2 s) is in the linear range: the feedback acts
    assert not sat[traj.t >= 8.0].any()
