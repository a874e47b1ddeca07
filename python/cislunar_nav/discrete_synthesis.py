"""H2 observer synthesis at the sensor rate: the design of the sampled observer as it runs.

The observer corrects once per sample, x̂_{k+1} = Φ_Δt(x̂_k) − L_d (y_k − C_y x̂_k − d) (the
"sampled" discretization of `filters.HinfObserver`), so its error obeys, with θ frozen over the
sample, e_{k+1} = (A_d + L_d C_y) e_k + B_cl w_k with A_d = exp(A Δt), the held process
acceleration through Γ = ∫₀^Δt exp(A τ) dτ B_a and the per-sample bearing noise. One P ≻ 0
with [P, P A_d + Y C_y, P B_d + Y D_d; ·, P, 0; ·, ·, I] ≻ 0 at every vertex (Y = P L_d)
bounds the steady covariance by P⁻¹ for any parameter sequence in the polytope, and
[Z, C_z; C_zᵀ, P] ≻ 0 bounds the position's by Z; tr Z is minimized. It is solved in the
equivalent δ-operator form, which is the continuous H2 LMI (`guaranteed_cost`) plus one block
of order Δt and tends to it as Δt → 0. No disk stands in for the sample rate. See
``src/discrete_synthesis.rs``.

The same sampled error system also has an ℓ2 gain from the held inputs (the process
acceleration held over each sample, the bearing noise of each sample; norms weighted by Δt, so
they tend to the continuous L2 norms) to the position error at the samples. Its bounded real
lemma in the same δ variables gives `synthesize_sampled_hinf` (minimum γ: the paper's H∞
observer designed for the sampled loop, with no disk) and, bordering the H2 LMI by the output,
`synthesize_sampled` with ``gamma_bound`` (mixed H2/H∞ at the sensor rate,
`synthesize_sampled_mixed` for γ ≤ k γ*).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pandas as pd

from . import _core
from ._arrays import as_number
from ._core import InputError
from .guaranteed_cost import H2Design, h2_options, mixed_factor
from .model import LpvModel
from .parameter_box import as_box
from .synthesis import NoiseSpec, ObserverDesign, vertex_matrices, weighted_model

__all__ = [
    "SampledH2Design",
    "SampledHinfDesign",
    "cvxpy_sampled",
    "cvxpy_sampled_hinf",
    "frozen_hinf_norm",
    "sampled_matrices",
    "synthesize_sampled",
    "synthesize_sampled_hinf",
    "synthesize_sampled_mixed",
]


def sampled_matrices(A: np.ndarray, B_w: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A_d = exp(A Δt) and Γ = ∫₀^Δt exp(A τ) dτ B_w (scipy's expm of the augmented matrix).

    Parameters
    ----------
    A : ndarray (6, 6)
    B_w : ndarray (6, m)
    dt : float
        Sample interval (TU).

    Returns
    -------
    (A_d, Γ)
    """
    from scipy.linalg import expm

    n, m = B_w.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A * dt
    aug[:n, n:] = B_w * dt
    e = expm(aug)
    return e[:n, :n], e[:n, n:]


def _box_grid(box: tuple[float, float, float, float], n: int) -> np.ndarray:
    """The n × n grid (r1, r2) of a range box that the `verify` and `frozen_grid` checks use."""
    r1s, r2s = np.linspace(box[0], box[1], n), np.linspace(box[2], box[3], n)
    return np.array([(a, c) for a in r1s for c in r2s])


def frozen_hinf_norm(Acl: np.ndarray, Bcl: np.ndarray, T: np.ndarray, dt: float) -> float:
    """The H∞ norm of the frozen sampled error system (A_cl, B_cl, C_z) at interval dt
    (python-control with slycot, on the states balanced by the diagonal T: a similarity).

    Parameters
    ----------
    Acl : ndarray (6, 6)
    Bcl : ndarray (6, m)
        The held inputs' matrix.
    T : ndarray (6, 6)
        Diagonal state scaling.
    dt : float

    Returns
    -------
    float
        The norm (DU per input unit), inf when A_cl is not Schur stable.
    """
    import control

    if np.abs(np.linalg.eigvals(Acl)).max() >= 1:
        return math.inf
    Ti = np.diag(1 / np.diag(T))
    Cz = np.hstack([np.eye(3), np.zeros((3, 3))])
    sys = control.ss(Ti @ Acl @ T, Ti @ Bcl, Cz @ T, np.zeros((3, Bcl.shape[1])), dt)
    return float(control.norm(sys, p="inf", method="slycot", tol=1e-12))


