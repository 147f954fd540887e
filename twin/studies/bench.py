"""Benchmarks of the twin (``twin bench``): µs per physics step, interleaved repeats, medians.

Every row runs the default scenario (``paper-ah``: consistent plant, dt = 1e-4 s, controller
sampled every physics step, AH disturbance) with a working DOBC design
(:func:`twin.control.baselines.lqr_observer_gains`), in one process. Each repeat runs every row once
(interleaved, so a change in machine load hits all rows alike), after one untimed warm-up
pass; the report keeps the medians, the best runs and every sample. Rows:

``bare mj_step (C loop)``
    ``mj_step(m, d, nstep=n)`` on the compiled path's own model: the limit the MuJoCo closed
    loop is compared with. The *throughput ratio* of a row is bare µs / row µs, taken per
    repeat (the two ran seconds apart, so a change of machine load hits both) and reported
    as the median over repeats; the ratio of the medians and of the best runs are kept too.
``bare mj_step (Python loop)``
    ``n`` Python calls of ``mj_step`` (the limit every other row is compared with).
``mujoco closed loop, python`` / ``compiled``
    :func:`twin.sim.simulate.simulate` on the MuJoCo engine, ``fast=False`` / ``fast=True``; the
    loop's wall time (setup and JIT excluded) per physics step.
``reference closed loop, python`` / ``compiled``
    The same on the reference engine.
``reference closed loop, compiled, sensors on``
    The compiled reference row with ``[sensors]`` on (the default drive: 4096-count
    encoders, 10 mA current noise, one period of latency; the controller sees the
    measurement), run right after it in each repeat: ``sensor_cost`` is on/off − 1 per
    repeat, the median over repeats (target <= :data:`ACCEPT_SENSOR_COST`).
``reference batch N=…, 1 thread`` / ``2 threads``
    :meth:`twin.sim.fast.ReferenceBatch.run` on N scenarios that differ in disturbance (AH with
    random ε(0), band-limited noise with different seeds, sines with random phase), link
    friction (±10 %) and initial state; µs per *scenario*-step.
``mujoco batch N=…, mujoco.batch``
    :func:`twin.sim.fast.simulate_batch` on MuJoCo scenarios: one persistent
    ``mujoco.batch.Batch`` with the native callback, on 2 threads; µs per scenario-step.
``synthesis time``
    :func:`twin.control.synthesis.synthesize` of the default design, seconds (when
    ``twin.control.synthesis`` exists; "not available" otherwise).
``Rerun save overhead``
    :func:`twin.io.recording.save_trajectory` of a compiled MuJoCo run of
    :data:`RERUN_DURATION` simulated seconds (also under ``--quick``: on a 0.2 s run the
    recording's start-up cost dominates and the ratio says nothing about a real run), µs per
    physics step, and the save time over the loop time of the same run, paired per repeat
    in this process (when ``twin.io.recording`` exists).
``campaign, N runs (DOBC, k-only, LQR)``
    :func:`twin.studies.campaign.run_campaign` end to end (expansion, σ2 realisation, the
    compiled batches, metrics, part files, merge) on this process, for the robustness
    campaign's mix (three compiled controllers x AH and noise x nominal and perturbed
    plants), in scenario-steps/s; ``overhead_ratio`` is its wall time over what the
    reference batch kernel (the ``reference batch N=…, 1 thread`` row) needs for the same
    scenario-steps. PID and ADRC (their own compiled loop) are not in this row.
``JIT``
    Compile time of the kernels with an empty numba cache, and load time from the cache,
    each in a fresh interpreter (the cold compile is skipped by ``--quick``); plus what this
    process spent.

Benchmarks measure; they never assert. Acceptance thresholds are reported, not enforced.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin.config import (
    Scenario,
    SensorParams,
    SineParams,
    default_disturbance,
    load_scenario,
    paper_exogenous,
)
from twin.control.baselines import lqr_observer_gains
from twin.errors import ConfigError, TwinError

__all__ = ["BenchConfig", "format_report", "run_bench"]

#: Acceptance levels (reported in bench.json, not enforced).
ACCEPT_MUJOCO_RATIO = 0.8  # compiled MuJoCo closed loop / bare mj_step throughput
ACCEPT_BATCH_MSTEPS = 5.0  # reference batch, N = 1000, one core [M scenario-steps/s]
ACCEPT_SENSOR_COST = 0.10  # compiled reference closed loop, sensors on over off, minus 1
#: Name of the sensors-on row and of the row it is paired with.
SENSORS_ROW = "reference closed loop, compiled, sensors on"
SENSORS_OFF_ROW = "reference closed loop, compiled"

_JIT_SNIPPET = ("import json, time; t = time.perf_counter(); from twin.sim import fast; "
                "s = fast.warm_up(); s['total_s'] = time.perf_counter() - t; print(json.dumps(s))")


@dataclass(frozen=True, slots=True, kw_only=True)
class BenchConfig:
    """Sizes of a benchmark run.

    Attributes
    ----------
    repeats
        Interleaved repeats per row (medians are reported).
    duration
        Simulated time of each single-run row. [s]
    batch_n, batch_duration
        Scenarios and simulated time of each reference batch scenario. [-, s]
    mujoco_batch_n, mujoco_batch_duration
        The same for the MuJoCo batch. [-, s]
    threads
        Threads of the multi-threaded batch rows.
    cold_jit
        Measure the cold compile in a subprocess with an empty cache.
    """

    repeats: int = 5
    duration: float = 2.0
    batch_n: int = 1000
    batch_duration: float = 0.2
    mujoco_batch_n: int = 64
    mujoco_batch_duration: float = 1.0
    threads: int = 2
    cold_jit: bool = True
    campaign_runs: int = 48
    campaign_duration: float = 10.0

    @classmethod
    def quick(cls) -> BenchConfig:
        """A run of a few seconds (for tests and smoke checks)."""
        return cls(repeats=3, duration=0.2, batch_n=1000, batch_duration=0.02,
                   mujoco_batch_n=8, mujoco_batch_duration=0.2, cold_jit=False,
                   campaign_runs=12, campaign_duration=0.2)


def _with_sim(s: Scenario, **changes) -> Scenario:
    return dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, **changes))


def _batch_scenarios(base: Scenario, n: int, duration: float, engine: str,
                     rng: np.random.Generator) -> list[Scenario]:
    """``n`` variations of ``base``: disturbance, seed, link friction, initial state.

    They track the ramp of ``base.reference``: the shipped default plans its move (a convex
    problem, shipped solved for the shipped plant and x0 only), and a plan for every varied
    plant and x0 would time cvxpy, not the kernels.
    """
    base = dataclasses.replace(base, reference=dataclasses.replace(base.reference, kind="ramp"))
    out = []
    noise = default_disturbance("noise")
    for i in range(n):
        kind = i % 3
        if kind == 0:
            dist = paper_exogenous("ah", eps0=tuple(rng.uniform(-1.5, 1.5, 2)))
        elif kind == 1:
            dist = noise
        else:
            dist = SineParams(amplitude=0.3, frequency_hz=float(rng.uniform(0.2, 2.0)),
                              phase=float(rng.uniform(0.0, 6.28)))
        plant = dataclasses.replace(base.plant, link_friction=base.plant.link_friction
                                    * float(rng.uniform(0.9, 1.1)))
        x0 = tuple(np.asarray(base.simulation.x0) + rng.normal(0.0, 0.1, 5) * [1, 1, 1, 1, 0])
        s = dataclasses.replace(base, name=f"bench-{i}", disturbance=dist, plant=plant)
        out.append(_with_sim(s, duration=duration, engine=engine, seed=i, x0=x0))
    return out


def _load() -> list[float] | None:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def _jit_subprocess(cache_dir: str | None) -> dict[str, Any]:
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    done = subprocess.run([sys.executable, "-c", _JIT_SNIPPET], env=env, capture_output=True,
                          text=True, timeout=600, check=False)
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr else "failed"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_bench(config: BenchConfig | None = None, *,
              log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the benchmark rows (module docstring) and return the report (bench.json content)."""
    from twin.sim import fast

    cfg = BenchConfig() if config is None else config
    say = log if log is not None else (lambda _msg: None)
    if not fast.numba_available():
        raise ConfigError("twin bench must have numba installed (pip install 'twin[fast]') to "
                          "measure the compiled paths; it is not")
    import mujoco

    from twin.plant.engines import native
    from twin.plant.model import make_plant
    from twin.sim.simulate import simulate

    started = time.perf_counter()
    load_before = _load()
    base = load_scenario("paper-ah")
    gains = lqr_observer_gains(base.plant, base.disturbance)
    plant = make_plant(base.plant)
    single = {e: _with_sim(base, duration=cfg.duration, engine=e)
              for e in ("reference", "mujoco")}
    single["reference, sensors"] = dataclasses.replace(single["reference"],
                                                       sensors=SensorParams(enabled=True))
    n = single["mujoco"].simulation.n_steps

    say("compiling / loading the kernels")
    jit_here = fast.warm_up()
    engine = fast.mujoco_engine(plant, base.simulation.dt)
    m, d = engine.model, engine.data

    def bare_c() -> float:
        engine.reset(base.simulation.x0)
        t = time.perf_counter()
        native.step(engine, n)
        return (time.perf_counter() - t) / n * 1e6

    def bare_py() -> float:
        engine.reset(base.simulation.x0)
        step = mujoco.mj_step
        t = time.perf_counter()
        for _ in range(n):
            step(m, d)
        return (time.perf_counter() - t) / n * 1e6

    def closed(name: str, compiled: bool) -> Callable[[], float]:
        def run() -> float:
            traj = simulate(single[name], gains=gains, fast=compiled)
            return traj.wall_time / n * 1e6
        return run

    rng = np.random.default_rng(20261207)
    say(f"preparing {cfg.batch_n} reference scenarios")
    t = time.perf_counter()
    ref_scen = _batch_scenarios(base, cfg.batch_n, cfg.batch_duration, "reference", rng)
    ref_batch = fast.prepare_reference_batch([fast.prepare_scenario(s, gains=gains)
                                              for s in ref_scen])
    prep_s = time.perf_counter() - t
    mj_scen = _batch_scenarios(base, cfg.mujoco_batch_n, cfg.mujoco_batch_duration, "mujoco",
                               rng)
    mj_steps = sum(s.simulation.n_steps + 1 for s in mj_scen)

    def ref_batch_run(threads: int) -> Callable[[], float]:
        def run() -> float:
            _, wall = ref_batch.run(threads)
            return wall / ref_batch.scenario_steps * 1e6
        return run

    def mj_batch_run(threads: int) -> Callable[[], float]:
        def run() -> float:
            res = fast.simulate_batch(mj_scen, gains=gains, threads=threads)
            return res[0].extras["batch_wall_s"] / mj_steps * 1e6
        return run

    # bare and compiled MuJoCo run back to back in each repeat: their ratio is the headline
    rows: dict[str, Callable[[], float]] = {
        "bare mj_step (C loop)": bare_c,
        "mujoco closed loop, compiled": closed("mujoco", True),
        "bare mj_step (Python loop)": bare_py,
        "mujoco closed loop, python": closed("mujoco", False),
        "reference closed loop, python": closed("reference", False),
        SENSORS_OFF_ROW: closed("reference", True),
        SENSORS_ROW: closed("reference, sensors", True),
        f"reference batch N={cfg.batch_n}, 1 thread": ref_batch_run(1),
        f"reference batch N={cfg.batch_n}, {cfg.threads} threads": ref_batch_run(cfg.threads),
        f"mujoco batch N={cfg.mujoco_batch_n}, mujoco.batch, 1 thread": mj_batch_run(1),
        f"mujoco batch N={cfg.mujoco_batch_n}, mujoco.batch, {cfg.threads} threads":
            mj_batch_run(cfg.threads),
    }
    samples: dict[str, list[float]] = {k: [] for k in rows}
    say("warm-up pass (not timed)")
    for task in rows.values():
        task()
    for r in range(cfg.repeats):
        say(f"repeat {r + 1}/{cfg.repeats}")
        for name, task in rows.items():
            samples[name].append(task())
    bare_samples = samples["bare mj_step (C loop)"]
    bare = statistics.median(bare_samples)
    table = []
    for name, vals in samples.items():
        us = statistics.median(vals)
        # paired: bare and the row ran in the same repeat, so a load change hits both
        paired = statistics.median(b / v for b, v in zip(bare_samples, vals, strict=True))
        table.append({"name": name, "available": True, "unit": "us/step",
                      "us_per_step": us, "us_per_step_min": min(vals),
                      "msteps_per_s": 1.0 / us, "ratio_to_bare": paired,
                      "ratio_of_medians_to_bare": bare / us,
                      "ratio_to_bare_of_minima": min(bare_samples) / min(vals),
                      "samples": vals})
    # paired: the sensors-on row runs right after the sensors-off one in every repeat
    sensor_cost = statistics.median(on / off - 1.0 for off, on in zip(
        samples[SENSORS_OFF_ROW], samples[SENSORS_ROW], strict=True))
    next(r for r in table if r["name"] == SENSORS_ROW)["cost_over_sensors_off"] = sensor_cost
    batch_us = statistics.median(samples[f"reference batch N={cfg.batch_n}, 1 thread"])
    table.append(_campaign_row(cfg, batch_us, say))
    table.append(_synthesis_row(base, say))
    table.append(_rerun_row(single["mujoco"], gains, n, bare, say, cfg.repeats))
    jit = {"this_process_s": jit_here}
    if cfg.cold_jit:
        say("JIT: cold compile in a fresh interpreter (empty cache)")
        with tempfile.TemporaryDirectory(prefix="twin-numba-") as tmp:
            jit["cold"] = _jit_subprocess(tmp)
            say("JIT: cached load in a fresh interpreter")
            jit["cached"] = _jit_subprocess(tmp)
    else:
        jit["cold"] = {"skipped": "--quick"}
        say("JIT: cached load in a fresh interpreter")
        jit["cached"] = _jit_subprocess(None)
    by_name = {row["name"]: row for row in table}
    mj_row = by_name["mujoco closed loop, compiled"]
    batch_row = by_name[f"reference batch N={cfg.batch_n}, 1 thread"]
    load_after = _load()
    cpus = os.cpu_count() or 1
    busy = max((v[0] for v in (load_before, load_after) if v), default=0.0)
    return {
        "format": "twin-bench/1",
        "quick": cfg == BenchConfig.quick(),
        "config": dataclasses.asdict(cfg),
        "machine": {"cpus": cpus, "loadavg_before": load_before, "loadavg_after": load_after,
                    "loaded": busy > 0.5 * cpus, "python": platform.python_version(),
                    "platform": platform.platform(), "numpy": np.__version__,
                    "mujoco": mujoco.__version__, "numba": _numba_version()},
        "scenario": {"name": base.name, "dt_s": base.simulation.dt,
                     "control_period_s": base.simulation.control_period,
                     "single_run_s": cfg.duration, "gains": gains.name},
        "rows": table,
        "batch_preparation_s": prep_s,
        "jit": jit,
        "acceptance": {
            "mujoco_compiled_ratio_to_bare": mj_row["ratio_to_bare"],
            "mujoco_compiled_ratio_to_bare_of_minima": mj_row["ratio_to_bare_of_minima"],
            "mujoco_compiled_ratio_target": ACCEPT_MUJOCO_RATIO,
            "reference_batch_msteps_per_s_1_thread": batch_row["msteps_per_s"],
            "reference_batch_msteps_per_s_1_thread_best": 1.0 / batch_row["us_per_step_min"],
            "reference_batch_msteps_target": ACCEPT_BATCH_MSTEPS,
            "sensor_cost_compiled": sensor_cost,
            "sensor_cost_target": ACCEPT_SENSOR_COST,
            "batch_n": cfg.batch_n,
        },
        "wall_s": time.perf_counter() - started,
    }


