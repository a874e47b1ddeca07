"""The certified bound on the EKF's covariance over the paper scenario, against the EKF as it
runs (issue 14; ``python -m benchmarks.kalman_bound [runs]``, about a minute of synthesis
and 1.5 minutes per 10 runs).

`kalman_bound.certify_kalman` bounds the Kalman–Bucy covariance along the reference orbit by
P̄(t) (Riccati comparison, module notes). This script certifies the paper scenario's 3 TU,
prints `verify` (every LMI re-checked, relative to Y⁻¹), then runs the native EKF on `runs`
runs of the scenario (seed 0, runs 0 … runs − 1, with process noise) and reports per run:

- the EKF's RMS position error, and √(time mean of tr P_pos), its own covariance's figure;
- ``check_run``: max over the samples of λ_max(P̄^{-½} P_k P̄^{-½}), ≤ 1 when the EKF's P is
  under the bound at every sample;
- the share of samples (every 25th) where (1)'s rate at the run's own estimate exceeds what
  the tube's κ carries there (`KalmanBound.riccati_rate_along`; where κ = 1, where (1) is
  positive): where the run has left the tube the certificate covers;
- ``inflation``: the largest κ over the run of `KalmanBound.inflation_along`, the factor by
  which the certificate carried along the run's own geometry widens Y⁻¹ (P ≼ κ Y⁻¹; 1 inside
  the tube).

Nothing is asserted; the tables are printed.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from cislunar_nav import kalman_bound as kb
from cislunar_nav.simulation import Scenario, simulate

#: Phase-uniform segments over 3 TU (then split to at most 0.05 TU): 82 nodes.
SEGMENTS = 36


def main(runs: int = 20) -> None:
    sc = Scenario.paper()
    start = time.perf_counter()
    bound = kb.certify_kalman(sc, SEGMENTS)
    print(
        f"certified over {bound.horizon:.3f} TU: bound {bound.bound_km:.2f} km "
        f"(time mean of tr P̄_pos), {bound.nodes.size} nodes, {bound.status}, "
        f"{time.perf_counter() - start:.0f} s"
    )
    ref = simulate(sc.replace(process_noise="none"))
    fine = kb.lmi_points(sc, ref, bound.nodes, 37, 0.0, ends_only=False)
    print(bound.verify(fine).to_string(index=False))
    table = bound.against_runs(sc, runs)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    pooled = float(np.sqrt(np.mean(table["rms_km"] ** 2)))
    print(
        f"pooled EKF RMS over {runs} runs: {pooled:.2f} km against the bound "
        f"{bound.bound_km:.2f} km ({bound.bound_km / pooled:.2f} ×); check_run max "
        f"{table['check_run'].max():.5f}; runs leaving the tube somewhere: "
        f"{int((table['outside_tube'] > 0).sum())} of {runs}; largest inflation κ "
        f"{table['inflation'].max():.5f} (P ≼ κ Y⁻¹ along every run's own geometry)"
    )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
