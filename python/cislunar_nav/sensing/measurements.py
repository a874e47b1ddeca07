"""The line-of-sight measurement (paper eq. ``unit_vectors``) and its linear form
y = C_y(ρ) x + d(ρ) (eq. ``sensor``)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._core import Cr3bp
from ._common import _check_system, _rows

# --------------------------------------------------------------------------------------------
# Measurements


def line_of_sight(system: Cr3bp, states: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Line-of-sight unit vectors from the spacecraft to the Earth and to the Moon.

    Paper eq. ``unit_vectors``: ê₁ = −(x + μ, y, z)/r₁, ê₂ = −(x − 1 + μ, y, z)/r₂.

    Parameters
    ----------
    system : Cr3bp
        Gives μ, hence the positions of the primaries.
    states : array_like, shape (6,) or (N, 6)
        Spacecraft states (x, y, z, ẋ, ẏ, ż); only the positions are used.

    Returns
    -------
    e1, e2 : ndarray, shape (3,) or (N, 3)
        Unit vectors to the Earth and to the Moon.

    Raises
    ------
    InputError
        Wrong shape, non-finite states, a state at a primary's centre.
    """
    y = measurement(system, states)
    return y[..., :3], y[..., 3:]


def measurement(system: Cr3bp, states: ArrayLike) -> np.ndarray:
    """The noise-free measurement y_m = (ê₁, ê₂) (paper eq. ``sensor`` with v = 0).

    Parameters
    ----------
    system : Cr3bp
    states : array_like, shape (6,) or (N, 6)

    Returns
    -------
    y_m : ndarray, shape (6,) or (N, 6)
        Earth unit vector in columns 0–2, Moon unit vector in columns 3–5.
    """
    sys_ = _check_system(system)
    xs, single = _rows(states, 6, "states")
    y = _core._measurement(sys_, xs)
    return y[0] if single else y


def ranges(system: Cr3bp, states: ArrayLike) -> np.ndarray:
    """The ranges ρ = (r₁, r₂) to the Earth and the Moon (paper eq. ``r1r2``).

    Returns
    -------
    rho : ndarray, shape (2,) or (N, 2)

    Parameters
    ----------
    system : Cr3bp
        The dynamics (μ places the primaries).
    states : array_like (6,) or (N, 6)
        States in the rotating frame.
    """
    sys_ = _check_system(system)
    xs, single = _rows(states, 6, "states")
    rho = _core._ranges(sys_, xs)
    return rho[0] if single else rho


def linear_form(system: Cr3bp, rho: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The measurement in the paper's linear-in-state form y = C_y(ρ) x + d(ρ) (eq. ``sensor``).

    C_y(ρ) = −[[I₃/r₁, 0], [I₃/r₂, 0]] and d(ρ) = (−μ/r₁, 0, 0, (1 − μ)/r₂, 0, 0). At the true
    ρ of a state x, ``C_y @ x + d`` equals `measurement` of x.

    Parameters
    ----------
    system : Cr3bp
    rho : array_like, shape (2,) or (N, 2)
        Ranges (r₁, r₂), positive.

    Returns
    -------
    C_y : ndarray, shape (6, 6) or (N, 6, 6)
    d : ndarray, shape (6,) or (N, 6)
    """
    sys_ = _check_system(system)
    rs, single = _rows(rho, 2, "rho")
    c, d = _core._linear_form(sys_, rs)
    return (c[0], d[0]) if single else (c, d)
