"""What a Monte Carlo study will hold in memory, before it allocates (`study_memory`).

A study's result grows with the number of runs (one row of metrics per run and filter), not
with runs × samples, unless error histories are kept: ``keep_errors=True`` stores
n_runs × n_filters × ⌈n_samples / errors_every⌉ × 6 values of ``errors_dtype``. While it runs,
each worker thread also holds the truths and filter outputs of one lockstep group of up to 8
runs (released when the group is reduced to its metrics; fewer runs per group for long runs,
whose truths are large).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

from .. import _core
from .._arrays import as_count
from .._core import InputError
from ..simulation import Scenario

__all__ = ["study_memory"]

# Bytes per sample of one run in flight (src/simulation.rs `Truth`: t, state, disturbance,
# measurement, visibility code, σ pair, range sample; the visibility pairs of src/trade.rs
# `GroupBuffers`, which each worker reuses across its lockstep groups), and of each filter's
# output (src/filters.rs `FilterRun`: x, P, NIS, channels; the observer hands its estimates
# to the metrics as it makes them and keeps none) with the error vector x − x̂ of the metrics.
_TRUTH_BYTES = 8 + 48 + 24 + 48 + 1 + 16 + 40 + 2
_ERROR_BYTES = 48
_FILTER_BYTES = {"hinf": 0, "ekf": 346, "ukf": 346, "est": 346}
# One row of metrics per run and filter: 12 floats, two NEES figures, the divergence flag,
# and the DataFrame's run and filter columns.
_METRICS_BYTES = 12 * 8 + 2 * 8 + 1 + 8 + 8
_ITEM = {"float64": 8, "float32": 4}


def study_memory(
    scenario: Scenario,
    filters: Sequence[str],
    n_runs: int,
    *,
    keep_errors: bool = False,
    errors_every: int = 1,
    errors_dtype: str = "float64",
    n_threads: int | None = None,
) -> dict[str, int]:
    """Bytes a `monte_carlo` call with these settings will hold, computed without running it.

    Parameters
    ----------
    scenario : Scenario
    filters : sequence of str
        As for `monte_carlo` (``"ekf"``, ``"ukf"``, ``"hinf:<name>"``, ``"est:<name>"``).
    n_runs : int
    keep_errors, errors_every, errors_dtype
        As for `monte_carlo`.
    n_threads : int, optional
        Worker threads (default all cores): each holds one lockstep group of runs in flight.

    Returns
    -------
    dict of str to int
        ``"errors"``: the kept histories, exactly the returned array's ``nbytes``;
        ``"metrics"``: the result table (approximate); ``"working set"``: the runs in flight
        (one lockstep group per thread; an estimate from the sizes of the core's per-sample
        records);
        ``"total"``: their sum.
    """
    if errors_dtype not in _ITEM:
        raise InputError(f"errors_dtype must be 'float64' or 'float32', got {errors_dtype!r}")
    as_count(errors_every, "errors_every")
    as_count(n_runs, "n_runs")
    n = scenario.n_samples
    nf = len(filters)
    kept = math.ceil(n / int(errors_every)) if keep_errors else 0
    errors = n_runs * nf * kept * 6 * _ITEM[errors_dtype]
    per_filter = sum(_FILTER_BYTES.get(str(f).split(":")[0], 346) + _ERROR_BYTES for f in filters)
    # Each worker holds one lockstep group of runs at a time (src/trade.rs `group_size`).
    as_count(n_threads, "n_threads", allow_none=True)
    threads = n_threads or os.cpu_count() or 1
    group = _core._study_group_size(n_runs, threads, n)
    in_flight = min(n_runs, min(threads, -(-n_runs // group)) * group)
    working = in_flight * n * (_TRUTH_BYTES + per_filter)
    metrics = n_runs * nf * _METRICS_BYTES
    return {
        "errors": errors,
        "metrics": metrics,
        "working set": working,
        "total": errors + metrics + working,
    }
