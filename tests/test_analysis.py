"""The posterior Cramér–Rao lower bound (`analysis.pcrlb`, ``src/pcrlb.rs``).

Checked against independent references: a NumPy Kalman filter and TMN's information form on a
linear-Gaussian toy, the native EKF's covariance along the same truth, the STM of
`integration.propagate` with no measurements, and a Monte Carlo of every filter.
"""

import numpy as np
import pytest
from scipy.stats import chi2

from cislunar_nav import _core, analysis, filters, model, synthesis, trade
from cislunar_nav.integration import propagate
from cislunar_nav.simulation import Scenario, simulate

SHORT = Scenario.paper(duration=0.1)


# -- the generic recursion on a linear-Gaussian toy -------------------------------------------


def _toy(rng: np.random.Generator, n: int = 4, m: int = 3, steps: int = 60, q_rank: int = 2):
    """A time-varying linear-Gaussian system with a singular Q (rank ``q_rank``)."""
    F = np.eye(n) + 0.1 * rng.standard_normal((steps - 1, n, n))
    G = rng.standard_normal((steps - 1, n, q_rank))
    Q = 0.01 * G @ G.transpose(0, 2, 1)
    H = rng.standard_normal((steps, m, n))
    A = rng.standard_normal((steps, m, m))
    R = 0.1 * (A @ A.transpose(0, 2, 1) + np.eye(m))
    P0 = np.diag(rng.uniform(0.5, 2.0, n))
    return P0, F, Q, H, R


def _kalman(P0, F, Q, H, R):
    """The Kalman filter's covariance recursion, textbook form (no shared code)."""
    out = []
    P = P0
    for k in range(len(H)):
        if k > 0:
            P = F[k - 1] @ P @ F[k - 1].T + Q[k - 1]
        S = H[k] @ P @ H[k].T + R[k]
        K = P @ H[k].T @ np.linalg.inv(S)
        P = (np.eye(len(P)) - K @ H[k]) @ P
        P = 0.5 * (P + P.T)
        out.append(P)
    return np.array(out)


@pytest.mark.parametrize("q_rank", [0, 2, 4])
def test_linear_gaussian_bound_is_the_kalman_covariance(q_rank: int) -> None:
    """The issue's check: on a linear-Gaussian toy the PCRLB equals the KF covariance to 1e-10
    (relative to its size), for zero, singular and full-rank Q."""
    P0, F, Q, H, R = _toy(np.random.default_rng(3 + q_rank), q_rank=q_rank)
    got = _core._pcrlb_linear(P0, F, Q, H, R)
    ref = _kalman(P0, F, Q, H, R)
    assert got.shape == ref.shape
    for k in range(len(H)):
        assert np.max(np.abs(got[k] - ref[k])) <= 1e-10 * np.max(np.abs(ref[k])), k


def test_linear_gaussian_bound_matches_tmn_information_form() -> None:
    """TMN's original recursion (eq. 21) in information form, with a non-singular Q:
    J_{k+1} = D22 − D21 (J_k + D11)⁻¹ D12, D11 = FᵀQ⁻¹F, D12 = −FᵀQ⁻¹, D22 = Q⁻¹ + HᵀR⁻¹H."""
    P0, F, Q, H, R = _toy(np.random.default_rng(11), q_rank=4)
    got = _core._pcrlb_linear(P0, F, Q, H, R)
    J = np.linalg.inv(P0) + H[0].T @ np.linalg.solve(R[0], H[0])
    assert np.allclose(np.linalg.inv(J), got[0], rtol=1e-10, atol=0)
    for k in range(1, len(H)):
        Qi = np.linalg.inv(Q[k - 1])
        D11 = F[k - 1].T @ Qi @ F[k - 1]
        D12 = -F[k - 1].T @ Qi
        D22 = Qi + H[k].T @ np.linalg.solve(R[k], H[k])
        J = D22 - D12.T @ np.linalg.solve(J + D11, D12)
        Pk = np.linalg.inv(J)
        assert np.max(np.abs(Pk - got[k])) <= 1e-9 * np.max(np.abs(Pk)), k


