"""Units: the Earth–Moon scales against their definition (L*, GM) and T*, V*, A*."""

import math

import numpy as np
import pytest

import cislunar_nav as cn


def test_units_earth_moon():
    u = cn.Units()
    # docs/reference_figures.md: T* ≈ 375 190 s ≈ 4.3425 d, V* ≈ 1.02455 km/s, A* ≈ 2.7307e-3 m/s².
    assert u.time_s == pytest.approx(math.sqrt(384_400.0**3 / 403_503.2418), rel=1e-15)
    assert u.time_s == pytest.approx(375_190, abs=1)
    assert u.time_days == pytest.approx(4.3425, abs=1e-4)
    assert u.velocity_km_s == pytest.approx(1.02455, abs=1e-5)
    assert u.acceleration_m_s2 == pytest.approx(2.7307e-3, abs=1e-7)
    assert u.time_to_days(1.60995) == pytest.approx(6.99, abs=0.01)
    assert u.length_to_km(1.0) == 384_400.0
    np.testing.assert_allclose(u.km_to_length(u.length_to_km([0.1, 2.0])), [0.1, 2.0])
    assert u.m_s_to_velocity(u.velocity_to_m_s(0.3)) == pytest.approx(0.3, rel=1e-15)
    assert u.days_to_time(u.time_to_days(2.5)) == pytest.approx(2.5, rel=1e-15)
    assert u.s_to_time(u.time_s) == pytest.approx(1.0, rel=1e-15)
    assert u.velocity_to_km_s(1.0) * 1e3 == pytest.approx(u.velocity_to_m_s(1.0))
    assert u.m_s2_to_acceleration(u.acceleration_to_m_s2(0.7)) == pytest.approx(0.7)
    with pytest.raises(ValueError, match="length_km"):
        cn.Units(length_km=-1.0)
