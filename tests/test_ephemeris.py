"""The ephemeris model (`cislunar_nav.ephemeris`) against independent references.

- Body states: jplephem's SPK reader on the same DE421 file (skyfield-data), 1 m and 1 mm/s
  over 2020–2040.
- Frames: a rotating frame written here by hand from jplephem's states (NumPy), and the round
  trip inertial → rotating → inertial.
- The model under the circular test ephemeris: the package's CR3BP propagation.
- Multiple shooting: continuity at every patch point (1 mm, 1 mm/s) and the published 9:2 NRHO
  figures (perilune 3 200–3 400 km; Zimovan-Spreen, Howell & Davis 2020; Lee 2019).
- The ephemeris truth of a scenario: its bearings against directions computed here from
  jplephem's bodies.
- OEM files: a written file read back.
"""

from __future__ import annotations

import numpy as np
import pytest
from jplephem.spk import SPK

import cislunar_nav as cn
from cislunar_nav import Cr3bp
from cislunar_nav.ephemeris import (
    Ephemeris,
    de421_path,
    ephemeris_orbit,
    read_oem,
    tdb_seconds,
    write_oem,
)
from cislunar_nav.orbits import nrho
from cislunar_nav.simulation import Scenario, simulate
from cislunar_nav.units import Units

U = Units()
KM = U.length_km
KMS = U.velocity_km_s
# DE421's masses as published (Folkner, Williams & Boggs 2008), typed here independently.
GM_E, GM_M, GM_S = 398_600.436233, 4_902.800076, 132_712_440_040.944


@pytest.fixture(scope="module")
def kernel():
    k = SPK.open(de421_path())
    yield k
    k.close()


def jpl_states(kernel, et: np.ndarray) -> dict[str, np.ndarray]:
    """Earth, Moon and Sun about the Earth–Moon barycentre (km, km/s) from jplephem, with the
    two-part Julian date for full time resolution."""
    jd1 = np.full_like(et, 2451545.0)
    jd2 = et / 86400.0

    def seg(c, t):
        p, v = kernel[c, t].compute_and_differentiate(jd1, jd2)
        return np.vstack([p, v / 86400.0]).T

    return {
        "earth": seg(3, 399),
        "moon": seg(3, 301),
        "sun": seg(0, 10) - seg(0, 3),
    }


def test_bodies_match_jplephem_2020_2040(kernel):
    eph = Ephemeris(epoch="2020-01-01T00:00:00")
    rng = np.random.default_rng(4)
    span_tu = 20 * 365.25 * 86400.0 / U.time_s
    t = np.sort(rng.uniform(0.0, span_tu, 400))
    ours = eph.body_states(t)
    ref = jpl_states(kernel, eph.et(t))
    for body in ("earth", "moon", "sun"):
        dr = np.abs(ours[body][:, :3] * KM - ref[body][:, :3]).max()
        dv = np.abs(ours[body][:, 3:] * KMS - ref[body][:, 3:]).max()
        # Same Chebyshev coefficients, so only rounding differs: the Sun's 1.5e8 km times
        # 1e-16 is 1e-8 km. 1 m and 1 mm/s are the bounds.
        assert dr < 1e-3, (body, dr)
        assert dv < 1e-6, (body, dv)
    # The Earth–Moon distance pulsates by about ±5.5 % (e ≈ 0.055).
    d = np.linalg.norm(ours["moon"][:, :3] - ours["earth"][:, :3], axis=1) * KM
    assert 356_000 < d.min() < 360_000 and 404_000 < d.max() < 407_000


def hand_frame(states: dict[str, np.ndarray], k: int):
    """The rotating frame at row k, from the module notes, with NumPy."""
    e, m, s = states["earth"][k], states["moon"][k], states["sun"][k]
    r, v = m[:3] - e[:3], m[3:] - e[3:]
    ln = np.linalg.norm(r)
    h = np.cross(r, v)
    x, z = r / ln, h / np.linalg.norm(h)
    c = np.column_stack([x, np.cross(z, x), z])
    mu = GM_M / (GM_E + GM_M)
    b = (1 - mu) * e + mu * m

    def pull(p):
        d = p - s[:3]
        return -GM_S * d / np.linalg.norm(d) ** 3

    a_z = (pull(m[:3]) - pull(e[:3])) @ z
    omega = np.array([ln * a_z / np.linalg.norm(h), 0.0, np.linalg.norm(h) / ln**2])
    n = np.sqrt((GM_E + GM_M) / ln**3)
    return c, ln, r @ v / ln, omega, n, b


