"""When each body can be seen: occultations, Sun exclusion, outage windows, and the gaps
along the paper's NRHO."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .. import _core, paper
from .._arrays import as_real
from .._core import Cr3bp, InputError
from ..units import Units
from ._common import (
    _BITS,
    EARTH_RADIUS_KM,
    MOON_RADIUS_KM,
    SYNODIC_MONTH_DAYS,
    _check_system,
    _rows,
)

# --------------------------------------------------------------------------------------------
# Visibility


def _gaps(t: np.ndarray, hidden: np.ndarray) -> list[tuple[float, float]]:
    """Maximal runs of hidden samples as (start, end) times. A gap starts halfway between the
    last visible and the first hidden sample and ends halfway between the last hidden and the
    next visible one (at the first/last sample at the ends of the record), so a sample stands
    for the half-intervals around it."""
    if hidden.size == 0 or not hidden.any():
        return []
    h = hidden.astype(np.int8)
    edges = np.diff(np.concatenate([[0], h, [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    out = []
    for i, j in zip(starts, ends, strict=True):
        a = t[0] if i == 0 else 0.5 * (t[i - 1] + t[i])
        b = t[-1] if j == t.size - 1 else 0.5 * (t[j] + t[j + 1])
        out.append((float(a), float(b)))
    return out


@dataclass(frozen=True, eq=False)
class Visibility:
    """Which body can be measured at each sample, and why not.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times, TU.
    code : ndarray of uint8 (N,)
        Bit set per sample: 1 Earth behind the Moon, 2 Moon behind the Earth, 4 Earth in the
        Sun-exclusion cone, 8 Moon in the cone, 16 inside an outage window; in a truth run's
        codes also 32 inside an Earth-outage window and 64 a dropped sample.
    units : Units
        For the durations in hours.
    """

    t: np.ndarray
    code: np.ndarray
    units: Units

    def _bit(self, name: str) -> np.ndarray:
        return (self.code & _BITS[name]) != 0

    @property
    def earth_occulted(self) -> np.ndarray:
        """The Earth is behind the Moon."""
        return self._bit("earth_occulted")

    @property
    def moon_occulted(self) -> np.ndarray:
        """The Moon is behind the Earth."""
        return self._bit("moon_occulted")

    @property
    def earth_sun(self) -> np.ndarray:
        """The Earth's line of sight is inside the Sun-exclusion cone."""
        return self._bit("earth_sun")

    @property
    def moon_sun(self) -> np.ndarray:
        """The Moon's line of sight is inside the Sun-exclusion cone."""
        return self._bit("moon_sun")

    @property
    def outage(self) -> np.ndarray:
        """The sample is inside an outage window."""
        return self._bit("outage")

    @property
    def earth_outage(self) -> np.ndarray:
        """The sample is inside an Earth-outage window (truth codes only)."""
        return self._bit("earth_outage")

    @property
    def dropped(self) -> np.ndarray:
        """The sample was dropped (truth codes only)."""
        return self._bit("dropped")

    @property
    def earth(self) -> np.ndarray:
        """The Earth is measured."""
        return ~(
            self.earth_occulted | self.earth_sun | self.outage | self.earth_outage | self.dropped
        )

    @property
    def moon(self) -> np.ndarray:
        """The Moon is measured."""
        return ~(self.moon_occulted | self.moon_sun | self.outage | self.dropped)

    @property
    def both(self) -> np.ndarray:
        """Both bodies are measured (the range solver needs both)."""
        return self.earth & self.moon

    @property
    def mask(self) -> np.ndarray:
        """(N, 2) bool: columns Earth, Moon visible (the ``visible`` of `solve_ranges`)."""
        return np.column_stack([self.earth, self.moon])

    def gaps(self, body: Literal["earth", "moon", "both"] = "both") -> list[tuple[float, float]]:
        """Gaps (start, end) in TU for `body` (``"both"``: either body missing).

        Parameters
        ----------
        body : {'earth', 'moon', 'both'}
            Which body's gaps.

        Returns
        -------
        list of (float, float)
            (start, end) of each gap, in time order.
        """
        vis = {"earth": self.earth, "moon": self.moon, "both": self.both}.get(body)
        if vis is None:
            raise InputError(f"body must be 'earth', 'moon' or 'both', got {body!r}")
        return _gaps(self.t, ~vis)

    def summary(self) -> pd.DataFrame:
        """Fraction visible, number of gaps and gap durations per body.

        Fractions are time-weighted with the half-interval rule of `gaps` (for uniform
        sampling, the fraction of samples).

        Returns
        -------
        pandas.DataFrame
            Index earth, moon, both; columns ``fraction_visible``, ``n_gaps``,
            ``longest_gap_tu``, ``longest_gap_hours``, ``total_gap_hours``.
        """
        span = float(self.t[-1] - self.t[0]) if self.t.size > 1 else 0.0
        hours = self.units.time_s / 3600.0
        rows = {}
        for body in ("earth", "moon", "both"):
            g = self.gaps(body)  # type: ignore[arg-type]
            lengths = np.array([b - a for a, b in g]) if g else np.zeros(0)
            total = float(lengths.sum())
            if self.t.size == 0:
                frac = math.nan
            elif span > 0:
                frac = 1.0 - total / span
            else:
                frac = float(
                    np.mean({"earth": self.earth, "moon": self.moon, "both": self.both}[body])
                )
            longest = float(lengths.max()) if lengths.size else 0.0
            rows[body] = {
                "fraction_visible": frac,
                "n_gaps": len(g),
                "longest_gap_tu": longest,
                "longest_gap_hours": longest * hours,
                "total_gap_hours": total * hours,
            }
        return pd.DataFrame.from_dict(rows, orient="index")


