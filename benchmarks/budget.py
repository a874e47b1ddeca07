"""The Monte Carlo loop's per-sample budget, for ``make bench`` (the main bench calls `run`).

One truth of the paper's scenario cut to `duration` TU, one thread, best of `repeats`, in ns
per sample:

- the truth as `simulation.simulate` makes it (the DOP853 flight between samples, the
  measurement, visibility and range solve), and the measurement + range solve alone (the
  vectorized `sensing` calls on the truth's states), the difference being the flight;
- each estimator of the package (`ESTIMATORS`: the H∞ and H2 observers, the EKF, the UKF and
  every preset of `filters.estimator.PRESETS`: DMC, Huber, Student-t, gating, extended H∞,
  IMM) with its streamed metrics, timed inside the core on one thread as a study of them all
  runs it (``trade.study._phase_times``: no histories), and the metrics alone;
- the H∞ + EKF study phase by phase, timed inside the core on one thread
  (``trade.study._phase_times``, src/trade/budget.rs): the truth, each filter with its
  metrics, the metrics alone, the bookkeeping, their sum and the whole study as it runs;
- the 1 000-run study of the issue projected from the measured study on all cores (perfect
  scaling), to compare with the measured one of `benchmarks.trade`;
- the truth's accuracy: its largest position error over the full 3 TU (disturbance off, every
  sample) against the Taylor method at tol 1e-14 (`truth_error`).

Nothing is asserted; the figures are reported.
"""

from __future__ import annotations

import os

import numpy as np

from cislunar_nav import guaranteed_cost, model, propagate, sensing, synthesis
from cislunar_nav._core import Cr3bp
from cislunar_nav.filter_names import label
from cislunar_nav.filters import HinfObserver
from cislunar_nav.filters.estimator import PRESETS
from cislunar_nav.simulation import Scenario, simulate
from cislunar_nav.trade.study import _phase_times

from .timing import best_time

__all__ = ["ESTIMATORS", "run"]

STUDY = ["hinf:paper", "ekf"]

#: Every estimator of the package by its study key: the paper's H∞ observer, the certified
#: H2 observer (design "h2" of the study), the native EKF and UKF, and each preset of the
#: configurable estimator.
ESTIMATORS = ["hinf:paper", "hinf:h2", "ekf", "ukf", *(f"est:{k}" for k in PRESETS)]


def _label(key: str) -> str:
    return label("h2:certified" if key == "hinf:h2" else key)


def _phases(
    sc: Scenario,
    designs: dict[str, object],
    runs: int,
    repeats: int,
    filters: list[str] = STUDY,
) -> dict[str, float]:
    """ns per sample of each phase of the study of `filters`, each the best of `repeats`."""
    best: dict[str, float] = {}
    for _ in range(max(1, repeats)):
        t = _phase_times(sc, filters, runs, designs=designs)
        ns = 1e9 / t["samples"]
        now = {"study": t["study"], "truth": t["truth"], "bookkeeping": t["bookkeeping"]}
        for name, f, m in zip(filters, t["filters"], t["metrics"], strict=True):
            now[f"filter {name}"] = f
            now[f"metrics {name}"] = m
        for k, v in now.items():
            best[k] = min(best.get(k, float("inf")), v * ns)
    return best


def truth_error() -> float:
    """Largest position error (DU) of the 3-TU truth without disturbance against Taylor at 1e-14."""
    sc = Scenario.paper(process_noise="none")
    truth = simulate(sc)
    t_end = float(truth.t[-1])
    ref = propagate(
        Cr3bp(sc.mu),
        truth.states[0],
        (0.0, t_end),
        t_eval=truth.t,
        method="taylor",
        rtol=1e-14,
        atol=1e-14,
    )
    y = np.asarray(ref.y)
    y = y.T if y.shape[0] == 6 else y
    return float(np.linalg.norm(truth.states[:, :3] - y[:, :3], axis=1).max())


