"""The paper's numbers, in one place (the core's `src/paper.rs`).

Every module of the package takes these values from here: μ, the Simulation Setup's x(0) and
x̃(0), Table I, the bearing noise η, and two times of the orbit through x(0).

Attributes
----------
MU : float
    Earth–Moon mass ratio μ = 0.01215.
X0 : ndarray (6,), read-only
    x(0) = (1.02950089, 0, −0.18680810, 0, −0.11898000, 0): a southern L2 NRHO state at a
    y = 0 crossing.
X0_ERROR : ndarray (6,), read-only
    x̃(0), the initial estimation error: x̂(0) = x(0) − x̃(0).
TABLE_I : tuple of 4 floats
    (r1_min, r1_max, r2_min, r2_max) = (0.9495, 1.1112, 0.0111, 0.2010), DU.
    `orbits.PAPER_TABLE_I` is the same box as an `orbits.ParameterBox`.
ETA_ARCSEC : tuple of 2 floats
    (η_min, η_max) = (50″, 500″) of eq. ``sensor-noises``.
REVOLUTION : float
    1.60997 TU: the second y = 0 crossing of x(0) itself (one revolution of the uncorrected
    state; the period guess of the differential correction).
PERIOD : float
    1.6099457 TU ≈ 6.99 days: the period after differential correction.
"""

from __future__ import annotations

import numpy as np

from . import _core

__all__ = ["ETA_ARCSEC", "MU", "PERIOD", "REVOLUTION", "TABLE_I", "X0", "X0_ERROR"]

_P = _core._paper()


def _frozen(values: list[float]) -> np.ndarray:
    a = np.array(values, dtype=float)
    a.setflags(write=False)
    return a


MU: float = _P["MU"]
X0: np.ndarray = _frozen(_P["X0"])
X0_ERROR: np.ndarray = _frozen(_P["X0_ERROR"])
TABLE_I: tuple[float, float, float, float] = tuple(_P["TABLE_I"])
ETA_ARCSEC: tuple[float, float] = tuple(_P["ETA_ARCSEC"])
REVOLUTION: float = _P["REVOLUTION"]
PERIOD: float = _P["PERIOD"]
