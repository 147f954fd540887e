"""Simulate the paper's Model 1 for 5 s and plot the states.

Run: ``python examples/simulate_and_plot.py --out DIR``; writes DIR/states.png and prints the
final tracking error.
"""

import argparse
import dataclasses
from pathlib import Path

from twin.config import load_scenario
from twin.io.figures import states_figure
from twin.sim.simulate import simulate

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", default="example-output", help="output folder")
args = parser.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

scenario = load_scenario("paper-ah")
scenario = dataclasses.replace(
    scenario, simulation=dataclasses.replace(scenario.simulation, duration=5.0))
# the DOBC with the shipped gains; fast=False: the Python loop (no wait for numba to compile)
traj = simulate(scenario, fast=False)
error = traj.x[-1, 0] - traj.reference[-1]
print(f"path {traj.extras['path']}: q(5 s) = {traj.x[-1, 0]:.4f} rad, "
      f"reference {traj.reference[-1]:.4f} rad, error {error:+.2e} rad")
states_figure(traj).savefig(out / "states.png", dpi=80)
print(f"wrote {out / 'states.png'}")