@dataclass(frozen=True)
class SampledH2Design(H2Design):
    """A per-sample observer gain with a certified bound on the mean square position error at
    the samples: a `guaranteed_cost.H2Design` whose ``L`` is the per-sample gain L_d (run it
    with ``HinfObserver(design, discretization="sampled")`` at the design's Δt) and whose
    ``P⁻¹`` bounds the steady error covariance at the samples.

    Attributes
    ----------
    dt : float
        The sample interval the gain is for (TU).
    """

    dt: float = math.nan
    #: L is a per-sample gain (at ``dt``): `filters.HinfObserver` runs it "sampled" only.
    per_sample: ClassVar[bool] = True

    def _closed_loop(self, A: np.ndarray, C: np.ndarray, D: np.ndarray) -> tuple[Any, Any]:
        """(A_cl, B_cl) of the sampled error system for continuous (A, C_y, D_w) at Δt."""
        Bw = np.zeros((6, 3))
        Bw[3:] = self.model.process_weight * np.eye(3)
        Ad, G = sampled_matrices(A, Bw, self.dt)
        # Held acceleration of per-sample σ = weight/√Δt; bearing noise D_w/√Δt per sample.
        Bcl = np.hstack([G / math.sqrt(self.dt), self.L @ D[:, 3:] / math.sqrt(self.dt)])
        return Ad + self.L @ C, Bcl

    def _steady_covariance(
        self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
    ) -> tuple[bool, np.ndarray]:
        """(stable, X) of the frozen *sampled* error system (exact ZOH matrices, scipy): X =
        A_cl X A_clᵀ + B_cl B_clᵀ, X NaN when the spectral radius is ≥ 1. `frozen_grid` uses
        it, so its "hurwitz" column means stable in discrete time."""
        from scipy.linalg import solve_discrete_lyapunov

        Acl, Bcl = self._closed_loop(A, C, D)
        if np.abs(np.linalg.eigvals(Acl)).max() >= 1:
            return False, np.full((6, 6), np.nan)
        return True, solve_discrete_lyapunov(Acl, Bcl @ Bcl.T)

    def verify(self, n: int = 11, *, scenario: Any = None, runs: int = 20) -> pd.DataFrame:
        """The certificate checked with NumPy and scipy, independently of the core's expm.

        Rows "vertex k": the smallest eigenvalue of the shift-form LMI
        [P, P A_cl, P B_cl; ·, P, 0; ·, ·, I] (module notes) in the core's balanced units,
        relative to ‖P‖,
        at every vertex (must be > 0). Rows "grid": the same LMI at the exact frozen matrices
        on an n × n grid of the box (the ZOH matrices are not affine in θ, so the vertices
        alone do not prove it there), its smallest eigenvalue over the grid; and the spectral
        radius of A_cl (< 1). "C_z P^-1 C_z' - Z" must be ≤ 0 (relative to tr Z). A mixed
        design (``gamma_bound``) has the LMI bordered by the output (the module notes of
        ``src/discrete_synthesis.rs``) at the vertices and the grid, and the row "grid: frozen
        Hinf norm / gamma_bound - 1" (python-control, held inputs; ≤ 0). With
        `scenario`: the mean square position error of `runs` Monte Carlo runs of the loop run
        per sample (`guaranteed_cost.bound_against_simulation`) relative to the bound's square,
        minus 1 (must be ≤ 0).

        Parameters
        ----------
        n : int
            Grid points per range.
        scenario : simulation.Scenario, optional
            The scenario to simulate (none by default), at the design's Δt.
        runs : int
            Monte Carlo runs with `scenario`.

        Returns
        -------
        DataFrame
            lmi, value.
        """
        # In the core's balanced states x̄ = T⁻¹x and H2 scale h (P̃ = h² T P T, inputs / h):
        # a congruence of the same LMI, whose eigenvalues are then on the scale of ‖P̃‖.
        T = np.diag(np.asarray(self.scaling["T"], dtype=float))
        h = float(self.scaling["h2_scale"])
        Pt = T @ self.P @ T * h * h
        scale = np.linalg.norm(Pt, 2)

        g = self.gamma_bound
        Cz = np.hstack([np.eye(3), np.zeros((3, 3))])
        # MIXED: the output border of the same LMI, its row divided by γ (module notes of
        # src/discrete_synthesis.rs): [·, 0, P a, P b; 0, I, c, 0; ·, cᵀ, P, 0; ·, 0, 0, I].
        c = None if g is None else (h * math.sqrt(self.dt) / g) * Cz @ T

        def shift_lmi(Acl: np.ndarray, Bcl: np.ndarray) -> float:
            a = np.linalg.solve(T, Acl @ T)
            b = np.linalg.solve(T, Bcl) / h
            nw = b.shape[1]
            if c is None:
                M = np.block(
                    [
                        [Pt, Pt @ a, Pt @ b],
                        [(Pt @ a).T, Pt, np.zeros((6, nw))],
                        [(Pt @ b).T, np.zeros((nw, 6)), np.eye(nw)],
                    ]
                )
            else:
                z6, zw = np.zeros((6, 3)), np.zeros((6, nw))
                M = np.block(
                    [
                        [Pt, z6, Pt @ a, Pt @ b],
                        [z6.T, np.eye(3), c, np.zeros((3, nw))],
                        [(Pt @ a).T, c.T, Pt, zw],
                        [(Pt @ b).T, np.zeros((nw, 3)), zw.T, np.eye(nw)],
                    ]
                )
            return float(np.linalg.eigvalsh((M + M.T) / 2).min()) / scale

        rows = []
        for k, th in enumerate(self.vertices):
            A, C, D = vertex_matrices(th)
            rows.append({"lmi": f"vertex {k}", "value": shift_lmi(*self._closed_loop(A, C, D))})
        rho = _box_grid(self.box, n)
        m = self.model.matrices(rho)
        worst, radius, norm = np.inf, 0.0, 0.0
        for k in range(len(rho)):
            Acl, Bcl = self._closed_loop(m.A[k], m.C_y[k], m.D_w[k])
            worst = min(worst, shift_lmi(Acl, Bcl))
            radius = max(radius, float(np.abs(np.linalg.eigvals(Acl)).max()))
            if g is not None:
                # The held inputs' B_cl is the per-sample one times √Δt.
                norm = max(norm, frozen_hinf_norm(Acl, Bcl * math.sqrt(self.dt), T, self.dt))
        rows.append({"lmi": "grid: min eigenvalue", "value": worst})
        rows.append({"lmi": "grid: spectral radius", "value": radius})
        if g is not None:
            rows.append({"lmi": "grid: frozen Hinf norm / gamma_bound - 1", "value": norm / g - 1})
        Cz = np.hstack([np.eye(3), np.zeros((3, 3))])
        cost = Cz @ np.linalg.inv(self.P) @ Cz.T - self.Z
        rows.append(
            {
                "lmi": "C_z P^-1 C_z' - Z",
                "value": float(np.linalg.eigvalsh(cost).max()) / self.bound,
            }
        )
        if scenario is not None:
            from .guaranteed_cost import simulated_ratio

            rows.append(
                {
                    "lmi": f"simulated MS error / bound - 1 ({int(runs)} runs)",
                    "value": simulated_ratio(self, scenario, runs) ** 2 - 1,
                }
            )
        return pd.DataFrame(rows)


