"""A certified bound on the Kalman filter's covariance along the orbit (Riccati comparison).

The certified observers of `guaranteed_cost`, `periodic_h2` and `finite_horizon_h2` fix the
gain offline and certify it; none comes within 3 times the EKF's RMS, because the EKF's gain
comes from its own covariance, which carries the run's information history (measured in
docs/estimation.md). This module certifies the filter that navigates well instead: it bounds
the Kalman–Bucy covariance P(t) of the bearing-only problem by a matrix P̄(t) computed offline,
for every geometry the orbit visits, so that the EKF's covariance, and through it its mean
square error, has an a-priori bound.

**The certificate** (the Riccati comparison theorem; e.g. Bitmead, Gevers & Wertz 1985). The
Kalman–Bucy covariance obeys Ṗ = A P + P Aᵀ − P M P + Q_c with A(t) the CR3BP Jacobian,
M(t) = Hᵀ R⁻¹ H / Δt the bearings' information rate (H the LOS Jacobian of
`filters.filter_model.measurement_jacobian`, R = blkdiag(W₁² I₃, W₂² I₃) of the scenario's
noise model, per sample of length Δt) and Q_c = σ² Δt B Bᵀ the held disturbance as white
noise (its per-interval covariance dominates the held one's, [Δt³/3, Δt²/2; ·, Δt] against
[Δt⁴/4, Δt³/2; ·, Δt²] per σ², so Q_c is the conservative side). If Y = P̄⁻¹ satisfies

    [Ẏ + Y A + Aᵀ Y − M,  Y G;  Gᵀ Y,  −I] ≼ 0,   G Gᵀ = Q_c,            (1)

(Schur complement of Ẏ + Y A + Aᵀ Y − M + Y Q_c Y ≼ 0, which is −Y (dP̄/dt − Ric(P̄)) Y ≼ 0)
at every (A, M) the run can see at time t, and P(0) ≼ P̄(0), then P(t) ≼ P̄(t) for all t: the
Riccati right-hand side is monotone in P, so P̄ − P cannot lose definiteness. (1) is linear in
Y and in (A, M), so no gain variable appears and the LMI is exact, not a relaxation.

**The design.** Y is linear in time between nodes: those of
`finite_horizon_h2.horizon_nodes` (uniform in the orbit's phase, dense near each perilune, the
first segment halved `early` times), each segment longer than `max_segment` split evenly (near
apolune the phase-uniform segments last 0.6 TU, over which a linear Y cannot follow the flow's
unstable rate of ~3 per TU). Ẏ is constant on a segment. On each segment (1) is imposed at
both of its ends for each (A, M) of the reference orbit (the scenario's truth without process
noise) sampled at `points` times over the segment widened by `phase_margin_s` on each side
(`lmi_points`): (1) then holds at every time of the segment for every (A, M) in the convex
hull of those samples (λ_max of (1) is convex in (A, M) and in the time along the segment).
The reference's own geometry between two samples is not in that hull exactly; `verify`
checks it on a grid three times finer. The objective is the time mean of tr Z over the
horizon (trapezoid at the nodes) with [Z_k, E; Eᵀ, Y_k] ≽ 0, E the position rows. Since
Y(t)⁻¹ is convex along a linear Y, this mean is above that of tr P̄_pos(t). The reported
`bound` is the time mean of tr P̄_pos computed from P̄ = κ Y⁻¹ itself (κ = 1 where Y meets
(1) at every synthesis point, `KalmanBound.kappa_at`), and `bound_km` its square root.
P(0) = P0 enters as Y(0) ≼ P0⁻¹.

**Numerics.** The state is scaled by √diag of the covariance at the start, and Z is in km².
(1) is imposed after the congruence blkdiag(S, I), with S² the reference EKF's covariance on
the segment (run with the scenario's Q). The LMIs are then of order one from apolune to
perilune, where P̄ is 1e-4 of P0 in position. The horizon is solved in pieces cut at the
reference's apolunes (``cuts``), each piece starting from the previous one's last Y, held
as a constant. The comparison theorem chains, and the stitched Y is one continuous piecewise
linear function. Solved whole, 2 TU ended with a Y violating (1) and 3 TU "infeasible"
(cvxpy + Clarabel).

**Solvers.** The LMIs are stated once, scaled (`_scaled_lmis`), and solved by the core's LMI
layer (src/kalman_bound.rs, Clarabel in Rust, the default) or from cvxpy (Clarabel or SCS,
``solver=``) on the same data: the tests check that the three optima agree.

**What it covers, what it does not.**

- It covers the Kalman–Bucy covariance of the linearized bearing-only model along any path
  whose (A, M) at each time lies in the hull of the reference's samples. That is the
  reference orbit with its timing shifted by up to `phase_margin_s`, with both bodies seen
  at every sample. It is checked, not assumed. `verify` re-checks (1) on the finer grid.
  `check_run` checks a run's EKF covariance against P̄ at every sample, and `lmi_along`
  evaluates (1) at the run's own geometry.
- Runs with process noise drift from the reference (80–240 km over 3 TU). On the paper
  scenario (3 TU, 20 runs, `benchmarks.kalman_bound`), (1) evaluated along the EKF's
  estimates is positive at 0.02–0.4 % of the samples of 14 runs (on seed 1 right after the
  second perilune, 80 km off the reference). So those runs leave the certified tube there,
  yet their covariance stays under P̄ at every sample. Wider tubes (1 000 s of timing, or
  ±100 km along the Moon's radial) did not solve.
- Where the solver's Y falls short of (1) at a synthesis point ("almost solved"), the
  certificate carries it: P̄ = κ Y⁻¹ with κ grown at the shortfall's rate from there on
  (`KalmanBound.kappa_at`; today's 3-TU bound: κ = 1.035 from one point after the first
  perilune). A run outside the tube gets its own κ along its geometry
  (`KalmanBound.inflation_along`; at most 1.09 over the 20 runs).
- The discrete EKF differs from Kalman–Bucy to first order in ‖A‖Δt (3.5e-3 at perilune over
  10 s). The EKF's P is its error covariance to first order in the error (its NEES is 0.99
  inside the 95 % band on the paper scenario). Neither is part of the certificate.
- Model errors outside Q and R (the Sun's gravity, a bias) are not covered: the bound is of
  the filter on the model it assumes, as the H2 designs' are.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ._core import Cr3bp, InputError, SynthesisError
from .arc_scheduled import orbit_phase
from .filters.filter_model import measurement_jacobian
from .finite_horizon_h2 import horizon_and_sigma0, horizon_nodes
from .guaranteed_cost import DU_KM

__all__ = ["KalmanBound", "certify_kalman", "lmi_points", "solve_bound"]

_B = np.vstack([np.zeros((3, 3)), np.eye(3)])

#: The margin of every LMI (1), of order one after the balancing: Clarabel ends these
#: problems "optimal_inaccurate", meeting them to ~1e-6 over 3 TU (a margin of 1e-6 left a
#: Y violating (1) by 1e-4 at two perilune points), so 1e-5 leaves a strict sign wherever the
#: solver converges; where it falls short, `KalmanBound.kappa_at` carries the shortfall.
_MARGIN = 1e-5
#: The largest inflation κ of the solved Y⁻¹ that `verify` passes (`KalmanBound.kappa_at`):
#: a solver that fell short by more has not returned the design its objective minimized.
_KAPPA_LIMIT = 1.05
#: The margin of the objective's [Z, E; Eᵀ, Y] ≽ 0 (it only shapes the objective).
_Z_MARGIN = 1e-6

#: Where (1) is imposed or checked: (segment j, u ∈ [0, 1] along it, A, M).
Point = tuple[int, float, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class KalmanBound:
    """P̄(t) = κ(t) Y(t)⁻¹ with Y linear between `nodes` (module notes), original units; κ = 1
    wherever the solved Y meets (1) at the synthesis points (`kappa_at`).

    Attributes
    ----------
    nodes : ndarray (K + 1,)
        Times (TU) from 0 to the horizon.
    Y : ndarray (K + 1, 6, 6)
        Y at the nodes (the inverse bound, DU⁻² / (DU/TU)⁻² blocks).
    Z : ndarray (K + 1, 3, 3)
        The objective's auxiliary Z_k ≽ E Y_k⁻¹ Eᵀ (DU², to the solver's tolerance).
    bound : float
        Time mean of tr P̄_pos over the horizon (DU², from P̄ = κ Y⁻¹): the certified bound
        on the time mean of the filter's position variance tr P_pos.
    scale : ndarray (6,)
        The state scaling of the first piece's LMIs (√diag P0; a later piece is scaled by
        the covariance it starts from).
    points : list of (j, u, A, M)
        Where the synthesis imposed (1) (`lmi_points`), original units.
    q_c : ndarray (6, 6)
        Q_c = σ² Δt B Bᵀ.
    sigma0 : ndarray (6, 6)
        The initial covariance bounded (P̄(0) ≽ sigma0).
    status : str
        The solver's status per piece (the core's Clarabel: "Solved" or "AlmostSolved"; or
        cvxpy's).
    solve_time : float
        Wall time of the whole call (s).
    lmi_time : float
        Of which posing and solving the LMIs (s, summed over the pieces): the core's call, or
        cvxpy's problem build and solve; the same scaled data for both (`solve_bound`).
    """

    nodes: np.ndarray
    Y: np.ndarray
    Z: np.ndarray
    bound: float
    scale: np.ndarray
    points: list[Point]
    q_c: np.ndarray
    sigma0: np.ndarray
    status: str
    solve_time: float
    lmi_time: float
    #: Per segment, the rate λ_j the certificate needs (1/TU, `segment_rates`; ≤ 0 where the
    #: solved Y meets (1) at every synthesis point of the segment). Derived, not passed.
    rates: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)
    #: log c at the nodes (`kappa_at`). Derived, not passed.
    _log_c: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            rates = self.segment_rates()
            start = self._excess(self.nodes[:1], self.sigma0[None])[0]
        except np.linalg.LinAlgError as err:
            raise SynthesisError(f"the bound's Y is not positive definite ({err})") from err
        object.__setattr__(self, "rates", rates)
        # P̄(0) ≽ P0 is Y(0) ≼ P0⁻¹, i.e. λ_max(P0^½ Y(0) P0^½) ≤ 1; beyond it κ(0) is its excess.
        grown = np.cumsum(np.maximum(rates, 0.0) * np.diff(self.nodes))
        log_c = min(0.0, -math.log(start)) - np.concatenate([[0.0], grown])
        object.__setattr__(self, "_log_c", log_c)

    @property
    def horizon(self) -> float:
        """The last node (TU)."""
        return float(self.nodes[-1])

    @property
    def bound_km(self) -> float:
        """√`bound` in km: the certified RMS of √tr P_pos over the horizon."""
        return math.sqrt(self.bound) * DU_KM

    def Y_at(self, t: np.ndarray) -> np.ndarray:
        """Y(t), linear between the nodes.

        Parameters
        ----------
        t : array_like (N,)
            Times (TU) inside the certified horizon.

        Returns
        -------
        ndarray (N, 6, 6)

        Raises
        ------
        InputError
            A time outside the horizon.
        """
        _, j, s = self._locate(t)
        return (1 - s)[:, None, None] * self.Y[j] + s[:, None, None] * self.Y[j + 1]

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The times as an array, each one's segment j and position u ∈ [0, 1] in it;
        `InputError` for a time outside the horizon."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        # 1e-9 TU: a run's last sample time equals the horizon up to rounding.
        t0 = float(self.nodes[0])
        if tt.size and (tt.min() < t0 - 1e-9 or tt.max() > self.horizon + 1e-9):
            raise InputError(
                f"t must lie in the certified horizon [{t0}, {self.horizon}], got "
                f"[{tt.min()}, {tt.max()}]"
            )
        j = np.clip(np.searchsorted(self.nodes, tt, side="right") - 1, 0, self.nodes.size - 2)
        u = np.clip((tt - self.nodes[j]) / (self.nodes[j + 1] - self.nodes[j]), 0.0, 1.0)
        return tt, j, u

    def kappa_at(self, t: np.ndarray) -> np.ndarray:
        """κ(t) = 1/c(t) ≥ 1, the inflation of Y(t)⁻¹ that the certificate carries where the
        solved Y falls short of (1) (`segment_rates`; 1 wherever it does not).

        The argument of `inflation_along`, over the whole tube: on segment j, (1)'s Schur
        complement Ẏ − F(Y) ≼ λ_j Y holds at every synthesis point, i.e. at each sampled
        (A, M) at both ends. Ẏ − F(Y(u)) − λ_j Y(u) is affine in (A, M) and matrix-convex in
        the position u along the segment (Y(u) Q_c Y(u) with Y affine in u), so it then holds
        at every time of the segment for every (A, M) in the samples' hull. With
        ċ = −max(λ_j, 0) c from c(0) = min(1, 1/λ_max(P0^½ Y(0) P0^½)), c Y satisfies the
        comparison, and P(t) ≼ κ(t) Y(t)⁻¹ = `P_at`(t). κ never falls back here (a run's
        `inflation_along` lets it, sample by sample), so `verify`'s finer grid checks one
        rate per segment.

        Parameters
        ----------
        t : array_like (N,)
            Times (TU) inside the certified horizon.

        Returns
        -------
        ndarray (N,)
        """
        tt, j, _ = self._locate(t)
        elapsed = tt - self.nodes[j]
        # +∞ (a segment without points) from its first instant on, not ∞ · 0 at its node.
        grown = np.where(elapsed > 0, np.maximum(self.rates[j], 0.0) * elapsed, 0.0)
        return np.exp(grown - self._log_c[j])

    def segment_rates(self) -> np.ndarray:
        """Per segment j, λ_j = max over its synthesis points (`points`) of
        λ_max(C⁻¹ (Ẏ + Y A + Aᵀ Y − M + Y Q_c Y) C⁻ᵀ), Y = C Cᵀ at the point: the smallest λ
        with Ẏ − F(Y) ≼ λ Y there (F the information's rate, `inflation_along`). ≤ 0 where
        the solved Y meets (1) at all of them; +∞ for a segment without points (nothing is
        certified there). The hull argument of `kappa_at` needs each sample at both ends of
        its segment (u = 0 and 1), as `lmi_points` gives them by default (``ends_only``).

        Returns
        -------
        ndarray (K,)
        """
        rates = np.full(self.nodes.size - 1, np.inf)
        if not self.points:
            return rates
        seg, lam = self._point_rates(self.points)
        rates[:] = -np.inf
        np.maximum.at(rates, seg, lam)
        covered = np.zeros(rates.size, dtype=bool)
        covered[seg] = True
        rates[~covered] = np.inf
        return rates

    def _point_rates(self, points: list[Point]) -> tuple[np.ndarray, np.ndarray]:
        """Each point's segment and `_rates` at it."""
        seg = np.array([p[0] for p in points], dtype=int)
        u = np.array([p[1] for p in points], dtype=float)
        lam = self._rates(
            seg, u, np.array([p[2] for p in points]), np.array([p[3] for p in points])
        )
        return seg, lam

    def _rates(self, seg: np.ndarray, u: np.ndarray, a: np.ndarray, m: np.ndarray) -> np.ndarray:
        """λ_max(C⁻¹ (Ẏ + Y A + Aᵀ Y − M + Y Q_c Y) C⁻ᵀ) per (segment, u, A, M), Y = C Cᵀ."""
        h = self.nodes[seg + 1] - self.nodes[seg]
        y = (1 - u)[:, None, None] * self.Y[seg] + u[:, None, None] * self.Y[seg + 1]
        yd = (self.Y[seg + 1] - self.Y[seg]) / h[:, None, None]
        ya = y @ a
        r = yd + ya + np.swapaxes(ya, 1, 2) - m + y @ self.q_c @ y
        ci = np.linalg.inv(np.linalg.cholesky(0.5 * (y + np.swapaxes(y, 1, 2))))
        s = ci @ r @ np.swapaxes(ci, 1, 2)
        return np.linalg.eigvalsh(0.5 * (s + np.swapaxes(s, 1, 2)))[:, -1]

    def P_at(self, t: np.ndarray) -> np.ndarray:
        """The certified P̄(t) = κ(t) Y(t)⁻¹ (`kappa_at`; κ = 1 wherever the solved Y meets
        (1), so P̄ = Y⁻¹).

        Parameters
        ----------
        t : array_like (N,)
            Times (TU) inside the certified horizon.

        Returns
        -------
        ndarray (N, 6, 6)
        """
        return self.kappa_at(t)[:, None, None] * np.linalg.inv(self.Y_at(t))

    def position_bound_km(self, t: np.ndarray) -> np.ndarray:
        """√tr P̄_pos(t) in km.

        Parameters
        ----------
        t : array_like (N,)
            Times (TU) inside the certified horizon.

        Returns
        -------
        ndarray (N,)
        """
        p = self.P_at(t)
        return np.sqrt(np.trace(p[:, :3, :3], axis1=1, axis2=2)) * DU_KM

    def lmi_max_eig(self, points: list[Point]) -> float:
        """Largest eigenvalue of (1) over `points` (segment j, position u ∈ [0, 1] in it, A,
        M), relative to Y⁻¹ there: (1) after the congruence blkdiag(C⁻¹, I) with Y = C Cᵀ, i.e.
        [C⁻¹(Ẏ + Y A + Aᵀ Y − M)C⁻ᵀ, Cᵀ G; Gᵀ C, −I], which has the sign of (1) and is of
        order one at every time whatever the size of P̄ (a value of −1e-3 is a margin of 1e-3
        of P̄'s own rate).

        Parameters
        ----------
        points : list of (int, float, ndarray (6, 6), ndarray (6, 6))
            (segment, u, A, M), as `lmi_points` gives them.

        Returns
        -------
        float
            ≤ 0 where (1) holds at every point.
        """
        g = _B * math.sqrt(self.q_c[3, 3])  # Q_c = G Gᵀ, G = σ√Δt B
        worst = -np.inf
        for j, u, A, M in points:
            h = self.nodes[j + 1] - self.nodes[j]
            yu = (1 - u) * self.Y[j] + u * self.Y[j + 1]
            yd = (self.Y[j + 1] - self.Y[j]) / h
            c = np.linalg.cholesky(0.5 * (yu + yu.T))
            ci = np.linalg.inv(c)
            top = ci @ (yd + yu @ A + A.T @ yu - M) @ ci.T
            off = c.T @ g
            blk = np.block([[top, off], [off.T, -np.eye(3)]])
            worst = max(worst, float(np.linalg.eigvalsh(0.5 * (blk + blk.T)).max()))
        return worst

    def lmi_along(self, system: Cr3bp, scenario: Any, t: np.ndarray, states: np.ndarray) -> float:
        """`lmi_max_eig` at a run's own geometry: (A, M) at `states` (N, 6) at times `t`, for
        instance an EKF's estimates. ≤ 0 means the comparison holds at those samples for the
        run as it ran, not only inside the reference's hull.

        Parameters
        ----------
        system : Cr3bp
        scenario : simulation.Scenario
            Its noise model and Δt give M.
        t : ndarray (N,)
            Times (TU) inside the certified horizon.
        states : ndarray (N, 6)
            The run's states at `t` (estimates or truth).

        Returns
        -------
        float
            The largest eigenvalue over the samples (`lmi_max_eig`).
        """
        _, j, u = self._locate(t)
        pts = [
            (
                int(jj),
                float(uu),
                np.asarray(system.jacobian(x)),
                _information_rate(system, scenario, x, float(scenario.dt)),
            )
            for jj, uu, x in zip(j, u, np.asarray(states, dtype=float), strict=True)
        ]
        return self.lmi_max_eig(pts)

    def riccati_rate_along(
        self, system: Cr3bp, scenario: Any, t: np.ndarray, states: np.ndarray
    ) -> np.ndarray:
        """λ(t_k) = λ_max(C⁻¹ (Ẏ + Y A + Aᵀ Y − M + Y Q_c Y) C⁻ᵀ) with Y = C Cᵀ, at a run's
        own geometry ((A, M) at `states`): the Schur complement of (1) relative to Y⁻¹, in
        1/TU.
        It has the sign of `lmi_along` (≤ 0 where (1) holds), and where it is positive it is
        the rate at which Y outruns the information the run's geometry gives
        (`inflation_along`).

        Parameters
        ----------
        system : Cr3bp
        scenario : simulation.Scenario
            Its noise model and Δt give M.
        t : ndarray (N,)
            Times (TU) inside the certified horizon.
        states : ndarray (N, 6)
            The run's states at `t` (an EKF's estimates: the geometry its P is computed at).

        Returns
        -------
        ndarray (N,)
        """
        tt, j, u = self._locate(t)
        xs = np.asarray(states, dtype=float).reshape(-1, 6)
        if xs.shape[0] != tt.size:
            raise InputError(f"states must have one row per time ({tt.size}), got {xs.shape}")
        dt = float(scenario.dt)
        a = np.array([np.asarray(system.jacobian(x)) for x in xs])
        m = np.array([_information_rate(system, scenario, x, dt) for x in xs])
        return self._rates(j, u, a, m)

    def inflation_along(
        self,
        system: Cr3bp,
        scenario: Any,
        t: np.ndarray,
        states: np.ndarray,
        p0: np.ndarray | None = None,
    ) -> np.ndarray:
        """κ(t_k) ≥ 1 such that the Kalman–Bucy covariance along the run's own geometry obeys
        P(t) ≼ κ(t) P̄(t), wherever the run goes: the certificate carried outside the tube.

        With λ(t) from `riccati_rate_along` and Ỹ = c Y, 0 < c ≤ 1:
        dỸ/dt − F(Ỹ) = c (Ẏ − F(Y)) − (1 − c) M − c (1 − c) Y Q_c Y + ċ Y ≼ (λ c + ċ) Y,
        where Ψ̇ = F(Ψ) = M − Ψ A − Aᵀ Ψ − Ψ Q_c Ψ is the information Ψ = P⁻¹ (M ≽ 0 and
        Y Q_c Y ≽ 0 drop out with the right sign because c ≤ 1). So c with ċ = −λ c, held at 1
        where λ ≤ 0 would raise it above, keeps Ỹ ≼ Ψ by the same comparison theorem as (1),
        and κ = 1/c. It starts at κ(0) = max(1, λ_max(P0^½ Y(0) P0^½)), grows only
        while the run is outside the tube, and shrinks back at the rate of (1)'s slack once the
        run is inside again. Between samples λ is taken as the larger of its two ends (the
        geometry is sampled at the run's own samples, not covered between them, as
        `lmi_along`'s).

        Parameters
        ----------
        system : Cr3bp
        scenario : simulation.Scenario
        t : ndarray (N,)
            Increasing times (TU) inside the certified horizon, t[0] the start of the run.
        states : ndarray (N, 6)
            The run's states at `t` (an EKF's estimates).
        p0 : ndarray (6, 6), optional
            The run's initial covariance; the bound's `sigma0` (which P̄(0) dominates) by
            default.

        Returns
        -------
        ndarray (N,)
            κ at each sample: `check_run(t, P, inflation=κ)` ≤ 1 is the run's certificate.
            It multiplies the solved Y⁻¹ and replaces the tube's `kappa_at` (λ along the
            run already sees where Y falls short).
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if tt.size > 1 and not np.all(np.diff(tt) > 0):
            raise InputError("t must be increasing")
        lam = self.riccati_rate_along(system, scenario, tt, states)
        start = self._excess(tt[:1], (self.sigma0 if p0 is None else p0)[None])[0]
        log_c = np.empty(tt.size)
        log_c[0] = -math.log(max(1.0, start))
        grow = np.maximum(lam[:-1], lam[1:]) * np.diff(tt)
        for k, g in enumerate(grow):
            log_c[k + 1] = min(0.0, log_c[k] - g)
        return np.exp(-log_c)

    def check_run(self, t: np.ndarray, P: np.ndarray, inflation: np.ndarray | None = None) -> float:
        """max over samples of λ_max(Y^{½} P_k Y^{½}) / κ_k: ≤ 1 when every P_k lies under
        κ_k Y(t_k)⁻¹.

        Parameters
        ----------
        t : ndarray (N,)
            Times (TU) inside the certified horizon.
        P : ndarray (N, 6, 6)
            A run's covariances at `t` (an EKF's ``Estimate.P``).
        inflation : ndarray (N,), optional
            κ_k of `inflation_along` (the certificate carried along the run's own geometry);
            by default the tube's `kappa_at` (P̄ = `P_at`).

        Returns
        -------
        float
            ≤ 1 when every P_k lies under its certified bound.
        """
        kappa = self.kappa_at(t) if inflation is None else np.asarray(inflation, dtype=float)
        return float((self._excess(t, P) / kappa).max())

    def _excess(self, t: np.ndarray, P: np.ndarray) -> np.ndarray:
        """λ_max(Y(t_k)^{½} P_k Y(t_k)^{½}) per sample."""
        y = self.Y_at(t)
        c = np.linalg.cholesky(y)  # Y = C Cᵀ: Cᵀ P C has the eigenvalues of Y^½ P Y^½
        s = np.einsum("kji,kjl,klm->kim", c, np.asarray(P, dtype=float), c)
        return np.linalg.eigvalsh(0.5 * (s + np.swapaxes(s, 1, 2)))[:, -1]

    def against_runs(self, scenario: Any, runs: int = 20, stride: int = 25) -> pd.DataFrame:
        """The bound against the EKF as it runs: runs 0 … `runs` − 1 of `scenario` (its
        process noise and initial error), each with the native EKF from the scenario's x̂(0)
        and P0.

        Parameters
        ----------
        scenario : simulation.Scenario
            The scenario the bound was certified for (its horizon at most the bound's).
        runs : int
            Monte Carlo runs.
        stride : int
            Every `stride`-th sample is checked against the tube.

        Returns
        -------
        DataFrame
            One row per run: ``rms_km`` (the EKF's RMS position error), ``trace_km``
            (√ time mean of its tr P_pos, what `bound_km` bounds), ``check_run`` (≤ 1 when its
            P lies under P̄ at every sample) and ``outside_tube`` (the share of the checked
            samples where (1)'s rate at the EKF's own estimate, `riccati_rate_along`, exceeds
            the one the tube's κ carries on that segment, max(λ_j, 0): there the run has left
            the geometry the certificate covers; where κ = 1, where (1) is positive, as
            `lmi_along` says), and ``inflation``, the largest
            κ of `inflation_along` over the run's samples at the EKF's own estimates: its
            covariance is certified under κ Y⁻¹ wherever the run went (1 for a run that stayed
            in the tube).
        """
        from .filters import kalman
        from .simulation import simulate

        if not (isinstance(stride, int | np.integer) and stride >= 1):
            raise InputError(f"stride must be an integer >= 1, got {stride!r}")
        system = Cr3bp(scenario.mu)
        rows = []
        for run in range(int(runs)):
            truth = simulate(scenario, run=run)
            est = kalman.ekf(truth, backend="rust")
            e = (est.x[:, :3] - truth.states[:, :3]) * DU_KM
            k = np.arange(0, truth.t.size, int(stride))
            rate = self.riccati_rate_along(system, scenario, truth.t[k], est.x[k])
            outside = rate > np.maximum(self.rates[self._locate(truth.t[k])[1]], 0.0)
            trace = np.trace(est.P[:, :3, :3], axis1=1, axis2=2).mean()
            kappa = self.inflation_along(system, scenario, truth.t, est.x, est.P[0])
            rows.append(
                {
                    "run": run,
                    "rms_km": float(np.sqrt((e**2).sum(axis=1).mean())),
                    "trace_km": float(np.sqrt(trace) * DU_KM),
                    "check_run": self.check_run(truth.t, est.P),
                    "outside_tube": float(np.mean(outside)),
                    "inflation": float(kappa.max()),
                }
            )
        return pd.DataFrame(rows)

    def verify(self, fine: list[Point], *, scenario: Any = None, runs: int = 20) -> pd.DataFrame:
        """The LMIs re-checked in NumPy: (1) at the synthesis' points, through the inflation
        κ they require (`kappa_at`: at most `_KAPPA_LIMIT`), and at `fine` (for instance
        ``lmi_points(..., ends_only=False)`` on a finer grid: the geometry at its own time
        inside the segment, which the solver never saw and which the hull of the synthesis'
        samples need not contain exactly: its rate must not exceed the one its segment's κ
        carries, i.e. (1) must hold there where κ is 1), and P̄(0) ≽ P0. (The node LMIs
        [Z_k, E; Eᵀ, Y_k] ≽ 0 only shape the objective: `bound` is computed from P̄ itself.)
        With `scenario`, the EKF on `runs` simulated runs
        (`against_runs`): the largest `check_run` (≤ 1) and the pooled RMS over the bound (≤ 1;
        the bound is of the covariance, the error follows through the EKF's consistency).

        Parameters
        ----------
        fine : list of (int, float, ndarray (6, 6), ndarray (6, 6))
            A check grid (segment, u, A, M).
        scenario : simulation.Scenario, optional
            The scenario to simulate (none by default).
        runs : int
            Monte Carlo runs with `scenario`.

        Returns
        -------
        DataFrame
            check, value, limit, ok. The synthesis points pass through κ (`kappa_at`, at
            most `_KAPPA_LIMIT`); the finer grid's rates are `riccati_rate_along`'s, relative
            to Y⁻¹, each against its segment's.
        """
        if not fine:
            raise InputError("fine must hold at least one point (segment, u, A, M)")
        seg, rate = self._point_rates(fine)
        above = rate - np.maximum(self.rates[seg], 0.0)
        rows = [
            (
                "synthesis points: κ their rates require (P̄ = κ Y⁻¹, 1 where Y meets (1))",
                float(np.exp(-self._log_c[-1])),
                _KAPPA_LIMIT,
            ),
            (
                "(1) on the finer grid: max rate above its segment's κ rate (1/TU)",
                float(above.max()),
                0.0,
            ),
        ]
        top = float(self._excess(self.nodes[:1], self.sigma0[None])[0])
        rows.append(("initial condition: max eig of P0^1/2 Y(0) P0^1/2", top, 1.0))
        if scenario is not None:
            sim = self.against_runs(scenario, runs)
            pooled = float(np.sqrt(np.mean(sim["rms_km"] ** 2)))
            rows.append(
                (f"simulated EKF: max check_run ({int(runs)} runs)", sim["check_run"].max(), 1.0)
            )
            rows.append(
                (
                    f"simulated EKF: pooled RMS / bound ({int(runs)} runs)",
                    pooled / self.bound_km,
                    1.0,
                )
            )
        out = pd.DataFrame(rows, columns=["check", "value", "limit"])
        out["ok"] = out["value"] <= out["limit"]
        return out


def _information_rate(system: Cr3bp, scenario: Any, x: np.ndarray, dt: float) -> np.ndarray:
    """M = Hᵀ R⁻¹ H / Δt at state x (both bodies seen)."""
    mu = system.mu
    rng = np.array([np.linalg.norm(x[:3] - np.array([p, 0.0, 0.0])) for p in (-mu, 1.0 - mu)])
    w = np.asarray(scenario.noise_model.weights(rng), dtype=float)
    H = measurement_jacobian(system, x)
    return H.T @ (H / np.repeat(w**2, 3)[:, None]) / dt


def lmi_points(
    scenario: Any,
    reference: Any,
    nodes: np.ndarray,
    points: int,
    phase_margin: float,
    ends_only: bool = True,
) -> list[Point]:
    """Where (1) is imposed: per segment j, the reference's (A, M) at `points` times evenly
    spread over the segment widened by `phase_margin` (TU) on each side, each at both ends of
    the segment (u = 0 and 1) when `ends_only`, else at its own time (a check grid).

    At both ends, (1) then holds at every time of the segment for every (A, M) in the convex
    hull of the segment's samples: λ_max of (1) is convex in (A, M) for a fixed u and convex
    in u for fixed (A, M) (both enter affinely), so its largest value over [0, 1] × hull is
    at a pair of vertices. The widening covers a run whose geometry at time t is the
    reference's at t ± `phase_margin`.

    Parameters
    ----------
    scenario : Scenario
    reference : Truth
        The reference orbit (its ``t``, ``states``).
    nodes : ndarray (K + 1,)
    points : int
        Samples per segment (≥ 2).
    phase_margin : float
        TU, ≥ 0.
    ends_only : bool

    Returns
    -------
    list of (int, float, ndarray (6, 6), ndarray (6, 6))
        (segment, u, A, M).
    """
    system = Cr3bp(scenario.mu)
    t = np.asarray(reference.t, dtype=float)
    dt = float(scenario.dt)
    out: list[Point] = []
    for j in range(nodes.size - 1):
        h = nodes[j + 1] - nodes[j]
        for tau in np.linspace(nodes[j] - phase_margin, nodes[j + 1] + phase_margin, points):
            k = int(np.clip(np.searchsorted(t, tau), 0, t.size - 1))
            x = reference.states[k]
            A = np.asarray(system.jacobian(x))
            M = _information_rate(system, scenario, x, dt)
            if ends_only:
                out += [(j, 0.0, A, M), (j, 1.0, A, M)]
            else:
                out.append((j, float(np.clip((tau - nodes[j]) / h, 0.0, 1.0)), A, M))
    return out


def certify_kalman(
    scenario: Any,
    k: int,
    *,
    horizon: float | None = None,
    early: int = 2,
    points: int = 12,
    phase_margin_s: float = 400.0,
    sigma0: np.ndarray | None = None,
    solver: str = "rust",
    cuts: str | Sequence[float] = "apolune",
    max_segment: float = 0.05,
) -> KalmanBound:
    """The certified bound P̄(t) on the Kalman filter's covariance (module notes, LMI (1)).

    Parameters
    ----------
    scenario : simulation.Scenario
        Its noise-free truth is the reference orbit; Q_c from its ``process_sigma`` and ``dt``,
        R from its noise model.
    k : int
        Phase-uniform segments (`finite_horizon_h2.horizon_nodes`).
    horizon : float, optional
        TU, at most the duration (default the duration).
    early : int
        Halvings of the first segment.
    points : int
        Reference samples per (widened) segment whose (A, M) enter (1) (≥ 2, `lmi_points`).
    phase_margin_s : float
        Seconds of orbit timing (early or late) the bound covers at each time (≥ 0).
    sigma0 : ndarray (6, 6), optional
        The filter's initial covariance; default `filters.default_P0`.
    solver : str
        "rust" (the core's LMI layer) or a cvxpy solver ("CLARABEL", "SCS") for the
        cross-check (`solve_bound`).
    cuts : "apolune" or sequence of float
        Where the horizon is cut into pieces solved one after the other (module notes): at
        the nodes nearest the reference's apolunes, or nearest the given times (TU, inside
        the horizon; an empty sequence solves it whole).
    max_segment : float
        TU: longer segments are split evenly (0.05 TU is 5.2 hours).

    Returns
    -------
    KalmanBound

    Raises
    ------
    InputError
        A bad k, early, horizon, points, phase_margin_s, sigma0, cuts or max_segment (named),
        or a scenario whose reference loses sight of a body (M assumes both seen).
    SynthesisError
        The solver did not reach an optimal or near-optimal solution.
    """
    from .simulation import simulate

    start = time.perf_counter()
    _check_solver(solver)
    if not (isinstance(points, int | np.integer) and points >= 2):
        raise InputError(f"points must be an integer >= 2, got {points!r}")
    ms = max_segment
    if not (isinstance(ms, int | float | np.floating) and math.isfinite(ms) and ms > 0):
        raise InputError(f"max_segment must be positive and finite, got {max_segment!r}")
    pm = phase_margin_s
    if not (isinstance(pm, int | float | np.floating) and math.isfinite(pm) and pm >= 0):
        raise InputError(f"phase_margin_s must be finite and >= 0, got {phase_margin_s!r}")
    tf, s0 = horizon_and_sigma0(scenario, horizon, sigma0)
    ref = simulate(scenario.replace(process_noise="none"))
    seen = np.asarray(ref.visible, dtype=bool)
    if not seen.all():
        raise InputError(
            "scenario must keep both bodies in sight at every sample for this bound (M "
            f"assumes both), got {int((~seen.all(axis=1)).sum())} samples of its reference "
            "with a body unseen"
        )
    mu = float(scenario.mu)
    t = np.asarray(ref.t, dtype=float)
    rho = np.asarray(ref.true_ranges, dtype=float)
    psi = orbit_phase(ref.states, mu, (float(rho[:, 1].min()), float(rho[:, 1].max())))
    inside = t <= tf + 1e-12
    nodes = horizon_nodes(k, tf, {"tau": t[inside], "psi": psi[inside]}, early)
    nodes[-1] = min(nodes[-1], t[inside][-1])
    nodes = _subdivide(nodes, float(max_segment))
    units = scenario.units
    margin_tu = float(pm) / (units.time_to_days(1.0) * 86400.0)

    from .filters import kalman

    # The reference EKF with the scenario's Q (the noise-free truth's own scenario has σ = 0,
    # whose P collapses along the flow and would make the balancing singular).
    ekf_ref = kalman.ekf(
        dataclasses.replace(ref, scenario=scenario), backend="rust", x0=ref.states[0], P0=s0
    )
    mid = 0.5 * (nodes[:-1] + nodes[1:])
    balance = ekf_ref.P[np.clip(np.searchsorted(t, mid), 0, t.size - 1)]
    if isinstance(cuts, str):
        if cuts != "apolune":
            raise InputError(f'cuts must be "apolune" or a sequence of times, got {cuts!r}')
        cut_nodes = _apolune_cuts(nodes, t[inside], rho[inside, 1])
    else:
        times = np.asarray(cuts, dtype=float).ravel()
        if not (np.isfinite(times).all() and ((times > 0) & (times < tf)).all()):
            raise InputError(f"cuts must be times inside (0, {tf}) TU, got {cuts!r}")
        cut_nodes = _nearest_interior(nodes, times)
    edges = [0, *cut_nodes, nodes.size - 1]
    pieces: list[KalmanBound] = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        piece_nodes = nodes[a : b + 1]
        try:
            piece = solve_bound(
                piece_nodes,
                lmi_points(scenario, ref, piece_nodes, int(points), margin_tu),
                float(scenario.process_sigma),
                float(scenario.dt),
                s0,
                solver,
                balance=balance[a:b],
                y_start=pieces[-1].Y[-1] if pieces else None,
            )
        except SynthesisError as err:
            raise SynthesisError(
                f"{err} on piece {len(pieces) + 1} of {len(edges) - 1} "
                f"(t = {piece_nodes[0]:.4g} to {piece_nodes[-1]:.4g} TU)"
            ) from err
        pieces.append(piece)
    return _stitch(pieces, start)


def _subdivide(nodes: np.ndarray, max_segment: float) -> np.ndarray:
    """Each segment longer than `max_segment` (TU) split into equal parts: over a long
    segment a linear Y cannot follow the Riccati flow (near apolune the phase-uniform
    segments last 0.6 TU, where the CR3BP's unstable rate is ~3 per TU), and the bound there
    comes out several times the EKF's covariance."""
    out = [nodes[:1]]
    for a, b in zip(nodes[:-1], nodes[1:], strict=True):
        m = max(1, math.ceil((b - a) / max_segment - 1e-9))
        out.append(np.linspace(a, b, m + 1)[1:])
    return np.concatenate(out)


def _apolune_cuts(nodes: np.ndarray, t: np.ndarray, r2: np.ndarray) -> list[int]:
    """Indices of the interior nodes nearest each apolune (local maximum of r₂) of the
    reference: where a chained bound is cut into pieces of one perilune each."""
    peak = np.flatnonzero((r2[1:-1] > r2[:-2]) & (r2[1:-1] >= r2[2:])) + 1
    return _nearest_interior(nodes, t[peak])


def _nearest_interior(nodes: np.ndarray, times: np.ndarray) -> list[int]:
    """The interior nodes nearest `times`, sorted, without repeats."""
    cuts = {int(np.argmin(np.abs(nodes - c))) for c in np.asarray(times, dtype=float)}
    return sorted(c for c in cuts if 0 < c < nodes.size - 1)


def _stitch(pieces: list[KalmanBound], start: float) -> KalmanBound:
    """The chained pieces as one bound: Y continuous at the cuts (each piece started from the
    last one's Y, `solve_bound`'s ``y_start``), the bound recomputed over the whole horizon."""
    first = pieces[0]
    if len(pieces) == 1:
        return dataclasses.replace(first, solve_time=time.perf_counter() - start)
    offsets = np.cumsum([0] + [p.nodes.size - 1 for p in pieces[:-1]])
    points = [
        (j + int(o), u, A, M)
        for p, o in zip(pieces, offsets, strict=True)
        for j, u, A, M in p.points
    ]
    whole = dataclasses.replace(
        first,
        nodes=np.concatenate([first.nodes] + [p.nodes[1:] for p in pieces[1:]]),
        Y=np.concatenate([first.Y] + [p.Y[1:] for p in pieces[1:]]),
        Z=np.concatenate([first.Z] + [p.Z[1:] for p in pieces[1:]]),
        points=points,
        status=",".join(p.status for p in pieces),
        solve_time=time.perf_counter() - start,
        lmi_time=sum(p.lmi_time for p in pieces),
    )
    return dataclasses.replace(whole, bound=_time_mean_bound(whole))


def solve_bound(
    nodes: np.ndarray,
    points: list[Point],
    process_sigma: float,
    dt: float,
    sigma0: np.ndarray,
    solver: str = "rust",
    start: float | None = None,
    balance: np.ndarray | None = None,
    y_start: np.ndarray | None = None,
) -> KalmanBound:
    """Minimize the time mean of tr Z subject to (1) at `points` (t, A, M), Y linear between
    `nodes`, Y(0) ≼ sigma0⁻¹ (module notes); the LMI layer of `certify_kalman`.

    Parameters
    ----------
    nodes : ndarray (K + 1,)
        Increasing times from the start of the horizon.
    points : list of (j, u, A, M)
        Segment, position in it, Jacobian and information rate (original units).
    process_sigma, dt : float
        Q_c = σ² Δt B Bᵀ.
    sigma0 : ndarray (6, 6)
        Symmetric positive definite.
    solver : str
        "rust": the core's LMI layer (Clarabel in Rust, src/kalman_bound.rs); or a cvxpy
        solver ("CLARABEL", "SCS"), which solves the same scaled problem (`_scaled_lmis`)
        from cvxpy: the cross-check.
    start : float, optional
        `time.perf_counter()` at the start of the caller (for ``solve_time``).
    balance : ndarray (K, 6, 6), optional
        Per segment, a covariance of the size P̄ is expected to have there (the reference
        EKF's): (1) is imposed after the congruence blkdiag(S, I) with S its square root, which
        leaves its sign unchanged and makes its blocks of order one where P̄ is small
        (perilune).
    y_start : ndarray (6, 6), optional
        Y at the first node, fixed (original units): the end of the previous piece of a
        chained bound (`certify_kalman`), in place of Y(0) ≼ sigma0⁻¹.

    Returns
    -------
    KalmanBound

    Raises
    ------
    InputError
        An unknown solver.
    SynthesisError
        The solver did not reach an optimal or near-optimal solution.
    """
    start = time.perf_counter() if start is None else start
    _check_solver(solver)
    s0 = 0.5 * (sigma0 + sigma0.T)
    # The state scaled by the covariance at the start: P0's, or the previous piece's P̄.
    scale = np.sqrt(np.diag(s0 if y_start is None else np.linalg.inv(y_start)))
    lmis = _scaled_lmis(nodes, points, process_sigma, dt, scale, s0, balance, y_start)
    lmi_start = time.perf_counter()
    if solver == "rust":
        from . import _core

        out = _core._kalman_bound_lmis(lmis)
        if not out["solved"]:
            raise SynthesisError(
                f"the Kalman bound's LMIs: the core's Clarabel ended {out['status']}"
            )
        y_s, z_km, status = out["Y"], out["Z"], str(out["status"])
    else:
        y_s, z_km, status = _solve_cvxpy(lmis, solver.upper())
    lmi_time = time.perf_counter() - lmi_start
    S = np.outer(1.0 / scale, 1.0 / scale)
    Yv = np.array([0.5 * (y + y.T) for y in y_s]) * S
    if y_start is not None:
        Yv[0] = y_start
    Zv = np.array([0.5 * (z + z.T) for z in z_km]) / DU_KM**2
    out = KalmanBound(
        nodes=np.asarray(nodes, dtype=float),
        Y=Yv,
        Z=Zv,
        bound=float("nan"),
        scale=scale,
        points=points,
        q_c=process_sigma**2 * dt * (_B @ _B.T),
        # A chained piece starts from the previous piece's Y, not P0: its own κ starts at 1
        # (to rounding). The stitched bound keeps the first piece's sigma0 and carries κ
        # across the cut.
        sigma0=s0 if y_start is None else np.linalg.inv(0.5 * (y_start + y_start.T)),
        status=status,
        solve_time=time.perf_counter() - start,
        lmi_time=lmi_time,
    )
    return dataclasses.replace(out, bound=_time_mean_bound(out))


def _check_solver(solver: Any) -> None:
    if not (
        solver == "rust" or (isinstance(solver, str) and solver.upper() in ("CLARABEL", "SCS"))
    ):
        raise InputError(f'solver must be "rust", "CLARABEL" or "SCS", got {solver!r}')


def _scaled_lmis(
    nodes: np.ndarray,
    points: list[Point],
    process_sigma: float,
    dt: float,
    scale: np.ndarray,
    sigma0: np.ndarray,
    balance: np.ndarray | None,
    y_start: np.ndarray | None,
) -> dict[str, Any]:
    """The scaled data of one piece's LMIs, the same for both solvers (`solve_bound`): the
    state in units of `scale`, the balancing roots S_j, G, the km rows E, the start, the
    margins and Clarabel's settings (its defaults as cvxpy passes them: 200 iterations,
    1e-8 on the gap and feasibility)."""
    d = 1.0 / scale
    n = nodes.size
    if balance is None:
        sqrt_balance = np.repeat(np.eye(6)[None], n - 1, axis=0)
    else:
        sqrt_balance = np.empty((n - 1, 6, 6))
        for i, b in enumerate(np.asarray(balance, dtype=float)):
            w_, v_ = np.linalg.eigh(np.diag(d) @ (0.5 * (b + b.T)) @ np.diag(d))
            sqrt_balance[i] = (v_ * np.sqrt(np.clip(w_, 1e-300, None))) @ v_.T
    if y_start is None:
        start = np.linalg.inv(np.diag(d) @ sigma0 @ np.diag(d))
    else:
        start = 0.5 * (y_start + y_start.T) * np.outer(scale, scale)
    return {
        "nodes": [float(t) for t in nodes],
        "segment": [int(p[0]) for p in points],
        "u": [float(p[1]) for p in points],
        "a": np.array([p[2] * np.outer(d, scale) for p in points]).reshape(-1, 6, 6),
        "m": np.array([p[3] * np.outer(scale, scale) for p in points]).reshape(-1, 6, 6),
        "balance": sqrt_balance,
        "g": (_B * (process_sigma * math.sqrt(dt))) * d[:, None],
        # Position rows from scaled units to km: Z in km², an objective of order 10–100 (in
        # DU², ~1e-9, it would sit below the solver's tolerances and stop it at the first
        # feasible Y).
        "e": np.hstack([np.diag(scale[:3] * DU_KM), np.zeros((3, 3))]),
        "start": start,
        "start_fixed": y_start is not None,
        # Every LMI with the margin `_MARGIN` (they are of order one), so that the returned
        # Y satisfies them strictly and `verify` can demand it.
        "margin": _MARGIN,
        "z_margin": _Z_MARGIN,
        "max_iter": 200,
        "tol": 1e-8,
    }


def _solve_cvxpy(lmis: dict[str, Any], solver: str) -> tuple[np.ndarray, np.ndarray, str]:
    """`_scaled_lmis`'s problem posed in cvxpy: Y (scaled) and Z (km²) at the nodes and
    cvxpy's status."""
    import cvxpy as cp

    nodes = np.asarray(lmis["nodes"])
    n = nodes.size
    eps = lmis["margin"]
    Y: list[Any] = [cp.Variable((6, 6), symmetric=True) for _ in range(n)]
    if lmis["start_fixed"]:
        # A constant, not an equality: the chained bound is then continuous to the bit.
        Y[0] = cp.Constant(lmis["start"])
    Z = [cp.Variable((3, 3), symmetric=True) for _ in range(n)]
    E, gs = lmis["e"], lmis["g"]
    cons = []
    if not lmis["start_fixed"]:
        cons.append(Y[0] << lmis["start"] - eps * np.eye(6))
    cons += [cp.bmat([[Z[i], E], [E.T, Y[i]]]) >> lmis["z_margin"] * np.eye(9) for i in range(n)]
    for j, u, a, m in zip(lmis["segment"], lmis["u"], lmis["a"], lmis["m"], strict=True):
        h = nodes[j + 1] - nodes[j]
        yj = (1 - u) * Y[j] + u * Y[j + 1]
        yd = (Y[j + 1] - Y[j]) / h
        # The congruence blkdiag(S, I) (`balance`): near perilune P̄ is 1e-4 of P0 in position
        # and the unbalanced blocks stall the interior-point method.
        sq = lmis["balance"][j]
        T = np.block([[sq, np.zeros((6, 3))], [np.zeros((3, 6)), np.eye(3)]])
        blk = cp.bmat([[yd + yj @ a + a.T @ yj - m, yj @ gs], [gs.T @ yj, -np.eye(3)]])
        blk = T @ blk @ T
        cons.append(0.5 * (blk + blk.T) << -eps * np.eye(9))
    w = np.diff(nodes)
    weights = np.zeros(n)
    weights[:-1] += w / 2
    weights[1:] += w / 2
    objective = sum(weights[i] * cp.trace(Z[i]) for i in range(n)) / (nodes[-1] - nodes[0])
    prob = cp.Problem(cp.Minimize(objective), cons)
    with warnings.catch_warnings():
        # Clarabel often ends these "optimal_inaccurate" (its tolerances met to ~1e-8 but not
        # the 1e-8 gap): the LMIs keep a margin, the status is returned and `verify`
        # re-checks every LMI (κ carries a shortfall), so cvxpy's warning adds nothing.
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        try:
            prob.solve(solver=solver)
        except cp.error.SolverError as err:
            raise SynthesisError(
                f"the Kalman bound's LMIs: solver {solver} failed ({err})"
            ) from err
    if prob.status not in ("optimal", "optimal_inaccurate") or Y[-1].value is None:
        raise SynthesisError(f"the Kalman bound's LMIs: solver {solver} ended {prob.status}")
    # Y[0] of a chained piece is the constant start (`solve_bound` puts back its original units).
    y_s = np.array([np.asarray(y.value) for y in Y])
    return y_s, np.array([z.value for z in Z]), str(prob.status)


def _time_mean_bound(b: KalmanBound) -> float:
    """The certified figure from P̄ = κ Y⁻¹ itself (not from Z, which the solver meets only to
    its tolerance where Y is nearly singular): the time mean of tr P̄_pos, 64 points per
    segment (P̄ is smooth between nodes)."""
    nodes = b.nodes
    tt = np.concatenate(
        [np.linspace(nodes[i], nodes[i + 1], 64, endpoint=False) for i in range(nodes.size - 1)]
        + [nodes[-1:]]
    )
    pos = np.trace(b.P_at(tt)[:, :3, :3], axis1=1, axis2=2)
    return float(np.trapezoid(pos, tt) / (tt[-1] - tt[0]))
