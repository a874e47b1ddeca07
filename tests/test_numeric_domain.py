"""States, ranges and mass ratios outside the domain where the formulas hold are refused
(issue 19, items D and E) instead of giving NaN, inf or zero "unit" vectors; the Lagrange
points are accurate down to the smallest accepted μ."""

import numpy as np
import pytest

import cislunar_nav as cn
from cislunar_nav import sensing

SYS = cn.Cr3bp(0.01215)


@pytest.mark.parametrize(
    "x",
    [
        [1e200, 0, 0, 0, 0, 0],
        [0, 1e300, 0, 0, 0, 0],
        [0.8, 0, 0, 0, 1e60, 0],
        [-1e51, 0, 0, 0, 0, 0],
    ],
)
def test_states_beyond_1e50_are_refused(x):
    for f in (SYS.jacobian, SYS.jacobi, SYS.eom, lambda v: sensing.measurement(SYS, v)):
        with pytest.raises(cn.InputError, match=r"at most 1e50 in magnitude"):
            f(np.array(x, dtype=float))


def test_states_at_the_edge_of_the_domain_are_finite():
    x = np.array([1e50, -1e50, 1e50, 1e50, -1e50, 1e50])
    assert np.all(np.isfinite(SYS.jacobian(x)))
    assert np.isfinite(SYS.jacobi(x))
    y = sensing.measurement(SYS, x)
    np.testing.assert_allclose(np.linalg.norm(y.reshape(2, 3), axis=1), 1.0, rtol=1e-15)


@pytest.mark.parametrize("rho", [[5e-324, 1.0], [1.0, 1e-151], [1e151, 1.0]])
def test_ranges_outside_1e_150_to_1e150_are_refused(rho):
    with pytest.raises(cn.InputError, match=r"ranges must lie in \[1e-150, 1e150\]"):
        sensing.linear_form(SYS, rho)


def test_ranges_at_the_edge_give_a_finite_form():
    C, d = sensing.linear_form(SYS, [1e-150, 1e150])
    assert np.all(np.isfinite(C)) and np.all(np.isfinite(d))


@pytest.mark.parametrize("mu", [1e-12, 1e-9, 1e-6, 1e-4])
def test_l1_l2_match_the_hill_series_for_small_mu(mu):
    # γ = h (1 ∓ h/3 − h²/9 + …), h = (μ/3)^(1/3) (Szebehely 1967, §4.5): the next term is
    # O(h³), so the series is good to ~h³ relative, plus the rounding of x = 1 − μ ∓ γ
    # (2.2e-16 absolute, i.e. 2.2e-16 / h relative to γ).
    L = cn.Cr3bp(mu).lagrange_points()
    h = (mu / 3) ** (1 / 3)
    g1 = (1 - mu) - L[0][0]
    g2 = L[1][0] - (1 - mu)
    tol = 2 * h**3 + 4.5e-16 / h
    assert g1 == pytest.approx(h * (1 - h / 3 - h**2 / 9), rel=tol)
    assert g2 == pytest.approx(h * (1 + h / 3 - h**2 / 9), rel=tol)
    # And they are equilibria that the package's own vector field accepts.
    for p in L[:2]:
        f = cn.Cr3bp(mu).eom(np.r_[p, 0.0, 0.0, 0.0])
        assert np.abs(f).max() < 1e-12


@pytest.mark.parametrize("mu", [1e-13, 1e-40, 5e-324])
def test_mass_ratios_below_1e_12_are_refused(mu):
    with pytest.raises(cn.InputError, match=r"mu must lie in \[1e-12, 0.5\]"):
        cn.Cr3bp(mu)
