"""Test helpers: a working (non-paper) design to exercise the closed loop."""

from __future__ import annotations

import dataclasses
import shutil
import sys
from pathlib import Path

from twin.config import ExogenousParams, PlantParams, Scenario
from twin.control.baselines import OBSERVER_POLES
from twin.control.baselines import lqr_observer_gains as _lqr_observer_gains
from twin.control.gains import Gains

__all__ = ["OBSERVER_POLES", "console_script", "lqr_observer_gains", "with_sim"]


def lqr_observer_gains(plant_params: PlantParams, model: ExogenousParams,
                       poles=OBSERVER_POLES) -> Gains:
    """:func:`twin.control.baselines.lqr_observer_gains`, named ``test-lqr``."""
    return dataclasses.replace(_lqr_observer_gains(plant_params, model, poles), name="test-lqr",
                               info={"source": "twin.control.baselines.lqr_observer_gains"})


def with_sim(s: Scenario, **changes) -> Scenario:
    """``s`` with its simulation parameters replaced."""
    return dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, **changes))


def console_script(name: str) -> str | None:
    """Path of an installed console script: next to ``sys.executable`` first, then PATH.

    A venv used without activation has its scripts beside its interpreter but not on PATH.
    """
    here = Path(sys.executable).parent / name
    if here.is_file():
        return str(here)
    return shutil.which(name)



def load_npz(path) -> dict:
    """The arrays of an ``.npz`` file, read and closed (``np.load`` keeps the file open until
    its NpzFile is collected, and the suite turns that ResourceWarning into an error)."""
    import numpy as np

    with np.load(path) as data:
        return {name: data[name] for name in data.files}
