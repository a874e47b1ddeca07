"""H2 / mixed H2/H∞ synthesis (`cislunar_nav.guaranteed_cost`) and the range-solver noise
(`cislunar_nav.sensing.range_noise`), each against an independent reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cislunar_nav import guaranteed_cost as gc
from cislunar_nav import sensing
from cislunar_nav._core import InputError
from cislunar_nav.filters import HinfObserver
from cislunar_nav.model import LpvModel
from cislunar_nav.sensing import range_noise as rn
from cislunar_nav.simulation import Scenario
from cislunar_nav.synthesis import synthesize
from cislunar_nav.synthesis_crosscheck import cvxpy_h2

ARCSEC = math.pi / 648_000


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario.paper(duration=0.5)


@pytest.fixture(scope="module")
def noise(scenario):
    return gc.loop_noise(scenario)


@pytest.fixture(scope="module")
def design(scenario, noise):
    return gc.synthesize_h2(LpvModel(mu=scenario.mu), scenario.box, noise=noise)


def test_range_jacobian_matches_finite_difference_of_the_solver():
    # Central differences of the Rust solver (h = 1e-7: truncation ~h² · 1e2, rounding
    # ~1e-16/h · 10 ≈ 1e-8), against the analytic first order, at orbit-like geometries.
    for r1, r2 in [(1.0, 0.1), (1.005, 0.02), (0.999, 0.19), (1.05, 0.06)]:
        e1, e2, _ = rn._geometry(r1, r2, 0.01215)
        y = np.concatenate([e1, e2])
        fd = np.zeros((2, 6))
        h = 1e-7
        for i in range(6):
            yp, ym = y.copy(), y.copy()
            yp[i] += h
            ym[i] -= h
            a, b = sensing.solve_ranges(yp), sensing.solve_ranges(ym)
            fd[:, i] = [(a.r1 - b.r1) / (2 * h), (a.r2 - b.r2) / (2 * h)]
        j = rn.range_jacobian(e1, e2)
        assert np.abs(j - fd).max() < 1e-6 * max(1.0, np.abs(j).max())


def test_innovation_covariance_matches_monte_carlo_of_the_solver():
    # 40 000 noisy bearings through the Rust range solver; v = y_m − ê_k r_k / r_k,m exactly.
    # The sample variance of a Gaussian has relative standard error √(2/N) = 0.7 %; 4 % on
    # each channel's largest eigenvalue and on the trace leaves room for the second order.
    rng = np.random.default_rng(7)
    noise = sensing.RangeLinearNoise()
    for r1, r2 in [(1.0, 0.1), (1.03, 0.04)]:
        w1, w2 = noise.weights([r1, r2])
        e1, e2, _ = rn._geometry(r1, r2, 0.01215)
        n = 40_000
        y = np.hstack(
            [e1 + w1 * rng.standard_normal((n, 3)), e2 + w2 * rng.standard_normal((n, 3))]
        )
        sol = sensing.solve_ranges(y)
        v = y - np.hstack([np.outer(r1 / sol.r1, e1), np.outer(r2 / sol.r2, e2)])
        mc = np.cov(v.T)
        s = rn.innovation_covariance(r1, r2, w1, w2)
        for blk in (slice(0, 3), slice(3, 6)):
            lam_mc = np.linalg.eigvalsh(mc[blk, blk]).max()
            lam = np.linalg.eigvalsh(s[blk, blk]).max()
            assert abs(lam_mc / lam - 1) < 0.04, (r1, r2, lam_mc, lam)
        assert abs(np.trace(mc) / np.trace(s) - 1) < 0.04


def test_effective_noise_bounds_every_point(scenario, noise):
    from cislunar_nav.simulation import simulate

    rho = simulate(scenario).true_ranges[::7]
    s1, s2 = noise.measurement.sigma, noise.measurement.sigma2
    bound = np.diag([s1**2] * 3 + [s2**2] * 3)
    worst = -np.inf
    for r1, r2 in rho:
        w = scenario.noise_model.weights([r1, r2])
        s = rn.innovation_covariance(r1, r2, *w, mu=scenario.mu)
        worst = max(worst, np.linalg.eigvalsh(s - bound).max() / np.linalg.norm(s, 2))
    # Points in between the stride of 50 the bound was taken on: it holds to 1 %.
    assert worst < 1e-2
    # The Moon channel is dominated by the range error (over 0.5 TU, before the first perilune,
    # six times its largest bearing σ; 8 times over the 3 TU orbit).
    assert s2 > 5 * scenario.noise_model.weights(rho).max()


def _loop_covariance(e1, e2, rho, sigma):
    # The per-point formula written out with outer products (the loop the batched code
    # replaced): S = (I + G) W (I + G)ᵀ, G = [ê₁ J₁ / r₁; ê₂ J₂ / r₂].
    c = float(e1 @ e2)
    s = 1.0 - c * c
    alpha, beta = float(e1[0]), float(e2[0])
    r1, r2 = (c * beta - alpha) / s, (beta - c * alpha) / s
    p1, p2 = np.eye(3) - np.outer(e1, e1), np.eye(3) - np.outer(e2, e2)
    x = np.array([1.0, 0.0, 0.0])
    dc = np.concatenate([e2 @ p1, e1 @ p2])
    da = np.concatenate([x @ p1, np.zeros(3)])
    db = np.concatenate([np.zeros(3), x @ p2])
    j1 = (beta * dc + c * db - da + 2 * c * r1 * dc) / s
    j2 = (db - alpha * dc - c * da + 2 * c * r2 * dc) / s
    g = np.vstack([np.outer(e1, j1) / rho[0], np.outer(e2, j2) / rho[1]])
    m = np.eye(6) + g
    return m @ np.diag([sigma[0] ** 2] * 3 + [sigma[1] ** 2] * 3) @ m.T


def test_batched_covariances_match_the_per_point_loop(scenario):
    # Orbit states (full 3-D geometry) and x–z triangles, one batched call against the loop:
    # the same arithmetic reordered, so equal to rounding (1e-12 relative).
    from cislunar_nav.simulation import simulate

    tr = simulate(scenario)
    x = tr.states[::997]
    st = rn.orbit_covariances(x, scenario.noise_model, scenario.mu)
    for k, xk in enumerate(x):
        d1 = np.array([-scenario.mu, 0, 0]) - xk[:3]
        d2 = np.array([1 - scenario.mu, 0, 0]) - xk[:3]
        rho = (np.linalg.norm(d1), np.linalg.norm(d2))
        w = scenario.noise_model.weights(list(rho))
        ref = _loop_covariance(d1 / rho[0], d2 / rho[1], rho, w)
        assert np.abs(st[k] - ref).max() <= 1e-12 * np.abs(ref).max()
    for r1, r2 in [(1.0, 0.1), (1.005, 0.02), (0.5, 0.1)]:
        s = rn.innovation_covariance(r1, r2, 2e-4, 1e-3)
        if r1 == 0.5:
            assert s is None  # no triangle
            continue
        e1, e2, _ = rn._geometry(r1, r2, paper_mu())
        ref = _loop_covariance(e1, e2, (r1, r2), (2e-4, 1e-3))
        assert np.abs(s - ref).max() <= 1e-12 * np.abs(ref).max()


def paper_mu():
    from cislunar_nav import paper

    return paper.MU


def test_full_bound_matches_cvxpy_and_covers_every_sample(scenario):
    # The least relative-trace cover (src/guaranteed_cost/noise_bound.rs) against the same SDP
    # in cvxpy + Clarabel, on 40 orbit covariances: tr(M⁻¹S̄) to 1e-3 relative; then the core's
    # bound on every 25th of 1 000 samples, scaled to cover all: S̄ − S ≽ 0 at each one
    # (to rounding, 1e-12 of ‖S‖), and far below the isotropic bound in tr(M⁻¹ ·).
    import cvxpy as cp

    from cislunar_nav.simulation import simulate

    st = rn.orbit_covariances(simulate(scenario).states[::50], scenario.noise_model, scenario.mu)
    few = st[:: max(1, st.shape[0] // 40)][:40]
    mean = few.mean(axis=0)
    w, v = np.linalg.eigh(mean)
    down = v @ np.diag(w**-0.5) @ v.T
    S = cp.Variable((6, 6), symmetric=True)
    cons = [S >> down @ s @ down for s in few]
    cp.Problem(cp.Minimize(cp.trace(S)), cons).solve(solver="CLARABEL")
    bar = rn.full_bound(few, samples=len(few))
    minv = np.linalg.inv(mean)
    assert abs(np.trace(minv @ bar) / S.value.trace() - 1) < 1e-3
    many = st[:1000]
    bar = rn.full_bound(many, samples=40)
    worst = min(np.linalg.eigvalsh(bar - s).min() / np.linalg.norm(s, 2) for s in many)
    assert worst >= -1e-12
    a, b = rn.isotropic_bound(many)
    iso = np.diag([a] * 3 + [b] * 3)
    minv = np.linalg.inv(many.mean(axis=0))
    assert np.trace(minv @ bar) < 0.2 * np.trace(minv @ iso)


def test_full_noise_root_reproduces_the_weights_and_matches_cvxpy(scenario, noise, design):
    # R = W q with W = blkdiag(W₁ I₃, W₂ I₃) and q a random rotation is a full root of the
    # weighted model's intensity W² (R Rᵀ = W²): same bound, though the core now solves the
    # undecoupled problem (equal by AXIS_BLOCKS' symmetry; 1e-5). R = q W mixes every axis
    # (intensity q W² qᵀ): against cvxpy's solve of the same LMIs.
    lpv = LpvModel(mu=scenario.mu)
    w1, w2 = noise.measurement.sigma, noise.measurement.sigma2
    k = math.sqrt(scenario.dt)
    root = np.diag([w1 * k] * 3 + [w2 * k] * 3)
    q, _ = np.linalg.qr(np.random.default_rng(3).standard_normal((6, 6)))
    same = gc.synthesize_h2(lpv, scenario.box, noise=noise, noise_root=root @ q)
    assert abs(same.bound / design.bound - 1) < 1e-5
    full = gc.synthesize_h2(lpv, scenario.box, noise=noise, noise_root=q @ root, polytope="box")
    assert full.verify()["max_eig"].max() < 0
    ref = cvxpy_h2(full)
    assert abs(ref["bound"] / full.bound - 1) < 1e-3
    with pytest.raises(Exception, match="noise_root"):
        gc.synthesize_h2(lpv, scenario.box, noise=noise, noise_root=np.full((6, 6), np.nan))


def test_surface_polytope_contains_the_box_and_is_tighter(design):
    from scipy.spatial import ConvexHull, Delaunay

    mu = design.model.mu
    v = design.vertices[:, :3]  # (s, 1/r1, 1/r2)
    scale = v.max(axis=0)
    hull = Delaunay(v / scale)
    b = design.box
    r1, r2 = np.meshgrid(np.linspace(b[0], b[1], 120), np.geomspace(b[2], b[3], 300))
    pts = np.column_stack(
        [((1 - mu) / r1**3 + mu / r2**3).ravel(), (1 / r1).ravel(), (1 / r2).ravel()]
    )
    # Delaunay's own tolerance (1e-12 on barycentric coordinates) decides "inside".
    assert (hull.find_simplex(pts / scale, tol=1e-10) >= 0).all()
    box = np.array(
        [
            [s, a, c]
            for s in (v[:, 0].min(), v[:, 0].max())
            for a in (1 / b[1], 1 / b[0])
            for c in (1 / b[3], 1 / b[2])
        ]
    )
    assert ConvexHull(v / scale).volume < 0.5 * ConvexHull(box / scale).volume
    assert len(v) == 48


def test_h2_design_matches_cvxpy(design):
    # The same LMIs (full 6-state, not decoupled) with cvxpy + Clarabel: the optimum to 1e-3.
    ref = cvxpy_h2(design)
    # cvxpy reports "optimal_inaccurate" (Clarabel's AlmostSolved) on these LMIs at 1e-8.
    assert ref["status"] in ("optimal", "optimal_inaccurate"), ref["status"]
    assert abs(ref["bound"] / design.bound - 1) < 1e-3, (ref["bound"], design.bound)


def test_weighted_trace_design_matches_cvxpy(scenario, noise, design):
    # tr(W Z) minimized with W = diag(1, 10, 1): cvxpy poses the cost output W^½ C̄_z on the
    # full problem and agrees on the objective; the weighted optimum is no worse than the
    # plain design's tr(W Z) (measured 5.6e-5 better in the core's test), Z still bounds the
    # position covariance (verify's cost row), and W = I is the plain design to the bit.
    lpv = LpvModel(mu=scenario.mu)
    d = gc.synthesize_h2(lpv, scenario.box, noise=noise, position_weight=[1.0, 10.0, 1.0])
    np.testing.assert_array_equal(d.position_weight, np.diag([1.0, 10.0, 1.0]))
    ref = cvxpy_h2(d)
    assert ref["status"] in ("optimal", "optimal_inaccurate"), ref["status"]
    assert abs(ref["bound"] / d.weighted_bound - 1) < 1e-3, (ref["bound"], d.weighted_bound)
    plain_w = float(np.trace(d.position_weight @ design.Z))
    assert d.weighted_bound < plain_w and d.bound > design.bound
    v = d.verify().set_index("lmi")
    assert (v["max_eig"] < 0).all(), v[v["max_eig"] >= 0]
    same = gc.synthesize_h2(lpv, scenario.box, noise=noise, position_weight=np.eye(3))
    np.testing.assert_array_equal(same.L, design.L)
    for bad, msg in (
        ([1.0, -1.0, 1.0], "positive definite"),
        ([[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "symmetric"),
        ([1.0, 2.0], r"shape \(3,\) or \(3, 3\), got \(2,\)"),
        ("abc", "3 numbers or a 3 x 3 matrix, got 'abc'"),
    ):
        with pytest.raises(InputError, match="position_weight.*" + msg):
            gc.synthesize_h2(lpv, scenario.box, noise=noise, position_weight=bad)
    with pytest.raises(InputError, match="gamma_bound"):
        gc.synthesize_h2(lpv, scenario.box, noise=noise, position_weight=[1, 2, 1], gamma_bound=1.0)


def test_mixed_design_matches_cvxpy_and_certifies_gamma(scenario, noise):
    import control

    lpv = LpvModel(mu=scenario.mu)
    d = gc.synthesize_mixed(lpv, scenario.box, 1.5, noise=noise)
    ref = cvxpy_h2(d)
    assert abs(ref["bound"] / d.bound - 1) < 1e-3, (ref["bound"], d.bound)
    assert d.gamma_bound == pytest.approx(1.5 * d.gamma_star, rel=1e-12)
    # γ* is the H∞ optimum on the same weights and polytope.
    star = synthesize(
        lpv,
        scenario.box,
        weights="noise",
        noise=noise,
        polytope="surface",
        segments=(4, 6),
        max_speed=None,
    )
    assert d.gamma_star == star.gamma
    # Frozen H∞ norms (slycot) on a grid stay below the certified γ.
    for r1 in np.linspace(d.box[0], d.box[1], 4):
        for r2 in np.linspace(d.box[2], d.box[3], 4):
            sys = d.model.error_system(d.L, r1, r2)
            assert control.norm(sys, p="inf", method="slycot") <= d.gamma_bound * (1 + 1e-6)


def test_verify_and_frozen_grid(design):
    v = design.verify()
    assert (v["max_eig"] < 0).all(), v[v["max_eig"] >= 0]
    g = design.frozen_grid(9)
    assert g["hurwitz"].all()
    # Frozen covariances below P⁻¹ (to Lyapunov-solver rounding) and the trace below tr Z.
    assert g["excess"].max() < 1e-9
    assert g["trace"].max() <= design.bound


def test_rms_in_simulation_is_below_the_certified_bound():
    # The paper scenario whole (3 TU, 20 runs, initial errors drawn from the prior), where the
    # bound means something: over 0.5 TU even no feedback stays under it (19.8 km against
    # 43.5). Measured: 37.7 km against 69.3.
    sc = Scenario.paper()
    d = gc.synthesize_h2(LpvModel(mu=sc.mu), sc.box, noise=gc.loop_noise(sc))
    row = gc.bound_against_simulation(d, sc, 20).iloc[0]
    assert row["covered"] and row["rms_km"] < row["bound_km"], row
    # verify() with the grid and the simulation: every row ≤ 0, the simulation's the same runs.
    v = d.verify(grid=5, scenario=sc, runs=20).set_index("lmi")["max_eig"]
    assert (v <= 0).all(), v[v > 0]
    assert (
        v["simulated MS error / bound - 1 (20 runs)"] == (row["rms_km"] / row["bound_km"]) ** 2 - 1
    )
    # Not vacuous: the same runs without feedback (L = 0, the prediction alone) exceed the
    # bound (79.4 km), so a gain that did nothing would fail the test above.
    zero = gc.bound_against_simulation(dataclasses.replace(d, L=0 * d.L), sc, 20).iloc[0]
    assert zero["rms_km"] > row["bound_km"], (zero, row)


def test_trade_curve_and_figure():
    sc = Scenario.paper(duration=0.1)
    curve = gc.trade_curve(sc, (2.0,), n_runs=1)
    assert list(curve["k"]) == [2.0, math.inf]
    # Pressing γ can only cost H2 bound: the mixed design's set is a subset of the H2 one's.
    assert curve["bound_km"][0] >= curve["bound_km"][1] * (1 - 1e-6)
    assert curve["gamma_bound"][1] is None or np.isnan(curve["gamma_bound"][1])
    fig = gc.plot_trade_curve(curve)
    assert len(fig.axes[0].lines) == 4


def test_observer_of_an_h2_design_names_its_certificate(design):
    # An H2 design has no γ: the repr shows the certified RMS bound instead (it used to fail).
    text = repr(HinfObserver(design))
    assert f"rms_bound_km={design.rms_bound_km:.4g}" in text and "gamma" not in text
    sc = Scenario.paper()
    paper = repr(HinfObserver(synthesize(LpvModel.paper(), sc.box, max_speed=sc.max_speed)))
    assert "gamma=" in paper and "rms_bound_km" not in paper
