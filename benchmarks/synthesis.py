"""Speed of the H∞ synthesis and of the observer pipeline, for ``make bench``.

- Synthesis: the Rust LMI solve (Clarabel, decoupled blocks) against the same LMIs posed in
  cvxpy and solved by Clarabel, paper preset over Table I with the scenario's disk; one run each
  after a warm-up, as the issue asks (a ratio from the same run).
- Observer pipeline per sample on the paper scenario: the LOS measurement of the truth, then
  the observer's range solve and exact ZOH step (Rust), over all 112 558 samples.
"""

from __future__ import annotations

from cislunar_nav import filters, model, sensing, synthesis
from cislunar_nav._core import Cr3bp
from cislunar_nav.simulation import Scenario, simulate
from cislunar_nav.synthesis_crosscheck import cvxpy_synthesis

from .timing import best_time


def run() -> list[dict[str, object]]:
    import warnings

    sc = Scenario.paper()
    lpv = model.LpvModel.paper(sc.box)
    rows: list[dict[str, object]] = []
    design = synthesis.synthesize(lpv, sc.box, max_speed=sc.max_speed)
    t_rust = best_time(lambda: synthesis.synthesize(lpv, sc.box, max_speed=sc.max_speed), 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cvxpy_synthesis(design, "CLARABEL")
        t_cvx = best_time(lambda: cvxpy_synthesis(design, "CLARABEL"), 3)
        g_cvx = cvxpy_synthesis(design, "CLARABEL")["gamma"]
    rows.append({"name": "synthesis, Rust (Clarabel)", "seconds": t_rust, "gamma": design.gamma})
    rows.append({"name": "synthesis, cvxpy + Clarabel", "seconds": t_cvx, "gamma": g_cvx})
    rows.append({"name": "synthesis speed-up (cvxpy / Rust)", "seconds": t_cvx / t_rust})

    truth = simulate(sc)
    n = len(truth)
    system = Cr3bp(sc.mu)
    t_meas = best_time(lambda: sensing.measurement(system, truth.states), 3)
    obs = filters.HinfObserver(design)
    t_obs = best_time(lambda: obs.run(truth), 3)
    rows.append(
        {
            "name": f"LOS measurement, {n} samples",
            "seconds": t_meas,
            "per sample [ns]": t_meas / n * 1e9,
        }
    )
    rows.append(
        {
            "name": "observer: range solve + ZOH step",
            "seconds": t_obs,
            "per sample [ns]": t_obs / n * 1e9,
        }
    )
    rows.append(
        {
            "name": "H∞ pipeline per sample (target ≤ 1000 ns)",
            "per sample [ns]": (t_meas + t_obs) / n * 1e9,
        }
    )
    return rows
