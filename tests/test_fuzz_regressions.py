"""Regressions of the fuzzing pass (issue 19): each case crashed, hung, returned nonsense or
raised the wrong exception type before its fix.

Cases that could abort the interpreter or allocate without bound run in a subprocess with a
4 GiB address-space cap, so a regression fails the test instead of killing pytest."""

import re
import textwrap

import numpy as np
import pytest

import cislunar_nav as cn
from cislunar_nav import model, orbits, synthesis

from .isolation import run_python

GOOD = np.array([1.02950089, 0.0, -0.18680810, 0.0, -0.11898000, 0.0])


def run_isolated(body: str) -> str:
    """Runs `body` in a fresh interpreter (4 GiB cap, 60 s): it must print a line starting
    "InputError:" (the caught error's message follows) and exit normally."""
    code = "import cislunar_nav as cn\ntry:\n" + textwrap.indent(textwrap.dedent(body), "    ")
    code += "\nexcept cn.InputError as e:\n    print('InputError:', e)\n"
    p = run_python(code)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    assert p.stdout.startswith("InputError:"), (p.stdout, p.stderr[-2000:])
    return p.stdout


# -- 1. segment counts that overflow r1·r2 ---------------------------------------------------
SEGMENT_CASES = [(2**32, 2**32), (2**63, 2), (2**64 - 1, 2**64 - 1)]


@pytest.mark.parametrize("segments", SEGMENT_CASES)
def test_overflowing_segments_are_input_errors(segments):
    out = run_isolated(
        f"""
        from cislunar_nav import model, orbits, synthesis
        synthesis.synthesize(model.LpvModel.paper(), orbits.PAPER_TABLE_I,
                             polytope="segments", segments={segments!r})
        """
    )
    assert "segments" in out and str(segments[0]) in out


@pytest.mark.parametrize("segments", SEGMENT_CASES)
def test_overflowing_segments_in_the_problem_binding(segments):
    out = run_isolated(
        f"""
        from cislunar_nav import _core, model, orbits
        _core._synthesis_problem(
            model.LpvModel.paper()._spec(), orbits.PAPER_TABLE_I.as_tuple(),
            dict(decay_rate=None, disk_radius=None, gain_bound=None, epsilon=1e-7,
                 polytope="segments", segments={segments!r}, scale=True, decouple=False,
                 max_iter=200, tol=1e-9))
        """
    )
    assert "segments" in out and str(segments[0]) in out


@pytest.mark.parametrize("segments", [(-1, 2), (2, 2**64), (0, 3), (8, 9)])
def test_segments_outside_usize_or_the_limit(segments):
    # Outside usize it was pyo3's OverflowError; 0 and r1·r2 > 64 were already refused.
    with pytest.raises(cn.InputError, match=r"segments .*got"):
        synthesis.synthesize(
            model.LpvModel.paper(),
            orbits.PAPER_TABLE_I,
            polytope="segments",
            segments=segments,
            max_speed=None,
        )


# -- 2. stored output of propagate beyond the 2 GiB cap ------------------------------------
@pytest.mark.parametrize(
    "kwargs, argument",
    [
        ("method='RK4', step=1.0001e-9", "step"),  # passed span/step <= 1e9: 56 GB, abort
        ("method='RK4', step=1e-7, stm=True", "step"),  # 1e7 steps of the 42-state
        ("max_step=1e-7, stm=True, t_span=(0, 10)", "max_step"),  # 9.5 GB over 68 s
        ("max_step=1e-9, method='taylor'", "max_step"),
        ("t_eval=np.linspace(0, 1, 10**7), stm=True", "t_eval"),  # 10⁷ STMs: 6.9 GB
    ],
)
def test_propagate_refuses_outputs_beyond_the_cap(kwargs, argument):
    if "t_span" not in kwargs:
        kwargs += ", t_span=(0, 1)"
    out = run_isolated(
        f"""
        import numpy as np
        x0 = np.array({GOOD.tolist()!r})
        cn.propagate(cn.Cr3bp(), x0, **dict({kwargs}))
        """
    )
    # The message says how much it would take, the cap, and which argument to change.
    assert "GB" in out and "2 GiB" in out and f"`{argument}`" in out, out


