"""Test helpers: a working (non-paper) design to exercise the closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg as sl
from scipy.signal import place_poles

from twin.gains import Gains
from twin.model import extended_system, make_plant
from twin.params import ExogenousParams, PlantParams, Scenario

#: LQR weights of the test design: the classic hand-tuned baseline the lead checked to track
#: on the default plant (ERRATA: "an LQR-designed K with a non-blind observer ... tracks").
LQR_Q = np.diag([10.0, 1.0, 1.0, 0.1, 0.01, 1.0])
LQR_R = 1e3


def lqr_observer_gains(plant_params: PlantParams, model: ExogenousParams,
                       poles=(-20.0, -25.0)) -> Gains:
    """LQR K on the extended system (7) in error coordinates, observer L placing M1 + L B* M2."""
    plant = make_plant(plant_params)
    ext = extended_system(plant)
    B = ext.B[:, None]
    P = sl.solve_continuous_are(ext.A, B, LQR_Q, np.array([[LQR_R]]))
    K = -(B.T @ P).ravel() / LQR_R
    M1, M2 = np.asarray(model.M1), np.asarray(model.M2)
    # eig(M1 + lb M2) = poles  <=>  eig(M1^T - M2^T (-lb^T)) = poles, lb = L B*
    lb = place_poles(M1.T, -M2[:, None], list(poles)).gain_matrix.ravel()
    L = np.zeros((model.order, 6))
    L[:, 4] = lb / ext.B[4]
    return Gains(name="test-lqr", K_P=tuple(K[:5]), K_I=float(K[5]), L=L.tolist(),
                 design_model=model, coordinates="error")


def with_sim(s: Scenario, **changes) -> Scenario:
    """``s`` with its simulation parameters replaced."""
    return dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, **changes))
