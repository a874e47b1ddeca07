"""Speed of the Monte Carlo study, for ``make bench`` (the main bench calls `run`).

Times `trade.monte_carlo` on `n_runs` runs of the paper's scenario cut to `duration` TU with
all filters (the H∞ observer of the paper's design, the native EKF and UKF), on one thread and
on all cores, and reports the wall time of the study and per run (best of `repeats`). Nothing
is asserted.
"""

from __future__ import annotations

import os

from ._timing import best_time
from .model import LpvModel
from .simulation import Scenario
from .synthesis import synthesize
from .trade import monte_carlo

__all__ = ["run"]


def run(duration: float = 0.1, n_runs: int = 100, repeats: int = 1) -> list[dict[str, object]]:
    """One row per thread count: runs, samples per run, study time, time per run, speed-up."""
    sc = Scenario.paper(duration=duration)
    design = synthesize(LpvModel.paper(), sc.box, max_speed=sc.max_speed)
    names = ["hinf:paper", "ekf", "ukf"]
    rows: list[dict[str, object]] = []
    ref = 0.0
    for threads in sorted({1, os.cpu_count() or 1}):

        def call(threads: int = threads) -> object:
            return monte_carlo(sc, names, n_runs, designs={"paper": design}, n_threads=threads)

        t = best_time(call, repeats)
        if threads == 1:
            ref = t
        rows.append(
            {
                "filters": ", ".join(names),
                "threads": threads,
                "runs": n_runs,
                "samples per run": sc.n_samples,
                "time [s]": t,
                "per run [ms]": t / n_runs * 1e3,
                "speed-up": ref / t,
            }
        )
    return rows


if __name__ == "__main__":  # pragma: no cover
    import pandas as pd

    print(pd.DataFrame(run()).to_string(index=False))