def test_outputs_below_the_cap_are_untouched(system, x0):
    # 10⁶ RK4 steps without STM: 112 MB, far below the cap.
    sol = cn.propagate(system, x0, (0, 1e-3), method="RK4", step=1e-9)
    assert sol.success and sol.t.size == 10**6 + 1


# -- 3. generator helpers asked for more values than memory holds ----------------------------
@pytest.mark.parametrize(
    "call", ["_rng_u64(0, 0, 2**40)", "_rng_u64(0, 0, 2**62)", "_rng_normal(0, 0, 2**61)"]
)
def test_rng_helpers_refuse_huge_outputs(call):
    out = run_isolated(f"from cislunar_nav import _core\n_core.{call}")
    assert "`n`" in out and "GB" in out and "2 GiB" in out, out


# -- 4. a loose solver tolerance returned an unstable gain as "Solved" -----------------------
@pytest.mark.parametrize("tol", [1e3, 1.0, 2e-3])
def test_loose_solver_tolerance_is_refused(tol):
    # tol = 1e3 gave "Solved" after 0 iterations, γ = 1.7e-11 and poles at Re ≈ +50.
    with pytest.raises(cn.InputError, match=rf"tol must .*got {tol!r}"):
        synthesis.synthesize(model.LpvModel.paper(), orbits.PAPER_TABLE_I, tol=tol, max_speed=None)


def test_the_loosest_allowed_tolerance_still_certifies():
    d = synthesis.synthesize(model.LpvModel.paper(), orbits.PAPER_TABLE_I, tol=1e-3, max_speed=None)
    assert (d.verify()["max_eig"] < 0).all()


# -- 4b. a tolerance finer than the solver reaches, a bisection finer than a float, a NaN epoch
@pytest.mark.parametrize("tol", [1e-17, 1e-300])
def test_tight_solver_tolerance_is_refused(tol):
    # tol = 1e-17 made Clarabel panic on the noise bound (an eigenvalue routine's `expect`),
    # a PanicException; every LMI binding now takes its tolerance through one check.
    from cislunar_nav.sensing import range_noise as rn

    st = np.stack([np.eye(6), 2 * np.eye(6), np.diag([1.0, 2, 3, 4, 5, 6])])
    with pytest.raises(cn.InputError, match=rf"tol must lie in .*got {tol!r}"):
        rn.full_bound(st, tol=tol)
    with pytest.raises(cn.InputError, match=rf"tol must lie in .*got {tol!r}"):
        synthesis.synthesize(model.LpvModel.paper(), orbits.PAPER_TABLE_I, tol=tol, max_speed=None)


def test_the_tightest_allowed_tolerance_solves_or_says_why():
    # At 1e-12 Clarabel may stop short, but with a status, never a panic.
    from cislunar_nav.sensing import range_noise as rn

    st = np.stack([np.eye(6), 2 * np.eye(6), np.diag([1.0, 2, 3, 4, 5, 6])])
    try:
        bound = rn.full_bound(st, tol=1e-12)
    except cn.SynthesisError:
        return
    assert np.all(np.linalg.eigvalsh(bound - st[1]) > -1e-9)


