"""Constants of the sensing layer (from the core) and the argument helpers its modules share."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._arrays import as_real
from .._core import Cr3bp, InputError

_C = _core._sensing_constants()
#: One arcsecond in radians (π / 648 000).
ARCSEC: float = _C["ARCSEC"]
#: Earth equatorial radius, km.
EARTH_RADIUS_KM: float = _C["EARTH_RADIUS_KM"]
#: Moon mean radius, km.
MOON_RADIUS_KM: float = _C["MOON_RADIUS_KM"]
#: Synodic month, days.
SYNODIC_MONTH_DAYS: float = _C["SYNODIC_MONTH_DAYS"]
#: ω_s, rate (rad/TU) at which the Sun direction turns clockwise in the Earth–Moon frame.
SUN_RATE: float = _C["SUN_RATE"]
#: Default conditioning threshold on 1 − c² (an Earth–spacecraft–Moon angle of 1.8°).
DEFAULT_THRESHOLD: float = _C["DEFAULT_THRESHOLD"]

_BITS = {
    "earth_occulted": _C["EARTH_OCCULTED"],
    "moon_occulted": _C["MOON_OCCULTED"],
    "earth_sun": _C["EARTH_SUN"],
    "moon_sun": _C["MOON_SUN"],
    "outage": _C["OUTAGE"],
    "earth_outage": _C["EARTH_OUTAGE"],
    "dropped": _C["DROPPED"],
}


# --------------------------------------------------------------------------------------------
# Argument helpers


def _check_system(system: object) -> Cr3bp:
    if not isinstance(system, Cr3bp):
        raise TypeError(f"system must be a cislunar_nav.Cr3bp, got {type(system).__name__}")
    return system


def _rows(a: ArrayLike, width: int, what: str) -> tuple[np.ndarray, bool]:
    """A C-contiguous float (N, width) array, and whether the input was a single row."""
    arr = as_real(a, what)
    if arr.shape == (width,):
        return np.ascontiguousarray(arr.reshape(1, width)), True
    if arr.ndim != 2 or arr.shape[1] != width:
        raise InputError(f"{what} must have shape ({width},) or (N, {width}), got {arr.shape}")
    return np.ascontiguousarray(arr), False


def _seed(seed: object, what: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{what} must be an int, got {type(seed).__name__}")
    s = int(seed)
    if not 0 <= s < 2**64:
        raise InputError(f"{what} must lie in [0, 2**64), got {s}")
    return s


def _positive(value: float | None, what: str) -> float | None:
    if value is None:
        return None
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{what} must be positive and finite, got {value!r}")
    return v
