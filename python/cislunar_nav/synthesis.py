"""H∞ observer synthesis by LMIs, solved in Rust with Clarabel (the paper used hinfstruct).

The error system of eq. ``estim-error`` has ‖z̃‖₂ ≤ γ‖w‖₂ for every parameter trajectory in a
polytope containing all reachable θ = (s, 1/r1, 1/r2, W1, W2), however fast it varies, when one
P ≻ 0 satisfies the bounded real lemma at every vertex (with Y = P L, affine in P, Y, γ and θ).
That is a stronger guarantee than the paper's frozen-parameter design. Pole regions (a decay
rate, a disk) and a gain bound are LMIs on the same P (Chilali–Gahinet).

The LMIs are posed in balanced units (time scaled by √s_max, states by the position error a
bearing error makes, measurements by the noise level) because the paper's data span
s ≈ 2 … 9000 and weights 2.4e-4 … 2.4e-3 rad against a unit process channel; the results are
mapped back exactly. See ``src/synthesis.rs`` for the derivation.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from . import _core
from ._arrays import as_count, as_flag, as_number
from ._core import InputError, SynthesisError
from .design_weights import (
    _UNSET,
    NoiseSpec,
    UnboundedBandwidthWarning,
    _scenario_defaults,
    weighted_model,
)
from .model import LpvModel
from .parameter_box import as_box

if TYPE_CHECKING:
    from .filters.estimator import Dmc

__all__ = [
    "NoiseSpec",
    "ObserverDesign",
    "SynthesisError",
    "UnboundedBandwidthWarning",
    "crosscheck",
    "synthesize",
]


@dataclass(frozen=True)
class ObserverDesign:
    """A synthesized observer gain with its certificate.

    Attributes
    ----------
    L : ndarray (6, 6), or (9, 6) with ``dmc``
        Gain of eq. ``obs`` (run it with `filters.HinfObserver`); with ``dmc`` its last three
        rows are the acceleration states' gain.
    P : ndarray (6, 6), or (9, 9) with ``dmc``
        Lyapunov matrix of the bounded real lemma (original coordinates).
    gamma : float
        Certified L2 gain from w to the position error C_z e (with ``dmc``, w includes the
        acceleration states' driving noise).
    vertices : ndarray (V, 5)
        θ = (s, 1/r1, 1/r2, W1, W2) at the polytope's vertices.
    status, iterations, solve_time
        Clarabel's report.
    scaling : dict
        The balanced units (ω, T, p, η; with ``dmc`` the accelerations' scale
        ``accel_scale``) the LMIs were posed in.
    model, box, options
        What was synthesized.
    dmc : filters.Dmc or None
        The three Gauss–Markov acceleration states the design carries (`synthesize`'s
        ``dmc``), None for the plain model.
    """

    L: np.ndarray
    P: np.ndarray
    gamma: float
    vertices: np.ndarray
    status: str
    iterations: int
    solve_time: float
    scaling: dict[str, Any]
    model: LpvModel
    box: tuple[float, float, float, float]
    options: dict[str, Any] = field(default_factory=dict)
    dmc: Dmc | None = None

    def __repr__(self) -> str:
        # One line: the arrays (L, P, 32+ vertices) are attributes, not the summary.
        disk = self.options.get("disk_radius")
        bx = ", ".join(f"{v:.4g}" for v in self.box)
        comp = "" if self.dmc is None else f"dmc=(tau={self.dmc.tau:g}, sigma={self.dmc.sigma:g}), "
        return (
            f"ObserverDesign(gamma={self.gamma:.4g}, max_speed={disk!r}, {comp}"
            f"polytope={self.options.get('polytope', 'box')!r}, {len(self.vertices)} vertices, "
            f"box=({bx}), status={self.status!r})"
        )

    # -- independent checks --------------------------------------------------------------
    def _vertex_matrices(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return vertex_matrices(theta)

    def _congruence(self) -> tuple[np.ndarray, float]:
        """T and ω of the balanced units, to evaluate the LMIs where they are well scaled."""
        return np.asarray(self.scaling["T"], dtype=float), float(self.scaling["omega"])

    def verify(self, truth: Any = None) -> pd.DataFrame:
        """Largest eigenvalue of every LMI at the design, recomputed with NumPy; with `truth`,
        the L2 gain the observer shows on that run against γ.

        The bounded real lemma at each vertex, [He(P A_cl), P B_cl, C_zᵀ; ·, −γI, 0; ·, 0, −γI]
        with A_cl = A + L C_y, B_cl = B_w + L D_w, is evaluated after the congruence
        diag(T, I, I), time scale ω and a positive factor, which change no sign but keep the
        entries O(1) so that roundoff cannot flip one (in raw units the matrix spans 15 orders
        of magnitude). With ``dmc`` on the compensated matrices of
        `guaranteed_cost.compensated_matrices` (9 states, 12 inputs; the accelerations scaled
        by T_v ω, T_v the velocity scale). Negative margins certify the design; the last row
        is −λ_min(P). The frozen grid of the γ certificate is `synthesis_crosscheck.crosscheck`.

        Parameters
        ----------
        truth : simulation.Truth, optional
            A run to simulate the loop on: the row "empirical L2 gain / gamma - 1 (rho true)"
            (`synthesis_crosscheck.empirical_gain` with the true ranges, where the loop is the
            certified LPV error system up to the sampling; ≤ 0 when the certificate holds).
            With the measured ranges the range solver's error is not an input of w, so that
            ratio is a measurement, not a check (`empirical_gain`).

        Returns
        -------
        DataFrame
            One row per LMI (``lmi``, ``max_eig``, ``norm``): ``max_eig`` negative everywhere for
            a valid certificate.
        """
        T, omega = self._congruence()
        p_len = float(self.scaling["p"])
        if self.dmc is not None:
            T = np.concatenate([T, np.full(3, T[3] * omega)])
        Tm = np.diag(T)
        Ti = np.diag(1 / T)
        Pbar = Tm @ self.P @ Tm * (omega / p_len)
        q = self.model.process_weight
        Bw0 = np.zeros((6, 9))
        Bw0[3:, :3] = q * np.eye(3)
        gbar = self.gamma / p_len
        rows = []
        for k, th in enumerate(self.vertices):
            A0, C0, D0 = self._vertex_matrices(th)
            A, Bw, C, D = self._matrices(A0, Bw0, C0, D0)
            n, nw = Bw.shape
            Cz = np.hstack([np.eye(3), np.zeros((3, n - 3))])
            Acl = Ti @ (A + self.L @ C) @ Tm / omega
            Bcl = Ti @ (Bw + self.L @ D) / omega
            Czb = Cz @ Tm / p_len
            M = np.block(
                [
                    [Pbar @ Acl + Acl.T @ Pbar, Pbar @ Bcl, Czb.T],
                    [Bcl.T @ Pbar, -gbar * np.eye(nw), np.zeros((nw, 3))],
                    [Czb, np.zeros((3, nw)), -gbar * np.eye(3)],
                ]
            )
            lam = float(np.linalg.eigvalsh((M + M.T) / 2).max())
            rows.append({"lmi": f"BRL vertex {k}", "max_eig": lam, "norm": np.linalg.norm(M, 2)})
        rows.append(
            {
                "lmi": "-P",
                "max_eig": float(-np.linalg.eigvalsh(Pbar).min()),
                "norm": float(np.linalg.norm(Pbar, 2)),
            }
        )
        if truth is not None:
            from .synthesis_crosscheck import empirical_gain

            g = empirical_gain(self, truth, rho="truth")
            rows.append(
                {
                    "lmi": "empirical L2 gain / gamma - 1 (rho true)",
                    "max_eig": g["ratio"] / g["gamma"] - 1,
                    "norm": 1.0,
                }
            )
        return pd.DataFrame(rows)

    def _matrices(
        self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B_w, C_y, D_w) of the model the design was made on: the plain ones, or with
        ``dmc`` the compensated ones (`guaranteed_cost.compensated_matrices`)."""
        if self.dmc is None:
            return A, B, C, D
        from .guaranteed_cost import compensated_matrices

        return compensated_matrices(A, B, C, D, self.dmc)

    def poles(self, r1: float, r2: float) -> np.ndarray:
        """Eigenvalues of the frozen error dynamics A(ρ) + L C_y(ρ) (per TU).

        Parameters
        ----------
        r1, r2 : float
            The frozen ranges (DU).

        Returns
        -------
        ndarray (6,) of complex, or (9,) with ``dmc``
            The eigenvalues.
        """
        m = self.model.matrices([r1, r2])
        A, _, C, _ = self._matrices(m.A, m.B_w, m.C_y, m.D_w)
        return np.linalg.eigvals(A + self.L @ C)

    def frozen_grid(self, n: int = 41, *, norms: bool = True) -> pd.DataFrame:
        """Frozen-parameter check on an n × n grid of the box with python-control: the poles
        of A + L C_y (Hurwitz?) and, when asked, the H∞ norm of the error system (eq.
        ``estim-error``, w → C_z e), which must not exceed γ. See
        `cislunar_nav.synthesis_crosscheck.frozen_grid`.

        Parameters
        ----------
        n : int
            Points per range.
        norms : bool
            Also compute the H∞ norms (slower).

        Returns
        -------
        DataFrame
            One row per grid point (see `synthesis_crosscheck.frozen_grid`).
        """
        from .synthesis_crosscheck import frozen_grid

        return frozen_grid(self, n=n, norms=norms)


def _checked_count(v: Any, name: str) -> int:
    as_count(v, name)
    return int(v)


def _segments(segments: Any) -> tuple[int, int]:
    """(m1, m2) as two integers; the core checks their range and product."""
    if isinstance(segments, (str, bytes)) or not hasattr(segments, "__len__"):
        raise TypeError(f"segments must be a pair of integers, got {segments!r}")
    if len(segments) != 2:
        raise InputError(f"segments must be a pair (m1, m2), got {segments!r}")
    if any(isinstance(v, bool) or not isinstance(v, numbers.Integral) for v in segments):
        raise TypeError(f"segments must be a pair of integers, got {segments!r}")
    return int(segments[0]), int(segments[1])


def synthesize(
    model: Any,
    box: object = None,
    *,
    weights: str = "paper",
    noise: NoiseSpec | None = None,
    decay_rate: float | None = None,
    max_speed: Any = _UNSET,
    gain_bound: float | None = None,
    epsilon: float = 1e-7,
    polytope: str = "box",
    segments: tuple[int, int] = (1, 3),
    scale: bool = True,
    decouple: bool = True,
    max_iter: int = 200,
    tol: float = 1e-9,
    dmc: Dmc | None = None,
) -> ObserverDesign:
    """Synthesize a constant H∞ observer gain L over a parameter box, on the plain model or,
    with `dmc`, on the model with three Gauss–Markov acceleration states.

    Parameters
    ----------
    model : LpvModel or Scenario
        The model; its μ is used, and its weights when ``weights="model"``. A
        `simulation.Scenario` stands for ``LpvModel.paper(sc.box, mu=sc.mu)`` and supplies the
        defaults of `box` (``sc.box``), `max_speed` (``sc.max_speed``, the disk 1/Δt of its
        sample interval) and `noise` (``sc.noise_spec()``).
    box : ParameterBox or (r1_min, r1_max, r2_min, r2_max), optional
        The range box the guarantee holds on (the paper's Table I). Required with an
        `LpvModel`; default the scenario's box with a `Scenario`.
    weights : {"paper", "model", "noise"}
        "paper": the paper's B_w, D_w (unit process channel, W from 50″ to 500″ across `box`,
        in radians). "model": the model's own weights. "noise": the intensities a scenario
        draws (`noise`, a `NoiseSpec`), so the design trades process against measurement noise
        as the data do.
    decay_rate : float, optional
        α: all closed-loop eigenvalues left of −α (per TU), for every parameter value.
    max_speed : float or None, optional
        R: all eigenvalues inside the disk |λ| < R (per TU). Bounds the observer bandwidth so
        that a sampled implementation is well posed; without it the paper-weighted optimum has
        no finite bandwidth (γ is approached as the poles go to infinity). Default: the
        scenario's ``max_speed`` when `model` is a `Scenario`; with an `LpvModel` and no value
        an `UnboundedBandwidthWarning` says the design has no pole region. ``None`` asks for
        the unbounded design explicitly (no warning).
    gain_bound : float, optional
        κ: ‖L‖₂ ≤ κ, through P ≽ βI and ‖Y‖ ≤ κβ (β > 0 free) in the balanced units. Sufficient,
        not necessary: ‖P⁻¹Y‖ ≤ ‖P⁻¹‖‖Y‖ and the balancing add some conservatism.
    epsilon : float
        Margin of the strict LMIs (balanced units).
    polytope : {"box", "segments"}
        The θ box (32 vertices), or the hull of per-segment boxes along each range
        (`segments` = (m1, m2), m2 spaced geometrically), which keeps large s with small r2.
    scale : bool
        Pose the LMIs in balanced units (recommended; False is for comparison).
    decouple : bool
        Solve the in-plane and out-of-plane parts as two LMI blocks sharing γ. Exact: the
        model's axis structure makes the block-diagonal problem equivalent to the full one
        (``src/synthesis.rs``, AXIS_BLOCKS); False solves the full 6-state LMIs.
    max_iter : int
        Clarabel's iteration limit.
    tol : float
        Clarabel's gap and feasibility tolerance, in [1e-12, 1e-3]: looser ones certify
        nothing (at 1e3 the solver stopped at its starting point with an unstable gain), and
        tighter ones are beyond double precision (at 1e-17 Clarabel broke down).
    dmc : filters.Dmc, optional
        Design on the model with three first-order Gauss–Markov acceleration states appended
        (dynamic model compensation as augmented states, ``src/dmc_design.rs``): state
        [x; a], ẋ = A(ρ)x + B_a a + B_w w, ȧ = −a/τ + √q w_a, B_a = [0; I₃], q = 2σ_a²/τ (the
        EKF's compensation model and defaults), the same LMIs (bounded real lemma, pole
        regions, polytope, weights) on 9 states; L is (9, 6) and `filters.HinfObserver` runs
        it with the accelerations. γ then bounds the L2 gain from (w, w_a) to the position
        error. Not with `gain_bound`.

    Every LMI is evaluated again at the solution; a design that fails that re-check is never
    returned (SynthesisError).

    Returns
    -------
    ObserverDesign

    Raises
    ------
    SynthesisError
        Infeasible or failed solve (the message has Clarabel's status), or a solution that
        fails its own LMI re-check.
    ValueError
        A bad box, weight or option; `dmc` not a `filters.Dmc`, or its τ or σ_a out of range
        (the message names the field: "dmc tau", "dmc sigma").
    """
    from .filters.estimator import Dmc

    if dmc is not None and not isinstance(dmc, Dmc):
        raise InputError(f"dmc must be a filters.Dmc or None, got {dmc!r}")
    model, box, noise, max_speed = _scenario_defaults(model, box, noise, max_speed)
    bx = as_box(box)
    m = weighted_model(model, bx, weights, noise)
    opts = dict(
        decay_rate=_opt(decay_rate, "decay_rate"),
        disk_radius=None if max_speed is _UNSET else _opt(max_speed, "max_speed"),
        gain_bound=_opt(gain_bound, "gain_bound"),
        epsilon=as_number(epsilon, "epsilon"),
        polytope=str(polytope),
        segments=_segments(segments),
        scale=as_flag(scale, "scale"),
        decouple=as_flag(decouple, "decouple"),
        max_iter=_checked_count(max_iter, "max_iter"),
        tol=as_number(tol, "tol"),
    )
    out = _core._synthesize(m._spec(), bx, opts, None if dmc is None else _dmc_spec(dmc))
    if max_speed is _UNSET:  # after the solve: bad input or a failed solve is an error, not this
        warnings.warn(
            "synthesize: no max_speed, so the design has no pole region and its bandwidth is "
            "unbounded (the paper-weighted poles reach 4e9 per TU); pass max_speed=R (e.g. a "
            "Scenario's max_speed, 1/dt) or max_speed=None to ask for it explicitly",
            UnboundedBandwidthWarning,
            stacklevel=2,
        )
    return ObserverDesign(model=m, box=bx, options=opts, dmc=dmc, **out)


def _dmc_spec(dmc: Dmc) -> tuple[float, float]:
    """(τ, σ_a) of a `filters.Dmc` as the core takes them; the core checks their range and
    names the field ("dmc tau", "dmc sigma").

    Parameters
    ----------
    dmc : filters.Dmc

    Returns
    -------
    (float, float)
    """
    return as_number(dmc.tau, "dmc tau"), as_number(dmc.sigma, "dmc sigma")


def vertex_matrices(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A(θ), C_y(θ), D_w(θ) written out again in NumPy from the paper's formulas (eqs.
    ``lft_dynamics``, ``sensor``), independently of the core.

    Parameters
    ----------
    theta : array_like (5,)
        θ = (s, 1/r1, 1/r2, W1, W2).

    Returns
    -------
    (ndarray (6, 6), ndarray (6, 6), ndarray (6, 9))
        A, C_y, D_w.
    """
    s, u1, u2, w1, w2 = theta
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3, 0] = A[4, 1] = 1 - s
    A[5, 2] = -s
    A[3, 4], A[4, 3] = 2.0, -2.0
    C = np.zeros((6, 6))
    C[:3, :3] = -u1 * np.eye(3)
    C[3:, :3] = -u2 * np.eye(3)
    D = np.zeros((6, 9))
    D[:3, 3:6] = w1 * np.eye(3)
    D[3:, 6:] = w2 * np.eye(3)
    return A, C, D


def _opt(v: float | None, name: str) -> float | None:
    if v is None:
        return None
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be positive and finite, got {v!r}")
    return v


def crosscheck(
    design: ObserverDesign,
    *,
    solvers: tuple[str, ...] = ("CLARABEL",),
    grid: int = 41,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Cross-check a design: the same LMIs in cvxpy with each solver (γ and time), and the
    frozen-parameter grid with python-control (all Hurwitz, max H∞ norm against γ).

    Cost on the paper's design (2-core machine): cvxpy + Clarabel about 1 s, the 41 × 41 grid
    about 2 s. SCS, a first-order solver, is not in the default: it adds 1–2 s on designs
    without a pole region and 15–45 s on designs with the disk (``max_speed``), where it runs
    to its 20 000-iteration limit (`synthesis_crosscheck.SOLVER_SETTINGS` states every
    solver's settings). Pass ``solvers=("CLARABEL", "SCS")`` for the second opinion.

    Parameters
    ----------
    design : ObserverDesign
        The design to check.
    solvers : tuple of str
        cvxpy solvers to solve the design's LMIs again with.
    grid : int
        Points per range of the frozen-parameter grid (grid² frozen systems).
    progress : bool, optional
        Report progress over the steps: a tqdm bar on a terminal, log lines otherwise
        (`cislunar_nav._progress`). None or True: reported; False: silent.

    Returns
    -------
    dict
        ``{"cvxpy": {solver: result}, "grid": DataFrame, "max_frozen_hinf": float,
        "all_hurwitz": bool}``; each result is `synthesis_crosscheck.cvxpy_synthesis`'s
        (gamma, status, solver, version, settings, time, iterations, L).
    """
    from ._progress import Progress
    from .synthesis_crosscheck import cvxpy_synthesis, frozen_grid

    if getattr(design, "per_sample", False):
        raise InputError(
            f"crosscheck is for continuous designs, got a per-sample {type(design).__name__}: "
            "use discrete_synthesis.cvxpy_sampled_hinf and its verify()"
        )
    if isinstance(solvers, str) or not all(isinstance(x, str) for x in solvers):
        raise TypeError(f"solvers must be a sequence of solver names, got {solvers!r}")
    # grid² frozen systems: 1000 (10⁶ systems, ~600 times the default) bounds time and memory.
    if isinstance(grid, bool) or not isinstance(grid, numbers.Integral) or not 2 <= grid <= 1000:
        raise InputError(f"grid must be an integer between 2 and 1000, got {grid!r}")
    results = {}
    enabled = progress is None or bool(progress)
    with Progress(len(solvers) + 1, "crosscheck", "step", enabled=enabled) as bar:
        for s in solvers:
            bar.set_postfix_str(f"cvxpy + {s}")
            results[s] = cvxpy_synthesis(design, s)
            bar.update()
        bar.set_postfix_str(f"frozen grid {grid}×{grid}")
        g = frozen_grid(design, n=grid)
        bar.update()
    return {
        "cvxpy": results,
        "grid": g,
        "max_frozen_hinf": float(g["hinf"].max()),
        "all_hurwitz": bool(g["hurwitz"].all()),
    }
