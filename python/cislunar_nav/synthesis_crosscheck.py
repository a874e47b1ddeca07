"""Independent checks of a synthesis: the same LMIs in cvxpy (Clarabel and SCS), and frozen-
parameter checks with python-control.

`cvxpy_synthesis` poses exactly the LMIs the Rust core solves (the balanced data come from the
core's `_synthesis_problem`, the LMIs are written here again in cvxpy's language), so the two γ
must agree to the solvers' accuracy. `frozen_grid` checks, on a grid of (r1, r2) with
python-control, that every frozen error system (eq. ``estim-error``) is stable and has an H∞
norm at most γ. python-control's norm does not check stability, so poles are checked first;
the norm is slycot's (AB13DD, tolerance 1e-12): python-control's scipy fallback decides "on
the imaginary axis" with an absolute tolerance of 1e-8 and overestimates these norms by about
2e-7 relative, enough to put a frozen norm above a certified γ that is tight. The norm is
computed on the time-scaled system (frequency ω·s), which has the same H∞ norm and keeps the
Hamiltonian test accurate when the poles span 1e1 … 1e6 per TU.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np
import pandas as pd

from . import _core


def _problem_data(design: Any) -> dict[str, Any]:
    # A compensated design (``dmc``, H∞ or H2) is checked on its 9-state problem.
    dmc = getattr(design, "dmc", None)
    spec = None if dmc is None else (float(dmc.tau), float(dmc.sigma))
    return _core._synthesis_problem(design.model._spec(), design.box, design.options, spec)


# Each solver's settings, stated rather than left to cvxpy's defaults (which move between
# releases). The problem handed to both is the core's balanced one (`_synthesis_problem`: states
# scaled by the position error a bearing error makes, time by ω, γ by p), so its entries are O(1)
# and the same tolerances mean the same thing on the "paper" and "noise" presets.
SOLVER_SETTINGS: dict[str, dict[str, Any]] = {
    # Interior point: 200 iterations as in the core (src/lmi.rs, SolveSettings), 1e-8 on the
    # gap and feasibility. The core asks 1e-9 of its decoupled problem; on the full 6-state
    # problem posed here Clarabel reaches 1e-8 ("optimal") and at 1e-9 stops "almost solved"
    # at the same γ (to 1e-10).
    "CLARABEL": {"max_iter": 200, "tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8},
    # SCS is first order. normalize=False: the data are balanced already; SCS's own
    # equilibration on top of them gives NaN iterates with SCS 3.3 on the "noise" preset
    # ("error in project_cones"), and without it both presets converge (γ to about 1e-6
    # relative). 20 000 iterations: 1–2 s without a pole region, 15–45 s with the disk.
    "SCS": {
        "normalize": False,
        "eps_abs": 1e-7,
        "eps_rel": 1e-7,
        "eps_infeas": 1e-9,
        "max_iters": 20_000,
    },
}


def _solve(prob: Any, solver: str, settings: dict[str, Any], start: float, out: dict) -> None:
    """Solve `prob` with `solver`, recording into `out` the status (a solver failure is a
    status, not an exception: the test reports it with the solver's settings), the
    warnings the solver raised and the time since `start`."""
    import cvxpy as cp

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            prob.solve(solver=solver, **settings)
            out["status"] = prob.status
        except cp.error.SolverError as e:
            out["status"] = f"solver_error: {e}"
    out["warnings"] = [str(w.message) for w in caught]
    out["time"] = time.perf_counter() - start


def solver_version(solver: str) -> str:
    """The installed version of a cvxpy solver's Python package ("?" when unknown)."""
    from importlib import metadata

    try:
        return metadata.version(solver.lower())
    except metadata.PackageNotFoundError:
        return "?"


def cvxpy_synthesis(design: Any, solver: str = "CLARABEL", **solver_opts: Any) -> dict[str, Any]:
    """Solve the design's LMIs again with cvxpy and `solver`.

    The LMIs are those of ``src/synthesis.rs`` (bounded real lemma per vertex, optional decay
    rate, disk and gain bound), written again in cvxpy on the core's balanced data. The disk
    LMI is divided by its radius R (an equivalent LMI with O(1) entries; the core's margin ε
    becomes ε/R), which a first-order solver needs: in R·P form SCS stalls at 2 % from γ.

    Parameters
    ----------
    design : ObserverDesign
        The design to check; its options select the LMIs.
    solver : str
        A cvxpy solver name; "CLARABEL" and "SCS" have stated settings (`SOLVER_SETTINGS`).
    **solver_opts
        Settings that override `SOLVER_SETTINGS[solver]`.

    Returns
    -------
    dict
        gamma (original units, NaN when the solver failed), status (cvxpy's, or
        "solver_error: ..." when the solver raised), solver, version, settings, time (s,
        problem build plus solve), iterations (when the solver reports them), warnings
        (cvxpy's, e.g. "Solution may be inaccurate", kept here rather than raised), L.
    """
    import cvxpy as cp

    start = time.perf_counter()
    data = _problem_data(design)
    eps = data["epsilon"]
    Bw, Cz = data["B_w"], data["C_z"]
    # 6 states and 9 inputs, or 9 and 12 for a compensated design (``dmc``).
    n, nw = Bw.shape
    P = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, 6))
    g = cp.Variable()
    bounded = data["gain_bound"] is not None
    beta = cp.Variable() if bounded else 0.0
    cons = [P - beta * np.eye(n) >> eps * np.eye(n)]
    for A, C, D in zip(data["A"], data["C"], data["D_w"], strict=True):
        X = P @ A + Y @ C
        M = cp.bmat(
            [
                [X + X.T, P @ Bw + Y @ D, Cz.T],
                [(P @ Bw + Y @ D).T, -g * np.eye(nw), np.zeros((nw, 3))],
                [Cz, np.zeros((3, nw)), -g * np.eye(3)],
            ]
        )
        cons.append(0.5 * (M + M.T) << -eps * np.eye(n + nw + 3))
        cons += _pole_regions(data, P, X, eps)
    if bounded:
        k = data["gain_bound"]
        G = cp.bmat([[k * beta * np.eye(6), Y.T], [Y, k * beta * np.eye(n)]])
        cons += [0.5 * (G + G.T) >> 0, beta >= eps]
    prob = cp.Problem(cp.Minimize(g), cons)
    settings = {**SOLVER_SETTINGS.get(solver.upper(), {}), **solver_opts}
    out: dict[str, Any] = {
        "gamma": np.nan,
        "solver": solver,
        "version": solver_version(solver),
        "settings": settings,
        "iterations": None,
        "L": None,
    }
    _solve(prob, solver, settings, start, out)
    stats = prob.solver_stats
    if stats is not None:
        out["iterations"] = stats.num_iters
    if P.value is None or Y.value is None or g.value is None:
        return out
    sc = data["scaling"]
    T = np.asarray(sc["T"])
    out["L"] = np.diag(T) @ np.linalg.solve(P.value, Y.value) * (sc["omega"] / sc["eta"])
    out["gamma"] = float(g.value) * sc["p"]
    return out


