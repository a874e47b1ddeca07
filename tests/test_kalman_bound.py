"""The certified bound on the Kalman filter's covariance (`kalman_bound`): the LMI layer
(the core's, in Rust) against scipy's Riccati solution and against cvxpy with Clarabel and
with SCS, the bound against the Riccati flow
integrated by scipy and against the native EKF's own covariance, and the input errors."""

import dataclasses

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from cislunar_nav import kalman_bound as kb
from cislunar_nav._core import Cr3bp, InputError
from cislunar_nav.filters import kalman
from cislunar_nav.filters.filter_model import default_P0
from cislunar_nav.simulation import Scenario, simulate

SC = Scenario.paper(duration=0.5)


@pytest.fixture(scope="module")
def bound():
    return kb.certify_kalman(SC, 8)


@pytest.fixture(scope="module")
def chained():
    """The same bound solved in two pieces cut at 0.25 TU (`certify_kalman`'s ``cuts``)."""
    return kb.certify_kalman(SC, 8, cuts=[0.25])


@pytest.fixture(scope="module")
def reference():
    return simulate(SC.replace(process_noise="none"))


def test_time_invariant_optimum_is_the_riccati_solution():
    """With one (A, M) everywhere and P(0) = P∞, the stabilizing solution of the algebraic
    Riccati equation A P + P Aᵀ − P M P + Q_c = 0 (scipy), the Kalman–Bucy covariance stays at
    P∞, so the least bound is P̄ ≡ P∞: the optimum is tr P∞_pos (to the solver's 1e-6)."""
    sys_ = Cr3bp(SC.mu)
    x = np.asarray(SC.x0, dtype=float)
    A = np.asarray(sys_.jacobian(x))
    M = kb._information_rate(sys_, SC, x, SC.dt)
    q_c = SC.process_sigma**2 * SC.dt * np.diag([0, 0, 0, 1, 1, 1.0])
    # M = Hᵀ H with H its symmetric square root (rank 3 + rounding: clip the null space).
    w, v = np.linalg.eigh(M)
    H = (v * np.sqrt(np.clip(w, 0, None))) @ v.T
    p_inf = scipy.linalg.solve_continuous_are(A.T, H, q_c + 1e-30 * np.eye(6), np.eye(6))
    res = A @ p_inf + p_inf @ A.T - p_inf @ M @ p_inf + q_c
    assert np.abs(res).max() < 1e-9 * np.abs(A @ p_inf).max()
    nodes = np.array([0.0, 0.05, 0.1])
    pts = [(j, u, A, M) for j in (0, 1) for u in (0.0, 1.0)]
    b = kb.solve_bound(nodes, pts, SC.process_sigma, SC.dt, p_inf)
    exact = np.trace(p_inf[:3, :3])
    assert b.bound == pytest.approx(exact, rel=1e-5)
    # Not vacuous: a looser start (2 P∞) raises the optimum above tr P∞_pos.
    loose = kb.solve_bound(nodes, pts, SC.process_sigma, SC.dt, 2 * p_inf)
    assert loose.bound > 1.01 * exact


def test_the_core_cvxpy_clarabel_and_scs_agree(reference):
    """The same scaled LMIs (0.1 TU, 2 segments) solved by the core (Clarabel in Rust), by
    cvxpy with Clarabel and by cvxpy with SCS (first order, a different method): the optima
    agree to 1e-3 relative, the issue's cross-check tolerance. All three end "solved" here;
    over longer horizons Clarabel ends "almost solved" and the optima drift apart (1.4e-2
    over 1 TU, docs/estimation.md)."""
    nodes = np.array([0.0, 0.05, 0.1])
    pts = kb.lmi_points(SC, reference, nodes, 3, 0.0)
    args = (nodes, pts, SC.process_sigma, SC.dt, default_P0(SC))
    core = kb.solve_bound(*args)
    assert core.status == "Solved"
    for solver in ("CLARABEL", "SCS"):
        other = kb.solve_bound(*args, solver=solver)
        assert other.status == "optimal"
        assert core.bound == pytest.approx(other.bound, rel=1e-3), solver


