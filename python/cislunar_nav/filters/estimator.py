"""The configurable estimator: the native EKF or UKF with dynamic model compensation, a robust
measurement update, χ² gating and the extended H∞ correction (`src/estimator.rs`).

- **Dynamic model compensation** (Tapley, Schutz & Born 2004, §4.9): three first-order
  Gauss–Markov acceleration states, ȧ = −a/τ + w with E[w wᵀ] = 2σ_a²/τ δ, entering the
  velocity rates; the discrete transition and process noise are exact for the frozen Jacobian
  (`src/dmc.rs`, checked against the Van Loan exponential). Defaults τ = 2 TU (8.7 days),
  σ_a = 4e-3 DU/TU² (≈ 1.1e-5 m/s², the size of the Sun's tidal acceleration on the NRHO).
- **Robust updates** (`src/robust_update.rs`): ``"huber"`` (Huber M-estimation by iterated
  reweighting, Karlgaard & Schaub 2007; ``update_parameter`` k, default 1.345), ``"student_t"``
  (the variational-Bayes update of Piché, Särkkä & Hartikainen 2012 with one scale per body;
  ``update_parameter`` ν, default 3), and χ²₃ gating of each body's marginal innovation
  (``gate``, e.g. 16.27 for a 0.1 % false-rejection rate).
- **Extended H∞ filter** (Simon 2006, §11.3, eq. 11.89): P⁺ = (P⁻⁻¹ + Hᵀ R⁻¹ H − γ⁻² S)⁻¹, the
  existence condition checked at every sample; ``on_infeasible="error"`` stops with
  `cislunar_nav.HinfInfeasibleError` (``.step``, ``.t``), ``"ekf"`` keeps that step's Kalman
  update and lists the step in ``info["infeasible"]``. γ = ∞ is the EKF.
- **Adaptive compensation by an IMM bank** (`Imm`, `src/imm.rs`; Blom & Bar-Shalom 1988): EKFs
  with different compensation levels (σ_a = 0 the plain model) weighted by their innovation
  likelihoods and mixed through a Markov chain, so that the compensation acts only where the
  data ask for it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._core import InputError
from ..simulation import Truth
from .estimate import Estimate
from .filter_model import _filter_arrays, _setup

#: The default correlation time τ (TU) and steady-state σ_a (DU/TU²) of `Dmc`.
DMC_TAU = 2.0
DMC_SIGMA = 4e-3
#: Default parameters of the robust updates: Huber's k (95 % Gaussian efficiency) and ν.
HUBER_K = 1.345
STUDENT_T_DOF = 3.0
#: χ²₃ quantile 0.999: a gate that rejects 0.1 % of Gaussian samples.
GATE_CHI2_3 = 16.2662361962381
_UPDATES = ("linear", "huber", "student_t")


@dataclass(frozen=True)
class Dmc:
    """Three first-order Gauss–Markov acceleration states (module notes).

    Parameters
    ----------
    tau : float
        Correlation time τ (TU), positive.
    sigma : float
        Steady-state 1-σ per axis (DU/TU²), non-negative; 0 is the plain filter.
    """

    tau: float = DMC_TAU
    sigma: float = DMC_SIGMA


#: The IMM bank's default probability per sample of leaving a mode (`Imm`).
IMM_SWITCH = 1e-6
_PROBABILITIES = ("bayes", "fixed")


@dataclass(frozen=True)
class Imm:
    """An interacting multiple-model bank of EKFs, one per compensation level (module notes).

    Each sample mixes the modes' estimates through the Markov chain, runs each mode's EKF
    (`Dmc` compensation; ``sigma=0`` is the plain model, whose accelerations are zero), weighs
    the modes by the Gaussian likelihood of their innovations (Bayes' rule) and returns the
    moment-matched mixture (Bar-Shalom, Li & Kirubarajan 2001, §11.6.6).

    Parameters
    ----------
    modes : sequence of Dmc
        1 to 4 modes; default the plain EKF and the default compensation (τ = 2 TU,
        σ_a = 4e-3).
    switch : float
        Probability per sample of leaving a mode, spread evenly over the others (default
        1e-6: a mode lasts ~1e6 samples, 116 days at 10 s; module notes).
    transition : array_like (M, M), optional
        The full Markov matrix (rows sum to 1) instead of `switch`.
    initial : sequence of float, optional
        Initial mode probabilities (default uniform).
    probabilities : {"bayes", "fixed"}
        ``"fixed"`` holds μ at `initial` (a fixed mixture of the modes).
    """

    modes: tuple[Dmc, ...] = (Dmc(sigma=0.0), Dmc())
    switch: float = IMM_SWITCH
    transition: Any = None
    initial: Any = None
    probabilities: str = "bayes"

    def _spec(self) -> dict[str, Any]:
        """The dict the core's ``ImmSpec`` reads (values checked there)."""
        modes = tuple(self.modes)
        if not modes or not all(isinstance(m, Dmc) for m in modes):
            raise InputError(f"imm modes must be a non-empty sequence of Dmc, got {self.modes!r}")
        n = len(modes)
        if self.transition is None:
            sw = float(self.switch)
            if not 0.0 <= sw <= 1.0:
                raise InputError(f"imm switch must be in [0, 1], got {self.switch!r}")
            off = sw / (n - 1) if n > 1 else 0.0
            pi = np.full((n, n), off)
            np.fill_diagonal(pi, 1.0 - sw if n > 1 else 1.0)
        else:
            pi = np.asarray(self.transition, dtype=float)
            if pi.shape != (n, n):
                raise InputError(f"imm transition must be {n} x {n}, got shape {pi.shape}")
        mu0 = np.full(n, 1.0 / n) if self.initial is None else np.asarray(self.initial, float)
        return {
            "modes": [(float(m.tau), float(m.sigma)) for m in modes],
            "transition": pi.tolist(),
            "initial": [float(v) for v in np.ravel(mu0)],
            "probabilities": str(self.probabilities),
        }


@dataclass(frozen=True)
class EstimatorSettings:
    """What an estimator adds to the native EKF or UKF (module notes).

    Parameters
    ----------
    base : {"ekf", "ukf"}
    dmc : Dmc, optional
        Model compensation; None for none.
    update : {"linear", "huber", "student_t"}
    update_parameter : float, optional
        Huber's k (default 1.345) or the Student-t ν (default 3); ``inf`` is the linear update.
    gate : float, optional
        χ²₃ threshold of each body's innovation (None: no gating).
    gamma : float, optional
        γ of the extended H∞ filter (EKF only); None for none.
    hinf_weight : array_like (6, 6), optional
        S; default diag(1, 1, 1, 0, 0, 0), the position error.
    on_infeasible : {"error", "ekf"}
        What a step that violates the existence condition does.
    stm : {"magnus", "variational"}
        The EKF's F (as `ekf`).
    sigma_points : (alpha, beta, kappa)
        The UKF's Merwe points of the 6-state (as `ukf`).
    imm : Imm, optional
        An IMM bank of compensation levels (EKF, linear update, no gate, γ or `dmc`).
    """

    base: str = "ekf"
    dmc: Dmc | None = None
    update: str = "linear"
    update_parameter: float | None = None
    gate: float | None = None
    gamma: float | None = None
    hinf_weight: Any = None
    on_infeasible: str = "error"
    stm: str = "magnus"
    sigma_points: tuple[float, float, float] = field(default=(1.0, 2.0, 0.0))
    imm: Imm | None = None

    def _spec(self) -> dict[str, Any]:
        """The dict the core's ``EstimatorSpec`` reads (values checked there)."""
        if self.update not in _UPDATES:
            raise InputError(f"update must be one of {_UPDATES}, got {self.update!r}")
        param = self.update_parameter
        if param is None:
            param = {"huber": HUBER_K, "student_t": STUDENT_T_DOF}.get(self.update, math.inf)
        if self.dmc is not None and not isinstance(self.dmc, Dmc):
            raise InputError(f"dmc must be a Dmc or None, got {self.dmc!r}")
        if self.imm is not None and not isinstance(self.imm, Imm):
            raise InputError(f"imm must be an Imm or None, got {self.imm!r}")
        w = (
            np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
            if self.hinf_weight is None
            else self.hinf_weight
        )
        return {
            "base": str(self.base),
            "stm": str(self.stm),
            "sigma_points": tuple(float(v) for v in self.sigma_points),
            "dmc": None if self.dmc is None else (float(self.dmc.tau), float(self.dmc.sigma)),
            "update": self.update,
            "update_parameter": float(param),
            "gate": None if self.gate is None else float(self.gate),
            "gamma": None if self.gamma is None else float(self.gamma),
            "hinf_weight": np.ascontiguousarray(w, dtype=float),
            "on_infeasible": str(self.on_infeasible),
            "imm": None if self.imm is None else self.imm._spec(),
        }


def estimator(
    truth: Truth,
    settings: EstimatorSettings | None = None,
    *,
    scenario: Any = None,
    x0: ArrayLike | None = None,
    P0: ArrayLike | None = None,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    name: str = "estimator",
) -> Estimate:
    """The configurable estimator (module notes) on a truth run, natively in Rust.

    The model (dynamics, h, R, Q, P0) is that of `ekf` and `ukf`; with default settings it is
    the native EKF, operation for operation.

    Parameters
    ----------
    truth : Truth
        Gives the times, the measurements and the visibility.
    settings : EstimatorSettings, optional
        Default: the plain EKF.
    scenario, x0, P0, Q, R : optional
        As `ekf` (P0 and x0 of the position–velocity state; the compensation states start
        at 0 with variance σ_a²).
    name : str

    Returns
    -------
    Estimate
        As `ekf`; ``info`` also holds ``accel`` (n, 3) the estimated accelerations (empty
        without compensation), ``gated`` (n, 2) the bodies the gate rejected, and
        ``infeasible`` the samples where the H∞ condition failed (``on_infeasible="ekf"``),
        and ``mode_probabilities`` (n, M) an IMM bank's μ after each sample (empty without;
        a bank's ``accel`` is the mixture's and its ``nis`` the most probable mode's).
    """
    settings = EstimatorSettings() if settings is None else settings
    if not isinstance(settings, EstimatorSettings):
        raise InputError(f"settings must be an EstimatorSettings, got {settings!r}")
    s = _setup(truth, scenario, x0, P0, Q, R)
    data, model = _filter_arrays(truth, s)
    start = time.perf_counter()
    out = _core._estimator_run(s.system, data, model, settings._spec())
    wall = time.perf_counter() - start
    info = {
        "used": out["used"],
        "nis": out["nis"],
        "accel": out["accel"],
        "gated": out["gated"],
        "infeasible": out["infeasible"],
        "mode_probabilities": out["mode_probabilities"],
        "sqrt_fallbacks": int(out["sqrt_fallbacks"]),
        "wall_time_s": wall,
        "seconds_per_step": wall / len(truth),
        "backend": "rust",
    }
    return Estimate(name, truth.t.copy(), out["x"], out["P"], info)


def smallest_feasible_gamma(
    truth: Truth,
    settings: EstimatorSettings,
    *,
    gamma_range: tuple[float, float] = (1e-6, 1.0),
    rel_tol: float = 0.01,
    scenario: Any = None,
    x0: ArrayLike | None = None,
    P0: ArrayLike | None = None,
) -> float:
    """The smallest γ for which the extended H∞ filter meets its existence condition at every
    sample of `truth`, by bisection on log γ (each trial a whole run).

    Feasibility is monotone in γ for the exact recursion (a larger γ subtracts less
    information); along a nonlinear run the linearization points change with γ, so the
    search assumes it.

    Parameters
    ----------
    truth : Truth
    settings : EstimatorSettings
        An H∞ estimator (``gamma`` set; its value is replaced).
    gamma_range : (float, float)
        The bracket; its upper end must be feasible.
    rel_tol : float
        Relative width at which the bisection stops, in [1e-12, 1) (a finer one would
        never end: the bracket stops shrinking at two neighbouring floats).
    scenario, x0, P0 : optional
        As `estimator`.

    Returns
    -------
    float
        The smallest feasible γ found (within ``rel_tol`` above the threshold).
    """
    if not isinstance(settings, EstimatorSettings) or settings.gamma is None:
        raise InputError("settings must be an EstimatorSettings with gamma set")
    s = _setup(truth, scenario, x0, P0, None, None)
    data, model = _filter_arrays(truth, s)
    lo, hi = (float(v) for v in gamma_range)
    return float(
        _core._smallest_feasible_gamma(
            s.system, data, model, settings._spec(), (lo, hi, float(rel_tol))
        )
    )


#: Named estimators of the bake-off and of ``trade.monte_carlo``'s ``"est:<name>"`` filters.
#: The extended H∞ filters use S on the position and γ about 1.5 times the smallest feasible γ
#: over 1 TU of the paper's scenario (`smallest_feasible_gamma`: 1.36e-3 alone, 1.80e-3 with
#: compensation, set by the prior P0 at the first samples): 2e-3 and 3e-3. Closer to the limit
#: the condition fails later in a run too (γ = 2e-3 with compensation on the bicircular truth:
#: 410 steps from t ≈ 1.5 TU) and the inflated gain diverges; they fall back to the EKF update
#: where a run violates the condition.
PRESETS: dict[str, EstimatorSettings] = {
    "ekf+dmc": EstimatorSettings(dmc=Dmc()),
    "ukf+dmc": EstimatorSettings(base="ukf", dmc=Dmc()),
    "ekf+huber": EstimatorSettings(update="huber"),
    "ekf+student_t": EstimatorSettings(update="student_t"),
    "ekf+gate": EstimatorSettings(gate=GATE_CHI2_3),
    "ukf+huber": EstimatorSettings(base="ukf", update="huber"),
    "ehinf": EstimatorSettings(gamma=2e-3, on_infeasible="ekf"),
    "ehinf+dmc": EstimatorSettings(gamma=3e-3, dmc=Dmc(), on_infeasible="ekf"),
    "ekf+dmc+student_t": EstimatorSettings(dmc=Dmc(), update="student_t"),
    "ekf+imm": EstimatorSettings(imm=Imm()),
}
