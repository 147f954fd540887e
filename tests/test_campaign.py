"""Campaigns: expansion, model error, divergence, resume, executors, files and bad configs."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import lqr_observer_gains

from twin.cli import main
from twin.config import PlantParams, paper_exogenous
from twin.control.baselines import PidController
from twin.control.controller import dobc_coefficients
from twin.control.gains import gains_to_dict
from twin.errors import ConfigError
from twin.io import write_json
from twin.plant.model import make_plant
from twin.sim.metrics import summarize
from twin.sim.simulate import simulate
from twin.studies.campaign import (
    COLUMN_NAMES,
    DETERMINISTIC_COLUMNS,
    PARTS_DIR,
    DaskExecutor,
    LocalExecutor,
    ParameterErrors,
    controller_for,
    error_sets,
    execute_run,
    expand,
    load_campaign,
    load_rows,
    run_campaign,
    run_id,
    success_by_error,
    summary_table,
    write_results,
)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def gains_file(tmp_path_factory):
    """A working DOBC design for the default plant (the shipped gains may not exist yet)."""
    path = tmp_path_factory.mktemp("gains") / "gains.json"
    write_json(path, gains_to_dict(lqr_observer_gains(PlantParams(), paper_exogenous("ah"))))
    return path


TINY = """
name = "tiny-test"
scenario = "paper-ah"
gains = "{gains}"
controllers = {controllers}
seeds = {seeds}
batch_size = {batch_size}
{top}
[simulation]
duration = {duration}
{simulation}
[disturbances.ah]
kind = "ah"
[disturbances.noise]
kind = "noise"
std = 0.2
bandwidth_hz = 5.0
{tables}
"""


def write_config(tmp_path, gains_file, *, name="campaign.toml", duration=0.3, batch_size=2,
                 controllers='["dobc", "pid"]', seeds="[0, 1]", top="", simulation="",
                 tables="") -> Path:
    """The tiny campaign (2 controllers x 2 disturbances x 2 seeds) with optional additions."""
    path = tmp_path / name
    path.write_text(TINY.format(gains=gains_file, duration=duration, batch_size=batch_size,
                                controllers=controllers, seeds=seeds, top=top,
                                simulation=simulation, tables=tables), encoding="utf-8")
    return path


def deterministic(rows):
    return [{c: r[c] for c in DETERMINISTIC_COLUMNS} for r in rows]


# ----------------------------------------------------------------------------------------
# expansion and run ids
# ----------------------------------------------------------------------------------------
def test_tiny_campaign_expands_to_the_product_with_unique_stable_ids(tmp_path, gains_file):
    spec = load_campaign(write_config(tmp_path, gains_file))
    runs = expand(spec)
    assert len(runs) == 2 * 2 * 2
    assert {(r.controller, r.disturbance, r.seed) for r in runs} == {
        (c, d, s) for c in ("dobc", "pid") for d in ("ah", "noise") for s in (0, 1)}
    assert len({r.run_id for r in runs}) == len(runs)
    # the same inputs give the same ids; a renamed campaign or another batch size too
    again = expand(dataclasses.replace(spec, name="renamed", batch_size=5))
    assert [r.run_id for r in again] == [r.run_id for r in runs]
    # negative control: any input that changes the result changes the id
    longer = expand(load_campaign(write_config(tmp_path, gains_file, duration=0.4)))
    assert not {r.run_id for r in longer} & {r.run_id for r in runs}


@pytest.mark.parametrize("campaign", ["robustness", "sensitivity", "tracking", "unmatched"])
def test_run_ids_are_the_hash_of_the_whole_payload_serialised_at_once(campaign):
    """expand() assembles each id's JSON from texts serialised once per design; the text
    must be exactly the serialisation of the whole payload (so the ids of earlier campaign
    folders stay), which is computed here the plain way for every run."""
    import hashlib

    from twin.studies.campaign import RUN_ID_FORMAT, RUN_ID_LENGTH
    from twin.studies.campaign.expansion import _design_text, _gains_text, _payload_text

    spec = load_campaign(campaign)
    runs = expand(spec)
    gains = json.loads(_gains_text(spec.gains))
    for r in runs:
        payload = {"format": RUN_ID_FORMAT, "controller": r.controller,
                   "design": json.loads(_design_text(r.design)),
                   "errors": sorted([p, d] for p, d in r.error_set.errors if d != 0.0),
                   "gains": gains}
        whole = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
        assert _payload_text(r.controller, _design_text(r.design), r.error_set,
                             _gains_text(spec.gains)) == whole
        assert r.run_id == hashlib.sha256(whole.encode()).hexdigest()[:RUN_ID_LENGTH]
        assert r.run_id == run_id(r.controller, r.design, r.error_set, spec.gains)
    assert len({r.run_id for r in runs}) == len(runs)


def test_random_parameter_errors_are_seeded_and_within_the_magnitude():
    errors = ParameterErrors(random=5, magnitude=0.2, nominal=True, levels=(-0.2, 0.2))
    a = error_sets(errors, np.random.default_rng(7))
    b = error_sets(errors, np.random.default_rng(7))
    c = error_sets(errors, np.random.default_rng(8))
    assert a == b
    assert [s.errors for s in a[13:]] != [s.errors for s in c[13:]]  # another seed differs
    assert [s.label for s in a[:4]] == ["nominal", "K-20%", "K+20%", "F-20%"]
    assert len(a) == 1 + 6 * 2 + 5
    draws = np.array([[d for _, d in s.errors] for s in a[13:]])
    assert draws.shape == (5, 6)
    assert np.all(np.abs(draws) <= 0.2)
    assert np.ptp(draws) > 0.1  # really spread over the interval, not a constant


# ----------------------------------------------------------------------------------------
# model error: only the simulated plant is perturbed
# ----------------------------------------------------------------------------------------
def test_parameter_errors_perturb_only_the_simulated_plant_not_the_controller(tmp_path,
                                                                              gains_file):
    tables = """