def test_a_chained_bound_from_cvxpy_equals_the_cores(chained):
    """The two-piece bound of 0.5 TU (its second piece from a fixed start, the other branch
    of the core's start) posed in cvxpy and solved by Clarabel: the same bound to 1e-3 (measured
    4e-7, though both end "almost solved") and Y at the cut, which carries the first piece
    into the second, to 1e-3 of its size."""
    other = kb.certify_kalman(SC, 8, cuts=[0.25], solver="CLARABEL")
    assert chained.bound == pytest.approx(other.bound, rel=1e-3)
    np.testing.assert_array_equal(chained.nodes, other.nodes)
    cut = int(np.argmin(np.abs(chained.nodes - 0.25)))
    # Y in the state scaling of the start, where its entries are of order one.
    s = np.outer(chained.scale, chained.scale)
    y_a, y_b = chained.Y[cut] * s, other.Y[cut] * s
    assert np.abs(y_a - y_b).max() <= 1e-3 * np.abs(y_b).max()


def test_an_unknown_solver_is_named():
    with pytest.raises(InputError, match="solver .*'MOSEK'"):
        kb.solve_bound(np.array([0.0, 0.1]), [], SC.process_sigma, SC.dt, np.eye(6), "MOSEK")
    # Before the reference run and its EKF, not after them.
    with pytest.raises(InputError, match="solver .*None"):
        kb.certify_kalman(SC, 2, solver=None)


def test_verify_passes_on_the_synthesis_and_a_finer_grid(bound, reference):
    """The solved Y meets (1) at every synthesis point (every segment's rate ≤ 0), so the
    certified P̄ is Y⁻¹ itself (κ = 1 exactly) and verify passes on a finer grid too."""
    fine = kb.lmi_points(SC, reference, bound.nodes, 37, 0.0, ends_only=False)
    table = bound.verify(fine)
    assert table["ok"].all(), table
    assert 1.0 < bound.bound_km < 50.0
    assert bound.rates.max() < 0
    t = np.linspace(0, bound.horizon, 50)
    np.testing.assert_array_equal(bound.kappa_at(t), 1.0)
    np.testing.assert_array_equal(bound.P_at(t), np.linalg.inv(bound.Y_at(t)))


@pytest.fixture(scope="module")
def riccati_flow(bound, reference):
    return _riccati_flow(bound, reference, SC)


def _riccati_flow(bound, reference, scenario):
    """Ṗ = A P + P Aᵀ − P M P + Q_c integrated by scipy (LSODA, rtol 1e-8) along the
    reference from P0 over the horizon, (A, M) held from each reference sample back to the
    previous one, M of `scenario`'s noise and Δt; output at 200 of the reference's sample
    times."""
    sys_ = Cr3bp(SC.mu)
    t_ref = reference.t

    def state(t):
        return reference.states[min(int(np.searchsorted(t_ref, t)), t_ref.size - 1)]

    def rhs(t, p):
        P = p.reshape(6, 6)
        x = state(t)
        A = np.asarray(sys_.jacobian(x))
        M = kb._information_rate(sys_, scenario, x, scenario.dt)
        return (A @ P + P @ A.T - P @ M @ P + bound.q_c).ravel()

    idx = np.linspace(0, t_ref.size - 1, 200).astype(int)
    t_out = t_ref[idx]
    sol = scipy.integrate.solve_ivp(
        rhs,
        (t_out[0], t_out[-1]),
        default_P0(SC).ravel(),
        t_eval=t_out,
        rtol=1e-8,
        atol=1e-20,
        method="LSODA",
    )
    assert sol.success
    return idx, t_out, sol.y.T.reshape(-1, 6, 6)


def test_the_riccati_flow_stays_under_the_bound(bound, riccati_flow):
    """P(t) ≼ P̄(t) at every output time of the Riccati flow (the comparison theorem the
    certificate rests on; 1e-5 above 1 is the integration's error, far below what a wrong
    bound would show)."""
    _, t_out, P = riccati_flow
    worst = bound.check_run(t_out, P)
    assert worst <= 1.0 + 1e-5, worst
    # Not vacuous: the flow comes close to the bound somewhere (within a factor of 10).
    assert worst > 0.1


