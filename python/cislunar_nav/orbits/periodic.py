"""Periodic orbits of the CR3BP: single-shooting differential correction and the monodromy."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._arrays import as_real
from .._core import Cr3bp, InputError, _correct_periodic
from ..integration import PropagationResult, propagate
from ..units import Units
from ._common import _check_system, _frozen

# ---------------------------------------------------------------------------------------------
# Periodic orbits


@dataclass(frozen=True, eq=False)
class PeriodicOrbit:
    """A periodic orbit of the CR3BP, symmetric about the x–z plane, and its stability.

    Attributes
    ----------
    system : Cr3bp
        The dynamics it is periodic in.
    state0 : ndarray, shape (6,)
        Initial state (x0, 0, z0, 0, vy0, 0) on the x–z plane (normalized units).
    period : float
        Period in normalized time units (TU).
    monodromy : ndarray, shape (6, 6)
        Monodromy matrix Φ(T, 0). It is the integrated STM plus a rank-one term of norm
        `monodromy_defect` that restores Φ f(x0) = f(x0) (exact for a periodic orbit, broken by
        integration error); see `monodromy_defect`.
    eigenvalues : ndarray of complex, shape (6,)
        Eigenvalues of `monodromy` by decreasing modulus: reciprocal pairs (λ, 1/λ) and the
        trivial pair at 1.
    stability_index : float
        Largest Broucke index ½|λ + 1/λ| over the four nontrivial eigenvalues (> 1: unstable).
    jacobi : float
        Jacobi constant C = 2U − |v|².
    perilune, apolune : float
        Smallest and largest distance to the Moon over one period (normalized).
    monodromy_defect : float
        ‖Φ f0 − f0‖ / ‖f0‖ of the integrated STM (≈ 1e-11). The unit eigenvalue of a monodromy
        is a 2×2 Jordan block, so such an error splits the unit pair by its square root (≈ 5e-6
        on the paper's orbit even at rtol = 3e-14); the rank-one correction removes that
        artefact and leaves the other eigenvalues unchanged to ~1e-11.
    closure_error : float
        max |x(T) − x(0)| when the orbit is integrated over one period.
    iterations : int
        Newton updates the correction took (0 for family members, which the continuation
        corrected).
    residual : float
        max(|ẋ|, |ż|) at the half-period crossing after correction.
    units : Units
        Physical units for the ``*_days`` and ``*_km`` views.
    """

    system: Cr3bp
    state0: np.ndarray
    period: float
    monodromy: np.ndarray
    eigenvalues: np.ndarray
    stability_index: float
    jacobi: float
    perilune: float
    apolune: float
    monodromy_defect: float
    closure_error: float
    iterations: int
    residual: float
    units: Units = field(default_factory=Units)

    @classmethod
    def _from_core(cls, system: Cr3bp, d: dict[str, Any], units: Units | None) -> PeriodicOrbit:
        return cls(
            system=system,
            state0=_frozen(d["state0"]),
            period=float(d["period"]),
            monodromy=_frozen(d["monodromy"]),
            eigenvalues=_frozen(d["eigenvalues"], complex),
            stability_index=float(d["stability_index"]),
            jacobi=float(d["jacobi"]),
            perilune=float(d["perilune"]),
            apolune=float(d["apolune"]),
            monodromy_defect=float(d["monodromy_defect"]),
            closure_error=float(d["closure_error"]),
            iterations=int(d["iterations"]),
            residual=float(d["residual"]),
            units=units if units is not None else Units(),
        )

    @property
    def period_days(self) -> float:
        """Period in days."""
        return float(self.units.time_to_days(self.period))

    @property
    def perilune_km(self) -> float:
        """Perilune radius (distance to the Moon's centre) in km."""
        return float(self.units.length_to_km(self.perilune))

    @property
    def apolune_km(self) -> float:
        """Apolune radius in km."""
        return float(self.units.length_to_km(self.apolune))

    @property
    def branch(self) -> str:
        """The branch: "southern" (z0 < 0, apolune below the Earth–Moon plane) or "northern"."""
        return "southern" if self.state0[2] < 0 else "northern"

    def mirrored(self) -> PeriodicOrbit:
        """The mirror image under z → −z (northern from southern and back): same period, Jacobi
        constant, ranges and spectrum; monodromy S Φ S with S = diag(1, 1, −1, 1, 1, −1).

        Returns
        -------
        PeriodicOrbit
            The mirrored orbit.
        """
        s = np.array([1.0, 1.0, -1.0, 1.0, 1.0, -1.0])
        return PeriodicOrbit(
            system=self.system,
            state0=_frozen(self.state0 * s),
            period=self.period,
            monodromy=_frozen(s[:, None] * self.monodromy * s[None, :]),
            eigenvalues=self.eigenvalues,
            stability_index=self.stability_index,
            jacobi=self.jacobi,
            perilune=self.perilune,
            apolune=self.apolune,
            monodromy_defect=self.monodromy_defect,
            closure_error=self.closure_error,
            iterations=self.iterations,
            residual=self.residual,
            units=self.units,
        )

    def propagate(
        self,
        n_periods: float = 1.0,
        *,
        t_eval: ArrayLike | None = None,
        **kwargs: Any,
    ) -> PropagationResult:
        """Integrate the orbit over `n_periods` periods with `cislunar_nav.propagate`.

        Parameters
        ----------
        n_periods : float
            Length of the span in periods (positive).
        t_eval : array_like, optional
            Output times in [0, n_periods · period]; default every step.
        **kwargs
            Passed on to `propagate` (rtol, atol, stm, events, ...).

        Returns
        -------
        PropagationResult
            As `cislunar_nav.propagate` returns it (``.t``, ``.y``, ...).
        """
        if not (math.isfinite(n_periods) and n_periods > 0):
            raise InputError(f"n_periods must be positive and finite, got {n_periods!r}")
        return propagate(
            self.system, self.state0, (0.0, n_periods * self.period), t_eval=t_eval, **kwargs
        )

    def __repr__(self) -> str:
        x = self.state0
        return (
            f"PeriodicOrbit(state0=({x[0]:.8f}, 0, {x[2]:.8f}, 0, {x[4]:.8f}, 0), "
            f"period={self.period:.6f} TU = {self.period_days:.4f} d, "
            f"perilune={self.perilune_km:.0f} km, apolune={self.apolune_km:.0f} km, "
            f"stability_index={self.stability_index:.4g})"
        )


def correct_periodic(
    system: Cr3bp,
    y0: ArrayLike,
    *,
    fix: str = "x",
    tol: float = 1e-12,
    max_iter: int = 50,
    units: Units | None = None,
) -> PeriodicOrbit:
    """Correct a guess into a periodic orbit symmetric about the x–z plane (halo, NRHO).

    Single shooting to the first y = 0 crossing: the trajectory and its state transition matrix
    are integrated (DOP853, rtol = atol = 1e-13) to the crossing, and Newton's method on two of
    the initial coordinates drives ẋ and ż there to zero; a perpendicular crossing closes the
    orbit by the CR3BP's mirror symmetry (x, y, z, t) → (x, −y, z, −t).

    Parameters
    ----------
    system : Cr3bp
    y0 : array_like, shape (6,)
        Guess (x0, 0, z0, 0, vy0, 0). y, vx and vz must be zero (up to 1e-8, then set to zero).
    fix : {"x", "z"}
        "x": hold x0, vary (z0, vy0); "z": hold z0, vary (x0, vy0).
    tol : float
        Convergence threshold on max(|ẋ|, |ż|) at the crossing (normalized velocity).
    max_iter : int
        Newton updates allowed.
    units : Units, optional
        For the ``*_days`` and ``*_km`` views (default Earth–Moon).

    Returns
    -------
    PeriodicOrbit

    Raises
    ------
    ConvergenceError
        No convergence within `max_iter` updates, or the trajectory never returns to y = 0
        within 2π TU, or it runs into a primary; ``.iterations`` and ``.residual`` say how far
        it got.
    ValueError
        A guess off the symmetric form, non-finite values, bad settings.
    """
    sys_ = _check_system(system)
    x = as_real(y0, "y0")
    if x.shape != (6,):
        raise InputError(f"y0 must have shape (6,), got {x.shape}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise InputError(f"max_iter must be a positive int, got {max_iter!r}")
    d = _correct_periodic(sys_, x, fix=str(fix), tol=float(tol), max_iter=max_iter)
    return PeriodicOrbit._from_core(sys_, d, units)