[parameter_errors]
parameters = ["spring_stiffness", "resistance"]
nominal = true
levels = [0.2]
"""
    spec = load_campaign(write_config(tmp_path, gains_file, duration=2.0, tables=tables))
    runs = {(r.controller, r.disturbance, r.seed, r.error_set.label): r for r in expand(spec)}
    nominal = PlantParams()
    stiff = runs["dobc", "ah", 0, "K+20%"]
    assert stiff.simulated.plant.spring_stiffness == pytest.approx(1.2 * 1.15, rel=1e-15)
    assert stiff.simulated.plant.resistance == nominal.resistance
    assert stiff.design.plant == nominal

    # the DOBC's coefficients come from the nominal plant (R_s enters them through L A*:
    # this design's L has only an i_q column, so K does not) ...
    resist = runs["dobc", "ah", 0, "R_s+20%"]
    ctl = controller_for(resist)
    args = (resist.gains, resist.design.controller.observer, resist.design.reference,
            resist.design.simulation.control_period)
    c = resist.design.controller
    aw = {"anti_windup": c.anti_windup, "tracking_time": c.tracking_time}
    assert ctl.co == dobc_coefficients(make_plant(nominal), *args, **aw)
    # ... and a controller built on the perturbed plant would differ (negative control)
    assert ctl.co != dobc_coefficients(make_plant(resist.simulated.plant), *args, **aw)

    # PID is tuned on the nominal rigid-body model (at the shipped fair crossover); R_s
    # enters its tuning
    from twin.control.baselines import fair_tuning

    w = fair_tuning()["pid"]["crossover"]
    slow = runs["pid", "ah", 0, "R_s+20%"]
    assert controller_for(slow).kp == PidController.tuned(slow.design, w).kp
    assert controller_for(slow).kp != PidController.tuned(slow.simulated, w).kp

    # the recorded row is the nominal design run on the perturbed plant ...
    for run in (stiff, resist):
        row = execute_run(run)
        direct = summarize(simulate(run.simulated, gains=run.gains, controller=controller_for(run)))
        assert row["iae"] == direct["iae"]
        # ... which differs from the nominal plant's run (the plant really is perturbed)
        assert row["iae"] != execute_run(runs["dobc", "ah", 0, "nominal"])["iae"]
    # ... and from a controller redesigned for the perturbed plant
    redesigned = dataclasses.replace(resist, design=resist.simulated)
    assert execute_run(resist)["iae"] != execute_run(redesigned)["iae"]


# ----------------------------------------------------------------------------------------
# diverged and rejected runs are rows
# ----------------------------------------------------------------------------------------
def test_diverged_and_rejected_runs_are_recorded_not_dropped(tmp_path, gains_file):
    # x0 stretches the spring by 5 rad: |q̇| peaks near 25 rad/s within 0.1 s, beyond 10
    tables = """