@pytest.mark.parametrize("seed", [0, 1])
def test_the_ekf_covariance_stays_under_the_bound(bound, seed):
    """The native EKF on runs with process noise (their orbit drifts from the reference's):
    its covariance lies under P̄ at every sample, and its RMS under `bound_km`."""
    truth = simulate(SC.replace(seed=seed))
    est = kalman.ekf(truth, backend="rust")
    assert bound.check_run(truth.t, est.P) <= 1.0
    e = est.x[:, :3] - truth.states[:, :3]
    rms_km = np.sqrt((e**2).sum(axis=1).mean()) * kb.DU_KM
    assert rms_km < bound.bound_km


def test_verify_with_runs_is_the_ekf_against_the_bound(bound, reference):
    """`verify(fine, scenario, runs)` adds the EKF on simulated runs (`against_runs`): per run
    the same figures as an EKF run by hand (seed 0's run 1 below), the largest check_run ≤ 1
    and the pooled RMS under the bound."""
    fine = kb.lmi_points(SC, reference, bound.nodes, 5, 0.0, ends_only=False)
    table = bound.verify(fine, scenario=SC, runs=3).set_index("check")
    assert table["ok"].all(), table
    runs = bound.against_runs(SC, 3)
    truth = simulate(SC, run=1)
    est = kalman.ekf(truth, backend="rust")
    assert runs["check_run"][1] == bound.check_run(truth.t, est.P)
    e = (est.x[:, :3] - truth.states[:, :3]) * kb.DU_KM
    assert runs["rms_km"][1] == np.sqrt((e**2).sum(axis=1).mean())
    assert table.loc["simulated EKF: max check_run (3 runs)", "value"] == runs["check_run"].max()
    pooled = np.sqrt(np.mean(runs["rms_km"] ** 2)) / bound.bound_km
    assert table.loc["simulated EKF: pooled RMS / bound (3 runs)", "value"] == pooled < 1
    # The tube share: (1) at the run's own estimate, every 25th sample.
    system = Cr3bp(SC.mu)
    k = np.arange(0, truth.t.size, 25)
    along = [bound.lmi_along(system, SC, truth.t[i : i + 1], est.x[i : i + 1]) for i in k]
    # The bound's κ is 1 (every rate ≤ 0), so outside means (1) positive there.
    assert bound.rates.max() < 0
    assert runs["outside_tube"][1] == np.mean(np.asarray(along) > 0)


def test_a_chained_bound_is_continuous_verified_and_near_the_joint_one(bound, chained, reference):
    """The second piece starts from the first's last Y (a constant of its LMIs), so the
    stitched Y is one piecewise-linear function on the joint problem's nodes; its LMIs hold
    strictly on both grids; and since the chain fixes the first piece before solving the
    second, it is (up to the margins' scaling) a restriction of the joint problem: its bound
    is not below the joint optimum beyond the solvers' tolerance, and costs little above it."""
    assert chained.status.count(",") == 1  # two solves
    np.testing.assert_array_equal(chained.nodes, bound.nodes)
    fine = kb.lmi_points(SC, reference, chained.nodes, 37, 0.0, ends_only=False)
    table = chained.verify(fine)
    assert table["ok"].all(), table
    assert chained.rates.max() < 0  # Y meets (1) at every synthesis point: κ = 1
    assert chained.bound >= bound.bound * (1 - 1e-3)
    assert chained.bound <= 1.25 * bound.bound
    truth = simulate(SC)
    assert chained.check_run(truth.t, kalman.ekf(truth, backend="rust").P) <= 1.0


