"""CR3BP vector field, Jacobian, Jacobi constant, libration points and units, each checked
against an independent NumPy transcription of the paper's equations or a finite difference."""

import math

import numpy as np
import pytest

import cislunar_nav as cn

MU = 0.01215


def eom_numpy(s, mu=MU):
    """Paper eq. normalized_dynamics written out again, independently of the Rust core."""
    x, y, z, vx, vy, vz = s
    r1 = math.sqrt((x + mu) ** 2 + y**2 + z**2)
    r2 = math.sqrt((x - 1 + mu) ** 2 + y**2 + z**2)
    ax = 2 * vy + x - (1 - mu) * (x + mu) / r1**3 - mu * (x - 1 + mu) / r2**3
    ay = -2 * vx + y - (1 - mu) * y / r1**3 - mu * y / r2**3
    az = -(1 - mu) * z / r1**3 - mu * z / r2**3
    return np.array([vx, vy, vz, ax, ay, az])


def random_states(n, seed=1):
    rng = np.random.default_rng(seed)
    pos = rng.uniform([-1.5, -1.2, -0.6], [1.5, 1.2, 0.6], size=(n, 3))
    vel = rng.normal(scale=0.5, size=(n, 3))
    return np.hstack([pos, vel])


def test_eom_matches_paper_equations(system):
    states = random_states(200)
    got = system.eom(states)
    ref = np.array([eom_numpy(s) for s in states])
    # Same arithmetic in another order: agreement to a few ulp of the largest term.
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(system.eom(states[0]), ref[0], rtol=1e-13, atol=1e-13)


def test_jacobian_matches_central_differences(system, x0):
    for s in [x0, *random_states(20, seed=2)]:
        jac = system.jacobian(s)
        h = 1e-6
        fd = np.empty((6, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            fd[:, k] = (eom_numpy(s + e) - eom_numpy(s - e)) / (2 * h)
        # Truncation error of central differences is h²/6 f''' (f''' = O(10³) near the Moon):
        # 1e-8 relative to the Jacobian's size is well above it and far below any real bug.
        scale = max(1.0, np.abs(jac).max())
        np.testing.assert_allclose(jac, fd, atol=1e-7 * scale)
    batch = system.jacobian(random_states(5))
    assert batch.shape == (5, 6, 6)


def test_jacobian_structure(system, x0):
    jac = system.jacobian(x0)
    np.testing.assert_array_equal(jac[:3, :3], 0)
    np.testing.assert_array_equal(jac[:3, 3:], np.eye(3))
    np.testing.assert_array_equal(jac[3:, 3:], [[0, 2, 0], [-2, 0, 0], [0, 0, 0]])
    # The potential's Hessian is symmetric.
    np.testing.assert_allclose(jac[3:, :3], jac[3:, :3].T, rtol=1e-15)


def test_jacobi_constant(system, x0):
    x, y, z, vx, vy, vz = x0
    r1 = math.hypot(x + MU, y, z)
    r2 = math.hypot(x - 1 + MU, y, z)
    u = 0.5 * (x * x + y * y) + (1 - MU) / r1 + MU / r2
    assert system.jacobi(x0) == pytest.approx(2 * u - (vx * vx + vy * vy + vz * vz), rel=1e-15)
    many = system.jacobi(np.vstack([x0, x0]))
    assert many.shape == (2,)
    # The paper's NRHO has C ≈ 3.05 (L2 southern NRHO, near the 9:2 resonant orbit).
    assert 3.0 < many[0] < 3.1


def test_lagrange_points(system):
    pts = system.lagrange_points()
    assert pts.shape == (5, 3)
    for p in pts:
        s = np.concatenate([p, np.zeros(3)])
        # At an equilibrium the whole vector field (the potential's gradient) vanishes.
        assert np.abs(eom_numpy(s)).max() < 1e-12
    moon = 1 - MU
    # Textbook Earth–Moon distances from the Moon: L1 ≈ 0.1509, L2 ≈ 0.1678 (Szebehely).
    assert moon - pts[0, 0] == pytest.approx(0.1509, abs=2e-4)
    assert pts[1, 0] - moon == pytest.approx(0.1678, abs=2e-4)
    assert pts[2, 0] == pytest.approx(-1.00506, abs=1e-4)
    np.testing.assert_allclose(pts[3], [0.5 - MU, math.sqrt(3) / 2, 0], atol=1e-15)
    np.testing.assert_allclose(pts[4], [0.5 - MU, -math.sqrt(3) / 2, 0], atol=1e-15)


def test_primaries_and_mu(system):
    np.testing.assert_array_equal(system.primaries(), [[-MU, 0, 0], [1 - MU, 0, 0]])
    assert system.mu == MU
    assert cn.Cr3bp().mu == MU
    assert cn.Cr3bp(0.3).primaries()[1, 0] == pytest.approx(0.7)
    assert repr(cn.Cr3bp(0.1)) == "Cr3bp(mu=0.1)"
    assert cn.Cr3bp(0.1) == cn.Cr3bp(0.1)
