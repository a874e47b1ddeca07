"""Truth simulation and the H∞ observer: reproducibility, the exact ZOH step against a fine
integration of eq. obs, the error dynamics of eq. estim-error, the L2 guarantee, bad input."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cislunar_nav import filters, model, sensing, simulation, synthesis

SHORT = simulation.Scenario.paper(duration=0.2)


@pytest.fixture(scope="module")
def slow_design():
    """A slow design (poles inside |λ| < 1000 per TU, ten times the CR3BP's fastest natural
    frequency √s_max ≈ 94) that a fine explicit integration follows."""
    return synthesis.synthesize(model.LpvModel.paper(), SHORT.box, max_speed=1000.0)


@pytest.fixture(scope="module")
def paper_design():
    return synthesis.synthesize(model.LpvModel.paper(), SHORT.box, max_speed=SHORT.max_speed)


def test_sampled_observer_matches_fine_integration_of_eq_obs(slow_design):
    tr = simulation.simulate(SHORT)
    obs = filters.HinfObserver(slow_design, discretization="zoh")
    est = obs.run(tr)
    m = slow_design.model
    L = slow_design.L
    rho = est.info["rho"]
    x = tr.scenario.x0_hat.copy()
    # Eq. obs with y and ρ held over each interval, integrated with scipy (independent).
    for k in range(len(tr) - 1):
        mk = m.matrices(rho[k])
        F = mk.A + L @ mk.C_y
        g = -L @ (tr.measurements[k] - mk.d) + mk.b
        sol = solve_ivp(
            lambda t, s, F=F, g=g: F @ s + g,
            (tr.t[k], tr.t[k + 1]),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
        )
        x = sol.y[:, -1]
        if k + 1 in (10, 1000, len(tr) - 1):
            np.testing.assert_allclose(est.x[k + 1], x, rtol=0, atol=1e-8)


def test_error_dynamics_with_frozen_rho_match_estim_error(slow_design):
    """With ρ frozen and the LPV plant as truth, x' − x̂' = (A + L C) e + (B_w + L D_w) w
    (eq. estim-error), where x̂' is the Rust observer's own vector field, read off a very short
    exact step: (x̂(δ) − x̂(0))/δ = x̂'(0) + O(δ‖F‖)."""
    m = slow_design.model
    L = slow_design.L
    obs = filters.HinfObserver(slow_design, clamp_to_box=False, discretization="zoh")
    rng = np.random.default_rng(0)
    for rho in (np.array([1.0, 0.1]), np.array([0.96, 0.012])):
        mk = m.matrices(rho)
        x = np.array([1.0, 0.0, -0.1, 0.0, 0.1, 0.0])
        xh = x + rng.normal(scale=1e-4, size=6)
        w = rng.normal(size=9)
        y = mk.C_y @ x + mk.D_w @ w + mk.d
        delta = 1e-9
        xh_dot = (obs.step(xh, y, delta, rho=tuple(rho)) - xh) / delta
        x_dot = mk.A @ x + mk.B_w @ w + mk.b
        e_dot = (mk.A + L @ mk.C_y) @ (x - xh) + (mk.B_w + L @ mk.D_w) @ w
        scale = max(np.abs(x_dot).max(), np.abs(e_dot).max())
        # O(δ‖F‖) truncation (‖F‖ ≤ 1e3 per TU here) plus roundoff ε/δ of the difference.
        np.testing.assert_allclose(x_dot - xh_dot, e_dot, rtol=0, atol=1e-5 * scale)


def _noise_free(dts):
    return SHORT.replace(
        dt_seconds=dts,
        process_noise="none",
        eta_min_arcsec=0.0,
        eta_max_arcsec=0.0,
        x0_error=(0.0,) * 6,
    )


