"""The paper's numbers (`cislunar_nav.paper`, from the core's src/paper.rs) against the paper's
Simulation Setup and Table I as printed, and the one-source rule: every module that has a
paper default takes it from there."""

import numpy as np
import pytest

import cislunar_nav as cn
from cislunar_nav import events, model, orbits, paper, sensing, simulation


def test_values_are_the_papers():
    # Simulation Setup and Table I, typed in from the paper.
    assert paper.MU == 0.01215
    np.testing.assert_array_equal(paper.X0, [1.02950089, 0, -0.18680810, 0, -0.11898000, 0])
    np.testing.assert_array_equal(
        paper.X0_ERROR, [0.26e-4, -0.13e-4, 0.13e-4, 0.68e-4, -0.29e-4, 0.29e-4]
    )
    assert paper.TABLE_I == (0.9495, 1.1112, 0.0111, 0.2010)
    assert paper.ETA_ARCSEC == (50.0, 500.0)
    with pytest.raises(ValueError):
        paper.X0[0] = 1.0  # read-only: nobody changes the paper by accident


def test_the_two_times_are_what_they_say():
    # REVOLUTION: the second y = 0 crossing of x(0) itself, to the printed 6 digits.
    sol = cn.propagate(
        cn.Cr3bp(paper.MU),
        paper.X0,
        (0, 1.7),
        rtol=1e-12,
        atol=1e-12,
        events=events.plane_crossing("y", 0.0),
    )
    assert sol.t_events[0][-1] == pytest.approx(paper.REVOLUTION, abs=5e-6)
    # PERIOD: the differentially corrected period, to its 7 digits.
    orbit = orbits.correct_periodic(cn.Cr3bp(paper.MU), paper.X0)
    assert orbit.period == pytest.approx(paper.PERIOD, abs=5e-8)


def test_every_default_comes_from_the_paper_module():
    sc = simulation.Scenario.paper()
    assert sc.mu == paper.MU
    np.testing.assert_array_equal(sc.x0, paper.X0)
    np.testing.assert_array_equal(sc.x0_error, paper.X0_ERROR)
    assert tuple(sc.box) == paper.TABLE_I
    assert (sc.eta_min_arcsec, sc.eta_max_arcsec) == paper.ETA_ARCSEC
    assert orbits.PAPER_X0 is paper.X0
    assert orbits.PAPER_TABLE_I.as_tuple() == paper.TABLE_I
    assert cn.Cr3bp().mu == paper.MU
    assert model.LpvModel.paper().mu == paper.MU
    assert tuple(sensing.RangeLinearNoise().box) == paper.TABLE_I
