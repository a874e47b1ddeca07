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

import time
from typing import Any

import numpy as np
import pandas as pd

from . import _core


def _problem_data(design: Any) -> dict[str, Any]:
    o = design.options
    return _core._synthesis_problem(
        *design.model._spec(),
        design.box,
        decay_rate=o["decay_rate"],
        disk_radius=o["disk_radius"],
        gain_bound=o["gain_bound"],
        epsilon=o["epsilon"],
        polytope=o["polytope"],
        segments=o["segments"],
        scale=o["scale"],
    )


def cvxpy_synthesis(design: Any, solver: str = "CLARABEL", **solver_opts: Any) -> dict[str, Any]:
    """Solve the design's LMIs again with cvxpy and `solver`.

    Returns
    -------
    dict
        gamma (original units), status, time (s, problem build plus solve), L.
    """
    import cvxpy as cp

    start = time.perf_counter()
    data = _problem_data(design)
    eps = data["epsilon"]
    P = cp.Variable((6, 6), symmetric=True)
    Y = cp.Variable((6, 6))
    g = cp.Variable()
    bounded = data["gain_bound"] is not None
    beta = cp.Variable() if bounded else 0.0
    cons = [P - beta * np.eye(6) >> eps * np.eye(6)]
    Bw, Cz = data["B_w"], data["C_z"]
    for A, C, D in zip(data["A"], data["C"], data["D_w"], strict=True):
        X = P @ A + Y @ C
        M = cp.bmat(
            [
                [X + X.T, P @ Bw + Y @ D, Cz.T],
                [(P @ Bw + Y @ D).T, -g * np.eye(9), np.zeros((9, 3))],
                [Cz, np.zeros((3, 9)), -g * np.eye(3)],
            ]
        )
        cons.append(0.5 * (M + M.T) << -eps * np.eye(18))
        if data["decay_rate"] is not None:
            cons.append(X + X.T + 2 * data["decay_rate"] * P << -eps * np.eye(6))
        if data["disk_radius"] is not None:
            r = data["disk_radius"]
            D2 = cp.bmat([[-r * P, X.T], [X, -r * P]])
            cons.append(0.5 * (D2 + D2.T) << -eps * np.eye(12))
    if bounded:
        k = data["gain_bound"]
        G = cp.bmat([[k * beta * np.eye(6), Y.T], [Y, k * beta * np.eye(6)]])
        cons += [0.5 * (G + G.T) >> 0, beta >= eps]
    prob = cp.Problem(cp.Minimize(g), cons)
    prob.solve(solver=solver, **solver_opts)
    elapsed = time.perf_counter() - start
    sc = data["scaling"]
    if P.value is None:
        return {"gamma": np.nan, "status": prob.status, "time": elapsed, "L": None}
    T = np.asarray(sc["T"])
    L = np.diag(T) @ np.linalg.solve(P.value, Y.value) * (sc["omega"] / sc["eta"])
    return {"gamma": float(g.value) * sc["p"], "status": prob.status, "time": elapsed, "L": L}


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
    Tm, Ti = np.diag(T), np.diag(1 / T)
    rows = []
    for k, (r1, r2) in enumerate(rho):
        Acl = m.A[k] + design.L @ m.C_y[k]
        Bcl = m.B_w + design.L @ m.D_w[k]
        poles = np.linalg.eigvals(Acl)
        stable = bool(np.all(poles.real < 0))
        hinf = np.nan
        if norms and stable:
            # Same transfer function, frequency scaled by ω and states by T (see module notes).
            a = Ti @ Acl @ Tm / omega
            b = Ti @ Bcl / omega
            sys = control.ss(a, b, m.C_z @ Tm, np.zeros((3, 9)))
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
