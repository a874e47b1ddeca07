"""The gain scheduled on the lines of sight (`cislunar_nav.scheduled`): its θ and θ̇, its LMIs
(NumPy re-check and cvxpy + Clarabel) with one P and with P(θ) on the orbit's rate box, the
noise model's bound along the orbit, the Rust observer's per-sample L(θ), and the loop on the
paper scenario within its bound with θ from the measurements and from the truth."""

import numpy as np
import pytest

from cislunar_nav import InputError, filters, scheduled
from cislunar_nav.guaranteed_cost import DU_KM
from cislunar_nav.simulation import Scenario, simulate
from cislunar_nav.synthesis_crosscheck import cvxpy_scheduled

SC = Scenario.paper(duration=3.0)


@pytest.fixture(scope="module")
def design():
    # Two parameters and a coarser range polytope (4 × 6 vertices) keep the solve under a
    # minute; the design of `reproduce` uses the default polytope.
    return scheduled.synthesize_scheduled(SC, m=2, segments=(2, 4))


@pytest.fixture(scope="module")
def pdlf():
    # P(θ) on a reduced problem (one parameter, the 8-corner range box: 2 θ corners × 2 rate
    # corners × 8 vertices, seconds) so the test stays short; `reproduce` and the docs' table
    # use m = 2 and 24 vertices (minutes).
    return scheduled.synthesize_scheduled(SC, m=1, polytope="box", parameter_dependent=True)


@pytest.fixture(scope="module")
def constant_small():
    # The same reduced problem with one P.
    return scheduled.synthesize_scheduled(SC, m=1, polytope="box")


@pytest.fixture(scope="module")
def orbit():
    states = simulate(SC).states[::100]
    los, rho = scheduled.line_of_sight(states, SC.mu)
    return states, los, rho


def _phi(los):
    """The features written out: per body (x², y², z², √2xy, √2xz, √2yz) of u."""
    r2 = np.sqrt(2)

    def feats(u):
        x, y, z = u.T
        return np.stack([x * x, y * y, z * z, r2 * x * y, r2 * x * z, r2 * y * z], 1)

    return np.hstack([feats(los[:, :3]), feats(los[:, 3:])])


def test_theta_is_the_projection_of_the_features(design, orbit):
    """The core's θ (observer) is B(φ − φ₀) from the features written out here, and the
    orbit's θ lie in the box [−1, 1]ᵐ (touching it: the box is their bounding box)."""
    _, los, _ = orbit
    raw = (_phi(los) - design.schedule.center) @ design.schedule.basis.T
    th, clamped = design.schedule.theta(los)
    inside = np.abs(raw).max(axis=1) <= 1
    np.testing.assert_allclose(th[inside], raw[inside], rtol=0, atol=1e-13)
    # The box is the bounding box of every sample of the orbit: all inside, the extremes
    # on its faces.
    assert np.abs(raw).max() <= 1 + 1e-12
    assert np.abs(raw).max() > 0.99
    assert not clamped.any()


def test_lmis_and_noise_bound_hold(design, orbit):
    """Every LMI re-checked in NumPy is negative definite, and along the orbit N(θ) stays
    below the information of the loop's innovation noise (first-order range-solver errors)."""
    states, los, _ = orbit
    intensity = scheduled.innovation_intensity(SC, states)
    v = design.verify(los, intensity)
    _assert_lmis(v)
    # N(θ) ≼ S⁻¹ holds by construction at every tenth sample; these (every 100th) are a
    # subset of those.
    assert v.loc[v["lmi"] == "orbit theta inside box", "max_eig"].item() <= 1e-12
    assert v.loc[v["lmi"] == "N(theta) - noise information", "max_eig"].item() <= 1e-12


def _assert_lmis(v):
    """Every LMI row of `verify` negative, the cost LMIs to the solver's margin."""
    lmis = v[v["lmi"].str.startswith(("H2", "-P"))]
    assert len(lmis) > 0 and (lmis["max_eig"] < 0).all(), v
    # The cost LMIs are met to the solver's margin, relative to tr Z.
    assert (v.loc[v["lmi"].str.startswith("C_z P^-1"), "max_eig"] < 1e-6).all(), v


