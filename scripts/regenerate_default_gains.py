"""Regenerate the shipped default gains twin/control/data/gains-{ah,itw,wn}.json.

Each file is exactly what

    twin synthesize --disturbance <case> --out twin/control/data/gains-<case>.json

writes: the working design (SynthesisParams defaults: (16) per vertex with V3 free, beta 0.5,
varpi4 1e3, printed varpi1..3, ramp column, gain bounds 100) on the scenario paper-<case>
(consistent plant with gravity, x0 and eps0 as printed), verified with numpy and analysed.
tests/test_synthesis.py checks that a regeneration matches the shipped files.

    cd <repo> && OPENBLAS_CORETYPE=SkylakeX python scripts/regenerate_default_gains.py

The numbers depend on the dependency set (constraints.txt) and on OpenBLAS's kernels, which
OpenBLAS picks by CPU: the shipped files were made with its SkylakeX kernels (an AVX-512
CPU; OPENBLAS_CORETYPE=SkylakeX selects them on any AVX-512 CPU, e.g. an AMD Zen 5, where
OpenBLAS 0.3.31 would otherwise use its Haswell kernels and move the gains by up to 2e-2
relative). The bitwise test runs with the same setting.
"""

from __future__ import annotations

import sys
from pathlib import Path

from twin.cli import main

CASES = ("ah", "itw", "wn")
DATA = Path(__file__).resolve().parent.parent / "twin" / "control" / "data"


def regenerate(folder: Path = DATA) -> list[Path]:
    """Write gains-<case>.json for every case into ``folder``; returns the paths."""
    paths = []
    for case in CASES:
        path = folder / f"gains-{case}.json"
        code = main(["synthesize", "--disturbance", case, "--out", str(path), "--quiet"])
        if code != 0:
            raise SystemExit(code)
        paths.append(path)
    return paths


if __name__ == "__main__":
    for p in regenerate(Path(sys.argv[1]) if len(sys.argv) > 1 else DATA):
        print(p)