def test_bisections_finer_than_a_float_are_refused():
    # rel_tol = 1e-17 bisected forever between two neighbouring floats (γ of the H∞ filter;
    # the injection certificate's α had the same loop).
    from cislunar_nav.filters.estimator import EstimatorSettings, smallest_feasible_gamma
    from cislunar_nav.simulation import Scenario, simulate

    sc = Scenario(duration=0.02)
    truth = simulate(sc, seed=1)
    settings = EstimatorSettings(gamma=1e-2)
    with pytest.raises(cn.InputError, match=r"rel_tol must be in \[1e-12, 1\), got 1e-17"):
        smallest_feasible_gamma(truth, settings, rel_tol=1e-17, scenario=sc)
    paper = Scenario.paper()
    d = synthesis.synthesize(model.LpvModel.paper(), paper.box, max_speed=paper.max_speed)
    with pytest.raises(cn.InputError, match="rtol must be finite and at least 1e-12, got 1e-17"):
        cn.filters.smallest_certified_alpha(d, rtol=1e-17)


def test_a_nan_epoch_is_named():
    # min/max over the epochs passed over a NaN, and the SPK reader panicked on it (the states
    # were refused as "epochs [NaN, NaN] outside the ephemeris").
    from cislunar_nav.ephemeris import Ephemeris

    e = Ephemeris()
    x = np.array([[1.1, 0.0, 0.1, 0.0, 0.2, 0.0]] * 2)
    calls = [
        lambda: e.body_states([0.0, np.nan]),
        lambda: e.to_rotating([0.0, np.nan], x),
        lambda: e.to_inertial([0.0, np.nan], x),
        lambda: e.directions_to_rotating([0.0, np.nan], x[:, :3]),
        lambda: e.directions_to_inertial([0.0, np.nan], x[:, :3]),
    ]
    for call in calls:
        with pytest.raises(cn.InputError, match=r"t\[1\] must be finite, got NaN"):
            call()
    # The orbit's samples between patch points (`EphemerisOrbit.states_at`) were not checked.
    from cislunar_nav import _core

    options = {"rtol": 1e-10, "atol": 1e-10, "stm": False, "max_step": float("inf")}
    with pytest.raises(cn.InputError, match=r"t\[1\] must be finite, got NaN"):
        patch_times, ts = np.array([0.0, 0.1]), np.array([0.05, np.nan])
        _core._ephemeris_sample(e._spec(), patch_times, x, ts, options)
    # numpy reads "NaT" as a date; the NaN it gave was refused later as "outside the ephemeris".
    with pytest.raises(cn.InputError, match="epoch 'NaT' is not an ISO 8601 date"):
        Ephemeris(epoch="NaT").body_states([0.0])


# -- 5. strict types for Scenario fields -----------------------------------------------------
@pytest.mark.parametrize(
    "field, value",
    [
        ("clamp_to_box", "no"),  # truthy: meant clamping on
        ("clamp_to_box", "false"),
        ("clamp_to_box", 0),
        ("eta_min_arcsec", "1"),
        ("seed", True),
        ("seed", 1.0),
        ("seed", 2**64),
        ("rtol", True),
        ("mu", "0.01215"),
        ("sun_exclusion_deg", False),
        ("x0", 5),
        ("x0", "abcdef"),
        ("x0", (1.0, 0.0, 0.0, 0.0, "1", 0.0)),
        ("outages", [1, 2]),
        ("outages", [[0.1, True]]),
        ("name", 3),
        ("noise_mode", None),
    ],
)
def test_scenario_field_types_are_strict(field, value):
    from cislunar_nav.simulation import Scenario

    with pytest.raises(cn.InputError, match=rf"'{field}'.*got {re.escape(repr(value))}"):
        Scenario(**{field: value})


def test_scenario_toml_string_boolean_is_refused(tmp_path):
    from cislunar_nav.simulation import Scenario

    p = tmp_path / "s.toml"
    p.write_text('[scenario]\nclamp_to_box = "false"\n', encoding="utf-8")
    with pytest.raises(cn.InputError, match="clamp_to_box"):
        Scenario.load(p)


