"""Integrators against scipy's solve_ivp, conservation laws, finite differences and the
theoretical order of RK4."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import cislunar_nav as cn
from cislunar_nav import events

from .conftest import PAPER_PERIOD
from .test_dynamics import eom_numpy


def scipy_rhs(t, s):
    return eom_numpy(s)


def test_dop853_matches_scipy_over_one_period(system, x0):
    ref = solve_ivp(scipy_rhs, (0, PAPER_PERIOD), x0, method="DOP853", rtol=1e-13, atol=1e-13)
    got = cn.propagate(system, x0, (0, PAPER_PERIOD), rtol=1e-13, atol=1e-13)
    assert got.success and got.status == 0
    assert got.y.shape == (6, got.t.size) and got.t[0] == 0 and got.t[-1] == PAPER_PERIOD
    # Two independent integrations at 1e-13 agree to a few 1e-12; 1e-10 is the bound.
    np.testing.assert_allclose(got.y[:, -1], ref.y[:, -1], rtol=0, atol=1e-10)


def test_dense_output_matches_scipy_at_t_eval(system, x0):
    t_eval = np.linspace(0, PAPER_PERIOD, 57)
    ref = solve_ivp(
        scipy_rhs, (0, PAPER_PERIOD), x0, method="DOP853", rtol=1e-13, atol=1e-13, t_eval=t_eval
    )
    got = cn.propagate(system, x0, (0, PAPER_PERIOD), t_eval=t_eval, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(got.t, t_eval)
    np.testing.assert_allclose(got.y, ref.y, rtol=0, atol=1e-10)


def test_backward_integration_returns_to_start(system, x0):
    fwd = cn.propagate(system, x0, (0, 1.0), t_eval=[1.0], rtol=1e-13, atol=1e-13)
    back = cn.propagate(system, fwd.y[:, -1], (1.0, 0.0), t_eval=[0.0], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(back.y[:, -1], x0, atol=1e-11)


def test_jacobi_drift_over_ten_periods(system, x0):
    sol = cn.propagate(system, x0, (0, 10 * PAPER_PERIOD), rtol=1e-12, atol=1e-12)
    c = system.jacobi(sol.y.T)
    drift = np.abs(c - c[0]).max()
    assert drift < 1e-11, drift


def test_stm_matches_central_differences(system, x0):
    t = 0.5 * PAPER_PERIOD
    sol = cn.propagate(system, x0, (0, t), t_eval=[0.0, t], stm=True, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(sol.stm[0], np.eye(6))
    phi = sol.stm[-1]
    # The state part of the augmented integration is the plain trajectory.
    plain = cn.propagate(system, x0, (0, t), t_eval=[t], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(sol.y[:, -1], plain.y[:, -1], atol=1e-11)
    h = 1e-6
    fd = np.empty((6, 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        yp = solve_ivp(scipy_rhs, (0, t), x0 + e, method="DOP853", rtol=1e-13, atol=1e-14)
        ym = solve_ivp(scipy_rhs, (0, t), x0 - e, method="DOP853", rtol=1e-13, atol=1e-14)
        fd[:, k] = (yp.y[:, -1] - ym.y[:, -1]) / (2 * h)
    rel = np.abs(phi - fd).max() / np.abs(phi).max()
    assert rel < 1e-6, rel


def test_y_crossings_match_scipy_events(system, x0):
    t_end = 1.7
    got = cn.propagate(system, x0, (0, t_end), events=events.plane_crossing("y", 0.0))
    ev = lambda t, s: s[1]  # noqa: E731
    ref = solve_ivp(scipy_rhs, (0, t_end), x0, method="DOP853", rtol=1e-13, atol=1e-13, events=ev)
    # scipy reports the start (y(0) = 0) as an event; a zero at t0 is not a crossing here.
    ref_t = ref.t_events[0][ref.t_events[0] > 1e-9]
    assert got.t_events[0].size == 2
    np.testing.assert_allclose(got.t_events[0], ref_t, rtol=0, atol=1e-10)
    # docs/reference_figures.md: the paper's x(0) crosses y = 0 near 0.80498 and 1.60997 TU.
    np.testing.assert_allclose(got.t_events[0], [0.80498, 1.60997], atol=5e-5)
    np.testing.assert_allclose(got.y_events[0][:, 1], 0.0, atol=1e-14)


def test_event_direction_and_terminal(system, x0):
    up = events.plane_crossing("y", direction=+1)
    down = events.plane_crossing("y", direction=-1, terminal=True)
    sol = cn.propagate(system, x0, (0, 5.0), events=[up, down])
    assert sol.status == 1 and sol.success
    assert sol.t_events[0].size == 1 and sol.t_events[1].size == 1
    assert sol.t_events[0][0] < sol.t_events[1][0]
    assert sol.t[-1] == sol.t_events[1][0]
    np.testing.assert_allclose(sol.y[:, -1], sol.y_events[1][0])
    assert np.all(sol.y_events[0][:, 4] > 0) and np.all(sol.y_events[1][:, 4] < 0)
    # terminal=2 stops at the second occurrence.
    two = cn.propagate(system, x0, (0, 5.0), events=events.plane_crossing("y", terminal=2))
    assert two.t_events[0].size == 2 and two.t[-1] == two.t_events[0][1]


def test_distance_and_range_extremum_events(system, x0):
    moon = 1 - system.mu
    sol = cn.propagate(
        system,
        x0,
        (0, PAPER_PERIOD),
        events=[events.range_extremum("moon", direction=+1), events.distance("moon", 0.05)],
    )
    (t_peri,), (t_below,) = sol.t_events[0], sol.t_events[1]
    # Perilune is the y = 0 crossing half a period in (symmetric orbit); the range is below
    # 0.05 DU on the way in, before perilune.
    assert t_peri == pytest.approx(0.80498, abs=1e-4)
    assert t_below < t_peri
    r = np.linalg.norm(sol.y_events[1][0][:3] - [moon, 0, 0])
    assert r == pytest.approx(0.05, abs=1e-13)
    # At the extremum dr/dt = 0: the relative position is orthogonal to the velocity.
    s = sol.y_events[0][0]
    assert abs(np.dot(s[:3] - [moon, 0, 0], s[3:])) < 1e-13


@pytest.mark.parametrize("with_stm", [False, True])
def test_rk4_has_order_four(system, x0, with_stm):
    t_end = 0.4  # away from perilune, in the asymptotic regime for these steps
    ref = cn.propagate(system, x0, (0, t_end), t_eval=[t_end], rtol=1e-13, atol=1e-14)
    errs = []
    for h in (4e-3, 2e-3, 1e-3):
        sol = cn.propagate(
            system, x0, (0, t_end), method="RK4", step=h, t_eval=[t_end], stm=with_stm
        )
        errs.append(np.abs(sol.y[:, -1] - ref.y[:, -1]).max())
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    for r in ratios:
        assert r == pytest.approx(16, rel=0.1), ratios


def test_rk4_outputs_on_t_eval(system, x0):
    t_eval = [0.0, 0.1, 0.25]
    sol = cn.propagate(system, x0, (0, 0.25), method="RK4", step=1e-3, t_eval=t_eval)
    np.testing.assert_array_equal(sol.t, t_eval)
    full = cn.propagate(system, x0, (0, 0.25), method="RK4", step=0.05)
    assert full.t.size == 6 and full.t[-1] == 0.25


def test_batch_equals_one_by_one_bit_for_bit(system, x0):
    rng = np.random.default_rng(7)
    y0s = x0 + rng.normal(scale=1e-5, size=(64, 6))
    t_end = PAPER_PERIOD
    one = np.array([cn.propagate(system, y, (0, t_end), t_eval=[t_end]).y[:, -1] for y in y0s])
    b1 = cn.propagate_batch(system, y0s, t_end, n_threads=1)
    b2 = cn.propagate_batch(system, y0s, t_end, n_threads=2)
    bg = cn.propagate_batch(system, y0s, t_end)
    np.testing.assert_array_equal(b1, one)
    np.testing.assert_array_equal(b2, one)
    np.testing.assert_array_equal(bg, one)


def test_impact_event_stops_a_collision_course(system):
    # Straight at the Moon's centre from 0.01 DU: the terminal distance event at the Moon's
    # radius (1737.4 km) stops the run at the surface, the way an analyst detects impact.
    moon = 1 - system.mu
    r_moon = 1737.4 / 384_400.0
    s = np.array([moon + 0.01, 0, 0, -1.0, 0, 0])
    sol = cn.propagate(system, s, (0, 1.0), events=events.distance("moon", r_moon, terminal=True))
    assert sol.status == 1
    assert np.linalg.norm(sol.y[:3, -1] - [moon, 0, 0]) == pytest.approx(r_moon, abs=1e-13)
