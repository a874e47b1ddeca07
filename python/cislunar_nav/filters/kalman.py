"""The extended and unscented Kalman filters: native Rust, or the filterpy references."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._arrays import as_number
from .._core import InputError
from ..sensing import measurement
from ..simulation import Truth
from .ephemeris_dynamics import EphemerisEKF, EphemerisUKF, ephemeris_setup
from .estimate import Estimate
from .filter_model import (
    _filter_arrays,
    _PsdSqrt,
    _Q_at,
    _R_at,
    _Setup,
    _setup,
    _sym,
    measurement_jacobian,
    nonfinite_measurements,
)
from .filterpy_reference import _BatchUKF, _MerwePoints, _run, _StmEKF, check_filterpy_input

# The Kalman filters' implementations: the native core (the default) and filterpy's reference.
BACKENDS = ("rust", "filterpy")


def check_backend(backend: str) -> None:
    """An InputError unless `backend` is one of `BACKENDS`."""
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {BACKENDS}, got {backend!r}")


def _native_run(
    truth: Truth, setup: _Setup, name: str, run: Any, setting: Any
) -> tuple[Estimate, int]:
    """Run a native filter (`src/filters.rs`) with the same setup as the filterpy one.

    Everything the filterpy path takes from `_setup` is passed as is (`_filter_arrays`);
    `setting` is the filter's own (the EKF's STM method, the UKF's Merwe (α, β, κ)). Returns
    the estimate and the number of sigma-point square-root fallbacks (UKF).
    """
    data, model = _filter_arrays(truth, setup)
    start = time.perf_counter()
    out = run(setup.system, data, model, setting)
    wall = time.perf_counter() - start
    n = len(truth)
    info = {
        "used": out["used"],
        "nis": out["nis"],
        "wall_time_s": wall,
        "seconds_per_step": wall / n,
        "nonfinite": nonfinite_measurements(truth),
        "backend": "rust",
    }
    return Estimate(name, truth.t.copy(), out["x"], out["P"], info), int(out["sqrt_fallbacks"])


def ekf(
    truth: Truth,
    *,
    scenario: Any = None,
    x0: ArrayLike | None = None,
    P0: ArrayLike | None = None,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    name: str = "EKF",
    backend: str = "filterpy",
    stm: str = "magnus",
    dynamics: str = "cr3bp",
) -> Estimate:
    """An extended Kalman filter (filterpy's `ExtendedKalmanFilter`) on a truth run.

    Prediction flies x̂ in Rust (one Taylor step exact to rounding, DOP853 at the scenario's
    tolerances where the step declines) and sets filterpy's
    ``F = Φ(t_{k+1}, t_k)``; P = F P Fᵀ + Q. Φ comes from the fourth-order Magnus expansion on
    the integrated arc, Φ = exp(h/6 (A₀ + 4A_m + A₁) + h²/12 [A₁, A₀]) with the analytic
    Jacobian A (``stm="magnus"``, `src/dynamics.rs` ``magnus_stm``: at most 1.0e-12 from the
    variational equations at 10-s intervals along the NRHO, perilune included, and a quarter
    of their cost; arcs too long for it fall back to them), or from the 42-state variational
    equations (``stm="variational"``).
    The update is filterpy's, in Joseph form, with the analytic H (`measurement_jacobian`) and
    only the visible bodies' channels (a non-finite measurement on a visible body is a missing
    one, `nonfinite_measurements`); P is symmetrized after each step. Q, R and P0 are
    described in the module notes and `default_P0`.

    Parameters
    ----------
    truth : Truth
        Gives the times, the measurements and the visibility.
    scenario : Scenario, optional
        The filter's model (μ, noise, process level, tolerances); default ``truth.scenario``.
    x0 : array_like (6,), optional
        Initial estimate; default ``scenario.x0_hat`` = x(0) − x̃(0).
    P0 : (6, 6), optional
        Default `default_P0` (diag(x̃(0)²)).
    Q : (6, 6), optional
        A constant process-noise matrix instead of the held-disturbance Q of each interval.
    R : (6, 6), optional
        A constant measurement-noise matrix (subset by visibility) instead of the range model.
    name : str
    backend : {"filterpy", "rust"}
        ``"filterpy"``: filterpy's filter with Rust prediction (the reference). ``"rust"``: the
        native filter of ``src/filters.rs``, the same mathematics in one Rust call (agrees to
        rounding, ``tests/test_native_filters.py``).
    stm : {"magnus", "variational"}
        How F is formed (above); both backends use the same prediction.
    dynamics : {"cr3bp", "ephemeris"}
        The prediction's model: the CR3BP (default), or DE421's point-mass Earth, Moon and Sun
        from the scenario's epoch in the filter's pulsating-frame coordinates, F from the
        ephemeris model's variational equations (`filters.ephemeris_dynamics`; filterpy
        backend only): on an ephemeris truth, the filter that knows the real sky.

    Returns
    -------
    Estimate
        Row k is the state after the update with sample k (the prediction alone when both bodies
        are hidden). ``info`` holds ``nis`` (normalized innovation squared per sample, NaN when
        skipped), ``used`` (n, 2), ``nonfinite`` (n, 2: a body flagged visible whose
        measurement was not finite, used as a missing measurement, `nonfinite_measurements`)
        and the wall time per step.

    Raises
    ------
    InputError
        Both backends refuse the same input with the core's checks: times not finite or not
        strictly increasing, arrays of the wrong shape, x0, P0, Q or R not finite, P0 or R not
        positive definite, an entry of Q or P0 above 1e4 (a 1-σ of 100 DU, where the update
        loses every digit), a singular innovation covariance.
    """
    check_backend(backend)
    if stm not in ("magnus", "variational"):
        raise InputError(f"stm must be 'magnus' or 'variational', got {stm!r}")
    s = _setup(truth, scenario, x0, P0, Q, R)
    flow, s = ephemeris_setup(truth, s, dynamics, backend)
    if backend == "rust":
        return _native_run(truth, s, name, _core._ekf_run, stm)[0]
    check_filterpy_input(truth, s)
    f = _StmEKF(s, stm) if flow is None else EphemerisEKF(s, flow)
    f.x = s.x0.copy()
    f.P = s.P0.copy()

    def predict(dt: float) -> None:
        f.dt = dt
        f.predict()
        f.P = _sym(f.P)

    def update(z: np.ndarray, idx: np.ndarray) -> tuple[float, np.ndarray]:
        Rk = _R_at(s, f.x)[np.ix_(idx, idx)]
        H = measurement_jacobian(s.system, f.x)[idx]
        hx = measurement(s.system, f.x)[idx]
        f.update(z, lambda _x: H, lambda _x: hx, R=Rk)
        f.P = _sym(f.P)
        return float(f.y @ f.SI @ f.y), f.S

    def get() -> tuple[np.ndarray, np.ndarray]:
        return f.x, f.P

    est = _run(truth, s, name, predict, update, get)
    est.info["backend"] = "filterpy"
    return est


def ukf(
    truth: Truth,
    *,
    scenario: Any = None,
    x0: ArrayLike | None = None,
    P0: ArrayLike | None = None,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    alpha: float = 1.0,
    beta: float = 2.0,
    kappa: float = 0.0,
    name: str = "UKF",
    backend: str = "filterpy",
    dynamics: str = "cr3bp",
) -> Estimate:
    """An unscented Kalman filter (filterpy's `UnscentedKalmanFilter`) on a truth run.

    Merwe's scaled sigma points; each is propagated by the Rust integrator, all 2n + 1 in one
    `propagate_batch` call (`_BatchUKF`). The defaults α = 1, κ = 0 (λ = 0) give all sigma points
    the mean weight 1/12 and no negative weight (W₀ᶜ = β = 2), so the predicted P is a positive
    combination plus Q and stays positive definite; the spread √6·σ is still far below the
    scale on which the dynamics' nonlinearity changes (σ_pos ≲ 1e-4 DU against r₂ ≥ 0.011).
    The update is filterpy's P − K S Kᵀ (a UKF has no Joseph form), symmetrized.

    Parameters
    ----------
    As `ekf`, plus
    alpha, beta, kappa : float
        `MerweScaledSigmaPoints` parameters.
    backend : {"filterpy", "rust"}
        As `ekf`; the native UKF draws the same points with the same weights, in the same
        order (draw, propagate, transform, redraw from the prior).
    dynamics : {"cr3bp", "ephemeris"}
        As `ekf`: the sigma points follow the CR3BP or DE421's point masses.

    Returns
    -------
    Estimate
        As `ekf`.
    """
    s = _setup(truth, scenario, x0, P0, Q, R)
    # Numbers, not bools; the core checks their values (`MerwePoints::new`) for both backends.
    alpha, beta, kappa = (
        as_number(v, nm) for nm, v in (("alpha", alpha), ("beta", beta), ("kappa", kappa))
    )
    check_backend(backend)
    flow, s = ephemeris_setup(truth, s, dynamics, backend)
    if backend == "rust":
        est, fallbacks = _native_run(
            truth, s, name, _core._ukf_run, (float(alpha), float(beta), float(kappa))
        )
        est.info["sqrt_fallbacks"] = fallbacks
        return est
    check_filterpy_input(truth, s, (alpha, beta, kappa))
    sqrt = _PsdSqrt()
    points = _MerwePoints(6, alpha=alpha, beta=beta, kappa=kappa, sqrt_method=sqrt)
    f = _BatchUKF(s, points) if flow is None else EphemerisUKF(s, points, flow)
    f.x = s.x0.copy()
    f.P = s.P0.copy()
    # filterpy's predict draws sigma points from (x, P) itself; the first update at t0 needs
    # them too, so draw them from the initial condition.
    f.sigmas_f = points.sigma_points(f.x, f.P)

    def predict(dt: float) -> None:
        f.Q = _Q_at(s, f.x, dt)
        f.predict(dt=dt)
        f.P = _sym(f.P)

    def update(z: np.ndarray, idx: np.ndarray) -> tuple[float, np.ndarray]:
        Rk = _R_at(s, f.x)[np.ix_(idx, idx)]
        f.update(z, R=Rk, hx=lambda x: _core._measurement(s.system, x.reshape(1, 6))[0, idx])
        f.P = _sym(f.P)
        return float(f.y @ f.SI @ f.y), f.S

    def get() -> tuple[np.ndarray, np.ndarray]:
        return f.x, f.P

    est = _run(truth, s, name, predict, update, get)
    est.info["sqrt_fallbacks"] = sqrt.fallbacks
    est.info["backend"] = "filterpy"
    return est