def test_theta_rates_match_finite_differences(pdlf):
    """θ̇ of the closed form equals the central difference of θ along the truth (Δt = 10 s:
    the error is O(Δt² θ⃛), measured below 1e-4 of the largest rate), the rate box holds
    every sample of the orbit with the margin on both sides, and θ̄ is the truth's mean θ."""
    states = simulate(SC).states
    raw = (_phi(scheduled.line_of_sight(states, SC.mu)[0]) - pdlf.schedule.center) @ (
        pdlf.schedule.basis.T
    )
    fd = (raw[2:] - raw[:-2]) / (2 * SC.dt)
    rates = scheduled.theta_rates(pdlf.schedule, states, SC.mu)
    np.testing.assert_allclose(rates[1:-1], fd, rtol=0, atol=1e-4 * np.abs(rates).max())
    lo, hi = pdlf.rates[:, 0], pdlf.rates[:, 1]
    span = rates.max(axis=0) - rates.min(axis=0)
    np.testing.assert_allclose(lo, rates.min(axis=0) - 0.1 * span, rtol=1e-12)
    np.testing.assert_allclose(hi, rates.max(axis=0) + 0.1 * span, rtol=1e-12)
    # θ̄, where the orbit bound tr Z(θ̄) is taken: the mean of the truth's θ over the run.
    np.testing.assert_allclose(pdlf.theta_mean, raw.mean(axis=0), rtol=0, atol=1e-12)


def test_parameter_dependent_certificate(pdlf, constant_small, orbit):
    """P(θ): every LMI (each θ corner × rate corner × range vertex, cost and P(θ) ≻ 0 at each
    corner) re-checked in NumPy, the orbit's θ and θ̇ inside their boxes, and 3 Monte Carlo
    runs (seed 0, θ from the bearings) below the orbit bound tr Z(θ̄). The constant P is a
    candidate of the P(θ) problem (Pᵢ = Zᵢ = 0), so its bound is at most the constant one's
    (to the solver's tolerance); tr Z(θ̄) is at most the worst corner's tr Z(θ)."""
    states, los, _ = orbit
    intensity = scheduled.innovation_intensity(SC, states)
    rates = scheduled.theta_rates(pdlf.schedule, states, SC.mu)
    v = pdlf.verify(los, intensity, rates, runs=3)
    _assert_lmis(v)
    assert len(v[v["lmi"].str.startswith("H2")]) == 2  # one row per θ corner
    assert (v.loc[v["lmi"].str.startswith(("orbit", "N(theta)")), "max_eig"] <= 1e-12).all(), v
    assert v["lmi"].str.startswith("simulated").sum() == 1
    assert v.loc[v["lmi"].str.startswith("simulated"), "max_eig"].item() < 0, v
    assert pdlf.P_theta.shape == (1, 6, 6) and np.abs(pdlf.P_theta).max() > 0
    assert pdlf.bound <= constant_small.bound * (1 + 1e-6)
    corners = [np.trace(pdlf.certificate(c)[1]) for c in pdlf.schedule.corners()]
    assert pdlf.worst_bound == pytest.approx(max(corners), rel=1e-12)
    assert pdlf.bound == pytest.approx(np.trace(pdlf.certificate(pdlf.theta_mean)[1]), rel=1e-12)
    assert pdlf.bound <= pdlf.worst_bound * (1 + 1e-12)


@pytest.mark.parametrize("which", ["design", "pdlf"])
def test_cvxpy_agrees(which, request):
    """The same LMIs in cvxpy + Clarabel: the bound to 1e-3 relative (the issue's tolerance;
    measured 6e-10 for one P)."""
    d = request.getfixturevalue(which)
    r = cvxpy_scheduled(d)
    assert r["status"] in ("optimal", "optimal_inaccurate"), r
    assert r["bound"] == pytest.approx(d.bound, rel=1e-3)


@pytest.mark.parametrize("which", ["design", "pdlf"])
def test_observer_evaluates_the_schedule_each_sample(which, request):
    """A step of the scheduled observer equals a step of the constant observer with
    L = L(θ) computed here from the measured bearings (NumPy's P(θ)⁻¹Y(θ) for P(θ))."""
    design = request.getfixturevalue(which)
    truth = simulate(SC.replace(duration=0.01))
    k = 5
    x_hat = truth.states[k] + 1e-4
    y = truth.measurements[k]
    obs = filters.HinfObserver(design)
    th, _ = design.schedule.theta(y[None, :])
    fixed = filters.HinfObserver(_Fixed(design, design.gain(th[0])))
    a = obs.step(x_hat, y, SC.dt)
    b = fixed.step(x_hat, y, SC.dt)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)
    # L(θ) differs from L(0) here, so the check is not vacuous.
    assert np.abs(design.gain(th[0]) - design.L).max() > 1e-3 * np.abs(design.L).max()


class _Fixed:
    """A constant design with a given gain (for the comparison above)."""

    def __init__(self, d, L):
        self.L, self.model, self.box = L, d.model, d.box


