"""Module layering (STYLE.md): heavy dependencies stay at the edges."""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("mujoco", "cvxpy", "rerun", "matplotlib", "numba", "pandas", "dask")


@pytest.mark.parametrize("module", ["twin.params", "twin.model", "twin.disturbance",
                                    "twin.observer", "twin.controller", "twin.simulate",
                                    "twin.baselines", "twin.metrics", "twin.cli",
                                    "twin.reproduce", "twin.campaign", "twin.fast",
                                    "twin.bench", "twin.recording", "twin.sidecar",
                                    "twin.viewer"])
def test_core_modules_import_no_heavy_dependency(module):
    code = (f"import sys, {module}; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert loaded == "", f"{module} imports {loaded}"