def test_scenario_accepts_numpy_scalars_unchanged():
    from cislunar_nav.simulation import Scenario

    s = Scenario(clamp_to_box=np.bool_(False), seed=np.int64(3), rtol=np.float64(1e-11), duration=1)
    assert s.clamp_to_box is False and s.seed == 3 and type(s.seed) is int
    assert s == Scenario(clamp_to_box=False, seed=3, rtol=1e-11, duration=1)


def test_scenario_is_checked_by_the_core_when_built():
    """A scenario the core would refuse to run is refused when it is built, with the core's
    message (Scenario(mu=1) used to pass until simulate)."""
    from cislunar_nav.simulation import Scenario

    with pytest.raises(cn.InputError, match=r"scenario field mu must lie in \[1e-12, 0.5\]"):
        Scenario(mu=1)
    with pytest.raises(cn.InputError, match="scenario field noise_mode must be 'additive' or"):
        Scenario(noise_mode="rotate")


# -- 6. InputError instead of ZeroDivisionError, AttributeError, IndexError -----------------
@pytest.mark.parametrize("length, gm", [(1e-300, 1e300), (1e300, 1e-300), (1e200, 1.0)])
def test_units_whose_scales_are_not_representable(length, gm):
    # (1e-300, 1e300): L³ underflows to 0 and the velocity divided by zero; L³ overflows.
    with pytest.raises(cn.InputError, match=r"length_km.*gm_km3_s2"):
        cn.Units(length, gm)


@pytest.mark.parametrize("kwargs", [{"dt_minutes": 0}, {"dt_minutes": -1.0}, {"n_periods": 0}])
def test_paper_nrho_visibility_bad_sampling(kwargs):
    from cislunar_nav import sensing

    ((name, value),) = kwargs.items()
    with pytest.raises(cn.InputError, match=rf"{name}.*got {value!r}"):
        sensing.paper_nrho_visibility(**kwargs)


def test_a_design_that_is_none_is_named():
    from cislunar_nav import trade
    from cislunar_nav.simulation import Scenario

    sc = Scenario(duration=0.01)
    with pytest.raises(cn.InputError, match=r"designs\['d'\].*got None"):
        trade.monte_carlo(sc, ["hinf:d"], 1, designs={"d": None})


@pytest.fixture(scope="module")
def observer():
    from cislunar_nav import filters

    design = synthesis.synthesize(model.LpvModel.paper(), orbits.PAPER_TABLE_I, max_speed=1e5)
    return filters.HinfObserver(design)


@pytest.mark.parametrize(
    "kwargs, name", [({"rho": (1,)}, "rho"), ({"visible": (True,)}, "visible")]
)
def test_observer_step_needs_pairs(observer, kwargs, name):
    y = np.zeros(6)
    y[0] = y[3] = 1.0
    with pytest.raises(cn.InputError, match=rf"{name} must be a pair.*got"):
        observer.step(GOOD, y, 1e-4, **kwargs)


# -- 7. the command line: "error: ..." and exit 2, outputs checked first, all or nothing ----
def _cli(argv, capsys):
    from cislunar_nav import cli

    code = cli.main(argv)
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    "toml, field",
    [
        ("x0 = 5", "x0"),  # TypeError traceback
        ("outages = [1, 2]", "outages"),  # TypeError traceback
        ("eta_min_arcsec = 0.0\neta_max_arcsec = 0.0", "status"),  # uncaught SynthesisError
    ],
)
def test_cli_bad_scenario_is_an_error_line(tmp_path, capsys, toml, field):
    cfg = tmp_path / "s.toml"
    cfg.write_text(f"[scenario]\nduration = 0.01\n{toml}\n", encoding="utf-8")
    code, err = _cli(
        ["reproduce", "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet"], capsys
    )
    assert code == 2 and err.startswith("error: ") and field in err, err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["reproduce", "stress"])
def test_cli_seed_beyond_u64(tmp_path, capsys, command):
    # OverflowError traceback at the Rust boundary.
    argv = [command, "--seed", "99999999999999999999999", "--out", str(tmp_path / "o")]
    code, err = _cli([*argv, "--duration", "0.01", "--quiet"], capsys)
    assert code == 2 and err.startswith("error: ") and "seed" in err, err


