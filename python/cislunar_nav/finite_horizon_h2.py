"""The finite-horizon H2 observer: a gain and a Lyapunov matrix that vary along the run's own
horizon [0, t_f] from the initial covariance P0, so that the certified bound is the RMS of
the run itself, transient included.

The periodic design (`periodic_h2`) certifies the steady mean square error and reaches it
from P0 at its decay rate α (0.3–2.4 per TU, falling with K). Here P, Y and Z are linear in
time between K + 1 nodes 0 = t₀ < … < t_K = t_f, not periodic (P_K is its own variable), with
the initial condition Σ(0) ≼ X(0) = P(0)⁻¹ imposed as the LMI P(0) ≼ P0⁻¹ (linear in P),
the same segment LMI [Ṗ + He(P A + Y C_y), P B_w + Y D_w; ·, −I] ≼ 0 at both ends × each
segment's vertices, and [Z_k, C_z; C_zᵀ, P_k] ≽ 0 at the nodes (``src/guaranteed_cost/
periodic.rs``, `Horizon::Finite`). X = P⁻¹ then obeys Ẋ ≽ A_cl X + X A_clᵀ + B_cl B_clᵀ and
X(0) ≽ Σ(0), so Σ(t) ≼ X(t) on the whole horizon (X − Σ obeys a Lyapunov equation with a
positive forcing from a positive start; no α needed), tr Z(t) ≥ E|e_pos(t)|², and the time
mean of tr Z over [0, t_f] (trapezoid, exact for a linear Z), which is minimized, bounds the
run's mean square position error: its square root is the certified RMS bound of the run. A
Kalman filter's gain does this (large early, small later), without the certificate.

**The segments** are those of `periodic_h2` (`segment_data`): each one's box and loop noise
from the reference truth's samples within `margin` of it, the noise the isotropic
per-channel bound or the full 6 × 6 one. **The nodes** (`horizon_nodes`) are uniform in the
cumulated change of the orbit's phase over the horizon, hence dense near each perilune as
the periodic design's are, and the first segment is halved `early` times, dense at the start
where X falls fast from P0 (P, linear in t, must follow X⁻¹ as it grows by orders of
magnitude).

**The clock does not wrap.** The observer reads L(t) = P(t)⁻¹Y(t) and t's segment box at the
run's time t (``src/arc_schedule.rs``'s `ClockGain`, non-periodic), held over each sample as
every gain of the observer. After t_f it holds the last gain P_K⁻¹Y_K and box: that is not
certified (nothing constrains the loop beyond t_f), and `bound_along` refuses times outside
[0, t_f]. What the certificate covers inside the horizon is the periodic design's tube: a
truth whose ranges at time t lie in t's segment box and whose innovation noise lies below the
segment's bound, the noise first order in the bearing errors, the LPV error model of the
loop, and an initial error of second moment at most P0 (`sigma0`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from . import _core
from ._core import InputError
from .arc_scheduled import check_tube, orbit_phase
from .filters.filter_model import default_P0
from .guaranteed_cost import h2_options
from .periodic_h2 import PeriodicDesign, assemble, clock_nodes, segment_data

__all__ = [
    "FiniteHorizonDesign",
    "horizon_and_sigma0",
    "horizon_nodes",
    "synthesize_finite_horizon",
]

#: Most halvings of the first segment (its length falls by 2^early).
MAX_EARLY = 16


def horizon_and_sigma0(
    scenario: Any, horizon: float | None, sigma0: np.ndarray | None
) -> tuple[float, np.ndarray]:
    """The checked horizon t_f (TU; default the scenario's duration, at most it) and initial
    covariance (default `filters.default_P0`, symmetrized) of a design from P0.

    Parameters
    ----------
    scenario : simulation.Scenario
    horizon : float or None
        TU; None for the scenario's duration.
    sigma0 : ndarray (6, 6) or None
        None for `filters.default_P0`.

    Returns
    -------
    (float, ndarray (6, 6))
        t_f and the symmetrized initial covariance.

    Raises
    ------
    InputError
        A horizon not in (0, duration], or a sigma0 not a finite symmetric positive definite
        6 × 6 matrix (symmetric to 1e-12 of its largest entry: P0's entries are ~1e-10 DU²).
    """
    tf = float(scenario.duration) if horizon is None else horizon
    if not (isinstance(tf, int | float | np.floating) and math.isfinite(tf) and tf > 0):
        raise InputError(f"horizon must be positive and finite, got {horizon!r}")
    if tf > scenario.duration + 1e-12:
        raise InputError(
            f"horizon must be at most the scenario's duration {scenario.duration}, got {tf!r}"
        )
    s0 = default_P0(scenario) if sigma0 is None else np.asarray(sigma0, dtype=float)
    if s0.shape != (6, 6) or not np.isfinite(s0).all():
        raise InputError(f"sigma0 must be a finite symmetric 6 x 6 matrix, got {sigma0!r}")
    if not np.allclose(s0, s0.T, rtol=0, atol=1e-12 * float(np.abs(s0).max())):
        raise InputError(f"sigma0 must be a finite symmetric 6 x 6 matrix, got {sigma0!r}")
    if np.linalg.eigvalsh(s0).min() <= 0:
        raise InputError(
            f"sigma0 must be positive definite, got eigenvalues {np.linalg.eigvalsh(s0)}"
        )
    return float(tf), 0.5 * (s0 + s0.T)


def horizon_nodes(k: int, horizon: float, reference: dict[str, Any], early: int = 2) -> np.ndarray:
    """K + early + 1 nodes from 0 to t_f: K uniform in the cumulated change of the orbit's
    phase ψ over the horizon (`periodic_h2.clock_nodes` on the horizon's span), then the
    first segment halved `early` times (nodes t₁/2, t₁/4, … t₁/2^early).

    Parameters
    ----------
    k : int
        Phase-uniform segments, 1 … 256 − early.
    horizon : float
        t_f (TU), positive.
    reference : dict
        ``tau`` (N,) the samples' times in [0, t_f], ``psi`` (N,) their phase.
    early : int
        Halvings of the first segment, 0 … `MAX_EARLY`.

    Returns
    -------
    ndarray (K + early + 1,)
    """
    if not (isinstance(early, int | np.integer) and 0 <= int(early) <= MAX_EARLY):
        raise InputError(f"early must be an integer from 0 to {MAX_EARLY}, got {early!r}")
    if not (isinstance(k, int | np.integer) and 1 <= int(k) <= 256 - int(early)):
        raise InputError(f"k must be an integer from 1 to {256 - int(early)}, got {k!r}")
    if not (isinstance(horizon, int | float | np.floating) and math.isfinite(horizon)):
        raise InputError(f"horizon must be positive and finite, got {horizon!r}")
    if horizon <= 0:
        raise InputError(f"horizon must be positive and finite, got {horizon!r}")
    phase = clock_nodes(int(k), float(horizon), "phase", reference)
    first = phase[1] * 0.5 ** np.arange(int(early), 0, -1)
    return np.concatenate([[0.0], first, phase[1:]])


@dataclass(frozen=True)
class FiniteHorizonDesign(PeriodicDesign):
    """A finite-horizon H2 gain L(t) = P(t)⁻¹Y(t) on [0, t_f] from P0 (module notes).

    Run it with `filters.HinfObserver(design)`. The attributes are those of
    `periodic_h2.PeriodicDesign` with the differences below.

    Attributes
    ----------
    P, Y : ndarray (K + 1, 6, 6)
        At every node (P_K is not P_0), original units; Y = P L.
    Z : ndarray (K + 1, 3, 3)
        Z_k ≽ C_z P_k⁻¹ C_zᵀ (DU²).
    bound : float
        Time mean of tr Z(t) over the horizon (DU²): the certified mean square position
        error of a run whose initial error has second moment at most ``sigma0``.
    period : float
        The horizon t_f (TU).
    offset : float
        0: the horizon starts with the run.
    sigma0 : ndarray (6, 6)
        The initial second moment imposed (P(0) ≼ sigma0⁻¹).
    """

    sigma0: np.ndarray | None = None

    periodic = False

    @property
    def horizon(self) -> float:
        """t_f (TU)."""
        return float(self.nodes[-1])

    def _next(self, j: int) -> int:
        return j + 1

    def _clock(self, t: np.ndarray) -> np.ndarray:
        # No wrap: the end nodes' values hold outside [t₀, t_K], as in the core.
        return np.clip(np.asarray(t, dtype=float) + self.offset, self.nodes[0], self.nodes[-1])

    def _window(self, j: int) -> np.ndarray:
        tau = self.reference["tau"]
        return (tau >= self.nodes[j] - self.margin) & (tau <= self.nodes[j + 1] + self.margin)

    def bound_along(self, t: np.ndarray, sigma0: np.ndarray | None) -> np.ndarray:
        """The certified mean square position bound (1 + ε₀ e^{−2α(t − t₀)}) tr Z(t) at run
        times t in [0, t_f] from Σ(t₀) = Σ₀ (None: Σ₀ ≼ X(t₀), e.g. ``sigma0``: then ε₀ = 0).

        Parameters
        ----------
        t : ndarray (N,)
            Within the horizon.
        sigma0 : ndarray (6, 6) or None

        Returns
        -------
        ndarray (N,)
            DU².

        Raises
        ------
        InputError
            A time outside [0, t_f] (the gain held after t_f is not certified).
        """
        tt = np.asarray(t, dtype=float)
        # 1e-9 TU: the reference's last sample time is t_f up to rounding.
        if tt.size and (tt.min() < self.nodes[0] - 1e-9 or tt.max() > self.horizon + 1e-9):
            raise InputError(
                f"t must lie in the certified horizon [0, {self.horizon}], got "
                f"[{tt.min()}, {tt.max()}]"
            )
        return super().bound_along(tt, sigma0)

    @property
    def steady_bound_km(self) -> float:
        """√(time mean of tr Z over the horizon), km: here the run's certified RMS from
        Σ₀ ≼ ``sigma0``."""
        return super().steady_bound_km

    def verify(self, *, scenario: Any = None, runs: int = 20) -> pd.DataFrame:
        """`periodic_h2.PeriodicDesign.verify` (with its simulation row when `scenario` is
        given) plus the initial condition P(0) ≼ Σ₀⁻¹: λ_max(Σ₀^{½} P(0) Σ₀^{½}) ≤ 1.

        Parameters
        ----------
        scenario : simulation.Scenario, optional
        runs : int

        Returns
        -------
        DataFrame
            check, value, ok.
        """
        rows = super().verify(scenario=scenario, runs=runs)
        c = np.linalg.cholesky(np.asarray(self.sigma0, dtype=float))
        top = float(np.linalg.eigvalsh(c.T @ self.P[0] @ c).max())
        extra = pd.DataFrame(
            [{"check": "initial condition: max eig of S0^1/2 P(0) S0^1/2", "value": top}]
        )
        extra["ok"] = top <= 1.0
        return pd.concat([rows, extra], ignore_index=True)


def synthesize_finite_horizon(
    scenario: Any,
    k: int,
    *,
    horizon: float | None = None,
    early: int = 2,
    sigma0: np.ndarray | None = None,
    margin: float = 0.005,
    range_margin: float = 0.01,
    noise: str = "isotropic",
    stride: int = 10,
    samples: int = 200,
    **options: Any,
) -> FiniteHorizonDesign:
    """Design the finite-horizon H2 gain on `horizon_nodes(k, horizon, …, early)` over the
    scenario's run (module notes).

    Parameters
    ----------
    scenario : simulation.Scenario
        Its truth (`simulation.simulate`) is the reference orbit; its runs start at t = 0.
    k : int
        Phase-uniform segments (`horizon_nodes`); the design has k + early.
    horizon : float, optional
        t_f (TU), at most the scenario's duration (default: the duration).
    early : int
        Halvings of the first segment (with K = 16 on the paper scenario two halvings lower
        the bound by 0.8 % and leave the loop's RMS as it was: P0, 12 km RMS in position, is
        below the steady covariance, so the start needs no fast gain).
    sigma0 : ndarray (6, 6), optional
        The initial second moment of the error, symmetric positive definite; default
        `filters.default_P0` (the drawn initial errors' covariance).
    margin, range_margin, noise, stride, samples
        As `periodic_h2.synthesize_periodic`.
    **options
        polytope, segments, epsilon, decouple, max_iter, tol (`guaranteed_cost.h2_options`).

    Returns
    -------
    FiniteHorizonDesign

    Raises
    ------
    InputError
        A bad k, early, horizon (not positive, beyond the scenario's duration), sigma0 (not
        6 × 6 symmetric positive definite), margin, range_margin, noise or stride (named),
        or a segment window with fewer than 2 reference samples.
    SynthesisError
        Infeasible or failed solve, or a solution failing its own re-check.
    """
    from .simulation import simulate

    start = time.perf_counter()
    check_tube(margin, range_margin, stride, noise)
    tf, s0 = horizon_and_sigma0(scenario, horizon, sigma0)
    opts = h2_options(options)
    truth = simulate(scenario)
    mu = float(scenario.mu)
    t = np.asarray(truth.t, dtype=float)
    rho = np.asarray(truth.true_ranges, dtype=float)
    psi = orbit_phase(truth.states, mu, (float(rho[:, 1].min()), float(rho[:, 1].max())))
    inside = t <= tf
    nodes = horizon_nodes(k, tf, {"tau": t[inside], "psi": psi[inside]}, early)
    masks = [(t >= nodes[j] - margin) & (t <= nodes[j + 1] + margin) for j in range(nodes.size - 1)]
    bx, roots, m, hull = segment_data(scenario, truth, masks, noise, stride, samples, range_margin)
    out = _core._synthesize_periodic(
        m._spec(), np.ascontiguousarray(bx), roots, nodes, opts, np.ascontiguousarray(s0)
    )
    design: FiniteHorizonDesign = assemble(
        FiniteHorizonDesign,
        out,
        start,
        scenario,
        truth,
        (t[inside], t),
        nodes=nodes,
        boxes=bx,
        noise_roots=roots,
        period=tf,
        offset=0.0,
        margin=float(margin),
        range_margin=float(range_margin),
        noise=noise,
        model=m,
        box=hull,
        sigma0=s0,
    )
    return design
