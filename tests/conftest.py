"""Shared fixtures."""

from __future__ import annotations

import dataclasses

import pytest

from twin.config import load_scenario


@pytest.fixture
def short_scenario():
    """paper-ah shortened to 1 s (fast closed-loop tests)."""
    s = load_scenario("paper-ah")
    return dataclasses.replace(s, simulation=dataclasses.replace(s.simulation, duration=1.0))
