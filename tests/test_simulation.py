"""Truth models beyond the CR3BP, measurement faults and the named stress suite.

Each stress case is checked to change what it claims, against an independent reference: a
NumPy/scipy integration of the bicircular equations, the closed form ½at² for a short push, the
residual mean for the bias, the kurtosis for Student-t noise, the binomial fraction for
dropouts and the window for the occultation.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import solve_ivp

import cislunar_nav as cn
from cislunar_nav import Cr3bp, sensing, simulation, synthesis, trade
from cislunar_nav.model import LpvModel
from cislunar_nav.paper import X0_ERROR as PAPER_X0_ERROR
from cislunar_nav.sensing import ARCSEC, SUN_RATE, measurement
from cislunar_nav.simulation import STRESS_CASES, Scenario, simulate
from cislunar_nav.units import Units

NAMES = (
    "nominal",
    "bicircular",
    "srp",
    "constant_accel",
    "los_bias",
    "student_t",
    "dropouts",
    "earth_occultation",
    "x0_10x",
    "x0_100x",
    "ephemeris",
)
# The bicircular constants as published (Simó et al. 1995; Andreu 1998; Boudad, Howell &
# Davis 2020), typed here independently of the Rust core.
SUN_MASS = 328_900.54
SUN_DISTANCE = 388.81114


# -- the Scenario API ------------------------------------------------------------------------


def test_stress_names_and_unknown_names() -> None:
    assert Scenario.stress_names() == NAMES
    assert tuple(STRESS_CASES) == NAMES
    with pytest.raises(ValueError, match="unknown stress case 'nope'.*nominal, bicircular"):
        Scenario.stress("nope")
    with pytest.raises(ValueError, match="unknown scenario field"):
        Scenario.stress("srp", not_a_field=1)


def test_each_case_changes_only_its_documented_fields() -> None:
    paper = Scenario.paper().to_dict()
    changed = {
        name: {k for k, v in Scenario.stress(name).to_dict().items() if paper.get(k) != v}
        for name in NAMES
    }
    assert changed == {
        "nominal": {"name"},
        "bicircular": {"name", "truth_model", "sun_phase"},
        "srp": {"name", "unmodeled_accel_mps2", "unmodeled_kind"},
        "constant_accel": {"name", "unmodeled_accel_mps2"},
        "los_bias": {"name", "los_bias_arcsec"},
        "student_t": {"name", "student_t_dof"},
        "dropouts": {"name", "dropout_probability"},
        "earth_occultation": {"name", "earth_outages"},
        "x0_10x": {"name", "x0_error"},
        "x0_100x": {"name", "x0_error"},
        "ephemeris": {"name", "truth_model", "epoch"},
    }
    np.testing.assert_allclose(Scenario.stress("x0_100x").x0_error, 100 * np.array(PAPER_X0_ERROR))
    np.testing.assert_allclose(Scenario.stress("x0_10x").x0_error, 10 * np.array(PAPER_X0_ERROR))
    # SRP: P · C_r · A/m = 4.56e-6 N/m² · 1.3 · 0.01 m²/kg.
    assert Scenario.stress("srp").unmodeled_accel_mps2 == pytest.approx(5.928e-8)
    assert Scenario.stress("srp").unmodeled_accel == pytest.approx(5.928e-8 / 2.7307e-3, rel=1e-4)


def test_changes_win_and_every_case_round_trips_through_toml(tmp_path) -> None:
    sc = Scenario.stress("dropouts", dropout_probability=0.5, name="mine", seed=4)
    assert (sc.dropout_probability, sc.name, sc.seed) == (0.5, "mine", 4)
    for name in NAMES:
        sc = Scenario.stress(name, duration=2.0)
        path = tmp_path / f"{name}.toml"
        sc.save(path)
        assert Scenario.load(path) == sc
    # The occultation windows follow the duration: one perilune in 1.5 TU, two in 3 TU.
    assert len(Scenario.stress("earth_occultation", duration=1.5).earth_outages) == 1
    assert len(Scenario.stress("earth_occultation").earth_outages) == 2


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("truth_model", "nbody"),
        ("unmodeled_kind", "drag"),
        ("unmodeled_accel_mps2", -1e-8),
        ("unmodeled_accel_mps2", math.nan),
        ("unmodeled_direction", (0.0, 0.0, 0.0)),
        ("unmodeled_direction", (1.0, 0.0)),
        ("los_bias_arcsec", 4000.0),
        ("los_bias_arcsec", math.inf),
        ("los_bias_body", "sun"),
        ("student_t_dof", 2.0),
        ("student_t_dof", math.nan),
        ("dropout_probability", 1.0),
        ("dropout_probability", -0.1),
        ("earth_outages", ((0.5, 0.2),)),
    ],
)
def test_bad_truth_fields_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        Scenario.paper(**{field: value})


@pytest.mark.parametrize(
    ("arg", "value", "message"),
    [
        ("truth_model", "nbody", "truth_model"),
        ("unmodeled_kind", "drag", "unmodeled_kind"),
        ("unmodeled_level", -1.0, "unmodeled_level"),
        ("unmodeled_direction", (0.0, 0.0, 0.0), "unmodeled_direction"),
        ("los_bias_body", "sun", "los_bias_body"),
        ("los_bias", 1.0, "LOS bias"),
        ("student_t_dof", 1.5, "Student-t"),
        ("dropout_probability", 1.5, "dropout probability"),
        ("earth_outages", np.array([[0.5, 0.2]]), r"earth_outages\[0\]"),
        ("earth_outages", np.zeros((1, 3)), "earth_outages"),
    ],
)
def test_the_core_rejects_bad_truth_arguments(arg: str, value: object, message: str) -> None:
    # The Rust layer checks on its own (the Scenario is not its only caller).
    from cislunar_nav import _core
    from cislunar_nav.simulation import _truth_spec

    sc = Scenario.paper(duration=0.01, unmodeled_accel_mps2=1e-8)
    spec = {**_truth_spec(sc), arg: value}
    with pytest.raises(cn.InputError, match=message):
        _core._simulate(Cr3bp(0.01215), spec, 0, 0)


# -- nominal runs are what they were ---------------------------------------------------------


def test_nominal_draws_are_bit_identical_to_before_the_truth_models() -> None:
    # Fingerprint of the disturbance draws of a run made with the code before the truth models
    # existed (commit 62db684) on this platform (glibc libm, see src/random.rs): both noise
    # modes' draw layout and the Gauss–Markov update are unchanged to the last bit. The
    # states, measurements and ranges were in that fingerprint until the CR3BP truth took one
    # Taylor step per interval instead of DOP853's (they moved by 3.5e-18 DU here; the Rust
    # test `one_interval_with_a_held_disturbance_is_exact_to_rounding` checks the flight).
    sc = Scenario.paper(duration=0.02, noise_mode="tangent", noise_cutoff_hz=0.1)
    tr = simulate(sc, seed=3, run=2)
    h = hashlib.sha256(np.ascontiguousarray(tr.process).tobytes())
    assert h.hexdigest() == "ba647f770657285608bcd8e4bd54051b710bbced1e2dcd9436f3c90c4302b140"


def test_random_faults_never_shift_the_main_stream() -> None:
    sc = Scenario.paper(duration=0.05)
    nominal = simulate(sc, run=1)
    for case in ("dropouts", "student_t"):
        faulty = simulate(Scenario.stress(case, duration=0.05), run=1)
        # The trajectory and the disturbance draws are the nominal ones bit for bit.
        np.testing.assert_array_equal(faulty.states, nominal.states)
        np.testing.assert_array_equal(faulty.process, nominal.process)
    assert not faulty.dropped.any()  # Student-t drops nothing
    dropped = simulate(Scenario.stress("dropouts", duration=0.05), run=1)
    k = ~dropped.dropped
    np.testing.assert_array_equal(dropped.measurements[k], nominal.measurements[k])


@pytest.mark.parametrize("case", ["bicircular", "srp", "los_bias", "student_t", "dropouts"])
def test_seeds_reproduce_every_case(case: str) -> None:
    sc = Scenario.stress(case, duration=0.02)
    a, b, c = simulate(sc, run=3), simulate(sc, run=3), simulate(sc, run=4)
    for name in ("states", "measurements", "visibility"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.measurements, c.measurements, equal_nan=True)


# -- dynamics --------------------------------------------------------------------------------


def _bcr4bp_rhs(mu: float, theta0: float, omega: float, with_sun: bool):
    """The BCR4BP of Boudad, Howell & Davis (2020) in NumPy: the CR3BP plus
    −m_s (r − r_s)/|r − r_s|³ − m_s r_s/a_s³, r_s = a_s (cos θ, sin θ, 0), θ = θ₀ − ω t."""
    ms = SUN_MASS if with_sun else 0.0

    def f(t: float, s: np.ndarray) -> np.ndarray:
        x, y, z, vx, vy, vz = s
        r = np.array([x, y, z])
        d1 = r - np.array([-mu, 0.0, 0.0])
        d2 = r - np.array([1 - mu, 0.0, 0.0])
        acc = -(1 - mu) * d1 / np.linalg.norm(d1) ** 3 - mu * d2 / np.linalg.norm(d2) ** 3
        acc += np.array([x + 2 * vy, y - 2 * vx, 0.0])
        th = theta0 - omega * t
        rs = SUN_DISTANCE * np.array([math.cos(th), math.sin(th), 0.0])
        ds = r - rs
        acc += -ms * ds / np.linalg.norm(ds) ** 3 - ms * rs / SUN_DISTANCE**3
        return np.concatenate([[vx, vy, vz], acc])

    return f


def test_bicircular_truth_matches_an_independent_scipy_integration() -> None:
    # One TU without process noise, sampled every 0.05 TU.
    u = Units()
    sc = Scenario.stress(
        "bicircular", duration=1.0, dt_seconds=float(u.time_to_s(0.05)), process_noise="none"
    )
    tr = simulate(sc)
    cr = simulate(sc.replace(truth_model="cr3bp"))
    ref = {}
    for with_sun in (True, False):
        f = _bcr4bp_rhs(sc.mu, sc.sun_phase, SUN_RATE, with_sun)
        sol = solve_ivp(
            f, (0, tr.t[-1]), np.array(sc.x0), method="DOP853", rtol=1e-12, atol=1e-12,
            t_eval=tr.t,
        )  # fmt: skip
        assert sol.success
        ref[with_sun] = sol.y.T
    # The Sun moves the orbit by ~6e-3 DU in 1 TU; both integrations agree to 1e-8 (the
    # chaotic NRHO amplifies the 1e-12 local tolerances by ~1e3 per TU).
    sun_effect = np.abs(ref[True] - ref[False]).max()
    assert 1e-3 < sun_effect < 5e-2
    np.testing.assert_allclose(tr.states, ref[True], rtol=0, atol=1e-8)
    np.testing.assert_allclose(cr.states, ref[False], rtol=0, atol=1e-8)
    np.testing.assert_allclose(tr.states - cr.states, ref[True] - ref[False], atol=1e-8)


@pytest.mark.parametrize("case", ["srp", "constant_accel"])
def test_unmodeled_acceleration_moves_the_truth_by_half_a_t_squared(case: str) -> None:
    # One interval of T = 0.02 TU (2 hours) without process noise: the extra displacement is
    # ½ a T² along a, up to Coriolis and gravity-gradient terms of relative size ~T (here
    # under 2 %).
    u = Units()
    T = 0.02
    sc = Scenario.stress(case, duration=T, dt_seconds=float(u.time_to_s(T)), process_noise="none")
    pushed = simulate(sc).states[-1]
    free = simulate(sc.replace(unmodeled_accel_mps2=0.0)).states[-1]
    dr = pushed[:3] - free[:3]
    a = sc.unmodeled_accel_mps2 / u.acceleration_m_s2
    if case == "srp":
        # Away from the Sun, which starts along +x (sun_phase 0) and turns by ω T = 0.018 rad.
        th = sc.sun_phase - SUN_RATE * T / 2
        direction = -np.array([math.cos(th), math.sin(th), 0.0])
    else:
        direction = np.array([1.0, 0.0, 0.0])
    expected = 0.5 * a * T**2
    assert np.linalg.norm(dr) == pytest.approx(expected, rel=0.02)
    assert dr @ direction / np.linalg.norm(dr) > 0.999


# -- measurement faults -----------------------------------------------------------------------


def _residuals(tr):
    """Measured minus true LOS, per body, and the true LOS."""
    y = measurement(Cr3bp(tr.scenario.mu), tr.states)
    return tr.measurements - y, y


def test_los_bias_shows_in_the_residual_mean() -> None:
    # Half a TU at 10 s: 18 760 samples with σ ≈ 190″–350″ per axis on the Earth LOS, so the
    # mean residual along a direction has a standard error of about 2″.
    for case, beta in (("los_bias", 100.0), ("nominal", 0.0)):
        tr = simulate(Scenario.stress(case, duration=0.5))
        res, y = _residuals(tr)
        e_earth, e_moon = y[:, :3], y[:, 3:]
        # û: the tangent at the Earth LOS pointing away from the Moon; n̂: normal to their plane.
        t = e_moon - e_earth * np.sum(e_moon * e_earth, axis=1, keepdims=True)
        u_hat = -t / np.linalg.norm(t, axis=1, keepdims=True)
        n_hat = np.cross(e_earth, e_moon)
        n_hat /= np.linalg.norm(n_hat, axis=1, keepdims=True)
        along = np.sum(res[:, :3] * u_hat, axis=1) / ARCSEC
        across = np.sum(res[:, :3] * n_hat, axis=1) / ARCSEC
        se = along.std() / math.sqrt(along.size)
        assert se < 2.5
        assert abs(along.mean() - beta) < 5 * se, (case, along.mean())
        assert abs(across.mean()) < 5 * se
        # The Moon's LOS is unbiased: its mean residual against the truth is noise only.
        moon = np.sum(res[:, 3:] * u_hat, axis=1) / ARCSEC
        assert abs(moon.mean()) < 5 * moon.std() / math.sqrt(moon.size)


def test_student_t_noise_keeps_sigma_and_fattens_the_tails() -> None:
    def normalized(dof: float | None) -> np.ndarray:
        tr = simulate(Scenario.paper(duration=0.5, process_noise="none", student_t_dof=dof))
        res, _ = _residuals(tr)
        return np.concatenate([res[:, :3] / tr.sigmas[:, :1], res[:, 3:] / tr.sigmas[:, 1:]])

    # 112 560 per-axis residuals each. Spreads over 10 seeds: Gaussian excess kurtosis
    # 0.003 ± 0.014, mean square 0.998 ± 0.004; ν = 10: kurtosis 1.00 ± 0.05 (6/(ν − 4) = 1),
    # mean square 0.999 ± 0.006. Bounds are five spreads.
    g = normalized(None).ravel()
    assert abs(stats.kurtosis(g)) < 0.07
    assert np.mean(g**2) == pytest.approx(1.0, abs=0.02)
    t10 = normalized(10.0).ravel()
    assert stats.kurtosis(t10) == pytest.approx(1.0, abs=0.25)
    assert np.mean(t10**2) == pytest.approx(1.0, abs=0.03)
    # The stress case, ν = 3: infinite kurtosis; the sample value is far above any Gaussian's.
    tr = simulate(Scenario.stress("student_t", duration=0.5, process_noise="none"))
    res, _ = _residuals(tr)
    assert stats.kurtosis((res[:, :3] / tr.sigmas[:, :1]).ravel()) > 5.0


def test_dropouts_hide_the_expected_fraction_of_both_bodies() -> None:
    tr = simulate(Scenario.stress("dropouts", duration=0.5))
    n = len(tr)
    frac = tr.dropped.mean()
    # Binomial(18 760, 0.2): standard error 2.9e-3; five of them.
    assert abs(frac - 0.2) < 5 * math.sqrt(0.2 * 0.8 / n)
    np.testing.assert_array_equal(tr.visible[:, 0], ~tr.dropped)
    np.testing.assert_array_equal(tr.visible[:, 1], ~tr.dropped)
    assert np.isnan(tr.measurements[tr.dropped]).all()
    assert np.isfinite(tr.measurements[~tr.dropped]).all()


def test_earth_occultation_hides_the_earth_for_the_window_only() -> None:
    sc = Scenario.stress("earth_occultation", duration=1.0)
    ((a, b),) = sc.earth_outages
    u = Units()
    assert float(u.time_to_s(b - a)) / 3600 == pytest.approx(14.0)
    assert (a + b) / 2 == pytest.approx(0.80498)
    tr = simulate(sc)
    inside = (tr.t >= a) & (tr.t < b)
    np.testing.assert_array_equal(tr.visible[:, 0], ~inside)
    assert tr.visible[:, 1].all()
    assert np.isnan(tr.measurements[inside, :3]).all()
    assert np.isfinite(tr.measurements[:, 3:]).all()
    # The hidden span is the window to one sample.
    span = tr.t[inside][-1] - tr.t[inside][0]
    assert abs(span - (b - a)) <= sc.dt
    # The perilune is where the window is: r2 is smallest inside it.
    r2 = tr.true_ranges[:, 1]
    assert inside[np.argmin(r2)]


# -- the Monte Carlo study runs every case ----------------------------------------------------


@pytest.fixture(scope="module")
def design():
    sc = Scenario.paper()
    return synthesis.synthesize(LpvModel.paper(), sc.box, max_speed=sc.max_speed)


def test_monte_carlo_runs_every_stress_case(design) -> None:
    tables = {}
    for name in NAMES:
        # The occultation needs its window: 0.8 TU reaches into it; the others 0.05 TU.
        duration = 0.8 if name == "earth_occultation" else 0.05
        sc = Scenario.stress(name, duration=duration)
        df = trade.monte_carlo(sc, ["ekf", "hinf:p"], 3, designs={"p": design})
        assert len(df) == 6
        assert np.isfinite(df[[c for c in df.columns if c.startswith("rms_")]]).all().all()
        tables[name] = df
    again = trade.monte_carlo(
        Scenario.stress("student_t", duration=0.05), ["ekf", "hinf:p"], 3, designs={"p": design}
    )
    assert again.equals(tables["student_t"])
    # Every case of the same length changes the errors of every run against the nominal one.
    base = tables["nominal"]["rms_x"].to_numpy()
    for name in set(NAMES) - {"nominal", "earth_occultation"}:
        assert (tables[name]["rms_x"].to_numpy() != base).all(), name
    # The larger initial error is the observer's at t = 0 (x̂(0) = x(0) − x̃(0); the EKF's
    # first estimate is already updated by the first sample).
    hinf = tables["x0_100x"].query("filter == 'hinf:p'")
    assert (hinf["max_x"] >= 100 * PAPER_X0_ERROR[0] * (1 - 1e-12)).all()


SHORT = simulation.Scenario.paper(duration=0.2)


def test_same_seed_same_truth_other_run_other_noise():
    a = simulation.simulate(SHORT)
    b = simulation.simulate(SHORT)
    c = simulation.simulate(SHORT, run=1)
    np.testing.assert_array_equal(a.measurements, b.measurements)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.measurements, c.measurements)
    assert len(a) == SHORT.n_samples and a.t[1] == pytest.approx(SHORT.dt)
    # The paper's disturbance: uniform in ±0.01 per component, held over each interval.
    assert np.abs(a.process).max() <= 0.01 and np.abs(a.process).max() > 0.0099


def test_truth_between_samples_is_the_forced_cr3bp(system):
    tr = simulation.simulate(SHORT)
    k = 100
    d = tr.process[k]

    def rhs(t, s):
        f = system.eom(s)
        f[3:] += d
        return f

    ref = solve_ivp(
        rhs, (tr.t[k], tr.t[k + 1]), tr.states[k], method="DOP853", rtol=1e-13, atol=1e-14
    )
    np.testing.assert_allclose(tr.states[k + 1], ref.y[:, -1], rtol=0, atol=1e-13)
    # Noise-free LOS at the true state plus the recorded weights reproduce the measurement
    # statistics: the residuals divided by W are standard normal (additive mode).
    clean = sensing.measurement(system, tr.states)
    z = (tr.measurements - clean) / np.repeat(tr.sigmas, 3, axis=1)
    assert abs(z.mean()) < 0.02 and z.std() == pytest.approx(1.0, abs=0.02)


def test_scenario_toml_round_trip(tmp_path):
    sc = simulation.Scenario.paper(duration=0.5, outages=[(0.1, 0.2)], sun_exclusion_deg=30.0)
    path = tmp_path / "s.toml"
    sc.save(path)
    assert simulation.Scenario.load(path) == sc
    path.write_text("[scenario]\nduration = 1.0\nspeed = 3\n")
    with pytest.raises(ValueError, match="speed"):
        simulation.Scenario.load(path)
