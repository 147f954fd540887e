"""``twin bench``: the promised rows and files (structure only; benchmarks never assert times)."""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import pytest

pytest.importorskip("numba", reason="twin bench measures the compiled paths (twin[fast])")

from twin.cli import main
from twin.config import load_scenario
from twin.studies import bench

PROMISED = ("bare mj_step (C loop)", "bare mj_step (Python loop)",
            "mujoco closed loop, python", "mujoco closed loop, compiled",
            "reference closed loop, python", "reference closed loop, compiled",
            "reference closed loop, compiled, sensors on",
            "reference batch N=1000, 1 thread", "reference batch N=1000, 2 threads",
            "synthesis time", "Rerun save overhead")


@pytest.mark.slow  # 15-40 s: keeps the default suite near 5 min; CI runs it (pytest -m slow)
def test_bench_quick_writes_bench_json_with_the_promised_rows(tmp_path, capsys):
    assert main(["bench", "--quick", "--quiet", "--out", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "bench.json").read_text())
    assert report["format"] == "twin-bench/1"
    assert report["quick"] is True
    rows = {r["name"]: r for r in report["rows"]}
    for name in PROMISED:
        assert name in rows, name
    assert any(n.startswith("mujoco batch") and "mujoco.batch" in n for n in rows)
    assert any(n.startswith("campaign, ") for n in rows)
    for row in report["rows"]:
        if row.get("available") and row.get("unit") == "us/step" and "error" not in row:
            assert math.isfinite(row["us_per_step"])
            assert row["us_per_step"] > 0.0
        elif not row.get("available"):
            assert row["reason"]
    assert set(report["jit"]) >= {"cold", "cached", "this_process_s"}
    assert report["jit"]["cold"] == {"skipped": "--quick"}
    for key in ("mujoco_compiled_ratio_to_bare", "reference_batch_msteps_per_s_1_thread",
                "sensor_cost_compiled"):
        assert math.isfinite(report["acceptance"][key])
    # the sensors-on row is paired with the sensors-off one: its cost is their ratio, minus 1
    on = rows["reference closed loop, compiled, sensors on"]
    off = rows["reference closed loop, compiled"]
    assert len(on["samples"]) == len(off["samples"]) == report["config"]["repeats"]
    assert on["cost_over_sensors_off"] == report["acceptance"]["sensor_cost_compiled"]
    assert min(on["samples"]) / max(off["samples"]) - 1 <= on["cost_over_sensors_off"] \
        <= max(on["samples"]) / min(off["samples"]) - 1
    assert {"cpus", "loadavg_before", "loaded"} <= set(report["machine"])
    out = capsys.readouterr().out
    assert "mujoco closed loop, compiled" in out
    assert "reference closed loop, compiled, sensors on" in out
    assert "% per step on the compiled reference loop (target <= 10 %)" in out
    assert "results written to" in out


def test_optional_rows_say_not_available_when_their_module_is_missing(monkeypatch):
    monkeypatch.setitem(sys.modules, "twin.control.synthesis", None)  # import raises ImportError
    monkeypatch.setitem(sys.modules, "twin.io.recording", None)
    s = load_scenario("paper-ah")
    syn = bench._synthesis_row(s, lambda _m: None)
    rr = bench._rerun_row(s, None, 1, 1.0, lambda _m: None)
    assert (syn["available"], rr["available"]) == (False, False)
    assert "twin.control.synthesis" in syn["reason"]
    assert "twin.io.recording" in rr["reason"]


def test_bench_rejects_bad_repeats(capsys):
    assert main(["bench", "--quick", "--repeats", "0"]) == 2
    assert "--repeats must be >= 1" in capsys.readouterr().err


def test_the_campaign_row_counts_the_campaigns_scenario_steps():
    """End-to-end campaign throughput against the kernel's: counted on the real expansion."""
    cfg = bench.BenchConfig.quick()
    row = bench._campaign_row(cfg, 0.1, lambda _m: None)
    assert row["runs"] == 12  # 3 controllers x 2 disturbances x 2 plants x 1 seed
    n_steps = round(cfg.campaign_duration / 1e-4)  # paper-ah: dt = 1e-4 s
    assert row["scenario_steps"] == 12 * (n_steps + 1)
    assert row["kernel_seconds"] == pytest.approx(row["scenario_steps"] * 0.1e-6)
    assert row["overhead_ratio"] == pytest.approx(row["seconds"] / row["kernel_seconds"])
    assert row["seconds"] > 0.0


def test_rerun_row_saves_a_run_of_at_least_20_s_paired_with_its_loop(monkeypatch):
    """Start-up of the recording must not be measured as overhead: the row lengthens the run."""
    import types

    import numpy as np

    import twin.io.recording as recording
    import twin.sim.simulate as sim

    seen = []

    def fake_simulate(scenario, **_kw):
        seen.append(scenario.simulation.duration)
        wall = 0.5 * len(seen)  # a different loop time each repeat: the ratio must pair them
        return types.SimpleNamespace(t=np.zeros(11), wall_time=wall)

    saved = []
    monkeypatch.setattr(sim, "simulate", fake_simulate)
    monkeypatch.setattr(recording, "save_trajectory", lambda traj, path: saved.append(path))
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=0.2))
    row = bench._rerun_row(s, None, 1, 1.0, lambda _m: None, 3)
    assert seen == [bench.RERUN_DURATION] * 3
    assert bench.RERUN_DURATION >= 20.0
    assert len(saved) == 3
    assert row["simulated_s"] == bench.RERUN_DURATION
    assert row["loop_seconds"] == 1.0  # median of 0.5, 1.0, 1.5