def _sampled_problem_inputs(
    model: LpvModel,
    box: object,
    dt: float | None,
    weights: str,
    noise: NoiseSpec | None,
    options: dict[str, Any],
) -> tuple[LpvModel, Any, dict[str, Any], float]:
    """(weighted model, box, options, Δt) of a sampled design; Δt defaults to ``noise.dt``."""
    if dt is None:
        if noise is None:
            raise InputError("dt is needed (or noise=NoiseSpec(..., dt))")
        dt = noise.dt
    bx = as_box(box)
    dt = as_number(dt, "dt")
    return weighted_model(model, bx, weights, noise), bx, h2_options(options), dt


def synthesize_sampled(
    model: LpvModel,
    box: object,
    *,
    dt: float | None = None,
    weights: str = "noise",
    noise: NoiseSpec | None = None,
    gamma_bound: float | None = None,
    **options: Any,
) -> SampledH2Design:
    """Synthesize the per-sample gain that minimizes the certified bound on the steady mean
    square position error of the sampled observer (module notes); with `gamma_bound`, subject
    to a certified ℓ2 gain γ ≤ `gamma_bound` from the held inputs to the position error (mixed
    H2/H∞ at the sensor rate, one Lyapunov matrix for both).

    Parameters
    ----------
    model : LpvModel
        Its μ, and its weights when ``weights="model"``.
    box : ParameterBox or (r1_min, r1_max, r2_min, r2_max)
    dt : float, optional
        Sample interval (TU); default ``noise.dt``. The model's weights are intensities σ√Δt
        (`NoiseSpec`), so the per-sample σ are weight/√dt.
    weights, noise
        As in `guaranteed_cost.synthesize_h2`.
    gamma_bound : float, optional
        The γ to certify (the same units as `synthesize_sampled_hinf`'s γ on the same model).
    **options
        `guaranteed_cost.synthesize_h2`'s polytope, segments, epsilon, decouple, max_iter, tol
        (same defaults).

    Returns
    -------
    SampledH2Design
        Its ``gamma_bound`` is the γ certified (None for pure H2).

    Raises
    ------
    InputError
        No dt and no noise to take it from, a bad dt or gamma_bound, or an unknown option.
    SynthesisError
        Infeasible or failed solve, or a solution that fails its own LMI re-check.
    """
    m, bx, opts, dt = _sampled_problem_inputs(model, box, dt, weights, noise, options)
    g = None if gamma_bound is None else as_number(gamma_bound, "gamma_bound")
    out = _core._synthesize_sampled_h2(m._spec(), bx, opts, dt, g)
    return SampledH2Design(model=m, box=bx, options=opts, **out)


