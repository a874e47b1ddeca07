"""The native EKF and UKF (``src/filters.rs``, ``backend="rust"``) against the filterpy
references (``backend="filterpy"``) on the same truth.

Both sides use the same model (one `_setup`: x0, P0, Q, R), the same DOP853 integrator with
the same tolerances, the same sigma points and weights, the same update forms and the same
order of operations per sample, so they should agree to rounding. Sources of difference:
floating-point order (nalgebra's fixed-size products against BLAS, LU inverses of S, the
order of the unscented sums), the native EKF's update with a diagonal R made as six scalar
updates in sequence (filterpy's is the batch Joseph form: the same posterior in exact
arithmetic) and, through those, the integrator's accepted-step decisions.
The UKF's sums over sigma points x ± √6 σ with σ ~ 1e-5 DU cancel about five digits of |x|,
so its differences sit near 1e-14 relative, the EKF's near 1e-18 (measured with the
sequential update: 2e-19 of the state scale, P 1e-14 of √(P_ii P_jj) and the NIS 5e-16
relative on `paper_truth`; 1e-17, 6e-15 and 9e-16 with the constant Q and R below; the batch
update gave 2e-19, 8e-15 and 8e-16, and 3e-17, 4e-15 and 1e-15). The bounds below (1e-9 of
the state scale, 1e-9 of √(P_ii P_jj) for P) leave orders of magnitude for that and would
still catch any change of model: a different Q, R, weight or update form moves the estimate
(a 1e-6 relative change of R alone moves it by 3.5e-9 of the state scale).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cislunar_nav.filters import ekf, ukf
from cislunar_nav.simulation import Scenario, simulate

TOL = 1e-9


@pytest.fixture(scope="module")
def paper_truth():
    return simulate(Scenario.paper(duration=0.02))


@pytest.fixture(scope="module")
def outage_truth():
    """An outage (both bodies hidden), then the Moon hidden, then the Earth NaN'd."""
    truth = simulate(Scenario.paper(duration=0.01, outages=((0.004, 0.006),)))
    t = truth.t
    meas = truth.measurements.copy()
    vis = truth.visible.copy()
    moon = (t > 0.0065) & (t < 0.008)
    vis[moon, 1] = False
    earth = t >= 0.008
    meas[earth, :3] = np.nan  # visible flag left on: the NaN alone must drop the channel
    out = dataclasses.replace(truth, measurements=meas, visible=vis)
    both = ~vis.any(axis=1)
    assert both.any() and moon.any() and earth.any()
    return out


def _assert_agree(a, b, p_tol: float = TOL) -> None:
    scale = np.abs(a.x).max()
    assert np.abs(a.x - b.x).max() <= TOL * scale
    d = np.sqrt(np.einsum("kii->ki", a.P))
    norm = d[:, :, None] * d[:, None, :]
    assert np.max(np.abs(a.P - b.P) / norm) <= p_tol
    np.testing.assert_array_equal(a.info["used"], b.info["used"])
    na, nb = a.info["nis"], b.info["nis"]
    np.testing.assert_array_equal(np.isnan(na), np.isnan(nb))
    ok = ~np.isnan(na)
    np.testing.assert_allclose(nb[ok], na[ok], rtol=1e-8, atol=0.0)


@pytest.mark.parametrize("f", [ekf, ukf])
@pytest.mark.parametrize("which", ["paper_truth", "outage_truth"])
def test_native_matches_filterpy(f, which, request):
    truth = request.getfixturevalue(which)
    a = f(truth)
    b = f(truth, backend="rust")
    assert a.info["backend"] == "filterpy" and b.info["backend"] == "rust"
    _assert_agree(a, b)
    if which == "outage_truth":
        used = b.info["used"]
        assert (~used.any(axis=1)).any()  # skipped updates
        assert (used[:, 0] & ~used[:, 1]).any() and (~used[:, 0] & used[:, 1]).any()
        assert np.isnan(b.info["nis"][~used.any(axis=1)]).all()


@pytest.mark.parametrize("stm", ["magnus", "variational"])
def test_ekf_stm_methods(stm, paper_truth, outage_truth):
    """Both backends with either F agree to rounding, and the Magnus F against the
    variational-equation reference (filterpy, ``stm="variational"``) stays inside the same
    bound: Φ by Magnus is within ~1e-12 of the variational equations at 10-s intervals
    (``src/dynamics.rs``), far below what the bound resolves."""
    for truth in (paper_truth, outage_truth):
        a = ekf(truth, stm=stm)
        b = ekf(truth, backend="rust", stm=stm)
        _assert_agree(a, b)
        ref = ekf(truth, stm="variational")
        _assert_agree(ref, b)