@pytest.mark.parametrize("which", ["design", "pdlf"])
def test_frozen_loops_are_stable_along_the_orbit(which, orbit, request):
    """A(ρ) + L(θ) C_y(ρ) is Hurwitz at every orbit sample, θ and ρ from the truth."""
    design = request.getfixturevalue(which)
    states, los, rho = orbit
    th, _ = design.schedule.theta(los)
    m = design.model.matrices(rho)
    for k in range(len(states)):
        A, C = m.A[k], m.C_y[k]
        assert np.linalg.eigvals(A + design.gain(th[k]) @ C).real.max() < 0


@pytest.mark.parametrize("which", ["design", "pdlf"])
@pytest.mark.parametrize("los", ["measured", "truth"])
def test_loop_is_within_its_bound(which, los, request):
    """3 TU, runs 0–2 of seed 0: the RMS position error is below the certified bound, with θ
    from the measured bearings and from the true lines of sight."""
    design = request.getfixturevalue(which)
    for run in range(3):
        truth = simulate(SC, run=run)
        est = filters.HinfObserver(design).run(truth, los=los)
        e = est.x[:, :3] - truth.states[:, :3]
        rms = np.sqrt((e**2).sum(axis=1).mean()) * DU_KM
        assert np.isfinite(rms) and rms < design.rms_bound_km, (run, rms, design.rms_bound_km)


def test_rate_bounds_and_bad_margin():
    """The rate box is each rate's range widened by the margin times its span; a negative or
    non-finite margin is an InputError naming the field."""
    r = np.array([[-2.0, 1.0], [4.0, 3.0]])
    np.testing.assert_array_equal(
        scheduled.rate_bounds(r, 0.5), [[-2.0 - 3.0, 4.0 + 3.0], [1.0 - 1.0, 3.0 + 1.0]]
    )
    for bad in (-0.1, float("nan")):
        with pytest.raises(InputError, match="rate_margin"):
            scheduled.rate_bounds(r, bad)


def test_information_fit_matches_cvxpy(design):
    # N(θ) fitted by the core's LMI layer and by cvxpy + Clarabel on the same balanced data,
    # as `synthesize_scheduled` poses it: the fraction of the loop's information kept agrees
    # within 1e-3 (measured 5e-6), and each fit lies below the loop's information at every
    # sample (λ ≤ 1 after the re-check) and above the constant design's information at the
    # box's corners.
    from cislunar_nav import schedule_geometry as sg
    from cislunar_nav.guaranteed_cost import loop_noise

    every = simulate(SC).states
    stride = len(every) // 300
    states = every[::stride]
    sch = design.schedule
    theta, _ = sch.theta(sg.line_of_sight(states, SC.mu)[0])
    intensity = sg.innovation_intensity(SC, states)
    iso = loop_noise(SC, stride=stride).measurement.weights(np.ones((1, 2)))[0] ** 2
    base = np.diag(1.0 / (np.repeat(iso, 3) * SC.dt))
    fits = {s: sg.fit_information(sch, theta, intensity, base, solver=s) for s in ("rust", "cvxpy")}
    (info, kept), (_, ref) = fits["rust"], fits["cvxpy"]
    assert 0 < kept < 1 and abs(kept / ref - 1) < 1e-3, (kept, ref)
    # The raw core fit, before `fit_information`'s division by λ: in the I − Lᵀ N L form it
    # lands inside every sample's constraint to the solver's tolerance (measured λ − 1 =
    # 2.8e-8; the old S̃⁻¹ − N form ended 1.8–2.8 % outside).
    from cislunar_nav._core import _fit_information

    inv = np.linalg.inv(intensity)
    q = np.sqrt(np.median(np.diagonal(inv, axis1=1, axis2=2), axis=0))
    raw, _ = _fit_information(
        np.ascontiguousarray(theta),
        np.ascontiguousarray(intensity * np.outer(q, q)),
        np.ascontiguousarray(np.asarray(sch.corners(), dtype=float)),
        np.ascontiguousarray(base / np.outer(q, q)),
    )
    lam, _ = sg._information_excess(np.asarray(raw) * np.outer(q, q), theta, intensity)
    assert abs(lam - 1) < 1e-6, lam
    with pytest.raises(InputError, match=r"tol must lie in \[1e-12, 1e-3\], got -1.0"):
        _fit_information(theta, intensity, np.asarray(sch.corners(), dtype=float), base, 10, -1.0)
    for c in sch.corners():
        n = info[0] + np.tensordot(c, info[1:], axes=1)
        assert np.linalg.eigvalsh(n - base).min() >= -1e-6 * np.abs(base).max()
    with pytest.raises(InputError, match="solver must be"):
        sg.fit_information(sch, theta, intensity, base, solver="scs")
