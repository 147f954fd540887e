"""Regenerate the robust gains twin/control/data/gains-robust-*.json.

Each file is exactly what `twin synthesize --robust FRACTION --robust-params NAMES` writes for
scenario paper-ah (consistent plant with gravity; the working design's constants, G1 = K;
docs/synthesis.md, robust synthesis): LMI (16) at every vertex of the box, verified with numpy
at every vertex and on 500 random interior plants. The boxes are those found by
scripts/robust_box_search.py:

- gains-robust-ah.json: all seven parameters (K, F, J, H, R_s, L_s, psi) ±10 %, the largest
  fraction found for the full box (±10.625 %: not found, inaccurate solves; ±20 % is proven
  infeasible);
- gains-robust-electrical-ah.json: R_s, L_s, psi ±20 % (the electrical parameters, which
  hold the sensitivity campaign's failing psi +20 %; measured there: success 100 %).

The package default gains are not changed here.

    cd <repo> && python scripts/regenerate_robust_gains.py
"""

from __future__ import annotations

import sys
from pathlib import Path

from twin.cli import main

DATA = Path(__file__).resolve().parent.parent / "twin" / "control" / "data"
#: file stem -> (fraction, parameters) of the box.
BOXES = {
    "gains-robust-ah": ("0.1", "K,F,J,H,R_s,L_s,psi"),
    "gains-robust-electrical-ah": ("0.2", "R_s,L_s,psi"),
}


def regenerate(folder: Path = DATA) -> list[Path]:
    """Write every file of :data:`BOXES` into ``folder``; returns the paths."""
    paths = []
    for stem, (fraction, names) in BOXES.items():
        path = folder / f"{stem}.json"
        code = main(["synthesize", "--disturbance", "ah", "--robust", fraction,
                     "--robust-params", names, "--out", str(path), "--quiet"])
        if code != 0:
            raise SystemExit(code)
        paths.append(path)
    return paths


if __name__ == "__main__":
    for p in regenerate(Path(sys.argv[1]) if len(sys.argv) > 1 else DATA):
        print(p)
