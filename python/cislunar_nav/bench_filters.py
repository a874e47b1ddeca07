"""Speed of the reference filters, for ``make bench`` (the main bench calls `run`).

Runs the EKF and the UKF (`cislunar_nav.filters`) on the paper's scenario cut to `duration`
TU and reports the wall time per sample (prediction + update). The full paper scenario is
3 TU (112 558 samples); per-step cost is flat, so the full run takes about n times that.
Nothing is asserted.
"""

from __future__ import annotations

from .filters import ekf, ukf
from .simulation import Scenario, simulate

__all__ = ["run"]


def run(duration: float = 0.3) -> list[dict[str, object]]:
    """One row per filter: samples, wall time, time per step, projected time for 3 TU."""
    truth = simulate(Scenario.paper(duration=duration))
    full = Scenario.paper().n_samples
    rows: list[dict[str, object]] = []
    for f in (ekf, ukf):
        est = f(truth)
        per = float(est.info["seconds_per_step"])
        rows.append(
            {
                "filter": est.name,
                "samples": len(truth),
                "time [s]": float(est.info["wall_time_s"]),
                "per step [us]": per * 1e6,
                "3 TU (projected) [s]": per * full,
            }
        )
    return rows


if __name__ == "__main__":  # pragma: no cover
    import pandas as pd

    print(pd.DataFrame(run()).to_string(index=False))
