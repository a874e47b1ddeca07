"""The paper's H∞ design with dynamic model compensation (`synthesis.synthesize` with ``dmc``):
its LMIs re-checked in NumPy and solved again with cvxpy + Clarabel, its σ_a → 0 limit against
the plain design, its L2 gain against a continuous-time simulation of the loop, the run as the
observer makes it, bad settings, and its row in the bake-off."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cislunar_nav import InputError, robustness, sensing, synthesis
from cislunar_nav.filters import Dmc, HinfObserver
from cislunar_nav.model import LpvModel
from cislunar_nav.simulation import Scenario, simulate
from cislunar_nav.synthesis_crosscheck import cvxpy_synthesis

SC = Scenario.paper(duration=0.2)


@pytest.fixture(scope="module")
def plain():
    return synthesis.synthesize(LpvModel.paper(), SC.box, max_speed=SC.max_speed)


@pytest.fixture(scope="module")
def comp():
    return synthesis.synthesize(LpvModel.paper(), SC.box, max_speed=SC.max_speed, dmc=Dmc())


def test_design_is_certified_and_matches_cvxpy(comp, plain):
    assert comp.L.shape == (9, 6) and comp.P.shape == (9, 9)
    # Every LMI (bounded real lemma per vertex, P ≻ 0) recomputed in NumPy from the
    # compensated matrices written again in Python (`guaranteed_cost.compensated_matrices`).
    v = comp.verify()
    assert (v["max_eig"] < 0).all(), v[v["max_eig"] >= 0]
    assert len(v) == len(comp.vertices) + 1
    # w_a is one more input: the optimum cannot fall below the plain one.
    assert comp.gamma >= plain.gamma * (1 - 1e-6), (comp.gamma, plain.gamma)
    # The full 9-state LMIs (the core solves two decoupled blocks), the disk included, in
    # cvxpy + Clarabel at 1e-8: γ to 1e-3, the plain design's cross-check tolerance.
    ref = cvxpy_synthesis(comp)
    assert ref["status"] in ("optimal", "optimal_inaccurate"), ref["status"]
    assert abs(ref["gamma"] / comp.gamma - 1) < 1e-3, (ref["gamma"], comp.gamma)
    # Frozen error systems (python-control) on a grid of the box: Hurwitz, norms below γ.
    g = comp.frozen_grid(5)
    assert g["hurwitz"].all()
    assert g["hinf"].max() <= comp.gamma * (1 + 1e-6)
    # The poles inside the disk (max_speed) at a point of the box.
    assert np.abs(comp.poles(1.0, 0.05)).max() < SC.max_speed


def test_zero_sigma_is_the_plain_design(plain, comp):
    """σ_a → 0: three undriven, stable acceleration states (a block-diagonal P with P_aa large
    enough satisfies the 9-state LMIs), so γ is the plain optimum. Measured at σ_a = 0: γ
    1.5e-5 above the plain one (Clarabel stops "almost solved" as P_aa grows), the position–
    velocity gain 1.9e-3 of ‖L‖ away (the min-γ gain is not unique: γ is flat along some
    directions of L; the default σ_a gives 3e-4 … 6e-4 from run to run). Tolerances: a few
    times those."""
    z = synthesis.synthesize(LpvModel.paper(), SC.box, max_speed=SC.max_speed, dmc=Dmc(sigma=0.0))
    assert abs(z.gamma / plain.gamma - 1) < 1e-4, (z.gamma, plain.gamma)
    assert np.linalg.norm(z.L[:6] - plain.L) / np.linalg.norm(plain.L) < 1e-2
    assert (z.verify()["max_eig"] < 0).all()
    # With the paper's weights (a unit white disturbance channel on the velocities) the
    # acceleration channel, √(2σ_a²/τ) = 4e-3 at the defaults, hardly moves the optimum.
    assert abs(comp.gamma / plain.gamma - 1) < 1e-4, (comp.gamma, plain.gamma)


def test_l2_gain_holds_in_continuous_time(system):
    """‖z̃‖₂/‖w‖₂ ≤ γ for the compensated loop, w = (d/q, bearing noise / W, w_a): the CR3BP
    truth with a Gauss–Markov acceleration ȧ = −a/τ + √(2σ²/τ) w_a on its velocity rates, the
    bearings, and the 9-state observer integrated together in continuous time (scipy), x̃(0) = 0,
    ρ from the truth (the LPV model is exact there), w held piecewise constant. A slow design
    (poles inside |λ| < 1000 per TU) so that the explicit integration follows it; σ_a large
    (0.05) so that the acceleration channel matters."""
    dmc = Dmc(tau=0.5, sigma=0.05)
    d = synthesis.synthesize(LpvModel.paper(), SC.box, max_speed=1000.0, dmc=dmc)
    m = d.model
    L = d.L
    q = m.process_weight
    qa = np.sqrt(2 * dmc.sigma**2 / dmc.tau)
    rng = np.random.default_rng(5)
    x = np.asarray(SC.x0, dtype=float)
    s = np.concatenate([x, np.zeros(3), x, np.zeros(3), [0.0]])
    h = 2e-3
    den = 0.0
    for _ in range(60):
        dk = rng.uniform(-0.01, 0.01, 3)
        gk = rng.normal(size=6)
        wa = rng.normal(size=3)

        def rhs(t, s, dk=dk, gk=gk, wa=wa):
            xs, a, xh, ah = s[:6], s[6:9], s[9:15], s[15:18]
            rho = sensing.ranges(system, xs)
            mk = m.matrices(rho)
            y = sensing.measurement(system, xs) + np.repeat(m.noise.weights(rho), 3) * gk
            fx = system.eom(xs)
            fx[3:] += dk + a
            nu = mk.C_y @ xh + mk.d - y
            fh = mk.A @ xh + mk.b + L[:6] @ nu
            fh[3:] += ah
            e = xs[:3] - xh[:3]
            return np.concatenate(
                [fx, -a / dmc.tau + qa * wa, fh, -ah / dmc.tau + L[6:] @ nu, [e @ e]]
            )

        sol = solve_ivp(rhs, (0, h), s, method="DOP853", rtol=1e-10, atol=1e-13)
        s = sol.y[:, -1].copy()
        den += h * (np.sum((dk / q) ** 2) + np.sum(gk**2) + np.sum(wa**2))
    ratio = np.sqrt(s[18] / den)
    assert 0 < ratio < d.gamma, (ratio, d.gamma)


def test_run_and_bad_settings(comp):
    truth = simulate(SC.replace(duration=0.01), seed=1)
    est = HinfObserver(comp).run(truth)
    assert est.info["accel"].shape == (len(truth.t), 3)
    assert np.isfinite(est.x).all()
    lpv = LpvModel.paper()
    bads = [(Dmc(tau=0.0), "tau"), (Dmc(sigma=-1e-3), "sigma"), (Dmc(tau=np.nan), "tau")]
    for bad, field in bads:
        with pytest.raises(InputError, match=f"dmc {field}"):
            synthesis.synthesize(lpv, SC.box, max_speed=SC.max_speed, dmc=bad)
    with pytest.raises(InputError, match="dmc"):
        synthesis.synthesize(lpv, SC.box, max_speed=SC.max_speed, dmc=(2.0, 4e-3))
    with pytest.raises(InputError, match="gain_bound"):
        synthesis.synthesize(lpv, SC.box, max_speed=SC.max_speed, gain_bound=1e6, dmc=Dmc())


def test_bakeoff_row_reproduces_on_one_and_two_threads(comp):
    # The default designs (`robustness.paper_designs`) hold this one; passed here to save
    # the solve.
    kw = dict(designs={"paper+dmc": comp}, duration=0.02, seed=2, cost=False)
    a = robustness.bakeoff(["hinf:paper+dmc"], ["nominal"], 2, n_threads=1, **kw).table
    b = robustness.bakeoff(["hinf:paper+dmc"], ["nominal"], 2, n_threads=2, **kw).table
    assert list(a["label"]) == ["H∞ (paper)+DMC"]
    assert a.equals(b)
    assert np.isfinite(a["rms_pos_km"]).all()


def test_gain_of_the_loop_as_it_runs(comp, plain):
    """`synthesis_crosscheck.empirical_gain`: the observer as the package runs it, x̃(0) = 0,
    on a nominal truth (0.2 TU). With ρ from the truth the loop is the certified LPV system up
    to the sampled predictor, and ‖z̃‖₂/‖w‖₂ stays below γ; with ρ from the noisy bearings the
    range-solver errors are outside w, so that ratio is measured, not bounded (it is finite)."""
    from cislunar_nav.synthesis_crosscheck import empirical_gain

    truth = simulate(SC, seed=4)
    for d in (plain, comp):
        covered = empirical_gain(d, truth, rho="truth")
        assert 0 < covered["ratio"] < d.gamma, covered
        assert np.isfinite(empirical_gain(d, truth)["ratio"])
    # verify(truth) carries the covered ratio as its last row (≤ 0 when the certificate holds).
    v = plain.verify(truth)
    ratio = empirical_gain(plain, truth, rho="truth")["ratio"] / plain.gamma - 1
    assert v["lmi"].iloc[-1].startswith("empirical L2 gain") and v["max_eig"].iloc[-1] == ratio < 0
