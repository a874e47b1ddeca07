"""Real arrays at the front door: `as_real` converts like ``np.asarray(a, dtype=float)`` but
refuses complex input, which numpy would cast by dropping the imaginary part (with only a
ComplexWarning, which is silent nonsense when warnings are off)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._core import InputError

__all__ = ["as_real"]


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
