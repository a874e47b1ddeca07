"""How well can a gain scheduled on the orbit's clock navigate at all? (issue 14's research
question, ``python -m benchmarks.schedule_limit [seeds]``, 1–2 min per seed.)

The certified designs that schedule on the clock (`periodic_h2`, `finite_horizon_h2`) read
L(t) from a reference orbit. This script gives that class its best possible gain, the EKF's
own, and measures what is left:

- **EKF**: the native EKF on the run (`filters.kalman.ekf`, backend "rust");
- **replayed**: the same EKF's gains K_k = P_k⁺ Hᵀ R⁻¹ (the Kalman gain, H and R at its
  estimate) applied to the run by a fixed-gain loop x̂ ← x̂ + K_k (y_k − h(x̂)) on the bearing
  residual, with x̂ flown by one RK4 step per sample: it must reproduce the EKF (this checks
  the loop, the gain identity and the measurement convention);
- **clock**: the gains of the EKF run along the noise-free reference orbit (the truth of the
  scenario without process noise, the EKF started on it with P0), applied on the run's clock:
  the best gain a clock schedule can hold, with no robustness margin and the bearings' own
  noise (no triangulation);
- **clock P, own geometry**: the reference EKF's covariance P_k on the clock, the gain formed
  from it with the run's own geometry, K = P_k Hᵀ (H P_k Hᵀ + R)⁻¹ with H and R at the run's
  estimate: what a schedule that follows the lines of sight but holds its covariance on the
  clock can do.

Nothing is asserted; the table is printed. Measured 2026-12-24, seeds 0, 1, 2 (3 TU, the
scenario's fixed initial error): EKF 4.46 / 4.64 / 5.09 km, replayed 4.46 / 4.64 / 5.09 km,
clock 15.2 / 12.8 / 6.7 km (truth − reference at most 237 / 88 / 97 km); seed 0, clock P with
the run's own geometry: 15.8 km. The clock gain matches the EKF over the first revolution and
loses after the second perilune, where the run's truth has drifted up to 237 km (seed 0) from
the reference under the process noise: a gain read on the clock is then the gain of another
perilune passage. Forming the gain from the run's own lines of sight does not help while the
covariance is read on the clock (15.8 km): what the EKF has and a schedule does not is a
covariance that carries the run's own information history. The certified clock designs
(periodic K = 16: 15.1 km over 20 runs) are about where this class stands on seed 0.
"""

from __future__ import annotations

import sys

import numpy as np

from cislunar_nav import sensing
from cislunar_nav._core import Cr3bp
from cislunar_nav.filters import kalman
from cislunar_nav.filters.filter_model import default_P0
from cislunar_nav.guaranteed_cost import DU_KM
from cislunar_nav.simulation import Scenario, simulate


def _field(x: np.ndarray, mu: float) -> np.ndarray:
    r, v = x[:3], x[3:]
    d1 = r - np.array([-mu, 0.0, 0.0])
    d2 = r - np.array([1.0 - mu, 0.0, 0.0])
    a = -(1 - mu) * d1 / np.linalg.norm(d1) ** 3 - mu * d2 / np.linalg.norm(d2) ** 3
    return np.concatenate([v, a + np.array([2 * v[1] + r[0], -2 * v[0] + r[1], 0.0])])


