"""Record the golden tables that `tests/test_golden.py` compares with, bit for bit.

Run before a change that must not move a number (a refactor, a speed-up), from the repository
root in the `make setup` environment:

    .venv/bin/python -m tests.golden.record

and commit the CSV files only when the numbers are meant to change (say why in the commit).
Floats are written with 17 significant digits, which round-trip every double exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

HERE = Path(__file__).resolve().parent


def reproduce_metrics() -> pd.DataFrame:
    """`reproduce` of the paper's scenario, seed 0 (all four filters, 3 TU)."""
    from cislunar_nav.reproduce import reproduce

    metrics = reproduce(seed=0, progress=False).metrics.reset_index(names="filter")
    # Wall times are not numbers of the package: left out.
    return metrics.drop(columns="synthesis_s")


def _paper_design() -> Any:
    from cislunar_nav import model, synthesis
    from cislunar_nav.simulation import Scenario

    sc = Scenario.paper()
    lpv = model.LpvModel.paper(sc.box, mu=sc.mu)
    return synthesis.synthesize(lpv, sc.box, max_speed=sc.max_speed)


def monte_carlo_table() -> pd.DataFrame:
    """20 runs of 0.5 TU, seed 5: the paper-weighted H∞ observer, the EKF and the UKF."""
    from cislunar_nav import trade
    from cislunar_nav.simulation import Scenario

    return trade.monte_carlo(
        Scenario.paper(duration=0.5),
        ["hinf:paper", "ekf", "ukf"],
        20,
        designs={"paper": _paper_design()},
        seed=5,
        n_threads=2,
    )


_STRESS: dict[str, Any] = {}


def _stress() -> Any:
    """Every stress case, 3 runs each, full 3 TU, seed 0 (computed once for both tables)."""
    from cislunar_nav.robustness import stress_suite

    if "result" not in _STRESS:
        _STRESS["result"] = stress_suite(n_runs=3, seed=0, n_threads=2)
    return _STRESS["result"]


def stress_table() -> pd.DataFrame:
    """The stress suite's summary: one row per case and filter."""
    return _stress().table


def stress_runs() -> pd.DataFrame:
    """The stress suite's per-run rows."""
    return _stress().runs


def sweep_table() -> pd.DataFrame:
    """examples/sweep_eta.toml on 3 runs: 4 × 2 points, designs synthesized per point."""
    from cislunar_nav import trade
    from cislunar_nav.cli import load_sweep_config

    cfg = load_sweep_config(str(HERE.parent.parent / "examples" / "sweep_eta.toml"))
    cfg["n_runs"] = 3
    return trade.sweep(
        cfg.pop("scenario"),
        cfg.pop("grid"),
        cfg.pop("filters"),
        cfg.pop("n_runs"),
        progress=False,
        n_threads=2,
        **cfg,
    )


TABLES = {
    "reproduce_metrics": reproduce_metrics,
    "monte_carlo": monte_carlo_table,
    "stress": stress_table,
    "stress_runs": stress_runs,
    "sweep": sweep_table,
}


def write(name: str, df: pd.DataFrame) -> Path:
    path = HERE / f"{name}.csv"
    df.to_csv(path, index=False, float_format="%.17g")
    return path


if __name__ == "__main__":
    import time

    for name, fn in TABLES.items():
        t0 = time.perf_counter()
        print(f"{write(name, fn())}  ({time.perf_counter() - t0:.1f} s)")