def visibility(
    system: Cr3bp,
    t: ArrayLike,
    states: ArrayLike,
    *,
    sun_exclusion_deg: float | None = None,
    sun_phase: float = 0.0,
    outages: Sequence[tuple[float, float]] = (),
    earth_radius_km: float = EARTH_RADIUS_KM,
    moon_radius_km: float = MOON_RADIUS_KM,
    units: Units | None = None,
) -> Visibility:
    """Visibility of the Earth and the Moon along a trajectory.

    A body is hidden when the line of sight to its centre passes within the other body's
    radius with the other body in front (occultation), when its line of sight is within
    `sun_exclusion_deg` of the Sun, or inside an outage window. A hidden body gives no
    measurement at that sample.

    Parameters
    ----------
    system : Cr3bp
    t : array_like, shape (N,)
        Sample times in TU, strictly increasing.
    states : array_like, shape (N, 6)
        States at those times.
    sun_exclusion_deg : float, optional
        Sun-exclusion half-angle in degrees, in (0, 180); default none.
    sun_phase : float
        Angle (rad) of the Sun direction from +x at t = 0; it then turns clockwise at
        ω_s = 2π T*/(synodic month). 0: new moon (Sun beyond the Moon).
    outages : sequence of (t_start, t_end)
        Windows [t_start, t_end) in TU with no measurement.
    earth_radius_km, moon_radius_km : float
        Radii of the occulting bodies.
    units : Units, optional
        Length and time scales (default Earth–Moon); radii are divided by L*, ω_s uses T*.

    Returns
    -------
    Visibility
    """
    sys_ = _check_system(system)
    u = units or Units()
    ts = np.ascontiguousarray(as_real(t, "t").reshape(-1))
    if not np.isfinite(ts).all():
        raise InputError("t must be finite")
    xs, _ = _rows(states, 6, "states")
    if ts.shape[0] != xs.shape[0]:
        raise InputError(f"t has {ts.shape[0]} samples and states {xs.shape[0]}")
    if ts.size > 1 and not np.all(np.diff(ts) > 0):
        raise InputError("t must be strictly increasing")
    psi = None
    if sun_exclusion_deg is not None:
        psi = math.radians(float(sun_exclusion_deg))
    win = np.asarray(outages, dtype=float).reshape(-1, 2) if len(outages) else np.zeros((0, 2))
    sun_rate = 2.0 * math.pi * u.time_s / (SYNODIC_MONTH_DAYS * 86_400.0)
    settings = {
        "earth_radius": float(earth_radius_km) / u.length_km,
        "moon_radius": float(moon_radius_km) / u.length_km,
        "sun_exclusion": psi,
        "sun_phase": float(sun_phase),
        "sun_rate": sun_rate,
        "outages": np.ascontiguousarray(win),
    }
    code = _core._visibility(sys_, ts, xs, settings)
    return Visibility(t=ts, code=code, units=u)


#: Most samples `paper_nrho_visibility` stores: 2 GiB of 6-state rows (the core's cap).
_MAX_VISIBILITY_SAMPLES = (2 << 30) // 48


def paper_nrho_visibility(
    *,
    n_periods: float = 4.0,
    dt_minutes: float = 10.0,
    sun_exclusion_deg: float | None = 30.0,
    sun_phase: float = 0.0,
    outages: Sequence[tuple[float, float]] = (),
) -> Visibility:
    """Visibility along the paper's NRHO (`paper.X0`, revolutions of `paper.REVOLUTION` TU).

    Propagates the orbit with `cislunar_nav.propagate` (DOP853, 1e-12) and samples it every
    `dt_minutes`; ``.summary()`` gives the gap table quoted in the README.

    Parameters
    ----------
    n_periods : float
        Length of the record in orbital periods (4 periods ≈ 28 days ≈ one synodic month).
    dt_minutes : float
        Sample interval in minutes.
    sun_exclusion_deg, sun_phase, outages
        As in `visibility`.

    Returns
    -------
    Visibility
    """
    from ..integration import propagate

    for name, v in (("n_periods", n_periods), ("dt_minutes", dt_minutes)):
        if not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be positive and finite, got {v!r}")
    u = Units()
    dt = float(dt_minutes) * 60.0 / u.time_s
    tf = float(n_periods) * paper.REVOLUTION
    # The states are stored at every sample (48 bytes each): refuse before building the time
    # grid what the core's 2 GiB cap on stored output would refuse after it.
    n = tf / dt + 1 if dt > 0 else math.inf  # 5e-324 minutes is 0 TU
    if not n <= _MAX_VISIBILITY_SAMPLES:
        raise InputError(
            f"n_periods = {n_periods!r} at dt_minutes = {dt_minutes!r} gives {n:.3e} samples, "
            f"above {_MAX_VISIBILITY_SAMPLES:.1e}; use fewer periods or a larger dt_minutes"
        )
    t = np.arange(0.0, tf + 0.5 * dt, dt)
    t = t[t <= tf]
    system = Cr3bp()
    sol = propagate(system, np.array(paper.X0), (0.0, tf), t_eval=t)
    return visibility(
        system,
        sol.t,
        sol.y.T,
        sun_exclusion_deg=sun_exclusion_deg,
        sun_phase=sun_phase,
        outages=outages,
        units=u,
    )
