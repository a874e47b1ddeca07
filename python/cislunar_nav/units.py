"""Normalized CR3BP units and their physical values.

The CR3BP is written in units where the primaries' distance, their total mass, G and the mean
motion are 1. `Units` converts between those and km, s, days, km/s, m/s and m/s². The default is
the Earth–Moon system: L* = 384 400 km and GM_E + GM_M = 403 503.2418 km³/s², which give
T* = sqrt(L*³ / GM) ≈ 375 190 s ≈ 4.3425 days, V* ≈ 1.02455 km/s and A* ≈ 2.7307e-3 m/s².
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_number, as_real
from ._core import InputError

SECONDS_PER_DAY = 86_400.0


@dataclass(frozen=True)
class Units:
    """Characteristic length and gravitational parameter of a CR3BP, and the derived scales.

    Parameters
    ----------
    length_km : float
        Distance between the primaries, L*, in km.
    gm_km3_s2 : float
        Sum of the primaries' gravitational parameters, in km³/s².

    Examples
    --------
    >>> u = Units()
    >>> round(u.time_to_days(1.60995), 3)
    6.991
    """

    length_km: float = 384_400.0
    gm_km3_s2: float = 403_503.2418
    time_s: float = field(init=False)
    velocity_km_s: float = field(init=False)
    acceleration_m_s2: float = field(init=False)

    def __post_init__(self) -> None:
        for name in ("length_km", "gm_km3_s2"):
            # Python floats: numpy scalars would overflow with a warning, not OverflowError.
            v = as_number(getattr(self, name), name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be positive and finite, got {v!r}")
            object.__setattr__(self, name, v)
        try:
            t = math.sqrt(self.length_km**3 / self.gm_km3_s2)
            scales = (t, self.length_km / t, 1e3 * self.length_km / t**2)
        except (OverflowError, ZeroDivisionError):
            scales = (math.nan,) * 3
        if not all(math.isfinite(v) and v > 0 for v in scales):
            # L³ or the time scale under- or overflows double precision (e.g. 1e-300, 1e300).
            raise InputError(
                f"length_km = {self.length_km!r} and gm_km3_s2 = {self.gm_km3_s2!r} give time, "
                f"velocity and acceleration scales {scales} that are not positive finite doubles"
            )
        for name, v in zip(("time_s", "velocity_km_s", "acceleration_m_s2"), scales, strict=True):
            object.__setattr__(self, name, v)

    @classmethod
    def earth_moon(cls) -> Units:
        """The Earth–Moon units of shared conventions (the default)."""
        return cls()

    @property
    def time_days(self) -> float:
        """T* in days."""
        return self.time_s / SECONDS_PER_DAY

    # Length
    def length_to_km(self, x: ArrayLike) -> np.ndarray | float:
        """Normalized length → km.

        Parameters
        ----------
        x : float or array_like
            Values in normalized length.

        Returns
        -------
        float or ndarray
            The values in km (a float for a scalar input).
        """
        return _scale(x, self.length_km)

    def km_to_length(self, km: ArrayLike) -> np.ndarray | float:
        """km → normalized length.

        Parameters
        ----------
        km : float or array_like
            Values in km.

        Returns
        -------
        float or ndarray
            The values in normalized length (a float for a scalar input).
        """
        return _scale(km, 1.0 / self.length_km)

    # Time
    def time_to_s(self, t: ArrayLike) -> np.ndarray | float:
        """Normalized time → seconds.

        Parameters
        ----------
        t : float or array_like
            Values in normalized time.

        Returns
        -------
        float or ndarray
            The values in seconds (a float for a scalar input).
        """
        return _scale(t, self.time_s)

    def s_to_time(self, s: ArrayLike) -> np.ndarray | float:
        """Seconds → normalized time.

        Parameters
        ----------
        s : float or array_like
            Values in seconds.

        Returns
        -------
        float or ndarray
            The values in normalized time (a float for a scalar input).
        """
        return _scale(s, 1.0 / self.time_s)

    def time_to_days(self, t: ArrayLike) -> np.ndarray | float:
        """Normalized time → days.

        Parameters
        ----------
        t : float or array_like
            Values in normalized time.

        Returns
        -------
        float or ndarray
            The values in days (a float for a scalar input).
        """
        return _scale(t, self.time_days)

    def days_to_time(self, days: ArrayLike) -> np.ndarray | float:
        """Days → normalized time.

        Parameters
        ----------
        days : float or array_like
            Values in days.

        Returns
        -------
        float or ndarray
            The values in normalized time (a float for a scalar input).
        """
        return _scale(days, 1.0 / self.time_days)

    # Velocity
    def velocity_to_km_s(self, v: ArrayLike) -> np.ndarray | float:
        """Normalized velocity → km/s.

        Parameters
        ----------
        v : float or array_like
            Values in normalized velocity.

        Returns
        -------
        float or ndarray
            The values in km/s (a float for a scalar input).
        """
        return _scale(v, self.velocity_km_s)

    def velocity_to_m_s(self, v: ArrayLike) -> np.ndarray | float:
        """Normalized velocity → m/s.

        Parameters
        ----------
        v : float or array_like
            Values in normalized velocity.

        Returns
        -------
        float or ndarray
            The values in m/s (a float for a scalar input).
        """
        return _scale(v, 1e3 * self.velocity_km_s)

    def m_s_to_velocity(self, v: ArrayLike) -> np.ndarray | float:
        """m/s → normalized velocity.

        Parameters
        ----------
        v : float or array_like
            Values in m/s.

        Returns
        -------
        float or ndarray
            The values in normalized velocity (a float for a scalar input).
        """
        return _scale(v, 1.0 / (1e3 * self.velocity_km_s))

    # Acceleration
    def acceleration_to_m_s2(self, a: ArrayLike) -> np.ndarray | float:
        """Normalized acceleration → m/s².

        Parameters
        ----------
        a : float or array_like
            Values in normalized acceleration.

        Returns
        -------
        float or ndarray
            The values in m/s² (a float for a scalar input).
        """
        return _scale(a, self.acceleration_m_s2)

    def m_s2_to_acceleration(self, a: ArrayLike) -> np.ndarray | float:
        """m/s² → normalized acceleration.

        Parameters
        ----------
        a : float or array_like
            Values in m/s².

        Returns
        -------
        float or ndarray
            The values in normalized acceleration (a float for a scalar input).
        """
        return _scale(a, 1.0 / self.acceleration_m_s2)


def _scale(x: ArrayLike, factor: float) -> np.ndarray | float:
    arr = as_real(x, "x")
    with np.errstate(over="ignore"):
        out = arr * factor
    # NaN stays NaN (a missing value); a finite value must not overflow to ±inf.
    if np.any(np.isinf(out) & np.isfinite(arr)):
        raise InputError(f"the conversion overflows: values up to {np.nanmax(np.abs(arr)):e}")
    return float(out) if out.ndim == 0 else out
