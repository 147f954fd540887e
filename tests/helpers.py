"""Test helpers: a working (non-paper) design to exercise the closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.signal import place_poles

from twin.baselines import lqr_gains
from twin.gains import Gains
from twin.model import extended_system, make_plant
from twin.params import ExogenousParams, PlantParams, Scenario

#: Observer error poles of M1 + L B* M2 of the test design. [1/s]
OBSERVER_POLES = (-20.0, -25.0)


def lqr_observer_gains(plant_params: PlantParams, model: ExogenousParams,
                       poles=OBSERVER_POLES) -> Gains:
    """The LQR baseline's K (error coordinates) plus an observer L placing M1 + L B* M2.

    ERRATA: "an LQR-designed K with a non-blind observer ... tracks" on the default plant.
    Only L's 5th column is nonzero (the only one that enters L B*).
    """
    ext = extended_system(make_plant(plant_params))
    M1, M2 = np.asarray(model.M1), np.asarray(model.M2)
    # eig(M1 + lb M2) = poles  <=>  eig(M1^T - M2^T (-lb^T)) = poles, lb = L B*
    lb = place_poles(M1.T, -M2[:, None], list(poles)).gain_matrix.ravel()
    L = np.zeros((model.order, 6))
    L[:, 4] = lb / ext.B[4]
    return dataclasses.replace(lqr_gains(plant_params, model), name="test-lqr", L=L.tolist(),
                               info={"source": "tests/helpers.py: LQR + observer poles"})


def with_sim(s: Scenario, **changes) -> Scenario:
    """``s`` with its simulation parameters replaced."""
    return dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, **changes))