def test_linear_gaussian_bad_input_names_the_problem() -> None:
    P0, F, Q, H, R = _toy(np.random.default_rng(1))
    with pytest.raises(ValueError, match="R\\[2\\] must be positive definite"):
        Rb = R.copy()
        Rb[2] = -np.eye(3)
        _core._pcrlb_linear(P0, F, Q, H, Rb)
    with pytest.raises(ValueError, match="Q\\[0\\] must be symmetric positive semidefinite"):
        Qb = Q.copy()
        Qb[0] = -np.eye(4)
        _core._pcrlb_linear(P0, F, Qb, H, R)
    with pytest.raises(ValueError, match="need N H and R and N - 1 F and Q"):
        _core._pcrlb_linear(P0, F, Q[1:], H, R)
    with pytest.raises(ValueError, match="P0 must be"):
        _core._pcrlb_linear(-P0, F, Q, H, R)
    with pytest.raises(ValueError, match="H\\[0\\] must be"):
        _core._pcrlb_linear(P0, F, Q, H[:, :, :2], R)


# -- the navigation bound -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def truth():
    return simulate(SHORT, run=0)


@pytest.fixture(scope="module")
def bound(truth):
    return analysis.pcrlb(SHORT, truth=truth, full=True)


def test_bound_shape_and_self_consistency(bound, truth) -> None:
    n = len(truth)
    assert bound.t.shape == (n,) and bound.P.shape == (n, 6, 6)
    assert np.allclose(bound.position**2, bound.axes[:, :3] ** 2 @ np.ones(3), rtol=1e-12)
    assert np.allclose(bound.P, bound.P.transpose(0, 2, 1), rtol=0, atol=1e-30)
    assert np.all(np.linalg.eigvalsh(bound.P) > 0)
    # The truth is the CR3BP: re-flying each interval reproduces it to integrator tolerance.
    assert bound.mismatch < 1e-10
    # Information only shrinks the prior: the bound at t0 is below diag(x̃(0)²).
    assert bound.position[0] < np.linalg.norm(SHORT.x0_error[:3])
    df = bound.to_dataframe()
    assert list(df.columns[:3]) == ["t", "position", "velocity"] and len(df) == n


def test_bound_matches_the_native_ekf_covariance(truth) -> None:
    """Independent assembly of the same quantities: the EKF's P along the same truth uses its
    own STM, the series Q and H, R at its *estimate*; without the noise-level information the
    bound is that covariance evaluated at the truth. The estimate is within ~1e-5 DU of the
    truth, so the two agree to ~3e-5 (asserted: 1e-3)."""
    b = analysis.pcrlb(SHORT, truth=truth, noise_information=False, full=True)
    est = filters.ekf(truth, backend="rust")
    pos_ekf = np.sqrt(np.einsum("kii->k", est.P[:, :3, :3]))
    vel_ekf = np.sqrt(np.einsum("kii->k", est.P[:, 3:, 3:]))
    assert np.max(np.abs(b.position / pos_ekf - 1)) < 1e-3
    assert np.max(np.abs(b.velocity / vel_ekf - 1)) < 1e-3


def test_noise_level_information_lowers_the_bound(bound, truth) -> None:
    """J with the noise-level term is J without it plus a PSD matrix, so P_with ⪯ P_without."""
    off = analysis.pcrlb(SHORT, truth=truth, noise_information=False, full=True)
    d = np.linalg.eigvalsh(off.P - bound.P)
    assert np.all(d >= -1e-12 * np.abs(off.P).max())
    assert np.all(bound.position <= off.position * (1 + 1e-12))