def test_rotating_frame_matches_a_hand_written_one_and_round_trips(kernel):
    eph = Ephemeris(epoch="2027-01-01T00:00:00")
    t = np.array([0.0, 1.3, 4.7, 6.1])
    ref = jpl_states(kernel, eph.et(t))
    rng = np.random.default_rng(1)
    # Inertial NRHO-like states about the barycentre, km and km/s.
    x_km = np.column_stack([rng.normal(0, 2e5, (4, 3)), rng.normal(0, 1.0, (4, 3))])
    x = np.column_stack([x_km[:, :3] / KM, x_km[:, 3:] / KMS])
    rot = eph.to_rotating(t, x)
    for k in range(t.size):
        c, ln, ldot, omega, n, b = hand_frame(ref, k)
        # Positions in units of l, velocities in l per 1/n (n the Kepler mean motion at l).
        rho = c.T @ (x_km[k, :3] - b[:3]) / ln
        rho_dot = (c.T @ (x_km[k, 3:] - b[3:]) / ln - ldot / ln * rho - np.cross(omega, rho)) / n
        # Rounding of the hand computation (km values ~1e5, relative 1e-16) and the core's
        # DU scaling: 1e-13 on O(1) numbers.
        assert np.abs(rot[k, :3] - rho).max() < 1e-13
        assert np.abs(rot[k, 3:] - rho_dot).max() < 1e-12
        u = eph.directions_to_rotating(t[k : k + 1], x[k : k + 1, :3] / np.linalg.norm(x[k, :3]))
        assert np.abs(u[0] - c.T @ (x_km[k, :3] / np.linalg.norm(x_km[k, :3]))).max() < 1e-15
    # Round trips, every origin: a few roundings of O(1) numbers each way.
    for origin in ("barycentre", "earth", "moon"):
        back = eph.to_inertial(t, eph.to_rotating(t, x, origin), origin)
        assert np.abs(back - x).max() < 1e-14, origin
    u = x[:, :3] / np.linalg.norm(x[:, :3], axis=1, keepdims=True)
    back = eph.directions_to_inertial(t, eph.directions_to_rotating(t, u))
    assert np.abs(back - u).max() < 1e-15
    # In the rotating frame the bodies sit on the x axis at −μ and 1 − μ (DE421's μ).
    mu = GM_M / (GM_E + GM_M)
    bodies = eph.body_states(t)
    e_rot = eph.to_rotating(t, bodies["earth"])
    m_rot = eph.to_rotating(t, bodies["moon"])
    assert np.abs(e_rot[:, :3] - [-mu, 0, 0]).max() < 1e-15
    assert np.abs(m_rot[:, :3] - [1 - mu, 0, 0]).max() < 1e-15
    # … and at rest there (the frame's rates are the bodies' own).
    assert np.abs(e_rot[:, 3:]).max() < 1e-14 and np.abs(m_rot[:, 3:]).max() < 1e-14


def test_circular_ephemeris_is_the_cr3bp():
    mu = 0.01215
    eph = Ephemeris(epoch=0.0, source="circular", mu=mu)
    x0 = cn.paper.X0
    tf = 1.6099457
    xi = eph.to_inertial([0.0], x0[None, :])[0]
    a = eph.propagate(xi, (0.0, tf), t_eval=[tf], rtol=1e-13, atol=1e-13)
    b = cn.propagate(Cr3bp(mu), x0, (0.0, tf), t_eval=[tf], rtol=1e-13, atol=1e-13)
    xr = eph.to_rotating([tf], a.y[:, -1][None, :])[0]
    # Two integrations of the same motion in different coordinates, 1e-13 tolerances over a
    # revolution with a perilune passage: they agree to ~1e-11.
    assert np.abs(xr - b.y[:, -1]).max() < 1e-9
    # The STM: the variational equations against central differences of the flow.
    s = eph.propagate(xi, (0.0, 0.3), t_eval=[0.3], stm=True, rtol=1e-13, atol=1e-13)
    h = 1e-6
    ys = np.array([xi + h * e for e in np.eye(6)] + [xi - h * e for e in np.eye(6)])
    f = eph.propagate_batch(ys, 0.3, rtol=1e-13, atol=1e-13)
    fd = ((f[:6] - f[6:]) / (2 * h)).T
    # Truncation h²·|x'''| ~ 1e-12, integration noise 1e-13/h = 1e-7.
    assert np.abs(s.stm[-1] - fd).max() < 1e-6


@pytest.fixture(scope="module")
def nrho92():
    return nrho(Cr3bp(), preset="9:2")


