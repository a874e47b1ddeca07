"""A CR3BP periodic orbit carried into the ephemeris model by multiple shooting.

The CR3BP orbit is sampled at m patch points per revolution over N revolutions, half a spacing
after the patch times (so that no patch point sits at perilune); each sample is placed about
the real Moon in the instantaneous Earth–Moon axes, without the pulsation (the orbit keeps its
size and period: the Moon's pull does not depend on the Earth's distance), and becomes an
inertial patch point, and Newton's method with fixed times and minimum-norm updates (velocity
changes weighted as cheaper than position changes, so that the perilunes stay near the
seed's) drives the position and velocity discontinuities between consecutive arcs to zero,
all revolutions at once (Pavlak 2013, PhD thesis, Purdue, §3.3; the way Zimovan, Howell &
Davis 2017 and the Gateway team converge the 9:2 NRHO in an ephemeris model). The result is a
quasi-periodic orbit of the ephemeris model; states between patch points come from
propagation of the patch point before them (dense output).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .._core import Cr3bp, InputError, _ephemeris_sample, _ephemeris_shoot
from ..units import Units
from .model import Ephemeris

_KM = Units().length_km
_MPS = Units().velocity_km_s * 1e3


@dataclass(frozen=True)
class EphemerisOrbit:
    """The converged patch points of `ephemeris_orbit` and their defects.

    Attributes
    ----------
    ephemeris : Ephemeris
        The model (its epoch is t = 0).
    times : ndarray, shape (n,)
        Patch-point times (TU from the epoch).
    states : ndarray, shape (n, 6)
        Inertial patch points about the Earth–Moon barycentre (DU, DU/TU, ICRF axes).
    position_defects_km, velocity_defects_mps : ndarray, shape (n − 1,)
        |Δr| (km) and |Δv| (m/s) between the arc ending at each interior point and the point.
    iterations : int
        Newton updates applied.
    """

    ephemeris: Ephemeris
    times: np.ndarray
    states: np.ndarray
    position_defects_km: np.ndarray
    velocity_defects_mps: np.ndarray
    iterations: int

    def states_at(self, t: ArrayLike, *, rtol: float = 1e-13, atol: float = 1e-13) -> np.ndarray:
        """Inertial states at model times `t` (dense output by propagation).

        Parameters
        ----------
        t : array_like, shape (k,)
            Times inside [times[0], times[-1]] (TU).
        rtol, atol : float
            Tolerances of the propagation from the patch point before each time.

        Returns
        -------
        ndarray, shape (k, 6)
            Inertial states (DU, DU/TU).
        """
        ts = np.array(t, dtype=float).reshape(-1)
        # A time within rounding of a patch point is that patch point (an integration over
        # 1e-16 TU has no step to take).
        k = np.clip(np.searchsorted(self.times, ts), 0, self.times.size - 1)
        for j in (k, np.maximum(k - 1, 0)):
            near = np.abs(ts - self.times[j]) <= 1e-12 * np.maximum(1.0, np.abs(ts))
            ts[near] = self.times[j][near]
        options = {"rtol": float(rtol), "atol": float(atol), "stm": False, "max_step": math.inf}
        return _ephemeris_sample(
            self.ephemeris._spec(), self.times, np.ascontiguousarray(self.states), ts, options
        )

    def rotating_states_at(self, t: ArrayLike, origin: str = "barycentre") -> np.ndarray:
        """States at `t` in the pulsating Earth–Moon rotating frame.

        Parameters
        ----------
        t : array_like, shape (k,)
            Model times (TU).
        origin : {"barycentre", "earth", "moon"}
            Centre of the view.

        Returns
        -------
        ndarray, shape (k, 6)
            Rotating states.
        """
        ts = np.asarray(t, dtype=float).reshape(-1)
        return self.ephemeris.to_rotating(ts, self.states_at(ts), origin)

    def apsides(self, samples_per_revolution: int = 400) -> pd.DataFrame:
        """Perilunes and apolunes: times and radii from the Moon's centre.

        Each extremum of |r − r_Moon| on a grid of `samples_per_revolution` points per 1.5 TU
        (about a revolution) is refined on a grid 400 times finer around it (the radius error of a
        sampled minimum is ½ r̈ δt², below 1 m at that spacing near perilune).

        Parameters
        ----------
        samples_per_revolution : int
            Coarse grid density.

        Returns
        -------
        DataFrame
            Columns ``kind`` ("perilune" or "apolune"), ``t`` (TU), ``t_days`` (days from the
            epoch), ``radius_km``.
        """
        t0, t1 = float(self.times[0]), float(self.times[-1])
        # An NRHO revolution is about 1.5 TU.
        n = max(3, int(round((t1 - t0) / 1.5 * samples_per_revolution)))
        grid = np.linspace(t0, t1, n)
        r = self._moon_range(grid)
        rows = []
        dt = grid[1] - grid[0]
        for i in range(1, n - 1):
            for kind, better in (("perilune", np.less), ("apolune", np.greater)):
                if better(r[i], r[i - 1]) and better(r[i], r[i + 1]):
                    fine = np.linspace(max(t0, grid[i] - dt), min(t1, grid[i] + dt), 801)
                    rf = self._moon_range(fine)
                    j = int(np.argmin(rf) if kind == "perilune" else np.argmax(rf))
                    rows.append((kind, fine[j], float(rf[j]) * _KM))
        df = pd.DataFrame(rows, columns=["kind", "t", "radius_km"])
        df.insert(2, "t_days", df["t"] * Units().time_s / 86_400.0)
        return df

    def _moon_range(self, t: np.ndarray) -> np.ndarray:
        x = self.states_at(t)
        moon = self.ephemeris.body_states(t)["moon"]
        return np.linalg.norm(x[:, :3] - moon[:, :3], axis=1)


def ephemeris_orbit(
    ephemeris: Ephemeris,
    x0: ArrayLike,
    period: float,
    *,
    mu: float = 0.01215,
    revolutions: int = 10,
    per_revolution: int = 8,
    position_tol_km: float = 5e-7,
    velocity_tol_mps: float = 5e-4,
    max_iterations: int = 20,
    rtol: float = 3e-14,
    atol: float = 1e-15,
    velocity_scale: float = 100.0,
) -> EphemerisOrbit:
    """Carry a CR3BP periodic orbit into the ephemeris model by multiple shooting.

    Parameters
    ----------
    ephemeris : Ephemeris
        The model; its epoch is where the first patch point sits.
    x0 : array_like, shape (6,)
        A state of the CR3BP orbit (synodic frame), e.g. ``nrho(Cr3bp(), preset="9:2").state0``.
    period : float
        Its period (TU).
    mu : float
        The CR3BP's mass ratio (for sampling the orbit).
    revolutions, per_revolution : int
        N revolutions, m patch points each, evenly spaced in time from the epoch; patch point
        i starts from the CR3BP orbit's state at (i + ½) T/m after x0 (x0 of the NRHO presets
        is an apolune: no patch point at an apsis). From 2027-01-01 the 9:2 NRHO converges
        over 10 revolutions at once (docs: truth page).
    position_tol_km, velocity_tol_mps : float
        Convergence: every position defect below this (km) and every velocity defect below
        this (m/s); the defaults are 0.5 mm and 0.5 mm/s.
    max_iterations : int
        Newton updates allowed.
    rtol, atol : float
        Tolerances of the arcs (with 1e-13 the defects stall near 1 mm: the arcs' integration
        error is the floor of the Newton iteration).
    velocity_scale : float
        s > 0: each Newton update minimises Σ |δr|² + |δv|²/s² over the patch points (DU,
        DU/TU). The default 100 prices 1 m/s
        of velocity change like 3.8 km of position change, so the correction keeps the seed's
        positions (and perilunes) and changes velocities; 1 is the plain minimum norm, which
        prices 1 m/s like 377 km and moved the perilunes by up to 600 km (docs: truth page).

    Returns
    -------
    EphemerisOrbit
        The converged patch points.

    Raises
    ------
    InputError
        Bad arguments, or no convergence (the message gives the last defects).
    """
    Cr3bp(mu)
    for name, v in (("position_tol_km", position_tol_km), ("velocity_tol_mps", velocity_tol_mps)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be positive and finite, got {v!r}")
    units = Units()
    options = {
        "x0": np.ascontiguousarray(x0, dtype=float).reshape(-1),
        "period": float(period),
        "mu": float(mu),
        "revolutions": int(revolutions),
        "per_revolution": int(per_revolution),
        "position_tol": position_tol_km / units.length_km,
        "velocity_tol": velocity_tol_mps * 1e-3 / units.velocity_km_s,
        "max_iterations": int(max_iterations),
        "rtol": float(rtol),
        "atol": float(atol),
        "velocity_scale": float(velocity_scale),
    }
    out = _ephemeris_shoot(ephemeris._spec(), options)
    return EphemerisOrbit(
        ephemeris=ephemeris,
        times=out["times"],
        states=out["states"],
        position_defects_km=out["position_defects"] * _KM,
        velocity_defects_mps=out["velocity_defects"] * _MPS,
        iterations=int(out["iterations"]),
    )
