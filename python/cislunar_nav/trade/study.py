"""A Monte Carlo study in Rust (`monte_carlo`) and its error histories as labelled arrays."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from .. import _core
from .._core import Cr3bp, InputError
from .._progress import Progress
from ..analysis import AXES, nees_bounds
from ..filter_names import label
from ..filters import default_P0
from ..simulation import Scenario, _truth_spec
from ._common import COLUMNS, _check_prior, _count, _filter_kinds, check_study, label_table


def monte_carlo(
    scenario: Scenario,
    filters: Sequence[str],
    n_runs: int,
    *,
    designs: Mapping[str, Any] | None = None,
    estimators: Mapping[str, Any] | None = None,
    seed: int | None = None,
    first_run: int = 0,
    n_threads: int | None = None,
    keep_errors: bool = False,
    errors_every: int = 1,
    errors_dtype: str = "float64",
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
        ``"ekf"``, ``"ukf"``, ``"hinf:<name>"`` (``designs[<name>]``) or ``"est:<name>"``
        (``estimators[<name>]``, else ``filters.estimator.PRESETS[<name>]``: model
        compensation, robust updates, the extended H∞ filter), each at most once.
    n_runs : int
        Runs first_run … first_run + n_runs − 1 (generator streams (seed, k)). One call
        does at most 1e10 filter steps (n_runs × n_samples × n_filters) and stores at most
        2 GiB of output (src/limits.rs); a larger study is refused with an ``InputError``
        and can be split into run ranges with ``first_run``. Ctrl-C stops a study with
        KeyboardInterrupt.
    designs : mapping of str to ObserverDesign or HinfObserver, optional
        The H∞ observers that ``"hinf:<name>"`` refers to.
    estimators : mapping of str to filters.EstimatorSettings, optional
        The estimators that ``"est:<name>"`` refers to (beside the presets).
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
        Also return the error histories. Full histories cost n_runs × n_filters × n_samples
        × 48 bytes (about 5.4 GB per filter for 1 000 runs of 3 TU): `study_memory` says what
        a request will hold before it runs, and the core refuses more than 2 GiB of stored
        output.
    errors_every : int
        Keep every n-th sample of the histories (k = 0, n, 2n, …); the metrics still use
        every sample.
    errors_dtype : {"float64", "float32"}
        float32 halves the histories (about 7 significant digits, ample for errors).
    as_xarray : bool
        Return them as an xarray Dataset (`errors_dataset`) rather than an ndarray.
    divergence_threshold : float
        Position-error norm (DU) above which a run counts as diverged (module notes).
    initial_error : {"fixed", "drawn"}
        ``"fixed"``: every run starts from ``scenario.x0_hat`` (the paper's x̃(0)), so the
        study is conditional on that one initial error. ``"drawn"``: run k starts from
        x̂(0) = x(0) − L z, L Lᵀ = P0 = `filters.default_P0`, z ~ N(0, I) from the run's own
        derived generator (the truth's draws are unchanged): the setting of the posterior
        Cramér–Rao bound, whose prior is P0 (`analysis.pcrlb`). In both, x(0) is the truth's
        first state, as in `Scenario.x0_hat`.
    progress : bool, optional
        Report progress: a tqdm bar on a terminal, a log line every 15 s otherwise (logger
        ``cislunar_nav.progress``, or stderr when logging is not configured). The runs are then
        computed in contiguous chunks of run indices, which gives exactly the same rows
        (``first_run`` above). None: reported when the study is long (at least 10⁷ filter
        steps).

    Returns
    -------
    DataFrame
        One row per run and filter (run-major, filters in the given order): ``run``,
        ``filter`` (the key, e.g. ``"hinf:paper"``), ``label`` (what figures show,
        ``"H∞ (paper)"``: `filter_names.label`), ``rms_x`` … ``rms_vz``, ``max_x`` …
        ``max_vz`` (normalized units), ``nees_mean``, ``nees_inside`` (NaN for the
        observer), ``diverged``.
    errors : ndarray (n_runs, n_filters, ⌈n_samples / errors_every⌉, 6) or xarray.Dataset
        Only with ``keep_errors=True``: x − x̂ at each kept sample, of ``errors_dtype`` (NaN
        for a failed filter); with ``as_xarray=True`` the Dataset of `errors_dataset`.

    Raises
    ------
    ValueError
        n_runs < 1, no filters, an unknown or repeated filter name, a missing design, bad
        n_threads or threshold, or a bad scenario.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    names = check_study(
        filters,
        n_runs,
        seed=seed,
        n_threads=n_threads,
        divergence_threshold=divergence_threshold,
        initial_error=initial_error,
    )
    seed = scenario.seed if seed is None else int(seed)
    _count(first_run, "first_run", minimum=0)
    _count(errors_every, "errors_every", minimum=1)
    if as_xarray and not keep_errors:
        raise InputError("as_xarray=True needs keep_errors=True")
    kinds, observers, specs = _filter_kinds(names, designs, estimators, float(scenario.dt))
    _check_prior(scenario, names, initial_error)
    if progress is None:
        steps = n_runs * scenario.n_samples * len(names)
        progress = n_runs > 1 and steps >= 10_000_000
    if progress and n_runs > 1:
        size = _progress_chunk(n_runs, n_threads or os.cpu_count() or 1)
        parts = []
        with Progress(n_runs, "monte_carlo", "run") as bar:
            for k0 in range(first_run, first_run + n_runs, size):
                n = min(size, first_run + n_runs - k0)
                parts.append(
                    monte_carlo(
                        scenario,
                        names,
                        n,
                        designs=designs,
                        estimators=estimators,
                        seed=seed,
                        first_run=k0,
                        n_threads=n_threads,
                        keep_errors=keep_errors,
                        errors_every=errors_every,
                        errors_dtype=errors_dtype,
                        divergence_threshold=divergence_threshold,
                        initial_error=initial_error,
                        progress=False,
                    )
                )
                bar.update(n)
        if not keep_errors:
            return label_table(pd.concat(parts, ignore_index=True), scenario)
        df = label_table(pd.concat([p[0] for p in parts], ignore_index=True), scenario)
        errors = np.concatenate([p[1] for p in parts], axis=0)
        if as_xarray:
            return df, errors_dataset(
                errors, scenario, names, first_run=first_run, errors_every=errors_every
            )
        return df, errors
    study = _study_spec(scenario, seed, first_run, n_runs, kinds, observers, specs)
    study.update(
        {
            "initial_error": initial_error,
            "divergence_threshold": float(divergence_threshold),
            "n_threads": n_threads,
            "keep_errors": bool(keep_errors),
            "errors_every": errors_every,
            "errors_dtype": errors_dtype,
        }
    )
    out = _core._monte_carlo(Cr3bp(scenario.mu), _truth_spec(scenario), study)
    nf = len(names)
    metrics = out["metrics"].reshape(n_runs * nf, 12)
    df = pd.DataFrame(metrics, columns=COLUMNS[:12])
    df.insert(0, "label", [label(n) for n in names] * n_runs)
    df.insert(0, "filter", names * n_runs)
    df.insert(0, "run", np.repeat(np.arange(first_run, first_run + n_runs, dtype=np.int64), nf))
    df["nees_mean"] = out["nees_mean"].reshape(-1)
    df["nees_inside"] = out["nees_inside"].reshape(-1)
    df["diverged"] = out["diverged"].reshape(-1)
    label_table(df, scenario)
    if keep_errors:
        if as_xarray:
            return df, errors_dataset(
                out["errors"], scenario, names, first_run=first_run, errors_every=errors_every
            )
        return df, out["errors"]
    return df


def _progress_chunk(n_runs: int, threads: int) -> int:
    """Runs per chunk of a study with progress: up to about 50 chunks, each still on all
    cores, a multiple of the threads, and of a whole lockstep group of 8 runs for every thread
    (src/trade.rs `group_size`) when the study has runs enough for one."""
    want = max(threads, -(-n_runs // 50))
    full = threads * _core._LOCKSTEP_RUNS
    unit = full if n_runs >= full else threads
    return unit * -(-want // unit)


def _study_spec(
    scenario: Scenario,
    seed: int,
    first_run: int,
    n_runs: int,
    kinds: list[str],
    observers: list[Any],
    specs: list[Any],
) -> dict[str, Any]:
    """The core's study spec with the package's defaults (fixed x̂(0), no histories)."""
    return {
        "seed": seed,
        "first_run": first_run,
        "n_runs": n_runs,
        "filters": kinds,
        "observers": observers,
        "estimators": specs,
        "x0_error": np.ascontiguousarray(scenario.x0_error, dtype=float),
        "initial_error": "fixed",
        "P0": np.ascontiguousarray(default_P0(scenario)),
        "process_sigma": float(scenario.process_sigma),
        # The Merwe points (α, β, κ) of `filters.ukf`'s defaults.
        "sigma_points": (1.0, 2.0, 0.0),
        "nees_bounds": nees_bounds(6),
        "divergence_threshold": 1e-2,
        "n_threads": 1,
        "keep_errors": False,
        "errors_every": 1,
        "errors_dtype": "float64",
    }


def _phase_times(
    scenario: Scenario,
    filters: Sequence[str],
    n_runs: int,
    *,
    designs: Mapping[str, Any] | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Seconds per phase of `n_runs` runs of a default `monte_carlo` study, measured in the
    core on the calling thread (src/trade/budget.rs), for the benchmarks' per-sample budget.

    Parameters
    ----------
    scenario : Scenario
    filters : sequence of str
        As for `monte_carlo`.
    n_runs : int
        Runs 0 … n_runs − 1.
    designs : mapping of str to ObserverDesign or HinfObserver, optional
        As for `monte_carlo`.
    seed : int
        Generator seed.

    Returns
    -------
    dict
        ``samples`` (over all runs), ``study`` (the whole runs), ``truth``, ``bookkeeping``,
        ``filters`` (each filter with its metrics) and ``metrics`` (the metrics alone), per
        filter in the given order; seconds.
    """
    names = check_study(
        filters,
        n_runs,
        seed=seed,
        n_threads=1,
        divergence_threshold=1e-2,
        initial_error="fixed",
    )
    kinds, observers, specs = _filter_kinds(names, designs, None, float(scenario.dt))
    study = _study_spec(scenario, int(seed), 0, n_runs, kinds, observers, specs)
    out: dict[str, Any] = _core._time_study(Cr3bp(scenario.mu), _truth_spec(scenario), study)
    return out


def errors_dataset(
    errors: np.ndarray,
    scenario: Scenario,
    filters: Sequence[str],
    *,
    first_run: int = 0,
    errors_every: int = 1,
) -> Any:
    """The error histories of `monte_carlo` as an xarray Dataset.

    Parameters
    ----------
    errors : ndarray (n_runs, n_filters, ⌈n_samples / errors_every⌉, 6)
        From ``monte_carlo(..., keep_errors=True)``.
    scenario : Scenario
        The study's scenario (for the sample times).
    filters : sequence of str
        The study's filter names, in order.
    first_run : int
        Global index of the first run.
    errors_every : int
        The study's ``errors_every`` (the sample times of the kept errors).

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
        raise InputError(
            f"errors must have shape (n_runs, {len(names)}, n_samples, 6), got {e.shape}"
        )
    _count(errors_every, "errors_every", minimum=1)
    # The simulator's sample times are k·Δt (src/simulation.rs); every errors_every-th kept.
    t = np.arange(0, scenario.n_samples, errors_every) * scenario.dt
    if e.shape[2] != t.size:
        raise InputError(
            f"errors have {e.shape[2]} samples, the scenario keeps {t.size} "
            f"({scenario.n_samples} samples, errors_every = {errors_every})"
        )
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
