"""Speed of the filters, for ``make bench`` (the main bench calls `run`).

Runs the EKF and the UKF (`cislunar_nav.filters`) with both backends, filterpy (the
reference: filterpy's filter, Rust prediction) and rust (the native filter of
``src/filters.rs``, one call for the whole run), on the paper's scenario cut to `duration` TU
and reports the wall time per sample (prediction + update), the best of `repeats` runs. The
full paper scenario is 3 TU (112 558 samples); per-step cost is flat, so the full run takes
about n times that. Nothing is asserted.
"""

from __future__ import annotations

from typing import Any

from ._timing import best_time
from .filters import ekf, ukf
from .simulation import Scenario, simulate

__all__ = ["run"]


def run(duration: float = 0.3, repeats: int = 3) -> list[dict[str, object]]:
    """One row per filter and backend: samples, time, time per step, projected time for 3 TU,
    and the speed-up of the native filter over the filterpy one."""
    truth = simulate(Scenario.paper(duration=duration))
    full = Scenario.paper().n_samples
    n = len(truth)
    rows: list[dict[str, object]] = []
    for f in (ekf, ukf):
        ref = 0.0
        for backend in ("filterpy", "rust"):

            def call(f: Any = f, backend: str = backend) -> object:
                return f(truth, backend=backend)

            t = best_time(call, repeats)
            per = t / n
            if backend == "filterpy":
                ref = per
            rows.append(
                {
                    "filter": f.__name__.upper(),
                    "backend": backend,
                    "samples": n,
                    "time [s]": t,
                    "per step [us]": per * 1e6,
                    "3 TU (projected) [s]": per * full,
                    "speed-up": ref / per,
                }
            )
    return rows


if __name__ == "__main__":  # pragma: no cover
    import pandas as pd

    print(pd.DataFrame(run()).to_string(index=False))
