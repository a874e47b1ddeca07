"""Speed of the Monte Carlo study, for ``make bench`` (the main bench calls `run`).

Times `trade.monte_carlo` (wall time of the study and per run, best of `repeats`), nothing
asserted:

- `n_runs` runs of the paper's scenario cut to `duration` TU with all filters (the H∞ observer
  of the paper's design, the native EKF and UKF), on one thread and on all cores;
- the issue's figure: `full_runs` runs of the whole paper scenario (3 TU, 112 558 samples) with
  the H∞ observer and the native EKF on all cores, and the scaling from one thread to all
  cores measured on `scaling_runs` of them;
- a small `trade.sweep` (4 η_max points) here and on a Dask `LocalCluster` of two
  single-thread worker processes (when `distributed` is installed): the sweep time excludes
  starting the cluster and a first warm-up task (workers import the package), reported apart.
"""

from __future__ import annotations

import os

from cislunar_nav.model import LpvModel
from cislunar_nav.simulation import Scenario
from cislunar_nav.synthesis import synthesize
from cislunar_nav.trade import monte_carlo, sweep

from .cluster import local_client
from .timing import best_time

__all__ = ["run"]


def _rows(
    sc: Scenario,
    names: list[str],
    design: object,
    counts: list[tuple[int, int]],
    repeats: int,
    per_run_1: float = 0.0,
) -> list[dict[str, object]]:
    """One row per (threads, runs) of `counts`, each the best of `repeats` with the counts
    alternated (1, 2, 1, 2, …), so that a shared VM's slow spells fall on both thread counts
    rather than on one; speed-up per run over the one-thread row (or `per_run_1`)."""
    import time

    best: dict[tuple[int, int], float] = {}
    for _ in range(max(1, repeats)):
        for threads, n_runs in counts:
            t0 = time.perf_counter()
            monte_carlo(sc, names, n_runs, designs={"paper": design}, n_threads=threads)
            t = time.perf_counter() - t0
            best[(threads, n_runs)] = min(best.get((threads, n_runs), float("inf")), t)
    rows: list[dict[str, object]] = []
    for threads, n_runs in counts:
        t = best[(threads, n_runs)]
        per_run = t / n_runs
        if threads == 1:
            per_run_1 = per_run
        rows.append(
            {
                "study": "monte_carlo",
                "filters": ", ".join(names),
                "TU": sc.duration,
                "threads": threads,
                "runs": n_runs,
                "samples per run": sc.n_samples,
                "time [s]": t,
                "per run [ms]": per_run * 1e3,
                "speed-up": per_run_1 / per_run if per_run_1 else float("nan"),
                "note": f"best of {max(1, repeats)}, alternated" if repeats > 1 else "",
            }
        )
    return rows


def run_sweep(duration: float = 0.05, n_runs: int = 25) -> list[dict[str, object]]:
    """A 4-point η_max sweep (H∞ paper design and EKF) here and on a two-worker LocalCluster."""
    import time

    sc = Scenario.paper(duration=duration)
    design = synthesize(LpvModel.paper(), sc.box, max_speed=sc.max_speed)
    names = ["hinf:paper", "ekf"]
    grid = {"eta_max_arcsec": [100.0, 250.0, 500.0, 1000.0]}
    total = len(grid["eta_max_arcsec"]) * n_runs

    def row(how: str, threads: object, t: float, ref: float, note: str = "") -> dict[str, object]:
        return {
            "study": how,
            "filters": ", ".join(names),
            "threads": threads,
            "runs": total,
            "samples per run": sc.n_samples,
            "time [s]": t,
            "per run [ms]": t / total * 1e3,
            "speed-up": ref / t,
            "note": note,
        }

    def local() -> object:
        return sweep(sc, grid, names, n_runs, designs={"paper": design})

    t_local = best_time(local, 2)
    rows = [row("sweep, local", os.cpu_count() or 1, t_local, t_local)]
    try:
        import distributed  # noqa: F401
    except ImportError:  # pragma: no cover
        return rows
    t0 = time.perf_counter()
    with local_client(2) as client:
        sweep(sc, {"eta_max_arcsec": [500.0]}, names, 2, designs={"paper": design}, client=client)
        t_start = time.perf_counter() - t0

        def on_cluster() -> object:
            # One rayon thread per worker: the cluster's parallelism is its workers'.
            return sweep(
                sc, grid, names, n_runs, designs={"paper": design}, client=client, n_threads=1
            )

        t = best_time(on_cluster, 2)
    rows.append(
        row(
            "sweep, LocalCluster",
            "2 workers x 1",
            t,
            t_local,
            f"cluster start and warm-up {t_start:.1f} s, not counted",
        )
    )
    return rows


def run(
    duration: float = 0.1,
    n_runs: int = 100,
    repeats: int = 1,
    full_runs: int = 1000,
    scaling_runs: int = 48,
) -> list[dict[str, object]]:
    """One row per study and thread count: runs, samples per run, study time, time per run,
    speed-up per run over one thread. `scaling_runs` = 48 is six lockstep groups of 8 on one
    or two threads (src/trade.rs `group_size`), so that both thread counts fill their groups
    and the two threads finish together."""
    cores = os.cpu_count() or 1
    short = Scenario.paper(duration=duration)
    design = synthesize(LpvModel.paper(), short.box, max_speed=short.max_speed)
    threads = sorted({1, cores})
    rows = _rows(short, ["hinf:paper", "ekf", "ukf"], design, [(k, n_runs) for k in threads], 1)
    full = Scenario.paper()
    scaling = _rows(full, ["hinf:paper", "ekf"], design, [(k, scaling_runs) for k in threads], 3)
    rows += scaling
    one = next((float(r["per run [ms]"]) / 1e3 for r in scaling if r["threads"] == 1), 0.0)
    rows += _rows(full, ["hinf:paper", "ekf"], design, [(cores, full_runs)], repeats, one)
    rows += run_sweep(duration=duration / 2, n_runs=n_runs // 4)
    return rows


if __name__ == "__main__":  # pragma: no cover
    import pandas as pd

    print(pd.DataFrame(run()).to_string(index=False))
