"""The finite-horizon H2 observer (`cislunar_nav.finite_horizon_h2`,
``src/guaranteed_cost/periodic.rs``'s `Horizon::Finite`, the non-periodic clock gain of
``src/arc_schedule.rs``): the LMIs against cvxpy, the certificate against the exact
covariance of the time-varying error system from P0, the core's gain against NumPy's, and the
loop against its bound."""

from __future__ import annotations

import numpy as np
import pytest

from cislunar_nav import finite_horizon_h2 as fh
from cislunar_nav import trade
from cislunar_nav._core import InputError
from cislunar_nav.filters import HinfObserver, default_P0
from cislunar_nav.guaranteed_cost import pooled_rms_km
from cislunar_nav.simulation import Scenario

from .test_periodic_h2 import cvxpy_bound, exact_covariance_ratio


@pytest.fixture(scope="module")
def short() -> Scenario:
    # 1 TU: the first perilune (0.805 TU) is inside the horizon.
    return Scenario.paper(duration=1.0)


@pytest.fixture(scope="module")
def design(short):
    # Three phase-uniform segments, the first halved once, on a 16-vertex surface polytope
    # each; the checks below hold for any K and polytope.
    return fh.synthesize_finite_horizon(short, 3, early=1, segments=(2, 2))


def test_lmis_match_cvxpy(design):
    # The same LMIs (K + 1 nodes, end weights Δ/2, P̃(0) ≼ h² T P0⁻¹ T) posed in cvxpy on the
    # full 6-state problem: the optimum agrees with the core's to 1e-3 relative (the issue's
    # rule).
    assert design.k == 4 and design.P.shape == (5, 6, 6)
    bound = cvxpy_bound(design)
    assert abs(bound / design.bound - 1) < 1e-3, (bound, design.bound)


def test_design_verifies_and_core_gain_is_p_inverse_y(design):
    v = design.verify()
    assert v["ok"].all(), v[~v["ok"]]
    # The initial condition is active (the optimum wants X(0) as small as P0 allows).
    assert v["value"].iloc[-1] > 0.99, v
    # The core's L(t) = P(t)⁻¹Y(t) against NumPy's interpolation inside the horizon and at
    # the nodes, 1e-12 relative (a 6 × 6 solve); outside it the clock does not wrap: the end
    # nodes' gains are held.
    t = np.concatenate([np.linspace(0.0, 1.0, 57), design.nodes])
    L = design.gain(t)
    ref = np.linalg.solve(design._interp(t, design.P), design._interp(t, design.Y))
    assert np.abs(L - ref).max() <= 1e-12 * np.abs(ref).max()
    last = np.linalg.solve(design.P[-1], design.Y[-1])
    assert np.abs(design.gain(np.array([1.5, 40.0])) - last).max() <= 1e-12 * np.abs(last).max()
    assert np.array_equal(design.segment_of(np.array([-1.0, 1.5])), [0, design.k - 1])
    assert np.array_equal(
        design.segment_of(t[:57]), np.searchsorted(design.nodes[1:-1], t[:57], side="right")
    )
    # The time mean of tr Z(t) over [0, t_f] (trapezoid, exact for linear Z) is the bound,
    # and from Σ₀ = P0 (ε₀ = 0) the run's certified RMS bound is its square root.
    tt = np.linspace(0, 1.0, 200_001)
    assert abs(np.trapezoid(design.traces(tt), tt) / design.bound - 1) < 1e-8
    assert np.array_equal(design.sigma0, default_P0(Scenario.paper()))
    assert design.excess0(design.sigma0) == 0.0


def test_bound_holds_for_the_exact_covariance_from_p0(design):
    # The time-varying error system from Σ₀ = P0 along the reference orbit, ρ and L held over
    # 300 s (as the periodic test): its position second moment stays below tr Z(t) at every
    # step, and the bound is not vacuous (measured: 0.99 of it at worst, at t = 0 where
    # Σ(0) = P0 and X(0) = P(0)⁻¹ touch: the initial LMI is active).
    worst = exact_covariance_ratio(design)
    assert worst <= 1.0, worst
    assert worst > 0.5, worst


def test_loop_meets_its_bound_on_the_nominal_scenario():
    # The paper scenario (3 TU), 20 runs from initial errors drawn from P0, on seed 0 and one
    # more: the pooled RMS position error lies below the certified RMS bound √(mean tr Z) of
    # a coarse design (8 phase segments, the first halved twice, 16 vertices; measured:
    # about 25 km against 48 km), and the bound is not vacuous.
    sc = Scenario.paper()
    d = fh.synthesize_finite_horizon(sc, 8, early=2, segments=(2, 2))
    assert d.verify()["ok"].all()
    obs = {"f": HinfObserver(d)}
    for seed in (0, 1):
        df = trade.monte_carlo(
            sc.replace(seed=seed), ["hinf:f"], 20, designs=obs, initial_error="drawn"
        )
        assert not df["diverged"].any()
        rms = pooled_rms_km(df, "hinf:f")
        assert 0.2 * d.rms_bound_km < rms <= d.rms_bound_km, (rms, d.rms_bound_km)


def test_bad_arguments_are_input_errors(short, design):
    with pytest.raises(InputError, match="k must be"):
        fh.synthesize_finite_horizon(short, 0)
    with pytest.raises(InputError, match="early must be"):
        fh.synthesize_finite_horizon(short, 2, early=-1)
    with pytest.raises(InputError, match="horizon must be positive"):
        fh.synthesize_finite_horizon(short, 2, horizon=-1.0)
    with pytest.raises(InputError, match="horizon must be at most"):
        fh.synthesize_finite_horizon(short, 2, horizon=2.0)
    with pytest.raises(InputError, match="sigma0 must be positive definite"):
        fh.synthesize_finite_horizon(short, 2, sigma0=-np.eye(6))
    with pytest.raises(InputError, match="sigma0 must be a finite symmetric"):
        fh.synthesize_finite_horizon(short, 2, sigma0=np.eye(5))
    with pytest.raises(InputError, match="margin must be"):
        fh.synthesize_finite_horizon(short, 2, margin=-0.1)
    with pytest.raises(InputError, match="certified horizon"):
        design.bound_along(np.array([0.0, 1.5]), None)