def synthesize_sampled_mixed(
    model: LpvModel, box: object, k: float, **kwargs: Any
) -> SampledH2Design:
    """The sampled H2 bound minimized subject to γ ≤ k γ*, γ* the sampled H∞ optimum
    (`synthesize_sampled_hinf`) on the same model, weights, polytope and Δt: the trade of
    `guaranteed_cost.synthesize_mixed` made for the loop as it runs.

    Parameters
    ----------
    model : LpvModel
    box : ParameterBox or (r1_min, r1_max, r2_min, r2_max)
    k : float
        Allowed factor over γ* (> 1).
    **kwargs
        `synthesize_sampled`'s keywords (dt, weights, noise, polytope, segments, ...).

    Returns
    -------
    SampledH2Design
        With ``gamma_bound = k γ*`` and ``gamma_star``.

    Raises
    ------
    InputError
        k not finite or not above 1, or what `synthesize_sampled` refuses.
    """
    k = mixed_factor(k)
    if "gamma_bound" in kwargs:
        raise InputError("synthesize_sampled_mixed sets gamma_bound = k gamma*: give k only")
    star = synthesize_sampled_hinf(model, box, **kwargs)
    d = synthesize_sampled(model, box, gamma_bound=k * star.gamma, **kwargs)
    return dataclasses.replace(d, gamma_star=star.gamma)