def describe(result: dict[str, Any]) -> str:
    """One line naming a cvxpy result's solver, version, status, iterations and γ."""
    return (
        f"{result['solver']} {result['version']}: status {result['status']!r}, "
        f"{result['iterations']} iterations, gamma {result['gamma']:.6e}, "
        f"settings {result['settings']}"
    )


def frozen_grid(design: Any, n: int = 41, *, norms: bool = True) -> pd.DataFrame:
    """Poles and H∞ norms of the frozen error systems on an n × n grid of the box.

    Returns a DataFrame with one row per grid point: r1, r2, the largest real part of the
    poles, whether the system is Hurwitz, and the H∞ norm (NaN when unstable or not asked).
    """
    import control

    r1s = np.linspace(design.box[0], design.box[1], n)
    r2s = np.linspace(design.box[2], design.box[3], n)
    rho = np.array([(a, b) for a in r1s for b in r2s])
    m = design.model.matrices(rho)
    T = np.asarray(design.scaling["T"], dtype=float)
    omega = float(design.scaling["omega"])
    if getattr(design, "dmc", None) is not None:
        # The compensated design's 9 states: the accelerations scaled by T_v ω.
        T = np.concatenate([T, np.full(3, T[3] * omega)])
    Tm, Ti = np.diag(T), np.diag(1 / T)
    rows = []
    for k, (r1, r2) in enumerate(rho):
        A, Bw, C, D = design._matrices(m.A[k], m.B_w, m.C_y[k], m.D_w[k])
        Acl = A + design.L @ C
        Bcl = Bw + design.L @ D
        Cz = np.hstack([m.C_z, np.zeros((3, T.size - 6))])
        poles = np.linalg.eigvals(Acl)
        stable = bool(np.all(poles.real < 0))
        hinf = np.nan
        if norms and stable:
            # Same transfer function, frequency scaled by ω and states by T (see module notes).
            a = Ti @ Acl @ Tm / omega
            b = Ti @ Bcl / omega
            sys = control.ss(a, b, Cz @ Tm, np.zeros((3, Bw.shape[1])))
            hinf = float(control.norm(sys, p="inf", method="slycot", tol=1e-12))
        rows.append(
            {
                "r1": r1,
                "r2": r2,
                "max_real_pole": float(poles.real.max()),
                "fastest_pole": float(np.abs(poles).max()),
                "hurwitz": stable,
                "hinf": hinf,
            }
        )
    return pd.DataFrame(rows)


