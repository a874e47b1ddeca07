"""H2 (guaranteed-cost) and mixed H2/H∞ observer synthesis, solved in Rust with Clarabel.

The H∞ design minimizes the worst-case L2 gain and ends at the bandwidth limit: it filters
nothing. This one minimizes a *certified bound on the steady-state mean square position error*
for white process and bearing noise of the intensities a scenario draws: one P ≻ 0 with, at
every vertex of the θ polytope, [He(P A + Y C_y), P B_w + Y D_w; ·, −I] ≺ 0 and
[Z, C_z; C_zᵀ, P] ≻ 0 bounds the error covariance by P⁻¹ and the position's by Z for any
parameter trajectory in the polytope; tr Z is minimized (Petersen & McFarlane 1994; Scherer,
Gahinet & Chilali 1997). Mixed H2/H∞ adds C_zᵀC_z/γ² to the first block, which certifies the
L2 gain γ as well (the bounded real lemma with Q = γP). See ``src/guaranteed_cost.rs``.

With ``dmc`` (a `filters.Dmc`) the design is made on the model with three first-order
Gauss–Markov acceleration states appended (dynamic model compensation as augmented states,
``src/dmc_design.rs``): state [x; a], ẋ = A(ρ)x + B_a a + B_w w, ȧ = −a/τ + √q w_a with
B_a = [0; I₃], q = 2σ_a²/τ (the EKF's compensation model and defaults, ``src/dmc.rs``), C_y
padded with zeros. The polytope is the plain design's; the gain L is (9, 6) and
`filters.HinfObserver` runs it with the accelerations propagated by −a/τ between samples. The
certificate then covers a truth whose unmodelled acceleration *is* such a Gauss–Markov
process; the Sun's tidal acceleration is not one (it is deterministic, periodic at the
synodic rate and 1.3e-3 … 6e-3 DU/TU² in size), so on the bicircular truth the bound is not a
bound, only the design's intent (`bound_against_simulation` measures what a truth gives).

A bound of the loop *as it runs* needs the noise the loop sees: the observer evaluates
C_y(ρ) x + d(ρ) at the ranges solved from the noisy bearings, whose errors dominate the
innovation (`sensing.range_noise`); `loop_noise` gives the scenario's noise with that bound
in place of the bearing σ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from . import _core
from .filter_names import filter_key
from .filters.estimator import Dmc
from .model import LpvModel
from .parameter_box import as_box
from .sensing.range_noise import effective_noise
from .synthesis import NoiseSpec, _dmc_spec, synthesize, vertex_matrices, weighted_model

__all__ = [
    "H2Design",
    "bound_against_simulation",
    "compensated_matrices",
    "h2_options",
    "loop_noise",
    "mixed_factor",
    "plot_trade_curve",
    "pooled_rms_km",
    "synthesize_h2",
    "synthesize_mixed",
    "trade_curve",
]

DU_KM = 384_400.0


@dataclass(frozen=True)
class H2Design:
    """A constant observer gain with a certified bound on the mean square position error.

    Attributes
    ----------
    L : ndarray (6, 6), or (9, 6) with ``dmc``
        Gain of eq. ``obs`` (run it with `filters.HinfObserver`); with ``dmc`` its last three
        rows are the acceleration states' gain.
    P : ndarray (6, 6), or (9, 9) with ``dmc``
        P⁻¹ bounds the steady-state error covariance (original units).
    Z : ndarray (3, 3)
        Bound on the position error covariance (DU²).
    bound : float
        tr Z (DU²): the certified bound on the steady mean square position error.
    gamma_bound : float or None
        The L2 gain certified as well (mixed designs), w → position error.
    gamma_star : float or None
        The H∞ optimum the mixed design's γ was set against.
    vertices : ndarray (V, 5)
        θ = (s, 1/r1, 1/r2, W1, W2) at the polytope's vertices.
    status, iterations, solve_time
        Clarabel's report.
    scaling : dict
        The balanced units (ω, T, p, η and the H2 scale h; with ``dmc`` the accelerations'
        scale ``accel_scale``).
    model, box, options
        What was synthesized.
    dmc : filters.Dmc or None
        The acceleration states the design carries (module notes), None for the plain model.
    noise_root : ndarray (6, 6) or None
        The full measurement noise R (D_w = [0, R], R Rᵀ the innovation noise's intensity) the
        design was made with, None for the model's per-channel weights.
    position_weight : ndarray (3, 3) or None
        The weight W of the objective tr(W Z) the design minimized (`synthesize_h2`), None for
        the plain trace. ``Z`` and ``bound`` are the position covariance's bound and its trace
        either way; `weighted_bound` is tr(W Z).
    """

    L: np.ndarray
    P: np.ndarray
    Z: np.ndarray
    bound: float
    gamma_bound: float | None
    vertices: np.ndarray
    status: str
    iterations: int
    solve_time: float
    scaling: dict[str, Any]
    model: LpvModel
    box: tuple[float, float, float, float]
    options: dict[str, Any] = field(default_factory=dict)
    gamma_star: float | None = None
    dmc: Dmc | None = None
    noise_root: np.ndarray | None = None
    position_weight: np.ndarray | None = None

    def d_w(self, D: np.ndarray) -> np.ndarray:
        """The design model's D_w from the weighted one: with a full `noise_root` R its
        measurement columns are R (`synthesize_h2`'s ``noise_root``), else D unchanged.

        Parameters
        ----------
        D : ndarray (6, 9)
            D_w of the weighted model (``vertex_matrices`` or ``model.matrices``).

        Returns
        -------
        ndarray (6, 9)
        """
        if self.noise_root is None:
            return D
        out = np.array(D, dtype=float)
        out[:, 3:] = self.noise_root
        return out

    @property
    def weighted_bound(self) -> float:
        """tr(W Z) with the design's `position_weight` W (DU²; tr Z without one): the
        certified bound on E[e_posᵀ W e_pos] that the synthesis minimized."""
        if self.position_weight is None:
            return float(np.trace(self.Z))
        return float(np.trace(self.position_weight @ self.Z))

    @property
    def rms_bound_km(self) -> float:
        """√(tr Z) in km: the certified bound on the RMS position error."""
        return math.sqrt(self.bound) * DU_KM

    def verify(self, grid: int = 0, *, scenario: Any = None, runs: int = 20) -> pd.DataFrame:
        """Every LMI of the design recomputed with NumPy from the model's formulas; with
        `grid`, the frozen covariances on a grid of the box; with `scenario`, the bound against
        a simulation of the loop as it runs.

        At each vertex, [He(P̃ Ā_cl) + m C̄_zᵀC̄_z, P̃ B̃_cl; ·, −I] in the balanced units the
        core solved in (P̃ = h² T P T, Ā_cl = T⁻¹(A + L C_y)T/ω, B̃_cl = T⁻¹(B_w + L D_w)/(h√ω),
        m the mixed term), which must be negative definite; then C_z P⁻¹ C_zᵀ − Z (must be
        negative semidefinite, relative to tr Z) and −P. With ``dmc`` on the compensated
        matrices of `compensated_matrices` (the accelerations scaled by T_v ω, T_v the velocity
        scale). With ``grid = n`` (`frozen_grid` on n × n points): the largest excess of a
        frozen steady covariance over P⁻¹, the largest frozen position trace relative to the
        bound minus 1, and the count of frozen systems that are not stable. With `scenario`:
        the mean square position error of `runs` Monte Carlo runs (`bound_against_simulation`,
        initial errors drawn) relative to the bound's square, minus 1; what that simulation
        covers and does not is said there.

        Parameters
        ----------
        grid : int
            Points per range of the frozen grid (0: none).
        scenario : simulation.Scenario, optional
            The scenario to simulate (none by default).
        runs : int
            Monte Carlo runs with `scenario`.

        Returns
        -------
        DataFrame
            One row per check (``lmi``, ``max_eig``): negative everywhere for a valid
            certificate (≤ 0 for the grid's and the simulation's rows).
        """
        T = np.asarray(self.scaling["T"], dtype=float)
        omega, p_len = float(self.scaling["omega"]), float(self.scaling["p"])
        h = float(self.scaling["h2_scale"])
        if self.dmc is not None:
            T = np.concatenate([T, np.full(3, T[3] * omega)])
        n = T.size
        Tm, Ti = np.diag(T), np.diag(1 / T)
        Pt = h * h * Tm @ self.P @ Tm
        Bw0 = np.zeros((6, 9))
        Bw0[3:, :3] = self.model.process_weight * np.eye(3)
        Cz = np.hstack([np.eye(3), np.zeros((3, n - 3))])
        Czb = Cz @ Tm / p_len
        mixed = np.zeros((n, n))
        if self.gamma_bound is not None:
            g = self.gamma_bound / p_len
            mixed = Czb.T @ Czb * (h * h / (omega * g * g))
        rows = []
        for k, th in enumerate(self.vertices):
            A0, C0, D0 = vertex_matrices(th)
            A, Bw, C, D = self._matrices(A0, Bw0, C0, self.d_w(D0))
            Acl = Ti @ (A + self.L @ C) @ Tm / omega
            Bcl = Ti @ (Bw + self.L @ D) / (h * math.sqrt(omega))
            M = np.block(
                [[Pt @ Acl + Acl.T @ Pt + mixed, Pt @ Bcl], [Bcl.T @ Pt, -np.eye(Bw.shape[1])]]
            )
            rows.append({"lmi": f"H2 vertex {k}", "max_eig": float(np.linalg.eigvalsh(M).max())})
        cost = Cz @ np.linalg.inv(self.P) @ Cz.T - self.Z
        rows.append(
            {
                "lmi": "C_z P^-1 C_z' - Z",
                "max_eig": float(np.linalg.eigvalsh(cost).max()) / self.bound,
            }
        )
        rows.append({"lmi": "-P", "max_eig": float(-np.linalg.eigvalsh(Pt).min())})
        rows += _grid_and_simulation_rows(self, grid, scenario, runs)
        return pd.DataFrame(rows)

    def frozen_grid(self, n: int = 21) -> pd.DataFrame:
        """Steady-state covariances of the frozen error systems on an n × n grid of the box.

        At each (r1, r2) the Lyapunov equation A_cl X + X A_clᵀ + B_cl B_clᵀ = 0 (scipy) with the
        design model's intensities: X must lie below the certificate's P⁻¹ and its position
        trace below `bound`.

        Parameters
        ----------
        n : int
            Points per range.

        Returns
        -------
        DataFrame
            r1, r2, hurwitz, trace (DU², position), excess (largest eigenvalue of X − P⁻¹
            relative to ‖P⁻¹‖; ≤ 0 when the certificate holds there).
        """
        b = self.box
        rho = np.array(
            [(a, c) for a in np.linspace(b[0], b[1], n) for c in np.linspace(b[2], b[3], n)]
        )
        m = self.model.matrices(rho)
        X_bound = np.linalg.inv(self.P)
        scale = np.linalg.norm(X_bound, 2)
        rows = []
        for k, (r1, r2) in enumerate(rho):
            stable, X = self._steady_covariance(
                *self._matrices(m.A[k], m.B_w, m.C_y[k], self.d_w(m.D_w[k]))
            )
            rows.append(
                {
                    "r1": r1,
                    "r2": r2,
                    "hurwitz": stable,
                    "trace": float(np.trace(X[:3, :3])),
                    "excess": float(np.linalg.eigvalsh(X - X_bound).max() / scale),
                }
            )
        return pd.DataFrame(rows)

    def _steady_covariance(
        self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
    ) -> tuple[bool, np.ndarray]:
        """(stable, X) of the frozen error system at (A, B_w, C_y, D_w): A_cl X + X A_clᵀ +
        B_cl B_clᵀ = 0 (scipy), X NaN when A_cl is not Hurwitz."""
        from scipy.linalg import solve_continuous_lyapunov

        Acl = A + self.L @ C
        Bcl = B + self.L @ D
        if np.linalg.eigvals(Acl).real.max() >= 0:
            return False, np.full(Acl.shape, np.nan)
        return True, solve_continuous_lyapunov(Acl, -Bcl @ Bcl.T)

    def _matrices(
        self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B_w, C_y, D_w) of the model the design was made on: the plain ones, or with
        ``dmc`` the compensated ones (`compensated_matrices`)."""
        if self.dmc is None:
            return A, B, C, D
        return compensated_matrices(A, B, C, D, self.dmc)


def compensated_matrices(
    A: np.ndarray, B_w: np.ndarray, C_y: np.ndarray, D_w: np.ndarray, dmc: Dmc
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The LPV matrices with the three Gauss–Markov acceleration states of `dmc` appended
    (module notes; written again here, independently of ``src/dmc_design.rs``).

    Parameters
    ----------
    A, B_w, C_y, D_w : ndarray (6, 6), (6, 9), (6, 6), (6, 9)
        The plain model's at one ρ (or θ vertex).
    dmc : filters.Dmc
        τ and σ_a.

    Returns
    -------
    (ndarray (9, 9), ndarray (9, 12), ndarray (6, 9), ndarray (6, 12))
        [A, B_a; 0, −I/τ], blkdiag(B_w, √(2σ_a²/τ) I₃), [C_y, 0], [D_w, 0].
    """
    tau, sigma = float(dmc.tau), float(dmc.sigma)
    Aa = np.zeros((9, 9))
    Aa[:6, :6] = A
    Aa[3:6, 6:] = np.eye(3)
    Aa[6:, 6:] = -np.eye(3) / tau
    Ba = np.zeros((9, 12))
    Ba[:6, :9] = B_w
    Ba[6:, 9:] = math.sqrt(2 * sigma * sigma / tau) * np.eye(3)
    return Aa, Ba, np.hstack([C_y, np.zeros((6, 3))]), np.hstack([D_w, np.zeros((6, 3))])


def _h2_options(
    polytope: str, segments: tuple[int, int], epsilon: float, **kw: Any
) -> dict[str, Any]:
    return dict(
        decay_rate=None,
        disk_radius=None,
        gain_bound=None,
        epsilon=float(epsilon),
        polytope=str(polytope),
        segments=(int(segments[0]), int(segments[1])),
        scale=True,
        decouple=bool(kw.get("decouple", True)),
        max_iter=int(kw.get("max_iter", 200)),
        tol=float(kw.get("tol", 1e-9)),
    )


def h2_options(options: dict[str, Any]) -> dict[str, Any]:
    """The options of an H2-type design from `synthesize_h2`'s keywords (polytope, segments,
    epsilon, decouple, max_iter, tol; same defaults), for the designs that pass them on.

    Parameters
    ----------
    options : dict
        The keywords given.

    Returns
    -------
    dict
        The options the core reads.

    Raises
    ------
    InputError
        An unknown keyword.
    """
    from ._core import InputError

    known = {"polytope", "segments", "epsilon", "decouple", "max_iter", "tol"}
    if set(options) - known:
        raise InputError(f"unknown option(s) {sorted(set(options) - known)}")
    kw = dict(options)
    return _h2_options(
        kw.pop("polytope", "surface"), kw.pop("segments", (4, 6)), kw.pop("epsilon", 1e-7), **kw
    )


def synthesize_h2(
    model: LpvModel,
    box: object,
    *,
    weights: str = "noise",
    noise: NoiseSpec | None = None,
    gamma_bound: float | None = None,
    polytope: str = "surface",
    segments: tuple[int, int] = (4, 6),
    epsilon: float = 1e-7,
    decouple: bool = True,
    max_iter: int = 200,
    tol: float = 1e-9,
    dmc: Dmc | None = None,
    decay_rate: float | None = None,
    noise_root: np.ndarray | None = None,
    position_weight: Any = None,
) -> H2Design:
    """Synthesize the constant gain that minimizes the certified bound on the steady mean
    square position error over the polytope (module notes), on the plain model or, with
    `dmc`, on the model with three Gauss–Markov acceleration states.

    Parameters
    ----------
    model : LpvModel
        Its μ, and its weights when ``weights="model"``.
    box : ParameterBox or (r1_min, r1_max, r2_min, r2_max)
        The range box the certificate covers.
    weights : {"noise", "model", "paper"}
        As in `synthesis.synthesize`; "noise" (with `noise`, e.g. `loop_noise(scenario)`) makes
        B_w, D_w the intensities σ√Δt, so tr Z is a mean square error in DU².
    noise : NoiseSpec, optional
        The intensities for ``weights="noise"``.
    gamma_bound : float, optional
        Also certify the L2 gain w → position error ≤ γ (mixed H2/H∞).
    polytope : {"surface", "segments", "box"}
        "surface": the polytope hugging s = (1−μ)/r1³ + μ/r2³ over the box, chords above and
        `segments` = (m1, m2) tangent intervals below ((m1 + 2)(m2 + 2) vertices, 48 by
        default); the others as in `synthesis.synthesize`.
    segments : (int, int)
        Intervals per range of the polytope.
    epsilon : float
        Margin of the strict LMIs (balanced units).
    decouple : bool
        Solve the in-plane and out-of-plane parts as two LMI blocks (exact, faster).
    max_iter, tol : int, float
        Clarabel's iteration limit and tolerance.
    dmc : filters.Dmc, optional
        Acceleration states to append (module notes; ``filters.Dmc()`` has the EKF's default
        τ = 2 TU, σ_a = 4e-3). The gain is then (9, 6).
    decay_rate : float, optional
        Also impose He(P A_cl) + 2α P ≺ 0 at every vertex (α per TU, Chilali–Gahinet): the
        Lyapunov function of the certificate then decays at least at rate 2α, which a
        switched design needs (`arc_scheduled`). Default None.
    noise_root : ndarray (6, 6), optional
        A full measurement noise: D_w = [0, R] at every vertex, R Rᵀ the innovation noise's
        intensity (rad² TU, e.g. the Cholesky factor of `sensing.range_noise.full_bound` times
        √Δt), in place of the weights (which then set only the measurement scale). It couples
        the axes, so the problem is solved undecoupled. Plain model only.
    position_weight : array_like (3,) or (3, 3), optional
        Minimize the weighted trace tr(W Z) (W the diagonal of a 3-vector, or a symmetric
        positive definite 3 × 3 matrix; DU² after weighting) instead of tr Z: the cost output is
        W^½ C_z (``src/guaranteed_cost.rs``, `synthesize_h2_weighted`). ``Z`` and ``bound`` stay
        the position covariance's bound and its trace. The optimum moves little (5.6e-5 of
        tr(W Z) for W = diag(1, 10, 1) on the paper box): the certified X is nearly the least
        in the matrix order, as a Kalman covariance is; a weight on z alone changes nothing
        (the out-of-plane block is its own problem). Plain model, no `gamma_bound`.

    Returns
    -------
    H2Design

    Raises
    ------
    InputError
        `dmc` not a `filters.Dmc`, or its τ or σ_a out of range (the message names the field).
    SynthesisError
        Infeasible or failed solve, or a solution that fails its own LMI re-check.
    """
    from ._core import InputError

    if dmc is not None and not isinstance(dmc, Dmc):
        raise InputError(f"dmc must be a filters.Dmc or None, got {dmc!r}")
    bx = as_box(box)
    m = weighted_model(model, bx, weights, noise)
    opts = _h2_options(polytope, segments, epsilon, decouple=decouple, max_iter=max_iter, tol=tol)
    if decay_rate is not None:
        opts["decay_rate"] = float(decay_rate)  # the core checks it and names the field
    g = None if gamma_bound is None else float(gamma_bound)
    root = None
    if noise_root is not None:
        root = np.ascontiguousarray(noise_root, dtype=float)
        if dmc is not None:
            raise InputError("noise_root is for the plain model: give dmc=None")
    weight = None
    if position_weight is not None:
        if dmc is not None:
            raise InputError("position_weight is for the plain model: give dmc=None")
        try:
            weight = np.asarray(position_weight, dtype=float)
        except (TypeError, ValueError):
            raise InputError(
                f"position_weight must be 3 numbers or a 3 x 3 matrix, got {position_weight!r}"
            ) from None
        if weight.shape == (3,):
            weight = np.diag(weight)
        if weight.shape != (3, 3):
            raise InputError(
                f"position_weight must have shape (3,) or (3, 3), got {np.shape(position_weight)}"
            )
        weight = np.ascontiguousarray(weight)
    if dmc is None:
        out = _core._synthesize_h2(m._spec(), bx, opts, g, root, weight)
    else:
        out = _core._synthesize_h2_dmc(m._spec(), bx, opts, g, _dmc_spec(dmc))
    out["L"] = np.asarray(out["L"])
    return H2Design(
        model=m, box=bx, options=opts, dmc=dmc, noise_root=root, position_weight=weight, **out
    )


def mixed_factor(k: Any) -> float:
    """A mixed design's factor k of γ ≤ k γ*, checked: a finite number above 1.

    Parameters
    ----------
    k : float

    Returns
    -------
    float

    Raises
    ------
    InputError
        k not a finite number above 1.
    """
    from ._arrays import as_number
    from ._core import InputError

    k = as_number(k, "k")
    if not (math.isfinite(k) and k > 1.0):
        raise InputError(f"k must be finite and > 1, got {k!r}")
    return k


def synthesize_mixed(model: LpvModel, box: object, k: float, **kwargs: Any) -> H2Design:
    """The H2 bound minimized subject to γ ≤ k γ*, γ* the H∞ optimum on the same model and
    polytope (`synthesis.synthesize`, no pole region).

    Parameters
    ----------
    model : LpvModel
    box : ParameterBox or (r1_min, r1_max, r2_min, r2_max)
    k : float
        Allowed factor over γ* (> 1).
    **kwargs
        `synthesize_h2`'s keywords (weights, noise, polytope, segments, ...).

    Returns
    -------
    H2Design
        With ``gamma_bound = k γ*`` and ``gamma_star``.
    """
    k = mixed_factor(k)
    star = synthesize(
        model,
        box,
        weights=kwargs.get("weights", "noise"),
        noise=kwargs.get("noise"),
        polytope=kwargs.get("polytope", "surface"),
        segments=kwargs.get("segments", (4, 6)),
        max_speed=None,  # γ*: the unconstrained H∞ optimum
    )
    d = synthesize_h2(model, box, gamma_bound=k * star.gamma, **kwargs)
    return H2Design(**{**d.__dict__, "gamma_star": star.gamma})


def loop_noise(scenario: Any, *, stride: int = 50) -> NoiseSpec:
    """The scenario's noise intensities with the innovation noise the loop really sees.

    The bearing σ is replaced by the per-channel bound of `sensing.range_noise.effective_noise`
    (first-order range-solver errors included) over the true ranges of the scenario's orbit
    (every `stride`-th sample of `simulation.simulate(scenario)`): the orbit's own envelope, as
    the box's collinear corners would make the range error unbounded.

    Parameters
    ----------
    scenario : simulation.Scenario
    stride : int
        Sample stride along the orbit.

    Returns
    -------
    NoiseSpec
        process σ, a `ConstantNoise` with the bound, Δt.
    """
    from .simulation import simulate

    rho = simulate(scenario).true_ranges[:: max(int(stride), 1)]
    eff = effective_noise(scenario.noise_model, scenario.box, mu=scenario.mu, rho=rho)
    return NoiseSpec(scenario.process_sigma, eff.noise_model(), scenario.dt)


def _grid_and_simulation_rows(
    design: H2Design, grid: int, scenario: Any, runs: int
) -> list[dict[str, Any]]:
    """`H2Design.verify`'s rows beyond the LMIs (``lmi``, ``max_eig``; ≤ 0 when they hold)."""
    rows: list[dict[str, Any]] = []
    if grid:
        g = design.frozen_grid(int(grid))
        rows += [
            {"lmi": f"frozen grid {grid}x{grid}: X - P^-1", "max_eig": float(g["excess"].max())},
            {
                "lmi": f"frozen grid {grid}x{grid}: trace / bound - 1",
                "max_eig": float(g["trace"].max() / design.bound - 1),
            },
            {
                "lmi": f"frozen grid {grid}x{grid}: points not stable",
                "max_eig": float((~g["hurwitz"].astype(bool)).sum()),
            },
        ]
    if scenario is not None:
        rows.append(
            {
                "lmi": f"simulated MS error / bound - 1 ({int(runs)} runs)",
                "max_eig": simulated_ratio(design, scenario, runs) ** 2 - 1,
            }
        )
    return rows


def simulated_ratio(design: Any, scenario: Any, runs: int) -> float:
    """The RMS position error of `runs` Monte Carlo runs (`bound_against_simulation`) over
    the design's certified RMS bound: what every design's `verify` reports of the loop."""
    sim = bound_against_simulation(design, scenario, int(runs)).iloc[0]
    return float(sim["rms_km"] / sim["bound_km"])


def simulation_check(design: Any, scenario: Any, runs: int) -> dict[str, Any]:
    """A `verify` row of the clock and arc designs (check, value, ok): `simulated_ratio`,
    which must be below 1."""
    value = simulated_ratio(design, scenario, runs)
    return {"check": f"simulated RMS / bound ({int(runs)} runs)", "value": value, "ok": value < 1}


def bound_against_simulation(
    design: Any,
    scenario: Any,
    n_runs: int = 20,
    *,
    seed: int = 0,
    n_threads: int | None = None,
) -> pd.DataFrame:
    """A design's certified RMS bound against the RMS position error of its observer on a
    scenario (`trade.monte_carlo`, `n_runs` runs, initial estimates drawn from the prior), and
    whether the scenario is one the certificate covers.

    The certificate (module notes) covers the LPV error system with white process and bearing
    noise of the design's intensities (`loop_noise` puts the range-solver errors in), ranges
    in the box, and, with ``dmc``, an unmodelled acceleration that is the Gauss–Markov process
    of τ and σ_a; the nominal CR3BP truth, whose acceleration is zero, is inside (a smaller
    input cannot raise the bound). Not covered: the Sun of the bicircular truth and the DE421
    ephemeris truth (deterministic accelerations, not Gauss–Markov), a constant unmodelled
    acceleration, a line-of-sight bias, Student-t bearings beyond the design's intensities. The
    RMS is over whole runs (the initial transient included), the bound is for the steady state.

    Parameters
    ----------
    design : H2Design, or any certified design with ``rms_bound_km`` that
        `filters.HinfObserver` runs (arcs, periodic, finite horizon)
    scenario : simulation.Scenario
    n_runs : int
        Monte Carlo runs.
    seed, n_threads
        As `trade.monte_carlo`.

    Returns
    -------
    DataFrame
        One row: bound_km, rms_km, ratio (rms / bound), covered (the scenario is of the kind
        the certificate covers), n_runs.
    """
    from . import trade
    from .filters import HinfObserver

    df = trade.monte_carlo(
        scenario,
        ["h2:design"],
        n_runs,
        designs={"design": HinfObserver(design)},
        seed=seed,
        n_threads=n_threads,
        initial_error="drawn",
    )
    rms = pooled_rms_km(df, "h2:design")
    covered = (
        scenario.truth_model == "cr3bp"
        and scenario.unmodeled_accel_mps2 == 0.0
        and scenario.los_bias_arcsec == 0.0
        and scenario.student_t_dof is None
    )
    return pd.DataFrame(
        [
            {
                "bound_km": design.rms_bound_km,
                "rms_km": rms,
                "ratio": rms / design.rms_bound_km,
                "covered": covered,
                "n_runs": int(n_runs),
            }
        ]
    )


def trade_curve(
    scenario: Any, ks: tuple[float, ...] = (1.2, 1.5, 2.0, 5.0), *, n_runs: int = 3, **kwargs: Any
) -> pd.DataFrame:
    """RMS position error against γ: mixed designs at γ = k γ* and the pure H2 design, each run
    on the scenario (`trade.monte_carlo`, `n_runs` runs, seed of the scenario).

    Parameters
    ----------
    scenario : simulation.Scenario
    ks : tuple of float
        Factors over γ*.
    n_runs : int
        Monte Carlo runs per design.
    **kwargs
        `synthesize_h2`'s keywords; default noise `loop_noise(scenario)`.

    Returns
    -------
    DataFrame
        k (inf for pure H2), gamma_bound, bound_km, rms_km, solve_time.
    """
    from . import trade
    from .filters import HinfObserver

    kwargs.setdefault("noise", loop_noise(scenario))
    lpv = LpvModel(mu=scenario.mu)
    designs = {f"k{k}": synthesize_mixed(lpv, scenario.box, k, **kwargs) for k in ks}
    designs["h2"] = synthesize_h2(lpv, scenario.box, **kwargs)
    df = trade.monte_carlo(
        scenario,
        [f"hinf:{name}" for name in designs],
        n_runs,
        designs={name: HinfObserver(d) for name, d in designs.items()},
    )
    rows = []
    for (name, d), k in zip(designs.items(), [*ks, math.inf], strict=True):
        rms = pooled_rms_km(df, f"hinf:{name}")
        rows.append(
            {
                "k": k,
                "gamma_bound": d.gamma_bound,
                "bound_km": d.rms_bound_km,
                "rms_km": rms,
                "solve_time": d.solve_time,
            }
        )
    return pd.DataFrame(rows)


def pooled_rms_km(df: pd.DataFrame, name: str) -> float:
    """The RMS position error over all runs and samples of one filter of a Monte Carlo table.

    Parameters
    ----------
    df : DataFrame
        From `trade.monte_carlo` (columns filter, rms_x, rms_y, rms_z in DU).
    name : str
        The filter's name.

    Returns
    -------
    float
        √(mean over runs of rms_x² + rms_y² + rms_z²), km.
    """
    sub = df[df["filter"] == filter_key(name)]
    ms = sub["rms_x"] ** 2 + sub["rms_y"] ** 2 + sub["rms_z"] ** 2
    return math.sqrt(float(np.mean(ms))) * DU_KM


def plot_trade_curve(curve: pd.DataFrame) -> Any:
    """The trade curve as a figure: RMS position error and its certified bound against γ.

    Parameters
    ----------
    curve : DataFrame
        From `trade_curve`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    c = curve[np.isfinite(curve["k"])]
    ax.plot(c["gamma_bound"], c["rms_km"], "o-", label="RMS (simulation)")
    ax.plot(c["gamma_bound"], c["bound_km"], "s--", label="certified H2 bound")
    h2 = curve[~np.isfinite(curve["k"])]
    for _, row in h2.iterrows():
        ax.axhline(row["rms_km"], color="C0", lw=0.8, ls=":", label="pure H2 RMS")
        ax.axhline(row["bound_km"], color="C1", lw=0.8, ls=":", label="pure H2 bound")
    ax.set_xscale("log")
    ax.set_xlabel("certified γ, w → position error [DU per unit w]")
    ax.set_ylabel("position error [km]")
    ax.legend()
    fig.tight_layout()
    return fig