def run(
    duration: float = 0.3, repeats: int = 3, runs: int = 8, full_truth: bool = True
) -> list[dict[str, object]]:
    """One row per item of the budget: ns per sample and its share of the H∞ + EKF study,
    and (`full_truth`) the truth's accuracy over the full scenario. `runs` = 8 is one
    lockstep group, as a long study's worker takes them (src/trade.rs `group_size`)."""
    sc = Scenario.paper(duration=duration)
    n = sc.n_samples
    truth = simulate(sc)
    system = Cr3bp(sc.mu)
    ns = 1e9 / n
    t_truth = best_time(lambda: simulate(sc), repeats) * ns
    y = truth.states

    def measure() -> object:
        return sensing.solve_ranges(sensing.measurement(system, y))

    t_meas = best_time(measure, repeats) * ns
    d = synthesis.synthesize(model.LpvModel.paper(), sc.box, max_speed=sc.max_speed)
    h2 = guaranteed_cost.synthesize_h2(
        model.LpvModel(mu=sc.mu), sc.box, noise=guaranteed_cost.loop_noise(sc)
    )
    designs: dict[str, object] = {"paper": d, "h2": HinfObserver(h2)}
    ph = _phases(sc, designs, runs, repeats)
    est = _phases(sc, designs, runs, repeats, ESTIMATORS)
    t_study = ph["study"]
    nan = float("nan")
    rows: list[dict[str, object]] = [
        {"item": "truth (simulate)", "ns per sample": t_truth},
        {"item": "  of which measurement + range solve", "ns per sample": t_meas},
        {"item": "  of which flight between samples", "ns per sample": t_truth - t_meas},
    ]
    # Their own study's rows: no share of the H∞ + EKF study.
    est_rows: list[dict[str, object]] = [
        {"item": "estimators with their metrics (core, one thread):", "ns per sample": nan}
    ]
    for k in ESTIMATORS:
        est_rows.append({"item": f"estimator {_label(k)}", "ns per sample": est[f"filter {k}"]})
        est_rows.append({"item": "    of which metrics", "ns per sample": est[f"metrics {k}"]})
    for r in est_rows:
        r["share of study"] = nan
    parts = ["truth", "bookkeeping"] + [f"filter {f}" for f in STUDY]
    rows += [{"item": "study phases (core, one thread):", "ns per sample": float("nan")}]
    rows += [{"item": "  truth", "ns per sample": ph["truth"]}]
    for f in STUDY:
        rows.append({"item": f"  {f} with its metrics", "ns per sample": ph[f"filter {f}"]})
        rows.append({"item": "    of which metrics", "ns per sample": ph[f"metrics {f}"]})
    rows += [
        {"item": "  bookkeeping (visibility, x̂(0), results)", "ns per sample": ph["bookkeeping"]},
        {"item": "  sum of the phases", "ns per sample": sum(ph[k] for k in parts)},
        {"item": "study H∞ + EKF, one thread (measured)", "ns per sample": t_study},
    ]
    cores = os.cpu_count() or 1
    full = Scenario.paper().n_samples
    projected = t_study * 1e-9 * full * 1000 / cores
    rows.append(
        {
            "item": f"1 000 runs of 3 TU, H∞ + EKF, {cores} threads (projected, s)",
            "ns per sample": projected,
        }
    )
    for r in rows[:-1]:
        r["share of study"] = float(r["ns per sample"]) / t_study  # type: ignore[arg-type]
    rows[-1]["share of study"] = float("nan")
    rows[3:3] = est_rows
    if full_truth:
        rows.append(
            {
                "item": "truth error vs Taylor tol 1e-14, 3 TU, no disturbance (DU)",
                "ns per sample": truth_error(),
                "share of study": float("nan"),
            }
        )
    return rows


if __name__ == "__main__":  # pragma: no cover
    import pandas as pd

    print(pd.DataFrame(run()).to_string(index=False))