def _rk4(x: np.ndarray, h: float, mu: float) -> np.ndarray:
    k1 = _field(x, mu)
    k2 = _field(x + 0.5 * h * k1, mu)
    k3 = _field(x + 0.5 * h * k2, mu)
    k4 = _field(x + h * k3, mu)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _bodies(mu: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([-mu, 0.0, 0.0]), np.array([1.0 - mu, 0.0, 0.0])


def _h(x: np.ndarray, mu: float) -> np.ndarray:
    """The two unit lines of sight (Earth, Moon), the measurement of `sensing.measurement`."""
    return np.concatenate([(b - x[:3]) / np.linalg.norm(b - x[:3]) for b in _bodies(mu)])


def _jacobian(x: np.ndarray, mu: float) -> np.ndarray:
    """∂u_k/∂r = −(I − u_k u_kᵀ)/r_k per body, zero in velocity."""
    H = np.zeros((6, 6))
    for k, b in enumerate(_bodies(mu)):
        d = b - x[:3]
        n = np.linalg.norm(d)
        u = d / n
        H[3 * k : 3 * k + 3, :3] = -(np.eye(3) - np.outer(u, u)) / n
    return H


def ekf_gains(sc: Scenario, est: np.ndarray, P: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """K_k = P_k⁺ Hᵀ R⁻¹ on the visible channels (H, R at the estimate; R = W_k² I per body)."""
    mu = sc.mu
    ranges = np.column_stack([np.linalg.norm(est[:, :3] - b, axis=1) for b in _bodies(mu)])
    w = np.asarray(sc.noise_model.weights(ranges))
    rinv = np.repeat(1.0 / w**2, 3, axis=1) * visible
    H = np.stack([_jacobian(x, mu) for x in est])
    return np.einsum("kij,klj->kil", P, H) * rinv[:, None, :]


def replay(sc: Scenario, truth, gains: np.ndarray) -> np.ndarray:
    """The fixed-gain loop on the bearing residual with the gains `gains` (module notes)."""
    mu = sc.mu
    x = np.asarray(sc.x0_hat, dtype=float).copy()
    out = np.empty((len(truth.t), 6))
    for k in range(len(truth.t)):
        if k > 0:
            x = _rk4(x, truth.t[k] - truth.t[k - 1], mu)
        x = x + gains[k] @ np.nan_to_num(truth.measurements[k] - _h(x, mu))
        out[k] = x
    return out


def replay_covariance(sc: Scenario, truth, covariances: np.ndarray) -> np.ndarray:
    """The loop with K_k = P_k Hᵀ (H P_k Hᵀ + R)⁻¹ from `covariances` (n, 6, 6) on the clock,
    H and R at the loop's own estimate (the visible channels; module notes)."""
    mu = sc.mu
    x = np.asarray(sc.x0_hat, dtype=float).copy()
    out = np.empty((len(truth.t), 6))
    seen = np.isfinite(truth.measurements)
    for k in range(len(truth.t)):
        if k > 0:
            x = _rk4(x, truth.t[k] - truth.t[k - 1], mu)
        idx = np.flatnonzero(seen[k])
        if idx.size:
            ranges = np.array([np.linalg.norm(x[:3] - b) for b in _bodies(mu)])
            w = np.asarray(sc.noise_model.weights(ranges))
            H = _jacobian(x, mu)[idx]
            S = H @ covariances[k] @ H.T + np.diag(np.repeat(w**2, 3)[idx])
            K = np.linalg.solve(S, H @ covariances[k]).T
            x = x + K @ (truth.measurements[k, idx] - _h(x, mu)[idx])
        out[k] = x
    return out


def _rms_km(x: np.ndarray, truth) -> float:
    return float(np.sqrt(np.mean(np.sum((x[:, :3] - truth.states[:, :3]) ** 2, axis=1)))) * DU_KM


def main(seeds: list[int]) -> None:
    sc0 = Scenario.paper()
    mu = sc0.mu
    # The measurement convention and H checked once against the package's and a difference.
    x = np.asarray(sc0.x0, dtype=float)
    assert np.allclose(_h(x, mu), sensing.measurement(Cr3bp(mu), x[None])[0], atol=1e-15)
    e = 1e-7
    fd = np.column_stack([(_h(x + e * d, mu) - _h(x - e * d, mu)) / (2 * e) for d in np.eye(6)])
    assert np.allclose(fd, _jacobian(x, mu), atol=1e-6)
    ref = simulate(Scenario.paper(process_noise="none"))
    er = kalman.ekf(ref, backend="rust", x0=ref.states[0], P0=default_P0(sc0))
    clock = ekf_gains(sc0, er.x, er.P, np.isfinite(ref.measurements))
    print(
        "seed | EKF km | replayed km | clock km | clock P, own geometry km"
        " | truth − reference max km"
    )
    for seed in seeds:
        sc = Scenario.paper(seed=seed)
        truth = simulate(sc)
        ek = kalman.ekf(truth, backend="rust")
        own = ekf_gains(sc, ek.x, ek.P, np.isfinite(truth.measurements))
        dev = np.max(np.linalg.norm(truth.states[:, :3] - ref.states[:, :3], axis=1)) * DU_KM
        print(
            f"{seed} | {_rms_km(ek.x, truth):.2f} | {_rms_km(replay(sc, truth, own), truth):.2f}"
            f" | {_rms_km(replay(sc, truth, clock), truth):.2f}"
            f" | {_rms_km(replay_covariance(sc, truth, er.P), truth):.2f} | {dev:.0f}"
        )


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1:]] or [0, 1, 2])
