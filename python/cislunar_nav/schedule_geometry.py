"""The scheduling parameters of `scheduled`: the lines of sight along an orbit, their
features φ (the entries of u₁u₁ᵀ and u₂u₂ᵀ, in which the model is affine) and θ, the features'
principal directions along the orbit scaled to the box [−1, 1]ᵐ; their rates θ̇ along the
orbit (the rate box a parameter-dependent Lyapunov matrix is certified on); and the
information model N(θ) of the loop's innovation noise fitted below it along the orbit."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _core
from ._core import InputError
from .sensing.range_noise import los_innovation_covariance

__all__ = [
    "Schedule",
    "fit_information",
    "innovation_intensity",
    "line_of_sight",
    "orbit_schedule",
    "rate_bounds",
    "theta_rates",
]

_R2 = math.sqrt(2.0)


def line_of_sight(states: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit lines of sight to the Earth and the Moon, (N, 6), and the ranges (N, 2).

    Parameters
    ----------
    states : ndarray (N, 6)
    mu : float
        CR3BP mass ratio.

    Returns
    -------
    los : ndarray (N, 6)
    rho : ndarray (N, 2)
    """
    x = np.asarray(states, dtype=float)[:, :3]
    d1 = np.array([-mu, 0.0, 0.0]) - x
    d2 = np.array([1.0 - mu, 0.0, 0.0]) - x
    r = np.stack([np.linalg.norm(d1, axis=1), np.linalg.norm(d2, axis=1)], axis=1)
    return np.hstack([d1 / r[:, :1], d2 / r[:, 1:]]), r


def _features(los: np.ndarray) -> np.ndarray:
    """φ (N, 12): per body (x², y², z², √2xy, √2xz, √2yz) of the unit line of sight."""
    out = []
    for k in (0, 3):
        u = los[:, k : k + 3] / np.linalg.norm(los[:, k : k + 3], axis=1, keepdims=True)
        x, y, z = u.T
        out.append(np.stack([x * x, y * y, z * z, _R2 * x * y, _R2 * x * z, _R2 * y * z], 1))
    return np.hstack(out)


