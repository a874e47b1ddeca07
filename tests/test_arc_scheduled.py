"""The arc-scheduled H2 observer (`cislunar_nav.arc_scheduled`, ``src/arc_schedule.rs``):
the core's arc against NumPy's, the switching constants against cvxpy, the switched
certificate against the exact covariance of the switched error system, and the loop."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_lyapunov

from cislunar_nav import _core, trade
from cislunar_nav import arc_scheduled as arcs
from cislunar_nav._core import InputError
from cislunar_nav.filters import HinfObserver
from cislunar_nav.simulation import Scenario, simulate


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return Scenario.paper()


@pytest.fixture(scope="module")
def design(scenario):
    # Four arcs: the perilune passage in two, the long arc to apolune and back in two. A
    # 20-vertex surface polytope instead of the default 48 (the checks below hold for any
    # polytope; the solves take a third of the time).
    return arcs.synthesize_arcs(scenario, 4, offset=-0.15, segments=(2, 3))


def _spec(edges, k=None):
    k = len(edges) - 1 if k is None else k
    return {
        "mu": 0.01215,
        "r2_range": (0.01, 0.2),
        "edges": np.asarray(edges, dtype=float),
        "gains": np.zeros((k, 6, 6)),
        "boxes": np.tile([0.9, 1.1, 0.005, 0.25], (k, 1)),
    }


def test_core_arc_matches_numpy_along_the_orbit():
    sc = Scenario.paper(duration=1.6)
    x = simulate(sc).states[::7]
    spec = _spec([-0.3, 0.1, 0.9, 1.0, 1.7])
    psi, idx = _core._arc_index(spec, np.ascontiguousarray(x))
    ref = arcs.orbit_phase(x, 0.01215, (0.01, 0.2))
    assert np.abs(np.asarray(psi) - ref).max() < 1e-13
    # Both branches of the phase and every arc are visited over one revolution.
    assert ref.min() < 0.1 and ref.max() > 1.9 and set(idx) == {0, 1, 2, 3}
    e = spec["edges"]
    expect = np.searchsorted(e[1:-1], e[0] + (ref - e[0]) % 2.0, side="right")
    assert np.array_equal(np.asarray(idx), expect)


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        (_spec([0.0, 1.0, 1.5]), "edges must span"),
        (_spec([0.0, 1.0, 1.0, 2.0]), "strictly increasing"),
        (_spec([0.0, 1.0, 2.0], k=3), "edges must have 4"),
        ({**_spec([0.0, 2.0]), "r2_range": (0.2, 0.1)}, "r2_max"),
        ({**_spec([0.0, 2.0]), "boxes": np.array([[0.9, 1.1, 0.3, 0.2]])}, "r2"),
        ({**_spec([0.0, 2.0]), "gains": np.full((1, 6, 6), np.nan)}, "gains must be finite"),
    ],
)
def test_bad_arcs_are_input_errors_naming_the_field(spec, field):
    with pytest.raises(InputError, match=field):
        _core._arc_index(spec, np.zeros((1, 6)) + 0.5)


def test_bad_arguments_are_input_errors(scenario):
    with pytest.raises(InputError, match="k must be"):
        arcs.arc_edges(0)
    with pytest.raises(InputError, match="margin"):
        arcs.synthesize_arcs(scenario, 2, margin=-0.1)
    with pytest.raises(InputError, match="range_margin"):
        arcs.synthesize_arcs(scenario, 2, range_margin=0.7)
    with pytest.raises(InputError, match="decay_rate"):
        arcs.synthesize_arcs(scenario, 2, decay_rate=0.0)
    with pytest.raises(InputError, match="one per arc: 2"):
        arcs.synthesize_arcs(scenario, 2, decay_rate=[10.0, 20.0, 30.0])
    with pytest.raises(InputError, match="noise must be"):
        arcs.synthesize_arcs(scenario, 2, noise="diagonal")
    with pytest.raises(InputError, match="excess0"):
        arcs.bound_along(np.zeros(2), np.zeros(2), np.ones(1), np.ones(1), np.ones((1, 1)), -1)


def test_design_verifies_and_its_arcs_cover_the_orbit(design, scenario):
    # With the simulation row (arc "all"): 20 runs of the 3-TU scenario, initial errors drawn,
    # the switched loop's RMS under the switched bound (measured 0.46 of it).
    v = design.verify(scenario=scenario, runs=20)
    assert v["ok"].all(), v[~v["ok"]]
    assert v["arc"].iloc[-1] == "all" and 0.3 < v["value"].iloc[-1] < 1, v.iloc[-1]
    # The decay LMI imposed on every arc (decay_rate = 10 per TU) holds a posteriori, with
    # the solver's margin (epsilon 1e-7 in balanced units) only.
    assert (design.alpha >= 10.0 * (1 - 1e-6)).all(), design.alpha
    # Every arc is visited along the reference orbit, in the cyclic order.
    seq = design.reference["arcs"]
    sw = design.switches(seq)
    assert set(seq) == set(range(4))
    assert ((sw["to"] - sw["from"]) % 4 == 1).all()


def test_each_arc_design_matches_cvxpy(design):
    # Each arc's H2 LMIs with its decay rate (10 per TU) posed again in cvxpy on the full
    # 6-state problem (`synthesis_crosscheck.cvxpy_h2`, the decay LMI as the core's
    # `add_pole_regions` states it): the optimum to 1e-3 (measured within 5e-9 on these four
    # arcs). Without the decay LMI two arcs' bounds come out 14 % and 74 % lower, so the
    # check sees whether the decay LMI is posed.
    from cislunar_nav.synthesis_crosscheck import cvxpy_h2

    for k, arc in enumerate(design.arcs):
        assert arc.options["decay_rate"] == 10.0
        ref = cvxpy_h2(arc)
        assert ref["status"] in ("optimal", "optimal_inaccurate"), (k, ref["status"])
        assert abs(ref["bound"] / arc.bound - 1) < 1e-3, (k, ref["bound"], arc.bound)


def test_switching_constants_match_cvxpy(design):
    # α: the largest α with He(P A_cl) + 2αP ≼ 0 at every vertex; c: the least c with
    # X_a ≼ c X_b; each a one-variable SDP (cvxpy + Clarabel), against scipy's generalized
    # eigenvalues in `switching_constants`. Clarabel's tolerances (1e-8 relative gaps on
    # problems scaled to O(1)) leave 1e-5 relative.
    import cvxpy as cp

    from cislunar_nav.synthesis import vertex_matrices

    for j in (0, 2):
        d = design.arcs[j]
        s = 1.0 / np.linalg.norm(d.P, 2)
        P = d.P * s
        a = cp.Variable()
        cons = []
        for th in d.vertices:
            A, C, _ = vertex_matrices(th)
            Acl = A + d.L @ C
            M = P @ Acl + Acl.T @ P
            cons.append(0.5 * (M + M.T) + 2 * a * P << 0)
        # Where the imposed decay rate is the optimum (α = 10 on arc 2) many vertex LMIs are
        # active at once and Clarabel may end "optimal_inaccurate" (3.7e-11 from scipy's value
        # when it did): the agreement below is the check, not the status.
        prob = cp.Problem(cp.Maximize(a), cons)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "Solution may be inaccurate")
            prob.solve(solver="CLARABEL")
        assert prob.status in ("optimal", "optimal_inaccurate"), prob.status
        assert abs(a.value - design.alpha[j]) <= 1e-5 * abs(design.alpha[j])
    for i, k in [(0, 1), (1, 2), (2, 3), (3, 0)]:
        Xa, Xb = (np.linalg.inv(design.arcs[m].P) for m in (i, k))
        s = 1.0 / np.linalg.norm(Xb, 2)
        c = cp.Variable()
        cp.Problem(cp.Minimize(c), [c * Xb * s - Xa * s >> 0]).solve(solver="CLARABEL")
        assert abs(c.value - design.c[i, k]) <= 1e-5 * design.c[i, k]


def test_bound_holds_for_the_exact_covariance_of_the_switched_error_system(design):
    # The error system the certificate is about, along the reference orbit: in arc j,
    # e' = (A(ρ) + Lⱼ C_y(ρ)) e + (B_w + Lⱼ D_w,ⱼ) w with ρ the orbit's ranges held over
    # 600 s (a piecewise-constant trajectory inside arc j's polytope, which the certificate
    # covers), from Σ₀ = P0. Σ is propagated exactly (scipy's exponential and Lyapunov
    # solver), so the bound must hold at every step: a violation is a bug of the recursion
    # (c, α, ε).
    r = design.reference
    stride = 60
    t, rho, seq = r["t"][::stride], r["rho"][::stride], r["arcs"][::stride]
    bound = design.bound_along(t, seq, r["sigma0"])
    # The frozen closed loops of each arc at its samples, in one call of the model per arc.
    steps = []
    for j, d in enumerate(design.arcs):
        ks = np.flatnonzero(seq[:-1] == j)
        m = d.model.matrices(rho[ks])
        for i, k in enumerate(ks):
            steps.append((k, m.A[i] + d.L @ m.C_y[i], m.B_w + d.L @ d.d_w(m.D_w[i])))
    steps.sort(key=lambda s: s[0])
    S = r["sigma0"].copy()
    worst = 0.0
    for k, A, B in steps:
        # Over a hold Σ − X decays as Φ(Σ − X)Φᵀ, X the frozen loop's steady covariance
        # (A_cl is Hurwitz at every frozen ρ of a certified polytope): exact, and a 6 × 6
        # exponential instead of Van Loan's 12 × 12.
        X = solve_continuous_lyapunov(A, -B @ B.T)
        Phi = expm(A * (t[k + 1] - t[k]))
        S = Phi @ (S - X) @ Phi.T + X
        S = 0.5 * (S + S.T)
        worst = max(worst, np.trace(S[:3, :3]) / bound[k + 1])
    assert worst <= 1.0, worst
    # Not vacuous: the exact covariance reaches 75 % of the bound (at 600-s holds) somewhere.
    assert worst > 0.3, worst


def test_loop_switches_without_chattering_and_meets_its_bound(design, scenario):
    # Three runs of the observer (Rust) from the scenario's x̂(0), on three seeds: the arc the
    # core picked at each sample (from the estimate) switches in cyclic order, each arc held
    # for hours, and the bound along that very sequence, from Σ₀ = x̃(0) x̃(0)ᵀ (the second
    # moment obeys the same Lyapunov equation as the covariance), exceeds the run's mean
    # square error.
    obs = HinfObserver(design)
    for seed in (0, 1, 2):
        truth = simulate(Scenario.paper(seed=seed))
        est = obs.run(truth)
        seq = design.arc_of(est.x)
        sw = design.switches(seq)
        assert ((sw["to"] - sw["from"]) % 4 == 1).all(), sw
        assert sw["dwell"].iloc[1:].min() > 0.02  # TU: 2.4 h
        err = est.x[:, :3] - truth.states[:, :3]
        ms = float(np.mean(np.sum(err**2, axis=1)))
        e0 = est.x[0] - truth.states[0]
        bound = design.bound_along(truth.t, seq, np.outer(e0, e0))
        assert ms <= float(np.mean(bound)), (math.sqrt(ms), math.sqrt(np.mean(bound)))


def test_full_noise_arcs_cover_their_samples_and_verify():
    # Two arcs with the full 6 × 6 noise bound on one revolution (16-vertex polytope): each
    # arc's S̄ⱼ = R Rᵀ/Δt lies above the innovation covariance at every orbit sample of the
    # widened arc (the statement the certificate rests on; to rounding, 1e-12 of ‖S‖), below
    # the isotropic bound's relative size, and every LMI of the design re-checks with it.
    from cislunar_nav.sensing import range_noise as rn

    sc = Scenario.paper(duration=1.6)
    d = arcs.synthesize_arcs(sc, 2, offset=-0.5, noise="full", segments=(2, 2), samples=60)
    v = d.verify()
    assert v["ok"].all(), v[~v["ok"]]
    truth = simulate(sc)
    cov = rn.orbit_covariances(truth.states, sc.noise_model, sc.mu)
    psi = d.reference["psi"]
    for j, a in enumerate(d.arcs):
        bar = a.noise_root @ a.noise_root.T / sc.dt
        inside = arcs._in_arc(psi, d.edges[j] - d.margin, d.edges[j + 1] + d.margin)
        st = cov[inside]
        worst = (np.linalg.eigvalsh(bar - st)[:, 0] / np.linalg.norm(st, 2, axis=(1, 2))).min()
        assert worst >= -1e-12, (j, worst)
        mi = np.linalg.inv(st.mean(axis=0))
        ia, ib = rn.isotropic_bound(st[::10])
        assert np.trace(mi @ bar) < 0.5 * np.trace(mi @ np.diag([ia] * 3 + [ib] * 3))


def test_a_sweep_runs_the_switched_gains_as_monte_carlo_does(design):
    # `trade.sweep` ships each design as a spec (`_ObserverSpec`) and rebuilt it as a constant
    # gain, dropping the design's wrap of the core: the arcs ran with design.L alone (22.06 km
    # against 9.03 km through monte_carlo). The same runs now give the same table.
    sc = Scenario.paper(duration=0.05)
    obs = HinfObserver(design)
    mc = trade.monte_carlo(sc, ["h2:a"], 2, designs={"a": obs})
    sw = trade.sweep(sc, {"dt_seconds": [sc.dt_seconds]}, ["h2:a"], 2, designs={"a": obs})
    cols = ["rms_x", "rms_y", "rms_z", "max_x", "max_y", "max_z"]
    np.testing.assert_array_equal(sw[cols].to_numpy(), mc[cols].to_numpy())