def test_ekf_rejects_unknown_stm(paper_truth):
    for backend in ("filterpy", "rust"):
        with pytest.raises(ValueError, match="stm must be 'magnus' or 'variational'"):
            ekf(paper_truth, backend=backend, stm="euler")


def test_native_with_constant_Q_R_and_other_sigma_parameters(paper_truth):
    """The explicit-matrix paths and non-default Merwe parameters (negative W0) agree too."""
    truth = dataclasses.replace(
        paper_truth,
        t=paper_truth.t[:200],
        measurements=paper_truth.measurements[:200],
        visible=paper_truth.visible[:200],
        states=paper_truth.states[:200],
    )
    Q = np.diag([1e-16, 1e-16, 1e-16, 1e-12, 1e-12, 1e-12])
    R = np.diag([1e-10] * 3 + [4e-10] * 3)
    _assert_agree(ekf(truth, Q=Q, R=R), ekf(truth, Q=Q, R=R, backend="rust"))
    # A correlated R (correlation 0.3 between every pair of channels) takes the native EKF's
    # batch update instead of the sequential scalar one.
    d = np.sqrt(np.diag(R))
    R_full = np.outer(d, d) * (0.7 * np.eye(6) + 0.3)
    _assert_agree(ekf(truth, Q=Q, R=R_full), ekf(truth, Q=Q, R=R_full, backend="rust"))
    # With this R the UKF's P − K S Kᵀ (no Joseph form) shrinks P by ~1e2 per axis and
    # cancels as many digits each update: P then agrees to ~5e-9 of its own scale (the state
    # still to ~1e-11), so P is held to 1e-7 here.
    kw = {"alpha": 0.5, "beta": 2.0, "kappa": 1.0}
    _assert_agree(ukf(truth, R=R, **kw), ukf(truth, R=R, backend="rust", **kw), p_tol=1e-7)


def test_native_differs_when_the_model_does(paper_truth):
    """The agreement bound is not vacuous: a 1e-6 relative change of R moves the estimate past
    it (by 3.5e-9 of the state scale)."""
    R = np.diag([1e-10] * 3 + [4e-10] * 3)
    a = ekf(paper_truth, R=R)
    b = ekf(paper_truth, R=(1 + 1e-6) * R, backend="rust")
    assert np.abs(a.x - b.x).max() > TOL * np.abs(a.x).max()


def test_bad_backend_and_input_are_errors(paper_truth):
    with pytest.raises(ValueError, match="backend"):
        ekf(paper_truth, backend="numpy")
    with pytest.raises(ValueError, match="backend"):
        ukf(paper_truth, backend="c")
    with pytest.raises(ValueError, match="positive definite"):
        ukf(paper_truth, P0=-np.eye(6), backend="rust")


def test_ekf_prediction_against_propagate():
    """The shared prediction (`_core._ekf_predict`, used by both backends) against the
    public integrator: ``"variational"`` is `integration.propagate(stm=True)` bit for bit;
    ``"magnus"`` has the same state (one DOP853 step of the state alone takes the same step)
    and Φ within 1.5e-12 relative (the Rust test's bound at 10 s); over a whole revolution the
    Magnus expansion declines and the result is the variational one exactly."""
    from cislunar_nav import _core
    from cislunar_nav._core import Cr3bp
    from cislunar_nav.integration import propagate

    sc = Scenario.paper()
    system = Cr3bp(sc.mu)
    truth = simulate(Scenario.paper(duration=0.9))
    for k in (0, 15000, 30000, len(truth) - 1):  # apolune side ... perilune (t ≈ 0.8)
        x = truth.states[k]
        for dt in (sc.dt, 1.60995):
            r = propagate(system, x, (0.0, dt), t_eval=[dt], stm=True, rtol=1e-12, atol=1e-12)
            xv, Fv = _core._ekf_predict(system, x, dt, stm="variational", rtol=1e-12, atol=1e-12)
            np.testing.assert_array_equal(xv, r.y[:, -1])
            np.testing.assert_array_equal(Fv, r.stm[-1])
            xm, Fm = _core._ekf_predict(system, x, dt, stm="magnus", rtol=1e-12, atol=1e-12)
            if dt == sc.dt:
                np.testing.assert_allclose(xm, xv, rtol=0, atol=1e-15)
                assert np.linalg.norm(Fm - Fv) / np.linalg.norm(Fv) < 1.5e-12
            else:
                np.testing.assert_array_equal(Fm, Fv)
