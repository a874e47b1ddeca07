"""Truth runs: `simulate` a scenario in Rust, and the `Truth` it returns."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _core
from .._core import Cr3bp
from ..ephemeris import de421_path, tdb_seconds
from ..sensing import ARCSEC, EARTH_RADIUS_KM, MOON_RADIUS_KM, SUN_RATE

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover
    pass

from .._core import InputError
from .scenario import Scenario


@dataclass(frozen=True)
class Truth:
    """A truth run: one row per sample.

    Attributes
    ----------
    t : (n,) sample times (TU)
    states : (n, 6) true states
    measurements : (n, 6) noisy LOS vectors (Earth, Moon); a hidden body's part is NaN
    visible : (n, 2) bool, Earth and Moon measured
    ranges : (n, 2) closed-form ranges of the noisy bearings (no fallback)
    range_status : (n,) `sensing.RangeStatus` codes
    one_minus_c2 : (n,) conditioning 1 − c² of each sample
    process : (n − 1, 3) disturbance held on [t_k, t_{k+1})
    sigmas : (n, 2) bearing-noise weights (W1, W2) at the true ranges (rad)
    visibility : (n,) visibility codes (`sensing.Visibility` decodes them; bit 64: dropped)
    scenario : the Scenario
    seed, run : the generator stream
    """

    t: np.ndarray
    states: np.ndarray
    measurements: np.ndarray
    visible: np.ndarray
    ranges: np.ndarray
    range_status: np.ndarray
    one_minus_c2: np.ndarray
    process: np.ndarray
    sigmas: np.ndarray
    visibility: np.ndarray
    scenario: Scenario
    seed: int
    run: int

    @property
    def true_ranges(self) -> np.ndarray:
        """(n, 2) ranges of the true states."""
        from ..sensing import ranges

        return ranges(Cr3bp(self.scenario.mu), self.states)

    @property
    def dropped(self) -> np.ndarray:
        """(n,) bool: the sample was lost to the dropout fault."""
        from ..sensing import _BITS

        return (self.visibility & _BITS["dropped"]) != 0

    def __len__(self) -> int:
        return int(self.t.size)


def _truth_spec(scenario: Scenario) -> dict[str, Any]:
    """The truth of `scenario` as the core reads it (`_core._simulate`, `_core._monte_carlo`;
    ``src/python/scenario.rs``, TruthSpec): the core's units, options by name."""
    outages = np.asarray(scenario.outages, dtype=float).reshape(-1, 2)
    earth_outages = np.asarray(scenario.earth_outages, dtype=float).reshape(-1, 2)
    direction = tuple(float(v) for v in scenario.unmodeled_direction)
    return {
        "x0": np.asarray(scenario.x0, dtype=float),
        "truth_model": scenario.truth_model,
        "unmodeled_kind": scenario.unmodeled_kind,
        "unmodeled_level": scenario.unmodeled_accel,
        "unmodeled_direction": direction,
        "los_bias": scenario.los_bias_arcsec * ARCSEC,
        "los_bias_body": scenario.los_bias_body,
        "student_t_dof": None if scenario.student_t_dof is None else float(scenario.student_t_dof),
        "dropout_probability": float(scenario.dropout_probability),
        "earth_outages": np.ascontiguousarray(earth_outages),
        "duration": scenario.duration,
        "dt": scenario.dt,
        "process_kind": scenario.process_noise,
        "process_level": scenario.process_level,
        "noise": scenario.noise_model._model,
        "mode": scenario.noise_mode,
        "correlation_time": scenario.correlation_time,
        "earth_radius": EARTH_RADIUS_KM / scenario.units.length_km,
        "moon_radius": MOON_RADIUS_KM / scenario.units.length_km,
        "sun_exclusion": None
        if scenario.sun_exclusion_deg is None
        else math.radians(scenario.sun_exclusion_deg),
        "sun_phase": scenario.sun_phase,
        "sun_rate": SUN_RATE,
        "outages": np.ascontiguousarray(outages),
        "range_threshold": scenario.range_threshold,
        "rtol": scenario.rtol,
        "atol": scenario.atol,
        "epoch": tdb_seconds(scenario.epoch),
        "ephemeris_path": de421_path() if scenario.truth_model == "ephemeris" else None,
    }


def simulate(scenario: Scenario, *, seed: int | None = None, run: int = 0) -> Truth:
    """Simulate the truth of a scenario (Rust, interpreter lock released).

    Parameters
    ----------
    scenario : Scenario
    seed : int, optional
        Overrides ``scenario.seed``.
    run : int
        Generator stream (Monte Carlo run index).

    Raises
    ------
    ValueError
        A bad scenario, or a trajectory that leaves the scenario's box (the field 'box').

    Returns
    -------
    Truth
        The run's samples (states, measurements, visibility, ranges, disturbance).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    seed = scenario.seed if seed is None else int(seed)
    if seed < 0 or run < 0:
        raise InputError("seed and run must be non-negative")
    out = _core._simulate(Cr3bp(scenario.mu), _truth_spec(scenario), seed, run)
    code = out["visibility"]
    visible = np.column_stack(
        [(code & out["earth_hidden_mask"]) == 0, (code & out["moon_hidden_mask"]) == 0]
    )
    truth = Truth(
        t=out["t"],
        states=out["states"],
        measurements=out["measurements"],
        visible=visible,
        ranges=out["ranges"],
        range_status=out["range_status"],
        one_minus_c2=out["one_minus_c2"],
        process=out["process"],
        sigmas=out["sigmas"],
        visibility=code,
        scenario=scenario,
        seed=seed,
        run=run,
    )
    rho = truth.true_ranges
    b = scenario.box
    for k, (lo, hi, name) in enumerate(((b[0], b[1], "r1"), (b[2], b[3], "r2"))):
        bad = np.flatnonzero((rho[:, k] < lo) | (rho[:, k] > hi))
        if bad.size:
            i = bad[0]
            raise InputError(
                f"scenario field 'box': the trajectory leaves it, {name} = {rho[i, k]:.6g} "
                f"outside [{lo}, {hi}] at t = {truth.t[i]:.6g} TU"
            )
    return truth
