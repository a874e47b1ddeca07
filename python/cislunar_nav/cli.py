"""Command line: ``cislunar-nav``.

``cislunar-nav reproduce`` runs the paper's navigation scenario end to end (the main job, see
`cislunar_nav.reproduce`). ``cislunar-nav propagate`` propagates the paper's NRHO state and
prints its y = 0 crossings, the Jacobi constant drift and the time taken.
``cislunar-nav sweep CONFIG --out FILE [--scheduler ADDRESS] [--runs N]`` runs the parameter
sweep of a TOML file (`cislunar_nav.trade.sweep`, see `load_sweep_config`) and writes it as
Parquet. ``cislunar-nav stress --runs N --out DIR`` runs the stress suite
(`cislunar_nav.robustness.stress_suite`) and writes its table and figure;
``cislunar-nav bakeoff --runs N --out DIR`` runs every estimator in every case
(`cislunar_nav.robustness.bakeoff`).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from typing import Any

import pandas as pd

from ._cli_propagate import add_propagate_parser
from ._core import (
    ConvergenceError,
    InputError,
    IntegrationError,
    SolverError,
    SynthesisError,
)
from ._outputs import output_dir
from .filters import kalman

#: What `main` reports as "error: ..." with exit code 2 instead of a traceback: bad input
#: (InputError is a ValueError), files, an int too large for the core (OverflowError), and
#: the package's numerical failures. A SweepError is the sweep command's own (exit 1).
PACKAGE_ERRORS = (
    ValueError,
    OSError,
    OverflowError,
    ConvergenceError,
    IntegrationError,
    SolverError,
    SynthesisError,
)


def _reproduce_cmd(args: argparse.Namespace) -> int:
    from .filter_names import label
    from .reproduce import reproduce
    from .simulation import Scenario

    sc = Scenario.load(args.config) if args.config else Scenario.paper()
    if args.duration is not None:
        sc = sc.replace(duration=args.duration)
    chosen = _names(args.filters)
    res = reproduce(
        sc,
        seed=args.seed,
        out=args.out,
        progress=not args.quiet,
        backend=args.backend,
        **({"filters_to_run": tuple(chosen)} if chosen else {}),
    )
    units = sc.units
    print(
        f"\n{sc.name} scenario: {len(res.truth)} samples every {sc.dt_seconds:g} s over "
        f"{sc.duration:g} TU ({units.time_to_days(sc.duration):.2f} days), seed {res.truth.seed}"
    )
    for name, d in res.designs.items():
        print(
            f"{label('hinf:' + name):10s}: gamma = {d.gamma:.4e} (certified L2 gain w -> "
            "position error), "
            f"solver {d.status} in {d.iterations} iterations, {d.solve_time * 1e3:.0f} ms"
        )
    cols = {
        "rms_x_km": "RMS x [km]",
        "rms_y_km": "RMS y [km]",
        "rms_z_km": "RMS z [km]",
        "rms_position_km": "RMS |pos| [km]",
        "max_z_km": "max z [km]",
        "rms_velocity_m_s": "RMS |vel| [m/s]",
        "nees_inside": "NEES in 95%",
        "gamma": "gamma",
        "l2_ratio": "|z|2/|w|2",
        # The certified designs' bounds (RMS position, or √ mean tr P̄_pos for the bounded EKF).
        "bound_km": "bound [km]",
    }
    # People read the labels ("H∞ (paper)"); metrics.csv keeps the keys beside them.
    shown = res.metrics.set_index("label").rename_axis("filter")
    table = shown[[c for c in cols if c in shown]].rename(columns=cols)
    pd.set_option("display.width", 200)
    print()
    print(table.to_string(float_format=lambda v: f"{v:.4g}", na_rep="-"))
    print(f"(1 DU = {units.length_km:.0f} km; every column of every filter is in metrics.csv)")
    print("\ntimes [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in res.timings.items()))
    if args.out:
        print(f"wrote {args.out}/errors.png, metrics.csv, scenario.toml")
    return 0


#: Keys of a sweep file's [sweep] table.
SWEEP_KEYS = (
    "grid",
    "filters",
    "n_runs",
    "seed",
    "chunk_runs",
    "divergence_threshold",
    "initial_error",
)


def load_sweep_config(path: str) -> dict[str, Any]:
    """Read a sweep file: the arguments of `trade.sweep`.

    The TOML file has a ``[scenario]`` table (as `Scenario.load` reads it; default the
    paper's scenario), a ``[sweep]`` table with ``filters``, ``n_runs`` and optional ``seed``,
    ``chunk_runs``, ``divergence_threshold`` and ``initial_error``, a ``[sweep.grid]`` table of
    key = [values], and an optional ``[designs]`` table of name = weights preset ("paper",
    "noise" or "model"): the design of ``"hinf:<name>"``, synthesized for each grid point
    (`trade.synthesize_per_point`). See ``examples/sweep_eta.toml``.
    """
    from .simulation import Scenario, tomllib
    from .trade import synthesize_per_point

    with open(path, "rb") as f:
        data = tomllib.load(f)
    unknown = sorted(set(data) - {"scenario", "sweep", "designs"})
    if unknown:
        raise InputError(f"{path}: unknown table(s) {unknown} (expected scenario, sweep, designs)")
    sc = Scenario.from_dict(data.get("scenario", {}))
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise InputError(f"{path}: no [sweep] table")
    unknown = sorted(set(sw) - set(SWEEP_KEYS))
    if unknown:
        raise InputError(f"{path}: unknown key(s) {unknown} in [sweep] (expected {SWEEP_KEYS})")
    for key in ("grid", "filters", "n_runs"):
        if key not in sw:
            raise InputError(f"{path}: [sweep] needs {key!r}")
    if not isinstance(sw["grid"], dict):
        raise InputError(f"{path}: [sweep] grid must be a table of key = [values]")
    if not isinstance(sw["filters"], list) or not all(isinstance(f, str) for f in sw["filters"]):
        raise InputError(f"{path}: [sweep] filters must be a list of filter names")
    if not isinstance(data.get("designs", {}), dict):
        raise InputError(f"{path}: [designs] must be a table of name = weights preset")
    designs = {}
    for name, preset in data.get("designs", {}).items():
        if not isinstance(preset, str):
            raise InputError(f"{path}: [designs] {name} must be a weights preset name")
        designs[name] = synthesize_per_point(preset)
    return {"scenario": sc, "designs": designs, **sw}


def _sweep_cmd(args: argparse.Namespace) -> int:
    from .trade import SweepError, summary, sweep

    cfg = load_sweep_config(args.config)
    if args.runs is not None:
        cfg["n_runs"] = args.runs
    if args.seed is not None:
        cfg["seed"] = args.seed
    client = None
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover
            print(
                "error: --scheduler needs Dask: pip install 'cislunar_nav[dask]'", file=sys.stderr
            )
            return 2
        client = Client(args.scheduler)
    start = time.perf_counter()
    try:
        df = sweep(
            cfg.pop("scenario"),
            cfg.pop("grid"),
            cfg.pop("filters"),
            cfg.pop("n_runs"),
            client=client,
            progress=False if args.quiet else None,
            out=args.out,
            **cfg,
        )
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    finally:
        if client is not None:
            client.close()
    elapsed = time.perf_counter() - start
    pd.set_option("display.width", 200)
    print(summary(df).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"\n{len(df)} rows in {elapsed:.2f} s; wrote {args.out}")
    return 0


def _names(v: str | None) -> list[str] | None:
    """A comma-separated list of names from the command line (None: all)."""
    return None if v is None else [c.strip() for c in v.split(",") if c.strip()]


def _print_suite(result: Any, args: argparse.Namespace, elapsed: float, paths: dict) -> None:
    """The table of a stress suite or bake-off (and its costs), and what was written."""
    pd.set_option("display.width", 200)
    cols = ["case", "label", "rms_pos_km", "max_pos_km", "diverged", "pcrlb_pos_km", "ratio_pos"]
    shown = result.table[cols].rename(columns={"label": "filter"})  # people read the label
    print(shown.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if hasattr(result, "cost"):
        print(result.cost.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(
        f"\n{len(result.table)} rows ({args.runs} runs of {result.duration:g} TU per case, seed "
        f"{args.seed}) in {elapsed:.1f} s; wrote {', '.join(str(p) for p in paths.values())}"
    )


def _stress_cmd(args: argparse.Namespace) -> int:
    from .robustness import stress_suite, write_stress

    cases = _names(args.cases)
    if args.runs < 1:
        raise InputError(f"--runs must be at least 1, got {args.runs}")
    output_dir(args.out)  # before the suite runs, not after it
    start = time.perf_counter()
    result = stress_suite(
        cases,
        args.runs,
        duration=args.duration,
        seed=args.seed,
        n_threads=args.threads,
        initial_error=args.initial_error,
        progress=not args.quiet,
    )
    elapsed = time.perf_counter() - start
    _print_suite(result, args, elapsed, write_stress(result, args.out))
    return 0


def _bakeoff_cmd(args: argparse.Namespace) -> int:
    from .robustness import bakeoff, write_bakeoff

    if args.runs < 1:
        raise InputError(f"--runs must be at least 1, got {args.runs}")
    output_dir(args.out)  # before the bake-off runs, not after it
    start = time.perf_counter()
    result = bakeoff(
        _names(args.estimators),
        _names(args.cases),
        args.runs,
        duration=args.duration,
        seed=args.seed,
        n_threads=args.threads,
        initial_error=args.initial_error,
        progress=not args.quiet,
    )
    elapsed = time.perf_counter() - start
    _print_suite(result, args, elapsed, write_bakeoff(result, args.out))
    return 0


def _suite_args(st: argparse.ArgumentParser, out: str) -> None:
    """The arguments `stress` and `bakeoff` share."""
    st.add_argument("--runs", type=int, default=20, help="runs per case (default 20)")
    st.add_argument("--out", default=out, help=f"output directory (default: {out})")
    st.add_argument("--duration", type=float, default=None, help="TU per run (default 3)")
    from .simulation import Scenario

    st.add_argument(
        "--cases",
        default=None,
        help=f"comma-separated case names (default: all: {', '.join(Scenario.stress_names())})",
    )
    st.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    st.add_argument("--threads", type=int, default=None, help="threads (default: all cores)")
    st.add_argument(
        "--initial-error",
        choices=("drawn", "fixed"),
        default="drawn",
        help="initial estimates drawn from N(x(0), P0) per run (default) or the fixed x~(0)",
    )
    st.add_argument("--quiet", action="store_true", help="no per-case progress lines")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cislunar-nav", description="Robust bearing-only cislunar navigation."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    add_propagate_parser(sub)
    r = sub.add_parser(
        "reproduce",
        help="the paper's navigation scenario: H-infinity observers, EKF and UKF on the same data",
    )
    r.add_argument("--config", help="scenario TOML file (default: the paper's scenario)")
    r.add_argument("--out", default="out", help="output directory (default: out)")
    r.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    r.add_argument("--duration", type=float, default=None, help="override the duration (TU)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument(
        "--backend",
        choices=kalman.BACKENDS,
        default="rust",
        help="the EKF's and UKF's implementation: native (default) or filterpy's reference "
        "(the same numbers to rounding, minutes slower)",
    )
    r.add_argument(
        "--filters",
        default=None,
        help="comma-separated filter keys (default: hinf:paper,hinf:noise,ekf,ukf,h2:certified,"
        "h2:arcs; also hinf:sampled, h2:mixed and h2:sampled, and h2:periodic, h2:finite, "
        "h2:scheduled and ekf:bounded, whose syntheses take minutes)",
    )
    r.set_defaults(func=_reproduce_cmd)
    w = sub.add_parser(
        "sweep", help="a parameter sweep of Monte Carlo studies from a TOML file, to Parquet"
    )
    w.add_argument("config", help="sweep TOML file ([scenario], [sweep], [sweep.grid], [designs])")
    w.add_argument("--out", required=True, help="Parquet file to write")
    w.add_argument("--scheduler", help="Dask scheduler address (default: run on this machine)")
    w.add_argument("--runs", type=int, default=None, help="override n_runs")
    w.add_argument("--seed", type=int, default=None, help="override the seed")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(func=_sweep_cmd)
    st = sub.add_parser(
        "stress",
        help="every filter in every stress case against the PCRLB: table (CSV, Markdown), figure",
    )
    _suite_args(st, "out/stress")
    st.set_defaults(func=_stress_cmd)
    b = sub.add_parser(
        "bakeoff",
        help="every estimator (H-infinity designs, EKF/UKF, DMC, extended H-infinity, robust "
        "updates) in every case against the PCRLB, with its cost: tables, figure",
    )
    _suite_args(b, "out/bakeoff")
    from .robustness import ESTIMATORS

    b.add_argument(
        "--estimators",
        default=None,
        help="comma-separated estimator names as trade.monte_carlo takes them (default: all: "
        f"hinf:paper, hinf:paper+bounded, {', '.join(ESTIMATORS)})",
    )
    b.set_defaults(func=_bakeoff_cmd)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "periods", 1) < 1:
        parser.error("--periods must be at least 1")
    try:
        return int(args.func(args))
    except PACKAGE_ERRORS as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Ctrl-C: the long calls stop within a second and no output was renamed into place.
        print("interrupted: no output written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
