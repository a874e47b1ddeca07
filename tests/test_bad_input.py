"""Bad input at the Python boundary gets a ValueError that names the problem, never a crash.
Property tests draw the bad values; each case also checks the message."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cislunar_nav as cn
from cislunar_nav import events

GOOD = np.array([1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0])
SYS = cn.Cr3bp()
finite = st.floats(-2.0, 2.0, allow_nan=False)
fast = settings(max_examples=40, deadline=None)


@fast
@given(
    st.one_of(
        st.floats(max_value=0.0),
        st.floats(min_value=0.5, exclude_min=True),
        st.just(math.nan),
        st.just(math.inf),
    )
)
def test_mu_outside_domain(mu):
    with pytest.raises(ValueError, match="mu must lie in"):
        cn.Cr3bp(mu)


@fast
@given(st.integers(0, 12).filter(lambda n: n != 6))
def test_wrong_state_length(n):
    bad = np.zeros(n)
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        cn.propagate(SYS, bad, (0, 1))
    with pytest.raises(ValueError, match="shape"):
        SYS.eom(bad)
    with pytest.raises(ValueError, match="shape"):
        SYS.jacobian(bad)


@fast
@given(st.integers(0, 5), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_state(i, v):
    bad = GOOD.copy()
    bad[i] = v
    with pytest.raises(ValueError, match="finite"):
        cn.propagate(SYS, bad, (0, 1))
    with pytest.raises(ValueError, match="finite"):
        SYS.eom(bad)
    with pytest.raises(ValueError, match="finite"):
        SYS.jacobi(np.vstack([GOOD, bad]))
    with pytest.raises(ValueError, match="finite"):
        cn.propagate_batch(SYS, np.vstack([GOOD, bad]), 1.0)


@fast
@given(
    st.sampled_from(["rtol", "atol"]),
    st.one_of(st.floats(max_value=0.0), st.just(math.nan), st.just(math.inf)),
)
def test_non_positive_tolerance(name, v):
    with pytest.raises(ValueError, match=name):
        cn.propagate(SYS, GOOD, (0, 1), **{name: v})
    with pytest.raises(ValueError, match=name):
        cn.propagate_batch(SYS, GOOD[None, :], 1.0, **{name: v})


def test_rtol_below_double_precision():
    with pytest.raises(ValueError, match="machine epsilon"):
        cn.propagate(SYS, GOOD, (0, 1), rtol=1e-16)


@fast
@given(finite)
def test_zero_length_t_span(t):
    with pytest.raises(ValueError, match="nonzero length"):
        cn.propagate(SYS, GOOD, (t, t))
    with pytest.raises(ValueError, match="nonzero length"):
        cn.propagate_batch(SYS, GOOD[None, :], t, t0=t)


def test_bad_t_span_and_t_eval():
    with pytest.raises(ValueError, match="pair"):
        cn.propagate(SYS, GOOD, (0, 1, 2))
    with pytest.raises(ValueError, match="finite"):
        cn.propagate(SYS, GOOD, (0, math.inf))
    with pytest.raises(ValueError, match="outside t_span"):
        cn.propagate(SYS, GOOD, (0, 1), t_eval=[0.5, 1.5])
    with pytest.raises(ValueError, match="monotone"):
        cn.propagate(SYS, GOOD, (0, 1), t_eval=[0.5, 0.2])


@fast
@given(st.sampled_from(["earth", "moon"]), st.floats(-1e-11, 1e-11), st.floats(-1e-11, 1e-11))
def test_state_at_a_primary_centre(body, dy, dz):
    c = SYS.primaries()[0 if body == "earth" else 1]
    bad = np.array([c[0], dy, dz, 0.1, 0.0, 0.0])
    with pytest.raises(ValueError, match=f"centre of the {body.capitalize()}"):
        cn.propagate(SYS, bad, (0, 1))
    with pytest.raises(ValueError, match="centre"):
        SYS.eom(bad)
    with pytest.raises(ValueError, match="centre"):
        cn.propagate_batch(SYS, bad[None, :], 1.0)


def test_bad_batch_shapes_and_threads():
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        cn.propagate_batch(SYS, np.zeros((3, 5)), 1.0)
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        cn.propagate_batch(SYS, np.zeros(6), 1.0)
    with pytest.raises(ValueError, match="n_threads"):
        cn.propagate_batch(SYS, GOOD[None, :], 1.0, n_threads=0)


def test_bad_method_step_and_events():
    with pytest.raises(ValueError, match="method"):
        cn.propagate(SYS, GOOD, (0, 1), method="RK45")
    with pytest.raises(ValueError, match="step"):
        cn.propagate(SYS, GOOD, (0, 1), method="RK4")
    with pytest.raises(ValueError, match="RK4 needs a positive"):
        cn.propagate(SYS, GOOD, (0, 1), method="RK4", step=-0.1)
    with pytest.raises(ValueError, match="events need"):
        cn.propagate(SYS, GOOD, (0, 1), method="RK4", step=0.1, events=events.plane_crossing("y"))
    with pytest.raises(ValueError, match="axis"):
        events.plane_crossing("w")
    with pytest.raises(ValueError, match="direction"):
        events.plane_crossing("y", direction=2)
    with pytest.raises(ValueError, match="terminal"):
        events.plane_crossing("y", terminal=-1)
    with pytest.raises(ValueError, match="radius"):
        events.distance("moon", -1.0)
    with pytest.raises(ValueError, match="body"):
        events.range_extremum("mars")
    with pytest.raises(TypeError, match="events"):
        cn.propagate(SYS, GOOD, (0, 1), events=[lambda t, y: y[1]])
    with pytest.raises(TypeError, match="Cr3bp"):
        cn.propagate("earth-moon", GOOD, (0, 1))


def test_errors_are_value_errors():
    assert issubclass(cn.InputError, ValueError)
    assert issubclass(cn.IntegrationError, RuntimeError)
