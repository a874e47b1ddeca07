"""What the study modules share: the table's columns and the H∞ observers a study names."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from .._arrays import as_count as _count
from .._core import InputError
from ..analysis import AXES
from ..filter_names import filter_key
from ..filters import HinfObserver, observer_core
from ..filters.estimator import PRESETS, EstimatorSettings
from ..filters.observer import check_sample_interval
from ..simulation import Scenario
from ..synthesis import ObserverDesign

#: Metric columns of the study table, after ``run``, ``filter`` and ``label``.
COLUMNS = (
    [f"rms_{a}" for a in AXES]
    + [f"max_{a}" for a in AXES]
    + ["nees_mean", "nees_inside", "diverged"]
)


#: The unit of every column of a study table (``DataFrame.attrs["units"]``): normalized
#: lengths (DU, 1 DU = 384 400 km for the Earth–Moon units) and velocities (VU = DU/TU);
#: `in_km` gives the same table in km and m/s with the units in the column names.
COLUMN_UNITS: dict[str, str] = {
    "run": "-",
    "filter": "-",
    "label": "-",
    **{f"{k}_{a}": ("DU" if a in ("x", "y", "z") else "VU") for k in ("rms", "max") for a in AXES},
    "nees_mean": "-",
    "nees_inside": "fraction",
    "diverged": "bool",
}


def label_table(df: pd.DataFrame, scenario: Scenario, **extra: Any) -> pd.DataFrame:
    """Attach the table convention to a study table, in place: ``attrs["units"]`` (column →
    unit), ``attrs["scenario"]`` (the scenario as TOML) and `extra` entries. `write_parquet`
    stores the attrs in the file's metadata and `read_parquet` gives them back."""
    units = {c: COLUMN_UNITS.get(c, "as the Scenario field") for c in df.columns}
    df.attrs.update({"units": units, "scenario": scenario.to_toml(), **extra})
    return df


class _ObserverSpec(NamedTuple):
    """What the study core needs of an H∞ observer: small and picklable (shipped to workers)."""

    model: Any
    L: np.ndarray
    settings: dict[str, Any]
    dmc: Any = None
    #: The Δt of a per-sample gain (`filters.observer.per_sample_dt`), None for a continuous one.
    sample_dt: float | None = None
    #: A scheduled design's wrap of the core observer (its ``wrap_core``: L(θ), L(t) or the
    #: arcs' gains at each sample), None for a constant gain.
    wrap: Any = None

    @classmethod
    def of(cls, d: Any, key: str) -> _ObserverSpec:
        """The spec of ``designs[key]`` (an ObserverDesign, a HinfObserver or a spec)."""
        if isinstance(d, _ObserverSpec):
            return d
        if not isinstance(d, (ObserverDesign, HinfObserver)):
            # The value itself when it is short (None, a number, a name); a design's repr runs
            # to pages of arrays, so its type instead.
            short = d is None or isinstance(d, str | int | float)
            got = repr(d) if short else f"a {type(d).__name__}"
            raise InputError(
                f"designs[{key!r}] must be an ObserverDesign or a HinfObserver, got {got} "
                "(an H2-type design runs as filters.HinfObserver(design))"
            )
        obs = d if isinstance(d, HinfObserver) else HinfObserver(d)
        wrap = getattr(obs.design, "wrap_core", None)
        return cls(obs.design.model, obs.L, obs.settings, obs.dmc, obs.sample_dt, wrap)

    def core(self) -> Any:
        """The core's observer (`_core.HinfObserverCore`) with these settings, scheduled as
        the design schedules it (the same core `filters.HinfObserver` builds)."""
        return observer_core(self.model, self.L, self.settings, self.dmc, self.wrap)


def _observer_args(name: str, designs: Mapping[str, Any] | None, dt: float | None) -> Any:
    key = name.split(":", 1)[1]
    if designs is None or key not in designs:
        known = sorted(designs) if designs else []
        raise InputError(f"filters: {name!r} names no design in `designs` (known: {known})")
    d = designs[key]
    spec = None if isinstance(d, HinfObserver) else _ObserverSpec.of(d, key)
    if dt is not None:
        sample_dt = d.sample_dt if spec is None else spec.sample_dt
        check_sample_interval(sample_dt, dt, f"designs[{key!r}]")
    return d._core if spec is None else spec.core()


