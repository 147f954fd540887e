"""The sampled DOBC loop as a python-control system: margins, poles and a Bode plot.

Run: ``python examples/bode_and_margins.py --out DIR`` (needs ``twin[control]``); writes
DIR/bode-loop.png and prints the gain and phase margins at the plant input.
"""

import argparse
from pathlib import Path

import numpy as np

from twin.config import load_scenario
from twin.control.integrity import load_checked_gains
from twin.io.figures import bode_figure
from twin.linear import bode_data, closed_loop, loop_gain, loop_margins

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", default="example-output", help="output folder")
args = parser.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

s = load_scenario("paper-ah")
gains = load_checked_gains(s.controller.gains, disturbance=s.disturbance.name, plant=s.plant)
loop = closed_loop(s, gains)  # discrete at the control period, observer included
poles = np.linalg.eigvals(loop.A)
print(f"closed loop: {loop.nstates} states, max |z| = {np.abs(poles).max():.6f} (stable < 1)")
L = loop_gain(s, gains)
m = loop_margins(L)
print(f"gain margin x{m['gain_margin_upper']:.3f} ({m['gain_margin_upper_db']:+.2f} dB), "
      f"phase margin {m['phase_margin_deg']:.1f} deg at the plant input")
w = np.logspace(-2, np.log10(np.pi / s.simulation.control_period) - 1e-3, 400)
fig = bode_figure({"return ratio": (w, *bode_data(L, w))}, title="DOBC loop, paper-ah",
                  nyquist=np.pi / s.simulation.control_period)
fig.savefig(out / "bode-loop.png", dpi=80)
print(f"wrote {out / 'bode-loop.png'}")
