"""Monte Carlo trade studies: many truth runs, several filters, per-run metrics, in Rust.

`monte_carlo` simulates run k = 0 … n_runs − 1 of a scenario with generator stream
(seed, k), exactly as ``simulation.simulate(scenario, seed=seed, run=k)``, runs each requested
filter on it natively (``src/trade.rs``: the H∞ observer of a given design, the native EKF and
UKF of ``src/filters.rs``) and reduces each run to the metrics of `analysis.evaluate`. Runs are
spread over all cores with rayon and collected in run order, so the table does not depend on
the thread count.

Filters are named by strings: ``"ekf"``, ``"ukf"`` (the defaults of `filters.ekf` /
`filters.ukf`: x̂(0) = ``scenario.x0_hat``, P0 = `filters.default_P0`, the held-disturbance Q
and the range-dependent R; the EKF's F by Magnus, ``stm="magnus"``) and ``"hinf:<name>"`` for
``designs[<name>]``, an `synthesis.ObserverDesign` (run as ``filters.HinfObserver(design)``)
or a `filters.HinfObserver` (its range threshold, clamping, discretization and one-body
policy are used).

Divergence: a run of a filter is flagged ``diverged`` when the position error norm ‖e_pos‖
exceeds ``divergence_threshold`` (default 1e-2 DU ≈ 3 844 km, about 30 times the initial
error of the paper's scenario) at any sample, when any error is not finite, or when the filter
fails (an integration failure, e.g. the observer's estimate blowing up); a failed filter's
metrics are NaN.

Unlike `simulation.simulate`, the study does not check that the truth stays in the scenario's
range box.

`sweep` runs such a study at every point of a grid of scenario changes (Scenario fields and
the derived keys ``outage_hours`` and ``initial_error_scale``, `point_scenario`) and collects
one tidy table, here or on a Dask cluster (chunks of contiguous runs, ``first_run``), the same
either way; `write_parquet` / `read_parquet` store it, `summary` reduces it to quantiles of the
RMS position error per point and filter. `errors_dataset` labels the error histories of
``monte_carlo(..., keep_errors=True)`` as an xarray Dataset.
"""

from __future__ import annotations

import asyncio
import dataclasses
import itertools
import math
import os
import sys
import uuid
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from tqdm import tqdm

from . import _core
from ._core import Cr3bp, InputError
from ._outputs import output_file
from .analysis import AXES, nees_bounds
from .filters import HinfObserver, default_P0, observer_core
from .simulation import Scenario, _truth_spec
from .synthesis import ObserverDesign

__all__ = [
    "DERIVED_KEYS",
    "SweepError",
    "SweepPoint",
    "errors_dataset",
    "grid_points",
    "monte_carlo",
    "point_scenario",
    "read_parquet",
    "summary",
    "sweep",
    "synthesize_per_point",
    "write_parquet",
]

#: Metric columns of the study table, after ``run`` and ``filter``.
COLUMNS = (
    [f"rms_{a}" for a in AXES]
    + [f"max_{a}" for a in AXES]
    + ["nees_mean", "nees_inside", "diverged"]
)


class _ObserverSpec(NamedTuple):
    """What the study core needs of an H∞ observer: small and picklable (shipped to workers)."""

    mu: float
    L: np.ndarray
    range_threshold: float
    clamp_box: tuple[float, float, float, float] | None
    discretization: str
    one_body: str

    @classmethod
    def of(cls, d: Any, key: str) -> _ObserverSpec:
        """The spec of ``designs[key]`` (an ObserverDesign, a HinfObserver or a spec)."""
        if isinstance(d, _ObserverSpec):
            return d
        if not isinstance(d, (ObserverDesign, HinfObserver)):
            raise InputError(
                f"designs[{key!r}] must be an ObserverDesign or a HinfObserver, got {d!r}"
            )
        obs = d if isinstance(d, HinfObserver) else HinfObserver(d)
        return cls(
            obs.mu, obs.L, obs.range_threshold, obs.clamp_box, obs.discretization, obs.one_body
        )

    def core(self) -> Any:
        """The core's observer (`_core.HinfObserverCore`) with these settings."""
        return observer_core(*self)