def _numba_version() -> str | None:
    try:
        import numba
    except ImportError:  # pragma: no cover - run_bench requires numba
        return None
    return numba.__version__


def _not_available(name: str, why: str) -> dict[str, Any]:
    return {"name": name, "available": False, "reason": why}


_BENCH_CAMPAIGN = """
name = "bench"
scenario = "paper-ah"
gains = "default-ah"
controllers = ["dobc", "k-only", "lqr"]
engines = ["reference"]
seeds = {seeds}
seed = 2026
[simulation]
duration = {duration}
[disturbances.ah]
kind = "ah"
[disturbances.noise]
kind = "noise"
std = 0.2
bandwidth_hz = 5.0
[parameter_errors]
parameters = ["spring_stiffness", "link_inertia", "rotor_inertia", "resistance",
              "inductance", "flux_linkage"]
nominal = true
random = 1
magnitude = 0.2
"""


def _campaign_row(cfg: BenchConfig, batch_us: float, say) -> dict[str, Any]:
    from twin.studies.campaign import LocalExecutor, expand, load_campaign, run_campaign

    name = f"campaign, {cfg.campaign_runs} runs (DOBC, k-only, LQR)"
    per_seed = 3 * 2 * 2  # controllers x disturbances x plants
    seeds = list(range(max(1, round(cfg.campaign_runs / per_seed))))
    with tempfile.TemporaryDirectory(prefix="twin-bench-") as tmp:
        cfg_path = Path(tmp) / "bench.toml"
        cfg_path.write_text(_BENCH_CAMPAIGN.format(seeds=seeds,
                                                   duration=cfg.campaign_duration),
                            encoding="utf-8")
        spec = load_campaign(cfg_path)
        steps = sum(r.design.simulation.n_steps + 1 for r in expand(spec))
        say(f"campaign of {len(seeds) * per_seed} runs")
        t = time.perf_counter()
        run_campaign(spec, Path(tmp) / "out", executor=LocalExecutor(1))
        wall = time.perf_counter() - t
    kernel_s = steps * batch_us * 1e-6
    return {"name": name, "available": True, "unit": "us/step", "runs": len(seeds) * per_seed,
            "scenario_steps": steps, "seconds": wall, "us_per_step": wall / steps * 1e6,
            "msteps_per_s": steps / wall * 1e-6, "kernel_seconds": kernel_s,
            "overhead_ratio": wall / kernel_s}


