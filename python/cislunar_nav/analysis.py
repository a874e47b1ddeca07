"""Metrics of a filter's estimate against the truth: errors, consistency, settling.

`evaluate` compares one `filters.Estimate` with the `simulation.Truth` it ran on; `compare`
tabulates several filters, one row per filter, for comparison tables. `pcrlb` is the floor
they are judged against: the posterior Cramér–Rao lower bound of a scenario over time, with
`monte_carlo_rms` and `plot_pcrlb` to set Monte Carlo RMS beside it.

Definitions (error e = x − x̂, truth minus estimate, at each sample):

- **RMS and maximum per axis**: over all samples, per state component, in normalized units and
  in km (position) and m/s (velocity) through `cislunar_nav.Units`. ``rms_position`` is the RMS
  of the position error norm, √(mean ‖e_pos‖²).
- **NEES** (normalized estimation error squared) per sample, eᵀ P⁻¹ e, for filters with a
  covariance. For a consistent filter it is χ² with 6 degrees of freedom; the two-sided 95 %
  bounds *per sample* are χ²₆ quantiles 0.025 and 0.975 (1.237, 14.449). ``nees_inside`` is
  the fraction of samples inside; ``nees_above`` (error larger than the filter claims:
  optimistic) and ``nees_below`` (pessimistic) split the rest.
- **Time to settle**: the first sample time t_s after which the position error norm stays
  below ``settle_tol`` (default 1e-5 DU ≈ 3.84 km, the paper's figure) at every later sample;
  t[0] if it is below throughout, NaN if the last sample is above.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike
from scipy.stats import chi2

from . import _core
from ._core import Cr3bp
from .filters import Estimate, default_P0
from .simulation import Scenario, Truth, simulate
from .units import Units

__all__ = [
    "AXES",
    "Evaluation",
    "Pcrlb",
    "compare",
    "evaluate",
    "monte_carlo_rms",
    "nees_bounds",
    "pcrlb",
    "plot_pcrlb",
]

#: Names of the six state components.
AXES = ("x", "y", "z", "vx", "vy", "vz")


def nees_bounds(dof: int = 6, level: float = 0.95) -> tuple[float, float]:
    """Two-sided χ² bounds of the NEES of one sample (``level`` probability inside)."""
    if dof < 1:
        raise ValueError(f"dof must be >= 1, got {dof}")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    a = (1 - level) / 2
    lo, hi = chi2.ppf([a, 1 - a], dof)
    return float(lo), float(hi)


@dataclass(frozen=True)
class Evaluation:
    """The metrics of one estimate (module notes give the definitions).

    Attributes
    ----------
    name : str
        The estimate's name.
    t : (n,) sample times (TU)
    error : (n, 6) truth minus estimate (normalized)
    rms, max_abs : (6,) per axis, normalized units
    rms_position, rms_velocity : float
        RMS of the position and velocity error norms (normalized).
    nees : (n,) or None
    nees_bounds : (lo, hi)
    nees_inside, nees_above, nees_below : float or None
        Fractions of samples.
    settle_time : float
        TU (NaN: not settled).
    settle_tol : float
        DU.
    units : Units
    """

    name: str
    t: np.ndarray
    error: np.ndarray
    rms: np.ndarray
    max_abs: np.ndarray
    rms_position: float
    rms_velocity: float
    nees: np.ndarray | None
    nees_bounds: tuple[float, float]
    nees_inside: float | None
    nees_above: float | None
    nees_below: float | None
    settle_time: float
    settle_tol: float
    units: Units

    def physical(self, values: np.ndarray) -> np.ndarray:
        """Per-axis values (6,) in km (position) and m/s (velocity)."""
        v = np.asarray(values, dtype=float)
        return np.concatenate(
            [
                np.asarray(self.units.length_to_km(v[:3])),
                np.asarray(self.units.velocity_to_m_s(v[3:])),
            ]
        )

    @property
    def rms_physical(self) -> np.ndarray:
        """RMS per axis in km and m/s."""
        return self.physical(self.rms)

    @property
    def max_physical(self) -> np.ndarray:
        """Maximum absolute error per axis in km and m/s."""
        return self.physical(self.max_abs)

    def summary(self) -> dict[str, float | str | None]:
        """One flat row: the filter's metrics with physical units in the column names."""
        row: dict[str, float | str | None] = {"filter": self.name}
        for stat, phys in (("rms", self.rms_physical), ("max", self.max_physical)):
            for i, ax in enumerate(AXES):
                row[f"{stat}_{ax}_{'km' if i < 3 else 'm_s'}"] = float(phys[i])
        row["rms_position_km"] = float(self.units.length_to_km(self.rms_position))
        row["rms_velocity_m_s"] = float(self.units.velocity_to_m_s(self.rms_velocity))
        row["nees_inside"] = self.nees_inside
        row["nees_above"] = self.nees_above
        row["nees_below"] = self.nees_below
        row["settle_time_tu"] = self.settle_time
        row["settle_time_days"] = float(self.units.time_to_days(self.settle_time))
        return row

    def to_dataframe(self) -> pd.DataFrame:
        """A tidy table: one row per (quantity, axis), normalized and physical values.

        Columns: ``filter``, ``quantity`` (rms, max, rms_norm, nees_inside, nees_above,
        nees_below, settle_time), ``axis`` (x … vz, position, velocity, or ""), ``normalized``,
        ``physical`` and ``unit`` (of the physical column).
        """
        rows = []
        units = ["km"] * 3 + ["m/s"] * 3
        for q, norm, phys in (
            ("rms", self.rms, self.rms_physical),
            ("max", self.max_abs, self.max_physical),
        ):
            for i, ax in enumerate(AXES):
                rows.append((q, ax, float(norm[i]), float(phys[i]), units[i]))
        rows.append(
            (
                "rms_norm",
                "position",
                self.rms_position,
                float(self.units.length_to_km(self.rms_position)),
                "km",
            )
        )
        rows.append(
            (
                "rms_norm",
                "velocity",
                self.rms_velocity,
                float(self.units.velocity_to_m_s(self.rms_velocity)),
                "m/s",
            )
        )
        for q in ("nees_inside", "nees_above", "nees_below"):
            v = getattr(self, q)
            f = np.nan if v is None else float(v)
            rows.append((q, "", f, f, "fraction"))
        rows.append(
            (
                "settle_time",
                "position",
                self.settle_time,
                float(self.units.time_to_days(self.settle_time)),
                "days",
            )
        )
        df = pd.DataFrame(rows, columns=["quantity", "axis", "normalized", "physical", "unit"])
        df.insert(0, "filter", self.name)
        return df