def test_the_inflation_carries_the_certificate_outside_the_tube(bound, reference, riccati_flow):
    """`inflation_along` (the comparison with Ỹ = c Y, κ = 1/c). Along the reference, inside
    the tube, κ = 1 at every sample. Outside it: bearings sampled every 15 s instead of 10 s
    give two thirds of the information rate M the bound was certified for, so the Riccati
    flow integrated by scipy with that M leaves P̄ (check_run 1.29, well above the 1e-5 of
    the integration's error) and κ = 1 fails; it stays under κ P̄ at every output time, κ
    computed along the same geometry with that M (κ grown at half the rate gives 1.04 and
    fails, at a tenth 1.18). P̄ / 4 (Y × 4) does not
    dominate P0: κ starts at P0's excess, and the flow stays under κ P̄ / 4.
    `riccati_rate_along` has the sign of `lmi_along` (a Schur complement of the same
    matrix)."""
    sys_ = Cr3bp(SC.mu)
    kappa = bound.inflation_along(sys_, SC, reference.t, reference.states)
    assert np.all(kappa == 1.0)
    sparse = SC.replace(dt_seconds=1.5 * SC.dt_seconds)
    idx, t_out, P = _riccati_flow(bound, reference, sparse)
    kappa = bound.inflation_along(sys_, sparse, reference.t, reference.states)
    assert bound.check_run(t_out, P) > 1.2
    assert bound.check_run(t_out, P, inflation=kappa[idx]) <= 1.0 + 1e-5
    idx, t_out, P = riccati_flow
    tight = dataclasses.replace(bound, Y=4.0 * bound.Y)
    kappa = tight.inflation_along(sys_, SC, reference.t, reference.states)
    assert tight.check_run(t_out, P, inflation=np.ones(t_out.size)) > 3.9
    assert tight.check_run(t_out, P, inflation=kappa[idx]) <= 1.0 + 1e-5
    start = tight.check_run(t_out[:1], P[:1], inflation=np.ones(1))
    np.testing.assert_allclose(kappa[0], start, rtol=1e-12)
    k = np.arange(0, reference.t.size, 97)
    for b in (bound, tight):
        lam = b.riccati_rate_along(sys_, SC, reference.t[k], reference.states[k])
        along = [
            b.lmi_along(sys_, SC, reference.t[i : i + 1], reference.states[i : i + 1]) for i in k
        ]
        np.testing.assert_array_equal(lam > 0, np.asarray(along) > 0)


def test_the_tubes_kappa_carries_a_y_that_falls_short(bound, reference, riccati_flow):
    """`kappa_at`: Y doubled from the middle node on (Y⁻¹ halved there, reached by a ramp over
    the segment before) still dominates P0 (κ(0) = 1) but fails (1) on the later segments.
    The Riccati flow leaves Y⁻¹ (check_run with κ = 1: above 1.5) and stays under κ Y⁻¹ with
    κ from the synthesis points' rates alone; `verify`'s κ row flags it (κ > 1.05)."""
    idx, t_out, P = riccati_flow
    y = bound.Y.copy()
    half = bound.nodes.size // 2
    y[half:] *= 2.0
    broken = dataclasses.replace(bound, Y=y)
    assert broken.kappa_at(t_out[:1])[0] == 1.0
    assert broken.rates[: half - 1].max() < 0 < broken.rates[half - 1 :].max()
    assert broken.check_run(t_out, P, inflation=np.ones(t_out.size)) > 1.5
    assert broken.check_run(t_out, P) <= 1.0 + 1e-5
    fine = kb.lmi_points(SC, reference, bound.nodes, 5, 0.0, ends_only=False)
    table = broken.verify(fine).set_index("check")
    assert not table["ok"].iloc[0] and table["value"].iloc[0] > 1.05