[parameter_errors]
parameters = ["resistance"]
nominal = true
levels = [1.0]   # R_s doubled: stall torque 0.405 N·m < m·g·l = 0.407 N·m, no valid plant
"""
    cfg = write_config(tmp_path, gains_file, simulation="divergence_limit = 10.0",
                       tables=tables)
    result = run_campaign(load_campaign(cfg), tmp_path / "out",
                          executor=LocalExecutor(workers=1))
    assert len(result.rows) == 16
    diverged = [r for r in result.rows if r["error_set"] == "nominal"]
    rejected = [r for r in result.rows if r["error_set"] == "R_s+100%"]
    assert len(diverged) == len(rejected) == 8
    for r in diverged:
        assert (r["status"], r["diverged"], r["success"]) == ("diverged", True, False)
        assert "diverged at t =" in r["error"]
        assert 0.0 < r["simulated_s"] < 0.3
        assert r["iae"] is None
    for r in rejected:
        assert (r["status"], r["diverged"], r["success"]) == ("rejected", False, False)
        assert "stall torque" in r["error"]
    write_results(tmp_path / "out", result)
    summary = (tmp_path / "out" / "summary.md").read_text(encoding="utf-8")
    assert "diverged 8, rejected plants 8" in summary


# ----------------------------------------------------------------------------------------
# executors and resume
# ----------------------------------------------------------------------------------------
@pytest.mark.slow  # ~15 s (a Dask LocalCluster starts); the real-cluster test is slow too
def test_local_pool_and_dask_local_cluster_give_identical_rows(tmp_path, gains_file):
    spec = load_campaign(write_config(tmp_path, gains_file))
    serial = run_campaign(spec, tmp_path / "serial", executor=LocalExecutor(workers=1))
    pool = run_campaign(spec, tmp_path / "pool", executor=LocalExecutor(workers=2))
    dask = run_campaign(spec, tmp_path / "dask", executor=DaskExecutor(workers=2))
    assert [r["run_id"] for r in pool.rows] == [r.run_id for r in expand(spec)]
    assert deterministic(pool.rows) == deterministic(dask.rows) == deterministic(serial.rows)
    assert all(r["status"] == "ok" for r in pool.rows)
    # the seeds are real: noise realisations differ, the deterministic AH runs do not
    by = {(r["controller"], r["disturbance"], r["seed"]): r for r in pool.rows}
    assert by["dobc", "noise", 0]["iae"] != by["dobc", "noise", 1]["iae"]
    assert by["dobc", "ah", 0]["iae"] == by["dobc", "ah", 1]["iae"]


class InterruptError(Exception):
    """Stands for a crash or Ctrl-C after the first batch."""


def test_resume_after_an_interrupt_redoes_nothing_and_loses_nothing(tmp_path, gains_file):
    spec = load_campaign(write_config(tmp_path, gains_file))
    out = tmp_path / "out"

    def crash(_path):
        raise InterruptError

    with pytest.raises(InterruptError):
        run_campaign(spec, out, executor=LocalExecutor(workers=1), on_batch=crash)
    first = load_rows(out / PARTS_DIR)
    assert len(first) == spec.batch_size  # the batch written before the crash survived
    assert not (out / "results.csv").exists()

    new_parts = []
    resumed = run_campaign(spec, out, executor=LocalExecutor(workers=1),
                           on_batch=new_parts.append)
    assert resumed.executed == 8 - spec.batch_size  # finished runs were not redone
    assert [s["executed"] for s in resumed.sessions] == [spec.batch_size, 8 - spec.batch_size]
    assert resumed.total_wall_time > resumed.wall_time  # the interrupted call is counted
    for part in new_parts:
        ids = {json.loads(line)["run_id"] for line in part.read_text().splitlines()}
        assert not ids & set(first)
    ids = [r["run_id"] for r in resumed.rows]
    assert sorted(ids) == sorted(r.run_id for r in expand(spec))  # no duplicate, none lost
    for r in resumed.rows:
        if r["run_id"] in first:
            assert r == {**first[r["run_id"]], "index": r["index"]}  # kept, not recomputed
    fresh = run_campaign(spec, tmp_path / "fresh", executor=LocalExecutor(workers=1))
    assert deterministic(resumed.rows) == deterministic(fresh.rows)


def test_a_killed_campaign_resumes_to_the_complete_result(tmp_path, gains_file):
    cfg = write_config(tmp_path, gains_file, duration=1.0, batch_size=1)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get(
        "PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "twin.cli", "campaign", "--config",
                             str(cfg), "--out", str(out), "--workers", "1", "--quiet",
                             "--no-plots"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    parts = out / PARTS_DIR
    deadline = time.monotonic() + 60.0
    while (time.monotonic() < deadline and proc.poll() is None
           and not (parts.is_dir() and any(parts.glob("part-*")))):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = {p.name: p.read_bytes() for p in parts.glob("part-*")}
    assert 1 <= len(before) < 8, "the kill must land between the first and the last batch"
    assert main(["campaign", "--config", str(cfg), "--out", str(out), "--workers", "1",
                 "--quiet", "--no-plots"]) == 0
    for name, data in before.items():
        assert (parts / name).read_bytes() == data  # finished batches untouched
    rows = (out / "results.csv").read_text().splitlines()[1:]
    ids = [line.split(",")[0] for line in rows]
    assert sorted(ids) == sorted(r.run_id for r in expand(load_campaign(cfg)))


def test_resume_refuses_an_out_folder_of_another_campaign(tmp_path, gains_file, capsys):
    out = tmp_path / "out"
    a = write_config(tmp_path, gains_file, name="a.toml")
    b = write_config(tmp_path, gains_file, name="b.toml", duration=0.2)
    assert main(["campaign", "--config", str(a), "--out", str(out), "--workers", "1",
                 "--quiet", "--no-plots"]) == 0
    capsys.readouterr()
    assert main(["campaign", "--config", str(b), "--out", str(out), "--workers", "1",
                 "--quiet", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "must hold this campaign to resume it" in err[0]


# ----------------------------------------------------------------------------------------
# files, tables, acceptance
# ----------------------------------------------------------------------------------------
def test_cli_writes_results_summary_and_plots(tmp_path, gains_file, capsys):
    pyarrow_parquet = pytest.importorskip("pyarrow.parquet")
    tables = """
