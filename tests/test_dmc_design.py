"""The certified H2 observer with dynamic model compensation (`guaranteed_cost.synthesize_h2`
with ``dmc``): its LMIs re-checked in NumPy and solved again with cvxpy + Clarabel, its
σ_a → 0 limit against the plain design, its run against the plain observer's, the bound
against a simulation, bad settings, and its rows in the bake-off."""

from __future__ import annotations

import numpy as np
import pytest

from cislunar_nav import InputError, robustness
from cislunar_nav import guaranteed_cost as gc
from cislunar_nav.filters import Dmc, HinfObserver, observer_core
from cislunar_nav.model import LpvModel
from cislunar_nav.simulation import Scenario, simulate
from cislunar_nav.synthesis_crosscheck import cvxpy_h2

# σ_a of the limit check: 1e-6 DU/TU² (2.7e-9 m/s², 4000 times below the default), and 0.
SMALL_SIGMA = 1e-6


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario.paper(duration=0.5)


@pytest.fixture(scope="module")
def noise(scenario):
    return gc.loop_noise(scenario)


@pytest.fixture(scope="module")
def plain(scenario, noise):
    return gc.synthesize_h2(LpvModel(mu=scenario.mu), scenario.box, noise=noise)


@pytest.fixture(scope="module")
def comp(scenario, noise):
    return gc.synthesize_h2(LpvModel(mu=scenario.mu), scenario.box, noise=noise, dmc=Dmc())


@pytest.fixture(scope="module")
def small(scenario, noise):
    lpv = LpvModel(mu=scenario.mu)
    return {
        s: gc.synthesize_h2(lpv, scenario.box, noise=noise, dmc=Dmc(sigma=s))
        for s in (SMALL_SIGMA, 0.0)
    }


def test_compensated_design_is_certified_and_matches_cvxpy(comp, plain):
    assert comp.L.shape == (9, 6) and comp.P.shape == (9, 9)
    # Every LMI recomputed in NumPy from the compensated matrices written again in Python.
    v = comp.verify()
    assert (v["max_eig"] < 0).all(), v[v["max_eig"] >= 0]
    # More noise into the truth can only raise the optimum (σ_a = 0 is the plain problem).
    assert comp.bound > plain.bound * 1.001, (comp.bound, plain.bound)
    # The same LMIs on the full 9-state problem (the core solves two decoupled blocks) with
    # cvxpy + Clarabel at 1e-8: the optimum to 1e-3, the tolerance of the plain design's check.
    ref = cvxpy_h2(comp)
    assert ref["status"] in ("optimal", "optimal_inaccurate"), ref["status"]
    assert abs(ref["bound"] / comp.bound - 1) < 1e-3, (ref["bound"], comp.bound)
    # Frozen error systems (scipy's Lyapunov solver) on a grid: stable, below P⁻¹ and tr Z.
    g = comp.frozen_grid(5)
    assert g["hurwitz"].all()
    assert g["excess"].max() < 1e-9
    assert g["trace"].max() <= comp.bound


def test_mixed_compensated_design_matches_cvxpy(comp, scenario, noise):
    # The mixed H2/H∞ design takes the same path: γ ≤ 5 γ* (γ* the plain H∞ optimum) on the
    # 9-state model, its LMIs (with the mixed term) re-checked in NumPy and solved again with
    # cvxpy to 1e-3; its bound is at least the pure design's (one more constraint).
    d = gc.synthesize_mixed(LpvModel(mu=scenario.mu), scenario.box, 5.0, noise=noise, dmc=Dmc())
    assert (d.verify()["max_eig"] < 0).all()
    assert abs(cvxpy_h2(d)["bound"] / d.bound - 1) < 1e-3
    assert d.bound >= comp.bound * (1 - 1e-6)


