"""The envelope of the ranges along an orbit: the parameter box of the design (Table I)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .. import events, paper
from .._core import Cr3bp, InputError
from .._core import _range_extremes as _core_range_extremes
from ..integration import PropagationResult, propagate
from ..units import Units

if TYPE_CHECKING:
    import pandas as pd

from ._common import _TABLE_I, _check_system
from .periodic import PeriodicOrbit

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
    mu: float = paper.MU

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
        if not (math.isfinite(self.mu) and 0 < self.mu <= 0.5):
            raise InputError(f"mu must lie in (0, 0.5], got {self.mu!r}")
        object.__setattr__(self, "mu", float(self.mu))

    def as_tuple(self) -> tuple[float, float, float, float]:
        """(r1_min, r1_max, r2_min, r2_max).

        Returns
        -------
        tuple of 4 floats
            The bounds, DU.
        """
        return (self.r1_min, self.r1_max, self.r2_min, self.r2_max)

    def contains(self, r1: ArrayLike, r2: ArrayLike) -> bool | np.ndarray:
        """Whether (r1, r2) lies in the closed box; elementwise for arrays.

        Parameters
        ----------
        r1, r2 : float or array_like
            Ranges (DU), broadcast together.

        Returns
        -------
        bool or ndarray of bool
            Inside (bounds included).
        """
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
        """Each extreme moved out by the relative `margin`: min·(1 − m), max·(1 + m).

        Parameters
        ----------
        margin : float
            Relative margin m ≥ 0 (the paper's Table I: 0.05).

        Returns
        -------
        ParameterBox
            The widened box.
        """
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
        derived s, 1/r1, 1/r2.

        Parameters
        ----------
        units : Units, optional
            Scales for the km columns; default Earth–Moon.

        Returns
        -------
        DataFrame
            Rows ``min`` and ``max``, one column per quantity.
        """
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
