"""Speed of the MuJoCo twin: closed loop vs bare ``mj_step`` of the same model.

Runs, interleaved and repeated (medians reported), on the default scenario (paper-ah,
consistent plant, dt = 1e-4 s):

- ``bare``: ``mujoco.mj_step`` alone on the engine's compiled model (the limit);
- ``engine.step``: the MujocoEngine step (PMSM current update + ctrl write + mj_step);
- ``engine.state``: one state read (cached views, staggered velocity, warning check);
- ``controller``: one plain-Python DOBC sample (observer + adaptive law + (10));
- ``closed@1e-4`` / ``closed@1e-3``: :func:`twin.sim.simulate.simulate` with the MuJoCo engine,
  controller at 10 kHz and 1 kHz; ``reference@1e-4``: the same with the reference engine.

The real-time factor (RTF) is simulated seconds per wall second; the headline number is
RTF(closed) / RTF(bare). Gains: the LQR + observer design of the tests (``lqr_observer_gains``,
repeated here so the script needs only the public API), or ``--gains FILE.json``.

Usage: ``python scripts/bench_mujoco.py [--repeats 5] [--duration 2] [--json out.json]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

import mujoco
import numpy as np
from scipy.linalg import solve_continuous_are
from scipy.signal import place_poles

from twin.config import load_scenario, paper_exogenous
from twin.control.controller import scenario_dobc
from twin.control.gains import Gains, load_gains
from twin.plant.engines import make_engine
from twin.plant.model import extended_system, make_plant
from twin.sim.simulate import simulate


def lqr_gains(plant) -> Gains:
    """LQR on (7) with Q = diag(10, 1, 1, 0.1, 0.01, 1), R = 1e3; observer poles (-20, -25)."""
    model = paper_exogenous("ah")
    ext = extended_system(plant)
    A, B = np.asarray(ext.A), np.asarray(ext.B).reshape(6, 1)
    P = solve_continuous_are(A, B, np.diag([10.0, 1.0, 1.0, 0.1, 0.01, 1.0]), np.array([[1e3]]))
    K = -(B.T @ P).ravel() / 1e3
    G = place_poles(np.asarray(model.M1).T, np.asarray(model.M2).reshape(-1, 1),
                    (-20.0, -25.0)).gain_matrix
    L = np.zeros((2, 6))
    L[:, 4] = -G.ravel() / ext.B[4]
    return Gains(name="lqr-bench", K_P=tuple(K[:5]), K_I=float(K[5]), L=tuple(map(tuple, L)),
                 design_model=model, coordinates="error")


def _per_step(fn, n: int) -> float:
    """Wall time of ``fn(n)`` per step. [µs]"""
    start = time.perf_counter()
    fn(n)
    return (time.perf_counter() - start) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    ap.add_argument("--gains", help="gains JSON (default: the LQR cross-check design)")
    ap.add_argument("--integrator", default="euler")
    ap.add_argument("--json", help="write the medians to this file")
    args = ap.parse_args()

    base = load_scenario("paper-ah")
    plant = make_plant(base.plant)
    gains = load_gains(args.gains) if args.gains else lqr_gains(plant)
    dt = base.simulation.dt
    n = round(args.duration / dt)
    scen = {T: dataclasses.replace(base, simulation=dataclasses.replace(
        base.simulation, duration=args.duration, control_period=T)) for T in (1e-4, 1e-3)}

    engine = make_engine("mujoco", plant, dt, integrator=args.integrator)
    m, d = engine.model, engine.data
    volts = np.sin(np.linspace(0.0, 20.0, n)).tolist()
    ctl = scenario_dobc(base, gains, plant)  # the shipped default's DOBC (its reference)
    x_probe = list(base.simulation.x0)

    def bare(k):
        step = mujoco.mj_step
        for _ in range(k):
            step(m, d)

    def engine_steps(k):
        engine.reset(base.simulation.x0)
        step = engine.step
        for v in volts[:k]:
            step(v)

    def engine_states(k):
        state = engine.state
        for _ in range(k):
            state()

    def controller(k):
        sample = ctl.sample
        for _ in range(k):
            sample(x_probe)

    def closed(T, name="mujoco"):
        def run(k):
            e = make_engine(name, plant, dt) if name != "mujoco" else make_engine(
                "mujoco", plant, dt, integrator=args.integrator)
            traj = simulate(scen[T], gains=gains, engine=e)
            return traj.wall_time
        return run

    tasks = {
        "bare mj_step": lambda: _per_step(bare, n),
        "engine.step": lambda: _per_step(engine_steps, n),
        "engine.state": lambda: _per_step(engine_states, n),
        "controller sample": lambda: _per_step(controller, n // 4),
        "closed@1e-4": lambda: closed(1e-4)(n) / n * 1e6,
        "closed@1e-3": lambda: closed(1e-3)(n) / n * 1e6,
        "reference closed@1e-4": lambda: closed(1e-4, "reference")(n) / n * 1e6,
    }
    samples = {k: [] for k in tasks}
    for _ in range(args.repeats):  # interleaved: every task once per round
        for k, task in tasks.items():
            samples[k].append(task())
    med = {k: statistics.median(v) for k, v in samples.items()}
    bare_us = med["bare mj_step"]
    print(f"MuJoCo {mujoco.__version__}, integrator {args.integrator}, dt = {dt:g} s, "
          f"{args.duration:g} s per run, {args.repeats} interleaved repeats (medians)")
    print(f"{'what':24s} {'µs/step':>9s} {'RTF':>8s} {'vs bare':>8s}")
    for k, us in med.items():
        per_step = k not in ("engine.state", "controller sample")
        rtf = dt / (us * 1e-6) if per_step else float("nan")
        ratio = bare_us / us if per_step else float("nan")
        print(f"{k:24s} {us:9.3f} {rtf:8.2f} {ratio:8.3f}")
    print(f"engine overhead over bare mj_step (PMSM + ctrl write): "
          f"{med['engine.step'] - bare_us:.3f} µs/step")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"us_per_step": med, "samples": samples, "dt": dt,
                       "integrator": args.integrator, "mujoco": mujoco.__version__}, f, indent=2)


if __name__ == "__main__":
    main()