def _pole_regions(data: dict[str, Any], P: Any, X: Any, eps: float) -> list[Any]:
    """The pole-region LMIs of one vertex, as the core's `add_pole_regions` (src/synthesis.rs)
    states them on the balanced data, X = P A + Y C: the decay rate He(X) + 2αP ≺ 0 and the
    disk [−rP, Xᵀ; X, −rP] ≺ 0 (here divided by r)."""
    import cvxpy as cp

    n = P.shape[0]
    cons = []
    if data["decay_rate"] is not None:
        cons.append(X + X.T + 2 * data["decay_rate"] * P << -eps * np.eye(n))
    if data["disk_radius"] is not None:
        r = data["disk_radius"]
        D2 = cp.bmat([[-P, X.T / r], [X / r, -P]])
        cons.append(0.5 * (D2 + D2.T) << -(eps / r) * np.eye(2 * n))
    return cons


def cvxpy_h2(design: Any, solver: str = "CLARABEL", **solver_opts: Any) -> dict[str, Any]:
    """Solve an H2 (or mixed) design's LMIs again with cvxpy and `solver`.

    The LMIs of ``src/guaranteed_cost.rs`` on the full problem (the core solves the decoupled
    one; 9 states for a design with ``dmc``, ``src/dmc_design.rs``): per vertex
    [He(P Ā + Y C̄) + m C̄_zᵀC̄_z, (√ω/h)(P B̄_w + Y D̄_w); ·, −I] ≺ 0 and the design's pole
    regions (decay rate, disk: `_pole_regions`), [Z, C̄_z; C̄_zᵀ, P] ≻ 0, minimize tr Z, on the
    core's balanced data (`_synthesis_problem`) and the design's H2 scale h; the bound is
    p² h² tr Z. With a ``position_weight`` W the cost output is W^½ C̄_z and the bound is the
    weighted one, to compare with ``design.weighted_bound``.

    Parameters
    ----------
    design : guaranteed_cost.H2Design
        The design to check.
    solver : str
        A cvxpy solver name.
    **solver_opts
        Settings that override `SOLVER_SETTINGS[solver]`.

    Returns
    -------
    dict
        bound (DU², NaN when the solver failed), status, solver, version, settings, time (s,
        problem build plus solve), L.
    """
    import cvxpy as cp

    start = time.perf_counter()
    data = _problem_data(design)
    eps = data["epsilon"]
    sc = data["scaling"]
    h = float(design.scaling["h2_scale"])
    root = np.sqrt(sc["omega"]) / h
    Bw, Cz = data["B_w"], data["C_z"]
    weight = getattr(design, "position_weight", None)
    if weight is not None:
        # The weighted trace: the cost output W^½ C̄_z; the objective is then tr(W Z).
        lam, q = np.linalg.eigh(weight)
        Cz = q @ np.diag(np.sqrt(lam)) @ q.T @ Cz
    n, nw = Bw.shape
    P = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, 6))
    Z = cp.Variable((3, 3), symmetric=True)
    mixed = np.zeros((n, n))
    if design.gamma_bound is not None:
        g = design.gamma_bound / sc["p"]
        mixed = Cz.T @ Cz * (h * h / (sc["omega"] * g * g))
    cost = cp.bmat([[Z, Cz], [Cz.T, P]])
    cons = [P >> eps * np.eye(n), 0.5 * (cost + cost.T) >> eps * np.eye(n + 3)]
    for A, C, D in zip(data["A"], data["C"], data["D_w"], strict=True):
        if getattr(design, "noise_root", None) is not None:
            # A full measurement noise R replaces the weights: D̄_w = [0, R/η].
            D = np.array(D)
            D[:, 3:] = design.noise_root / sc["eta"]
        X = P @ A + Y @ C
        B = root * (P @ Bw + Y @ D)
        M = cp.bmat([[X + X.T + mixed, B], [B.T, -np.eye(nw)]])
        cons.append(0.5 * (M + M.T) << -eps * np.eye(n + nw))
        cons += _pole_regions(data, P, X, eps)
    prob = cp.Problem(cp.Minimize(cp.trace(Z)), cons)
    if solver.upper() == "CLARABEL" and data["decay_rate"] is not None:
        # With a decay rate, Clarabel's chordal decomposition of these full 6-state LMIs
        # stalls (InsufficientProgress at α = 10 and 20 per TU on the paper's box); whole, it
        # ends "optimal" at the core's bound to 7e-8.
        solver_opts = {"chordal_decomposition_enable": False, **solver_opts}
    out = _bound_solve(prob, solver, solver_opts, start)
    out["L"] = None
    if P.value is None or Y.value is None or Z.value is None:
        return out
    T = np.asarray(sc["T"])
    out["L"] = np.diag(T) @ np.linalg.solve(P.value, Y.value) * (sc["omega"] / sc["eta"])
    out["bound"] = float(np.trace(Z.value)) * sc["p"] ** 2 * h * h
    return out