@pytest.mark.parametrize("max_speed", [None, 1e7])
def test_exact_step_matches_scipy_expm(paper_design, max_speed):
    """The ZOH and predictor steps against scipy's expm of the augmented [F g; 0 0]Δt (and
    NumPy RK4 for the predictor's model part), across Table I's box (ρ inside it: the observer
    clamps) and with a 1e7-per-TU design, whose ‖FΔt‖₁ ~ 1e3 needs up to ten squarings."""
    from scipy.linalg import expm

    d = paper_design
    if max_speed is not None:
        d = synthesis.synthesize(model.LpvModel.paper(), SHORT.box, max_speed=max_speed)
    mu = d.model.mu
    tr = simulation.simulate(SHORT)
    dt = SHORT.dt
    k = 57
    x, y = tr.states[k] + 1e-6, tr.measurements[k]
    for rho in [(1.0, 0.1), (1.03, 0.02), (0.96, 0.2), (0.99, 0.06)]:
        mk = d.model.matrices(rho)
        F = mk.A + d.L @ mk.C_y
        nu = y - mk.C_y @ x - mk.d
        aug = np.zeros((7, 7))
        aug[:6, :6] = F * dt
        aug[:6, 6] = (-d.L @ (y - mk.d) + mk.b) * dt
        zoh = (expm(aug) @ np.append(x, 1.0))[:6]
        got = filters.HinfObserver(d, discretization="zoh").step(x, y, dt, rho=rho)
        # Both exponentials have a backward error of about ε‖aug‖₁, so they differ by a few
        # ε‖aug‖₁‖[x; 1]‖ (measured: up to 16 ε‖aug‖₁; a wrong step is off by far more).
        tol = 64 * np.finfo(float).eps * np.abs(aug).sum(axis=0).max() * max(1, np.abs(x).max())
        np.testing.assert_allclose(got, zoh, rtol=0, atol=tol)
        aug[:6, 6] = -d.L @ nu * dt
        phi = expm(aug)[:6, 6]

        def eom(s):
            r1 = np.linalg.norm(s[:3] + [mu, 0, 0])
            r2 = np.linalg.norm(s[:3] - [1 - mu, 0, 0])
            k1, k2 = (1 - mu) / r1**3, mu / r2**3
            ax = 2 * s[4] + s[0] - k1 * (s[0] + mu) - k2 * (s[0] - 1 + mu)
            ay = -2 * s[3] + s[1] - (k1 + k2) * s[1]
            return np.array([*s[3:], ax, ay, -(k1 + k2) * s[2]])

        k1 = eom(x)
        k2 = eom(x + 0.5 * dt * k1)
        k3 = eom(x + 0.5 * dt * k2)
        k4 = eom(x + dt * k3)
        rk4 = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        got = filters.HinfObserver(d).step(x, y, dt, rho=rho)
        tol = 64 * np.finfo(float).eps * np.abs(aug).sum(axis=0).max()
        np.testing.assert_allclose(got, rk4 + phi, rtol=0, atol=max(tol, 1e-15))


def test_zero_noise_predictor_tracks_to_integration_accuracy(paper_design):
    tr = simulation.simulate(_noise_free(10.0))
    est = filters.HinfObserver(paper_design).run(tr)
    # RK4 prediction with substeps ≤ 1e-4 TU against the DOP853 truth at 1e-12.
    assert np.abs(est.x - tr.states).max() < 1e-10


def test_zero_noise_zoh_lag_is_first_order_in_the_sample_interval(paper_design):
    # With y held, the ZOH observer's only error is the hold: halving Δt halves it.
    errs = []
    for dts in (10.0, 5.0):
        tr = simulation.simulate(_noise_free(dts))
        est = filters.HinfObserver(paper_design, discretization="zoh").run(tr)
        errs.append(np.abs(est.x[:, :3] - tr.states[:, :3]).max())
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.15), errs
    assert errs[0] < 1e-5


def test_paper_design_stays_stable_at_the_sensor_rate(paper_design):
    tr = simulation.simulate(SHORT)
    fast = synthesis.synthesize(model.LpvModel.paper(), SHORT.box, max_speed=1e7)
    for d in (paper_design, fast):
        for disc in ("predictor", "zoh"):
            est = filters.HinfObserver(d, discretization=disc).run(tr)
            err = np.abs(est.x[:, :3] - tr.states[:, :3])
            assert np.isfinite(err).all() and err.max() < 1e-2