def _synthesis_row(base: Scenario, say) -> dict[str, Any]:
    name = "synthesis time"
    try:
        synthesis = importlib.import_module("twin.control.synthesis")
    except ImportError as e:
        return _not_available(name, f"twin.control.synthesis is not importable ({e})")
    synthesize = getattr(synthesis, "synthesize", None)
    if synthesize is None:
        return _not_available(name, "twin.control.synthesis has no synthesize()")
    say("synthesis")
    t = time.perf_counter()
    try:
        synthesize(base.plant, base.disturbance, reference=base.reference,
                   x0=base.simulation.x0)
    except TwinError as e:  # a solver failure is reported, the benchmark goes on; bugs raise
        return {"name": name, "available": True, "unit": "s", "error": f"{type(e).__name__}: "
                f"{e}", "seconds": time.perf_counter() - t}
    return {"name": name, "available": True, "unit": "s", "seconds": time.perf_counter() - t}


#: Simulated time of the run the Rerun row saves: long enough that the recording's fixed
#: start-up (stream, schema, footer; ~0.1 s) is amortised as in a real 60 s run. [s]
RERUN_DURATION = 20.0


def _rerun_row(scenario: Scenario, gains, n: int, bare: float, say,
               repeats: int = 1) -> dict[str, Any]:
    """The Rerun row on ``scenario`` lengthened to :data:`RERUN_DURATION` (``n`` unused)."""
    name = "Rerun save overhead"
    try:
        recording = importlib.import_module("twin.io.recording")
    except ImportError as e:
        return _not_available(name, f"twin.io.recording is not importable ({e})")
    save = getattr(recording, "save_trajectory", None)
    if save is None:
        return _not_available(name, "twin.io.recording has no save_trajectory()")
    from twin.sim.simulate import simulate

    long = _with_sim(scenario, duration=max(RERUN_DURATION, scenario.simulation.duration))
    n = long.simulation.n_steps
    say(f"Rerun save of a {long.simulation.duration:g} s run")
    loops, saves = [], []
    with tempfile.TemporaryDirectory(prefix="twin-bench-") as tmp:
        for k in range(max(1, repeats)):
            traj = simulate(long, gains=gains, fast=True)  # loop and save paired per repeat
            t = time.perf_counter()
            try:
                save(traj, Path(tmp) / f"bench-{k}.rrd")
            except TwinError as e:  # a recording failure is reported, not fatal; bugs raise
                return {"name": name, "available": True, "unit": "us/step",
                        "error": f"{type(e).__name__}: {e}"}
            saves.append(time.perf_counter() - t)
            loops.append(traj.wall_time)
    secs = statistics.median(saves)
    return {"name": name, "available": True, "unit": "us/step", "us_per_step": secs / n * 1e6,
            "seconds": secs, "samples_saved": int(traj.t.size),
            "simulated_s": long.simulation.duration,
            "loop_seconds": statistics.median(loops),
            "ratio_to_compiled_loop": statistics.median(
                sv / lp for sv, lp in zip(saves, loops, strict=True)),
            "samples": saves}


