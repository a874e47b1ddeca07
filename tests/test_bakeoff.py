"""The bake-off (`cislunar_nav.robustness.bakeoff`) against its parts: the stress suite's rows
for the filters they share, `trade.monte_carlo` for the estimators, and the same table on 1 and
2 threads."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cislunar_nav import InputError, analysis, cli, model, robustness, synthesis
from cislunar_nav.simulation import Scenario

CASES = ["nominal", "student_t"]
DURATION = 0.02
# Every estimator of the default bake-off, so that each of its rows is checked on 1 and 2
# threads.
NAMES = ["hinf:paper", "hinf:paper+bounded", *robustness.ESTIMATORS]
KEY = ["case", "filter", "runs", "rms_pos_km", "max_pos_km", "diverged", "ratio_pos"]


@pytest.fixture(scope="module")
def design():
    sc = Scenario.paper()
    return synthesis.synthesize(model.LpvModel.paper(), sc.box, max_speed=sc.max_speed)


@pytest.fixture(scope="module")
def result(design):
    return robustness.bakeoff(
        NAMES, CASES, 3, designs=_designs(design), duration=DURATION, seed=2, n_threads=2
    )


def _designs(design):
    return {"paper": design, "paper+bounded": robustness.bounded_observer(design)}


def test_rows_are_the_stress_suites_and_reproduce_on_one_thread(result, design):
    t = result.table
    assert list(t["case"]) == [c for c in CASES for _ in NAMES]
    assert list(t["filter"]) == NAMES * len(CASES)
    assert list(t["label"]) == [robustness.label(n) for n in NAMES] * len(CASES)
    # The filters the stress suite also runs give its rows exactly (same runs, same bounds:
    # both compare Student-t bearings with their own floor, below the Gaussian-equivalent one).
    st = robustness.stress_suite(CASES, 3, duration=DURATION, seed=2).table
    for f in ("hinf:paper", "ekf"):
        a = t[t["filter"] == f].reset_index(drop=True)
        b = st[st["filter"] == f].reset_index(drop=True)
        pd.testing.assert_frame_equal(a[KEY], b[KEY])
    sc = Scenario.stress("student_t", duration=DURATION, seed=2)
    gauss = sc.units.length_to_km(np.sqrt(np.mean(analysis.pcrlb(sc).position ** 2)))
    floor = st[st["case"] == "student_t"]["pcrlb_pos_km"].iloc[0]
    assert floor < 0.9 * gauss
    np.testing.assert_allclose(t["ratio_pos"], t["rms_pos_km"] / t["pcrlb_pos_km"], rtol=1e-12)
    again = robustness.bakeoff(
        NAMES,
        CASES,
        3,
        designs=_designs(design),
        duration=DURATION,
        seed=2,
        n_threads=1,
        cost=False,
    )
    pd.testing.assert_frame_equal(again.table, t)
    pd.testing.assert_frame_equal(again.runs, result.runs)
    # Another seed is another study (the comparison above can fail).
    other = robustness.bakeoff(
        ["ekf"],
        ["nominal"],
        3,
        designs={"paper": design},
        duration=DURATION,
        seed=3,
        cost=False,
    )
    assert other.table["rms_pos_km"].iloc[0] != t["rms_pos_km"].iloc[1]


def test_designs_are_taken_by_name_and_costs_are_against_the_ekf(result, design):
    r = robustness.bakeoff(
        None, ["nominal"], 1, designs={"a": design, "b": design}, duration=0.005, cost=False
    )
    names = list(r.table["filter"])
    assert names[:2] == ["hinf:a", "hinf:b"]
    assert list(r.table["label"])[:2] == ["H∞ (a)", "H∞ (b)"]
    assert len(names) == 2 + len(robustness.ESTIMATORS)
    a, b = (r.table[r.table["filter"] == n].iloc[0] for n in ("hinf:a", "hinf:b"))
    assert a["rms_pos_km"] == b["rms_pos_km"]
    c = result.cost.set_index("filter")
    assert c.loc["ekf", "cost_vs_ekf"] == 1.0 and c.loc["ekf", "label"] == "EKF"
    assert (c["us_per_sample"] > 0).all() and len(c) == len(NAMES)


def test_write_and_plot(result, tmp_path):
    paths = robustness.write_bakeoff(result, tmp_path / "out")
    assert sorted(p.name for p in paths.values()) == sorted(
        ["bakeoff.csv", "bakeoff_cost.csv", "bakeoff.md", "bakeoff_runs.csv", "bakeoff.png"]
    )
    md = paths["markdown"].read_text(encoding="utf-8")
    assert "| estimator | nominal | student_t |" in md and "µs per sample" in md
    back = pd.read_csv(paths["table"])
    np.testing.assert_allclose(back["ratio_pos"], result.table["ratio_pos"], rtol=1e-12)
    fig = robustness.plot_bakeoff(result)
    im = fig.axes[0].images[0]
    assert type(im.norm).__name__ == "LogNorm"
    assert im.get_array().shape == (len(NAMES), len(CASES))


def test_bad_bakeoffs_are_input_errors(design):
    with pytest.raises(InputError):
        robustness.bakeoff([], ["nominal"], 1, designs={"paper": design})
    with pytest.raises(InputError, match="names no estimator"):
        robustness.bakeoff(["est:nope"], ["nominal"], 1, designs={"paper": design}, cost=False)
    with pytest.raises(InputError):
        robustness.bakeoff(["ekf"], ["sunburn"], 1, designs={"paper": design})


def test_cli_bakeoff(tmp_path, capsys):
    out = tmp_path / "b"
    code = cli.main(
        [
            "bakeoff",
            "--runs",
            "1",
            "--duration",
            "0.005",
            "--cases",
            "nominal",
            "--estimators",
            "ekf,est:ekf+dmc",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    assert (out / "bakeoff.md").exists() and (out / "bakeoff.png").exists()
    assert "EKF+DMC" in capsys.readouterr().out
    assert cli.main(["bakeoff", "--runs", "0", "--out", str(out)]) == 2


def test_no_robust_estimator_diverges_under_student_t_bearings(design):
    """The issue's check: the Student-t case (ν = 3), 20 runs of 3 TU, seed 0. Every estimator
    with a robust update (and the bounded H∞ observer) stays below the divergence threshold in
    every run; the paper's linear observer, on the same runs, crosses it (25 %, README)."""
    names = [
        "hinf:paper",
        "hinf:paper+bounded",
        "est:ekf+huber",
        "est:ekf+student_t",
        "est:ekf+gate",
        "est:ekf+dmc+student_t",
    ]
    r = robustness.bakeoff(names, ["student_t"], 20, designs=_designs(design), cost=False)
    div = r.table.set_index("filter")["diverged"]
    assert div["hinf:paper"] > 0
    assert (div.drop("hinf:paper") == 0).all(), div


def test_runs_per_case():
    # A mapping gives each case its count; a case's rows are those of a call with that count
    # alone (its runs are streams (seed, run) whatever the other cases do).
    kw = dict(duration=0.005, seed=3, cost=False)
    r = robustness.bakeoff(["ekf"], ["nominal", "srp"], {"nominal": 2, "srp": 1}, **kw)
    assert dict(zip(r.table["case"], r.table["runs"], strict=True)) == {"nominal": 2, "srp": 1}
    alone = robustness.bakeoff(["ekf"], ["srp"], 1, **kw).table
    assert r.table[r.table["case"] == "srp"].reset_index(drop=True).equals(alone)
    assert r.n_runs == {"nominal": 2, "srp": 1}
    with pytest.raises(InputError, match="every case"):
        robustness.bakeoff(["ekf"], ["nominal", "srp"], {"nominal": 2}, **kw)
    with pytest.raises(InputError, match=r"n_runs\['srp'\]"):
        robustness.bakeoff(["ekf"], ["nominal", "srp"], {"nominal": 2, "srp": 0}, **kw)
