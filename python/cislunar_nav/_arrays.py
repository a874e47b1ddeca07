"""Values at the front door, checked once: `as_real` converts like ``np.asarray(a,
dtype=float)`` but refuses complex input, which numpy would cast by dropping the imaginary part
(with only a ComplexWarning, which is silent nonsense when warnings are off); `as_number`,
`as_flag` and `as_count` refuse bools as numbers, non-bools as flags, and counts that are not
integers or that the core's 64-bit integers cannot hold."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from ._core import InputError

__all__ = ["as_count", "as_flag", "as_number", "as_real"]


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


def as_count(value: Any, name: str, *, allow_none: bool = False, minimum: int = 1) -> None:
    """An InputError unless `value` is an integer in [minimum, 2**64) (or None if allowed).

    Counts cross into the core as 64-bit unsigned integers: 2**64 and above, or a negative
    count, would come back from the conversion as a TypeError.

    Parameters
    ----------
    value : int
        The count (a Python or numpy integer; not a bool).
    name : str
        The argument's name, for the message.
    allow_none : bool
        Accept None.
    minimum : int
        Smallest accepted value.

    Returns
    -------
    None
    """
    if value is None and allow_none:
        return
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Integral)
        or not minimum <= value < 2**64
    ):
        what = {0: "a non-negative integer", 1: "a positive integer"}.get(
            minimum, f"an integer >= {minimum}"
        )
        raise InputError(
            f"{name} must be {what} below 2**64{' or None' if allow_none else ''}, got {value!r}"
        )