@dataclass(frozen=True)
class SampledHinfDesign(ObserverDesign):
    """A per-sample observer gain L_d with a certified ℓ2 gain γ from the held inputs to the
    position error at the samples (module notes): the H∞ design of the sampled observer as it
    runs, no disk. Run it with ``HinfObserver(design)`` (the "sampled" discretization) at the
    design's Δt.

    Attributes
    ----------
    dt : float
        The sample interval the gain is for (TU).
    """

    dt: float = math.nan
    #: L is a per-sample gain (at ``dt``): `filters.HinfObserver` runs it "sampled" only.
    per_sample: ClassVar[bool] = True

    def __repr__(self) -> str:
        return (
            f"SampledHinfDesign(gamma={self.gamma:.4g}, dt={self.dt:.4g}, "
            f"polytope={self.options.get('polytope')!r}, {len(self.vertices)} vertices, "
            f"status={self.status!r})"
        )

    def closed_loop(self, A: np.ndarray, C: np.ndarray, D: np.ndarray) -> tuple[Any, Any]:
        """(A_cl, B_cl) of the frozen sampled error system at continuous (A, C_y, D_w):
        A_cl = exp(A Δt) + L_d C_y and B_cl = [Γ, L_d D_w] for the held inputs (scipy's
        expm, independently of the core).

        Parameters
        ----------
        A, C, D : ndarray
            A (6, 6), C_y (6, 6), D_w (6, 9) of the weighted model.

        Returns
        -------
        (ndarray (6, 6), ndarray (6, 9))
        """
        Bw = np.zeros((6, 3))
        Bw[3:] = self.model.process_weight * np.eye(3)
        Ad, G = sampled_matrices(A, Bw, self.dt)
        return Ad + self.L @ C, np.hstack([G, self.L @ D[:, 3:]])

    def poles(self, r1: float, r2: float) -> np.ndarray:
        """Eigenvalues of the frozen *sampled* error dynamics A_cl = exp(A Δt) + L_d C_y
        (`closed_loop`): stable inside the unit circle. (The continuous design's poles of
        A + L C_y mean nothing for a per-sample gain.)

        Parameters
        ----------
        r1, r2 : float
            The frozen ranges (DU).

        Returns
        -------
        ndarray (6,) of complex
        """
        m = self.model.matrices([r1, r2])
        return np.linalg.eigvals(self.closed_loop(m.A, m.C_y, m.D_w)[0])

    def frozen_grid(self, n: int = 41, *, norms: bool = True) -> pd.DataFrame:
        """The frozen sampled loops on an n × n grid of the box: the spectral radius of A_cl
        (``stable``: below 1) and, when asked, the discrete H∞ norm of (A_cl, B_cl, C_z) for the
        held inputs (`frozen_hinf_norm`), which must not exceed γ.

        Parameters
        ----------
        n : int
            Points per range.
        norms : bool
            Also compute the H∞ norms (slower).

        Returns
        -------
        DataFrame
            r1, r2, spectral_radius, stable, hinf (NaN when unstable or not asked).
        """
        T = np.diag(np.asarray(self.scaling["T"], dtype=float))
        rho = _box_grid(self.box, n)
        m = self.model.matrices(rho)
        rows = []
        for k, (r1, r2) in enumerate(rho):
            Acl, Bcl = self.closed_loop(m.A[k], m.C_y[k], m.D_w[k])
            radius = float(np.abs(np.linalg.eigvals(Acl)).max())
            hinf = frozen_hinf_norm(Acl, Bcl, T, self.dt) if norms and radius < 1 else np.nan
            rows.append(
                {"r1": r1, "r2": r2, "spectral_radius": radius, "stable": radius < 1, "hinf": hinf}
            )
        return pd.DataFrame(rows)

    def verify(self, n: int = 11, *, truth: Any = None) -> pd.DataFrame:  # type: ignore[override]
        """The certificate checked with NumPy, scipy and python-control, independently of the
        core.

        Rows "vertex k": the smallest eigenvalue of the shift-form bounded real lemma of the
        Δt-weighted system (A_cl, B_cl/√Δt, √Δt C_z) with X = P⁻¹,
        [P, 0, P A_cl, P B_cl/√Δt; ·, γI, √Δt C_z, 0; ·, ·, P, 0; ·, ·, ·, γI] ≻ 0, in the
        core's balanced units and relative to ‖P‖ (must be > 0). Rows "grid": on an n × n grid
        of the box, at the exact frozen matrices (not affine in θ, so the vertices alone do not
        prove it there), that eigenvalue's minimum, the spectral radius of A_cl (< 1), and the
        largest frozen discrete H∞ norm of (A_cl, B_cl, C_z) (python-control with slycot)
        over γ, minus 1 (≤ 0). With `truth`: the observer's ℓ2 gain on that run with the true
        ranges over γ, minus 1 (`synthesis_crosscheck.empirical_gain`).

        Parameters
        ----------
        n : int
            Grid points per range.
        truth : simulation.Truth, optional
            A run at the design's Δt.

        Returns
        -------
        DataFrame
            lmi, value.
        """
        T = np.asarray(self.scaling["T"], dtype=float)
        omega, p_len = float(self.scaling["omega"]), float(self.scaling["p"])
        Tm, Ti = np.diag(T), np.diag(1 / T)
        Pb = Tm @ self.P @ Tm * (omega / p_len)
        gb = self.gamma / p_len
        rdt = math.sqrt(omega * self.dt)
        Cz = np.hstack([np.eye(3), np.zeros((3, 3))])
        Czb = Cz @ Tm / p_len
        scale = np.linalg.norm(Pb, 2)

        def shift_lmi(Acl: np.ndarray, Bcl: np.ndarray) -> float:
            a, b = Ti @ Acl @ Tm, Ti @ Bcl / rdt
            nw = b.shape[1]
            M = np.block(
                [
                    [Pb, np.zeros((6, 3)), Pb @ a, Pb @ b],
                    [np.zeros((3, 6)), gb * np.eye(3), rdt * Czb, np.zeros((3, nw))],
                    [(Pb @ a).T, rdt * Czb.T, Pb, np.zeros((6, nw))],
                    [(Pb @ b).T, np.zeros((nw, 3)), np.zeros((nw, 6)), gb * np.eye(nw)],
                ]
            )
            return float(np.linalg.eigvalsh((M + M.T) / 2).min()) / scale

        rows = []
        for k, th in enumerate(self.vertices):
            rows.append(
                {"lmi": f"vertex {k}", "value": shift_lmi(*self.closed_loop(*vertex_matrices(th)))}
            )
        rho = _box_grid(self.box, n)
        m = self.model.matrices(rho)
        worst = min(
            shift_lmi(*self.closed_loop(m.A[k], m.C_y[k], m.D_w[k])) for k in range(len(rho))
        )
        # The spectral radii and frozen norms are `frozen_grid`'s, on the same grid.
        grid = self.frozen_grid(n)
        norm = float(grid["hinf"].max()) if grid["stable"].all() else math.inf
        rows.append({"lmi": "grid: min eigenvalue", "value": worst})
        rows.append({"lmi": "grid: spectral radius", "value": float(grid["spectral_radius"].max())})
        rows.append({"lmi": "grid: frozen Hinf norm / gamma - 1", "value": norm / self.gamma - 1})
        if truth is not None:
            from .synthesis_crosscheck import empirical_gain

            g = empirical_gain(self, truth, rho="truth")
            rows.append(
                {
                    "lmi": "empirical l2 gain / gamma - 1 (rho true)",
                    "value": g["ratio"] / g["gamma"] - 1,
                }
            )
        return pd.DataFrame(rows)


