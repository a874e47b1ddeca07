"""The Monte Carlo study (`cislunar_nav.trade`) against single runs of the Python pipeline."""

import numpy as np
import pandas as pd
import pytest

from cislunar_nav import analysis, filters, model, synthesis, trade
from cislunar_nav.simulation import Scenario, simulate

SHORT = Scenario.paper(duration=0.01)
NAMES = ["hinf:paper", "ekf", "ukf"]


@pytest.fixture(scope="module")
def design():
    return synthesis.synthesize(model.LpvModel.paper(), SHORT.box, max_speed=SHORT.max_speed)


@pytest.fixture(scope="module")
def study(design):
    return trade.monte_carlo(SHORT, NAMES, 3, designs={"paper": design}, keep_errors=True)


def test_table_shape_and_thread_count_independence(design, study):
    df, errors = study
    assert list(df.columns[:3]) == ["run", "filter", "label"]
    assert list(df.columns[3:]) == trade.COLUMNS
    assert list(df["run"]) == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert list(df["filter"]) == NAMES * 3
    assert errors.shape == (3, 3, SHORT.n_samples, 6)
    assert not df["diverged"].any()
    # The observer has no covariance; the Kalman filters' NEES fractions are fractions.
    assert df.loc[df["filter"] == "hinf:paper", "nees_mean"].isna().all()
    kf = df[df["filter"] != "hinf:paper"]
    assert ((kf["nees_inside"] >= 0) & (kf["nees_inside"] <= 1)).all()
    one, e1 = trade.monte_carlo(
        SHORT, NAMES, 3, designs={"paper": design}, n_threads=1, keep_errors=True
    )
    two, e2 = trade.monte_carlo(
        SHORT, NAMES, 3, designs={"paper": design}, n_threads=2, keep_errors=True
    )
    pd.testing.assert_frame_equal(one, two, check_exact=True)
    pd.testing.assert_frame_equal(one, df, check_exact=True)
    np.testing.assert_array_equal(e1, e2)
    assert isinstance(trade.monte_carlo(SHORT, ["ekf"], 1), pd.DataFrame)


@pytest.mark.parametrize("k", [0, 2])
def test_run_k_equals_a_single_python_run(design, study, k):
    df, errors = study
    truth = simulate(SHORT, run=k)
    estimates = [
        filters.HinfObserver(design).run(truth),
        filters.ekf(truth, backend="rust"),
        filters.ukf(truth, backend="rust"),
    ]
    for j, (name, est) in enumerate(zip(NAMES, estimates, strict=True)):
        ev = analysis.evaluate(truth, est)
        row = df[(df["run"] == k) & (df["filter"] == name)].iloc[0]
        rms = row[[f"rms_{a}" for a in analysis.AXES]].to_numpy(float)
        mx = row[[f"max_{a}" for a in analysis.AXES]].to_numpy(float)
        np.testing.assert_allclose(rms, ev.rms, rtol=1e-12, atol=0)
        np.testing.assert_allclose(mx, ev.max_abs, rtol=1e-12, atol=0)
        np.testing.assert_allclose(errors[k, j], ev.error, rtol=1e-12, atol=1e-18)
        if ev.nees is None:
            assert np.isnan(row["nees_mean"]) and np.isnan(row["nees_inside"])
        else:
            assert row["nees_mean"] == pytest.approx(float(np.mean(ev.nees)), rel=1e-10)
            assert row["nees_inside"] == ev.nees_inside
        # The study's divergence criterion, recomputed.
        pos = np.linalg.norm(ev.error[:, :3], axis=1)
        assert row["diverged"] == bool(pos.max() > 1e-2)


def test_drawn_initial_errors(design):
    """``initial_error="drawn"``: with sample 0 hidden the estimate there is the prior, so
    errors[:, :, 0] is the drawn x̃(0). The same draw for every filter of a run, a different
    one per run, covariance P0 (400 draws: the sample variance's relative standard error is
    √(2/400) = 7 %, bound 30 %), and each run's filters equal their single runs from that
    x̂(0) (so the draw is applied as x̂(0) = x(0) − x̃)."""
    sc = SHORT.replace(duration=3 * SHORT.dt, outages=((0.0, 0.5 * SHORT.dt),))
    df, e = trade.monte_carlo(
        sc, NAMES, 400, designs={"paper": design}, keep_errors=True, initial_error="drawn"
    )
    x0 = e[:, 1, 0]
    np.testing.assert_array_equal(e[:, 2, 0], x0)
    assert np.unique(x0[:, 0]).size == 400
    P0 = filters.default_P0(sc)
    rel = np.diag(np.cov(x0.T)) / np.diag(P0)
    assert np.all(np.abs(rel - 1) < 0.3), rel
    assert np.all(np.abs(x0.mean(axis=0)) < 4 * np.sqrt(np.diag(P0) / 400))
    truth = simulate(sc, run=7)
    est = filters.ekf(truth, backend="rust", x0=truth.states[0] - x0[7])
    np.testing.assert_allclose(e[7, 1], truth.states - est.x, rtol=0, atol=1e-18)
    fixed, ef = trade.monte_carlo(sc, ["ekf"], 2, keep_errors=True)
    # x(0) − (x(0) − x̃(0)) rounds at the ulp of |x(0)| ≈ 1: 2.2e-16.
    np.testing.assert_allclose(ef[:, 0, 0], np.tile(sc.x0_error, (2, 1)), rtol=0, atol=4.5e-16)
    with pytest.raises(ValueError, match="initial_error must be 'fixed' or 'drawn'"):
        trade.monte_carlo(sc, ["ekf"], 1, initial_error="random")


