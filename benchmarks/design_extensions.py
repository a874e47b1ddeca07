"""Speed of the sampled-data H2, H∞ and mixed designs, of the sensor-precision design and of
the Kalman bound's LMIs, for ``make bench``: the Rust solve (Clarabel, decoupled blocks)
against the same LMIs (full 6-state) in cvxpy + Clarabel, best of 3 each (of 2 for cvxpy on the
sampled H∞ and mixed designs), on the paper scenario with the loop's noise (48-vertex surface
polytope; the sampled H∞ design on the paper's weights and box); the precision design for a
required 10 km bound; the Kalman bound over the paper scenario's first TU, one run each (a
minute in cvxpy), the LMIs' own time (`KalmanBound.lmi_time`: the same scaled data posed and
solved)."""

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
    """Rows "sampled H2 …", "sampled H∞ (paper) …", "sampled mixed k=2 …" and "precision 10 km
    …" (seconds, bound, γ or σ, cvxpy / Rust)."""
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

    # The H∞ design at the sensor rate (paper weights and box, no disk) and the mixed one at
    # γ ≤ 2 γ* (loop noise), each against the same δ-form LMIs from cvxpy.
    paper = model.LpvModel.paper(sc.box, mu=sc.mu)

    def sampled_hinf() -> discrete_synthesis.SampledHinfDesign:
        return discrete_synthesis.synthesize_sampled_hinf(
            paper, sc.box, dt=sc.dt, weights="paper", polytope="box"
        )

    def mixed() -> discrete_synthesis.SampledH2Design:
        return discrete_synthesis.synthesize_sampled(
            lpv, sc.box, noise=noise, gamma_bound=2.0 * star.gamma
        )

    h = sampled_hinf()
    star = discrete_synthesis.synthesize_sampled_hinf(lpv, sc.box, noise=noise)
    m = mixed()
    for label, make, design, check, key in (
        ("sampled H∞ (paper)", sampled_hinf, h, discrete_synthesis.cvxpy_sampled_hinf, "gamma"),
        ("sampled mixed k=2", mixed, m, discrete_synthesis.cvxpy_sampled, "bound"),
    ):
        t_rust = best_time(make, 3)
        ref = check(design)  # type: ignore[operator]
        t_cvx = best_time(lambda check=check, design=design: check(design), 2)
        value = design.gamma if key == "gamma" else design.rms_bound_km
        other = ref["gamma"] if key == "gamma" else float(np.sqrt(ref["bound"])) * km
        col = "gamma" if key == "gamma" else "bound [km]"
        out.append({"name": f"{label}, Rust", "seconds": t_rust, col: value})
        out.append({"name": f"{label}, cvxpy + Clarabel", "seconds": t_cvx, col: other})
        out.append({"name": f"{label} speed-up (cvxpy / Rust)", "seconds": t_cvx / t_rust})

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
                "verify finer-grid rate": float(b.verify(fine)["value"].iloc[1]),
            }
        )
    out.append(
        {
            "name": "Kalman bound speed-up (cvxpy / Rust)",
            "seconds": times["CLARABEL"] / times["rust"],
        }
    )
    return out