def synthesize_sampled_hinf(
    model: LpvModel,
    box: object,
    *,
    dt: float | None = None,
    weights: str = "noise",
    noise: NoiseSpec | None = None,
    **options: Any,
) -> SampledHinfDesign:
    """Synthesize the per-sample gain of least certified ℓ2 gain γ from the held inputs to the
    position error of the sampled observer (module notes): the paper's H∞ design made for the
    loop as it runs, with no disk standing in for the sample rate.

    Parameters
    ----------
    model : LpvModel
        Its μ, and its weights when ``weights="model"``.
    box : ParameterBox or (r1_min, r1_max, r2_min, r2_max)
    dt : float, optional
        Sample interval (TU); default ``noise.dt``.
    weights : {"noise", "paper", "model"}
        As in `synthesis.synthesize` ("paper": the paper's W; "noise": the intensities of
        `noise`).
    noise : NoiseSpec, optional
    **options
        `guaranteed_cost.synthesize_h2`'s polytope, segments, epsilon, decouple, max_iter, tol
        (same defaults: the surface polytope).

    Returns
    -------
    SampledHinfDesign

    Raises
    ------
    InputError
        No dt and no noise to take it from, a bad dt or an unknown option.
    SynthesisError
        Infeasible or failed solve, or a solution that fails its own LMI re-check.
    """
    m, bx, opts, dt = _sampled_problem_inputs(model, box, dt, weights, noise, options)
    out = _core._synthesize_sampled_hinf(m._spec(), bx, opts, dt)
    return SampledHinfDesign(model=m, box=bx, options=opts, **out)


