"""Figures of orbits in km."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .. import events
from ..units import Units

if TYPE_CHECKING:
    from matplotlib.figure import Figure

from .periodic import PeriodicOrbit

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

    Parameters
    ----------
    orbit : PeriodicOrbit
        The orbit to draw.
    n_points : int
        Samples along one period.
    units : Units, optional
        Scales to km; default Earth–Moon.
    figsize : (float, float)
        Figure size in inches.

    Returns
    -------
    matplotlib.figure.Figure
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