@dataclass(frozen=True)
class Schedule:
    """θ = B (φ − φ₀) on the box [−1, 1]ᵐ.

    Attributes
    ----------
    center : ndarray (12,)
        φ₀.
    basis : ndarray (m, 12)
        B: principal directions of φ along the orbit, scaled to the box.
    explained : ndarray (m,)
        Fraction of φ's variance along the orbit each direction carries.
    """

    center: np.ndarray
    basis: np.ndarray
    explained: np.ndarray

    def _spec(self) -> dict[str, np.ndarray]:
        return {
            "center": np.ascontiguousarray(self.center, dtype=float),
            "basis": np.ascontiguousarray(self.basis, dtype=float),
        }

    def theta(self, los: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """θ at lines of sight, as the observer computes it (Rust), clamped onto the box.

        Parameters
        ----------
        los : ndarray (N, 6)

        Returns
        -------
        theta : ndarray (N, m)
        clamped : ndarray (N,) of bool
        """
        th, cl = _core._schedule_theta(self._spec(), np.ascontiguousarray(los, dtype=float))
        return th, np.asarray(cl, dtype=bool)

    def corners(self) -> np.ndarray:
        """The 2ᵐ corners of the box, in the core's order (bit i of k: θᵢ = +1).

        Returns
        -------
        ndarray (2ᵐ, m)
        """
        m = len(self.basis)
        k = np.arange(2**m)[:, None]
        return np.where((k >> np.arange(m)) & 1, 1.0, -1.0)


def orbit_schedule(los: np.ndarray, m: int = 3) -> Schedule:
    """The m principal directions of φ along the orbit, scaled so its θ fill [−1, 1]ᵐ.

    Parameters
    ----------
    los : ndarray (N, 6)
        Lines of sight along the orbit (`line_of_sight`).
    m : int
        Number of scheduling parameters (1 … 4).

    Returns
    -------
    Schedule
    """
    if not 1 <= int(m) <= 4:
        raise InputError(f"m must be 1 to 4, got {m!r}")
    phi = _features(np.asarray(los, dtype=float))
    mean = phi.mean(axis=0)
    _, s, vt = np.linalg.svd(phi - mean, full_matrices=False)
    v = vt[: int(m)]
    proj = (phi - mean) @ v.T
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    center = mean + v.T @ ((lo + hi) / 2)
    basis = v * (2.0 / (hi - lo))[:, None]
    return Schedule(center, basis, (s[: int(m)] ** 2) / (s**2).sum())


def theta_rates(schedule: Schedule, states: np.ndarray, mu: float) -> np.ndarray:
    """θ̇ = B φ̇ along a trajectory (1/TU), from the closed form of the lines of sight' rates.

    The primaries are fixed in the rotating frame, so the vector to body k is dₖ = pₖ − x and
    ḋₖ = −v; uₖ = dₖ/rₖ has u̇ₖ = (I − uₖuₖᵀ) ḋₖ / rₖ and each entry of uₖuₖᵀ the rate
    u̇ₐu_b + uₐu̇_b.

    Parameters
    ----------
    schedule : Schedule
    states : ndarray (N, 6)
    mu : float
        CR3BP mass ratio.

    Returns
    -------
    ndarray (N, m)
        The rate of the unclamped θ = B(φ − φ₀).
    """
    x = np.asarray(states, dtype=float)
    los, rho = line_of_sight(x, mu)
    v = x[:, 3:6]
    out = []
    for k in (0, 1):
        u = los[:, 3 * k : 3 * k + 3]
        du = (-v - u * np.sum(u * -v, axis=1, keepdims=True)) / rho[:, k : k + 1]
        (a, b, c), (da, db, dc) = u.T, du.T
        out.append(
            np.stack(
                [
                    2 * a * da,
                    2 * b * db,
                    2 * c * dc,
                    _R2 * (da * b + a * db),
                    _R2 * (da * c + a * dc),
                    _R2 * (db * c + b * dc),
                ],
                1,
            )
        )
    return np.hstack(out) @ schedule.basis.T


def rate_bounds(rates: np.ndarray, margin: float = 0.1) -> np.ndarray:
    """The box of θ̇ a parameter-dependent design is certified on: each rate's range along
    the orbit widened by `margin` times its span on both sides.

    Parameters
    ----------
    rates : ndarray (N, m)
        θ̇ along the orbit (`theta_rates`).
    margin : float
        Fraction of each span added on both sides (≥ 0).

    Returns
    -------
    ndarray (m, 2)
        (lo, hi) per parameter, 1/TU.
    """
    if not (math.isfinite(margin) and margin >= 0):
        raise InputError(f"rate_margin must be a finite number >= 0, got {margin!r}")
    r = np.asarray(rates, dtype=float)
    lo, hi = r.min(axis=0), r.max(axis=0)
    pad = margin * (hi - lo)
    return np.stack([lo - pad, hi + pad], axis=1)


def innovation_intensity(scenario: Any, states: np.ndarray) -> np.ndarray:
    """The loop's innovation-noise intensity S_k Δt at each state (first-order range-solver
    errors included, `sensing.range_noise.los_innovation_covariance`), rad² TU.

    Parameters
    ----------
    scenario : simulation.Scenario
    states : ndarray (N, 6)

    Returns
    -------
    ndarray (N, 6, 6)
    """
    los, rho = line_of_sight(states, scenario.mu)
    w = scenario.noise_model.weights(rho)
    return np.array(
        [
            los_innovation_covariance(u[:3], u[3:], r, s) * scenario.dt
            for u, r, s in zip(los, rho, w, strict=True)
        ]
    )


def fit_information(
    schedule: Schedule,
    theta: np.ndarray,
    intensity: np.ndarray,
    base: np.ndarray,
    *,
    solver: str = "rust",
) -> tuple[np.ndarray, float]:
    """The affine information N(θ) = N₀ + Σ θᵢ Nᵢ below the loop's at the orbit's samples.

    Maximizes Σ_k tr(S̃_k N(θ_k)) (S̃_k the intensity, so each sample counts the fraction of
    its information kept) subject to N(θ_k) ≼ S̃_k⁻¹ and N ≽ `base` at the box's corners
    (``src/scheduled_synthesis.rs``, `fit_information`: Clarabel in the core; or the same
    problem from cvxpy, the cross-check); then N is divided by
    λ = max_k λ_max(S̃_k^½ N(θ_k) S̃_k^½) when the solver's tolerance leaves λ > 1, so that the
    bound holds exactly at every sample.

    Parameters
    ----------
    schedule : Schedule
    theta : ndarray (K, m)
        θ at the samples.
    intensity : ndarray (K, 6, 6)
        The innovation-noise intensities there (`innovation_intensity`).
    base : ndarray (6, 6)
        A constant information valid at every sample (the constant H2 design's isotropic
        bound): N(θ) ≽ `base` is imposed at the corners, hence on the whole box, so the
        scheduled design's bound is at most the constant one's.
    solver : {"rust", "cvxpy"}
        The core's LMI layer (default) or cvxpy + Clarabel on the same balanced data.

    Returns
    -------
    info : ndarray (m + 1, 6, 6)
        N₀, N₁, …, Nₘ (1/(rad² TU)).
    kept : float
        Mean over the samples of tr(S̃_k N(θ_k)) / 6: the fraction of the information kept.
    """
    if solver not in ("rust", "cvxpy"):
        raise InputError(f'solver must be "rust" or "cvxpy", got {solver!r}')
    m = theta.shape[1]
    # Balanced: N = Q Ñ Q, Q² the median diagonal of the samples' information, so that Ñ
    # has O(1) entries.
    inv = np.linalg.inv(intensity)
    q = np.sqrt(np.median(np.diagonal(inv, axis1=1, axis2=2), axis=0))
    intensity = intensity * np.outer(q, q)
    base_q = base / np.outer(q, q)
    corners = np.asarray(schedule.corners(), dtype=float)
    if solver == "rust":
        from ._core import SynthesisError, _fit_information

        try:
            fitted, _ = _fit_information(
                np.ascontiguousarray(theta, dtype=float),
                np.ascontiguousarray(intensity),
                np.ascontiguousarray(corners),
                np.ascontiguousarray(base_q),
            )
            values: np.ndarray | None = np.asarray(fitted)
        except SynthesisError:
            values = None
    else:
        values = _cvxpy_information(theta, intensity, corners, base_q)
    if values is None:
        # No fit: the constant information (valid at every sample, checked below), which
        # makes the scheduled design the constant one.
        info = np.zeros((m + 1, 6, 6))
        info[0] = base
    else:
        info = values * np.outer(q, q)
    intensity = intensity / np.outer(q, q)
    info = (info + np.transpose(info, (0, 2, 1))) / 2
    lam, kept = _information_excess(info, theta, intensity)
    if lam > 1.0:
        info /= lam
        kept /= lam
    return info, kept


def _cvxpy_information(
    theta: np.ndarray,
    intensity: np.ndarray,
    corners: np.ndarray,
    base: np.ndarray,
) -> np.ndarray | None:
    """`fit_information`'s problem on balanced data, from cvxpy + Clarabel (None when the
    solver gives no point)."""
    import cvxpy as cp

    m = theta.shape[1]
    n_vars = [cp.Variable((6, 6), symmetric=True) for _ in range(m + 1)]

    def at(w: np.ndarray) -> Any:
        return n_vars[0] + sum(w[i] * n_vars[i + 1] for i in range(m))

    # N(θ_k) ≼ S̃_k⁻¹ as I − Lᵀ N(θ_k) L ≽ 0 with S̃_k = L Lᵀ, as the core poses it: each
    # constraint of order one (posed as S̃_k⁻¹ − N(θ_k) ≽ 0, Clarabel ended 1.8 % outside).
    chol = np.linalg.cholesky(intensity)
    cons = [np.eye(6) - c.T @ at(th) @ c >> 0 for th, c in zip(theta, chol, strict=True)]
    # Σ_k tr(S̃_k N(θ_k)) = tr((Σ S̃_k) N₀) + Σᵢ tr((Σ θ_ki S̃_k) Nᵢ).
    w = np.concatenate([np.ones((len(theta), 1)), theta], axis=1)
    sums = np.tensordot(w.T, intensity, axes=1)
    obj = sum(cp.trace(sums[i] @ n_vars[i]) for i in range(m + 1))
    # N ≽ base ≻ 0 on the box (the LMI's last block must be definite).
    cons += [at(c) >> base for c in corners]
    # The samples' information spans 7 decades, and Clarabel often ends "inaccurate": the
    # result is not trusted but checked (λ in `fit_information`), so the warning says
    # nothing more.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        try:
            cp.Problem(cp.Maximize(obj), cons).solve(solver="CLARABEL", max_iter=500)
        except cp.error.SolverError:
            return None
    if any(v.value is None for v in n_vars):
        return None
    return np.array([v.value for v in n_vars])


def _information_excess(
    info: np.ndarray, theta: np.ndarray, intensity: np.ndarray
) -> tuple[float, float]:
    """max_k λ_max(S̃_k^½ N(θ_k) S̃_k^½) (≤ 1: N(θ_k) ≼ S̃_k⁻¹) and the mean fraction kept."""
    lam, kept = 0.0, 0.0
    for th, s in zip(theta, intensity, strict=True):
        nk = info[0] + np.tensordot(th, info[1:], axes=1)
        c = np.linalg.cholesky(s)
        lam = max(lam, float(np.linalg.eigvalsh(c.T @ nk @ c).max()))
        kept += float(np.trace(s @ nk)) / 6
    return lam, kept / len(theta)
