"""The main job end to end on a short run: outputs, the comparison table, the CLI."""

import numpy as np
import pandas as pd
import pytest

from cislunar_nav import reproduce
from cislunar_nav.simulation import Scenario

SHORT = Scenario.paper(duration=0.02)


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    return reproduce.reproduce(SHORT, out=out, progress=False), out


def test_outputs_and_table(result):
    res, out = result
    assert {p.name for p in out.iterdir()} == {"errors.png", "metrics.csv", "scenario.toml"}
    table = pd.read_csv(out / "metrics.csv", index_col=0)
    assert list(table.index) == [
        "hinf:paper",
        "hinf:noise",
        "ekf",
        "ukf",
        "h2:certified",
        "h2:arcs",
    ]
    labels = ["H∞ (paper)", "H∞ (noise)", "EKF", "UKF", "H2 (certified)", "H2 (4 arcs)"]
    assert list(table["label"]) == labels
    # The certified designs' bounds are the designs' own (the arcs' along the reference orbit).
    assert table.loc["h2:arcs", "bound_km"] == pytest.approx(res.arcs.rms_bound_km, rel=1e-12)
    assert table.loc["h2:certified", "bound_km"] == pytest.approx(
        res.certified.rms_bound_km, rel=1e-12
    )
    # Every design's synthesis is timed, from the step timings; the EKF and UKF have none.
    assert table.loc["h2:arcs", "synthesis_s"] == res.timings["arc synthesis"] > 0
    assert np.isnan(table.loc["ekf", "synthesis_s"])
    assert Scenario.load(out / "scenario.toml") == SHORT
    # Same data for every filter; the EKF and UKF agree closely, the observers are bounded.
    ekf, ukf = table.loc["ekf"], table.loc["ukf"]
    assert ukf["rms_position_km"] == pytest.approx(ekf["rms_position_km"], rel=0.05)
    assert table.loc["hinf:paper", "rms_position_km"] < 2000
    for name in ("hinf:paper", "hinf:noise"):
        assert 0 < res.l2_ratios[name] < res.designs[name[5:]].gamma


def test_same_seed_same_table(result):
    res, _ = result
    # The older names are still accepted, and name the same filters.
    again = reproduce.reproduce(SHORT, progress=False, filters_to_run=("H∞ paper", "EKF"))
    assert list(again.estimates) == ["hinf:paper", "ekf"]
    for name in ("hinf:paper", "ekf"):
        np.testing.assert_array_equal(again.estimates[name].x, res.estimates[name].x)


def test_the_filterpy_backend_gives_the_native_filters_numbers():
    """`backend="filterpy"` runs filterpy's EKF and UKF (the reference) instead of the native
    ones: the same mathematics, so the table agrees to rounding. The estimates differ by a few
    ulp of a 1-DU state (~1e-15 DU), which is ~1e-10 of a 5-km error (measured: 5e-10 on the
    UKF over these 75 samples); 1e-8 leaves room for it and not for a modelling difference."""
    kw = dict(filters_to_run=("ekf", "ukf"), progress=False)
    native = reproduce.reproduce(SHORT, **kw)
    ref = reproduce.reproduce(SHORT, backend="filterpy", **kw)
    for key in ("ekf", "ukf"):
        assert native.estimates[key].info["backend"] == "rust"
        assert ref.estimates[key].info["backend"] == "filterpy"
    cols = ["rms_x_km", "rms_y_km", "rms_z_km", "rms_velocity_m_s", "max_z_km", "nees_inside"]
    np.testing.assert_allclose(native.metrics[cols], ref.metrics[cols], rtol=1e-8, atol=0)
    # Not vacuous: the two runs are separate filter implementations, not one cached estimate.
    assert not np.array_equal(native.estimates["ukf"].x, ref.estimates["ukf"].x)


