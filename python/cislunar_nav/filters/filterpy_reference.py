"""The filterpy 2.x references: its EKF and UKF with the prediction computed in Rust."""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
from filterpy.kalman import (  # type: ignore[import-untyped]
    ExtendedKalmanFilter,
    MerweScaledSigmaPoints,
    UnscentedKalmanFilter,
)
from scipy.linalg import LinAlgWarning

from .. import _core
from .._core import InputError
from ..integration import propagate, propagate_batch
from ..sensing import measurement
from ..simulation import Truth
from .estimate import Estimate
from .filter_model import _channels, _filter_arrays, _Q_at, _Setup, nonfinite_measurements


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


def check_filterpy_input(
    truth: Truth, setup: _Setup, sigma_points: tuple[float, float, float] | None = None
) -> None:
    """The native filters' checks (`_core._filter_check`: shapes, finite and strictly
    increasing times, x0 in the CR3BP's domain, P0, Q, R, the UKF's sigma-point parameters), so
    that both backends refuse the same input with the same message.

    Parameters
    ----------
    truth : Truth
    setup : _Setup
    sigma_points : (alpha, beta, kappa), optional
        The UKF's Merwe parameters.

    Returns
    -------
    None
    """
    _core._filter_check(setup.system, *_filter_arrays(truth, setup), sigma_points)


def _run(
    truth: Truth,
    setup: _Setup,
    name: str,
    predict: Any,
    update: Any,
    get: Any,
) -> Estimate:
    """Run a filterpy reference over a truth whose input passed `check_filterpy_input`.

    A non-finite measurement on a visible body is a missing one (`nonfinite_measurements`).
    `update` returns (NIS, S): S gets the native filters' check (`_core._innovation_check`,
    not positive definite to working precision: an InputError naming the sample, where scipy's
    inv would only warn); numpy's LinAlgError is an InputError naming the sample too."""
    nonfinite = nonfinite_measurements(truth)
    measured = np.asarray(truth.visible, dtype=bool) & ~nonfinite
    n = len(truth)
    xs = np.empty((n, 6))
    Ps = np.empty((n, 6, 6))
    nis = np.full(n, np.nan)
    used = np.zeros((n, 2), dtype=bool)
    t = truth.t
    start = time.perf_counter()
    # scipy's inv warns on an ill-conditioned S; the core's check below refuses it. One
    # filter context for the whole run: entering it per sample cost a fifth of a step.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinAlgWarning)
        for k in range(n):
            try:
                if k > 0:
                    predict(float(t[k] - t[k - 1]))
                idx = _channels(measured[k])
                if idx.size:
                    nis[k], S = update(truth.measurements[k][idx], idx)
                    _core._innovation_check(np.ascontiguousarray(S, dtype=float))
                    used[k] = measured[k]
            except InputError as e:
                raise InputError(f"sample {k} (t = {float(t[k])!r}): {e}") from None
            except np.linalg.LinAlgError as e:
                raise InputError(
                    f"sample {k} (t = {float(t[k])!r}): a matrix of the filter is singular to "
                    f"working precision ({e}); R is too small against H P Hᵀ, or P0 or Q too large"
                ) from None
            xs[k], Ps[k] = get()
    wall = time.perf_counter() - start
    info = {
        "used": used,
        "nis": nis,
        "wall_time_s": wall,
        "seconds_per_step": wall / n,
        "nonfinite": nonfinite,
    }
    return Estimate(name, t.copy(), xs, Ps, info)