def test_the_rates_are_the_generalized_eigenvalues_and_have_the_lmis_sign(bound):
    """`_rates` at the synthesis points is the largest eigenvalue of the pencil
    (Ẏ + Y A + Aᵀ Y − M + Y Q_c Y, Y) by scipy, has the sign of `lmi_max_eig` (the block LMI,
    of which it is the Schur complement), and `segment_rates` is its maximum per segment;
    checked for the solved Y and for Y × 4 (positive rates)."""
    for b in (bound, dataclasses.replace(bound, Y=4.0 * bound.Y)):
        pts = b.points[::7]
        seg = np.array([p[0] for p in pts])
        u = np.array([p[1] for p in pts])
        got = b._rates(seg, u, np.array([p[2] for p in pts]), np.array([p[3] for p in pts]))
        for (j, uu, A, M), lam in zip(pts, got, strict=True):
            h = b.nodes[j + 1] - b.nodes[j]
            Y = (1 - uu) * b.Y[j] + uu * b.Y[j + 1]
            R = (b.Y[j + 1] - b.Y[j]) / h + Y @ A + A.T @ Y - M + Y @ b.q_c @ Y
            ref = scipy.linalg.eigh(0.5 * (R + R.T), 0.5 * (Y + Y.T), eigvals_only=True).max()
            assert lam == pytest.approx(ref, rel=1e-8, abs=1e-10)
            assert (lam > 0) == (b.lmi_max_eig([(j, uu, A, M)]) > 0)
        plain = np.full(b.nodes.size - 1, -np.inf)
        every = b._rates(
            np.array([p[0] for p in b.points]),
            np.array([p[1] for p in b.points]),
            np.array([p[2] for p in b.points]),
            np.array([p[3] for p in b.points]),
        )
        for (j, *_), lam in zip(b.points, every, strict=True):
            plain[j] = max(plain[j], lam)
        np.testing.assert_array_equal(b.rates, plain)


def test_the_lmi_along_a_run_flags_a_bound_that_is_too_tight(bound, reference):
    """`lmi_along` evaluates (1) at a run's own geometry: ≤ 0 along the reference (inside the
    hull the synthesis covered), and positive for P̄ / 10 (Y × 10), which no longer dominates
    the Riccati flow (−P̄ M P̄ / 10 cannot absorb Q_c near the start)."""
    sys_ = Cr3bp(SC.mu)
    k = np.arange(0, reference.t.size, 97)
    assert bound.lmi_along(sys_, SC, reference.t[k], reference.states[k]) < 0.0
    tight = dataclasses.replace(bound, Y=10.0 * bound.Y)
    assert tight.lmi_along(sys_, SC, reference.t[k], reference.states[k]) > 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"points": 1}, "points"),
        ({"phase_margin_s": -1.0}, "phase_margin_s"),
        ({"phase_margin_s": float("nan")}, "phase_margin_s"),
        ({"horizon": 0.0}, "horizon"),
        ({"horizon": 1.0}, "horizon"),
        ({"sigma0": -np.eye(6)}, "sigma0"),
        ({"sigma0": np.ones((5, 5))}, "sigma0"),
        ({"max_segment": 0.0}, "max_segment"),
        ({"cuts": "perilune"}, "cuts"),
        ({"cuts": [0.6]}, "cuts"),
    ],
)
def test_bad_inputs_are_named(kwargs, field):
    with pytest.raises(InputError, match=field):
        kb.certify_kalman(SC, 2, **kwargs)


def test_times_outside_the_horizon_are_refused(bound):
    with pytest.raises(InputError, match="horizon"):
        bound.P_at(np.array([bound.horizon + 0.1]))


def test_a_scenario_that_loses_sight_of_a_body_is_refused():
    """M assumes both bodies seen at every sample; dropped samples would make it too large."""
    with pytest.raises(InputError, match="sight"):
        kb.certify_kalman(SC.replace(dropout_probability=0.2), 2)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("u", [2.0, 0.0], "u must lie"),
        ("segment", [5, 0], "segment must be below"),
        ("nodes", [0.0, 0.0, 0.1], "increase strictly"),
        ("margin", float("nan"), "margin"),
        ("g", np.zeros((3, 6)), "G must have shape"),
    ],
)
def test_the_cores_lmis_name_bad_data(field, value, match):
    """The core checks what it is handed (it never panics on user data): each bad field of
    the scaled problem is an InputError naming it."""
    from cislunar_nav import _core

    A = np.zeros((6, 6))
    pts = [(0, 0.0, A, np.eye(6)), (1, 1.0, A, np.eye(6))]
    lmis = kb._scaled_lmis(
        np.array([0.0, 0.05, 0.1]), pts, 1e-3, 1e-3, np.ones(6), np.eye(6), None, None
    )
    lmis[field] = value
    with pytest.raises(InputError, match=match):
        _core._kalman_bound_lmis(lmis)