def _observer_args(name: str, designs: Mapping[str, Any] | None) -> Any:
    key = name.split(":", 1)[1]
    if designs is None or key not in designs:
        known = sorted(designs) if designs else []
        raise ValueError(f"filters: {name!r} names no design in `designs` (known: {known})")
    d = designs[key]
    if isinstance(d, HinfObserver):
        return d._core
    return _ObserverSpec.of(d, key).core()


def _filter_kinds(
    names: list[str], designs: Mapping[str, Any] | None
) -> tuple[list[str], list[Any]]:
    """The core's filter kinds and observers for filter `names` (checked)."""
    if not names:
        raise ValueError("filters is empty")
    if len(set(names)) != len(names):
        raise ValueError(f"filters must be unique, got {names}")
    kinds: list[str] = []
    observers: list[Any] = []
    for name in names:
        if name in ("ekf", "ukf"):
            kinds.append(name)
        elif name.startswith("hinf:"):
            kinds.append("hinf")
            observers.append(_observer_args(name, designs))
        else:
            raise ValueError(
                f"filters: unknown filter {name!r} (expected 'ekf', 'ukf' or 'hinf:<design>')"
            )
    return kinds, observers


def _check_prior(scenario: Scenario, names: Sequence[str], initial_error: str) -> None:
    """The EKF/UKF's P0 = diag(x̃(0)²), and drawn initial errors, need every x̃(0) nonzero."""
    needs = initial_error == "drawn" or any(n in ("ekf", "ukf") for n in names)
    if needs and not all(e != 0 for e in scenario.x0_error):
        raise ValueError(
            "scenario field 'x0_error': the EKF/UKF prior P0 = diag(x̃(0)²) (and drawn initial "
            f"errors) need every component nonzero, got {scenario.x0_error}"
        )


