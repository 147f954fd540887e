"""Versions of the interpreter and of the numerical dependencies, for provenance.

Gains files and ``summary.json`` record them, so a result can be traced to the dependency
set that produced it (the shipped gains regenerate bit for bit only on the pinned set of
``constraints.txt``; see README, "Reproducible design artefacts"). Versions are read from
the installed distributions' metadata: nothing heavy is imported.
"""

from __future__ import annotations

import platform
from importlib import metadata

__all__ = ["PROVENANCE_DISTRIBUTIONS", "dependency_versions"]

#: Distributions whose versions can change a number the twin computes.
PROVENANCE_DISTRIBUTIONS = ("numpy", "scipy", "cvxpy", "clarabel", "mujoco", "numba")


def dependency_versions() -> dict[str, str | None]:
    """``{"python": "3.11.7", "numpy": "2.4.6", ...}``; None for a distribution not installed."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PROVENANCE_DISTRIBUTIONS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out