def test_cli_sweep_seed_beyond_u64(tmp_path, capsys):
    cfg = tmp_path / "w.toml"
    cfg.write_text(
        '[scenario]\nduration = 0.01\n[sweep]\nfilters = ["ekf"]\nn_runs = 1\n'
        "[sweep.grid]\neta_max_arcsec = [500.0]\n",
        encoding="utf-8",
    )
    code, err = _cli(
        ["sweep", str(cfg), "--seed", str(2**64), "--out", str(tmp_path / "x.parquet")], capsys
    )
    assert code == 2 and err.startswith("error: ") and "seed" in err, err


def _never(*args, **kwargs):
    raise AssertionError("computed although the output path is unusable")


def test_cli_refuses_an_empty_out(tmp_path, capsys, monkeypatch):
    # `reproduce --out ""` exited 0 and wrote errors.png etc. into the current directory.
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(synthesis, "synthesize", _never)
    code, err = _cli(["reproduce", "--out", "", "--duration", "0.01", "--quiet"], capsys)
    assert code == 2 and err.startswith("error: ") and "out" in err, err
    assert list(tmp_path.iterdir()) == []


def test_cli_checks_output_paths_before_computing(tmp_path, capsys, monkeypatch):
    from cislunar_nav import _core, robustness

    monkeypatch.setattr(synthesis, "synthesize", _never)
    monkeypatch.setattr(robustness, "stress_suite", _never)
    monkeypatch.setattr(_core, "_monte_carlo", _never)
    cfg = tmp_path / "w.toml"
    cfg.write_text(
        '[sweep]\nfilters = ["ekf"]\nn_runs = 1\n[sweep.grid]\neta_max_arcsec = [500.0]\n',
        encoding="utf-8",
    )
    a_file = tmp_path / "a_file"
    a_file.write_text("x", encoding="utf-8")
    cases = [
        ["sweep", str(cfg), "--out", "/proc/nope/x.parquet"],
        ["sweep", str(cfg), "--out", str(tmp_path)],  # a directory, not a file
        ["sweep", str(cfg), "--out", ""],
        ["stress", "--runs", "1", "--out", str(a_file / "sub")],
        ["stress", "--runs", "1", "--out", ""],
        ["reproduce", "--out", str(a_file)],
    ]
    for argv in cases:
        code, err = _cli([*argv, "--quiet"], capsys)
        assert code == 2 and err.startswith("error: ") and "out" in err, (argv, err)


def test_reproduce_writes_all_or_nothing(tmp_path, monkeypatch):
    from cislunar_nav import reproduce
    from cislunar_nav.simulation import Scenario

    res = reproduce.reproduce(Scenario(duration=0.01), filters_to_run=("H∞ paper",), progress=False)
    out = tmp_path / "out"

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(Scenario, "save", fail)  # the last of the three files
    with pytest.raises(OSError, match="disk full"):
        reproduce.write_outputs(res, out)
    assert list(out.iterdir()) == []  # no figure, no metrics, no temporary left behind
    monkeypatch.undo()
    paths = reproduce.write_outputs(res, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths.values())


def test_stress_writes_all_or_nothing(tmp_path, monkeypatch):
    from cislunar_nav import robustness

    result = robustness.stress_suite(["nominal"], 1, duration=0.01)
    out = tmp_path / "out"

    def fail(*args, **kwargs):
        raise OSError("disk full")

    # The figure comes last (the suite lives in robustness/suite.py).
    monkeypatch.setattr(robustness.suite, "plot_stress", fail)
    with pytest.raises(OSError, match="disk full"):
        robustness.write_stress(result, out)
    assert list(out.iterdir()) == []
    monkeypatch.undo()
    paths = robustness.write_stress(result, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths.values())