def _check(truth: Truth, estimate: Estimate) -> tuple[np.ndarray, np.ndarray | None]:
    if not isinstance(truth, Truth):
        raise TypeError(f"truth must be a simulation.Truth, got {type(truth).__name__}")
    if not isinstance(estimate, Estimate):
        raise TypeError(f"estimate must be a filters.Estimate, got {type(estimate).__name__}")
    n = len(truth)
    x = np.asarray(estimate.x, dtype=float)
    if x.shape != (n, 6):
        raise ValueError(
            f"estimate {estimate.name!r}: x must have shape ({n}, 6) like the truth, got {x.shape}"
        )
    t = np.asarray(estimate.t, dtype=float)
    if t.shape != (n,):
        raise ValueError(
            f"estimate {estimate.name!r}: t must have shape ({n},) like the truth, got {t.shape}"
        )
    atol = 1e-12 * max(1.0, float(np.abs(truth.t).max()))
    off = np.flatnonzero(~(np.abs(t - truth.t) <= atol))
    if off.size:
        i = int(off[0])
        raise ValueError(
            f"estimate {estimate.name!r}: t differs from the truth's times "
            f"(sample {i}: {t[i]!r} vs {truth.t[i]!r})"
        )
    P = None
    if estimate.P is not None:
        P = np.asarray(estimate.P, dtype=float)
        if P.shape != (n, 6, 6):
            raise ValueError(
                f"estimate {estimate.name!r}: P must have shape ({n}, 6, 6), got {P.shape}"
            )
    return x, P