def monte_carlo(
    scenario: Scenario,
    filters: Sequence[str],
    n_runs: int,
    *,
    designs: Mapping[str, Any] | None = None,
    seed: int | None = None,
    first_run: int = 0,
    n_threads: int | None = None,
    keep_errors: bool = False,
    as_xarray: bool = False,
    divergence_threshold: float = 1e-2,
    initial_error: str = "fixed",
    progress: bool | None = None,
) -> pd.DataFrame | tuple[pd.DataFrame, Any]:
    """A Monte Carlo study of `filters` over `n_runs` truth runs of `scenario`, in Rust.

    Parameters
    ----------
    scenario : Scenario
    filters : sequence of str
        ``"ekf"``, ``"ukf"`` or ``"hinf:<name>"`` (``designs[<name>]``), each at most once.
    n_runs : int
        Runs first_run … first_run + n_runs − 1 (generator streams (seed, k)). One call
        does at most 1e10 filter steps (n_runs × n_samples × n_filters) and stores at most
        2 GiB of output (src/limits.rs); a larger study is refused with an ``InputError``
        and can be split into run ranges with ``first_run``. Ctrl-C stops a study with
        KeyboardInterrupt.
    designs : mapping of str to ObserverDesign or HinfObserver, optional
        The H∞ observers that ``"hinf:<name>"`` refers to.
    seed : int, optional
        Default ``scenario.seed``, as in `simulation.simulate`.
    first_run : int
        Index of the first run. A study split into contiguous run ranges gives exactly the
        rows of the whole study (``run`` is the global index), which is how `sweep` ships
        chunks of runs to a cluster.
    n_threads : int, optional
        Worker threads, 1 … 256 (``InputError`` above); default all cores (rayon's global
        pool). The result does not depend on it.
    keep_errors : bool
        Also return the error histories.
    as_xarray : bool
        Return them as an xarray Dataset (`errors_dataset`) rather than an ndarray.
    divergence_threshold : float
        Position-error norm (DU) above which a run counts as diverged (module notes).
    initial_error : {"fixed", "drawn"}
        ``"fixed"``: every run starts from ``scenario.x0_hat`` (the paper's x̃(0)), so the
        study is conditional on that one initial error. ``"drawn"``: run k starts from
        x̂(0) = x(0) − L z, L Lᵀ = P0 = `filters.default_P0`, z ~ N(0, I) from the run's own
        derived generator (the truth's draws are unchanged): the setting of the posterior
        Cramér–Rao bound, whose prior is P0 (`analysis.pcrlb`).
    progress : bool, optional
        A tqdm bar (on stderr): the runs are then computed in contiguous chunks of run indices,
        which gives exactly the same rows (``first_run`` above). None: shown when stderr is a
        terminal and the study is long (at least 10⁷ filter steps).

    Returns
    -------
    DataFrame
        One row per run and filter (run-major, filters in the given order): ``run``,
        ``filter``, ``rms_x`` … ``rms_vz``, ``max_x`` … ``max_vz`` (normalized units),
        ``nees_mean``, ``nees_inside`` (NaN for the observer), ``diverged``.
    errors : ndarray (n_runs, n_filters, n_samples, 6) or xarray.Dataset
        Only with ``keep_errors=True``: x − x̂ at each sample (NaN for a failed filter); with
        ``as_xarray=True`` the Dataset of `errors_dataset`.

    Raises
    ------
    ValueError
        n_runs < 1, no filters, an unknown or repeated filter name, a missing design, bad
        n_threads or threshold, or a bad scenario.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if isinstance(filters, str):
        raise TypeError("filters must be a sequence of names, not a single string")
    names = [str(f) for f in filters]
    if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
        raise ValueError(f"n_runs must be a positive integer, got {n_runs!r}")
    seed = scenario.seed if seed is None else int(seed)
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    if isinstance(first_run, bool) or not isinstance(first_run, int) or first_run < 0:
        raise ValueError(f"first_run must be a non-negative integer, got {first_run!r}")
    if as_xarray and not keep_errors:
        raise ValueError("as_xarray=True needs keep_errors=True")
    if n_threads is not None and (
        isinstance(n_threads, bool) or not isinstance(n_threads, int) or n_threads < 1
    ):
        raise ValueError(f"n_threads must be a positive integer or None, got {n_threads!r}")
    if not (math.isfinite(divergence_threshold) and divergence_threshold > 0):
        raise ValueError(
            f"divergence_threshold must be positive and finite, got {divergence_threshold!r}"
        )
    if initial_error not in ("fixed", "drawn"):
        raise ValueError(f"initial_error must be 'fixed' or 'drawn', got {initial_error!r}")
    kinds, observers = _filter_kinds(names, designs)
    _check_prior(scenario, names, initial_error)
    if progress is None:
        steps = n_runs * scenario.n_samples * len(names)
        progress = n_runs > 1 and steps >= 10_000_000 and sys.stderr.isatty()
    if progress and n_runs > 1:
        # Chunks of whole runs, each still on all cores; at least one run per thread.
        size = max(os.cpu_count() or 1, -(-n_runs // 50))
        parts = []
        with tqdm(total=n_runs, desc="monte_carlo", unit="run") as bar:
            for k0 in range(first_run, first_run + n_runs, size):
                n = min(size, first_run + n_runs - k0)
                parts.append(
                    monte_carlo(
                        scenario,
                        names,
                        n,
                        designs=designs,
                        seed=seed,
                        first_run=k0,
                        n_threads=n_threads,
                        keep_errors=keep_errors,
                        divergence_threshold=divergence_threshold,
                        initial_error=initial_error,
                        progress=False,
                    )
                )
                bar.update(n)
        if not keep_errors:
            return pd.concat(parts, ignore_index=True)
        df = pd.concat([p[0] for p in parts], ignore_index=True)
        errors = np.concatenate([p[1] for p in parts], axis=0)
        if as_xarray:
            return df, errors_dataset(errors, scenario, names, first_run=first_run)
        return df, errors
    study = {
        "seed": seed,
        "first_run": first_run,
        "n_runs": n_runs,
        "filters": kinds,
        "observers": observers,
        "x0_hat": np.ascontiguousarray(scenario.x0_hat, dtype=float),
        "initial_error": initial_error,
        "P0": np.ascontiguousarray(default_P0(scenario)),
        "process_sigma": float(scenario.process_sigma),
        # The Merwe points (α, β, κ) of `filters.ukf`'s defaults.
        "sigma_points": (1.0, 2.0, 0.0),
        "nees_bounds": nees_bounds(6),
        "divergence_threshold": float(divergence_threshold),
        "n_threads": n_threads,
        "keep_errors": bool(keep_errors),
    }
    out = _core._monte_carlo(Cr3bp(scenario.mu), _truth_spec(scenario), study)
    nf = len(names)
    metrics = out["metrics"].reshape(n_runs * nf, 12)
    df = pd.DataFrame(metrics, columns=COLUMNS[:12])
    df.insert(0, "filter", names * n_runs)
    df.insert(0, "run", np.repeat(np.arange(first_run, first_run + n_runs, dtype=np.int64), nf))
    df["nees_mean"] = out["nees_mean"].reshape(-1)
    df["nees_inside"] = out["nees_inside"].reshape(-1)
    df["diverged"] = out["diverged"].reshape(-1)
    if keep_errors:
        if as_xarray:
            return df, errors_dataset(out["errors"], scenario, names, first_run=first_run)
        return df, out["errors"]
    return df


def errors_dataset(
    errors: np.ndarray, scenario: Scenario, filters: Sequence[str], *, first_run: int = 0
) -> Any:
    """The error histories of `monte_carlo` as an xarray Dataset.

    Parameters
    ----------
    errors : ndarray (n_runs, n_filters, n_samples, 6)
        From ``monte_carlo(..., keep_errors=True)``.
    scenario : Scenario
        The study's scenario (for the sample times).
    filters : sequence of str
        The study's filter names, in order.
    first_run : int
        Global index of the first run.

    Returns
    -------
    xarray.Dataset
        Variable ``error`` (x − x̂, normalized units) with dims (run, filter, t, component);
        coordinates ``run`` (global indices), ``filter``, ``t`` (sample times, TU, as in
        `simulation.Truth.t`) and ``component`` (x, y, z, vx, vy, vz).
    """
    import xarray as xr

    e = np.asarray(errors)
    names = [str(f) for f in filters]
    if e.ndim != 4 or e.shape[1] != len(names) or e.shape[3] != 6:
        raise ValueError(
            f"errors must have shape (n_runs, {len(names)}, n_samples, 6), got {e.shape}"
        )
    if e.shape[2] != scenario.n_samples:
        raise ValueError(f"errors have {e.shape[2]} samples, the scenario {scenario.n_samples}")
    # The simulator's sample times are k·Δt (src/simulation.rs).
    t = np.arange(scenario.n_samples) * scenario.dt
    return xr.Dataset(
        {"error": (("run", "filter", "t", "component"), e)},
        coords={
            "run": np.arange(first_run, first_run + e.shape[0], dtype=np.int64),
            "filter": names,
            "t": t,
            "component": list(AXES),
        },
        attrs={"units": "normalized (DU, VU)", "definition": "x - x_hat"},
    )


# -- parameter sweeps --------------------------------------------------------------------------

#: Grid keys of `sweep` that are not `Scenario` fields.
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
        raise ValueError(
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
        raise ValueError(f"grid key {key!r}: values must be finite numbers >= 0, got {v!r}")
    return float(v)


def grid_points(scenario: Scenario, grid: Mapping[str, Sequence[Any]]) -> list[SweepPoint]:
    """The Cartesian product of `grid`, first key slowest (``itertools.product`` order).

    Raises
    ------
    ValueError
        An empty grid, a key with no values (or a single string for values), an unknown key,
        or a value that gives a bad scenario: the message names the key.

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    grid : mapping of str to sequence
        Grid key (a Scenario field or a derived key of `point_scenario`) → values.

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
        raise ValueError("grid is empty: give at least one key with values")
    known = {f.name for f in dataclasses.fields(Scenario)} | set(DERIVED_KEYS)
    keys = [str(k) for k in grid]
    for k in keys:
        if k not in known:
            raise ValueError(
                f"grid: unknown key {k!r} (expected a Scenario field or one of "
                f"{list(DERIVED_KEYS)})"
            )
    values: list[list[Any]] = []
    for k in keys:
        v = grid[k]
        if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
            raise ValueError(f"grid key {k!r}: give a sequence of values, got {v!r}")
        # NumPy scalars (from np.linspace, say) as Python ones: Scenario and the table's
        # columns then see plain numbers.
        v = [x.item() if isinstance(x, np.generic) else x for x in v]
        if not v:
            raise ValueError(f"grid key {k!r} has no values")
        values.append(v)
    points = []
    for i, combo in enumerate(itertools.product(*values)):
        changes = dict(zip(keys, combo, strict=True))
        try:
            sc = point_scenario(scenario, changes)
        except ValueError as e:
            raise ValueError(f"grid point {changes}: {e}") from e
        points.append(SweepPoint(i, changes, sc))
    return points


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
            raise ValueError(f"weights must be 'paper', 'noise' or 'model', got {weights!r}")
        self.weights = weights
        self.options = options
        self._cache: dict[tuple[Any, ...], Any] = {}

    def __repr__(self) -> str:
        return f"synthesize_per_point({self.weights!r})"

    def __call__(self, sc: Scenario) -> HinfObserver:
        from .model import LpvModel
        from .synthesis import synthesize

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
        if not name.startswith("hinf:"):
            continue
        key = name.split(":", 1)[1]
        if designs is None or key not in designs:
            known = sorted(designs) if designs else []
            raise ValueError(f"filters: {name!r} names no design in `designs` (known: {known})")
        d = designs[key]
        if callable(d) and not isinstance(d, HinfObserver):
            d = d(sc)
        out[key] = _ObserverSpec.of(d, key)
    return out


