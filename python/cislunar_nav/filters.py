"""Filters on the same data: the H∞ observer (Rust) and, as references, an EKF and a UKF
built with filterpy.

All return an `Estimate` (t, x̂ and P where the filter has one).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from filterpy.kalman import (  # type: ignore[import-untyped]
    ExtendedKalmanFilter,
    MerweScaledSigmaPoints,
    UnscentedKalmanFilter,
)
from numpy.typing import ArrayLike

from . import _core
from ._core import Cr3bp, InputError
from .integration import propagate, propagate_batch
from .sensing import measurement, ranges
from .simulation import Truth

__all__ = [
    "Estimate",
    "HinfObserver",
    "default_P0",
    "ekf",
    "measurement_jacobian",
    "process_noise_matrix",
    "ukf",
]


@dataclass(frozen=True)
class Estimate:
    """A filter's output on a truth run.

    Attributes
    ----------
    name : str
    t : (n,) times
    x : (n, 6) estimates at t
    P : (n, 6, 6) covariances, or None (the H∞ observer has none)
    info : dict
        Filter-specific diagnostics (for the observer: the ρ used, the range status, clamping).
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    P: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)


def _pair(v: Any, name: str, what: str) -> tuple[Any, Any]:
    """`v` as a pair, or an InputError naming the argument (indexing gave IndexError)."""
    try:
        items = tuple(v)
    except TypeError:
        items = ()
    if len(items) != 2:
        raise InputError(f"{name} must be a pair {what}, got {v!r}")
    return items[0], items[1]


def observer_core(
    mu: float,
    L: np.ndarray,
    range_threshold: float,
    clamp_box: tuple[float, float, float, float] | None,
    discretization: str,
    one_body: str,
) -> Any:
    """The core's H∞ observer (`_core.HinfObserverCore`) with these settings.

    Parameters
    ----------
    mu : float
        CR3BP mass ratio.
    L : ndarray (6, 6)
        The observer gain.
    range_threshold : float
        Conditioning threshold of the range solver on 1 − c².
    clamp_box : (r1_min, r1_max, r2_min, r2_max) or None
        Box the ranges are clamped to, or None for no clamping.
    discretization : {"predictor", "zoh"}
    one_body : {"predict", "partial"}

    Returns
    -------
    _core.HinfObserverCore
    """
    return _core.HinfObserverCore(
        mu,
        L,
        range_threshold=range_threshold,
        clamp_box=clamp_box,
        discretization=discretization,
        one_body=one_body,
    )