def cvxpy_scheduled(design: Any, solver: str = "CLARABEL", **solver_opts: Any) -> dict[str, Any]:
    """Solve a scheduled design's LMIs (``src/scheduled_synthesis.rs``) again with cvxpy.

    At each θ corner w, rate corner r and range vertex: [He(P(w) Ā + Y(w) C̄) + Σ (rᵢ/ω) Pᵢ,
    (√ω/h) P(w) B̄_w, Y(w); ·, −I, 0; ·, 0, −(h²η²/ω) N(w)] ≺ 0 with Y(w) = Y₀ + Σ wᵢ Yᵢ and
    P(w) = P₀ + Σ wᵢ Pᵢ (Pᵢ = 0 and one rate corner for a constant P); [Z(w), C̄_z; C̄_zᵀ,
    P(w)] ≻ 0 and P(w) ≻ 0 at each corner, Z(w) = Z₀ + Σ wᵢ Zᵢ (Zᵢ = 0 for a constant P);
    minimize tr Z(θ̄). The core's balanced data (`_synthesis_problem`), the design's h; the
    bound is p² h² tr Z(θ̄).

    Parameters
    ----------
    design : scheduled.ScheduledDesign
    solver : str
        A cvxpy solver name.
    **solver_opts
        Settings that override `SOLVER_SETTINGS[solver]`.

    Returns
    -------
    dict
        bound (DU², NaN when the solver failed), status, solver, version, settings, time (s).
    """
    import cvxpy as cp

    start = time.perf_counter()
    data = _problem_data(design)
    eps = data["epsilon"]
    sc = data["scaling"]
    h = float(design.scaling["h2_scale"])
    Bw = data["B_w"][:, :3] * np.sqrt(sc["omega"]) / h
    Cz = data["C_z"]
    m = len(design.schedule.basis)
    corners = design.schedule.corners()
    P0 = cp.Variable((6, 6), symmetric=True)
    Ys = [cp.Variable((6, 6)) for _ in range(m + 1)]
    Z = cp.Variable((3, 3), symmetric=True)
    if design.P_theta is None:
        Ps, Zs, mean, rate_corners = [], [], np.zeros(m), np.zeros((1, m))
    else:
        Ps = [cp.Variable((6, 6), symmetric=True) for _ in range(m)]
        Zs = [cp.Variable((3, 3), symmetric=True) for _ in range(m)]
        mean = design.theta_mean
        rate_corners = np.where(corners > 0, design.rates[:, 1], design.rates[:, 0])

    def at(w: np.ndarray, v0: Any, vs: list) -> Any:
        return v0 + sum(w[i] * vs[i] for i in range(len(vs)))

    cons = []
    for w in corners if Ps else corners[:1]:
        cost = cp.bmat([[at(w, Z, Zs), Cz], [Cz.T, at(w, P0, Ps)]])
        cons += [at(w, P0, Ps) >> eps * np.eye(6), 0.5 * (cost + cost.T) >> eps * np.eye(9)]
    for w in corners:
        Y, P = at(w, Ys[0], Ys[1:]), at(w, P0, Ps)
        N = (design.info[0] + np.tensordot(w, design.info[1:], 1)) * (
            h * h * sc["eta"] ** 2 / sc["omega"]
        )
        for r in rate_corners:
            dot = sum((r[i] / sc["omega"]) * Ps[i] for i in range(len(Ps)))
            for A, C in zip(data["A"], data["C"], strict=True):
                X = P @ A + Y @ C
                M = cp.bmat(
                    [
                        [X + X.T + dot, P @ Bw, Y],
                        [Bw.T @ P, -np.eye(3), np.zeros((3, 6))],
                        [Y.T, np.zeros((6, 3)), -N],
                    ]
                )
                cons.append(0.5 * (M + M.T) << -eps * np.eye(15))
    objective = cp.trace(at(mean, Z, Zs))
    prob = cp.Problem(cp.Minimize(objective), cons)
    out = _bound_solve(prob, solver, solver_opts, start)
    if Z.value is not None:
        out["bound"] = float(objective.value) * sc["p"] ** 2 * h * h
    return out