def test_progress_bar_gives_the_same_study(design, study, caplog):
    """With progress the runs go in chunks of run indices: the same rows and errors exactly."""
    caplog.set_level("INFO", logger="cislunar_nav.progress")
    df, errors = study
    df2, e2 = trade.monte_carlo(
        SHORT, NAMES, 3, designs={"paper": design}, keep_errors=True, progress=True, n_threads=1
    )
    pd.testing.assert_frame_equal(df2, df)
    np.testing.assert_array_equal(e2, errors)
    assert any(r.getMessage().startswith("monte_carlo: 3/3 runs") for r in caplog.records)
    only = trade.monte_carlo(SHORT, ["ekf"], 3, progress=True, first_run=2)
    assert list(only["run"]) == [2, 3, 4]


def test_progress_chunks_are_whole_groups_per_thread():
    """Up to about 50 chunks, each a multiple of the threads, and of a lockstep group of 8
    runs for every thread when the study has runs enough for one."""
    from cislunar_nav.trade.study import _progress_chunk

    assert _progress_chunk(1000, 2) == 32  # 32 chunks, 2 groups of 8 per thread
    assert _progress_chunk(48, 2) == 16  # 3 chunks, one group of 8 per thread
    assert _progress_chunk(10_000, 2) == 208  # 49 chunks
    assert _progress_chunk(3, 1) == 1
    assert _progress_chunk(100, 16) == 16  # fewer runs than 16 groups: 7 chunks
    assert _progress_chunk(1000, 128) == 128


def test_a_tight_threshold_flags_divergence():
    df = trade.monte_carlo(SHORT, ["ekf"], 1, divergence_threshold=1e-9)
    assert df["diverged"].all()


def test_bad_input_names_the_argument(design):
    with pytest.raises(ValueError, match="n_runs"):
        trade.monte_carlo(SHORT, ["ekf"], 0)
    with pytest.raises(ValueError, match="'kf'"):
        trade.monte_carlo(SHORT, ["kf"], 1)
    with pytest.raises(ValueError, match="hinf:nope"):
        trade.monte_carlo(SHORT, ["hinf:nope"], 1, designs={"paper": design})
    with pytest.raises(ValueError, match="filters"):
        trade.monte_carlo(SHORT, [], 1)
    with pytest.raises(ValueError, match="unique"):
        trade.monte_carlo(SHORT, ["ekf", "ekf"], 1)
    with pytest.raises(ValueError, match="n_threads"):
        trade.monte_carlo(SHORT, ["ekf"], 1, n_threads=0)


def test_decimated_float32_histories_and_what_they_cost(design, study):
    """Kept histories are the full ones sliced and cast, the metrics are unchanged, and
    `study_memory` states their size exactly before the study runs."""
    df, errors = study
    for every, dtype in [(1, "float32"), (7, "float64"), (7, "float32")]:
        cost = trade.study_memory(
            SHORT, NAMES, 3, keep_errors=True, errors_every=every, errors_dtype=dtype
        )
        got_df, got = trade.monte_carlo(
            SHORT,
            NAMES,
            3,
            designs={"paper": design},
            keep_errors=True,
            errors_every=every,
            errors_dtype=dtype,
        )
        pd.testing.assert_frame_equal(got_df, df, check_exact=True)
        assert got.dtype == np.dtype(dtype)
        np.testing.assert_array_equal(got, errors[:, :, ::every].astype(dtype))
        assert cost["errors"] == got.nbytes
        ds = trade.errors_dataset(got, SHORT, NAMES, errors_every=every)
        np.testing.assert_array_equal(ds["t"], np.arange(SHORT.n_samples)[::every] * SHORT.dt)
    assert trade.study_memory(SHORT, NAMES, 3)["errors"] == 0
    # The figure: 1 000 runs of 3 TU with full float64 histories, 5.4 GB per filter,
    # against 0.27 GB kept every 10th sample in float32.
    full = Scenario.paper()
    assert trade.study_memory(full, ["ekf"], 1000, keep_errors=True)["errors"] == (
        1000 * full.n_samples * 6 * 8
    )
    small = trade.study_memory(
        full, ["ekf"], 1000, keep_errors=True, errors_every=10, errors_dtype="float32"
    )
    assert small["errors"] == 1000 * -(-full.n_samples // 10) * 6 * 4

    # In flight: one lockstep group of up to 8 runs per thread (src/trade.rs `group_size`),
    # fewer for long runs, whose truths are large (256 MiB per group).
    def in_flight(sc: Scenario, n_runs: int, threads: int) -> float:
        one = trade.study_memory(sc, ["ekf"], 1, n_threads=1)["working set"]
        return trade.study_memory(sc, ["ekf"], n_runs, n_threads=threads)["working set"] / one

    assert in_flight(full, 1000, 2) == 16
    assert in_flight(full, 40, 2) == 14
    assert in_flight(full, 3, 2) == 3
    assert in_flight(full.replace(duration=30.0), 1000, 2) == 2
    assert in_flight(full, 1000, 64) == 64
    with pytest.raises(ValueError, match="n_threads"):
        trade.study_memory(full, ["ekf"], 1, n_threads=-1)
    with pytest.raises(ValueError, match="errors_every"):
        trade.monte_carlo(SHORT, ["ekf"], 1, keep_errors=True, errors_every=0)
    with pytest.raises(ValueError, match="errors_dtype.*float16"):
        trade.monte_carlo(SHORT, ["ekf"], 1, keep_errors=True, errors_dtype="float16")
    with pytest.raises(ValueError, match="errors_dtype"):
        trade.study_memory(SHORT, ["ekf"], 1, errors_dtype="half")
