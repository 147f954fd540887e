"""Largest robust box per parameter set: bisection on the fraction of LMI (16) at every vertex.

For each case and parameter set, `twin.control.synthesis.largest_box` tries the box
p0 (1 ± 0.2) first and, when it fails, bisects on the fraction to 0.01. The record (every
trial, its status: feasible, infeasible_box = proven by the solver's certificate, or
not_found; its time) is written as JSON; docs/synthesis.md (robust synthesis) quotes it.

    cd <repo> && python scripts/robust_box_search.py docs/robust-boxes.json [ah itw wn]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from twin.config import ROBUST_PARAMETERS, SynthesisParams, load_scenario
from twin.control.synthesis import largest_box
from twin.io import write_json

#: Parameter sets searched: all seven, the mechanical and the electrical ones, the six of
#: the sensitivity campaign, and each parameter alone.
SETS = (tuple(ROBUST_PARAMETERS), ("K", "F", "J", "H"), ("R_s", "L_s", "psi"),
        ("K", "F", "J", "R_s", "L_s", "psi"), *((p,) for p in ROBUST_PARAMETERS))
HI = 0.2
TOL = 0.01


def search(case: str) -> list[dict]:
    """The bisection record of every set of :data:`SETS` for scenario paper-<case>."""
    s = load_scenario(f"paper-{case}")
    out = []
    for names in SETS:
        start = time.perf_counter()
        r = largest_box(s.plant, s.disturbance, names, SynthesisParams(certification=None),
                        hi=HI, tol=TOL, reference=s.reference, x0=s.simulation.x0)
        g = r.pop("gains")
        r["case"] = case
        r["seconds"] = time.perf_counter() - start
        r["worst_vertex_margin"] = None if g is None else g.info["robust"]["worst_vertex_margin"]
        out.append(r)
        print(f"{case} {','.join(names)}: feasible {r['feasible']:.4f}, failed "
              f"{r['infeasible']} ({r['infeasible_status']}), {r['seconds']:.1f} s", flush=True)
    return out


if __name__ == "__main__":
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs/robust-boxes.json")
    cases = sys.argv[2:] or ["ah"]
    record = {"hi": HI, "tol": TOL, "results": [r for c in cases for r in search(c)]}
    write_json(path, record)
    print(path)
