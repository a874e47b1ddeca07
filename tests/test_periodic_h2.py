"""The periodic H2 observer (`cislunar_nav.periodic_h2`, ``src/guaranteed_cost/periodic.rs``,
``src/arc_schedule.rs``'s clock gain): the LMIs against cvxpy, the certificate against the
exact covariance of the periodic error system, the core's gain against NumPy's, and the loop
against its bound."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.linalg import expm

from cislunar_nav import periodic_h2 as ph
from cislunar_nav._core import InputError
from cislunar_nav.filters import HinfObserver
from cislunar_nav.simulation import Scenario, simulate
from cislunar_nav.synthesis import vertex_matrices


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario.paper()


@pytest.fixture(scope="module")
def design(scenario):
    # Four segments (phase spacing: three of them around perilune) on a 16-vertex surface
    # polytope each; the checks below hold for any K and polytope.
    return ph.synthesize_periodic(scenario, 4, segments=(2, 2))


def _balanced(design):
    """The core's balanced units and the design's data in them (NumPy, from the formulas)."""
    sc = design.report["scaling"]
    T = np.asarray(sc["T"], dtype=float)
    om, eta, p, h = (float(sc[k]) for k in ("omega", "eta", "p", "h2_scale"))
    Ti, Tm = np.diag(1 / T), np.diag(T)
    Bw = np.zeros((6, 9))
    Bw[3:, :3] = design.model.process_weight * np.eye(3)
    Cz = np.hstack([np.eye(3), np.zeros((3, 3))])
    return Ti, Tm, om, eta, p, h, Ti @ Bw / om, Cz @ Tm / p


def cvxpy_bound(design) -> float:
    """The design's LMIs (the module notes of ``periodic.rs``, periodic or finite horizon)
    posed again in cvxpy (full 6-state problem, the core solves the decoupled one) on the
    core's balanced units and H2 scale, solved by Clarabel at the cross-checks' settings
    (`synthesis_crosscheck.SOLVER_SETTINGS`, 1e-8 gaps): the optimum in original units (DU²).
    Shared with tests/test_finite_horizon_h2.py."""
    import cvxpy as cp

    from cislunar_nav.synthesis_crosscheck import SOLVER_SETTINGS

    Ti, Tm, om, eta, p, h, Bw, Cz = _balanced(design)
    eps, k, nodes = 1e-7, design.k, design.nodes
    count = k if design.periodic else k + 1
    P = [cp.Variable((6, 6), symmetric=True) for _ in range(count)]
    Y = [cp.Variable((6, 6)) for _ in range(count)]
    Z = [cp.Variable((3, 3), symmetric=True) for _ in range(count)]
    cons, obj = [], 0
    span = nodes[-1] - nodes[0]
    for j in range(count):
        cost = cp.bmat([[Z[j], Cz], [Cz.T, P[j]]])
        cons += [P[j] >> eps * np.eye(6), 0.5 * (cost + cost.T) >> eps * np.eye(9)]
        if design.periodic:
            before = nodes[j] - nodes[j - 1] if j else nodes[k] - nodes[k - 1]
        else:
            before = nodes[j] - nodes[j - 1] if j else 0.0
        after = nodes[j + 1] - nodes[j] if j < k else 0.0
        obj = obj + cp.trace(Z[j]) * (before + after) / (2 * span)
    if not design.periodic:
        # P(0) ≼ Σ₀⁻¹ in the balanced units: P̃(0) ≼ h² T Σ₀⁻¹ T.
        M = h * h * Tm @ np.linalg.inv(design.sigma0) @ Tm
        cons.append(0.5 * (M + M.T) - P[0] >> eps * np.eye(6))
    root = math.sqrt(om) / h
    for j in range(k):
        n = (j + 1) % count
        dot = (P[n] - P[j]) / (om * (nodes[j + 1] - nodes[j]))
        D = np.zeros((6, 9))
        D[:, 3:] = design.noise_roots[j] / eta
        for th in design.vertices[j]:
            A, C, _ = vertex_matrices(th)
            Ab, Cb = Ti @ A @ Tm / om, C @ Tm / eta
            for e in (j, n):
                X = P[e] @ Ab + Y[e] @ Cb
                B = root * (P[e] @ Bw + Y[e] @ D)
                M = cp.bmat([[dot + X + X.T, B], [B.T, -np.eye(9)]])
                cons.append(0.5 * (M + M.T) << -eps * np.eye(15))
    prob = cp.Problem(cp.Minimize(obj), cons)
    # Clarabel stops "almost solved" on this problem (as the core does: the same stall a few
    # iterations short of 1e-8), which cvxpy reports as optimal_inaccurate with a warning;
    # the agreement of the optimum is the check.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Solution may be inaccurate")
        prob.solve(solver="CLARABEL", **SOLVER_SETTINGS["CLARABEL"])
    assert prob.status in ("optimal", "optimal_inaccurate"), prob.status
    return float(prob.value) * p * p * h * h


def test_lmis_match_cvxpy(design):
    # The optimum (time mean of tr Z) agrees to 1e-3 relative (the rule; measured:
    # 2e-7 relative).
    bound = cvxpy_bound(design)
    assert abs(bound / design.bound - 1) < 1e-3, (bound, design.bound)


def test_design_verifies_and_core_gain_is_p_inverse_y(design, scenario):
    # With the simulation row: 20 runs of the 3-TU scenario from drawn initial errors, the
    # loop's RMS under the bound (measured 0.49 of it).
    v = design.verify(scenario=scenario, runs=20)
    assert v["ok"].all(), v[~v["ok"]]
    assert 0.3 < v["value"].iloc[-1] < 1, v.iloc[-1]
    # The core's L(t) = P(t)⁻¹Y(t) against NumPy's interpolation, at times spread over two
    # periods (the clock wraps) and at the nodes; 1e-12 relative (a 6 × 6 solve).
    t = np.concatenate([np.linspace(-0.3, 3.3, 97), design.nodes])
    L = design.gain(t)
    ref = np.linalg.solve(design._interp(t, design.P), design._interp(t, design.Y))
    assert np.abs(L - ref).max() <= 1e-12 * np.abs(ref).max()
    seg = design.segment_of(t[:97])
    tau = (t[:97] + design.offset) % design.period
    assert np.array_equal(seg, np.searchsorted(design.nodes[1:-1], tau, side="right"))
    # The time mean of tr Z(t) (trapezoid, exact for linear Z) is the design's bound.
    tt = np.linspace(0, design.period, 200_001)
    mean = np.trapezoid(design.traces(tt), tt) / design.period
    assert abs(mean / design.bound - 1) < 1e-8


def exact_covariance_ratio(design, stride: int = 30) -> float:
    """The largest ratio of the exact position second moment of the error system to
    `bound_along` over the reference times, from Σ₀ = P0 (shared with
    tests/test_finite_horizon_h2.py).

    e' = (A(ρ) + L(t) C_y(ρ)) e + (B_w + L(t) D_w,k) w along the reference orbit, ρ and L held
    over `stride` samples (ρ held is a trajectory in the segment's polytope, which the
    certificate covers; L held differs from P(t)⁻¹Y(t) by O(Δt)), propagated exactly over each
    hold (Van Loan's exponential)."""
    r = design.reference
    t = r["t"][::stride]
    rho = r["rho"][: r["t"].size : stride]
    bound = design.bound_along(t, r["sigma0"])
    mats = design.model.matrices(rho)
    L = design.gain(t)
    seg = design.segment_of(t)
    S = r["sigma0"].copy()
    worst = 0.0
    for k in range(t.size - 1):
        D = np.array(mats.D_w[k])
        D[:, 3:] = design.noise_roots[seg[k]]
        A = mats.A[k] + L[k] @ mats.C_y[k]
        B = mats.B_w + L[k] @ D
        dt = t[k + 1] - t[k]
        M = np.zeros((12, 12))
        M[:6, :6], M[:6, 6:], M[6:, 6:] = -A, B @ B.T, A.T
        E = expm(M * dt)
        Phi = E[6:, 6:].T
        S = Phi @ S @ Phi.T + Phi @ E[:6, 6:]
        S = 0.5 * (S + S.T)
        worst = max(worst, np.trace(S[:3, :3]) / bound[k + 1])
    return worst


def test_bound_holds_for_the_exact_covariance_of_the_periodic_error_system(design):
    # 300-s holds (60-s holds move the worst ratio by 0.6 %): below `bound_along` at every
    # step, and not vacuous (measured: 82 % of it at worst).
    worst = exact_covariance_ratio(design)
    assert worst <= 1.0, worst
    assert worst > 0.5, worst


def test_loop_meets_its_bound(design):
    # Two runs of the observer (Rust, L(t) on the run's clock) on two seeds: each run's mean
    # square position error lies below the bound along its times from Σ₀ = x̃(0) x̃(0)ᵀ.
    obs = HinfObserver(design)
    for seed in (1, 2):
        sc = Scenario.paper(seed=seed, duration=1.7)
        truth = simulate(sc)
        est = obs.run(truth)
        err = est.x[:, :3] - truth.states[:, :3]
        ms = float(np.mean(np.sum(err**2, axis=1)))
        e0 = est.x[0] - truth.states[0]
        bound = float(np.mean(design.bound_along(truth.t, np.outer(e0, e0))))
        assert ms <= bound, (math.sqrt(ms), math.sqrt(bound))
        assert ms > 0.01 * bound  # the bound is not vacuous


def test_bad_arguments_are_input_errors(scenario):
    with pytest.raises(InputError, match="k must be"):
        ph.synthesize_periodic(scenario, 0)
    with pytest.raises(InputError, match="margin must be"):
        ph.synthesize_periodic(scenario, 2, margin=-0.1)
    with pytest.raises(InputError, match="range_margin"):
        ph.synthesize_periodic(scenario, 2, range_margin=0.7)
    with pytest.raises(InputError, match="noise must be"):
        ph.synthesize_periodic(scenario, 2, noise="diagonal")
    with pytest.raises(InputError, match="spacing"):
        ph.clock_nodes(2, 1.6, "log")
    with pytest.raises(InputError, match="period"):
        ph.synthesize_periodic(scenario, 2, period=-1.0)
