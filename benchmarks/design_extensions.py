"""Speed of the sampled-data H2 design, of the sensor-precision design and of the Kalman
bound's LMIs, for ``make bench``: the Rust solve (Clarabel, decoupled blocks) against the same
LMIs (full 6-state) in cvxpy + Clarabel, best of 3 each, on the paper scenario with the loop's
noise (48-vertex surface polytope); the precision design for a required 10 km bound; the
Kalman bound over the paper scenario's first TU, one run each (a minute in cvxpy), the LMIs'
own time (`KalmanBound.lmi_time`: the same scaled data posed and solved)."""

from __future__ import annotations

import numpy as np

from cislunar_nav import (
    discrete_synthesis,
    guaranteed_cost,
    kalman_bound,
    model,
    sensing_precision,
)
from cislunar_nav.simulation import Scenario, simulate

from .timing import best_time


def rows(sc: Scenario) -> list[dict[str, object]]:
    """Rows "sampled H2 …" and "precision 10 km …" (seconds, bound or σ, cvxpy / Rust)."""
    noise = guaranteed_cost.loop_noise(sc)
    lpv = model.LpvModel(mu=sc.mu)
    km = guaranteed_cost.DU_KM
    out: list[dict[str, object]] = []

    def sampled() -> discrete_synthesis.SampledH2Design:
        return discrete_synthesis.synthesize_sampled(lpv, sc.box, noise=noise)

    d = sampled()
    t_rust = best_time(sampled, 3)
    ref = discrete_synthesis.cvxpy_sampled(d)
    t_cvx = best_time(lambda: discrete_synthesis.cvxpy_sampled(d), 3)
    out.append({"name": "sampled H2, Rust", "seconds": t_rust, "bound [km]": d.rms_bound_km})
    out.append(
        {
            "name": "sampled H2, cvxpy + Clarabel",
            "seconds": t_cvx,
            "bound [km]": float(np.sqrt(ref["bound"])) * km,
        }
    )
    out.append({"name": "sampled H2 speed-up (cvxpy / Rust)", "seconds": t_cvx / t_rust})

    # The orbit's range-noise factors once (a truth simulation), then the solve alone.
    p = sensing_precision.design_precision(sc, 10.0)
    t_rust = best_time(lambda: sensing_precision.design_precision(sc, 10.0, factors=p.factors), 3)
    ref = sensing_precision.cvxpy_precision(p)
    t_cvx = best_time(lambda: sensing_precision.cvxpy_precision(p), 3)
    out.append(
        {
            "name": "precision 10 km, Rust",
            "seconds": t_rust,
            "sigma E/M [arcsec]": "/".join(f"{v:.1f}" for v in p.sigma_arcsec),
        }
    )
    out.append(
        {
            "name": "precision 10 km, cvxpy + Clarabel",
            "seconds": t_cvx,
            "sigma E/M [arcsec]": "/".join(f"{v / np.pi * 648000:.1f}" for v in ref["sigma"]),
        }
    )
    out.append({"name": "precision speed-up (cvxpy / Rust)", "seconds": t_cvx / t_rust})
    out += kalman_bound_rows(sc)
    return out


def kalman_bound_rows(sc: Scenario) -> list[dict[str, object]]:
    """Rows "Kalman bound 1 TU …": the LMIs' time and the bound, Rust and cvxpy + Clarabel."""
    one = sc.replace(duration=1.0)
    ref = simulate(one.replace(process_noise="none"))
    out: list[dict[str, object]] = []
    times = {}
    for solver, label in (("rust", "Rust"), ("CLARABEL", "cvxpy + Clarabel")):
        b = kalman_bound.certify_kalman(one, 12, solver=solver)
        times[solver] = b.lmi_time
        # Every LMI re-checked on the finer grid (≤ 0: the Y is a certificate either way).
        fine = kalman_bound.lmi_points(one, ref, b.nodes, 37, 0.0, ends_only=False)
        out.append(
            {
                "name": f"Kalman bound 1 TU ({b.nodes.size} nodes), {label}",
                "seconds": b.lmi_time,
                "bound [km]": b.bound_km,
                "status": b.status,
                "verify max eig": float(b.verify(fine)["value"].iloc[1]),
            }
        )
    out.append(
        {
            "name": "Kalman bound speed-up (cvxpy / Rust)",
            "seconds": times["CLARABEL"] / times["rust"],
        }
    )
    return out