def _solve_cross_check(
    prob: Any, solver: str, solver_opts: dict[str, Any], start: float, key: str
) -> dict[str, Any]:
    """Solve a cross-check's cvxpy problem with `solver` at `synthesis_crosscheck`'s settings:
    the result dict with `key` (the optimum) NaN, for the caller to fill from the variables."""
    from .synthesis_crosscheck import SOLVER_SETTINGS, _solve

    settings = {**SOLVER_SETTINGS.get(solver.upper(), {}), **solver_opts}
    out: dict[str, Any] = {key: np.nan, "solver": solver, "settings": settings, "L": None}
    _solve(prob, solver, settings, start, out)
    return out


def _per_sample_gain(sc: dict[str, Any], P: np.ndarray, Y: np.ndarray, dt: float) -> np.ndarray:
    """L_d = Δt L_δ from a balanced δ-form solution: L_δ = (ω/η) T P̄⁻¹ Ȳ, as the core maps
    the continuous gain back (``src/synthesis.rs``, `ScaledProblem::unscale`)."""
    return np.diag(np.asarray(sc["T"])) @ np.linalg.solve(P, Y) * (sc["omega"] / sc["eta"]) * dt


def cvxpy_sampled(design: SampledH2Design, solver: str = "CLARABEL", **solver_opts: Any) -> dict:
    """Solve a sampled design's LMIs again with cvxpy, on the full 6-state problem.

    The δ-form LMIs of ``src/discrete_synthesis.rs`` per vertex,
    [He(M), √Δτ M, (√ω/h)(P B̄_δ + Y D̄_w); ·, −P, 0; ·, ·, −I] ≺ 0 with M = P Ā_δ + Y C̄
    (bordered by the output for a mixed design), [Z, C̄_z; C̄_zᵀ, P] ≻ 0, minimize tr Z, on
    the core's balanced data (`_sampled_problem`) at the design's H2 scale h; the bound is
    p² h² tr Z.

    Parameters
    ----------
    design : SampledH2Design
    solver : str
        A cvxpy solver name.
    **solver_opts
        Settings over `synthesis_crosscheck.SOLVER_SETTINGS[solver]`.

    Returns
    -------
    dict
        bound (DU², NaN when the solver failed), status, solver, settings, time (s), L (L_d).
    """
    import cvxpy as cp

    start = time.perf_counter()
    data = _core._sampled_problem(design.model._spec(), design.box, design.options, design.dt)
    eps, sc = data["epsilon"], data["scaling"]
    h = float(design.scaling["h2_scale"])
    root, rdt = math.sqrt(sc["omega"]) / h, math.sqrt(data["dtau"])
    P = cp.Variable((6, 6), symmetric=True)
    Y = cp.Variable((6, 6))
    Z = cp.Variable((3, 3), symmetric=True)
    Cz = data["C_z"]
    cost = cp.bmat([[Z, Cz], [Cz.T, P]])
    cons = [P >> eps * np.eye(6), 0.5 * (cost + cost.T) >> eps * np.eye(9)]
    g = design.gamma_bound
    for A, B, C, D in zip(data["A_delta"], data["B_delta"], data["C"], data["D_w"], strict=True):
        M = P @ A + Y @ C
        Bc = root * (P @ B + Y @ D)
        G = cp.bmat([[M + M.T, rdt * M, Bc], [rdt * M.T, -P, np.zeros((6, 9))],
                     [Bc.T, np.zeros((9, 6)), -np.eye(9)]])  # fmt: skip
        if g is not None:
            # The mixed design's output border (its row divided by γ, as the core poses it).
            c = Cz.T * (h / (math.sqrt(sc["omega"]) * g / sc["p"]))
            G = cp.bmat([[G, np.vstack([c, rdt * c, np.zeros((9, 3))])],
                         [np.hstack([c.T, rdt * c.T, np.zeros((3, 9))]), -np.eye(3)]])  # fmt: skip
        n = G.shape[0]
        cons.append(0.5 * (G + G.T) << -eps * np.eye(n))
    prob = cp.Problem(cp.Minimize(cp.trace(Z)), cons)
    out = _solve_cross_check(prob, solver, solver_opts, start, "bound")
    if P.value is None or Y.value is None or Z.value is None:
        return out
    out["L"] = _per_sample_gain(sc, P.value, Y.value, design.dt)
    out["bound"] = float(np.trace(Z.value)) * sc["p"] ** 2 * h * h
    return out