# Test-only fault injection (tests/test_sweep.py): when this variable names a file that
# exists, a chunk run by a Dask worker reads it and kills its own worker process: "always" on
# every chunk, "once" only in the one chunk that manages to delete the file. Never read in
# local runs (it would kill the caller).
_KILL_FILE_ENV = "CISLUNAR_NAV_TEST_KILL_FILE"


def _fault_hook() -> None:
    path = os.environ.get(_KILL_FILE_ENV)
    if not path:
        return
    try:
        with open(path, encoding="utf-8") as f:
            mode = f.read().strip()
        if mode == "once":
            os.remove(path)
    except FileNotFoundError:
        return
    os._exit(70)


def _run_chunk(
    sc: Scenario,
    filters: list[str],
    designs: dict[str, _ObserverSpec],
    seed: int,
    first_run: int,
    n_runs: int,
    n_threads: int | None,
    divergence_threshold: float,
    initial_error: str,
) -> pd.DataFrame:
    out = monte_carlo(
        sc,
        filters,
        n_runs,
        designs=designs,
        seed=seed,
        first_run=first_run,
        n_threads=n_threads,
        divergence_threshold=divergence_threshold,
        initial_error=initial_error,
        progress=False,
    )
    assert isinstance(out, pd.DataFrame)
    return out


