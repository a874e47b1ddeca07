"""Periodic orbits: NRHOs, the L2 halo family, and the parameter box of the paper's Table I.

The observer's guarantees hold inside a box of ranges ρ = (r1, r2) (paper eq. ``r1r2`` and the
LFT r_k = r̄_k (1 + δ_k r̃_k), |δ_k| ≤ 1); the box comes from the orbit. This module goes from an
orbit to that box:

- `correct_periodic`: differential correction (single shooting with the state transition
  matrix) of an orbit symmetric about the x–z plane, e.g. the paper's x(0);
- `HaloFamily` / `halo_family`: the L2 halo family by pseudo-arclength continuation, from
  near-planar halos (period ≈ 14.8 days) down through the NRHOs to a perilune of 1 800 km,
  searchable by period or perilune radius; `nrho` picks one NRHO, including the 9:2
  synodic-resonant preset;
- `parameter_box`: the extremes of r1 and r2 along an orbit or trajectory, found as events
  dr/dt = 0 in the integrator (not by sampling), widened by a relative margin;
- `plot`: the orbit in the rotating frame, three views, in km.

All numerics run in Rust (``cislunar_nav._core``) with the interpreter lock released.

Which trajectory gives Table I
------------------------------
The paper computed its box "from trajectory analysis" of its x(0), which is periodic only to
about 2e-6. Both the uncorrected trajectory over its own revolution (second y = 0 crossing,
t ≈ 1.60997) and the corrected orbit give Table I to four decimals with a 5 % margin (checked in
``tests/test_orbits.py``). This package's convention is the **corrected orbit**: it is what the
paper's state approximates, and its box does not depend on how many revolutions are taken,
whereas the uncorrected trajectory drifts away from the orbit (its r1_max changes in the sixth
digit by the second revolution, and the orbit is unstable, |λ| ≈ 2.63 per revolution, so the
drift grows from there).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from . import events
from ._core import ConvergenceError, Cr3bp, InputError, _correct_periodic, _HaloFamily
from ._core import _range_extremes as _core_range_extremes
from .integration import PropagationResult, propagate
from .units import Units

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "NRHO_PRESETS",
    "PAPER_TABLE_I",
    "PAPER_X0",
    "SYNODIC_MONTH_DAYS",
    "ConvergenceError",
    "HaloFamily",
    "ParameterBox",
    "PeriodicOrbit",
    "correct_periodic",
    "halo_family",
    "nrho",
    "parameter_box",
    "plot",
]

# The paper's initial state (Simulation Setup): an L2 southern NRHO at a y = 0 crossing.
PAPER_X0 = np.array([1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0])
PAPER_X0.setflags(write=False)

# Mean synodic month (new moon to new moon), days. The CR3BP has no Sun; "synodic resonance"
# refers to the real month, as in the Gateway NRHO's 9:2 design (9 revolutions per 2 months).
SYNODIC_MONTH_DAYS = 29.530589

#: Named NRHOs by period in days. 9:2: 2/9 of a synodic month ≈ 6.562 days.
NRHO_PRESETS: dict[str, float] = {"9:2": 2.0 / 9.0 * SYNODIC_MONTH_DAYS}

# The paper's Table I exactly as printed (r1, r2 in normalized units).
_TABLE_I = (0.9495, 1.1112, 0.0111, 0.2010)


def _frozen(a: ArrayLike, dtype: Any = float) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


def _check_system(system: object) -> Cr3bp:
    if not isinstance(system, Cr3bp):
        raise TypeError(f"system must be a cislunar_nav.Cr3bp, got {type(system).__name__}")
    return system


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
        constant, ranges and spectrum; monodromy S Φ S with S = diag(1, 1, −1, 1, 1, −1)."""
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
    x = np.asarray(y0, dtype=float)
    if x.shape != (6,):
        raise InputError(f"y0 must have shape (6,), got {x.shape}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise InputError(f"max_iter must be a positive int, got {max_iter!r}")
    d = _correct_periodic(sys_, x, fix=str(fix), tol=float(tol), max_iter=max_iter)
    return PeriodicOrbit._from_core(sys_, d, units)


# ---------------------------------------------------------------------------------------------
# The halo family


class HaloFamily:
    """The L2 halo family by pseudo-arclength continuation, from near-planar halos to NRHOs.

    The seed (default: the paper's x(0)) is corrected, then continued both ways in the unknowns
    u = (x0, z0, vy0, T/2) with F(u) = (y, ẋ, ż)(T/2) = 0 and the arclength condition
    tᵀ(u − u_k) = ds. A step controller grows ds (×1.5, up to `ds_max`) after corrections of at
    most two Newton iterations, shrinks it after five or more, and halves it on failure or when
    the tangent turns by more than ~25°. The branch towards long periods stops at a near-planar
    halo (|z0| < `z_planar`, next to the bifurcation from the planar Lyapunov family, T ≈ 14.8 d
    for the Earth–Moon μ); the branch towards short periods stops when the perilune falls below
    `perilune_min_km` (default 1 800 km, just above the lunar surface) or stops decreasing.

    Members are ordered from the near-planar end to the low-perilune end, so the period
    decreases along the list. The family is southern (apolune at z < 0, as the paper's NRHO);
    ``northern=True`` returns the mirror images.

    Parameters
    ----------
    system : Cr3bp
    seed : array_like, shape (6,), optional
        A state near a member, of the form (x0, 0, z0, 0, vy0, 0). Default: the paper's x(0).
    northern : bool
        Mirror the members to the northern family.
    ds_max : float
        Largest continuation step; it sets the density (the default gives ~110 members,
        0.0064 about 190; `benchmarks/orbits.py` sizes it for 200).
    ds0, ds_min : float
        First and smallest step.
    max_members : int
        Cap on the members of each branch.
    perilune_min_km : float
        Lower end of the family.
    z_planar : float
        Upper end of the family (normalized).
    tol : float
        Correction tolerance of each member on max(|y|, |ẋ|, |ż|) at T/2.
    units : Units, optional

    Raises
    ------
    ConvergenceError
        The seed cannot be corrected.
    """

    def __init__(
        self,
        system: Cr3bp,
        seed: ArrayLike | None = None,
        *,
        northern: bool = False,
        ds_max: float = 1.5e-2,
        ds0: float = 2e-3,
        ds_min: float = 1e-7,
        max_members: int = 1000,
        perilune_min_km: float = 1_800.0,
        z_planar: float = 5e-3,
        tol: float = 1e-11,
        units: Units | None = None,
    ) -> None:
        self.system = _check_system(system)
        self.units = units if units is not None else Units()
        self.northern = bool(northern)
        x = np.array(PAPER_X0 if seed is None else seed, dtype=float)
        if x.shape != (6,):
            raise InputError(f"seed must have shape (6,), got {x.shape}")
        if x[2] > 0:  # continue the southern family; mirror at the end if asked
            x[2], x[5] = -x[2], -x[5]
        if not (math.isfinite(perilune_min_km) and perilune_min_km > 0):
            raise InputError(f"perilune_min_km must be positive, got {perilune_min_km!r}")
        self._core = _HaloFamily(
            self.system,
            x,
            ds0=float(ds0),
            ds_max=float(ds_max),
            ds_min=float(ds_min),
            max_members=int(max_members),
            perilune_min=float(self.units.km_to_length(perilune_min_km)),
            z_planar=float(z_planar),
            tol=float(tol),
        )
        t = self._core.table()
        s = np.array([1.0, 1.0, -1.0, 1.0, 1.0, -1.0]) if self.northern else np.ones(6)
        self.state0 = _frozen(t["state0"] * s)
        self.period = _frozen(t["period"])
        self.jacobi = _frozen(t["jacobi"])
        self.perilune = _frozen(t["perilune"])
        self.apolune = _frozen(t["apolune"])
        self.stability_index = _frozen(t["stability_index"])
        self.eigenvalues = _frozen(t["eigenvalues"], complex)

    @property
    def period_days(self) -> np.ndarray:
        """Periods in days, (N,)."""
        return np.asarray(self.units.time_to_days(self.period))

    @property
    def perilune_km(self) -> np.ndarray:
        """Perilune radii in km, (N,)."""
        return np.asarray(self.units.length_to_km(self.perilune))

    @property
    def apolune_km(self) -> np.ndarray:
        """Apolune radii in km, (N,)."""
        return np.asarray(self.units.length_to_km(self.apolune))

    @property
    def seed_index(self) -> int:
        """Index of the corrected seed among the members."""
        return int(self._core.seed_index)

    @property
    def stop_reasons(self) -> tuple[str, str]:
        """Why the continuation stopped at the near-planar and at the low-perilune end."""
        a, b = self._core.stop_reasons
        return str(a), str(b)

    def __len__(self) -> int:
        return len(self._core)

    def _orbit(self, d: dict[str, Any]) -> PeriodicOrbit:
        o = PeriodicOrbit._from_core(self.system, d, self.units)
        return o.mirrored() if self.northern else o

    def __getitem__(self, i: int) -> PeriodicOrbit:
        n = len(self)
        if not isinstance(i, (int, np.integer)):
            raise TypeError(f"member index must be an int, got {type(i).__name__}")
        j = int(i) + n if i < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(f"member index {i} out of range for {n} members")
        return self._orbit(self._core.orbit(j))

    def __iter__(self) -> Iterator[PeriodicOrbit]:
        for i in range(len(self)):
            yield self[i]

    def find(
        self,
        *,
        period_days: float | None = None,
        perilune_km: float | None = None,
        period: float | None = None,
    ) -> PeriodicOrbit:
        """The member with exactly this period or perilune radius (give one).

        The first pair of neighbouring members that brackets the target is refined by a 1-D
        root search (Illinois regula falsi) on the arclength, every trial point corrected onto
        the family: no interpolation. The result is within 1e-11 TU (period) or 1e-11 DU
        (perilune) of the target.

        Parameters
        ----------
        period_days : float, optional
        perilune_km : float, optional
        period : float, optional
            Period in normalized units.

        Raises
        ------
        ValueError
            No target, several, or a target outside the family's range.
        """
        given = [v is not None for v in (period_days, perilune_km, period)]
        if sum(given) != 1:
            raise InputError("give exactly one of period_days, perilune_km, period")
        if period_days is not None:
            d = self._core.search("period", float(self.units.days_to_time(period_days)))
        elif period is not None:
            d = self._core.search("period", float(period))
        else:
            assert perilune_km is not None
            d = self._core.search("perilune", float(self.units.km_to_length(perilune_km)))
        return self._orbit(d)

    def to_dataframe(self) -> pd.DataFrame:
        """One row per member: initial state, period (TU and days), Jacobi constant,
        perilune/apolune (km) and stability index."""
        import pandas as pd

        x = self.state0
        return pd.DataFrame(
            {
                "x0": x[:, 0],
                "z0": x[:, 2],
                "vy0": x[:, 4],
                "period": self.period,
                "period_days": self.period_days,
                "jacobi": self.jacobi,
                "perilune_km": self.perilune_km,
                "apolune_km": self.apolune_km,
                "stability_index": self.stability_index,
            }
        )

    def __repr__(self) -> str:
        p = self.period_days
        r = self.perilune_km
        return (
            f"HaloFamily({len(self)} {'northern' if self.northern else 'southern'} L2 halos, "
            f"period {p.min():.3f}–{p.max():.3f} d, perilune {r.min():.0f}–{r.max():.0f} km)"
        )


def halo_family(system: Cr3bp, seed: ArrayLike | None = None, **kwargs: Any) -> HaloFamily:
    """The L2 halo family through `seed` (default the paper's x(0)); see `HaloFamily`."""
    return HaloFamily(system, seed, **kwargs)


@lru_cache(maxsize=8)
def _default_family(mu: float, northern: bool) -> HaloFamily:
    return HaloFamily(Cr3bp(mu), northern=northern)


def nrho(
    system: Cr3bp,
    *,
    period_days: float | None = None,
    perilune_km: float | None = None,
    preset: str | None = None,
    northern: bool = False,
    family: HaloFamily | None = None,
) -> PeriodicOrbit:
    """An NRHO (an L2 halo) picked by period, perilune radius or name.

    Parameters
    ----------
    system : Cr3bp
    period_days, perilune_km : float, optional
        The target (give exactly one of these and `preset`).
    preset : str, optional
        A name from `NRHO_PRESETS`: "9:2" is the synodic-resonant NRHO of the Gateway design,
        period 2/9 of a synodic month ≈ 6.562 days (9 revolutions every 2 lunar months).
    northern : bool
        The northern mirror image instead of the southern orbit.
    family : HaloFamily, optional
        Search this family; default: the default family of `system` (computed once per μ and
        cached, ~0.1 s).

    Returns
    -------
    PeriodicOrbit
    """
    sys_ = _check_system(system)
    if sum(v is not None for v in (period_days, perilune_km, preset)) != 1:
        raise InputError("give exactly one of period_days, perilune_km, preset")
    if preset is not None:
        if preset not in NRHO_PRESETS:
            raise InputError(f"unknown preset {preset!r}; known: {sorted(NRHO_PRESETS)}")
        period_days = NRHO_PRESETS[preset]
    if family is None:
        family = _default_family(sys_.mu, bool(northern))
    elif family.system != sys_:
        raise InputError("family was computed for another system")
    elif family.northern != bool(northern):
        raise InputError("family's branch (northern/southern) does not match `northern`")
    return family.find(period_days=period_days, perilune_km=perilune_km)


# ---------------------------------------------------------------------------------------------
# The parameter box


def _s(mu: float, r1: float, r2: float) -> float:
    return (1.0 - mu) / r1**3 + mu / r2**3


@dataclass(frozen=True)
class ParameterBox:
    """The box of ranges ρ = (r1, r2) over which the LPV model and the observer are valid.

    r1 is the distance to the Earth, r2 to the Moon (normalized units). The LPV model (paper
    eqs. ``lft_dynamics``, ``sensor``) is affine in s = (1−μ)/r1³ + μ/r2³ (the diagonal of
    A21 is 1 − s, 1 − s, −s), 1/r1 and 1/r2. Each of these is strictly decreasing in each range,
    so over the box its extremes sit at corners: s ∈ [s(r1_max, r2_max), s(r1_min, r2_min)],
    1/r1 ∈ [1/r1_max, 1/r1_min], 1/r2 ∈ [1/r2_max, 1/r2_min].

    Parameters
    ----------
    r1_min, r1_max, r2_min, r2_max : float
        Positive, finite, min < max.
    mu : float
        Mass ratio used for s (default the paper's 0.01215).

    Raises
    ------
    ValueError
        (`cislunar_nav.InputError`) naming the offending field.
    """

    r1_min: float
    r1_max: float
    r2_min: float
    r2_max: float
    mu: float = 0.01215

    def __post_init__(self) -> None:
        for name in ("r1_min", "r1_max", "r2_min", "r2_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise InputError(f"{name} must be a real number, got {v!r}")
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be positive and finite, got {v!r}")
            object.__setattr__(self, name, float(v))
        for k in ("r1", "r2"):
            lo, hi = getattr(self, f"{k}_min"), getattr(self, f"{k}_max")
            if not lo < hi:
                raise InputError(f"{k}_min must be below {k}_max, got {lo!r} >= {hi!r}")
        if not (math.isfinite(self.mu) and 1e-12 <= self.mu <= 0.5):
            # The domain of Cr3bp (src/dynamics.rs MIN_MU).
            raise InputError(f"mu must lie in [1e-12, 0.5], got {self.mu!r}")
        object.__setattr__(self, "mu", float(self.mu))

    def as_tuple(self) -> tuple[float, float, float, float]:
        """(r1_min, r1_max, r2_min, r2_max)."""
        return (self.r1_min, self.r1_max, self.r2_min, self.r2_max)

    def contains(self, r1: ArrayLike, r2: ArrayLike) -> bool | np.ndarray:
        """Whether (r1, r2) lies in the closed box; elementwise for arrays."""
        a = np.asarray(r1, dtype=float)
        b = np.asarray(r2, dtype=float)
        inside = (a >= self.r1_min) & (a <= self.r1_max) & (b >= self.r2_min) & (b <= self.r2_max)
        return bool(inside) if inside.ndim == 0 else inside

    @property
    def s_range(self) -> tuple[float, float]:
        """(min, max) of s = (1−μ)/r1³ + μ/r2³ over the box: the corners (r1_max, r2_max) and
        (r1_min, r2_min), since s decreases in each range."""
        return (_s(self.mu, self.r1_max, self.r2_max), _s(self.mu, self.r1_min, self.r2_min))

    @property
    def inv_r1_range(self) -> tuple[float, float]:
        """(min, max) of 1/r1: (1/r1_max, 1/r1_min)."""
        return (1.0 / self.r1_max, 1.0 / self.r1_min)

    @property
    def inv_r2_range(self) -> tuple[float, float]:
        """(min, max) of 1/r2: (1/r2_max, 1/r2_min)."""
        return (1.0 / self.r2_max, 1.0 / self.r2_min)

    @property
    def nominal(self) -> tuple[float, float]:
        """Nominal ranges (r̄1, r̄2): the midpoints, as the paper takes them."""
        return (0.5 * (self.r1_min + self.r1_max), 0.5 * (self.r2_min + self.r2_max))

    @property
    def relative_spread(self) -> tuple[float, float]:
        """(r̃1, r̃2) of the LFT r_k = r̄_k (1 + δ_k r̃_k), |δ_k| ≤ 1: half-width over midpoint."""
        return (
            (self.r1_max - self.r1_min) / (self.r1_max + self.r1_min),
            (self.r2_max - self.r2_min) / (self.r2_max + self.r2_min),
        )

    def widened(self, margin: float) -> ParameterBox:
        """Each extreme moved out by the relative `margin`: min·(1 − m), max·(1 + m)."""
        if not (math.isfinite(margin) and 0 <= margin < 1):
            raise InputError(f"margin must lie in [0, 1), got {margin!r}")
        return ParameterBox(
            self.r1_min * (1 - margin),
            self.r1_max * (1 + margin),
            self.r2_min * (1 - margin),
            self.r2_max * (1 + margin),
            mu=self.mu,
        )

    def to_dataframe(self, units: Units | None = None) -> pd.DataFrame:
        """Table I layout for people: min and max of r1, r2 (normalized and km) and of the
        derived s, 1/r1, 1/r2."""
        import pandas as pd

        u = units if units is not None else Units()
        rows = {
            "r1": (self.r1_min, self.r1_max),
            "r2": (self.r2_min, self.r2_max),
            "r1 [km]": tuple(float(u.length_to_km(v)) for v in (self.r1_min, self.r1_max)),
            "r2 [km]": tuple(float(u.length_to_km(v)) for v in (self.r2_min, self.r2_max)),
            "s": self.s_range,
            "1/r1": self.inv_r1_range,
            "1/r2": self.inv_r2_range,
        }
        return pd.DataFrame(rows, index=["min", "max"])


#: The paper's Table I as printed.
PAPER_TABLE_I = ParameterBox(*_TABLE_I)


def _range_extremes(system: Cr3bp, x0: np.ndarray, duration: float) -> ParameterBox:
    r = _core_range_extremes(system, x0, float(duration), rtol=1e-12, atol=1e-12)
    return ParameterBox(*r, mu=system.mu)


def _revolution(system: Cr3bp, x0: np.ndarray) -> float:
    """Time of the second y = 0 crossing of a state on y = 0 (one revolution of a near-periodic
    symmetric orbit)."""
    sol = propagate(
        system,
        x0,
        (0.0, 2 * math.pi),
        t_eval=[],
        events=events.plane_crossing("y", 0.0, terminal=2),
    )
    if sol.status != 1:
        raise InputError("the state does not cross y = 0 twice within 2π TU; pass duration=")
    return float(sol.t_events[0][1])


def parameter_box(
    system: Cr3bp,
    orbit_or_trajectory: PeriodicOrbit | PropagationResult | ArrayLike,
    *,
    n_periods: float = 1,
    margin: float = 0.05,
    duration: float | None = None,
) -> ParameterBox:
    """The (r1, r2) box of an orbit or trajectory, widened by a relative margin.

    The extremes are the zeros of dr/dt (the `events.range_extremum` event, r·v = 0) located by
    the integrator on its 7th-order dense output, plus the end points of the span; no sampling.
    Each extreme is then widened: min·(1 − margin), max·(1 + margin).

    Parameters
    ----------
    system : Cr3bp
    orbit_or_trajectory : PeriodicOrbit, PropagationResult or array_like (6,)
        - a `PeriodicOrbit`: its state over `n_periods` periods;
        - a `PropagationResult`: the same trajectory re-integrated from its first state (last
          state if it ran backwards) over its span, with range events;
        - a state (6,): over `duration`, or if not given and the state is on y = 0, over
          `n_periods` revolutions, a revolution ending at its second y = 0 crossing (e.g.
          t ≈ 1.60997 for the paper's x(0)).
    n_periods : float
        Number of periods (orbit or state).
    margin : float
        Relative widening, in [0, 1). The paper's Table I is the corrected paper orbit with 5 %.
    duration : float, optional
        Span for a state (normalized time).

    Returns
    -------
    ParameterBox
    """
    sys_ = _check_system(system)
    if not (math.isfinite(n_periods) and n_periods > 0):
        raise InputError(f"n_periods must be positive and finite, got {n_periods!r}")
    if not (math.isfinite(margin) and 0 <= margin < 1):
        raise InputError(f"margin must lie in [0, 1), got {margin!r}")
    if isinstance(orbit_or_trajectory, PeriodicOrbit):
        if orbit_or_trajectory.system != sys_:
            raise InputError("the orbit was computed for another system")
        x0 = np.asarray(orbit_or_trajectory.state0)
        span = n_periods * orbit_or_trajectory.period
    elif isinstance(orbit_or_trajectory, PropagationResult):
        tr = orbit_or_trajectory
        if tr.t.size < 2:
            raise InputError("the trajectory needs at least two output times")
        span = float(tr.t[-1] - tr.t[0])
        x0 = np.ascontiguousarray(tr.y[:, 0] if span > 0 else tr.y[:, -1])
        span = abs(span)
    else:
        x0 = np.asarray(orbit_or_trajectory, dtype=float)
        if x0.shape != (6,):
            raise InputError(f"a state must have shape (6,), got {x0.shape}")
        if duration is not None:
            span = float(duration)
        elif abs(x0[1]) <= 1e-12:
            span = n_periods * _revolution(sys_, x0)
        else:
            raise InputError("a state off y = 0 needs duration=")
    return _range_extremes(sys_, x0, span).widened(margin)


# ---------------------------------------------------------------------------------------------
# Figures


def plot(
    orbit: PeriodicOrbit,
    *,
    n_points: int = 2000,
    units: Units | None = None,
    figsize: tuple[float, float] = (13.0, 4.4),
) -> Figure:
    """The orbit in the rotating frame, in km: x–y, x–z and y–z views, with the Moon (to
    scale), the perilune, x(0) and the Earth (at (−μ, 0, 0), ~384 000 km off the orbit's scale:
    in the x–y and x–z views an arrow at the left edge points to it; in the y–z view it lies
    behind the Moon).

    Returns a `matplotlib.figure.Figure` (created without pyplot, so no GUI backend is used).
    """
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    if not isinstance(orbit, PeriodicOrbit):
        raise TypeError(f"orbit must be a PeriodicOrbit, got {type(orbit).__name__}")
    u = units if units is not None else orbit.units
    mu = orbit.system.mu
    t = np.linspace(0.0, orbit.period, max(int(n_points), 16))
    sol = orbit.propagate(t_eval=t, events=events.range_extremum("moon", direction=1))
    xyz = np.asarray(u.length_to_km(sol.y[:3]))
    moon = np.asarray(u.length_to_km(np.array([1.0 - mu, 0.0, 0.0])))
    earth_dist = float(u.length_to_km(1.0))  # Moon–Earth distance
    yev = sol.y_events[0]
    if len(yev):
        r2 = np.linalg.norm(yev[:, :3] - np.array([1.0 - mu, 0.0, 0.0]), axis=1)
        peri = np.asarray(u.length_to_km(yev[int(np.argmin(r2)), :3]))
    else:  # the perilune is at t = 0 (not an event)
        peri = xyz[:, 0]
    moon_r = 1737.4  # mean lunar radius, km

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(1, 3)
    views = ((0, 1, "x", "y"), (0, 2, "x", "z"), (1, 2, "y", "z"))
    for ax, (i, j, a, b) in zip(axes, views, strict=True):
        ax.plot(xyz[i], xyz[j], lw=1.2, color="C0", label="orbit")
        ax.add_patch(_circle((moon[i], moon[j]), moon_r, color="0.55", label="Moon"))
        ax.plot(peri[i], peri[j], "v", color="C3", ms=7, label="perilune")
        ax.plot(xyz[i, 0], xyz[j, 0], "o", color="C2", ms=5, label="x(0)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{a} [km]")
        ax.set_ylabel(f"{b} [km]")
        ax.set_title(f"{a}–{b}")
        ax.grid(True, lw=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        if i == 0:
            # The Earth lies ~384 000 km to the −x side, off any NRHO view: an arrow at the
            # left edge points to it (placed in axes coordinates, so independent of limits).
            ax.annotate(
                f"Earth ({earth_dist:,.0f} km)",
                xy=(0.0, 0.06),
                xycoords="axes fraction",
                xytext=(0.12, 0.06),
                textcoords="axes fraction",
                arrowprops={"arrowstyle": "->", "color": "C9"},
                color="C9",
                va="center",
                fontsize=8,
            )
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(
        f"{orbit.branch} L2 halo: T = {orbit.period_days:.3f} d, "
        f"perilune {orbit.perilune_km:.0f} km, apolune {orbit.apolune_km:.0f} km "
        "(rotating frame)"
    )
    return fig


def _circle(center: tuple[float, float], radius: float, **kwargs: Any) -> Any:
    from matplotlib.patches import Circle

    return Circle(center, radius, **kwargs)
