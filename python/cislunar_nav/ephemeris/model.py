"""The ephemeris model: DE421's Earth, Moon and Sun, frames and propagation.

The core's units are those of the rest of the package: DU = 384 400 km, TU = T* ≈ 375 190 s,
time counted in TU from the model's epoch. Masses are DE421's (Folkner, Williams & Boggs 2008,
IPN Progress Report 42-178): GM_E = 398 600.436 233, GM_M = 4 902.800 076, GM_S =
132 712 440 040.944 km³/s². The rotating frame at an epoch has x̂ from the Earth to the Moon, ẑ
along their relative angular momentum, and the real Earth–Moon distance as its length unit
(pulsating), so the Earth and the Moon sit at (−μ, 0, 0) and (1 − μ, 0, 0) with DE421's
μ = 0.012 150 584, as in the CR3BP, and its time unit is 1/n(t), n = √(G(M_E + M_M)/l³) the
instantaneous Kepler mean motion, so that CR3BP states read as rotating states keep the right
speeds at every Earth–Moon distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import numpy as np
from numpy.typing import ArrayLike

from .._core import (
    InputError,
    _ephemeris_convert,
    _ephemeris_directions,
    _ephemeris_propagate,
    _ephemeris_propagate_batch,
    _ephemeris_states,
)
from ..integration import PropagationResult, _check_tolerances, _t_span

#: J2000 as a NumPy datetime (TDB labels): 2000-01-01 12:00:00.
_J2000 = np.datetime64("2000-01-01T12:00:00", "ns")
_ORIGINS = ("barycentre", "earth", "moon")


def de421_path() -> str:
    """The DE421 kernel of the installed ``skyfield-data`` package.

    Returns
    -------
    str
        Path of ``skyfield_data/data/de421.bsp`` (JPL's DE421, 1899–2053, 16.8 MB).
    """
    return str(resources.files("skyfield_data") / "data" / "de421.bsp")


def tdb_seconds(epoch: str | float) -> float:
    """Seconds past J2000 TDB of an epoch.

    Parameters
    ----------
    epoch : str or float
        An ISO 8601 date and time read as TDB (``"2027-01-01T00:00:00"``), or already seconds
        past J2000 TDB (returned as they are). TDB has no leap seconds, so calendar arithmetic
        on TDB labels is exact; a UTC time is 69.2 s behind its TDB label in 2025.

    Returns
    -------
    float
        TDB seconds past 2000-01-01 12:00:00 TDB.
    """
    if isinstance(epoch, (int, float, np.floating, np.integer)) and not isinstance(epoch, bool):
        v = float(epoch)
        if not math.isfinite(v):
            raise InputError(f"epoch must be finite, got {epoch!r}")
        return v
    if not isinstance(epoch, str):
        raise InputError(f"epoch must be an ISO date string or seconds, got {epoch!r}")
    try:
        t = np.datetime64(epoch.strip().removesuffix("TDB").strip(), "ns")
    except ValueError:
        raise InputError(f"epoch {epoch!r} is not an ISO 8601 date") from None
    if np.isnat(t):  # numpy reads "NaT" (not a time) as a date
        raise InputError(f"epoch {epoch!r} is not an ISO 8601 date")
    return float((t - _J2000) / np.timedelta64(1, "ns")) * 1e-9


@dataclass(frozen=True)
class Ephemeris:
    """Point-mass Earth, Moon and Sun from a JPL SPK kernel, and an epoch for t = 0.

    Parameters
    ----------
    epoch : str or float
        Epoch of t = 0 (see `tdb_seconds`).
    path : str or None
        The SPK kernel; None: DE421 from ``skyfield-data`` (`de421_path`).
    sun : bool
        Whether the Sun attracts the spacecraft (False: Earth and Moon only).
    source : {"spk", "circular"}
        ``"circular"`` replaces the kernel by the Earth and the Moon on circles about their
        barycentre at 1 rad/TU, no Sun, masses 1 − μ and μ: the CR3BP seen inertially (a test
        ephemeris).
    mu : float
        The circular source's mass ratio.
    """

    epoch: str | float = "2027-01-01T00:00:00"
    path: str | None = None
    sun: bool = True
    source: str = "spk"
    mu: float = 0.01215

    def _spec(self) -> dict[str, object]:
        if self.source not in ("spk", "circular"):
            raise InputError(f"source must be 'spk' or 'circular', got {self.source!r}")
        return {
            "source": self.source,
            "path": self.path if self.path is not None else de421_path(),
            "mu": float(self.mu),
            "sun": bool(self.sun),
            "epoch": self.epoch_tdb,
        }

    @property
    def epoch_tdb(self) -> float:
        """The epoch in TDB seconds past J2000."""
        return tdb_seconds(self.epoch)

    def et(self, t: ArrayLike) -> np.ndarray:
        """TDB seconds past J2000 of model times `t` (TU from the epoch).

        Parameters
        ----------
        t : array_like
            Model times, TU.

        Returns
        -------
        ndarray
            Epochs, same shape.
        """
        from ..units import Units

        return self.epoch_tdb + np.asarray(t, dtype=float) * Units().time_s

    def body_states(self, t: ArrayLike) -> dict[str, np.ndarray]:
        """States of the Earth, the Moon and the Sun about the Earth–Moon barycentre.

        Parameters
        ----------
        t : array_like, shape (n,)
            Model times, TU from the epoch.

        Returns
        -------
        dict of str to ndarray, each (n, 6)
            ``"earth"``, ``"moon"``, ``"sun"``: position (DU) and velocity (DU/TU), ICRF axes.
        """
        ets = np.ascontiguousarray(self.et(t), dtype=float).reshape(-1)
        s = _ephemeris_states(self._spec(), ets)
        return {"earth": s[:, 0], "moon": s[:, 1], "sun": s[:, 2]}

    def to_rotating(
        self, t: ArrayLike, states: ArrayLike, origin: str = "barycentre"
    ) -> np.ndarray:
        """Inertial states about the barycentre → states of the pulsating rotating frame.

        Parameters
        ----------
        t : array_like, shape (n,)
            Model times (TU).
        states : array_like, shape (n, 6)
            Inertial states (DU, DU/TU).
        origin : {"barycentre", "earth", "moon"}
            Centre of the rotating view.

        Returns
        -------
        ndarray, shape (n, 6)
            Rotating states: lengths in units of the real Earth–Moon distance l, time in units
            of 1/n (module notes).
        """
        return self._convert(t, states, origin, True)

    def to_inertial(
        self, t: ArrayLike, states: ArrayLike, origin: str = "barycentre"
    ) -> np.ndarray:
        """States of the pulsating rotating frame → inertial states about the barycentre.

        Parameters
        ----------
        t : array_like, shape (n,)
            Model times (TU).
        states : array_like, shape (n, 6)
            Rotating states about `origin`.
        origin : {"barycentre", "earth", "moon"}
            Centre of the rotating view.

        Returns
        -------
        ndarray, shape (n, 6)
            Inertial states (DU, DU/TU, ICRF axes, about the barycentre).
        """
        return self._convert(t, states, origin, False)

    def _convert(self, t: ArrayLike, states: ArrayLike, origin: str, to_rot: bool) -> np.ndarray:
        ets = np.ascontiguousarray(self.et(t), dtype=float).reshape(-1)
        xs = np.ascontiguousarray(states, dtype=float).reshape(-1, 6)
        options = {"origin": str(origin), "to_rotating": to_rot}
        return _ephemeris_convert(self._spec(), ets, xs, options)

    def directions_to_rotating(self, t: ArrayLike, directions: ArrayLike) -> np.ndarray:
        """Inertial unit vectors in rotating axes (bearings: a rotation only).

        Parameters
        ----------
        t : array_like, shape (n,)
            Model times (TU).
        directions : array_like, shape (n, 3)
            Unit vectors, ICRF axes.

        Returns
        -------
        ndarray, shape (n, 3)
            The same directions in rotating axes.
        """
        ets = np.ascontiguousarray(self.et(t), dtype=float).reshape(-1)
        u = np.ascontiguousarray(directions, dtype=float).reshape(-1, 3)
        return _ephemeris_directions(self._spec(), ets, u, True)

    def directions_to_inertial(self, t: ArrayLike, directions: ArrayLike) -> np.ndarray:
        """Rotating unit vectors in ICRF axes.

        Parameters
        ----------
        t : array_like, shape (n,)
            Model times (TU).
        directions : array_like, shape (n, 3)
            Unit vectors, rotating axes.

        Returns
        -------
        ndarray, shape (n, 3)
            The same directions in ICRF axes.
        """
        ets = np.ascontiguousarray(self.et(t), dtype=float).reshape(-1)
        u = np.ascontiguousarray(directions, dtype=float).reshape(-1, 3)
        return _ephemeris_directions(self._spec(), ets, u, False)

    def propagate(
        self,
        y0: ArrayLike,
        t_span: ArrayLike,
        *,
        t_eval: ArrayLike | None = None,
        rtol: float = 1e-12,
        atol: float = 1e-12,
        stm: bool = False,
        max_step: float = math.inf,
    ) -> PropagationResult:
        """Propagate an inertial state in the ephemeris model (DOP853), as `propagate`.

        Parameters
        ----------
        y0 : array_like, shape (6,)
            Inertial state about the barycentre (DU, DU/TU) at ``t_span[0]``.
        t_span : (float, float)
            Model times (TU from the epoch).
        t_eval : array_like or None
            Output times; None: every accepted step.
        rtol, atol : float
            Tolerances.
        stm : bool
            Also integrate the variational equations (Φ in the result).
        max_step : float
            Largest step (TU).

        Returns
        -------
        PropagationResult
            As `cislunar_nav.propagate` (no events).
        """
        t0, tf = _t_span(t_span)
        _check_tolerances(rtol, atol)
        te = None if t_eval is None else np.ascontiguousarray(t_eval, dtype=float).reshape(-1)
        y0a = np.asarray(y0, dtype=float)
        if y0a.shape != (6,):
            raise InputError(f"y0 must have shape (6,), got {y0a.shape}")
        options = {
            "rtol": float(rtol),
            "atol": float(atol),
            "stm": bool(stm),
            "max_step": float(max_step),
        }
        out = _ephemeris_propagate(self._spec(), y0a, (t0, tf), te, options)
        return PropagationResult(**out)

    def propagate_batch(
        self,
        y0s: ArrayLike,
        t_final: float,
        *,
        t0: float = 0.0,
        rtol: float = 1e-12,
        atol: float = 1e-12,
        max_step: float = math.inf,
        n_threads: int | None = None,
    ) -> np.ndarray:
        """Propagate many inertial states to `t_final` in parallel, as `propagate_batch`.

        Parameters
        ----------
        y0s : array_like, shape (N, 6)
            Inertial states at `t0`.
        t_final : float
            Final model time (TU).
        t0 : float
            Initial model time (TU).
        rtol, atol, max_step : float
            Step control.
        n_threads : int or None
            Worker threads (None: all cores); the result does not depend on it.

        Returns
        -------
        ndarray, shape (N, 6)
            Final states.
        """
        t0, tf = _t_span((t0, t_final))
        _check_tolerances(rtol, atol)
        y = np.ascontiguousarray(y0s, dtype=float)
        if y.ndim != 2 or y.shape[1] != 6:
            raise InputError(f"y0s must have shape (N, 6), got {y.shape}")
        options = {
            "rtol": float(rtol),
            "atol": float(atol),
            "max_step": float(max_step),
            "n_threads": n_threads,
        }
        return _ephemeris_propagate_batch(self._spec(), y, (t0, tf), options)