def _run_chunk_on_worker(*args: Any) -> pd.DataFrame:
    _fault_hook()
    return _run_chunk(*args)


def _column(values: list[Any]) -> list[Any]:
    """Grid values as table cells: scalars as they are, sequences (box, outages) as text."""
    return [v if v is None or isinstance(v, (bool, int, float, str)) else str(v) for v in values]


def sweep(
    scenario: Scenario,
    grid: Mapping[str, Sequence[Any]],
    filters: Sequence[str],
    n_runs: int,
    *,
    designs: Mapping[str, Any] | None = None,
    seed: int | None = None,
    client: Any = None,
    chunk_runs: int | None = None,
    n_threads: int | None = None,
    divergence_threshold: float = 1e-2,
    initial_error: str = "fixed",
    progress: bool | None = None,
    out: str | os.PathLike[str] | None = None,
) -> pd.DataFrame:
    """A Monte Carlo study at every point of a grid of scenario changes, in one table.

    The points are the Cartesian product of `grid` (first key slowest). Each point is
    ``monte_carlo(point_scenario, filters, n_runs, ...)``: runs 0 … n_runs − 1 with streams
    (seed, k), the same streams at every point (common random numbers: differences between
    points are not blurred by different draws). Runs are cut into chunks of contiguous run
    ranges; a run's numbers depend only on its point, seed and index, so the table is the same
    whatever the chunking, the thread count or the machine: locally and on a Dask cluster.

    Parameters
    ----------
    scenario : Scenario
        The base scenario that the grid changes.
    grid : mapping of str to sequence
        Key → values. Keys: any `Scenario` field (``eta_max_arcsec``, ``process_level``,
        ``dt_seconds``, ``duration``, ``box``, ``seed``, …) and the derived keys of
        `point_scenario`: ``outage_hours`` (one window centred on mid-run) and
        ``initial_error_scale`` (multiplies ``x0_error``).
    filters : sequence of str
        As in `monte_carlo`: ``"ekf"``, ``"ukf"``, ``"hinf:<name>"``.
    n_runs : int
        Runs per point.
    designs : mapping of str to design, HinfObserver or callable, optional
        ``designs[<name>]`` for ``"hinf:<name>"``. An `synthesis.ObserverDesign` or
        `filters.HinfObserver` is used unchanged at every point, even where the grid moves
        η, the box or Δt away from what it was synthesized for (a fixed gain under changed
        conditions: often what a trade study asks). A callable ``scenario -> design`` is
        called with each point's scenario on this machine before any run starts;
        `synthesize_per_point` is one, re-synthesizing where the point changes the design's
        inputs.
    seed : int, optional
        Default: each point's ``scenario.seed`` (so ``seed`` can be a grid key).
    client : dask.distributed.Client, optional
        None: run here (each chunk's runs on all cores with rayon). A client: every chunk is
        a task on the cluster's workers (which need `cislunar_nav` installed); results are
        gathered and put in point and run order. A task lost with a dying worker is retried
        by Dask (up to the scheduler's ``distributed.scheduler.allowed-failures``); when Dask
        gives up, or a task fails, the sweep raises `SweepError`.
    chunk_runs : int, optional
        Runs per chunk. Default: all runs of a point locally; with a client, n_runs split
        evenly over the cluster's worker threads.
    n_threads : int, optional
        Threads of each chunk (`monte_carlo`); default all cores of the machine running it.
    divergence_threshold, initial_error
        As in `monte_carlo`.
    progress : bool, optional
        A tqdm bar over the chunks (on stderr). None: shown when stderr is a terminal and
        the sweep is long (at least 10⁶ filter steps).
    out : path, optional
        Also write the table as Parquet (`write_parquet`), only once every chunk is in.

    Returns
    -------
    DataFrame
        One row per point, run and filter (point-major, then run, then filter): one column
        per grid key (sequence values as text), then the `monte_carlo` columns ``run``,
        ``filter``, ``rms_*``, ``max_*``, ``nees_mean``, ``nees_inside``, ``diverged``.

    Raises
    ------
    ValueError
        An empty grid, a key with no values, an unknown key, a bad value (the message names
        the key), or bad filters, designs or counts.
    SweepError
        A chunk was lost or failed (the message names the point and runs); no partial table.
    """
    if isinstance(filters, str):
        raise TypeError("filters must be a sequence of names, not a single string")
    names = [str(f) for f in filters]
    if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
        raise ValueError(f"n_runs must be a positive integer, got {n_runs!r}")
    if chunk_runs is not None and (
        isinstance(chunk_runs, bool) or not isinstance(chunk_runs, int) or chunk_runs < 1
    ):
        raise ValueError(f"chunk_runs must be a positive integer or None, got {chunk_runs!r}")
    if not (
        isinstance(divergence_threshold, (int, float))
        and math.isfinite(divergence_threshold)
        and divergence_threshold > 0
    ):
        raise ValueError(
            f"divergence_threshold must be positive and finite, got {divergence_threshold!r}"
        )
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64
    ):
        raise InputError(f"seed must be an integer in [0, 2**64), got {seed!r}")
    if initial_error not in ("fixed", "drawn"):
        raise ValueError(f"initial_error must be 'fixed' or 'drawn', got {initial_error!r}")
    if n_threads is not None and (
        isinstance(n_threads, bool) or not isinstance(n_threads, int) or n_threads < 1
    ):
        raise ValueError(f"n_threads must be a positive integer or None, got {n_threads!r}")
    if out is not None:
        output_file(out)  # before the study, not after it
    points = grid_points(scenario, grid)
    # Everything a run needs is settled here, before any run: the filter names, the designs
    # (synthesized on this machine) and the seeds.
    resolved = [_resolve_designs(names, designs, p.scenario) for p in points]
    for p, r in zip(points, resolved, strict=True):
        _filter_kinds(names, r)
        try:
            _check_prior(p.scenario, names, initial_error)
        except ValueError as e:
            raise ValueError(f"grid point {p.values}: {e}") from None
    seeds = [p.scenario.seed if seed is None else int(seed) for p in points]
    if chunk_runs is None:
        if client is None:
            chunk_runs = n_runs
        else:
            threads = sum(client.nthreads().values()) or 1
            chunk_runs = max(1, -(-n_runs // threads))
    chunks = [
        (i, k0, min(n_runs, k0 + chunk_runs))
        for i in range(len(points))
        for k0 in range(0, n_runs, chunk_runs)
    ]

    def args(i: int, k0: int, k1: int) -> tuple[Any, ...]:
        return (
            points[i].scenario,
            names,
            resolved[i],
            seeds[i],
            k0,
            k1 - k0,
            n_threads,
            float(divergence_threshold),
            initial_error,
        )

    if progress is None:
        steps = sum(p.scenario.n_samples for p in points) * n_runs * max(1, len(names))
        progress = len(chunks) > 1 and steps >= 1_000_000 and sys.stderr.isatty()
    bar = tqdm(total=len(chunks), desc="sweep", unit="chunk", disable=not progress)

    def where(j: int) -> str:
        i, k0, k1 = chunks[j]
        return f"grid point {i} {points[i].values}, runs {k0}..{k1 - 1}"

    results: list[pd.DataFrame | None] = [None] * len(chunks)
    try:
        if client is None:
            for j, c in enumerate(chunks):
                results[j] = _run_chunk(*args(*c))
                bar.update()
        else:
            results = _gather(client, chunks, args, where, bar)
    finally:
        bar.close()
    # The chunks of a point partition its runs 0 … n_runs − 1, so checking every chunk's runs
    # and filters checks every point's rows.
    nf = len(names)
    for j, (_, k0, k1) in enumerate(chunks):
        r = results[j]
        expected = np.repeat(np.arange(k0, k1), nf)
        if (
            not isinstance(r, pd.DataFrame)
            or len(r) != (k1 - k0) * nf
            or not np.array_equal(r["run"].to_numpy(), expected)
            or list(r["filter"]) != names * (k1 - k0)
        ):
            raise SweepError(f"{where(j)}: the chunk came back incomplete or out of order")
    df = pd.concat(results, ignore_index=True)
    rows = n_runs * nf
    if len(df) != rows * len(points):
        raise SweepError(f"expected {rows * len(points)} rows, got {len(df)}")
    for key in points[0].values:
        col = pd.Series(_column([p.values[key] for p in points])).repeat(rows)
        df.insert(list(points[0].values).index(key), key, col.reset_index(drop=True))
    if out is not None:
        write_parquet(df, out)
    return df


def _gather(
    client: Any,
    chunks: list[tuple[int, int, int]],
    args: Any,
    where: Any,
    bar: Any,
) -> list[pd.DataFrame | None]:
    """Submit every chunk to the cluster, collect the results in chunk order."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:12]
    futures = [
        client.submit(
            _run_chunk_on_worker, *args(*c), key=f"cislunar-sweep-{token}-{j}", pure=False
        )
        for j, c in enumerate(chunks)
    ]
    index = {f.key: j for j, f in enumerate(futures)}
    results: list[pd.DataFrame | None] = [None] * len(chunks)
    try:
        for fut in as_completed(futures):
            j = index[fut.key]
            try:
                results[j] = fut.result()
            # A cancelled future (the scheduler restarted, someone cancelled it) raises
            # asyncio's CancelledError, which is not an Exception.
            except (Exception, asyncio.CancelledError) as e:
                cause = f"{type(e).__module__}.{type(e).__name__}: {e}"
                if type(e).__name__ == "KilledWorker":
                    raise SweepError(
                        f"{where(j)}: the Dask worker running it died ({cause}); "
                        "the sweep is incomplete and returns no table"
                    ) from e
                raise SweepError(f"{where(j)} failed on a Dask worker: {cause}") from e
            bar.update()
    finally:
        if any(r is None for r in results):
            client.cancel(futures)
    return results


def write_parquet(df: pd.DataFrame, path: str | os.PathLike[str]) -> None:
    """Write a study or sweep table as Parquet (pyarrow), without the index.

    Every column keeps its type on `read_parquet`: int64 ``run``, str ``filter``, float
    metrics, bool ``diverged``, and the grid columns as they were.

    Parameters
    ----------
    df : DataFrame
        The table.
    path : path
        The file to write.

    Returns
    -------
    None
    """
    df.to_parquet(path, engine="pyarrow", index=False)


def read_parquet(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a table written by `write_parquet` (or ``sweep(..., out=path)``).

    Parameters
    ----------
    path : path
        The Parquet file.

    Returns
    -------
    DataFrame
        The table as written.
    """
    return pd.read_parquet(path, engine="pyarrow")


def summary(
    df: pd.DataFrame, quantiles: Sequence[float] = (0.1, 0.5, 0.9), *, units: Any = None
) -> pd.DataFrame:
    """Per grid point and filter: quantiles of the RMS position error over the runs (km) and
    the fraction of runs flagged diverged.

    The RMS position error of a run is √(rms_x² + rms_y² + rms_z²), the RMS of ‖e_pos‖ over
    its samples. The grid columns are those before ``run``. Diverged runs are kept (a failed
    filter's NaN is skipped by the quantiles): read the ``diverged`` fraction beside them.

    Parameters
    ----------
    df : DataFrame
        A `sweep` (or `monte_carlo`) table.
    quantiles : sequence of float
        Quantiles of the per-run RMS position error to report.
    units : Units, optional
        Scales to km; default Earth–Moon.

    Returns
    -------
    DataFrame
        One row per grid point and filter: ``rms_pos_km_q<percent>`` columns (q10, q50, ...)
        and the ``diverged`` fraction.
    """
    from .units import Units

    u = Units() if units is None else units
    keys = list(df.columns[: list(df.columns).index("run")]) + ["filter"]
    pos = np.sqrt(df["rms_x"] ** 2 + df["rms_y"] ** 2 + df["rms_z"] ** 2) * u.length_km
    d = df[keys].assign(rms_pos_km=pos, diverged=df["diverged"].astype(float))
    names = [f"rms_pos_km_q{q * 100:02g}".replace(".", "_") for q in quantiles]
    if len(set(names)) != len(names) or not all(0 <= q <= 1 for q in quantiles):
        raise ValueError(f"quantiles must be distinct values in [0, 1], got {list(quantiles)}")
    # dropna=False: a grid value None (e.g. student_t_dof) is a point like any other.
    g = d.groupby(keys, sort=False, dropna=False)
    table = g["rms_pos_km"].quantile(list(quantiles)).unstack()
    table.columns = names
    table["diverged_fraction"] = g["diverged"].mean()
    table["runs"] = g.size()
    return table.reset_index()
