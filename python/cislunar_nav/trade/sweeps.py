"""A sweep: the grid's Monte Carlo studies in chunks of runs, here or on a Dask cluster."""

from __future__ import annotations

import asyncio
import os
import uuid
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from .._core import InputError
from .._outputs import output_file
from .._progress import Progress
from ..simulation import Scenario
from ._common import (
    _check_prior,
    _count,
    _filter_kinds,
    _ObserverSpec,
    check_study,
    label_table,
)
from .grid import SweepError, _resolve_designs, grid_points
from .study import monte_carlo
from .tables import write_parquet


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
        conditions: often what a trade study asks), except a per-sample gain
        (`discrete_synthesis.SampledH2Design`), which a point with another Δt refuses, naming
        the point and the design. A callable ``scenario -> design`` is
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
        Report progress over the chunks: a tqdm bar on a terminal, a log line every 15 s
        otherwise (logger ``cislunar_nav.progress``, or stderr). None: reported when the sweep
        is long (at least 10⁶ filter steps).
    out : path, optional
        Also write the table as Parquet (`write_parquet`), only once every chunk is in: to a
        temporary name beside it, renamed when complete (an interrupted sweep leaves nothing).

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
    names = check_study(
        filters,
        n_runs,
        seed=seed,
        n_threads=n_threads,
        divergence_threshold=divergence_threshold,
        initial_error=initial_error,
    )
    _count(chunk_runs, "chunk_runs", allow_none=True)
    if out is not None:
        output_file(out)  # before the study, not after it
    points = grid_points(scenario, grid)
    # Everything a run needs is settled here, before any run: the filter names, the designs
    # (synthesized on this machine) and the seeds.
    resolved = [_resolve_designs(names, designs, p.scenario) for p in points]
    for p, r in zip(points, resolved, strict=True):
        try:
            _filter_kinds(names, r, None, float(p.scenario.dt))
            _check_prior(p.scenario, names, initial_error)
        except ValueError as e:
            raise InputError(f"grid point {p.values}: {e}") from None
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
        progress = len(chunks) > 1 and steps >= 1_000_000
    bar = Progress(len(chunks), "sweep", "chunk", enabled=bool(progress))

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
    # The base scenario; each point's is it with the grid columns' values (`point_scenario`).
    label_table(df, scenario, grid=list(points[0].values))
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
        client.submit(_run_chunk, *args(*c), key=f"cislunar-sweep-{token}-{j}", pure=False)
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
