"""The benchmarks of `make bench` (benchmarks/, outside the package) still run: a short run of
each cheap section reports the rows the README quotes. Times are never asserted."""

from benchmarks import filters, orbits, sensing


def test_orbit_benchmark_reports_its_rows():
    rows = orbits.run(repeats=1, n_members=40)
    assert rows and all({"name", "seconds"} <= set(r) for r in rows)


def test_sensing_benchmark_reports_its_rows():
    rows = sensing.run(n=2000, repeat=1)
    assert {r["name"] for r in rows} >= {"sensing.measurement + solve_ranges"}
    assert all({"seconds", "ns_per_sample"} <= set(r) for r in rows)


def test_estimator_benchmark_reports_every_estimator_against_the_ekf():
    rows = filters.estimators(duration=0.002, repeats=1)
    ekf = [r for r in rows if r["estimator"] == "EKF"]
    assert len(ekf) == 1 and ekf[0]["vs EKF"] == 1.0
    names = {r["estimator"] for r in rows}
    assert {"EKF+DMC", "ext. H∞", "EKF+huber", "UKF+DMC", "H∞ (paper+bounded)"} <= names


def test_ephemeris_benchmark_reports_its_rows():
    from benchmarks import ephemeris

    rows = ephemeris.run(duration=0.01, repeat=1)
    assert {r["name"] for r in rows} >= {"truth.cr3bp", "truth.ephemeris"}
    assert all({"seconds", "us_per_sample"} <= set(r) for r in rows)


def test_budget_reports_each_part_and_the_parts_add_up():
    from benchmarks import budget

    rows = budget.run(duration=0.002, repeats=1, runs=1, full_truth=False)
    items = {r["item"]: r["ns per sample"] for r in rows}
    assert "truth (simulate)" in items and "estimator EKF" in items
    # A row per estimator of the package, each timed in the core with its metrics.
    labels = [f"estimator {budget._label(k)}" for k in budget.ESTIMATORS]
    assert len(set(labels)) == len(budget.ESTIMATORS) >= 14
    assert all(items[lab] > 0 for lab in labels)
    assert "estimator H2 (certified)" in labels and "estimator EKF+IMM" in labels
    # The flight is the truth minus its measurement share, by construction of the table.
    flight = items["  of which flight between samples"]
    assert flight == items["truth (simulate)"] - items["  of which measurement + range solve"]
    # The study's phases are each measured in the core (none inferred by subtraction): all
    # present and not negative, and their sum is the sum of the rows above it.
    phases = ["  truth", "  hinf:paper with its metrics", "  ekf with its metrics"]
    phases.append("  bookkeeping (visibility, x̂(0), results)")
    assert all(items[p] >= 0 for p in phases) and items["  truth"] > 0
    assert items["    of which metrics"] >= 0
    total = items["  sum of the phases"]
    assert abs(total - sum(items[p] for p in phases)) <= 1e-9 * total
    assert items["study H∞ + EKF, one thread (measured)"] > 0


def test_budget_truth_error_is_within_the_issue_bound():
    """The truth (one DOP853 step per 10-s sample at 1e-12) against the Taylor method at
    1e-14 over the full 3 TU, every sample: 1.9e-13 DU measured, the issue's bound is
    1e-10 DU."""
    from benchmarks import budget

    err = budget.truth_error()
    assert 0 < err < 1e-10


def test_cluster_projection_counts_waves_of_chunks():
    from benchmarks import cluster

    # 1 000 chunks of 100 runs: 500 waves on 2 workers, 16 (not 15.6) on 64.
    rows = cluster.projection(0.5, 0.01, 100_000, 100, (2, 64))
    assert [r["value"] for r in rows] == [500 * (100 * 0.5 + 0.01), 16 * (100 * 0.5 + 0.01)]
