"""Built-in event descriptions for `cislunar_nav.propagate`.

Events are evaluated inside the Rust integrator (no Python callback per step), located on the
7th-order dense output by Brent's method, and reported in `.t_events` / `.y_events` in the order
they are passed. `direction` follows scipy: +1 for g rising through zero, −1 for falling, 0 for
both. `terminal` follows scipy too: False records, True stops at the first occurrence, an
integer k stops at the k-th. A zero of g at the initial time is not a crossing.
"""

from __future__ import annotations

from ._core import Event, InputError

_AXES = {"x": 0, "y": 1, "z": 2, "vx": 3, "vy": 4, "vz": 5}

__all__ = ["Event", "distance", "plane_crossing", "range_extremum"]


def _terminal(terminal: bool | int) -> int:
    if isinstance(terminal, bool):
        return int(terminal)
    if isinstance(terminal, int) and terminal >= 0:
        return terminal
    raise InputError(f"terminal must be a bool or a non-negative int, got {terminal!r}")


def _direction(direction: int) -> int:
    if direction not in (-1, 0, 1):
        raise InputError(f"direction must be -1, 0 or +1, got {direction!r}")
    return int(direction)


def plane_crossing(
    axis: str, value: float = 0.0, *, direction: int = 0, terminal: bool | int = False
) -> Event:
    """The state component `axis` ('x', 'y', 'z', 'vx', 'vy' or 'vz') crossing `value`.

    ``plane_crossing("y", 0.0, direction=+1)`` finds crossings of the x–z plane with ẏ > 0.

    Parameters
    ----------
    axis : {'x', 'y', 'z', 'vx', 'vy', 'vz'}
        The state component.
    value : float
        The level it crosses (normalized units).
    direction : {-1, 0, 1}
        As in scipy's events: the sign of the component's rate at the crossing (0: both).
    terminal : bool or int
        Stop the integration at the first (or the n-th) occurrence.

    Returns
    -------
    Event
        A built-in event for `cislunar_nav.propagate`.
    """
    try:
        index = _AXES[axis]
    except (KeyError, TypeError):
        raise InputError(f"axis must be one of {sorted(_AXES)}, got {axis!r}") from None
    return Event.component(index, float(value), _direction(direction), _terminal(terminal))


def distance(
    body: str, radius: float, *, direction: int = -1, terminal: bool | int = False
) -> Event:
    """The distance to `body` ('earth' or 'moon') crossing `radius` (normalized units).

    The default direction −1 reports the distance falling below the radius.

    Parameters
    ----------
    body : {'earth', 'moon'}
        The primary.
    radius : float
        Distance from the primary's centre (DU).
    direction : {-1, 0, 1}
        As in scipy's events: the sign of the event function's slope at the zero.
    terminal : bool or int
        Stop the integration at the first (or the n-th) occurrence.

    Returns
    -------
    Event
        A built-in event for `cislunar_nav.propagate`.
    """
    return Event.distance(body, float(radius), _direction(direction), _terminal(terminal))


def range_extremum(body: str, *, direction: int = 0, terminal: bool | int = False) -> Event:
    """An extremum of the range to `body`: dr/dt = 0. Direction +1 gives minima (perilune for
    the Moon), −1 maxima.

    Parameters
    ----------
    body : {'earth', 'moon'}
        The primary.
    direction : {-1, 0, 1}
        +1 minima, −1 maxima, 0 both.
    terminal : bool or int
        Stop the integration at the first (or the n-th) occurrence.

    Returns
    -------
    Event
        A built-in event for `cislunar_nav.propagate`.
    """
    return Event.range_extremum(body, _direction(direction), _terminal(terminal))