[parameter_errors]
parameters = ["inductance"]
levels = [-0.2, 0.2]
"""
    cfg = write_config(tmp_path, gains_file, tables=tables)
    out = tmp_path / "out"
    assert main(["campaign", "--config", str(cfg), "--out", str(out), "--workers", "1",
                 "--quiet"]) == 0
    for name in ("results.csv", "results.parquet", "summary.md", "campaign.json",
                 "boxplots.png", "success-vs-error.png", "success-by-error-set.png"):
        assert (out / name).stat().st_size > 0, name
    table = pyarrow_parquet.read_table(out / "results.parquet").to_pylist()
    assert [list(r) for r in table] == [list(COLUMN_NAMES)] * 24
    assert [r["error_inductance"] for r in table[::8]] == pytest.approx([0.0, -0.2, 0.2])
    csv_ids = [line.split(",")[0] for line in
               (out / "results.csv").read_text().splitlines()[1:]]
    assert csv_ids == [r["run_id"] for r in table]
    summary = (out / "summary.md").read_text(encoding="utf-8")
    assert "| dobc | ah | voltage | 6 |" in summary  # 3 plants x 2 seeds
    assert "| pid | noise | voltage | 6 |" in summary
    assert "runs: 24 (ok 24" in summary


def test_summary_counts_and_medians():
    def row(controller, status, success, iae, settling, err):
        return {"controller": controller, "disturbance_class": "ah", "status": status,
                "success": success, "iae": iae, "settling_time": settling,
                "error_max_abs": err, **{c: 1.0 for c in (
                    "tail_max_abs_error", "overshoot", "max_abs_x2", "saturated_fraction",
                    "control_energy", "sigma_est_rms_error", "tail_sigma_est_rms_error")}}

    rows = [row("dobc", "ok", True, 1.0, 2.0, 0.0), row("dobc", "ok", False, 3.0, None, 0.1),
            row("dobc", "ok", True, 2.0, 4.0, 0.2), row("dobc", "diverged", False, None, None,
                                                        0.2)]
    (entry,) = summary_table(rows, ("controller",))
    assert (entry["runs"], entry["success"], entry["diverged"]) == (4, 2, 1)
    assert entry["success_rate"] == 0.5
    assert entry["iae"] == 2.0  # median of the finished runs only
    assert entry["settling_time"] == 4.0  # "never settled" counts as +inf: median(2, 4, inf)
    labels, counts = success_by_error(rows, n_bins=2)
    assert labels == ["nominal", "10 %", "20 %"]
    assert counts["dobc"] == [(1, 1), (0, 1), (1, 2)]
    rows += [row("pid", "ok", True, 1.0, 1.0, e) for e in (0.05, 0.15, 0.3)]
    labels, counts = success_by_error(rows, n_bins=2)
    assert labels == ["nominal", "5-15 %", "20-30 %"]  # 5 distinct values in 2 groups: 3 + 2
    assert counts["dobc"] == [(1, 1), (0, 1), (1, 2)]
    assert counts["pid"] == [(0, 0), (2, 2), (1, 1)]


def test_acceptance_below_the_least_success_rate_exits_5(tmp_path, gains_file, capsys):
    # 0.3 s runs cannot reach the target: every success rate is 0
    cfg = write_config(tmp_path, gains_file, tables="[acceptance.min_success_rate]\ndobc = 0.5")
    assert main(["campaign", "--config", str(cfg), "--out", str(tmp_path / "out"),
                 "--workers", "1", "--quiet", "--no-plots"]) == 5
    assert "dobc success rate 0 < 0.5" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------
# bad input: one line, exit 2
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(("change", "match"), [
    ({"top": "colour = 'red'"}, "colour is not a known field"),
    ({"controllers": "['dobc', 'mpc']"}, "controllers must be among"),
    ({"top": "engines = ['bullet']"}, "engines must be among"),
    ({"seeds": "[-1]"}, r"seeds\[\] must be an integer >= 0"),
    ({"top": "sample = 0"}, "sample must be an integer >= 1"),
    ({"simulation": "engine = 'mujoco'"}, "simulation.engine is not a known field"),
    ({"simulation": "dt = -1.0"}, "simulation.dt must be positive"),
    ({"tables": "[disturbances.sine]\nkind = 'sine'\namplitude = 0.5\nfrequncy_hz = 2.0"},
     # the typo is named, with the key it misspells
     r"disturbances.sine.frequncy_hz is not a known field .*did you mean "
     r"disturbances.sine.frequency_hz\?"),
    ({"tables": "[disturbances.gust]\nkind = 'gust'"}, "disturbance.kind must be one of"),
    ({"tables": "[disturbances.ah2]\nkind = 'ah'"}, "campaign runs must differ"),
    ({"tables": "[parameter_errors]\nparameters = ['mass']\nrandom = 2"},
     "parameter_errors.parameters must be among"),
    ({"tables": "[parameter_errors]\nrandom = 2\nmagnitude = 1.5"},
     r"parameter_errors.magnitude must be in \(0, 1\)"),
    ({"tables": "[parameter_errors]\nrandom = 2\nsigma = 0.1"},
     "parameter_errors.sigma is not a known field"),
    ({"tables": "[acceptance.min_success_rate]\nadrc = 0.5"},
     "acceptance.min_success_rate must name a controller"),
])
def test_bad_campaign_config_gives_one_line_and_exit_2(tmp_path, gains_file, capsys, change,
                                                        match):
    cfg = write_config(tmp_path, gains_file, **change)
    with pytest.raises(ConfigError, match=match):
        load_campaign(cfg)
    assert main(["campaign", "--config", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("twin: error:")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("args", "match"), [
    (["--config", "nowhere.toml"], "campaign config must be readable"),
    (["--config", "nonesuch"], "campaign must be one of"),
    (["--address", "tcp://localhost:1"], "--address needs --executor dask"),
    (["--workers", "0"], "--workers must be >= 1"),
])
def test_bad_campaign_flags_give_one_line_and_exit_2(tmp_path, gains_file, capsys, args,
                                                      match):
    cfg = write_config(tmp_path, gains_file)
    argv = ["campaign", "--config", str(cfg), "--out", str(tmp_path / "out"), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert match in err[0]


def test_dask_executor_without_dask_is_one_line(tmp_path, gains_file, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    cfg = write_config(tmp_path, gains_file)
    assert main(["campaign", "--config", str(cfg), "--out", str(tmp_path / "out"),
                 "--executor", "dask"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "needs the optional dask extra" in err[0]


def test_shipped_campaigns_load_and_the_robustness_one_has_200_runs(gains_file):
    spec = load_campaign("robustness", gains=str(gains_file))
    runs = expand(spec)
    assert len(runs) == 200
    assert {r.controller for r in runs} == {"dobc", "k-only", "lqr", "pid", "adrc"}
    assert len({r.error_set.label for r in runs}) == 5
    assert max(r.error_set.max_abs for r in runs) <= 0.2
    assert all(math.isclose(r.design.simulation.duration, 60.0) for r in runs)
    assert len(expand(load_campaign("tiny", gains=str(gains_file)))) == 8
    # without the override they use the shipped synthesized gains
    assert load_campaign("robustness").gains.name == load_campaign("tiny").gains.name == "blmi-ah"


def test_success_by_error_set_counts_each_controller_and_set():
    from twin.studies.campaign import success_by_error_set

    rows = [{"controller": c, "error_set": e, "success": ok}
            for c, e, ok in (("dobc", "nominal", True), ("dobc", "ψ+20%", False),
                             ("dobc", "ψ+20%", True), ("pid", "nominal", False))]
    sets, grid = success_by_error_set(rows)
    assert sets == ["nominal", "ψ+20%"]
    assert grid == {"dobc": [(1, 1), (1, 2)], "pid": [(0, 1), (0, 0)]}


@pytest.mark.mujoco
def test_a_campaign_runs_on_the_mujoco_engine_and_matches_the_reference(tmp_path, gains_file):
    """Same runs on both engines: rows agree to the engines' cross-check accuracy."""
    pytest.importorskip("mujoco")
    cfg = write_config(tmp_path, gains_file, controllers='["dobc", "pid"]', seeds="[0]",
                       top='engines = ["reference", "mujoco"]')
    rows = [execute_run(r) for r in expand(load_campaign(cfg))]
    by = {(r["controller"], r["disturbance"], r["engine"]): r for r in rows}
    assert {r["engine"] for r in rows} == {"reference", "mujoco"}
    assert all(r["status"] == "ok" for r in rows)
    for (ctl, dist, eng), r in by.items():
        if eng == "mujoco":
            ref = by[(ctl, dist, "reference")]
            # twin crosscheck: |Δq| <= 3e-4 rad between the engines over such runs
            assert r["final_abs_error"] == pytest.approx(ref["final_abs_error"], abs=1e-3)
            assert r["max_abs_x2"] == pytest.approx(ref["max_abs_x2"], abs=1e-2)
