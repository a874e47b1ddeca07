"""The box of ranges ρ = (r1, r2) (the paper's Table I) as the package's one box type.

Every function that takes a box (the synthesis, the noise models, the LFT, the scenario)
reads it with `as_box`, and the core checks it (``src/range_box.rs``): finite, positive,
min below max, with an `InputError` naming the bound.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from . import _core, paper
from ._core import InputError
from .units import Units

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["ParameterBox", "as_box"]

_NAMES = ("r1_min", "r1_max", "r2_min", "r2_max")


def as_box(box: object) -> tuple[float, float, float, float]:
    """The bounds of `box`, checked by the core.

    Parameters
    ----------
    box : ParameterBox, (r1_min, r1_max, r2_min, r2_max), or an object with those attributes
        The box (DU).

    Returns
    -------
    tuple of 4 floats
        (r1_min, r1_max, r2_min, r2_max).

    Raises
    ------
    InputError
        Not a box of four real numbers, or bounds that are not finite, positive and increasing.
    """
    if all(hasattr(box, n) for n in _NAMES):
        vals = tuple(getattr(box, n) for n in _NAMES)
    else:
        try:
            vals = tuple(box)  # type: ignore[arg-type]
        except TypeError:
            raise InputError(
                "box must be (r1_min, r1_max, r2_min, r2_max) or have those attributes, "
                f"got {box!r}"
            ) from None
        if len(vals) != 4:
            raise InputError(
                f"box must have 4 values (r1_min, r1_max, r2_min, r2_max), got {box!r}"
            )
    for name, v in zip(_NAMES, vals, strict=True):
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise InputError(f"{name} must be a real number, got {v!r}")
    return _core._range_box(tuple(float(v) for v in vals))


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
        vals = as_box(tuple(getattr(self, n) for n in _NAMES))
        for name, v in zip(_NAMES, vals, strict=True):
            object.__setattr__(self, name, v)
        if not (math.isfinite(self.mu) and 1e-12 <= self.mu <= 0.5):
            # The domain of Cr3bp (src/dynamics.rs MIN_MU).
            raise InputError(f"mu must lie in [1e-12, 0.5], got {self.mu!r}")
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
