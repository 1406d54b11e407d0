"""Shared fixtures: the paper's chiefs."""

import numpy as np
import pytest

from tradespace.orbits import OrbitalElements

LEO_CHIEF = OrbitalElements(6738.14e3, 5.58e-4, np.radians(51.641), np.radians(301.037),
                            np.radians(26.18), np.radians(68.23))
"""The paper's LEO scenario chief (Table: domain randomization)."""

REPRESENTATIVE_CHIEF = OrbitalElements(9.50e6, 0.195, 0.629, 0.0, 4.40, 2.51)
"""The paper's representative elliptic scenario chief (Eq. rep_scenario)."""


@pytest.fixture
def leo_chief() -> OrbitalElements:
    return LEO_CHIEF


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