def test_without_measurements_the_bound_is_the_propagated_prior() -> None:
    """An outage over every sample after t0 and no disturbance: P_k = Φ(t_k, t0) P_0⁺ Φᵀ, with
    Φ from `integration.propagate(stm=True)` (a separate integration of the STM)."""
    sc = Scenario.paper(duration=0.02, process_noise="none", outages=((0.5 * 0.000026, 1.0),))
    b = analysis.pcrlb(sc, full=True)
    tr = simulate(sc)
    assert not tr.visible[1:].any() and tr.visible[0].all()
    sol = propagate(
        _core.Cr3bp(sc.mu),
        np.asarray(sc.x0),
        (0.0, tr.t[-1]),
        t_eval=tr.t,
        stm=True,
        rtol=1e-12,
        atol=1e-12,
    )
    for k in (1, len(tr.t) // 2, len(tr.t) - 1):
        ref = sol.stm[k] @ b.P[0] @ sol.stm[k].T
        assert np.max(np.abs(b.P[k] - ref)) < 1e-8 * np.max(np.abs(ref)), k


def test_process_noise_distributions_set_q(truth) -> None:
    """The bound grows with the disturbance variance: none < uniform(a) = gaussian(a/√3)."""

    def at(**kw):
        sc = SHORT.replace(**kw)
        return analysis.pcrlb(sc, truth=truth, noise_information=False).position

    uni = at()
    gauss = at(process_noise="gaussian", process_level=0.01 / np.sqrt(3))
    none = at(process_noise="none")
    assert np.allclose(uni, gauss, rtol=1e-12)
    assert np.all(none[1:] < uni[1:])


def test_one_run_and_an_average_over_runs_agree(bound) -> None:
    """The runs' truths differ by ~1e-6 DU, so their Jacobians and bounds barely differ: the
    averaged bound is within 7.4e-7 (relative) of run 0's; 1e-5 leaves room for the seed
    and would still catch an average that mixed up runs or samples (their bounds differ by
    far more between samples)."""
    avg = analysis.pcrlb(SHORT, runs=3)
    assert avg.runs == (0, 1, 2)
    assert np.max(np.abs(avg.position / bound.position - 1)) < 1e-5
    assert np.max(np.abs(avg.velocity / bound.velocity - 1)) < 1e-5


def test_bad_input_is_a_value_error(truth) -> None:
    with pytest.raises(ValueError, match="noise_cutoff_hz"):
        analysis.pcrlb(SHORT.replace(noise_cutoff_hz=0.01))
    with pytest.raises(ValueError, match="P0 must be finite, symmetric and positive definite"):
        analysis.pcrlb(SHORT, truth=truth, P0=-np.eye(6))
    with pytest.raises(ValueError, match="P0 must have shape"):
        analysis.pcrlb(SHORT, truth=truth, P0=np.eye(3))
    with pytest.raises(ValueError, match="either truth or runs"):
        analysis.pcrlb(SHORT, truth=truth, runs=2)
    with pytest.raises(ValueError, match="runs must be a positive integer"):
        analysis.pcrlb(SHORT, runs=0)
    with pytest.raises(ValueError, match="bearing noise of the Earth is zero"):
        analysis.pcrlb(SHORT.replace(eta_min_arcsec=0.0, eta_max_arcsec=0.0), truth=truth)
    other = simulate(SHORT.replace(duration=0.05))
    with pytest.raises(ValueError, match="same sample times"):
        analysis.pcrlb(SHORT, truth=[truth, other])
    with pytest.raises(TypeError):
        analysis.pcrlb(SHORT, truth=[truth, "x"])
    with pytest.raises(ValueError, match="states must have shape"):
        _core._pcrlb(
            _core.Cr3bp(SHORT.mu),
            {
                "t": truth.t,
                "states": truth.states[None, :-1],
                "process": truth.process[None],
                "visible": truth.visible[None],
                "P0": np.eye(6),
            },
            {
                "noise": _core.NoiseModel("constant", [1e-4, 1e-4]),
                "mode": "additive",
                "process_sigma": 0.0,
                "noise_information": True,
                "student_t_dof": None,
                "rtol": 1e-12,
                "atol": 1e-12,
            },
        )


# -- Monte Carlo against the bound --------------------------------------------------------------

N_RUNS = 30
# One-sided level per comparison; 3 filters × 2 quantities × 5 times = 30 comparisons, so the
# family-wise false-alarm probability is at most 30 × 1e-3 = 3 % (Bonferroni).
ALPHA = 1e-3


def _assert_not_below(b, errors, names):
    """The chi-square check of the two Monte Carlo tests (their docstrings)."""
    pos, vel = analysis.monte_carlo_rms(errors)
    n_runs = np.shape(errors)[0]
    factor = chi2.ppf(ALPHA, n_runs) / n_runs
    n = b.t.size
    times = np.linspace(n // 10, n - 1, 5).astype(int)
    for f, name in enumerate(names):
        for rms, bnd, what in ((pos, b.position, "position"), (vel, b.velocity, "velocity")):
            ratio = rms[f, times] ** 2 / bnd[times] ** 2
            assert np.all(ratio >= factor), (name, what, ratio, factor)
    # The bound is not vacuous: the EKF, near-efficient here, sits within a factor 2 of it
    # (RMS); a bound several times too small would fail here.
    ekf = pos[0, times] / b.position[times]
    assert np.all(ekf < 2.0), ekf
    return pos, vel


@pytest.fixture(scope="module")
def design():
    return synthesis.synthesize(model.LpvModel.paper(), SHORT.box, max_speed=SHORT.max_speed)


def test_no_filter_beats_the_bound_beyond_the_run_count(design) -> None:
    """The issue's check, on the paper's scenario shortened to 0.1 TU (3 750 samples), 30 runs
    of `trade.monte_carlo`, EKF, UKF and the paper-weighted H∞ observer.

    Confidence bound: at a sample, if a filter's mean squared error norm equalled the bound
    b = tr(P_pos) (or tr(P_vel)) and its errors were Gaussian, the Monte Carlo estimate
    m̂ = (1/n) Σ_runs ‖e‖² would satisfy n m̂ / b ~ Σ_i λ_i χ²_n,i with weights λ_i ≥ 0 summing
    to one (the eigenvalues of the error covariance over its trace). The lower tail of such a
    weighted sum is no heavier than that of χ²_n (Székely & Bakirov 2003, for tail probabilities
    this small), so m̂ < b χ²_n⁻¹(α)/n happens with probability ≤ α. The test asserts
    m̂ ≥ b χ²_n⁻¹(α)/n (for n = 30, α = 1e-3: m̂ ≥ 0.39 b, RMS ≥ 0.62 × bound) at five times
    spread over the run, for every filter and for position and velocity: beating the bound by
    more than that is not explained by the run count.

    The EKF models the uniform disturbance as Gaussian and the bound is its Gaussian-equivalent
    (same covariance); the bound includes the noise-level information (the lower bound). The
    scenario's initial error x̃(0) is fixed, not drawn from N(0, P0), so this Monte Carlo is
    conditional on x̃(0) while the bound averages over the prior (which dominates the bound for
    the first ~0.8 TU), so this is a rough check; the next test draws x̃(0) and is the exact
    setting of the bound.
    """
    names = ["ekf", "ukf", "hinf:paper"]
    df, errors = trade.monte_carlo(
        SHORT, names, N_RUNS, designs={"paper": design}, keep_errors=True
    )
    assert not df["diverged"].any()
    b = analysis.pcrlb(SHORT, runs=3)
    _assert_not_below(b, errors, names)
    fig = analysis.plot_pcrlb(b, errors, names, every=50)
    assert len(fig.axes) == 2


def test_no_filter_beats_the_bound_with_drawn_initial_errors(design, bound) -> None:
    """The same check where the Monte Carlo matches the bound's assumptions exactly: each run's
    initial estimate is drawn, x̂(0) = x(0) − x̃(0) with x̃(0) ~ N(0, P0) (P0 =
    `filters.default_P0`), and each filter starts from it. Same chi-square criterion and
    Bonferroni budget as above (60 more comparisons, NumPy draws then the study's own:
    family-wise ≤ 9 % over both tests)."""
    rng = np.random.default_rng(2026)
    L = np.linalg.cholesky(filters.default_P0(SHORT))
    obs = filters.HinfObserver(design)
    errors = []
    for r in range(N_RUNS):
        tr = simulate(SHORT, run=r)
        x0 = tr.states[0] - L @ rng.standard_normal(6)
        ests = [
            filters.ekf(tr, x0=x0, backend="rust"),
            filters.ukf(tr, x0=x0, backend="rust"),
            obs.run(tr, x0=x0),
        ]
        errors.append([tr.states - e.x for e in ests])
    _assert_not_below(bound, np.array(errors), ["ekf", "ukf", "hinf:paper"])
    # The study's own drawn initial errors (a Rust generator stream per run, not NumPy's).
    names = ["ekf", "ukf", "hinf:paper"]
    _, drawn = trade.monte_carlo(
        SHORT, names, N_RUNS, designs={"paper": design}, keep_errors=True, initial_error="drawn"
    )
    _assert_not_below(bound, drawn, names)


def test_student_t_bearing_information_is_the_t_location_information():
    """The bound's Student-t factor c_t = (ν + d)ν/((ν + d + 2)(ν − 2)) against a Monte Carlo
    of the score of the truth's own noise (W · √((ν − 2)/V) · g, V ~ χ²_ν, one V for the three
    axes): E[s sᵀ] with s = (ν + d)/(ν + δ²) Σ⁻¹ e the score of the location of a t_ν with
    scatter Σ = W²(ν − 2)/ν I. 400 000 draws: the relative standard error of the diagonal
    mean is about 0.3 %, so 2 % is a 6σ band. Then the bound with ``heavy_tails`` equals the
    Gaussian bound of bearings with W/√c_t (the same information) to rounding."""
    from cislunar_nav.analysis import pcrlb

    nu, d, w = 3.0, 3, 1.0
    rng = np.random.default_rng(11)
    n = 400_000
    g = rng.standard_normal((n, d))
    v = rng.chisquare(nu, size=n)
    e = w * np.sqrt((nu - 2) / v)[:, None] * g
    sigma2 = w**2 * (nu - 2) / nu
    delta2 = (e**2).sum(axis=1) / sigma2
    s = ((nu + d) / (nu + delta2))[:, None] * e / sigma2
    info = s.T @ s / n
    c_t = (nu + d) * nu / ((nu + d + 2) * (nu - 2))
    assert c_t == 2.25
    assert np.allclose(np.diag(info), c_t / w**2, rtol=0.02), np.diag(info)
    assert np.abs(info - np.diag(np.diag(info))).max() < 0.02 * c_t
    sc = Scenario.stress("student_t", duration=0.05)
    t = pcrlb(sc, heavy_tails=True, noise_information=False)
    k = np.sqrt(c_t)
    gauss = sc.replace(
        student_t_dof=None,
        eta_min_arcsec=sc.eta_min_arcsec / k,
        eta_max_arcsec=sc.eta_max_arcsec / k,
    )
    ref = pcrlb(gauss, noise_information=False)
    np.testing.assert_allclose(t.position, ref.position, rtol=1e-10)
    np.testing.assert_allclose(t.velocity, ref.velocity, rtol=1e-10)
    assert t.student_t_dof == 3.0
    # The Gaussian-equivalent bound (the default) is above it.
    plain = pcrlb(sc, noise_information=False)
    assert plain.student_t_dof is None and (plain.position[-1] > 1.1 * t.position[-1])
