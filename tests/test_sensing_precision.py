"""The sensor-precision design (`cislunar_nav.sensing_precision`), against cvxpy, the plain H2
design at the precision it returns, and a simulation at that precision."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cislunar_nav import InputError, trade
from cislunar_nav import guaranteed_cost as gc
from cislunar_nav import sensing_precision as sp
from cislunar_nav.filters import HinfObserver
from cislunar_nav.model import LpvModel
from cislunar_nav.sensing import ConstantNoise
from cislunar_nav.sensing import range_noise as rn
from cislunar_nav.simulation import Scenario, simulate
from cislunar_nav.synthesis import NoiseSpec


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario.paper(duration=0.5)


@pytest.fixture(scope="module")
def design(scenario):
    # "What camera accuracy do I need for 10 km?"
    return sp.design_precision(scenario, 10.0)


def test_design_matches_cvxpy(design):
    # The same LMIs on the full 6-state problem: the optimal cost Σ w_j/σ_j² to 1e-3.
    ref = sp.cvxpy_precision(design)
    assert ref["status"] in ("optimal", "optimal_inaccurate"), ref["status"]
    cost = float(np.dot(design.weights, design.sigma**-2.0))
    assert abs(ref["cost"] / cost - 1) < 1e-3, (ref["cost"], cost, ref["sigma"], design.sigma)


def test_plain_h2_design_at_the_returned_precision_reaches_the_required_bound(scenario, design):
    # An independent solve: the H2 design (guaranteed_cost) on the loop's noise bound at the
    # returned σ. Its optimum cannot be below J by more than the solvers' accuracy (else
    # coarser bearings would do) nor above it (the precision design's gain is feasible).
    var = design.factors.T @ design.sigma**2
    noise = NoiseSpec(scenario.process_sigma, ConstantNoise(*np.sqrt(var)), scenario.dt)
    h2 = gc.synthesize_h2(LpvModel(mu=scenario.mu), scenario.box, noise=noise)
    assert abs(h2.bound / design.required - 1) < 1e-3, (h2.bound, design.required)
    assert design.bound <= design.required * (1 + 1e-9)


def test_channel_factors_bound_the_innovation_covariance(scenario):
    # S(ρ) = σ_E² M_E + σ_M² M_M ≼ blkdiag((a·σ²) I, (b·σ²) I) at every orbit point, for a mix.
    rho = simulate(scenario).true_ranges[::50]
    f = sp.channel_factors(rho, mu=scenario.mu)
    s1, s2 = 3e-5, 7e-5
    var = f.T @ np.array([s1**2, s2**2])
    bound = np.diag([var[0]] * 3 + [var[1]] * 3)
    for r1, r2 in rho:
        s = rn.innovation_covariance(r1, r2, s1, s2, mu=scenario.mu)
        assert np.linalg.eigvalsh(bound - s).min() > -1e-12 * var.max()


def test_verify(design):
    v = design.verify()
    assert (v["max_eig"] < 0).all(), v[v["max_eig"] >= 0]
    g = design.frozen_grid(7)
    assert g["hurwitz"].all() and g["trace"].max() <= design.bound


def test_simulation_at_the_returned_precision_meets_the_required_bound(scenario, design):
    # 0.5 TU, 3 runs, bearings drawn at the returned per-channel σ.
    sc = design.scenario(scenario)
    assert np.allclose(sc.noise_model.weights(np.array([[1.0, 0.1]])), design.sigma)
    df = trade.monte_carlo(sc, ["hinf:p"], 3, designs={"p": HinfObserver(design)})
    rms = gc.pooled_rms_km(df, "hinf:p")
    assert rms < 10.0, (rms, design.sigma_arcsec)
    # Not vacuous: the same runs without feedback (L = 0) miss the 10 km (about 20 km).
    zero = HinfObserver(dataclasses.replace(design, L=0 * design.L))
    df0 = trade.monte_carlo(sc, ["hinf:p"], 3, designs={"p": zero})
    assert gc.pooled_rms_km(df0, "hinf:p") > 10.0


def test_bad_input(scenario):
    with pytest.raises(InputError, match="required_km"):
        sp.design_precision(scenario, 0.0, honest=False)
    with pytest.raises(InputError, match="weights"):
        sp.design_precision(scenario, 10.0, weights=(1.0, -1.0), honest=False)
    assert math.isfinite(sp.design_precision(scenario, 50.0, honest=False).sigma_arcsec[0])