class HinfObserver:
    """The H∞ observer of paper eq. ``obs`` with a synthesized gain, run in Rust.

    Each sample: ρ from the closed-form range solver on the noisy bearings (the estimate's
    ranges when the sample is flagged or a body hidden), clamped to the design's box unless
    told otherwise; then one step over the sample interval, stable for any pole speed. A
    hidden body's channel is not used.

    Discretizations (``src/observer.rs``): "predictor" (default) advances the estimate with the
    CR3BP and corrects it with the exact solution of the frozen linear error dynamics driven
    by the held innovation, so with no noise it tracks the truth to integration accuracy;
    "zoh" is eq. ``obs`` with the measurement and ρ held over the interval, solved exactly,
    whose error with no noise is the hold itself (first order in Δt, 2e-5 DU at 10 s).

    Parameters
    ----------
    design : ObserverDesign
        From `cislunar_nav.synthesis.synthesize`.
    range_threshold : float
        Conditioning threshold on 1 − c².
    clamp_to_box : bool
        Clamp ρ to ``design.box``.
    discretization : {"predictor", "zoh"}
    one_body : {"predict", "partial"}
        A sample with one body hidden: ``"predict"`` (default) makes no correction, as with
        both hidden; ``"partial"`` corrects with the visible body's three columns of L. The
        gain is designed and certified for both bearings; with one alone the loop has no
        certificate and is unstable near perilune: in the 14 h Earth-occultation stress case
        (`Scenario.stress`) ``"partial"`` takes the error from ~130 km to ~8 700 km and flags
        every run diverged; with ``"predict"`` 20 runs of 3 TU give an RMS of 217 km and at
        worst 1 900 km (README, "Robustness").
    name : str
    """

    def __init__(
        self,
        design: Any,
        *,
        range_threshold: float = 1e-3,
        clamp_to_box: bool = True,
        discretization: str = "predictor",
        one_body: str = "predict",
        name: str = "H∞",
    ) -> None:
        if discretization not in ("predictor", "zoh"):
            raise ValueError(f'discretization must be "predictor" or "zoh", got {discretization!r}')
        if one_body not in ("predict", "partial"):
            raise ValueError(f'one_body must be "predict" or "partial", got {one_body!r}')
        self.discretization = discretization
        self.one_body = one_body
        self.design = design
        self.L = np.ascontiguousarray(design.L, dtype=float)
        self.mu = float(design.model.mu)
        self.range_threshold = float(range_threshold)
        self.clamp_box = tuple(design.box) if clamp_to_box else None
        self.name = name
        self._core = self._build_core()

    def _build_core(self) -> Any:
        # Built once: run() and step() use the same core observer (and `trade` passes it on).
        return observer_core(
            self.mu,
            self.L,
            self.range_threshold,
            self.clamp_box,
            self.discretization,
            self.one_body,
        )

    def __getstate__(self) -> dict[str, Any]:
        # The core object is not picklable; it is rebuilt from the settings.
        return {k: v for k, v in self.__dict__.items() if k != "_core"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._core = self._build_core()

    def step(
        self,
        x_hat: ArrayLike,
        y_m: ArrayLike,
        dt: float,
        *,
        visible: tuple[bool, bool] = (True, True),
        rho: tuple[float, float] | None = None,
    ) -> np.ndarray:
        """x̂ after one sample interval `dt` using measurement `y_m` (6,).

        Parameters
        ----------
        x_hat : array_like (6,)
            Estimate at the start of the interval.
        y_m : array_like (6,)
            The measurement (ê₁, ê₂) at the start of the interval.
        dt : float
            Sample interval (TU).
        visible : (bool, bool)
            Earth and Moon measured.
        rho : (float, float), optional
            Ranges to use instead of the range solver's.

        Returns
        -------
        ndarray (6,)
            The estimate at the end of the interval.
        """
        x = np.ascontiguousarray(x_hat, dtype=float)
        y = np.ascontiguousarray(y_m, dtype=float)
        if y.shape != (6,):
            raise ValueError(f"y_m must have shape (6,), got {y.shape}")
        visible = _pair(visible, "visible", "(earth, moon) flags")
        if rho is not None:
            rho = _pair(rho, "rho", "(r1, r2)")
        out = self._core.step(
            x,
            y,
            float(dt),
            visible=(bool(visible[0]), bool(visible[1])),
            rho=None if rho is None else (float(rho[0]), float(rho[1])),
        )
        return out["x"]

    def run(self, truth: Truth, *, x0: ArrayLike | None = None, rho: str = "measured") -> Estimate:
        """Run over a whole truth.

        Parameters
        ----------
        truth : Truth
        x0 : array_like, optional
            Initial estimate; default the scenario's x̂(0).
        rho : {"measured", "truth"}
            ρ from the noisy bearings (the paper's setting) or from the true states.

        Returns
        -------
        Estimate
            x̂ at every sample (no covariance); ``info`` holds the ρ used, the range status and
            whether ρ was clamped.
        """
        if rho not in ("measured", "truth"):
            raise ValueError(f'rho must be "measured" or "truth", got {rho!r}')
        x0a = truth.scenario.x0_hat if x0 is None else np.asarray(x0, dtype=float)
        out = self._core.run(
            np.ascontiguousarray(truth.t),
            np.ascontiguousarray(truth.measurements),
            np.ascontiguousarray(truth.visible),
            np.ascontiguousarray(x0a, dtype=float),
            rho=np.ascontiguousarray(truth.true_ranges) if rho == "truth" else None,
        )
        info = {k: out[k] for k in ("rho", "status", "clamped", "structured")}
        return Estimate(self.name, truth.t.copy(), out["x"], None, info)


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
        raise ValueError(f"x must have shape (6,), got {xa.shape}")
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
        raise ValueError("truth has no samples")
    x0a = sc.x0_hat if x0 is None else np.asarray(x0, dtype=float)
    if x0a.shape != (6,) or not np.all(np.isfinite(x0a)):
        raise ValueError(f"x0 must be 6 finite numbers, got shape {np.shape(x0a)}")

    def matrix(m: ArrayLike | None, what: str) -> np.ndarray | None:
        if m is None:
            return None
        a = np.asarray(m, dtype=float)
        if a.shape != (6, 6) or not np.all(np.isfinite(a)):
            raise ValueError(f"{what} must be a finite (6, 6) matrix, got shape {a.shape}")
        if not np.allclose(a, a.T, rtol=1e-12, atol=0.0):
            raise ValueError(f"{what} must be symmetric")
        return a

    P0a = matrix(P0, "P0")
    if P0a is None:
        P0a = default_P0(sc)
    try:
        np.linalg.cholesky(P0a)
    except np.linalg.LinAlgError:
        raise ValueError("P0 must be positive definite") from None
    Ra = matrix(R, "R")
    if Ra is None:
        w = sc.noise_model.weights(np.asarray(ranges(Cr3bp(sc.mu), x0a)))
        if np.any(w <= 0):
            raise ValueError(
                "R: the scenario's bearing noise is zero, so the default R is singular; "
                "pass an explicit positive definite R"
            )
    else:
        try:
            np.linalg.cholesky(Ra)
        except np.linalg.LinAlgError:
            raise ValueError("R must be positive definite") from None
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


class _StmEKF(ExtendedKalmanFilter):  # type: ignore[misc]
    """filterpy's EKF whose prediction (state and F) is computed in Rust.

    `predict_x` propagates x̂ over the interval and sets ``F`` to Φ(t_{k+1}, t_k) (and ``Q``
    to the interval's process noise) with the native EKF's own prediction (`_core._ekf_predict`,
    Magnus or variational equations, see `ekf`); filterpy's `predict` then forms
    P = F P Fᵀ + Q.
    """

    def __init__(self, setup: _Setup, stm: str) -> None:
        super().__init__(dim_x=6, dim_z=6)
        self.setup = setup
        self.stm = stm
        self.dt = 0.0

    def predict_x(self, u: Any = 0) -> None:
        s = self.setup
        x: np.ndarray = self.x
        self.Q = _Q_at(s, x, self.dt)
        x1, F = _core._ekf_predict(
            s.system,
            np.ascontiguousarray(x, dtype=float).reshape(6),
            float(self.dt),
            stm=self.stm,
            rtol=float(s.scenario.rtol),
            atol=float(s.scenario.atol),
        )
        self.F = F
        self.x = x1.reshape(self.x.shape)


class _BatchUKF(UnscentedKalmanFilter):  # type: ignore[misc]
    """filterpy's UKF with the process sigma points propagated in one Rust batch.

    filterpy 2.0's `predict` calls `compute_process_sigmas` (draw sigma points from x, P and
    pass each through fx), forms the prior by the unscented transform plus Q, then *redraws*
    the sigma points from the prior (x, P) for the update. Only the first step is replaced
    here, and only when no other fx is passed: `propagate_batch` integrates all 2n + 1 points
    with the same DOP853 step control as `propagate` (row i equals the per-point call bit for
    bit), so the result is that of filterpy's own loop over ``self.fx``.
    """

    def __init__(self, setup: _Setup, points: MerweScaledSigmaPoints) -> None:
        self.setup = setup
        super().__init__(dim_x=6, dim_z=6, dt=0.0, hx=self._hx, fx=self._fx, points=points)

    def _fx(self, x: np.ndarray, dt: float) -> np.ndarray:
        s = self.setup
        r = propagate(
            s.system, x, (0.0, dt), t_eval=[dt], rtol=s.scenario.rtol, atol=s.scenario.atol
        )
        if not r.success:
            raise RuntimeError(f"UKF prediction failed: {r.message}")
        return r.y[:, -1].copy()

    def _hx(self, x: np.ndarray) -> np.ndarray:
        return measurement(self.setup.system, x)

    def compute_process_sigmas(self, dt: float, fx: Any = None, **fx_args: Any) -> None:
        if fx is not None or fx_args:
            super().compute_process_sigmas(dt, fx, **fx_args)
            return
        s = self.setup
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_f = propagate_batch(
            s.system, sigmas, dt, rtol=s.scenario.rtol, atol=s.scenario.atol
        )

    def cross_variance(
        self, x: np.ndarray, z: np.ndarray, sigmas_f: np.ndarray, sigmas_h: np.ndarray
    ) -> np.ndarray:
        """filterpy's Σ Wc_i (χ_i − x)(ζ_i − z)ᵀ as one product (plain subtraction only)."""
        if self.residual_x is not np.subtract or self.residual_z is not np.subtract:
            return np.asarray(super().cross_variance(x, z, sigmas_f, sigmas_h))
        dx = sigmas_f - x
        dz = sigmas_h - z
        return np.asarray((dx * self.Wc[:, None]).T @ dz)


class _MerwePoints(MerweScaledSigmaPoints):  # type: ignore[misc]
    """filterpy's Merwe points, generated with array operations instead of its row loop.

    Same points (x, x + U_k, x − U_k with U the scaled square root's rows) bit for bit; only
    for the default plain subtraction.
    """

    def sigma_points(self, x: np.ndarray, P: np.ndarray) -> np.ndarray:
        n = self.n
        xa = np.asarray(x, dtype=float)
        Pa = np.asarray(P, dtype=float)
        if xa.shape != (n,) or Pa.shape != (n, n) or self.subtract is not np.subtract:
            return np.asarray(super().sigma_points(x, P))
        lambda_ = self.alpha**2 * (n + self.kappa) - n
        U = self.sqrt((lambda_ + n) * Pa)
        sigmas = np.empty((2 * n + 1, n))
        sigmas[0] = xa
        sigmas[1 : n + 1] = xa + U
        sigmas[n + 1 :] = xa - U
        return sigmas


def _run(
    truth: Truth,
    setup: _Setup,
    name: str,
    predict: Any,
    update: Any,
    get: Any,
) -> Estimate:
    n = len(truth)
    xs = np.empty((n, 6))
    Ps = np.empty((n, 6, 6))
    nis = np.full(n, np.nan)
    used = np.zeros((n, 2), dtype=bool)
    t = truth.t
    start = time.perf_counter()
    for k in range(n):
        if k > 0:
            predict(float(t[k] - t[k - 1]))
        vis = np.asarray(truth.visible[k], dtype=bool) & np.isfinite(
            truth.measurements[k].reshape(2, 3)
        ).all(axis=1)
        idx = _channels(vis)
        if idx.size:
            nis[k] = update(truth.measurements[k][idx], idx)
            used[k] = vis
        xs[k], Ps[k] = get()
    wall = time.perf_counter() - start
    info = {
        "used": used,
        "nis": nis,
        "wall_time_s": wall,
        "seconds_per_step": wall / n,
    }
    return Estimate(name, t.copy(), xs, Ps, info)


_BACKENDS = ("filterpy", "rust")


def _check_backend(backend: str) -> None:
    if backend not in _BACKENDS:
        raise ValueError(f'backend must be "filterpy" or "rust", got {backend!r}')


def _native_run(
    truth: Truth, setup: _Setup, name: str, run: Any, setting: Any
) -> tuple[Estimate, int]:
    """Run a native filter (`src/filters.rs`) with the same setup as the filterpy one.

    Everything the filterpy path takes from `_setup` is passed as is: x0, P0, the constant Q
    or R when given, else the noise model's spec (for R at the prior ranges) and the process
    σ (for the held-disturbance Q), and the scenario's integrator tolerances; `setting` is the
    filter's own (the EKF's STM method, the UKF's Merwe (α, β, κ)). Returns the estimate and
    the number of sigma-point square-root fallbacks (UKF).
    """
    kind, params = setup.noise._spec()
    data = {
        "t": np.ascontiguousarray(truth.t, dtype=float),
        "measurements": np.ascontiguousarray(truth.measurements, dtype=float),
        "visible": np.ascontiguousarray(truth.visible, dtype=bool),
        "x0": np.ascontiguousarray(setup.x0, dtype=float),
        "P0": np.ascontiguousarray(setup.P0, dtype=float),
    }
    model = {
        "noise": (kind, [float(p) for p in params]),
        "process_sigma": setup.sigma,
        "Q": None if setup.Q is None else np.ascontiguousarray(setup.Q),
        "R": None if setup.R is None else np.ascontiguousarray(setup.R),
        "rtol": float(setup.scenario.rtol),
        "atol": float(setup.scenario.atol),
    }
    start = time.perf_counter()
    out = run(setup.system, data, model, setting)
    wall = time.perf_counter() - start
    n = len(truth)
    info = {
        "used": out["used"],
        "nis": out["nis"],
        "wall_time_s": wall,
        "seconds_per_step": wall / n,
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
) -> Estimate:
    """An extended Kalman filter (filterpy's `ExtendedKalmanFilter`) on a truth run.

    Prediction integrates x̂ in Rust (DOP853 at the scenario's tolerances) and sets filterpy's
    ``F = Φ(t_{k+1}, t_k)``; P = F P Fᵀ + Q. Φ comes from the fourth-order Magnus expansion on
    the integrated arc, Φ = exp(h/6 (A₀ + 4A_m + A₁) + h²/12 [A₁, A₀]) with the analytic
    Jacobian A (``stm="magnus"``, `src/dynamics.rs` ``magnus_stm``: at most 1.0e-12 from the
    variational equations at 10-s intervals along the NRHO, perilune included, and a quarter
    of their cost; arcs too long for it fall back to them), or from the 42-state variational
    equations (``stm="variational"``).
    The update is filterpy's, in Joseph form, with the analytic H (`measurement_jacobian`) and
    only the visible bodies' channels; P is symmetrized after each step. Q, R and P0 are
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

    Returns
    -------
    Estimate
        Row k is the state after the update with sample k (the prediction alone when both bodies
        are hidden). ``info`` holds ``nis`` (normalized innovation squared per sample, NaN when
        skipped), ``used`` (n, 2) and the wall time per step.
    """
    _check_backend(backend)
    if stm not in ("magnus", "variational"):
        raise ValueError(f"stm must be 'magnus' or 'variational', got {stm!r}")
    s = _setup(truth, scenario, x0, P0, Q, R)
    if backend == "rust":
        return _native_run(truth, s, name, _core._ekf_run, stm)[0]
    f = _StmEKF(s, stm)
    f.x = s.x0.copy()
    f.P = s.P0.copy()

    def predict(dt: float) -> None:
        f.dt = dt
        f.predict()
        f.P = _sym(f.P)

    def update(z: np.ndarray, idx: np.ndarray) -> float:
        Rk = _R_at(s, f.x)[np.ix_(idx, idx)]
        H = measurement_jacobian(s.system, f.x)[idx]
        hx = measurement(s.system, f.x)[idx]
        f.update(z, lambda _x: H, lambda _x: hx, R=Rk)
        f.P = _sym(f.P)
        return float(f.y @ f.SI @ f.y)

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

    Returns
    -------
    Estimate
        As `ekf`.
    """
    s = _setup(truth, scenario, x0, P0, Q, R)
    for nm, v in (("alpha", alpha), ("beta", beta), ("kappa", kappa)):
        if not math.isfinite(v):
            raise ValueError(f"{nm} must be finite, got {v!r}")
    if alpha <= 0 or alpha**2 * (6 + kappa) <= 0:
        raise ValueError("alpha must be > 0 and n + lambda = alpha^2 (n + kappa) must be > 0")
    _check_backend(backend)
    if backend == "rust":
        est, fallbacks = _native_run(
            truth, s, name, _core._ukf_run, (float(alpha), float(beta), float(kappa))
        )
        est.info["sqrt_fallbacks"] = fallbacks
        return est
    sqrt = _PsdSqrt()
    points = _MerwePoints(6, alpha=alpha, beta=beta, kappa=kappa, sqrt_method=sqrt)
    f = _BatchUKF(s, points)
    f.x = s.x0.copy()
    f.P = s.P0.copy()
    # filterpy's predict draws sigma points from (x, P) itself; the first update at t0 needs
    # them too, so draw them from the initial condition.
    f.sigmas_f = points.sigma_points(f.x, f.P)

    def predict(dt: float) -> None:
        f.Q = _Q_at(s, f.x, dt)
        f.predict(dt=dt)
        f.P = _sym(f.P)

    def update(z: np.ndarray, idx: np.ndarray) -> float:
        Rk = _R_at(s, f.x)[np.ix_(idx, idx)]
        f.update(z, R=Rk, hx=lambda x: _core._measurement(s.system, x.reshape(1, 6))[0, idx])
        f.P = _sym(f.P)
        return float(f.y @ f.SI @ f.y)

    def get() -> tuple[np.ndarray, np.ndarray]:
        return f.x, f.P

    est = _run(truth, s, name, predict, update, get)
    est.info["sqrt_fallbacks"] = sqrt.fallbacks
    est.info["backend"] = "filterpy"
    return est