def evaluate(truth: Truth, estimate: Estimate, *, settle_tol: float = 1e-5) -> Evaluation:
    """The metrics of `estimate` against `truth` (module notes give the definitions).

    Parameters
    ----------
    truth : Truth
    estimate : Estimate
        Must hold one row per truth sample, at the truth's times.
    settle_tol : float
        Position-error threshold (DU) of the time to settle; default 1e-5 DU ≈ 3.84 km.

    Returns
    -------
    Evaluation

    Raises
    ------
    ValueError
        An estimate of the wrong length or times, a P of the wrong shape, a bad threshold.
    """
    if not (np.isfinite(settle_tol) and settle_tol > 0):
        raise ValueError(f"settle_tol must be positive and finite, got {settle_tol!r}")
    x, P = _check(truth, estimate)
    units = truth.scenario.units
    e = truth.states - x
    rms = np.sqrt(np.mean(e**2, axis=0))
    max_abs = np.max(np.abs(e), axis=0)
    pos = np.linalg.norm(e[:, :3], axis=1)
    rms_pos = float(np.sqrt(np.mean(pos**2)))
    rms_vel = float(np.sqrt(np.mean(np.sum(e[:, 3:] ** 2, axis=1))))
    lo, hi = nees_bounds(6)
    nees = inside = above = below = None
    if P is not None:
        try:
            nees = np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])
        except np.linalg.LinAlgError:
            # Some P is singular: solve sample by sample; those samples get NaN (outside).
            nees = np.full(len(e), np.nan)
            for k in range(len(e)):
                try:
                    nees[k] = e[k] @ np.linalg.solve(P[k], e[k])
                except np.linalg.LinAlgError:
                    pass
        inside = float(np.mean((nees >= lo) & (nees <= hi)))
        above = float(np.mean(nees > hi))
        below = float(np.mean(nees < lo))
    bad = np.flatnonzero(~(pos < settle_tol))
    if bad.size == 0:
        settle = float(truth.t[0])
    elif bad[-1] == len(pos) - 1:
        settle = float("nan")
    else:
        settle = float(truth.t[bad[-1] + 1])
    return Evaluation(
        name=estimate.name,
        t=truth.t.copy(),
        error=e,
        rms=rms,
        max_abs=max_abs,
        rms_position=rms_pos,
        rms_velocity=rms_vel,
        nees=nees,
        nees_bounds=(lo, hi),
        nees_inside=inside,
        nees_above=above,
        nees_below=below,
        settle_time=settle,
        settle_tol=float(settle_tol),
        units=units,
    )


def compare(
    truth: Truth, estimates: Sequence[Estimate], *, settle_tol: float = 1e-5
) -> pd.DataFrame:
    """One row per filter (`Evaluation.summary`), indexed by the filter's name.

    Raises
    ------
    ValueError
        No estimates, two with the same name, or any error of `evaluate`.
    """
    ests = list(estimates)
    if not ests:
        raise ValueError("estimates is empty")
    names = [e.name for e in ests]
    if len(set(names)) != len(names):
        raise ValueError(f"estimate names must be unique, got {names}")
    rows = [evaluate(truth, e, settle_tol=settle_tol).summary() for e in ests]
    return pd.DataFrame(rows).set_index("filter")


# -- the posterior Cramér–Rao lower bound ----------------------------------------------------