def cvxpy_sampled_hinf(
    design: SampledHinfDesign, solver: str = "CLARABEL", **solver_opts: Any
) -> dict:
    """Solve a sampled H∞ design's LMIs again with cvxpy, on the full 6-state problem.

    The δ-form bounded real lemma of ``src/discrete_synthesis.rs`` per vertex, blocks
    (e, w, z, P): [He(M), P B̄_δ + Y D̄_w, C̄_zᵀ, √Δτ M; ·, −γ I, 0, 0; ·, ·, −γ I, √Δτ C̄_z;
    ·, ·, ·, −P] ≺ 0 with M = P Ā_δ + Y C̄, P ≻ 0, minimize γ, on the core's balanced data
    (`_sampled_problem`); γ = p γ̄.

    Parameters
    ----------
    design : SampledHinfDesign
    solver : str
        A cvxpy solver name.
    **solver_opts
        Settings over `synthesis_crosscheck.SOLVER_SETTINGS[solver]`.

    Returns
    -------
    dict
        gamma (NaN when the solver failed), status, solver, settings, time (s), L (L_d).
    """
    import cvxpy as cp

    start = time.perf_counter()
    data = _core._sampled_problem(design.model._spec(), design.box, design.options, design.dt)
    eps, sc = data["epsilon"], data["scaling"]
    rdt = math.sqrt(data["dtau"])
    P = cp.Variable((6, 6), symmetric=True)
    Y = cp.Variable((6, 6))
    gamma = cp.Variable()
    Cz = data["C_z"]
    cons = [P >> eps * np.eye(6)]
    I3, I9 = np.eye(3), np.eye(9)
    for A, B, C, D in zip(data["A_delta"], data["B_delta"], data["C"], data["D_w"], strict=True):
        M = P @ A + Y @ C
        Bc = P @ B + Y @ D
        G = cp.bmat([[M + M.T, Bc, Cz.T, rdt * M],
                     [Bc.T, -gamma * I9, np.zeros((9, 3)), np.zeros((9, 6))],
                     [Cz, np.zeros((3, 9)), -gamma * I3, rdt * Cz],
                     [rdt * M.T, np.zeros((6, 9)), rdt * Cz.T, -P]])  # fmt: skip
        cons.append(0.5 * (G + G.T) << -eps * np.eye(24))
    prob = cp.Problem(cp.Minimize(gamma), cons)
    out = _solve_cross_check(prob, solver, solver_opts, start, "gamma")
    if P.value is None or Y.value is None or gamma.value is None:
        return out
    out["L"] = _per_sample_gain(sc, P.value, Y.value, design.dt)
    out["gamma"] = float(gamma.value) * sc["p"]
    return out
