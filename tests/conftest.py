"""Shared fixtures: the paper's system and initial state."""

import numpy as np
import pytest

import cislunar_nav as cn

# The paper's x(0) (Simulation Setup): an L2 southern NRHO state at a y = 0 crossing.
PAPER_X0 = np.array([1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0])
# Second y = 0 crossing of that state (docs/reference_figures.md): one revolution.
PAPER_PERIOD = 1.60997


@pytest.fixture(scope="session")
def system() -> cn.Cr3bp:
    return cn.Cr3bp(0.01215)


@pytest.fixture(scope="session")
def x0() -> np.ndarray:
    return PAPER_X0.copy()