def _estimator_spec(name: str, estimators: Mapping[str, Any] | None) -> dict[str, Any]:
    """The core's spec of ``"est:<key>"``: ``estimators[key]``, else the preset of that name."""
    key = name.split(":", 1)[1]
    if estimators is not None and key in estimators:
        e = estimators[key]
    elif key in PRESETS:
        e = PRESETS[key]
    else:
        known = sorted(set(estimators or ()) | set(PRESETS))
        raise InputError(f"filters: {name!r} names no estimator (known: {known})")
    if not isinstance(e, EstimatorSettings):
        raise InputError(f"estimators[{key!r}] must be an EstimatorSettings, got {e!r}")
    return e._spec()


def _filter_kinds(
    names: list[str],
    designs: Mapping[str, Any] | None,
    estimators: Mapping[str, Any] | None = None,
    dt: float | None = None,
) -> tuple[list[str], list[Any], list[dict[str, Any]]]:
    """The core's filter kinds, observers and estimator specs for filter `names` (checked; a
    per-sample gain against the scenario's `dt` when given)."""
    if not names:
        raise InputError("filters is empty")
    if len(set(names)) != len(names):
        raise InputError(f"filters must be unique, got {names}")
    kinds: list[str] = []
    observers: list[Any] = []
    specs: list[dict[str, Any]] = []
    for name in names:
        if name in ("ekf", "ukf"):
            kinds.append(name)
        elif name.startswith(("hinf:", "h2:")):
            # An H2-type design is run by the same observer (`filters.HinfObserver`).
            kinds.append("hinf")
            observers.append(_observer_args(name, designs, dt))
        elif name.startswith("est:"):
            kinds.append("estimator")
            specs.append(_estimator_spec(name, estimators))
        else:
            raise InputError(
                f"filters: unknown filter {name!r} (expected 'ekf', 'ukf', 'hinf:<design>', "
                "'h2:<design>' or 'est:<estimator>')"
            )
    return kinds, observers, specs


def _check_prior(scenario: Scenario, names: Sequence[str], initial_error: str) -> None:
    """The EKF/UKF's P0 = diag(x̃(0)²), and drawn initial errors, need every x̃(0) nonzero."""
    needs = initial_error == "drawn" or any(
        n in ("ekf", "ukf") or n.startswith("est:") for n in names
    )
    if needs and not all(e != 0 for e in scenario.x0_error):
        raise InputError(
            "scenario field 'x0_error': the EKF/UKF prior P0 = diag(x̃(0)²) (and drawn initial "
            f"errors) need every component nonzero, got {scenario.x0_error}"
        )


def check_study(
    filters: Any,
    n_runs: Any,
    *,
    seed: Any,
    n_threads: Any,
    divergence_threshold: Any,
    initial_error: Any,
) -> list[str]:
    """The checks a study's arguments get before anything runs (`monte_carlo` and `sweep`
    both), one place for them; returns the filter names."""
    if isinstance(filters, str):
        raise TypeError("filters must be a sequence of names, not a single string")
    _count(n_runs, "n_runs")
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed < 2**64
    ):
        raise InputError(f"seed must be an integer in [0, 2**64), got {seed!r}")
    _count(n_threads, "n_threads", allow_none=True)
    if not (
        isinstance(divergence_threshold, (int, float))
        and not isinstance(divergence_threshold, bool)
        and math.isfinite(divergence_threshold)
        and divergence_threshold > 0
    ):
        raise InputError(
            f"divergence_threshold must be positive and finite, got {divergence_threshold!r}"
        )
    if initial_error not in ("fixed", "drawn"):
        raise InputError(f"initial_error must be 'fixed' or 'drawn', got {initial_error!r}")
    # The keys: older spellings ("EKF", "H∞ (paper)") name the same filters.
    return [filter_key(f) for f in filters]