def test_small_sigma_tends_to_the_plain_design_and_run(small, plain, scenario):
    """σ_a → 0: the compensated problem tends to the plain one plus three unforced, stable
    acceleration states, whose optimal P_aa grows without bound (their error covariance → 0).
    At σ_a = 0 Clarabel solves it and the bound and gain are the plain design's to the
    solver's reach on a problem whose optimum has P_aa without bound: measured bound 2e-6 …
    2.6e-5 and gain 4e-5 … 1.4e-4 relative as the last bits of the loop noise or OpenBLAS's
    thread count change. The optimum is flat in L (a gain off by δ raises the bound by O(δ²)),
    so the gain's tolerance is 1e-3 and the bound's 1e-4. At small σ_a > 0 the growing P_aa
    leaves the problem ill-conditioned and Clarabel stops "almost solved" (accepted: the
    certificate is the LMI re-check, `verify`), 3e-5 … 1.2e-4 above the optimum for σ_a from
    1e-9 to 1e-4, with the gain's position–velocity rows 2e-4 … 1.3e-3 of ‖L‖ off; the
    tolerances below are three times those measured scatters."""
    nL = np.linalg.norm(plain.L)
    zero, tiny = small[0.0], small[SMALL_SIGMA]
    assert abs(zero.bound / plain.bound - 1) < 1e-4, (zero.bound, plain.bound)
    assert np.linalg.norm(zero.L[:6] - plain.L) / nL < 1e-3
    assert abs(tiny.bound / plain.bound - 1) < 4e-4, (tiny.bound, plain.bound)
    rel = np.linalg.norm(tiny.L[:6] - plain.L) / nL
    assert rel < 4e-3, rel
    assert (tiny.verify()["max_eig"] < 0).all()
    truth = simulate(scenario, seed=3)
    a = HinfObserver(plain).run(truth)
    err = np.abs(a.x - truth.states)[:, :3].max()
    # The runs (0.5 TU) differ by what the gains' difference does, a share of the largest
    # position error of the order of that difference (measured 7e-6 at σ_a = 0 and 7e-5 at
    # 1e-6; the tolerances are about ten times those).
    for d, tol in ((zero, 1e-4), (tiny, 1e-3)):
        b = HinfObserver(d).run(truth)
        diff = np.abs(a.x - b.x)[:, :3].max()
        assert diff < tol * err, (d.dmc, diff, err)
        # The acceleration estimates stay a thousandth of σ_a, or at σ_a = 0 below 1e-5
        # DU/TU² (400 times below the default σ_a; measured under 1e-6 and 4e-6, set by the solver's
        # reach on the acceleration rows of L, see above).
        assert np.abs(b.info["accel"]).max() < 1e3 * max(d.dmc.sigma, 1e-8)


def test_step_is_the_run_and_bad_settings_raise(comp, scenario, noise):
    truth = simulate(scenario.replace(duration=0.002), seed=1)
    obs = HinfObserver(comp)
    est = obs.run(truth)
    assert est.info["accel"].shape == (len(truth.t), 3)
    assert (est.info["accel"][0] == 0).all()
    x9 = np.concatenate([truth.scenario.x0_hat, np.zeros(3)])
    for k in range(3):
        x9 = obs.step(x9, truth.measurements[k], truth.t[k + 1] - truth.t[k])
        np.testing.assert_array_equal(x9[:6], est.x[k + 1])
        np.testing.assert_array_equal(x9[6:], est.info["accel"][k + 1])
    with pytest.raises(InputError, match=r"\(9,\)"):
        obs.step(truth.scenario.x0_hat, truth.measurements[0], 1e-4)
    # A continuous gain is refused "sampled" by HinfObserver; the core refuses a compensated
    # observer run "sampled" on its own (its 9-state step has no per-sample form).
    with pytest.raises(InputError, match="continuous gain, got 'sampled'"):
        HinfObserver(comp, discretization="sampled")
    core = observer_core(
        comp.model, comp.L, {**obs.settings, "discretization": "sampled"}, comp.dmc
    )
    with pytest.raises(InputError, match='"sampled" has no compensated form'):
        core.run(
            np.ascontiguousarray(truth.t),
            np.ascontiguousarray(truth.measurements),
            np.ascontiguousarray(truth.visible),
            np.ascontiguousarray(truth.scenario.x0_hat),
            rho=None,
        )
    lpv, box = LpvModel(mu=scenario.mu), scenario.box
    bads = [(Dmc(tau=0.0), "tau"), (Dmc(sigma=-1e-3), "sigma"), (Dmc(tau=np.nan), "tau")]
    for bad, field in bads:
        with pytest.raises(InputError, match=f"dmc {field}"):
            gc.synthesize_h2(lpv, box, noise=noise, dmc=bad)
        with pytest.raises(InputError, match=f"dmc {field}"):
            observer_core(comp.model, comp.L, obs.settings, bad)
    with pytest.raises(InputError, match="dmc"):
        gc.synthesize_h2(lpv, box, noise=noise, dmc=(2.0, 4e-3))
    with pytest.raises(InputError, match=r"\(9, 6\)"):
        observer_core(comp.model, comp.L[:6], obs.settings, Dmc())


def test_bound_against_simulation(comp, scenario):
    # 0.5 TU, 3 runs (the 3 TU, 20-run figures are in docs/robustness.md).
    row = gc.bound_against_simulation(comp, scenario, 3).iloc[0]
    assert row["covered"]
    assert row["rms_km"] < row["bound_km"], row
    bic = Scenario.stress("bicircular", duration=0.01)
    assert not gc.bound_against_simulation(comp, bic, 1).iloc[0]["covered"]


def test_bakeoff_rows_reproduce_on_one_and_two_threads():
    names = ["h2:certified", "h2:certified+dmc", "est:ekf+dmc"]
    kw = dict(duration=0.02, seed=2, cost=False)
    a = robustness.bakeoff(names, ["nominal"], 2, n_threads=1, **kw).table
    b = robustness.bakeoff(names, ["nominal"], 2, n_threads=2, **kw).table
    assert list(a["label"]) == ["H2 (certified)", "H2 (certified)+DMC", "EKF+DMC"]
    assert a.equals(b)
