"""The LPV model (`cislunar_nav.model`; eqs. ``lft_dynamics``, ``sensor``, ``lft_system``)
against the CR3BP and the line-of-sight code."""

import numpy as np

from cislunar_nav import model, sensing

MODEL = model.LpvModel.paper()


def test_lpv_model_is_the_cr3bp_and_the_los(system):
    rng = np.random.default_rng(3)
    states = np.column_stack(
        [
            rng.uniform(0.9, 1.1, 50),
            rng.uniform(-0.1, 0.1, 50),
            rng.uniform(-0.2, 0.2, 50),
            rng.normal(size=(50, 3)) * 0.1,
        ]
    )
    rho = sensing.ranges(system, states)
    m = MODEL.matrices(rho)
    f = np.einsum("nij,nj->ni", m.A, states) + m.b
    np.testing.assert_allclose(f, system.eom(states), rtol=1e-13, atol=1e-13)
    y = np.einsum("nij,nj->ni", m.C_y, states) + m.d
    # −x/r − μ/r against −(x + μ)/r: a few ulp of O(1) components.
    np.testing.assert_allclose(y, sensing.measurement(system, states), rtol=0, atol=1e-14)
    # Paper's simulation section: B_w = [0; I3 0], D_w = [0 blkdiag(W1 I3, W2 I3)], C_z = [I3 0].
    np.testing.assert_array_equal(m.B_w[3:, :3], np.eye(3))
    w = MODEL.noise.weights(rho)
    np.testing.assert_allclose(m.D_w[:, 0, 3], w[:, 0], rtol=1e-15)
    np.testing.assert_allclose(m.D_w[:, 5, 8], w[:, 1], rtol=1e-15)
    np.testing.assert_array_equal(m.C_z, np.hstack([np.eye(3), np.zeros((3, 3))]))