def test_nrho_carried_into_de421(nrho92):
    eph = Ephemeris(epoch="2027-01-01T00:00:00")
    orbit = ephemeris_orbit(eph, nrho92.state0, nrho92.period)
    # The continuity bounds, 1 mm and 1 mm/s, at every patch point of the default 10
    # revolutions (8 patch points each, all converged at once).
    assert orbit.times.size == 81 and orbit.position_defects_km.size == 80
    assert orbit.position_defects_km.max() < 1e-6
    assert orbit.velocity_defects_mps.max() < 1e-3
    # The defects as an adaptive-step propagation sees them (the shooting's arcs take fixed
    # steps): the arcs into and out of the first and the last perilune, and an apolune arc.
    for i in (3, 4, 8, 75, 76):
        t0, t1 = orbit.times[i], orbit.times[i + 1]
        y = eph.propagate(orbit.states[i], (t0, t1), t_eval=[t1], rtol=1e-13, atol=1e-14).y[:, -1]
        # Measured up to 1.4 mm and 2e-8 m/s: the integration error of a perilune arc
        # (adaptive steps jitter by about 2 mm there).
        assert np.abs(y - orbit.states[i + 1])[:3].max() * KM < 1e-5
        assert np.abs(y - orbit.states[i + 1])[3:].max() * KMS * 1e3 < 1e-6
    ap = orbit.apsides()
    peri = ap[ap.kind == "perilune"]
    apo = ap[ap.kind == "apolune"]
    assert len(peri) == 10 and len(apo) == 10
    # Within ~300 km of the CR3BP orbit's perilune (3 249 km): measured 3 303 - 3 539 km (the
    # largest, 290 km above, on the second revolution). The plain minimum-norm update
    # (velocity_scale=1) gives 3 216 - 3 849 km and fails this; so does a departure from the
    # NRHO (perilunes below 3 000 km or an escape).
    assert np.abs(peri.radius_km - nrho92.perilune_km).max() < 300
    assert (peri.radius_km.between(3_249, 3_600)).all()
    # Measured 70 164 - 71 726 km (CR3BP 71 221 km, published about 70 000 km).
    assert (apo.radius_km.between(69_500, 72_500)).all()
    # Perilune to perilune about 6.5 days (the 9:2 resonance: 6.56 d; measured 6.31 - 6.75 d).
    period = np.diff(peri.t_days.to_numpy())
    assert np.abs(period - 6.56).max() < 0.3
    # Dense output reproduces the patch points it starts from.
    x = orbit.states_at(orbit.times[2:4])
    assert np.abs(x - orbit.states[2:4]).max() == 0.0


def test_shooting_settings_are_checked(nrho92):
    eph = Ephemeris(epoch="2027-01-01T00:00:00")
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(cn.InputError, match="velocity_scale"):
            ephemeris_orbit(eph, nrho92.state0, nrho92.period, velocity_scale=bad)