def test_an_unknown_backend_is_refused_before_any_synthesis():
    with pytest.raises(reproduce.InputError, match="backend.*'matlab'"):
        reproduce.reproduce(SHORT, backend="matlab", progress=False)


def test_the_bounded_ekf_row_is_the_ekf_with_its_certified_bound():
    """The row "ekf:bounded" runs the same EKF as "ekf" (the same numbers to the bit) and adds the
    certified bound on its covariance (`kalman_bound`) and its synthesis time; the bound is
    above the RMS it bounds (a bound on the time mean of tr P_pos, the EKF consistent).
    Asked first, the bounded row runs its own EKF (after "ekf" it reuses that run), so the
    bit-for-bit comparison is of two runs."""
    sc = Scenario.paper(duration=0.2)
    res = reproduce.reproduce(sc, progress=False, filters_to_run=("ekf:bounded", "ekf"))
    table = res.metrics
    assert list(table["label"]) == ["EKF (bounded)", "EKF"]
    assert res.estimates["ekf:bounded"].x is not res.estimates["ekf"].x
    np.testing.assert_array_equal(res.estimates["ekf:bounded"].x, res.estimates["ekf"].x)
    row = table.loc["ekf:bounded"]
    assert row["rms_position_km"] == table.loc["ekf", "rms_position_km"]
    assert row["bound_km"] == res.kalman_bound.bound_km
    assert row["rms_position_km"] < row["bound_km"] < 10 * row["rms_position_km"]
    assert row["synthesis_s"] == res.timings["Kalman bound"] > 0
    assert np.isnan(table.loc["ekf", "bound_km"])


def test_the_mixed_and_sampled_rows_carry_their_certificates():
    """The opt-in rows "h2:mixed" (γ ≤ 2 γ*) and "h2:sampled" (the per-sample gain): each row is
    its design's observer on the truth, with its bound, the mixed design's γ bound in the γ
    column, and its synthesis time; the sampled gain runs per sample at the scenario's Δt
    (as an explicit "sampled" HinfObserver gives it, to the bit)."""
    from cislunar_nav.filters import HinfObserver

    res = reproduce.reproduce(SHORT, progress=False, filters_to_run=("h2:mixed", "h2:sampled"))
    table = res.metrics
    assert list(table["label"]) == ["H2/H∞ (mixed)", "H2 (sampled)"]
    mixed, sampled = res.h2_designs["h2:mixed"], res.h2_designs["h2:sampled"]
    assert table.loc["h2:mixed", "gamma"] == mixed.gamma_bound > 0
    assert np.isnan(table.loc["h2:sampled", "gamma"])
    for key, d in res.h2_designs.items():
        assert table.loc[key, "bound_km"] == d.rms_bound_km
        assert table.loc[key, "synthesis_s"] > 0
    assert sampled.dt == SHORT.dt
    obs = HinfObserver(
        sampled,
        discretization="sampled",
        range_threshold=SHORT.range_threshold,
        clamp_to_box=SHORT.clamp_to_box,
    )
    np.testing.assert_array_equal(res.estimates["h2:sampled"].x, obs.run(res.truth).x)


def test_the_sampled_hinf_row():
    """The opt-in row "hinf:sampled": the paper-weighted H∞ design at the scenario's Δt (box
    polytope, no disk), run per sample, with its γ, the run's ℓ2 ratio under it, and its
    synthesis time."""
    from cislunar_nav.discrete_synthesis import SampledHinfDesign

    res = reproduce.reproduce(SHORT, progress=False, filters_to_run=("hinf:sampled",))
    row = res.metrics.loc["hinf:sampled"]
    d = res.designs["sampled"]
    assert isinstance(d, SampledHinfDesign) and d.dt == SHORT.dt and len(d.vertices) == 32
    assert row["label"] == "H∞ (sampled)" and row["gamma"] == d.gamma
    assert 0 < row["l2_ratio"] < row["gamma"] and row["synthesis_s"] > 0
