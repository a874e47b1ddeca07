"""The bake-off: every estimator of the package on every stress case and the nominal one,
against each case's floor, with its cost.

`bakeoff` runs, per case of `Scenario.stress_names` (the nominal case included), one
`trade.monte_carlo` of all estimators on the same runs (generator streams (seed, run), initial
estimates drawn from N(x(0), P0) by default) and the case's PCRLB along run 0's truth, and
reduces each to the stress suite's row (`stress_suite`'s module notes: RMS and max of the
position error over the runs that did not diverge, the divergence rate, the ratio to the
floor; for Student-t bearings the floor is their own, ``analysis.pcrlb(heavy_tails=True)``,
below the stress suite's Gaussian-equivalent one). The estimators are

- the H∞ observer designs by name (``designs``: by default the paper-weighted design of the
  paper's box, linear (``"paper"``), with the bounded injection and range rejection
  (``"paper+bounded"``: `HinfObserver` with ``saturation=3``, ``range_policy="reject"``) and
  with three Gauss–Markov acceleration states (``"paper+dmc"``, the EKF's compensation
  defaults; `paper_designs`); pass any other certified design or observer, e.g.
  ``{"paper": d1, "h2": d2}``),
- the certified H2 observer, plain (``"h2:certified"``) and with three Gauss–Markov
  acceleration states (``"h2:certified+dmc"``, the EKF's compensation defaults): the designs of
  `guaranteed_cost.synthesize_h2` on the nominal case's loop noise (`certified_designs`); an
  H2-type design in ``designs`` is named ``"h2:<name>"``, any other ``"hinf:<name>"``,
- the native EKF and UKF,
- the configurable estimators of `filters.estimator` by name (``"est:<name>"``, from
  ``estimators`` or `filters.estimator.PRESETS`): EKF/UKF with dynamic model compensation, the
  extended H∞ filter (alone and with compensation), the robust updates (Huber, Student-t,
  χ² gating) and the IMM bank of the plain and the compensated EKF (``"est:ekf+imm"``).

Cost per sample: each estimator once on the nominal case's run 0 (at most 0.3 TU, one thread,
best of three), in µs per sample and as a ratio to the native EKF of the same measurement; it
varies with the machine and its load, so it is reported beside the table, not part of what a
seed reproduces.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._core import InputError
from .._outputs import output_dir, write_all
from .._progress import Progress
from ..analysis import pcrlb
from ..filter_names import label
from ..filters import HinfObserver, ekf, estimator, ukf
from ..filters.estimator import PRESETS, EstimatorSettings
from ..model import LpvModel
from ..simulation import Scenario, simulate
from ..synthesis import synthesize
from ..trade import in_km, monte_carlo
from .suite import _check_suite_args, _markdown, _summary

__all__ = [
    "BakeoffResult",
    "ESTIMATORS",
    "bakeoff",
    "bounded_observer",
    "certified_designs",
    "paper_designs",
    "plot_bakeoff",
    "write_bakeoff",
]

#: The default estimators besides the H∞ designs, as `trade.monte_carlo` names them.
ESTIMATORS = (
    "ekf",
    "ukf",
    "est:ekf+dmc",
    "est:ukf+dmc",
    "est:ehinf",
    "est:ehinf+dmc",
    "est:ekf+huber",
    "est:ekf+student_t",
    "est:ekf+gate",
    "est:ekf+dmc+student_t",
    "est:ekf+imm",
)


@dataclass(frozen=True)
class BakeoffResult:
    """The bake-off's table, its cost table and how it was made.

    Attributes
    ----------
    table : DataFrame
        One row per case and estimator (the stress suite's columns).
    cost : DataFrame
        One row per estimator: ``us_per_sample`` and ``cost_vs_ekf``.
    runs : DataFrame
        The per-run rows of `trade.monte_carlo`, with a ``case`` column.
    bounds : dict of str to analysis.Pcrlb
    n_runs : int or dict of str to int
        Runs per case: one number for every case, or per case (`bakeoff`'s mapping).
    seed, duration, initial_error : the study's settings
    """

    table: pd.DataFrame
    cost: pd.DataFrame
    runs: pd.DataFrame
    bounds: dict[str, Any]
    n_runs: int | dict[str, int]
    seed: int
    duration: float
    initial_error: str


#: The saturation level δ (noise weights) and range policy of the default bounded observer.
BOUNDED_SATURATION = 3.0
BOUNDED_RANGE_POLICY = "reject"


def bounded_observer(design: Any) -> HinfObserver:
    """The bake-off's H∞ observer with the bounded injection and the range rejection.

    Parameters
    ----------
    design : ObserverDesign

    Returns
    -------
    HinfObserver
        ``HinfObserver(design, saturation=3, range_policy="reject")``.
    """
    return HinfObserver(design, saturation=BOUNDED_SATURATION, range_policy=BOUNDED_RANGE_POLICY)


def paper_designs(scenario: Scenario) -> dict[str, Any]:
    """The bake-off's paper-weighted H∞ observers: the design of `synthesis.synthesize` on the
    scenario's box and disk (its ``max_speed``), linear and bounded (`bounded_observer`), and
    the same design with the acceleration states of ``filters.Dmc()`` (τ = 2 TU,
    σ_a = 4e-3, the EKF+DMC defaults; ``synthesize(..., dmc=Dmc())``).

    Parameters
    ----------
    scenario : Scenario
        The case whose box and sample interval the designs are for.

    Returns
    -------
    dict of str to ObserverDesign or HinfObserver
        ``{"paper": ..., "paper+bounded": ..., "paper+dmc": ...}``.
    """
    from ..filters.estimator import Dmc

    lpv = LpvModel.paper()
    d = synthesize(lpv, scenario.box, max_speed=scenario.max_speed)
    comp = synthesize(lpv, scenario.box, max_speed=scenario.max_speed, dmc=Dmc())
    return {"paper": d, "paper+bounded": bounded_observer(d), "paper+dmc": comp}


def certified_designs(scenario: Scenario) -> dict[str, HinfObserver]:
    """The bake-off's certified H2 observers: the design of `guaranteed_cost.synthesize_h2` on
    the scenario's loop noise (`guaranteed_cost.loop_noise`), plain and with the acceleration
    states of ``filters.Dmc()`` (τ = 2 TU, σ_a = 4e-3, the EKF+DMC defaults).

    Parameters
    ----------
    scenario : Scenario
        The case whose noise the designs are for (the bake-off: its nominal case).

    Returns
    -------
    dict of str to HinfObserver
        ``{"certified": ..., "certified+dmc": ...}``.
    """
    from ..filters.estimator import Dmc
    from ..guaranteed_cost import loop_noise, synthesize_h2

    noise = loop_noise(scenario)
    lpv = LpvModel(mu=scenario.mu)
    return {
        "certified": HinfObserver(synthesize_h2(lpv, scenario.box, noise=noise)),
        "certified+dmc": HinfObserver(synthesize_h2(lpv, scenario.box, noise=noise, dmc=Dmc())),
    }


def _design_key(name: str, design: Any) -> str:
    """The filter key of ``designs[name]``: ``"h2:<name>"`` for an H2-type design (or its
    observer), else ``"hinf:<name>"``."""
    from ..guaranteed_cost import H2Design

    inner = design.design if isinstance(design, HinfObserver) else design
    return f"h2:{name}" if isinstance(inner, H2Design) else f"hinf:{name}"


def _timed(run: Any) -> float:
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


def _costs(
    names: list[str],
    designs: Mapping[str, Any],
    estimators: Mapping[str, Any],
    sc: Scenario,
    seed: int,
) -> pd.DataFrame:
    truth = simulate(sc.replace(duration=min(sc.duration, 0.3)), seed=seed)
    runners = {"ekf": lambda: ekf(truth, backend="rust"), "ukf": lambda: ukf(truth, backend="rust")}
    for name in names:
        if name.startswith(("hinf:", "h2:")):
            d = designs[name.split(":", 1)[1]]
            obs = d if isinstance(d, HinfObserver) else HinfObserver(d)
            runners[name] = lambda obs=obs: obs.run(truth)
        elif name.startswith("est:"):
            s = estimators.get(name[4:], PRESETS.get(name[4:]))
            runners[name] = lambda s=s: estimator(truth, s)
    per = {n: _timed(runners[n]) / len(truth) for n in names}
    ref = per["ekf"] if "ekf" in per else _timed(runners["ekf"]) / len(truth)
    return pd.DataFrame(
        {
            "filter": names,
            "label": [label(n) for n in names],
            "us_per_sample": [per[n] * 1e6 for n in names],
            "cost_vs_ekf": [per[n] / ref for n in names],
        }
    )


def bakeoff(
    estimators: Sequence[str] | None = None,
    cases: Sequence[str] | None = None,
    n_runs: int | Mapping[str, int] = 20,
    *,
    designs: Mapping[str, Any] | None = None,
    settings: Mapping[str, EstimatorSettings] | None = None,
    duration: float | None = None,
    seed: int = 0,
    n_threads: int | None = None,
    divergence_threshold: float = 1e-2,
    initial_error: str = "drawn",
    cost: bool = True,
    progress: bool = False,
) -> BakeoffResult:
    """Every estimator on every case against the case's PCRLB, with its cost (module notes).

    Parameters
    ----------
    estimators : sequence of str, optional
        `trade.monte_carlo` names; default the design kind (``"hinf:<name>"`` or
        ``"h2:<name>"``) for each of `designs`, then `ESTIMATORS`.
    cases : sequence of str, optional
        Names from `Scenario.stress_names` (default all, the nominal case first).
    n_runs : int or mapping of str to int
        Runs per case, the same runs for every estimator; a mapping gives each case its own
        count and must name every case run (runs 0 … n − 1 of a case are the same whatever
        the others' counts, so a case's rows do not depend on it).
    designs : mapping of str to ObserverDesign or HinfObserver, optional
        The observers (default: the paper-weighted designs of `paper_designs`, linear, bounded
        and compensated, and the certified H2 designs of `certified_designs`, plain and
        compensated; module notes).
    settings : mapping of str to filters.EstimatorSettings, optional
        Estimators for ``"est:<name>"`` besides `filters.estimator.PRESETS`.
    duration : float, optional
        TU per run (default the paper's 3 TU).
    seed, n_threads, divergence_threshold, initial_error, progress
        As `stress_suite`.
    cost : bool
        Measure the cost per sample (module notes).

    Returns
    -------
    BakeoffResult
        The table, the costs, the per-run rows, the bounds and the settings.
    """
    per_case = dict(n_runs) if isinstance(n_runs, Mapping) else None
    names, scenarios = _check_suite_args(
        cases,
        n_runs if per_case is None else 1,  # a mapping's counts are checked below
        seed,
        initial_error,
        divergence_threshold,
        n_threads,
        duration,
    )
    if per_case is not None:
        if set(per_case) != set(names):
            raise InputError(
                f"n_runs must name every case run ({', '.join(names)}), got {sorted(per_case)}"
            )
        for c, n in per_case.items():
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise InputError(f"n_runs[{c!r}] must be a positive integer, got {n!r}")
    runs_of = {c: per_case[c] if per_case is not None else n_runs for c in names}
    first = scenarios[names[0]]
    wants = [str(n) for n in estimators] if estimators is not None else None
    if designs is None:
        # Synthesized only when an observer is asked for (the default list has them).
        designs = {}
        if wants is None or any(n.startswith("hinf:") for n in wants):
            designs = paper_designs(first)
        if wants is None or any(n.startswith("h2:") for n in wants):
            nominal = scenarios.get("nominal") or Scenario.stress(
                "nominal", duration=first.duration
            )
            designs.update(certified_designs(nominal))
    settings = dict(settings or {})
    est = list(
        [_design_key(k, d) for k, d in designs.items()] + list(ESTIMATORS)
        if estimators is None
        else estimators
    )
    if not est:
        raise InputError("estimators is empty")
    rows: list[dict[str, Any]] = []
    per_run: list[pd.DataFrame] = []
    bounds: dict[str, Any] = {}
    bar = Progress(len(names), "bakeoff", "case", enabled=bool(progress))
    for c in names:
        sc = scenarios[c]
        df = monte_carlo(
            sc,
            est,
            runs_of[c],
            designs=designs,
            estimators=settings,
            seed=seed,
            n_threads=n_threads,
            divergence_threshold=divergence_threshold,
            initial_error=initial_error,
        )
        assert isinstance(df, pd.DataFrame)
        # Student-t bearings are compared with their own floor (their Fisher information),
        # not the Gaussian-equivalent one of the stress suite.
        bound = pcrlb(sc, seed=seed, run=0, heavy_tails=True)
        bounds[c] = bound
        rows += _summary(c, df, bound, sc)
        df.insert(0, "case", c)
        per_run.append(df)
        bar.set_postfix_str(c)
        bar.update()
    bar.close()
    costs = (
        _costs(est, designs, settings, scenarios.get("nominal", first), seed)
        if cost
        else pd.DataFrame({"filter": est, "label": [label(n) for n in est]})
    )
    return BakeoffResult(
        table=pd.DataFrame(rows),
        cost=costs,
        runs=pd.concat(per_run, ignore_index=True),
        bounds=bounds,
        n_runs=per_case if per_case is not None else n_runs,
        seed=seed,
        duration=first.duration,
        initial_error=initial_error,
    )


def plot_bakeoff(result: BakeoffResult):  # type: ignore[no-untyped-def]
    """Estimators × cases, coloured by RMS / PCRLB on a log scale, each cell labelled with the
    ratio (and the divergence rate where runs diverged). Returns a `matplotlib.figure.Figure`.

    Parameters
    ----------
    result : BakeoffResult
        What `bakeoff` returned.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    if not isinstance(result, BakeoffResult):
        raise TypeError(f"result must be a BakeoffResult, got {type(result).__name__}")
    t = result.table
    cases = list(dict.fromkeys(t["case"]))
    names = list(dict.fromkeys(t["filter"]))
    ratio = t.pivot(index="filter", columns="case", values="ratio_pos").loc[names, cases]
    div = t.pivot(index="filter", columns="case", values="diverged").loc[names, cases]
    fig = Figure(figsize=(1.1 * len(cases) + 3, 0.45 * len(names) + 2), layout="constrained")
    ax = fig.subplots()
    vals = ratio.to_numpy(dtype=float)
    finite = vals[np.isfinite(vals) & (vals > 0)]
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.5, 2.0)
    im = ax.imshow(
        vals, norm=LogNorm(vmin=min(lo, 0.5), vmax=max(hi, 2.0)), cmap="viridis", aspect="auto"
    )
    for i in range(len(names)):
        for j in range(len(cases)):
            v, d = vals[i, j], div.to_numpy()[i, j]
            txt = "–" if not np.isfinite(v) else f"{v:.3g}"
            if d > 0:
                txt += f"\n{d:.0%} div."
            # A cell without a finite ratio (every run diverged) is blank: dark text on it.
            color = "w" if np.isfinite(v) else "k"
            ax.text(j, i, txt, ha="center", va="center", fontsize=7, color=color)
    ax.set_xticks(range(len(cases)), cases, rotation=30, ha="right")
    ax.set_yticks(range(len(names)), [label(n) for n in names])
    fig.colorbar(im, ax=ax, label="RMS position error / PCRLB [ratio]")
    ax.set_title(
        f"Bake-off: {_runs_text(result)} of {result.duration:g} TU per case, seed {result.seed}"
    )
    return fig


def _runs_text(result: BakeoffResult) -> str:
    """ "20 runs", or "20 runs (5 for srp, dropouts)" when the cases' counts differ."""
    n = result.n_runs
    if not isinstance(n, dict):
        return f"{n} runs"
    most = max(n.values(), key=list(n.values()).count)
    others = {}
    for c, k in n.items():
        if k != most:
            others.setdefault(k, []).append(c)
    rest = "; ".join(f"{k} for {', '.join(cs)}" for k, cs in others.items())
    return f"{most} runs" + (f" ({rest})" if rest else "")


def _pivot_markdown(result: BakeoffResult) -> str:
    t = result.table
    cases = list(dict.fromkeys(t["case"]))
    names = list(dict.fromkeys(t["filter"]))
    lines = ["| estimator | " + " | ".join(cases) + " |", "|---|" + "---:|" * len(cases)]
    for n in names:
        cells = []
        for c in cases:
            r = t[(t["filter"] == n) & (t["case"] == c)].iloc[0]
            # Every run diverged: no RMS over the runs that did not.
            ok = math.isfinite(r["rms_pos_km"])
            cell = f"{r['rms_pos_km']:.4g} km ({r['ratio_pos']:.3g}×)" if ok else "–"
            if r["diverged"] > 0:
                cell += f", {r['diverged']:.0%} div."
            cells.append(cell)
        lines.append(f"| {label(n)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_bakeoff(result: BakeoffResult, out: str | Path) -> dict[str, Path]:
    """Write the table (CSV), the per-run rows (CSV), the costs (CSV), the Markdown report (the
    estimators × cases table, the cost table, the long table) and the figure (PNG) to
    directory `out`, all or nothing; returns the paths.

    Parameters
    ----------
    result : BakeoffResult
        What `bakeoff` returned.
    out : path
        Directory to write into (created if missing).

    Returns
    -------
    dict of str to Path
        The files written, by kind.
    """
    d = output_dir(out)
    paths = {
        "table": d / "bakeoff.csv",
        "cost": d / "bakeoff_cost.csv",
        "markdown": d / "bakeoff.md",
        "runs": d / "bakeoff_runs.csv",
        "figure": d / "bakeoff.png",
    }
    cost = result.cost
    md = [
        f"RMS position error (km) and its ratio to the case's PCRLB; {_runs_text(result)} of "
        f"{result.duration:g} TU per case, seed {result.seed}, initial errors "
        f"{result.initial_error}.",
        "",
        _pivot_markdown(result),
    ]
    if "us_per_sample" in cost:
        md += ["", "| estimator | µs per sample | cost / EKF |", "|---|---:|---:|"]
        md += [
            f"| {r['label']} | {r['us_per_sample']:.3g} | {r['cost_vs_ekf']:.3g} |"
            for _, r in cost.iterrows()
        ]
    md += ["", _markdown(result.table)]
    write_all(
        {
            paths["table"]: lambda p: result.table.to_csv(p, index=False),
            paths["cost"]: lambda p: cost.to_csv(p, index=False),
            # Per-run rows in km and m/s, the unit in each column name (`trade.in_km`).
            paths["runs"]: lambda p: in_km(result.runs).to_csv(p, index=False),
            paths["markdown"]: lambda p: p.write_text("\n".join(md) + "\n", encoding="utf-8"),
            paths["figure"]: lambda p: plot_bakeoff(result).savefig(p, dpi=120),
        }
    )
    return paths