@dataclass(frozen=True)
class Pcrlb:
    """The posterior Cramér–Rao lower bound of a scenario over time (`pcrlb`).

    Attributes
    ----------
    t : (n,) sample times (TU)
    position, velocity : (n,)
        RMS bounds √tr(P_pos), √tr(P_vel) of the position and velocity error norms (normalized):
        no estimator's RMS error norm can be smaller (under the module's assumptions).
    axes : (n, 6)
        Per-axis bounds √diag(P) (normalized).
    P : (n, 6, 6) or None
        The bound covariance J⁻¹ itself, with ``full=True``.
    scenario : Scenario
    runs : tuple of int
        The truth runs the bound was evaluated along (their information averaged); empty when
        explicit truths were given.
    seed : int or None
    noise_information : bool
        Whether the information in the range-dependent noise level is included.
    mismatch : float
        Largest |φ(x_k, d_k) − x_{k+1}| (DU or DU/TU): how well the CR3BP flown from each true
        state with its disturbance reproduces the next true state. Integrator tolerance for a
        CR3BP truth; large when the truth follows other dynamics.
    units : Units
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    axes: np.ndarray
    P: np.ndarray | None
    scenario: Scenario
    runs: tuple[int, ...]
    seed: int | None
    noise_information: bool
    mismatch: float
    units: Units

    def to_dataframe(self) -> pd.DataFrame:
        """One row per sample: t, position and velocity bounds (normalized, km, m/s), per axis."""
        df = pd.DataFrame({"t": self.t, "position": self.position, "velocity": self.velocity})
        df["position_km"] = self.units.length_to_km(self.position)
        df["velocity_m_s"] = self.units.velocity_to_m_s(self.velocity)
        for i, a in enumerate(AXES):
            df[a] = self.axes[:, i]
        return df


def _pcrlb_truths(
    scenario: Scenario, truth: Truth | Sequence[Truth] | None, seed: int | None, runs: Sequence[int]
) -> list[Truth]:
    if truth is None:
        return [simulate(scenario, seed=seed, run=r) for r in runs]
    truths = [truth] if isinstance(truth, Truth) else list(truth)
    if not truths:
        raise ValueError("truth: an empty sequence")
    for i, tr in enumerate(truths):
        if not isinstance(tr, Truth):
            raise TypeError(f"truth[{i}] must be a simulation.Truth, got {type(tr).__name__}")
        if tr.t.shape != truths[0].t.shape or not np.array_equal(tr.t, truths[0].t):
            raise ValueError(f"truth[{i}]: all truths must share the same sample times")
    return truths


def pcrlb(
    scenario: Scenario,
    *,
    truth: Truth | Sequence[Truth] | None = None,
    seed: int | None = None,
    run: int = 0,
    runs: int | Sequence[int] | None = None,
    P0: ArrayLike | None = None,
    noise_information: bool = True,
    full: bool = False,
) -> Pcrlb:
    """The posterior Cramér–Rao lower bound (PCRLB) of a scenario, in Rust (``src/pcrlb.rs``).

    Tichavský–Muravchik–Nehorai's recursion (IEEE TSP 1998, Proposition 1, eq. (21)) with the
    Jacobians along the true trajectory, in its covariance form for additive Gaussian noise,

        J_{k+1} = (Q_k + F_k J_k⁻¹ F_kᵀ)⁻¹ + H_{k+1}ᵀ R_{k+1}⁻¹ H_{k+1},

    from J₀ = P0⁻¹ (sample 0 adds H_0ᵀ R_0⁻¹ H_0, as the filters update with y₀ first),
    propagated as P = J⁻¹ (the held disturbance makes Q rank 3, or zero, so the information
    form's Q⁻¹ does not exist; the update uses whitened rows and Joseph's form, see the Rust
    module notes). F_k is the CR3BP state transition matrix along the truth (with the truth's
    held disturbance), Q_k = σ² Γ_k Γ_kᵀ with Γ_k = ∂x_{k+1}/∂d_k from the same variational
    integration and σ² the variance of the scenario's disturbance (uniform ±a: a²/3, Gaussian
    σ², none: 0). For uniform noise this is the *Gaussian-equivalent* bound, the bound of a
    Gaussian disturbance with the same covariance (a uniform density has no finite Fisher
    information, so no regular bound exists; the EKF likewise models it as Gaussian).

    The measurement is the filters': per visible body the bearing information H_bᵀH_b/W_b² (H_b
    of `filters.measurement_jacobian`, W_b the range-dependent weight of eq. ``sensor-noises``
    at the *true* range) and, with ``noise_information``, the Fisher information of the
    range-dependent noise level, 2d (W_b′/W_b)² ∇r_b ∇r_bᵀ (d = 3 additive, 2 tangent noise
    dimensions). Hidden bodies and outages give no information.

    **Which trajectory.** The exact PCRLB takes TMN's expectations over the distribution of
    trajectories. Here the Jacobians are evaluated along simulated truths: along run ``run``
    by default, or along several (``runs``), whose information matrices are averaged,
    P̄_k = (mean_r J_{r,k})⁻¹ (the expectation of the measurement information is exact that way;
    by convexity of the inverse, P̄_k ≤ mean_r P_{r,k}, so averaging information gives the lower
    of the two natural combinations). For the paper's disturbance the truths of different runs
    stay within ~1e-6 DU of each other over 0.1 TU, far inside the scale on which the Jacobians
    change, so one run and an average agree closely (`tests/test_pcrlb.py` checks this).

    The bound's prior is P0 (default `filters.default_P0`, diag(x̃(0)²)), as the filters
    assume: it bounds studies whose initial errors are drawn from N(0, P0)
    (``trade.monte_carlo(..., initial_error="drawn")``); the default fixed x̃(0) of a study is
    one draw, and the bound holds for it only on average.

    Parameters
    ----------
    scenario : Scenario
    truth : Truth or sequence of Truth, optional
        Truths to evaluate along (same sample times); default: simulated from the scenario.
    seed : int, optional
        Overrides ``scenario.seed`` for the simulated truths.
    run : int
        The run whose truth is used (when ``runs`` and ``truth`` are not given).
    runs : int or sequence of int, optional
        Average over these runs (an int n means runs 0 … n − 1).
    P0 : (6, 6) array, optional
        Prior covariance; default `filters.default_P0(scenario)`.
    noise_information : bool
        Include the information of the range-dependent noise level (default; the exact Fisher
        information of the simulated measurement). False gives the bound of the bearings'
        geometry only, which the filters' covariance approximates.
    full : bool
        Keep the (n, 6, 6) covariances in the result.

    Raises
    ------
    ValueError
        A bad scenario or P0; both ``truth`` and ``runs``; time-correlated bearing noise
        (``noise_cutoff_hz``: the recursion assumes white measurement noise); zero bearing
        noise (the bound is singular).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if scenario.noise_cutoff_hz is not None:
        raise ValueError(
            "scenario field 'noise_cutoff_hz': the PCRLB recursion assumes white bearing noise; "
            "time-correlated noise would need the noise in the state"
        )
    if truth is not None and runs is not None:
        raise ValueError("give either truth or runs, not both")
    if runs is None:
        run_list = [run]
    elif isinstance(runs, bool):
        raise ValueError(f"runs must be a positive integer or a sequence of runs, got {runs}")
    elif isinstance(runs, int):
        if runs < 1:
            raise ValueError(f"runs must be a positive integer or a sequence of runs, got {runs}")
        run_list = list(range(runs))
    else:
        run_list = [int(r) for r in runs]
        if not run_list:
            raise ValueError("runs: an empty sequence")
    truths = _pcrlb_truths(scenario, truth, seed, run_list)
    P0a = default_P0(scenario) if P0 is None else np.asarray(P0, dtype=float)
    if P0a.shape != (6, 6):
        raise ValueError(f"P0 must have shape (6, 6), got {P0a.shape}")
    runs = {
        "t": np.ascontiguousarray(truths[0].t, dtype=float),
        "states": np.ascontiguousarray(np.stack([tr.states for tr in truths]), dtype=float),
        "process": np.ascontiguousarray(
            np.stack([tr.process for tr in truths]), dtype=float
        ).reshape(len(truths), len(truths[0]) - 1, 3),
        "visible": np.ascontiguousarray(np.stack([tr.visible for tr in truths]), dtype=bool),
        "P0": np.ascontiguousarray(P0a),
    }
    model = {
        "noise": scenario.noise_model._spec(),
        "mode": scenario.noise_mode,
        "process_sigma": float(scenario.process_sigma),
        "noise_information": bool(noise_information),
        "rtol": scenario.rtol,
        "atol": scenario.atol,
    }
    out = _core._pcrlb(Cr3bp(scenario.mu), runs, model)
    P = out["P"]
    diag = np.einsum("kii->ki", P)
    return Pcrlb(
        t=np.array(truths[0].t, dtype=float),
        position=np.sqrt(diag[:, :3].sum(axis=1)),
        velocity=np.sqrt(diag[:, 3:].sum(axis=1)),
        axes=np.sqrt(diag),
        P=P if full else None,
        scenario=scenario,
        runs=tuple(run_list) if truth is None else (),
        seed=(scenario.seed if seed is None else int(seed)) if truth is None else None,
        noise_information=bool(noise_information),
        mismatch=float(out["mismatch"]),
        units=scenario.units,
    )


