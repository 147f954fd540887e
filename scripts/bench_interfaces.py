"""Speed of the interfaces: Gymnasium env steps per second (single, vectorised) against
``twin simulate``'s compiled loop, on the default scenario; the vector env with N = 8 in each
mode against gymnasium's ``SyncVectorEnv`` of single envs. Prints one line per measurement.

Usage: ``python scripts/bench_interfaces.py [--seconds 2]`` (needs twin[gym] and numba).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from twin.config import load_scenario
from twin.gym import FlexJointEnv, FlexJointVectorEnv
from twin.plant.sensors import SensorParams
from twin.sim.simulate import simulate


def rate(step, seconds: float) -> float:
    """Calls of ``step()`` per second over about ``seconds`` [1/s]."""
    step()  # warm-up (compilation)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(100):
            step()
        n += 100
    return n / (time.perf_counter() - start)


def vector_modes(s, seconds: float, n: int = 8, repeats: int = 3) -> None:
    """The vector env in each mode against a ``SyncVectorEnv`` of N single envs (best of
    ``repeats`` rates, interleaved, to damp the noise of a shared machine)."""
    sensors = SensorParams(enabled=True)
    # 20 s episodes: one array of σ2 per single env (the vector env shares one)
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=20.0))
    modes = {"voltage + state (batched)": {"observe": "state"},
             "voltage + measured, sensors": {"sensors": sensors},
             "residual + state": {"action": "residual", "observe": "state"},
             "residual + measured, sensors": {"action": "residual", "sensors": sensors}}
    actions = np.full((n, 1), 0.1)
    for label, mode in modes.items():
        kwargs = {"scenario": s, "action_period": 1e-3, **mode}
        venvs = {"FlexJointVectorEnv": FlexJointVectorEnv(num_envs=n, **kwargs),
                 "SyncVectorEnv": SyncVectorEnv(
                     [lambda kwargs=kwargs: FlexJointEnv(**kwargs)] * n,
                     autoreset_mode=AutoresetMode.NEXT_STEP)}
        best = dict.fromkeys(venvs, 0.0)
        for venv in venvs.values():
            venv.reset(seed=0)
        for _ in range(repeats):
            for name, venv in venvs.items():
                r = rate(lambda venv=venv: venv.step(actions), seconds)
                best[name] = max(best[name], r)
        for name, r in best.items():
            print(f"{name} N = {n}, {label}, step 1 ms: {r:,.0f} vector steps/s "
                  f"= {r * n:,.0f} env steps/s aggregate")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0)
    args = parser.parse_args()
    s = load_scenario("paper-ah")
    s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=20.0))
    traj = simulate(s)  # compiled path (numba), the DOBC every 0.1 ms
    sim_rate = s.simulation.n_steps / traj.wall_time
    print(f"twin simulate ({traj.extras['path']}): {sim_rate:,.0f} physics steps/s "
          f"(steps of 0.1 ms, DOBC included)")
    for period, label in ((1e-4, "0.1 ms"), (1e-3, "1 ms")):
        env = FlexJointEnv(s, action_period=period, duration=1e6 * period)
        env.reset(seed=0)
        r = rate(lambda env=env: env.step(np.array([0.1])), args.seconds)
        per = round(period / s.simulation.dt)
        print(f"FlexJointEnv, voltage action, step {label}: {r:,.0f} env steps/s "
              f"= {r * per:,.0f} physics steps/s")
        env = FlexJointEnv(s, action="residual", action_period=period, duration=1e6 * period)
        env.reset(seed=0)
        r = rate(lambda env=env: env.step(np.zeros(1)), args.seconds)
        print(f"FlexJointEnv, residual on the DOBC, step {label}: {r:,.0f} env steps/s "
              f"= {r * per:,.0f} physics steps/s")
    for n in (16, 256):
        venv = FlexJointVectorEnv(num_envs=n, scenario=s, action_period=1e-3, duration=1e3)
        venv.reset(seed=0)
        actions = np.full((n, 1), 0.1)
        r = rate(lambda venv=venv, actions=actions: venv.step(actions), args.seconds)
        print(f"FlexJointVectorEnv N = {n}, step 1 ms: {r * n:,.0f} env steps/s aggregate "
              f"= {r * n * 10:,.0f} physics steps/s")
    vector_modes(s, args.seconds)


if __name__ == "__main__":
    main()
