"""Export the twin as an FMI 2.0 FMU, run it with FMPy and compare with twin simulate.

Run: ``python examples/fmu_cosimulation.py --out DIR`` (needs ``twin[fmi]``); writes
DIR/twin.fmu and prints the largest difference of the link angle.
"""

import argparse
import dataclasses
from pathlib import Path

import fmpy
import numpy as np

from twin.config import load_scenario
from twin.control.integrity import load_checked_gains
from twin.fmu import build_fmu
from twin.sim.simulate import simulate

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", default="example-output", help="output folder")
args = parser.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

s = load_scenario("paper-ah")
s = dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=0.5))
gains = load_checked_gains(s.controller.gains, disturbance=s.disturbance.name, plant=s.plant)
fmu = build_fmu(s, gains, out / "twin.fmu")
res = fmpy.simulate_fmu(str(fmu), stop_time=0.5, step_size=1e-3, output=["q", "i_q"])
traj = simulate(s, gains=gains, fast=False)
print(f"FMU vs twin simulate: max |Δq| = {np.abs(res['q'] - traj.x[:, 0]).max():.3g} rad "
      f"over {len(res)} samples")
print(f"wrote {fmu}")