def test_l2_gain_holds_in_continuous_time(slow_design, system):
    """‖z̃‖₂/‖w‖₂ ≤ γ with x̃(0) = 0 and ρ from the truth: the plant, the measurement and the
    observer integrated together in continuous time (scipy), w held piecewise constant."""
    d = slow_design
    m = d.model
    L = d.L
    q = m.process_weight
    rng = np.random.default_rng(5)
    x = np.asarray(SHORT.x0, dtype=float)
    xh = x.copy()
    h = 2e-3
    num = den = 0.0
    for _ in range(60):
        dk = rng.uniform(-0.01, 0.01, 3)
        gk = rng.normal(size=6)

        def rhs(t, s, dk=dk, gk=gk):
            xs, xhs = s[:6], s[6:12]
            rho = sensing.ranges(system, xs)
            mk = m.matrices(rho)
            y = sensing.measurement(system, xs) + np.repeat(m.noise.weights(rho), 3) * gk
            fx = system.eom(xs)
            fx[3:] += dk
            fh = (mk.A + L @ mk.C_y) @ xhs - L @ (y - mk.d) + mk.b
            e = xs[:3] - xhs[:3]
            return np.concatenate([fx, fh, [e @ e]])

        sol = solve_ivp(
            rhs, (0, h), np.concatenate([x, xh, [0.0]]), method="DOP853", rtol=1e-10, atol=1e-13
        )
        x, xh = sol.y[:6, -1], sol.y[6:12, -1]
        num += sol.y[12, -1]
        den += h * (np.sum((dk / q) ** 2) + np.sum(gk**2))
    ratio = np.sqrt(num / den)
    assert 0 < ratio < d.gamma, (ratio, d.gamma)


def test_bad_input():
    with pytest.raises(ValueError, match="duration"):
        simulation.Scenario.paper(duration=-1.0)
    with pytest.raises(ValueError, match="dt_seconds"):
        simulation.Scenario.paper(dt_seconds=0.0)
    with pytest.raises(ValueError, match="unknown scenario field"):
        simulation.Scenario.from_dict({"duration": 1.0, "colour": "red"})
    with pytest.raises(ValueError, match="'box'"):
        simulation.simulate(SHORT.replace(box=(0.99, 1.0, 0.05, 0.2)))
    obs = filters.HinfObserver(
        synthesis.synthesize(model.LpvModel.paper(), SHORT.box, max_speed=1000.0)
    )
    with pytest.raises(ValueError, match="shape"):
        obs.step(np.asarray(SHORT.x0), np.zeros(5), 1e-4)
    with pytest.raises(ValueError, match="rho"):
        obs.run(simulation.simulate(SHORT.replace(duration=0.01)), rho="guess")


def test_one_body_policy(paper_design):
    """With the Earth hidden (an Earth-only outage), ``one_body="predict"`` runs the model
    alone: the same estimate as hiding both bodies there; ``"partial"`` corrects with the
    Moon's columns, which changes it. A bad policy is a ValueError naming it."""
    import dataclasses

    sc = simulation.Scenario.paper(duration=0.01, earth_outages=((0.002, 0.006),))
    truth = simulation.simulate(sc)
    hidden = ~truth.visible[:, 0]
    assert hidden.any() and truth.visible[hidden, 1].all()
    both = truth.visible.copy()
    both[hidden] = False
    blind = dataclasses.replace(truth, visible=both)
    predict = filters.HinfObserver(paper_design).run(truth)
    np.testing.assert_array_equal(predict.x, filters.HinfObserver(paper_design).run(blind).x)
    partial = filters.HinfObserver(paper_design, one_body="partial").run(truth)
    first = np.flatnonzero(hidden)[0]
    np.testing.assert_array_equal(partial.x[: first + 1], predict.x[: first + 1])
    assert np.abs(partial.x[first + 1] - predict.x[first + 1]).max() > 1e-9
    with pytest.raises(ValueError, match='one_body must be "predict" or "partial"'):
        filters.HinfObserver(paper_design, one_body="moon")
