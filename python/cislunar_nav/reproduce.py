"""The paper's navigation scenario end to end (the main job, ``cislunar-nav reproduce``).

Synthesizes the H∞ observer with both weight presets ("paper": the paper's unit process
channel and 50″–500″ weights; "noise": the intensities the scenario draws), simulates the
truth, runs both observers, the EKF and UKF on the same data (the native filters by default;
``backend="filterpy"`` runs filterpy's, which agree to rounding), and reports RMS and
maximum errors per axis, γ, and the empirical L2 ratio ‖z̃‖₂/‖w‖₂ of each H∞ run.
Writes the figure of the paper's Fig. ``errors``, the metrics as CSV and the scenario as TOML.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import analysis, filters, model, sensing, synthesis
from ._core import Cr3bp, InputError
from ._figures import legend_outside, line_style
from ._outputs import output_dir, write_all
from .filter_names import filter_key, label
from .filters.kalman import check_backend
from .simulation import Scenario, Truth, simulate

__all__ = [
    "DEFAULT_FILTERS",
    "OPT_IN_FILTERS",
    "ReproduceResult",
    "empirical_l2_ratio",
    "plot_errors",
    "reproduce",
]


@dataclass
class ReproduceResult:
    """What `reproduce` computed.

    Attributes
    ----------
    scenario : Scenario
    truth : Truth
    designs : dict of str to ObserverDesign
        The "paper" and "noise" weight presets, and "sampled" (the paper-weighted design at
        the sensor rate, `discrete_synthesis.SampledHinfDesign`) when its row is run.
    estimates : dict of str to Estimate
        One per filter run, by filter key (``"hinf:paper"``, ``"ekf"``, …; `filter_names`).
    metrics : DataFrame
        One row per filter (`analysis.compare`: indexed by the key, a ``label`` column), with
        γ and the run's ‖z̃‖₂/‖w‖₂, the certified designs' ``bound_km`` and each design's
        ``synthesis_s`` (wall time of its whole synthesis call; NaN for the EKF and UKF).
    timings : dict of str to float
        Wall time of each step (s).
    l2_ratios : dict of str to float
        ‖z̃‖₂/‖w‖₂ of each H∞ observer (`empirical_l2_ratio`).
    certified : guaranteed_cost.H2Design or None
        The "H2 certified" design (the loop's noise, surface polytope), when run.
    scheduled : scheduled.ScheduledDesign or None
        The "H2 scheduled" design, when run.
    arcs : arc_scheduled.ArcDesign or None
        The "H2 (4 arcs)" design, when run.
    periodic : periodic_h2.PeriodicDesign or None
        The "H2 (periodic)" design, when run.
    kalman_bound : kalman_bound.KalmanBound or None
        The certified bound of the "EKF (bounded)" row, when run.
    h2_designs : dict of str to design
        Every certified H2-type design run, by filter key (``"h2:certified"``, ``"h2:mixed"``,
        ``"h2:sampled"``, ``"h2:finite"``, …; the named fields above are the same objects).
    """

    scenario: Scenario
    truth: Truth
    designs: dict[str, synthesis.ObserverDesign]
    estimates: dict[str, filters.Estimate]
    metrics: pd.DataFrame
    timings: dict[str, float] = field(default_factory=dict)
    l2_ratios: dict[str, float] = field(default_factory=dict)
    certified: Any = None
    scheduled: Any = None
    arcs: Any = None
    periodic: Any = None
    kalman_bound: Any = None
    h2_designs: dict[str, Any] = field(default_factory=dict)


def empirical_l2_ratio(truth: Truth, estimate: filters.Estimate, design: Any) -> float:
    """‖z̃‖₂ / ‖w‖₂ over a run, w in the design's weighted units.

    z̃ is the position error at the samples; w = (d/q, n) with d the held disturbance, q the
    design's process weight, and n the bearing noise divided by the design's weights
    W_k(r_k) (additive noise: n = (y_m − e(x)) / W). Both norms are sums over the samples times
    Δt (the signals are piecewise constant). A hidden body's samples are left out of n.

    Parameters
    ----------
    truth : Truth
        The truth run.
    estimate : Estimate
        The observer's estimate on it.
    design : ObserverDesign
        The design whose weights define w.

    Returns
    -------
    float
        ‖z̃‖₂ / ‖w‖₂, to compare with the design's γ.
    """
    sc = truth.scenario
    dt = float(np.diff(truth.t).mean())
    z = estimate.x[:, :3] - truth.states[:, :3]
    num = float(np.sum(z[:-1] ** 2) * dt)
    m = design.model
    d_term = np.sum((truth.process / m.process_weight) ** 2) if m.process_weight > 0 else 0.0
    clean = sensing.measurement(Cr3bp(sc.mu), truth.states)
    w = m.noise.weights(truth.true_ranges)
    n = (truth.measurements - clean) / np.repeat(w, 3, axis=1)
    n_term = np.nansum(n[:-1] ** 2)
    return float(np.sqrt(num / ((d_term + n_term) * dt)))


def plot_errors(result: ReproduceResult, *, every: int = 10):  # type: ignore[no-untyped-def]
    """The paper's Fig. ``errors``: the x, y, z, ẋ, ẏ, ż errors of every filter over the run.

    One panel per component, the error's magnitude on a logarithmic axis in km or m/s: the H∞
    observers' errors are one to two orders of magnitude above the Kalman filters', which a
    linear axis would flatten. Each curve is the RMS of the error over windows of `every`
    samples (a readable envelope of a noisy trace); coinciding curves (the two H∞ presets, the
    EKF and the UKF) keep distinct line styles and markers; the legend sits under the panels.

    Parameters
    ----------
    result : ReproduceResult
        What `reproduce` returned.
    every : int
        Samples per window.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InputError(f"every must be a positive integer, got {every!r}")
    units = result.scenario.units
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 3, sharex=True)
    labels = ["x", "y", "z", "ẋ", "ẏ", "ż"]
    scale = np.r_[np.full(3, units.length_km), np.full(3, units.velocity_km_s * 1e3)]
    n = (result.truth.t.size // every) * every
    t = result.truth.t[:n].reshape(-1, every).mean(axis=1)
    for k, (name, est) in enumerate(result.estimates.items()):
        e = (est.x - result.truth.states)[:n] * scale
        rms = np.sqrt(np.nanmean(e.reshape(-1, every, 6) ** 2, axis=1))
        for i, ax in enumerate(axes.flat):
            ax.semilogy(t, rms[:, i], lw=0.9, label=label(name), **line_style(k, t.size))
    for i, ax in enumerate(axes.flat):
        ax.set_title(f"error in {labels[i]}")
        ax.grid(alpha=0.3, which="both")
        ax.set_ylabel(f"|error {labels[i]}| [{'km' if i < 3 else 'm/s'}]")
        if i >= 3:
            ax.set_xlabel("t [TU]")
    legend_outside(fig, axes[0, 0], ncols=len(result.estimates))
    window = every * result.scenario.dt_seconds
    fig.suptitle(
        f"Estimation errors, {result.scenario.name} scenario (seed {result.truth.seed}); "
        f"RMS over {window:g}-s windows"
    )
    return fig


#: The rows `reproduce` runs by default, and those it runs only when asked (minutes of synthesis).
DEFAULT_FILTERS = ("hinf:paper", "hinf:noise", "ekf", "ukf", "h2:certified", "h2:arcs")
OPT_IN_FILTERS = (
    "hinf:sampled",
    "h2:periodic",
    "h2:mixed",
    "h2:sampled",
    "h2:finite",
    "h2:scheduled",
    "ekf:bounded",
)


def reproduce(
    scenario: Scenario | None = None,
    *,
    seed: int | None = None,
    filters_to_run: tuple[str, ...] = DEFAULT_FILTERS,
    out: str | Path | None = None,
    progress: bool = True,
    backend: str = "rust",
) -> ReproduceResult:
    """Run the paper's scenario (or `scenario`) end to end; see the module notes.

    Parameters
    ----------
    scenario : Scenario, optional
        Default ``Scenario.paper()``.
    seed : int, optional
        Overrides the scenario's seed.
    filters_to_run : names
        Filter keys (`filter_names`; the older names "H∞ paper", "EKF", … are accepted):
        "hinf:paper" and "hinf:noise" (the two weight presets), "ekf", "ukf",
        "h2:certified" (the H2 design of `guaranteed_cost.synthesize_h2` on
        `guaranteed_cost.loop_noise`, whose certified RMS bound is the ``bound_km`` column),
        "h2:arcs" (one H2 gain on each of 4 arcs of the orbit,
        switched from the estimate, `arc_scheduled.synthesize_arcs(sc, 4, offset=-1/4)`, its
        switched bound along the reference orbit in ``bound_km``),
        "h2:periodic" (the gain continuous along the
        orbit on its clock, `periodic_h2.synthesize_periodic(sc, 16)`, its bound from P0 in
        ``bound_km``; not run by default: one to two minutes of synthesis),
        "h2:mixed" (the H2 bound minimized with γ ≤ 2 γ*, `guaranteed_cost.synthesize_mixed`;
        its γ bound, in the loop-noise weights, in the ``gamma`` column),
        "h2:sampled" (the per-sample gain at the scenario's Δt,
        `discrete_synthesis.synthesize_sampled`, run per sample),
        "h2:finite" (the finite-horizon gain over the run's own horizon from P0, 32 segments,
        `finite_horizon_h2.synthesize_finite_horizon`, the lowest bound and RMS of these rows;
        5 to 8 minutes of synthesis),
        "h2:scheduled" (the gain scheduled on the lines of sight of
        `scheduled.synthesize_scheduled`, θ from the measured bearings, its bound in
        ``bound_km``; not run by default: its synthesis takes minutes and, run after the other
        syntheses of one process, Clarabel has ended it in a NumericalError),
        "ekf:bounded" (the EKF again, with the certified bound on its covariance of
        `kalman_bound.certify_kalman` over the scenario's horizon in ``bound_km``; not run
        by default: 2–3 minutes of synthesis for 3 TU).
    out : path, optional
        Directory for errors.png, metrics.csv and scenario.toml.
    progress : bool
        Report progress: a tqdm bar on a terminal, log lines otherwise.
    backend : {"rust", "filterpy"}
        The EKF's and UKF's implementation (`filters.ekf`): the native filters (default,
        about a second for 3 TU) or filterpy's with Rust prediction (the independent
        reference, several minutes); the two agree to rounding
        (``tests/test_native_filters.py``).

    Returns
    -------
    ReproduceResult
        The scenario, truth, designs, estimates, the metrics table and timings.
    """
    from ._progress import Progress

    if out is not None:
        output_dir(out)  # before minutes of computing
    sc = scenario or Scenario.paper()
    if seed is not None:
        sc = sc.replace(seed=int(seed))
    check_backend(backend)  # before minutes of synthesis
    known = DEFAULT_FILTERS + OPT_IN_FILTERS
    filters_to_run = tuple(filter_key(f) for f in filters_to_run)
    unknown = set(filters_to_run) - set(known)
    if unknown:
        raise InputError(f"unknown filter(s): {sorted(unknown)}; the keys are {list(known)}")
    with_sched = "h2:scheduled" in filters_to_run
    with_kb = "ekf:bounded" in filters_to_run
    h2_rows = [k for k in _H2_ROWS if k in filters_to_run]
    with_sampled = "hinf:sampled" in filters_to_run
    steps = ["synthesis paper", "synthesis noise", *(["synthesis sampled"] if with_sampled else [])]
    steps += [_H2_ROWS[k][0] for k in h2_rows]
    steps += ["Kalman bound"] if with_kb else []
    steps += [*(["scheduled synthesis"] if with_sched else []), "truth", *filters_to_run]
    steps.append("metrics")
    bar = Progress(len(steps), "reproduce", "step", enabled=bool(progress))
    timings: dict[str, float] = {}

    def timed(name: str, fn, *a, **k):  # type: ignore[no-untyped-def]
        bar.set_postfix_str(name)
        t0 = time.perf_counter()
        r = fn(*a, **k)
        timings[name] = time.perf_counter() - t0
        bar.update(1)
        return r

    lpv = model.LpvModel.paper(sc.box, mu=sc.mu)

    designs = {
        w: timed(
            f"synthesis {w}",
            synthesis.synthesize,
            lpv,
            sc.box,
            weights=w,
            noise=sc.noise_spec(),
            max_speed=sc.max_speed,
        )
        for w in ("paper", "noise")
    }
    if with_sampled:
        # The paper-weighted H∞ design made for the sampled loop (`discrete_synthesis`): the
        # paper's box polytope and weights at the scenario's Δt, no disk.
        from .discrete_synthesis import synthesize_sampled_hinf

        designs["sampled"] = timed(
            "synthesis sampled",
            synthesize_sampled_hinf,
            lpv,
            sc.box,
            dt=sc.dt,
            weights="paper",
            polytope="box",
        )
    h2 = {k: timed(_H2_ROWS[k][0], _H2_ROWS[k][1], sc) for k in h2_rows}
    kb = timed("Kalman bound", _kalman_bound, sc) if with_kb else None
    truth = timed("truth", simulate, sc)
    estimates: dict[str, filters.Estimate] = {}

    # Each estimate is named by its label; `analysis.compare` gives the key back.
    def run_design(design: Any, key: str) -> filters.Estimate:
        return filters.HinfObserver(
            design,
            range_threshold=sc.range_threshold,
            clamp_to_box=sc.clamp_to_box,
            name=label(key),
        ).run(truth)

    runners = {
        "hinf:paper": lambda: run_design(designs["paper"], "hinf:paper"),
        "hinf:noise": lambda: run_design(designs["noise"], "hinf:noise"),
        "hinf:sampled": lambda: run_design(designs["sampled"], "hinf:sampled"),
        "ekf": lambda: filters.ekf(truth, backend=backend),
        "ukf": lambda: filters.ukf(truth, backend=backend),
        **{k: (lambda k=k: run_design(h2[k], k)) for k in h2_rows},
        "h2:scheduled": lambda: run_design(h2["h2:scheduled"], "h2:scheduled"),
        # The same EKF as "ekf", named for its row (the "ekf" row's run when there is one):
        # the bound is what this row adds.
        "ekf:bounded": lambda: dataclasses.replace(
            estimates["ekf"] if "ekf" in estimates else filters.ekf(truth, backend=backend),
            name=label("ekf:bounded"),
        ),
    }
    for name in filters_to_run:
        if name == "h2:scheduled":
            # Synthesized only when its row is asked for, after the filters before it.
            from .scheduled import synthesize_scheduled

            h2[name] = timed("scheduled synthesis", synthesize_scheduled, sc)
        estimates[name] = timed(name, runners[name])
    metrics = timed("metrics", analysis.compare, truth, list(estimates.values()))
    bar.close()
    ratios = {
        name: empirical_l2_ratio(truth, est, designs[name[5:]])
        for name, est in estimates.items()
        if name.startswith("hinf:")
    }
    metrics = metrics.copy()
    # γ of the H∞ designs; a mixed design's certified γ bound (in its loop-noise weights).
    metrics["gamma"] = [
        designs[n[5:]].gamma
        if n.startswith("hinf:")
        else (getattr(h2[n], "gamma_bound", None) if n in h2 else None) or np.nan
        for n in metrics.index
    ]
    metrics["l2_ratio"] = [ratios.get(n, np.nan) for n in metrics.index]
    if h2 or with_kb:
        bounds = {n: d.rms_bound_km for n, d in h2.items()}
        if kb is not None:
            bounds["ekf:bounded"] = kb.bound_km
        metrics["bound_km"] = [bounds.get(n, np.nan) for n in metrics.index]
    # Wall time of each design's synthesis (the whole call: noise bounds, arcs, solves), s.
    synth = {
        "hinf:paper": "synthesis paper",
        "hinf:noise": "synthesis noise",
        "hinf:sampled": "synthesis sampled",
        **{k: step for k, (step, _) in _H2_ROWS.items()},
        "h2:scheduled": "scheduled synthesis",
        "ekf:bounded": "Kalman bound",
    }
    metrics["synthesis_s"] = [timings.get(synth.get(n, ""), np.nan) for n in metrics.index]
    result = ReproduceResult(
        sc,
        truth,
        designs,
        estimates,
        metrics,
        timings,
        ratios,
        h2.get("h2:certified"),
        h2.get("h2:scheduled"),
        h2.get("h2:arcs"),
        h2.get("h2:periodic"),
        kb,
        h2,
    )
    if out is not None:
        write_outputs(result, out)
    return result


def _kalman_bound(sc: Scenario) -> Any:
    """The certified bound on the EKF's covariance over the scenario's horizon: 12
    phase-uniform segments per TU (36 over the paper's 3 TU, split to 0.05 TU: 82 nodes,
    12.15 km certified, 11.96 km from the solved Y alone; `benchmarks.kalman_bound`)."""
    from .kalman_bound import certify_kalman

    return certify_kalman(sc, max(2, round(12 * float(sc.duration))))


def _certified_design(sc: Scenario) -> Any:
    """The H2 design on the loop's noise over the surface polytope (`guaranteed_cost`)."""
    from . import guaranteed_cost

    lpv = model.LpvModel(mu=sc.mu)
    return guaranteed_cost.synthesize_h2(lpv, sc.box, noise=guaranteed_cost.loop_noise(sc))


def _arc_design(sc: Scenario) -> Any:
    """Four arcs centred on perilune, α = 10 per TU (`arc_scheduled`; 3.7 s of synthesis).

    The arcs are cut on the scenario's truth over at least 3 TU (two revolutions of the 9:2
    NRHO, period 1.51 TU), so that every arc holds orbit samples when the run is shorter."""
    from .arc_scheduled import synthesize_arcs

    return synthesize_arcs(sc.replace(duration=max(sc.duration, 3.0)), 4, offset=-1 / 4)


def _periodic_design(sc: Scenario) -> Any:
    """16 segments uniform in the orbit's phase, isotropic noise (`periodic_h2`): 15.1 km over
    20 runs, bound 24.2 km (the finite-horizon row, `_finite_design`, reaches 14.8 km). Its
    reference orbit is cut as the arcs' is, on at least 3 TU of the truth."""
    from .periodic_h2 import synthesize_periodic

    return synthesize_periodic(sc.replace(duration=max(sc.duration, 3.0)), 16)


def _mixed_design(sc: Scenario) -> Any:
    """`_certified_design`'s problem with γ ≤ 2 γ* (`guaranteed_cost.synthesize_mixed`; on the
    paper scenario its bound is 12 % above the pure H2 design's and its RMS 8 %, the trade
    curve of docs/estimation.md)."""
    from . import guaranteed_cost

    lpv = model.LpvModel(mu=sc.mu)
    return guaranteed_cost.synthesize_mixed(lpv, sc.box, 2.0, noise=guaranteed_cost.loop_noise(sc))


def _sampled_design(sc: Scenario) -> Any:
    """`_certified_design`'s problem for the sampled observer at the scenario's Δt
    (`discrete_synthesis`: no disk needed for the sample rate)."""
    from . import guaranteed_cost
    from .discrete_synthesis import synthesize_sampled

    lpv = model.LpvModel(mu=sc.mu)
    return synthesize_sampled(lpv, sc.box, noise=guaranteed_cost.loop_noise(sc))


def _finite_design(sc: Scenario) -> Any:
    """32 phase-uniform segments over the scenario's horizon from P0, isotropic noise
    (`finite_horizon_h2`): the lowest certified bound and RMS of the certified gains (21.1 km,
    14.8 km over 20 runs on the paper's 3 TU), at 5 to 8 minutes of synthesis."""
    from .finite_horizon_h2 import synthesize_finite_horizon

    return synthesize_finite_horizon(sc, 32)


#: The certified H2-type rows synthesized before the truth: key → (step name, synthesis).
_H2_ROWS: dict[str, tuple[str, Any]] = {
    "h2:certified": ("H2 synthesis", _certified_design),
    "h2:arcs": ("arc synthesis", _arc_design),
    "h2:periodic": ("periodic synthesis", _periodic_design),
    "h2:mixed": ("mixed synthesis", _mixed_design),
    "h2:sampled": ("sampled synthesis", _sampled_design),
    "h2:finite": ("finite-horizon synthesis", _finite_design),
}


def write_outputs(result: ReproduceResult, out: str | Path) -> dict[str, Path]:
    """errors.png, metrics.csv and scenario.toml in `out`, all or none of them."""
    d = output_dir(out)
    paths = {
        "figure": d / "errors.png",
        "metrics": d / "metrics.csv",
        "scenario": d / "scenario.toml",
    }
    write_all(
        {
            paths["figure"]: lambda p: plot_errors(result).savefig(p, dpi=120),
            paths["metrics"]: result.metrics.to_csv,
            paths["scenario"]: result.scenario.save,
        }
    )
    return paths


def noise_interpretations(
    duration: float = 1.0, *, seed: int = 0, with_ekf: bool = True
) -> pd.DataFrame:
    """What each reading of the paper's noise gives (README, "Reproducing the paper").

    The paper states η from 50″ to 500″ and "band-limited white noise with a cutoff frequency of
    0.1 Hz", but not what η is the standard deviation of, nor the sample rate. Rows:

    - the stated η as 1-σ per axis on every 10 s sample (the default scenario);
    - the same at 60 s samples;
    - η as an amplitude spectral density in rad/√Hz (Simulink's band-limited white noise block
      takes a PSD): the per-sample σ at a 10 s interval is η/√10;
    - η smaller by 10 and by 100, to see where "below 1e-5 DU" would hold.

    Each row runs the paper-weighted H∞ design (disk 1/Δt) and, when asked, the EKF on the same
    truth, over `duration` TU (1 TU includes the first perilune at 0.805 TU).
    """
    base = Scenario.paper(duration=duration, seed=seed)
    cases = [
        ("stated η, 1-σ per axis, 10 s samples", base),
        ("stated η, 60 s samples", base.replace(dt_seconds=60.0)),
        ("η as PSD (rad/√Hz) at 10 s: σ = η/√10", _scaled_eta(base, 1 / np.sqrt(10.0))),
        ("η / 10, 10 s samples", _scaled_eta(base, 0.1)),
        ("η / 100, 10 s samples", _scaled_eta(base, 0.01)),
    ]
    rows = []
    for reading, sc in cases:
        truth = simulate(sc)
        lpv = model.LpvModel.paper(sc.box, mu=sc.mu)
        d = synthesis.synthesize(lpv, sc.box, max_speed=sc.max_speed)
        ests = [filters.HinfObserver(d, name=label("hinf:paper")).run(truth)]
        if with_ekf:
            ests.append(filters.ekf(truth))
        for est in ests:
            e = est.x[:, :3] - truth.states[:, :3]
            rms = np.sqrt((e**2).mean(axis=0))
            rows.append(
                {
                    "noise reading": reading,
                    "filter": filter_key(est.name),
                    "label": label(est.name),
                    "RMS x [DU]": rms[0],
                    "RMS y [DU]": rms[1],
                    "RMS z [DU]": rms[2],
                    "max |pos err| [DU]": float(np.linalg.norm(e, axis=1).max()),
                    "below 1e-5 DU (RMS per axis)": bool((rms < 1e-5).all()),
                }
            )
    return pd.DataFrame(rows)


def _scaled_eta(sc: Scenario, k: float) -> Scenario:
    return sc.replace(eta_min_arcsec=sc.eta_min_arcsec * k, eta_max_arcsec=sc.eta_max_arcsec * k)