def _bound_solve(prob: Any, solver: str, solver_opts: dict[str, Any], start: float) -> dict:
    """Solve an H2 cross-check problem with `solver` (its `SOLVER_SETTINGS` overridden by
    `solver_opts`): the result dict with bound NaN until the caller sets it."""
    settings = {**SOLVER_SETTINGS.get(solver.upper(), {}), **solver_opts}
    out: dict[str, Any] = {
        "bound": np.nan,
        "solver": solver,
        "version": solver_version(solver),
        "settings": settings,
    }
    _solve(prob, solver, settings, start, out)
    return out


def empirical_gain(design: Any, truth: Any, *, rho: str = "measured") -> dict[str, Any]:
    """An H∞ design's certified γ against the L2 gain its observer shows on a simulated run.

    The observer (`filters.HinfObserver`, the design's discretization and ranges as it runs)
    starts from the true state, x̃(0) = 0 as the bounded real lemma assumes, and
    ‖z̃‖₂² = Σ |x̃_k (position)|² Δt_k is set against ‖w‖₂² = Σ (|d_k / q|² + |n_k / W(ρ_k)|²) Δt_k
    with d the truth's held disturbance, q the design model's process weight, n the bearing
    noise (the measurement minus the noise-free one) and W the design's noise weights at the
    true ranges. Over finite energy the certificate says ratio ≤ γ for the LPV error system.

    What that covers: with ``rho="truth"`` the loop is the LPV error system up to the
    sampled implementation; with ``"measured"`` (the package's runs) the closed-form ranges
    from the noisy bearings enter C_y(ρ̂) x̂ + d(ρ̂) as an error that is not an input of w, and a
    truth acceleration outside the model (the Sun, the ephemeris, a bias) is not in w either,
    so there the ratio is a measurement, not a bound. The acceleration states' input w_a of a
    compensated design is zero on a CR3BP truth (no unmodelled acceleration).

    Parameters
    ----------
    design : ObserverDesign
    truth : simulation.Truth
        Both bodies visible at every sample.
    rho : {"measured", "truth"}
        As `filters.HinfObserver.run`.

    Returns
    -------
    dict
        ``ratio`` (‖z̃‖₂/‖w‖₂), ``gamma``, ``z_energy``, ``w_energy``.
    """
    from ._core import Cr3bp, InputError
    from .filters import HinfObserver
    from .sensing import measurement, ranges

    if not np.asarray(truth.visible).all():
        raise InputError("truth must have both bodies visible at every sample")
    # A compensated design's accelerations start at zero, the truth's (CR3BP) are zero.
    est = HinfObserver(design).run(truth, x0=truth.states[0], rho=rho)
    dt = np.diff(truth.t)
    e = est.x[1:, :3] - truth.states[1:, :3]
    system = Cr3bp(truth.scenario.mu)
    noise = truth.measurements - measurement(system, truth.states)
    w = design.model.noise.weights(ranges(system, truth.states))
    g = noise / np.repeat(w, 3, axis=1)
    q = design.model.process_weight
    # Sample k's bearings are held over [t_k, t_{k+1}) as the disturbance is.
    w_sq = np.sum((truth.process / q) ** 2, axis=1) + np.sum(g[:-1] ** 2, axis=1)
    w_energy = float(np.sum(w_sq * dt))
    z_energy = float(np.sum(np.sum(e**2, axis=1) * dt))
    return {
        "ratio": math.sqrt(z_energy / w_energy),
        "gamma": float(design.gamma),
        "z_energy": z_energy,
        "w_energy": w_energy,
    }