def test_ephemeris_truth_bearings_point_at_the_real_bodies(kernel):
    sc = Scenario(
        truth_model="ephemeris",
        epoch="2027-03-01T00:00:00",
        duration=0.01,
        process_noise="none",
        eta_min_arcsec=0.0,
        eta_max_arcsec=0.0,
    )
    tr = simulate(sc, seed=0)
    eph = Ephemeris(epoch=sc.epoch)
    ref = jpl_states(kernel, eph.et(tr.t))
    xi = eph.to_inertial(tr.t, tr.states)
    for k in (0, len(tr) // 2, len(tr) - 1):
        sc_km = xi[k, :3] * KM
        for body, cols in (("earth", slice(0, 3)), ("moon", slice(3, 6))):
            d = ref[body][k, :3] - sc_km
            u = eph.directions_to_inertial(tr.t[k : k + 1], tr.measurements[k : k + 1, cols])
            # Noise-free bearings: the direction to the body's centre, to the rounding of the
            # frame conversions (1e-15) and the km ↔ DU scaling.
            assert np.abs(u[0] - d / np.linalg.norm(d)).max() < 1e-12
    # The truth starts at x0 in the rotating frame, its velocity on the samples' clock (per
    # TU): n times x0's, n the Kepler mean motion at the real distance (module notes).
    _, _, _, _, n, _ = hand_frame(ref, 0)
    x0 = np.asarray(sc.x0)
    assert np.abs(tr.states[0, :3] - x0[:3]).max() < 1e-14
    assert np.abs(tr.states[0, 3:] - n * U.time_s * x0[3:]).max() < 1e-12
    # The filters' fixed initial estimate is that first state minus x̃(0), nothing else: its
    # velocity is the hand frame's n x0 (not x0's, ~10 m/s apart on the paper's orbit).
    e0 = np.asarray(sc.x0_error)
    np.testing.assert_array_equal(sc.x0_hat, tr.states[0] - e0)
    assert np.abs(sc.x0_hat[3:] - (n * U.time_s * x0[3:] - e0[3:])).max() < 1e-12
    # It is not the CR3BP truth.
    cr = simulate(sc.replace(truth_model="cr3bp"), seed=0)
    np.testing.assert_array_equal(cr.scenario.x0_hat, x0 - e0)
    assert np.abs(tr.states[-1] - cr.states[-1]).max() > 1e-7
    with pytest.raises(cn.InputError, match="unmodeled"):
        Scenario(truth_model="ephemeris", unmodeled_accel_mps2=1e-6)


def test_studies_on_the_ephemeris_truth_start_from_its_first_state():
    """x̂(0) = x(0) − x̃(0) (fixed) or x(0) − L z (drawn) with x(0) the ephemeris truth's first
    state: with sample 0 hidden the estimate there is the prior, so the error at sample 0 is
    x̃(0) itself, and a drawn error is the one the CR3BP truth's run of the same stream draws
    (the draw does not depend on the truth)."""
    from cislunar_nav import trade

    sc = Scenario.stress("ephemeris")
    sc = sc.replace(duration=3 * sc.dt, outages=((0.0, 0.5 * sc.dt),))
    _, ef = trade.monte_carlo(sc, ["ekf", "ukf"], 2, keep_errors=True)
    # x(0) − (x(0) − x̃(0)) rounds at the ulp of |x(0)| ≈ 1: 2.2e-16.
    np.testing.assert_allclose(ef[:, :, 0], np.tile(sc.x0_error, (2, 2, 1)), rtol=0, atol=4.5e-16)
    draws = {
        m: trade.monte_carlo(
            sc.replace(truth_model=m), ["ekf"], 3, keep_errors=True, initial_error="drawn"
        )[1][:, 0, 0]
        for m in ("ephemeris", "cr3bp")
    }
    assert np.unique(draws["ephemeris"][:, 0]).size == 3
    np.testing.assert_allclose(draws["ephemeris"], draws["cr3bp"], rtol=0, atol=4.5e-16)


def test_oem_round_trip(tmp_path):
    eph = Ephemeris(epoch="2027-01-01T00:00:00")
    t = np.linspace(0.0, 1.0, 7)
    x = eph.body_states(t)["moon"]
    km = np.column_stack([x[:, :3] * KM, x[:, 3:] * KMS])
    p = write_oem(tmp_path / "moon.oem", eph.et(t), km, object_name="MOON", comments=("test",))
    (seg,) = read_oem(p)
    assert (seg.ref_frame, seg.center_name, seg.time_system) == (
        "ICRF",
        "EARTH-MOON BARYCENTER",
        "TDB",
    )
    assert seg.object_name == "MOON" and seg.comments == ["test"]
    # 17 significant digits keep float64 states exactly; epochs are written to 1 ns.
    assert np.array_equal(seg.states_km, km)
    assert np.abs(seg.epochs_tdb - eph.et(t)).max() < 1e-6
    assert tdb_seconds("2000-01-01T12:00:00") == 0.0
    text = p.read_text()
    assert "START_TIME = 2027-01-01T00:00:00.000000000" in text


def test_oem_read_by_an_independent_reader(tmp_path):
    """The `oem` package (an independent CCSDS OEM parser, on astropy's time scales) reads the
    file written by `write_oem`: the same states, the header's frame, centre and time system."""
    import oem
    from astropy.time import Time

    eph = Ephemeris(epoch="2027-01-01T00:00:00")
    t = np.linspace(0.0, 1.0, 7)
    x = eph.body_states(t)["moon"] - eph.body_states(t)["earth"]
    km = np.column_stack([x[:, :3] * KM, x[:, 3:] * KMS])
    p = write_oem(tmp_path / "moon.oem", eph.et(t), km, center="earth", object_name="MOON")
    msg = oem.OrbitEphemerisMessage.open(str(p))
    (seg,) = msg.segments
    meta = seg.metadata
    assert (meta["REF_FRAME"], meta["CENTER_NAME"], meta["TIME_SYSTEM"]) == (
        "ICRF",
        "EARTH",
        "TDB",
    )
    assert meta["OBJECT_NAME"] == "MOON"
    states = list(msg.states)
    assert len(states) == t.size
    # 17 significant digits written, parsed by Python's float: the same doubles.
    assert np.array_equal(np.array([s.vector for s in states]), km)
    j2000 = Time("2000-01-01T12:00:00", scale="tdb")
    et = np.array([(s.epoch - j2000).to_value("s") for s in states])
    assert all(s.epoch.scale == "tdb" for s in states)
    # Epochs are written to 1 ns and astropy's two-double Julian dates resolve far finer; the
    # float64 seconds past J2000 themselves are 8.5e8 s, whose spacing is 1.2e-7 s.
    assert np.abs(et - eph.et(t)).max() <= 2 * np.spacing(eph.et(t)).max()


def test_ephemeris_dynamics_of_the_filters(kernel):
    """The EKF/UKF's ephemeris prediction (`RotatingFlow`): its coordinates against the frame
    written here from jplephem, F against finite differences of the flow, the prediction
    against the truth it should reproduce, and the filters against their CR3BP selves."""
    from cislunar_nav.ephemeris.filter_flow import RotatingFlow
    from cislunar_nav.filters import ekf, ukf

    sc = Scenario(
        truth_model="ephemeris",
        epoch="2027-01-01T00:00:00",
        duration=0.03,
        process_noise="none",
    )
    tr = simulate(sc, seed=0)
    eph = Ephemeris(epoch=sc.epoch)
    flow = RotatingFlow.along(eph, tr.t, rtol=1e-13, atol=1e-13)
    ref = jpl_states(kernel, eph.et(tr.t[:3]))
    mu = GM_M / (GM_E + GM_M)
    assert abs(flow.mu - mu) < 1e-15
    for k in range(3):
        c, ln, ldot, omega, n, b = hand_frame(ref, k)
        # An inertial state (km, km/s) → the filter's coordinates by hand: the frame's
        # position and rate, the velocity per TU (n in 1/s times T*).
        xk = np.array([0.9, 0.05, -0.1, 0.01, 0.1, -0.02])
        km = np.concatenate([xk[:3] * KM, xk[3:] * KMS])
        rho = c.T @ (km[:3] - b[:3]) / ln
        rho_dot = c.T @ (km[3:] - b[3:]) / ln - ldot / ln * rho - np.cross(omega, rho)
        hand = np.concatenate([rho, rho_dot * U.time_s])
        ours = flow.to_filter(k, xk[None, :])[0]
        # Rounding of the hand computation and of the affine map's columns (1e-16 on O(1)).
        assert np.abs(ours - hand).max() < 1e-13
        assert np.abs(flow.to_inertial(k, ours[None, :])[0] - xk).max() < 1e-14
    # F = M₁ Φ M₀⁻¹ against central differences of the flow itself.
    x = tr.states[10]
    x1, F = flow.step_stm(10, x)
    h = 1e-6
    cols = flow.step(10, np.vstack([x + h * e for e in np.eye(6)] + [x - h * e for e in np.eye(6)]))
    fd = ((cols[:6] - cols[6:]) / (2 * h)).T
    # Truncation h² · |x'''| ≈ 1e-12; integration noise 1e-13 / h = 1e-7 at most.
    assert np.abs(F - fd).max() < 1e-6
    assert np.abs(flow.step(10, x[None, :])[0] - x1).max() < 1e-13
    # Without process noise the truth is the ephemeris flow: one interval of the filter's
    # prediction lands on the next true state to the integrators' accuracy (1e-13 tolerances
    # here, the scenario's 1e-12 there, over 10 s).
    pred = flow.step(100, tr.states[100][None, :])[0]
    assert np.abs(pred - tr.states[101]).max() < 1e-11
    # The filters from the true state with a tight prior (1 % of the paper's σ): with the
    # ephemeris dynamics they follow the truth to its noise-free prediction (metres), with the
    # CR3BP's they trust a model that is kilometres off within the run.
    from cislunar_nav.filters.filter_model import default_P0

    P0 = default_P0(sc) * 1e-4
    for run in (ekf, ukf):
        err = {
            dyn: np.linalg.norm(
                run(tr, x0=tr.states[0], P0=P0, dynamics=dyn).x[:, :3] - tr.states[:, :3], axis=1
            )
            for dyn in ("cr3bp", "ephemeris")
        }
        # Measured: 2.4e-9 DU (0.9 m) against 7.0e-6 DU (2.7 km) RMS for both filters.
        assert np.sqrt(np.mean(err["ephemeris"] ** 2)) < 1e-8, run.__name__
        assert np.sqrt(np.mean(err["cr3bp"] ** 2)) > 1e-6, run.__name__
    with pytest.raises(cn.InputError, match="filterpy"):
        ekf(tr, dynamics="ephemeris", backend="rust")
    with pytest.raises(cn.InputError, match="dynamics"):
        ukf(tr, dynamics="nbody")