def monte_carlo_rms(errors: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Monte Carlo RMS of the position and velocity error norms over runs, per filter and sample.

    Parameters
    ----------
    errors : (n_runs, n_filters, n_samples, 6)
        As returned by ``trade.monte_carlo(..., keep_errors=True)``.

    Returns
    -------
    position, velocity : (n_filters, n_samples)
        √(mean over runs of ‖e_pos‖²) and the same for velocity (NaN where a run failed).
    """
    e = np.asarray(errors, dtype=float)
    if e.ndim != 4 or e.shape[-1] != 6:
        raise ValueError(f"errors must have shape (n_runs, n_filters, n_samples, 6), got {e.shape}")
    sq = e**2
    return (
        np.sqrt(sq[..., :3].sum(axis=-1).mean(axis=0)),
        np.sqrt(sq[..., 3:].sum(axis=-1).mean(axis=0)),
    )


def plot_pcrlb(  # type: ignore[no-untyped-def]
    bound: Pcrlb,
    errors: ArrayLike | None = None,
    names: Sequence[str] | None = None,
    *,
    every: int = 1,
):
    """Monte Carlo RMS of each filter against the PCRLB over time: position (km) and velocity
    (m/s) error norms, log scale. Returns a `matplotlib.figure.Figure` (made without pyplot).

    Parameters
    ----------
    bound : Pcrlb
    errors : (n_runs, n_filters, n_samples, 6), optional
        From ``trade.monte_carlo(..., keep_errors=True)`` on the same scenario.
    names : sequence of str, optional
        Filter names, in the order of ``errors``' second axis.
    every : int
        Plot every ``every``-th sample.
    """
    from matplotlib.figure import Figure

    if not isinstance(bound, Pcrlb):
        raise TypeError(f"bound must be a Pcrlb, got {type(bound).__name__}")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    u = bound.units
    fig = Figure(figsize=(11, 4), layout="constrained")
    axes = fig.subplots(1, 2, sharex=True)
    s = slice(None, None, every)
    t_days = np.asarray(u.time_to_days(bound.t))
    scale = (u.length_km, 1e3 * u.velocity_km_s)
    if errors is not None:
        pos, vel = monte_carlo_rms(errors)
        if pos.shape[1] != bound.t.size:
            raise ValueError(
                f"errors have {pos.shape[1]} samples, the bound has {bound.t.size}: not the same "
                "scenario"
            )
        labels = list(names) if names is not None else [f"filter {i}" for i in range(len(pos))]
        if len(labels) != len(pos):
            raise ValueError(f"names: {len(labels)} names for {len(pos)} filters")
        n_runs = np.shape(errors)[0]
        for ax, rms, k in zip(axes, (pos, vel), scale, strict=True):
            for name, r in zip(labels, rms, strict=True):
                ax.semilogy(t_days[s], k * r[s], lw=0.9, label=f"{name} (MC RMS, {n_runs} runs)")
    for ax, b, k, what, unit in zip(
        axes,
        (bound.position, bound.velocity),
        scale,
        ("position", "velocity"),
        ("km", "m/s"),
        strict=True,
    ):
        ax.semilogy(t_days[s], k * b[s], "k--", lw=1.4, label="PCRLB")
        ax.set_title(f"{what} error norm")
        ax.set_xlabel("t (days)")
        ax.set_ylabel(f"RMS ({unit})")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    return fig
