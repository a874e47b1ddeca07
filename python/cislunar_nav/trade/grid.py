"""The grid of a sweep: its points, the keys derived from the scenario, designs per point."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core import InputError
from ..filters import HinfObserver
from ..simulation import Scenario
from ._common import _ObserverSpec

DERIVED_KEYS = ("outage_hours", "initial_error_scale")


class SweepError(RuntimeError):
    """A sweep lost a chunk of runs: a worker died, a task failed or rows went missing.

    No table is returned or written when this is raised.
    """


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep grid: its index, the grid values and the scenario they give.

    Attributes
    ----------
    index : int
        Position in the product order.
    values : dict
        Grid key → value at this point.
    scenario : Scenario
        The point's scenario (`point_scenario`).
    """

    index: int
    values: dict[str, Any]
    scenario: Scenario


def point_scenario(scenario: Scenario, changes: Mapping[str, Any]) -> Scenario:
    """The scenario of one grid point: `scenario` with `changes` (grid key → value) applied.

    Scenario fields are replaced first (and checked by `Scenario`); then the derived keys,
    which read the changed scenario:

    - ``outage_hours`` (h ≥ 0): one window with no measurement at all, h hours long, centred
      on the middle of the run, [T/2 − h/2, T/2 + h/2] clipped to [0, T], added to the
      scenario's own ``outages``; 0 adds none. Centred, so the filters have converged before
      it and the run shows the recovery after it, whatever the duration.
    - ``initial_error_scale`` (s ≥ 0): ``x0_error`` multiplied by s. The EKF and UKF take
      P0 = diag(x̃(0)²) (`filters.default_P0`), so their initial covariance scales with it.

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    changes : mapping of str to value
        Grid key → value.

    Returns
    -------
    Scenario
        The point's scenario.
    """
    known = {f.name for f in dataclasses.fields(Scenario)}
    unknown = sorted(set(changes) - known - set(DERIVED_KEYS))
    if unknown:
        raise InputError(
            f"grid: unknown key(s) {unknown} (expected Scenario fields or {list(DERIVED_KEYS)})"
        )
    fields = {k: v for k, v in changes.items() if k in known}
    sc = scenario.replace(**fields) if fields else scenario
    if "initial_error_scale" in changes:
        s = _nonnegative("initial_error_scale", changes["initial_error_scale"])
        sc = sc.replace(x0_error=tuple(s * e for e in sc.x0_error))
    if "outage_hours" in changes:
        h = _nonnegative("outage_hours", changes["outage_hours"])
        if h > 0:
            half = float(sc.units.s_to_time(h * 3600.0)) / 2
            mid = sc.duration / 2
            window = (max(0.0, mid - half), min(sc.duration, mid + half))
            sc = sc.replace(outages=(*sc.outages, window))
    return sc


