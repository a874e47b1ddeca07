"""The model the Kalman filters share (dynamics, measurement, R, Q, P0), written once for
the native filters' settings and the filterpy references."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._core import Cr3bp, InputError
from ..sensing import ranges
from ..simulation import Truth

# --------------------------------------------------------------------------------------------
# Reference filters built on filterpy 2.x
#
# Shared model (both filters use exactly the same one, so the comparison is fair):
#
# - Dynamics: the CR3BP, integrated by the Rust DOP853 between samples (scenario rtol/atol).
# - Measurement: h(x) = (ê₁, ê₂), the noise-free LOS 6-vector (`sensing.measurement`). A hidden
#   body's three channels are left out of that sample's update (z, H, R subset); with both
#   hidden the update is skipped and the estimate is the prediction.
# - R = blkdiag(W₁² I₃, W₂² I₃) with (W₁, W₂) = ``scenario.noise_model.weights(ρ̂)`` at the
#   prior estimate's ranges: the truth adds that 1-σ per component. In the "tangent" noise
#   mode the true noise has no radial part; W² I₃ then also puts W² on the radial direction,
#   where h carries no first-order information, so the filter is unchanged to first order.
#   Correlated (Gauss–Markov) noise is treated as white.
# - Q: the truth holds each disturbance component constant over [t_k, t_{k+1}), uniform in ±a
#   (variance σ² = a²/3, ``scenario.process_sigma``), independent between intervals. A held
#   acceleration d moves the state by Γ d to first order, Γ = ∫₀^Δt Φ(Δt, s) B ds, B = [0; I₃],
#   so Q = σ² Γ Γᵀ exactly for this noise (not the continuous-white-noise Q). Γ is evaluated by
#   the series Σ_{k=0}^{3} A^k Δt^{k+1}/(k+1)! B with A the analytic Jacobian at the start of
#   the interval; with Δt = 10 s, ‖A‖Δt ≲ 3e-3 near perilune, so the truncation is below 1e-10
#   relative and Γ is within 0.3 % of the textbook [Δt²/2 I; Δt I].


_I3 = np.eye(3)
_B = np.vstack([np.zeros((3, 3)), np.eye(3)])


def measurement_jacobian(system: Cr3bp, x: ArrayLike) -> np.ndarray:
    """The analytic Jacobian H = ∂h/∂x of the LOS measurement (6, 6).

    With r_k the position relative to primary k and u_k = r_k/|r_k|, ê_k = −u_k and
    ∂ê_k/∂r = −(I − u_k u_kᵀ)/|r_k|. Rows 0–2 are the Earth vector, 3–5 the Moon's; the
    velocity columns are zero.

    Parameters
    ----------
    system : Cr3bp
        The dynamics (μ places the primaries).
    x : array_like (6,)
        The state.

    Returns
    -------
    ndarray (6, 6)
        H at `x`.
    """
    xa = np.asarray(x, dtype=float)
    if xa.shape != (6,):
        raise InputError(f"x must have shape (6,), got {xa.shape}")
    mu = system.mu
    H = np.zeros((6, 6))
    for k, xp in enumerate((-mu, 1.0 - mu)):
        r = xa[:3].copy()
        r[0] -= xp
        n = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        u = r / n
        H[3 * k : 3 * k + 3, :3] = (np.multiply.outer(u, u) - _I3) / n
    return H


def process_noise_matrix(A: ArrayLike, dt: float, sigma: float) -> np.ndarray:
    """Q = σ² Γ Γᵀ for a disturbance held over an interval of length `dt`.

    Γ = ∫₀^dt Φ(dt, s) B ds, B = [0; I₃], by the series Σ_{k=0}^{3} A^k dt^{k+1}/(k+1)! B
    (module notes). `A` is the dynamics Jacobian (6, 6), `sigma` the 1-σ of each component.

    Parameters
    ----------
    A : array_like (6, 6)
        Dynamics Jacobian at the start of the interval.
    dt : float
        Interval length (TU).
    sigma : float
        1-σ of each held acceleration component (DU/TU²).

    Returns
    -------
    ndarray (6, 6)
        Q.
    """
    Aa = np.asarray(A, dtype=float)
    term = _B * dt
    G = term.copy()
    for k in range(1, 4):
        term = Aa @ term * (dt / (k + 1))
        G += term
    return sigma**2 * (G @ G.T)


def _channels(visible: np.ndarray) -> np.ndarray:
    idx = []
    if visible[0]:
        idx += [0, 1, 2]
    if visible[1]:
        idx += [3, 4, 5]
    return np.asarray(idx, dtype=int)


@dataclass
class _Setup:
    system: Cr3bp
    scenario: Any
    x0: np.ndarray
    P0: np.ndarray
    Q: np.ndarray | None
    R: np.ndarray | None
    sigma: float
    noise: Any = None

    def __post_init__(self) -> None:
        # `Scenario.noise_model` builds (and checks) a new model on each access: keep one.
        self.noise = self.scenario.noise_model


def default_P0(scenario: Any) -> np.ndarray:
    """The default initial covariance: diag(x̃(0)²).

    The paper calls x̃(0) "representative of typical navigation uncertainties after initial
    orbit determination", i.e. 1-σ values; the filters take them as such. (A larger P0, e.g.
    diag((3 x̃(0))²), is safe but makes the filter pessimistic: its NEES then sits below the
    lower 95 % bound until the measurements have shrunk P.)

    Parameters
    ----------
    scenario : Scenario
        Its ``x0_error`` is x̃(0).

    Returns
    -------
    ndarray (6, 6)
        diag(x̃(0)²).
    """
    e = np.asarray(scenario.x0_error, dtype=float)
    return np.diag(e**2)


def _setup(
    truth: Truth,
    scenario: Any,
    x0: ArrayLike | None,
    P0: ArrayLike | None,
    Q: ArrayLike | None,
    R: ArrayLike | None,
) -> _Setup:
    if not isinstance(truth, Truth):
        raise TypeError(f"truth must be a simulation.Truth, got {type(truth).__name__}")
    sc = truth.scenario if scenario is None else scenario
    if len(truth) < 1:
        raise InputError("truth has no samples")
    x0a = sc.x0_hat if x0 is None else np.asarray(x0, dtype=float)
    if x0a.shape != (6,) or not np.all(np.isfinite(x0a)):
        raise InputError(f"x0 must be 6 finite numbers, got shape {np.shape(x0a)}")

    def matrix(m: ArrayLike | None, what: str) -> np.ndarray | None:
        if m is None:
            return None
        a = np.asarray(m, dtype=float)
        if a.shape != (6, 6) or not np.all(np.isfinite(a)):
            raise InputError(f"{what} must be a finite (6, 6) matrix, got shape {a.shape}")
        if not np.allclose(a, a.T, rtol=1e-12, atol=0.0):
            raise InputError(f"{what} must be symmetric")
        return a

    P0a = matrix(P0, "P0")
    if P0a is None:
        P0a = default_P0(sc)
    try:
        np.linalg.cholesky(P0a)
    except np.linalg.LinAlgError:
        raise InputError("P0 must be positive definite") from None
    Ra = matrix(R, "R")
    if Ra is None:
        w = sc.noise_model.weights(np.asarray(ranges(Cr3bp(sc.mu), x0a)))
        if np.any(w <= 0):
            raise InputError(
                "R: the scenario's bearing noise is zero, so the default R is singular; "
                "pass an explicit positive definite R"
            )
    else:
        try:
            np.linalg.cholesky(Ra)
        except np.linalg.LinAlgError:
            raise InputError("R must be positive definite") from None
    Qa = matrix(Q, "Q")
    return _Setup(Cr3bp(sc.mu), sc, x0a.copy(), P0a.copy(), Qa, Ra, float(sc.process_sigma))


def _R_at(setup: _Setup, x: np.ndarray) -> np.ndarray:
    if setup.R is not None:
        return setup.R
    w = setup.noise.weights(ranges(setup.system, x))
    return np.diag(np.repeat(np.asarray(w) ** 2, 3))


def _Q_at(setup: _Setup, x: np.ndarray, dt: float) -> np.ndarray:
    if setup.Q is not None:
        return setup.Q
    return process_noise_matrix(setup.system.jacobian(x), dt, setup.sigma)


def _sym(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.T)


class _PsdSqrt:
    """Matrix square root for the sigma points: U with Uᵀ U = M (filterpy's convention).

    The Cholesky factor (filterpy's default) when M is positive definite. The UKF's update
    P − K S Kᵀ has no Joseph form and can lose definiteness by rounding when a measurement
    is far more precise than the prior; then the symmetric square root with the negative
    eigenvalues clipped to zero is used, and counted in ``fallbacks``.
    """

    def __init__(self) -> None:
        self.fallbacks = 0

    def __call__(self, M: np.ndarray) -> np.ndarray:
        try:
            # Lᵀ of numpy's lower factor: the upper factor scipy's cholesky (filterpy's
            # default) returns, at half the call overhead.
            return np.linalg.cholesky(M).T
        except np.linalg.LinAlgError:
            self.fallbacks += 1
            w, V = np.linalg.eigh(_sym(M))
            return np.sqrt(np.clip(w, 0.0, None))[:, None] * V.T