def format_report(report: dict[str, Any]) -> str:
    """The report as a text table (µs per step, M steps/s, throughput ratio to bare)."""
    mach = report["machine"]
    lines = [f"twin bench{' --quick' if report['quick'] else ''}: {report['scenario']['name']}, "
             f"dt {report['scenario']['dt_s']:g} s, control every step, "
             f"{report['config']['repeats']} interleaved repeats (medians); MuJoCo "
             f"{mach['mujoco']}, numba {mach['numba']}, {mach['cpus']} CPUs, load "
             f"{mach['loadavg_before']} -> {mach['loadavg_after']}"
             f"{' (LOADED machine: numbers are pessimistic)' if mach['loaded'] else ''}",
             f"{'what':54s} {'µs/step':>8s} {'(best)':>8s} {'M/s':>6s} {'×bare':>6s}"]
    for row in report["rows"]:
        name = row["name"]
        if not row.get("available"):
            lines.append(f"{name:54s} not available: {row['reason']}")
        elif "error" in row:
            lines.append(f"{name:54s} failed: {row['error']}")
        elif row["unit"] == "s":
            lines.append(f"{name:54s} {row['seconds']:8.3f} s")
        elif "overhead_ratio" in row:
            lines.append(f"{name:54s} {row['us_per_step']:8.3f} {'':8s} "
                         f"{row['msteps_per_s']:6.2f} {'':6s} ({row['seconds']:.2f} s, "
                         f"{row['overhead_ratio']:.1f}x the batch kernel's time)")
        elif "ratio_to_compiled_loop" in row:
            lines.append(f"{name:54s} {row['us_per_step']:8.3f} {'':8s} {'':6s} {'':6s} "
                         f"({row['seconds']:.2f} s for {row['samples_saved']} samples of a "
                         f"{row.get('simulated_s', 0):g} s run: "
                         f"{row['ratio_to_compiled_loop']:.2f}x that run's compiled loop, "
                         "paired per repeat)")
        else:
            lines.append(f"{name:54s} {row['us_per_step']:8.3f} {row['us_per_step_min']:8.3f} "
                         f"{1.0 / row['us_per_step']:6.2f} {row['ratio_to_bare']:6.2f}")
    jit = report["jit"]

    def secs(d: dict) -> str:
        if "skipped" in d:
            return f"skipped ({d['skipped']})"
        if "error" in d:
            return f"failed ({d['error']})"
        on = d.get("reference, sensors on")  # the kernel of runs with sensors, its own
        return (f"reference {d['reference']:.2f} s"
                + ("" if on is None else f" (with sensors {on:.2f} s)")
                + f", mujoco {d['mujoco']:.2f} s (interpreter total {d['total_s']:.2f} s)")

    lines.append(f"JIT cold compile: {secs(jit['cold'])}")
    lines.append(f"JIT cached load:  {secs(jit['cached'])}")
    acc = report["acceptance"]
    lines.append(f"acceptance (paired medians; best runs in brackets): compiled MuJoCo "
                 f"{acc['mujoco_compiled_ratio_to_bare']:.2f}x bare "
                 f"({acc['mujoco_compiled_ratio_to_bare_of_minima']:.2f}x) (target >= "
                 f"{acc['mujoco_compiled_ratio_target']}); reference batch N={acc['batch_n']} "
                 f"{acc['reference_batch_msteps_per_s_1_thread']:.1f} M scenario-steps/s on 1 "
                 f"thread ({acc['reference_batch_msteps_per_s_1_thread_best']:.1f}) (target >= "
                 f"{acc['reference_batch_msteps_target']}); sensors on "
                 f"{100 * acc['sensor_cost_compiled']:+.1f} % per step on the compiled "
                 f"reference loop (target <= {100 * acc['sensor_cost_target']:g} %)")
    return "\n".join(lines)