def _nonnegative(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
        raise InputError(f"grid key {key!r}: values must be finite numbers >= 0, got {v!r}")
    return float(v)


def grid_points(scenario: Scenario, grid: Mapping[Any, Sequence[Any]]) -> list[SweepPoint]:
    """The Cartesian product of `grid`, first key slowest (``itertools.product`` order).

    A key may name several fields that move together (a zipped axis): a tuple of names, or
    one string of comma-separated names (the form a TOML file can write), with a sequence of
    equally long tuples as values. ``{("eta_min_arcsec", "eta_max_arcsec"): [(50, 500),
    (100, 1000)]}`` is one axis of two points, crossed with the other keys as any axis is;
    each name still gets its own column in the table.

    Raises
    ------
    ValueError
        An empty grid, a key with no values (or a single string for values), an unknown key,
        a paired value of the wrong length, or a value that gives a bad scenario: the message
        names the key.

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    grid : mapping of str (or tuple of str) to sequence
        Grid key (a Scenario field or a derived key of `point_scenario`, or a tuple of them
        moved together) → values.

    Returns
    -------
    list of SweepPoint
        One per point, in product order.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if not isinstance(grid, Mapping):
        raise TypeError(f"grid must be a mapping of key to values, got {type(grid).__name__}")
    if not grid:
        raise InputError("grid is empty: give at least one key with values")
    axes = [_axis(scenario, key, grid[key]) for key in grid]
    names = [n for axis_names, _ in axes for n in axis_names]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise InputError(f"grid: key(s) {repeated} appear in more than one axis")
    points = []
    for i, combo in enumerate(itertools.product(*(vals for _, vals in axes))):
        changes = {
            n: v
            for (axis_names, _), tup in zip(axes, combo, strict=True)
            for n, v in zip(axis_names, tup, strict=True)
        }
        try:
            sc = point_scenario(scenario, changes)
        except ValueError as e:
            raise InputError(f"grid point {changes}: {e}") from e
        points.append(SweepPoint(i, changes, sc))
    return points


def _axis(scenario: Scenario, key: Any, v: Any) -> tuple[tuple[str, ...], list[tuple[Any, ...]]]:
    """One axis of the grid: its names (one, or several zipped) and its value tuples."""
    known = {f.name for f in dataclasses.fields(Scenario)} | set(DERIVED_KEYS)
    if isinstance(key, tuple):
        names = tuple(str(k) for k in key)
    else:
        names = tuple(k.strip() for k in str(key).split(","))
    for k in names:
        if k not in known:
            raise InputError(
                f"grid: unknown key {k!r} (expected a Scenario field or one of "
                f"{list(DERIVED_KEYS)})"
            )
    label = ", ".join(names)
    if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
        raise InputError(f"grid key {label!r}: give a sequence of values, got {v!r}")
    values = list(v)
    if not values:
        raise InputError(f"grid key {label!r} has no values")
    if len(names) == 1:
        values = [(x,) for x in values]
    else:
        for x in values:
            if isinstance(x, (str, bytes)) or not isinstance(x, Iterable) or len(x) != len(names):
                raise InputError(
                    f"grid key {label!r}: each value must be a tuple of {len(names)} "
                    f"(one per name), got {x!r}"
                )
    # NumPy scalars (from np.linspace, say) as Python ones: Scenario and the table's
    # columns then see plain numbers.
    return names, [tuple(y.item() if isinstance(y, np.generic) else y for y in x) for x in values]


class synthesize_per_point:  # noqa: N801 - used like a function
    """A design that follows the grid: synthesized for each point's scenario.

    ``designs={"paper": synthesize_per_point("paper")}`` gives, at each point, the design
    ``synthesis.synthesize(LpvModel.paper(sc.box, mu=sc.mu), sc.box, weights=weights,
    noise=sc.noise_spec(), max_speed=sc.max_speed, **options)``, run with the scenario's
    ``range_threshold`` and ``clamp_to_box`` (as `reproduce` does). Designs are synthesized on
    this machine before any run starts, once per distinct input (μ, box, disk radius and, for
    ``weights="noise"``, the noise the scenario draws), and cached.

    Parameters
    ----------
    weights : {"paper", "noise", "model"}
        The weight preset of `synthesis.synthesize`.
    **options
        Further options of `synthesis.synthesize` (e.g. ``polytope``).
    """

    def __init__(self, weights: str = "paper", **options: Any) -> None:
        if weights not in ("paper", "noise", "model"):
            raise InputError(f"weights must be 'paper', 'noise' or 'model', got {weights!r}")
        self.weights = weights
        self.options = options
        self._cache: dict[tuple[Any, ...], Any] = {}

    def __repr__(self) -> str:
        return f"synthesize_per_point({self.weights!r})"

    def __call__(self, sc: Scenario) -> HinfObserver:
        from ..model import LpvModel
        from ..synthesis import synthesize

        noise_key: tuple[Any, ...] = ()
        if self.weights == "noise":
            noise_key = (sc.process_sigma, sc.eta_min_arcsec, sc.eta_max_arcsec, sc.dt)
        key = (sc.mu, sc.box, sc.max_speed, noise_key)
        if key not in self._cache:
            self._cache[key] = synthesize(
                LpvModel.paper(sc.box, mu=sc.mu),
                sc.box,
                weights=self.weights,
                noise=sc.noise_spec(),
                max_speed=sc.max_speed,
                **self.options,
            )
        return HinfObserver(
            self._cache[key], range_threshold=sc.range_threshold, clamp_to_box=sc.clamp_to_box
        )


def _resolve_designs(
    filters: Sequence[str], designs: Mapping[str, Any] | None, sc: Scenario
) -> dict[str, _ObserverSpec]:
    """The observers of one point: designs as given, callables called with its scenario."""
    out: dict[str, _ObserverSpec] = {}
    for name in filters:
        if not name.startswith(("hinf:", "h2:")):
            continue
        key = name.split(":", 1)[1]
        if designs is None or key not in designs:
            known = sorted(designs) if designs else []
            raise InputError(f"filters: {name!r} names no design in `designs` (known: {known})")
        d = designs[key]
        if callable(d) and not isinstance(d, HinfObserver):
            d = d(sc)
        out[key] = _ObserverSpec.of(d, key)
    return out
