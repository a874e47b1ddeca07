"""The sampled-data H2 design (`cislunar_nav.discrete_synthesis`) and the observer's
"sampled" update, each against an independent reference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cislunar_nav import guaranteed_cost as gc
from cislunar_nav import trade
from cislunar_nav._core import InputError
from cislunar_nav.discrete_synthesis import (
    cvxpy_sampled,
    cvxpy_sampled_hinf,
    sampled_matrices,
    synthesize_sampled,
    synthesize_sampled_hinf,
    synthesize_sampled_mixed,
)
from cislunar_nav.filters import HinfObserver
from cislunar_nav.model import LpvModel
from cislunar_nav.simulation import Scenario, simulate


@pytest.fixture(scope="module")
def paper():
    """The 0.5 TU paper scenario, its loop noise and the sampled design on it."""
    sc = Scenario.paper(duration=0.5)
    noise = gc.loop_noise(sc)
    return sc, noise, synthesize_sampled(LpvModel(mu=sc.mu), sc.box, noise=noise)


@pytest.fixture(scope="module")
def design(paper):
    return paper[2]


def test_sampled_design_matches_cvxpy(design):
    # The same δ-form LMIs on the full 6-state problem (the core solves the decoupled one):
    # the optimum to 1e-3, and the gains alike (the optimum is not unique in L: 1e-2).
    ref = cvxpy_sampled(design)
    assert ref["status"] in ("optimal", "optimal_inaccurate"), ref["status"]
    assert abs(ref["bound"] / design.bound - 1) < 1e-3, (ref["bound"], design.bound)


def test_sampled_matrices_match_a_quadrature():
    # Γ = ∫ exp(Aτ) dτ B by the trapezoidal rule on 4001 points (error ~ (Δt/4000)² ‖A‖²).
    from scipy.linalg import expm

    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3, 0] = A[4, 1] = 1 - 800.0
    A[5, 2] = -800.0
    A[3, 4], A[4, 3] = 2.0, -2.0
    B = np.zeros((6, 3))
    B[3:] = np.eye(3)
    dt = 1e-3
    Ad, G = sampled_matrices(A, B, dt)
    tau = np.linspace(0, dt, 4001)
    ref = np.trapezoid([expm(A * t) @ B for t in tau], tau, axis=0)
    assert np.allclose(Ad, expm(A * dt), rtol=0, atol=1e-14)
    assert np.abs(G - ref).max() < 1e-9 * np.abs(ref).max()


def test_verify(design):
    v = design.verify(9).set_index("lmi")["value"]
    vertices = v[v.index.str.startswith("vertex")]
    assert (vertices > 0).all(), vertices[vertices <= 0]
    # The exact frozen matrices on the grid (not affine in θ) satisfy the LMI as well.
    assert v["grid: min eigenvalue"] > 0, v
    assert v["grid: spectral radius"] < 1
    assert v["C_z P^-1 C_z' - Z"] < 1e-6
    # Frozen sampled covariances (scipy's discrete Lyapunov) below P⁻¹ and tr Z.
    g = design.frozen_grid(7)
    assert g["hurwitz"].all() and g["excess"].max() < 1e-9 and g["trace"].max() <= design.bound


def test_sampled_design_tends_to_the_continuous_one(paper):
    scenario, noise, _ = paper
    # Same intensities, Δt → 0: bound and L_d/Δt converge to the continuous H2 design's.
    # Measured from 1e-4 to 1e-6 TU: bound gap 8.6e-5 → 5.9e-6 (first order down to the
    # solvers' 1e-6 floor; both stop "almost solved"), gain gap 4.2e-3 → 1.3e-4.
    lpv = LpvModel(mu=scenario.mu)
    kw = dict(noise=noise, segments=(2, 3))
    c = gc.synthesize_h2(lpv, scenario.box, **kw)
    gaps = []
    for dt in (1e-4, 1e-6):
        d = synthesize_sampled(lpv, scenario.box, dt=dt, **kw)
        gaps.append((abs(d.bound / c.bound - 1), np.abs(d.L / dt - c.L).max() / np.abs(c.L).max()))
    assert gaps[1][0] < 1e-5 and gaps[1][1] < 1e-3, gaps
    assert gaps[1][0] < 0.1 * gaps[0][0] and gaps[1][1] < 0.1 * gaps[0][1], gaps


def test_sampled_step_is_flow_minus_gain_times_innovation(design):
    # One "sampled" step against scipy's DOP853 on the CR3BP and the innovation in NumPy.
    obs = HinfObserver(design, discretization="sampled", clamp_to_box=False)
    mu = design.model.mu
    earth, moon = np.array([-mu, 0, 0]), np.array([1 - mu, 0, 0])

    def eom(_t, s):
        p, v = s[:3], s[3:]
        d1, d2 = p - earth, p - moon
        a = -(1 - mu) * d1 / np.linalg.norm(d1) ** 3 - mu * d2 / np.linalg.norm(d2) ** 3
        a += np.array([p[0] + 2 * v[1], p[1] - 2 * v[0], 0])
        return np.concatenate([v, a])

    x = np.array([1.0295, 0.001, -0.1868, 0.001, -0.119, 0.0])
    p = x[:3] + np.array([2e-5, -1e-5, 3e-5])
    y = np.concatenate([(b - p) / np.linalg.norm(b - p) for b in (earth, moon)])
    rho = (1.0, 0.1)
    out = obs.step(x, y, design.dt, rho=rho)
    m = design.model.matrices(np.array([rho]))
    nu = y - m.C_y[0] @ x - m.d[0]
    flow = solve_ivp(eom, (0, design.dt), x, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
    # RK4 substeps of 1e-4 TU against DOP853 at 1e-13: 1e-13 DU.
    assert np.abs(out - (flow - design.L @ nu)).max() < 1e-12


def test_rms_in_simulation_is_below_the_certified_bound():
    # The paper scenario whole (3 TU, 20 runs, initial errors drawn), where the bound is not
    # vacuous (module test of guaranteed_cost): measured 37.7 km against 69.4.
    sc = Scenario.paper()
    d = synthesize_sampled(LpvModel(mu=sc.mu), sc.box, noise=gc.loop_noise(sc))
    row = gc.bound_against_simulation(d, sc, 20).iloc[0]
    assert row["rms_km"] < row["bound_km"], row
    sim = d.verify(3, scenario=sc, runs=20).set_index("lmi")["value"]
    assert (
        sim["simulated MS error / bound - 1 (20 runs)"]
        == (row["rms_km"] / row["bound_km"]) ** 2 - 1
        < 0
    )
    # It runs the gain per sample: the same runs through an explicit "sampled" observer give
    # the same table (it once ran L_d as a continuous gain: 72.9 km, over the bound).
    obs = HinfObserver(d, discretization="sampled")
    df = trade.monte_carlo(sc, ["h2:d"], 20, designs={"d": obs}, initial_error="drawn")
    assert gc.pooled_rms_km(df, "h2:d") == row["rms_km"]
    # Without feedback the same runs exceed the bound (79.4 km).
    zero = gc.bound_against_simulation(dataclasses.replace(d, L=0 * d.L), sc, 20).iloc[0]
    assert zero["rms_km"] > row["bound_km"], (zero, row)
    # The mixed design at the sensor rate (k = 2) on the same runs: its bound holds too, but
    # it is only 2 % under the no-feedback runs' RMS, so this check barely discriminates.
    mixed = synthesize_sampled_mixed(LpvModel(mu=sc.mu), sc.box, 2.0, noise=gc.loop_noise(sc))
    mrow = gc.bound_against_simulation(mixed, sc, 20).iloc[0]
    assert mrow["rms_km"] < mrow["bound_km"] < zero["rms_km"], (mrow, zero)


def test_a_per_sample_gain_runs_only_per_sample_at_its_interval(paper):
    # L_d is per sample at the design's Δt: run as a continuous gain, or at another Δt, it is
    # not the certified loop, so the observer and the studies refuse it, naming the field.
    scenario, noise, design = paper
    assert HinfObserver(design).discretization == "sampled"
    for disc in ("predictor", "zoh"):
        with pytest.raises(InputError, match=r'discretization must be "sampled".*' + disc):
            HinfObserver(design, discretization=disc)
    continuous = gc.synthesize_h2(LpvModel(mu=scenario.mu), scenario.box, noise=noise)
    with pytest.raises(InputError, match=r"continuous gain, got 'sampled'"):
        HinfObserver(continuous, discretization="sampled")
    other = Scenario.paper(duration=0.01, dt_seconds=20.0)
    with pytest.raises(InputError, match=r"gain is for dt = .* got dt ="):
        HinfObserver(design).run(simulate(other))
    with pytest.raises(InputError, match=r"designs\['d'\]: its per-sample gain is for dt"):
        trade.monte_carlo(other, ["h2:d"], 1, designs={"d": HinfObserver(design)})
    # A pickle from before the distinction (no sample_dt) loads with it derived, and one that
    # saved the per-sample gain with a continuous step is refused rather than run.
    state = HinfObserver(design).__getstate__()
    del state["sample_dt"]
    restored = HinfObserver.__new__(HinfObserver)
    restored.__setstate__(dict(state))
    assert restored.sample_dt == design.dt and restored.discretization == "sampled"
    with pytest.raises(InputError, match="must be \"sampled\".*got 'predictor'"):
        HinfObserver.__new__(HinfObserver).__setstate__(dict(state, discretization="predictor"))
    with pytest.raises(InputError, match=r"got dt = "):
        HinfObserver(design).step(np.zeros(6), np.ones(6), 2 * design.dt)


@pytest.fixture(scope="module")
def hinf(paper):
    """The sampled H∞ design on the loop noise, and the mixed design at k = 2 over it."""
    sc, noise, _ = paper
    lpv = LpvModel(mu=sc.mu)
    return (
        synthesize_sampled_hinf(lpv, sc.box, noise=noise),
        synthesize_sampled_mixed(lpv, sc.box, 2.0, noise=noise),
    )


def test_sampled_hinf_matches_cvxpy_and_its_frozen_norms(paper, hinf):
    d, _ = hinf
    # The same δ-form bounded real lemma on the full 6-state problem: measured 4e-8.
    ref = cvxpy_sampled_hinf(d)
    assert ref["status"] in ("optimal", "optimal_inaccurate"), ref["status"]
    assert abs(ref["gamma"] / d.gamma - 1) < 1e-3, (ref["gamma"], d.gamma)
    assert HinfObserver(d).discretization == "sampled"
    truth = simulate(paper[0])
    v = d.verify(7, truth=truth).set_index("lmi")["value"]
    vertices = v[v.index.str.startswith("vertex")]
    assert (vertices > 0).all(), vertices[vertices <= 0]
    assert v["grid: min eigenvalue"] > 0 and v["grid: spectral radius"] < 1, v
    # python-control's discrete H∞ norm (slycot) of every frozen loop is under γ (measured
    # 2.4e-5 under on a 5 × 5 grid), and so is the ℓ2 gain of the loop as it runs with the
    # true ranges (the certified LPV loop but for θ held over each sample).
    assert v["grid: frozen Hinf norm / gamma - 1"] <= 0, v
    # The run's ℓ2 gain is far under the worst case (measured 0.1 γ): a check that only an
    # error of the bound by 10 times would fail.
    assert v["empirical l2 gain / gamma - 1 (rho true)"] < 0, v
    # The frozen loops of the design's own methods are the sampled ones: spectral radius
    # below 1 and the discrete norms under γ (not the continuous A + L C_y's).
    g = d.frozen_grid(3)
    assert g["stable"].all() and g["spectral_radius"].max() < 1, g
    assert g["hinf"].max() <= d.gamma and g["hinf"].max() > 0.5 * d.gamma, g
    assert np.abs(d.poles(*g[["r1", "r2"]].iloc[0])).max() < 1
    from cislunar_nav.synthesis import crosscheck

    with pytest.raises(InputError, match="per-sample SampledHinfDesign"):
        crosscheck(d)
    # A γ 1 % under the certified one fails the frozen-norm check: the row can fail.
    low = dataclasses.replace(d, gamma=0.99 * d.gamma).verify(3)
    assert low.set_index("lmi")["value"]["grid: frozen Hinf norm / gamma - 1"] > 0


def test_sampled_hinf_is_the_continuous_optimum_as_dt_goes_to_zero(paper, hinf):
    # No disk: γ(Δt) tends to the unbounded-bandwidth continuous optimum from above (Rust
    # test for the rates); at the sensor's 10 s it is within 1 % of it.
    sc, noise, _ = paper
    from cislunar_nav.synthesis import synthesize

    c = synthesize(LpvModel(mu=sc.mu), sc.box, weights="noise", noise=noise,
                   polytope="surface", segments=(4, 6), max_speed=None)  # fmt: skip
    # Measured 7.2e-4 on this 0.5-TU box (2.4e-4 on the 3-TU one).
    assert 0 < hinf[0].gamma / c.gamma - 1 < 2e-3, (hinf[0].gamma, c.gamma)


def test_sampled_mixed_design(paper, hinf):
    _, _, h2 = paper
    d, mixed = hinf
    assert mixed.gamma_star == d.gamma and mixed.gamma_bound == 2 * d.gamma
    # The γ constraint costs bound (measured 77.8 km against 69.4 km over 3 TU's box).
    assert mixed.bound > h2.bound
    ref = cvxpy_sampled(mixed)
    assert ref["status"] in ("optimal", "optimal_inaccurate"), ref["status"]
    assert abs(ref["bound"] / mixed.bound - 1) < 1e-3, (ref["bound"], mixed.bound)
    v = mixed.verify(5).set_index("lmi")["value"]
    vertices = v[v.index.str.startswith("vertex")]
    assert (vertices > 0).all(), vertices[vertices <= 0]
    assert v["grid: min eigenvalue"] > 0 and v["C_z P^-1 C_z' - Z"] < 1e-6, v
    assert v["grid: frozen Hinf norm / gamma_bound - 1"] <= 0, v
    # The output border is checked, and tightly: the same P and L against a γ 0.1 % under
    # the certified one fail at a vertex (measured −1.4e-8 there, +1.3e-11 at γ itself).
    low = dataclasses.replace(mixed, gamma_bound=0.999 * mixed.gamma_bound).verify(3)
    assert (low[low["lmi"].str.startswith("vertex")]["value"] < 0).any()


def test_sampled_hinf_and_mixed_refuse_bad_input(paper):
    sc, noise, _ = paper
    lpv = LpvModel(mu=sc.mu)
    with pytest.raises(InputError, match="dt is needed"):
        synthesize_sampled_hinf(lpv, sc.box)
    for bad in (True, "abc"):
        with pytest.raises((InputError, TypeError), match="dt"):
            synthesize_sampled_hinf(lpv, sc.box, dt=bad, noise=noise)
    with pytest.raises(InputError, match="k must be finite and > 1, got 1.0"):
        synthesize_sampled_mixed(lpv, sc.box, 1.0, noise=noise)
    with pytest.raises(InputError, match="give k only"):
        synthesize_sampled_mixed(lpv, sc.box, 2.0, noise=noise, gamma_bound=1.0)
    for g in (0.0, -1.0, float("inf")):
        with pytest.raises(InputError, match="gamma_bound"):
            synthesize_sampled(lpv, sc.box, noise=noise, gamma_bound=g)
    with pytest.raises(InputError, match="unknown option"):
        synthesize_sampled_hinf(lpv, sc.box, noise=noise, max_speed=10.0)
