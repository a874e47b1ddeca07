"""Real arrays at the front door: `as_real` converts like ``np.asarray(a, dtype=float)`` but
refuses complex input, which numpy would cast by dropping the imaginary part (with only a
ComplexWarning, which is silent nonsense when warnings are off)."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from ._core import InputError

__all__ = ["as_flag", "as_number", "as_real"]


def as_real(a: Any, what: str) -> np.ndarray:
    """`a` as a float64 array; an InputError naming `what` for complex values.

    Parameters
    ----------
    a : array_like
        Real numbers (bool and integer arrays are converted as numpy does).
    what : str
        The argument's name, for the message.

    Returns
    -------
    ndarray of float64
    """
    # Lists of complex numbers already fail in float(); arrays and numpy scalars would not.
    if isinstance(a, (np.ndarray, np.generic)) and np.iscomplexobj(a):
        raise InputError(f"{what} must be real, got a {a.dtype} array")
    return np.asarray(a, dtype=float)


def as_number(v: Any, what: str) -> float:
    """`v` as a float; a TypeError for a bool, a string or anything not a real number.

    Parameters
    ----------
    v : real number
        A Python or numpy real (not a bool: True is no sample interval).
    what : str
        The argument's name, for the message.

    Returns
    -------
    float
    """
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError(f"{what} must be a real number, got {type(v).__name__}")
    return float(v)


def as_flag(v: Any, what: str) -> bool:
    """`v` as a bool; a TypeError for anything else ("no" is not False).

    Parameters
    ----------
    v : bool
        A Python or numpy bool.
    what : str
        The argument's name, for the message.

    Returns
    -------
    bool
    """
    if not isinstance(v, (bool, np.bool_)):
        raise TypeError(f"{what} must be a bool, got {type(v).__name__} {v!r}")
    return bool(v)
