"""The minimum-time bound of each shipped scenario, with and without gravity.

Run: ``python scripts/min_time_table.py [--dt 0.01 0.02] [--cases ah itw wn]``. Prints a
Markdown table: bound [s], solves, median and largest solve time [s], SCP iterations, the
verification error |y(T) - y_d| on the reference engine [rad], wall time [s]. Writes
nothing. Uses only the public API.
"""

from __future__ import annotations

import argparse

import numpy as np

from twin.config import load_scenario
from twin.control.planning import min_time
from twin.errors import PlanningError
from twin.plant.model import make_plant


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["ah", "itw", "wn"])
    ap.add_argument("--dt", nargs="+", type=float, default=[0.02, 0.01])
    ap.add_argument("--v-max", type=float, default=None, help="default: the plant's limit")
    args = ap.parse_args()
    print("| case | x0 | dt [s] | gravity | bound [s] | solves | median / max solve [s] | "
          "SCP iterations | verification error [rad] | wall [s] |")
    print("|---|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for case in args.cases:
        sc = load_scenario(f"paper-{case}")
        plant = make_plant(sc.plant)
        x0 = list(sc.simulation.x0)
        v_max = plant.voltage_limit if args.v_max is None else args.v_max
        for dt in args.dt:
            for gravity in (False, True):
                try:
                    b = min_time(plant, x0, sc.reference.y_d, v_max=v_max,
                                 x2_max=sc.reference.x2d, dt=dt, gravity=gravity)
                except PlanningError as e:
                    print(f"| {case} | {x0} | {dt:g} | {gravity} | failed: {e} |||||")
                    continue
                times = np.array(b.solve_times)
                print(f"| {case} | {x0} | {dt:g} | {gravity} | {b.time:.2f} | "
                      f"{len(times)} | {np.median(times):.2f} / {times.max():.2f} | "
                      f"{b.iterations} | {b.verification_error:.2g} | {b.wall_time:.1f} |",
                      flush=True)


if __name__ == "__main__":
    main()
