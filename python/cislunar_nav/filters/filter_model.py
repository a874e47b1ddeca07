"""The model the Kalman filters share (dynamics, measurement, R, Q, P0), written once for
the native filters' settings and the filterpy references."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._arrays import as_real
from .._core import Cr3bp, InputError
from ..sensing import ranges
from ..simulation import Truth

# --------------------------------------------------------------------------------------------
# Reference filters built on filterpy 2.x
#
# Shared model (both filters use exactly the same one, so the comparison is fair):
#
# - Dynamics: the CR3BP, flown in Rust between samples: the EKF's mean by one Taylor step
#   exact to rounding (DOP853 at the scenario's rtol/atol where the step declines), the UKF's
#   sigma points by DOP853 (`propagate_batch`); the two agree to ~1e-13 DU over 10 s.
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
    xa = as_real(x, "x")
    if xa.shape != (6,):
        raise InputError(f"x must have shape (6,), got {xa.shape}")
    # The core's state check (finite, not at a primary, in the CR3BP's domain): the formula
    # divides by the ranges.
    _core._measurement(system, np.ascontiguousarray(xa).reshape(1, 6))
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
    Aa = as_real(A, "A")
    if Aa.shape != (6, 6) or not np.isfinite(Aa).all():
        raise InputError(f"A must be a finite (6, 6) matrix, got shape {Aa.shape}")
    for name, v in (("dt", dt), ("sigma", sigma)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise TypeError(f"{name} must be a real number, got {type(v).__name__}")
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"{name} must be finite and >= 0, got {v!r}")
    with np.errstate(all="ignore"):
        term = _B * dt
        G = term.copy()
        for k in range(1, 4):
            term = Aa @ term * (dt / (k + 1))
            G += term
    with np.errstate(all="ignore"):  # overflow is reported below, not warned about
        Q = sigma**2 * (G @ G.T)
    if not np.isfinite(Q).all():
        raise InputError(f"Q overflows for dt = {dt!r}, sigma = {sigma!r} and this A")
    return Q


def check_truth(truth: Any) -> None:
    """A TypeError unless `truth` is a `simulation.Truth` (every estimator's first check).

    Parameters
    ----------
    truth : Truth

    Returns
    -------
    None
    """
    if not isinstance(truth, Truth):
        raise TypeError(f"truth must be a simulation.Truth, got {type(truth).__name__}")


def nonfinite_measurements(truth: Truth) -> np.ndarray:
    """Which bodies flagged visible have a non-finite measurement, per sample.

    The one policy of every estimator (`ekf`, `ukf` on both backends, `HinfObserver`): such a
    measurement is a *missing* measurement of that body, exactly as if the body were hidden
    (NaN marks a missing observation, as in statsmodels' state-space models), and the
    estimators report these samples in ``info["nonfinite"]``. The core decides it in one
    place (``src/sensing/mod.rs``, ``measured_bodies``).

    Parameters
    ----------
    truth : Truth
        Its ``measurements`` (n, 6) and ``visible`` (n, 2).

    Returns
    -------
    ndarray (n, 2) of bool
        True where the Earth (column 0) or the Moon (column 1) is flagged visible but one of
        its three components is NaN or infinite.
    """
    check_truth(truth)
    y = np.asarray(truth.measurements, dtype=float)
    vis = np.asarray(truth.visible, dtype=bool)
    if y.ndim != 2 or y.shape[1] != 6 or vis.shape != (y.shape[0], 2):
        raise InputError(
            f"truth.measurements must be (n, 6) and truth.visible (n, 2), got {y.shape} "
            f"and {vis.shape}"
        )
    return vis & ~np.isfinite(y.reshape(-1, 2, 3)).all(axis=2)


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
    check_truth(truth)
    sc = truth.scenario if scenario is None else scenario
    if len(truth) < 1:
        raise InputError("truth has no samples")
    x0a = sc.x0_hat if x0 is None else as_real(x0, "x0")
    if x0a.shape != (6,) or not np.all(np.isfinite(x0a)):
        raise InputError(f"x0 must be 6 finite numbers, got shape {np.shape(x0a)}")

    def matrix(m: ArrayLike | None, what: str) -> np.ndarray | None:
        if m is None:
            return None
        a = as_real(m, what)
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


def _filter_arrays(truth: Truth, setup: _Setup) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run's arrays and the filter model as the core takes them (`_core._FilterData`,
    `_core._FilterModel`): x0, P0, the constant Q or R when given, else the noise model (the
    core's object, for R at the prior ranges) and the process σ (for the held-disturbance Q),
    and the scenario's integrator tolerances."""
    data = {
        "t": np.ascontiguousarray(truth.t, dtype=float),
        "measurements": np.ascontiguousarray(truth.measurements, dtype=float),
        "visible": np.ascontiguousarray(truth.visible, dtype=bool),
        "x0": np.ascontiguousarray(setup.x0, dtype=float),
        "P0": np.ascontiguousarray(setup.P0, dtype=float),
    }
    model = {
        "noise": setup.noise._model,
        "process_sigma": setup.sigma,
        "Q": None if setup.Q is None else np.ascontiguousarray(setup.Q),
        "R": None if setup.R is None else np.ascontiguousarray(setup.R),
        "rtol": float(setup.scenario.rtol),
        "atol": float(setup.scenario.atol),
    }
    return data, model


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
