"""The H∞ observer of paper eq. ``obs`` with a synthesized gain, run in Rust."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._arrays import as_flag, as_number, as_real
from .._core import InputError
from ..simulation import Truth
from .estimate import Estimate
from .filter_model import check_truth, nonfinite_measurements


def _pair(v: Any, name: str, what: str) -> tuple[Any, Any]:
    """`v` as a pair, or an InputError naming the argument (indexing gave IndexError)."""
    try:
        items = tuple(v)
    except TypeError:
        items = ()
    if len(items) != 2:
        raise InputError(f"{name} must be a pair {what}, got {v!r}")
    return items[0], items[1]


def observer_core(
    model: Any,
    L: np.ndarray,
    settings: dict[str, Any],
    dmc: Any | None = None,
    wrap: Any | None = None,
) -> Any:
    """The core's H∞ observer (`_core.HinfObserverCore`) with these settings.

    Parameters
    ----------
    model : LpvModel
        The design's model: μ, and the noise weights W_b a saturated injection is measured in.
    L : ndarray (6, 6), or (9, 6) with `dmc`
        The observer gain.
    settings : dict
        `HinfObserver.settings`: ``range_threshold`` (conditioning threshold on 1 − c²),
        ``clamp_box`` ((r1_min, r1_max, r2_min, r2_max) or None), ``discretization``,
        ``one_body``, ``saturation`` (δ or None), ``range_policy`` and ``range_tolerance``.
    dmc : filters.Dmc, optional
        The acceleration states of a compensated design (`guaranteed_cost.synthesize_h2`'s
        ``dmc``; ``src/observer/compensated.rs``).
    wrap : callable, optional
        A scheduled design's ``wrap_core`` (`scheduled.ScheduledDesign`, the arc and clock
        designs), which makes the core evaluate the design's gain at each sample.

    Returns
    -------
    _core.HinfObserverCore, or the design's scheduled core around it
    """
    spec = None if dmc is None else (float(dmc.tau), float(dmc.sigma))
    core = _core.HinfObserverCore(model._spec(), L, settings, spec)
    return core if wrap is None else wrap(core)


class HinfObserver:
    """The H∞ observer of paper eq. ``obs`` with a synthesized gain, run in Rust.

    Each sample: ρ from the closed-form range solver on the noisy bearings (the estimate's
    ranges when the sample is flagged or a body hidden), clamped to the design's box unless
    told otherwise; then one step over the sample interval, stable for any pole speed. A
    hidden body's channel is not used; a visible body with a non-finite measurement is a
    missing measurement and treated as hidden (`nonfinite_measurements`).

    Discretizations (``src/observer.rs``): "predictor" (the default for a continuous gain)
    advances the estimate with the
    CR3BP and corrects it with the exact solution of the frozen linear error dynamics driven
    by the held innovation, so with no noise it tracks the truth to integration accuracy;
    "zoh" is eq. ``obs`` with the measurement and ρ held over the interval, solved exactly,
    whose error with no noise is the hold itself (first order in Δt, 2e-5 DU at 10 s);
    "sampled" runs a per-sample gain L_d (`discrete_synthesis.synthesize_sampled`, at its Δt):
    the CR3BP predicts and x̂_{k+1} = x̄(Δt) − L_d ν_k corrects once per sample.

    A compensated design (``design.dmc``, `guaranteed_cost.synthesize_h2` with ``dmc``) runs
    with its three acceleration states: the CR3BP with the acceleration â e^(−t/τ) predicts, â
    decays by e^(−Δt/τ), and the exact exponential of the 9-state error dynamics corrects
    (``src/observer/compensated.rs``); they start at zero. Not with "sampled".

    Parameters
    ----------
    design : ObserverDesign
        From `cislunar_nav.synthesis.synthesize`.
    range_threshold : float
        Conditioning threshold on 1 − c².
    clamp_to_box : bool
        Clamp ρ to ``design.box``.
    discretization : {"predictor", "zoh", "sampled"}, optional
        Default "sampled" for a per-sample gain (a design marked ``per_sample``,
        `discrete_synthesis.SampledH2Design`, at its ``dt``), which runs with no other;
        "predictor" for a continuous one, which does not run "sampled" (its L is per TU, not
        per sample).
    saturation : float, optional
        δ of a saturated ("stubborn") injection: each body's innovation is capped at δ times
        the design's noise weight W_b(r_b) (the gain's columns of that body scaled by
        c_b = min(1, δ W_b / ‖ν_b‖)), so one outlier moves the estimate by a bounded amount.
        The design's certificate holds, with γ of `sector_certificate`, while every innovation
        stays below δ / α noise weights (`smallest_certified_alpha`; ``src/bounded_injection.rs``).
        Default None: the linear injection of eq. ``obs``.
    range_policy : {"clamp", "reject"}
        ``"clamp"`` (default) moves the closed-form ρ onto the box; ``"reject"`` uses the
        estimate's ranges when the closed form leaves the box or departs from them by more than
        `range_tolerance` (relative): an outlier bearing makes ranges tens of per cent off,
        the noise ~0.3 %.
    range_tolerance : float
        The relative tolerance of ``"reject"`` (default 0.05).
    one_body : {"predict", "partial"}
        A sample with one body hidden: ``"predict"`` (default) makes no correction, as with
        both hidden; ``"partial"`` corrects with the visible body's three columns of L. The
        gain is designed and certified for both bearings; with one alone the loop has no
        certificate and is unstable near perilune: in the 14 h Earth-occultation stress case
        (`Scenario.stress`) ``"partial"`` takes the error from ~130 km to ~8 700 km and flags
        every run diverged; with ``"predict"`` 20 runs of 3 TU give an RMS of 217 km and at
        worst 1 900 km (README, "Robustness").
    name : str
    """

    def __init__(
        self,
        design: Any,
        *,
        range_threshold: float = 1e-3,
        clamp_to_box: bool = True,
        discretization: str | None = None,
        one_body: str = "predict",
        saturation: float | None = None,
        range_policy: str = "clamp",
        range_tolerance: float = 0.05,
        name: str = "H∞",
    ) -> None:
        self.sample_dt = per_sample_dt(design)
        if discretization is None:
            discretization = "predictor" if self.sample_dt is None else "sampled"
        _check_discretization(discretization, self.sample_dt)
        if one_body not in ("predict", "partial"):
            raise InputError(f'one_body must be "predict" or "partial", got {one_body!r}')
        self.discretization = discretization
        self.one_body = one_body
        self.design = design
        self.L = np.ascontiguousarray(design.L, dtype=float)
        self.mu = float(design.model.mu)
        self.range_threshold = float(range_threshold)
        self.clamp_box = tuple(design.box) if clamp_to_box else None
        self.saturation = None if saturation is None else as_number(saturation, "saturation")
        self.range_policy = range_policy
        self.range_tolerance = as_number(range_tolerance, "range_tolerance")
        self.name = name
        self.dmc = getattr(design, "dmc", None)
        # The core checks the values (δ, the policy, the tolerance) and names the field.
        self._core = self._build_core()

    def __repr__(self) -> str:
        # An H∞ design certifies γ; the H2 designs (mixed ones may bound γ too) an RMS bound.
        gamma = getattr(self.design, "gamma", getattr(self.design, "gamma_bound", None))
        bound = getattr(self.design, "rms_bound_km", None)
        cert = f"gamma={gamma:.4g}, " if gamma is not None else ""
        cert += f"rms_bound_km={bound:.4g}, " if bound is not None else ""
        return (
            f"HinfObserver({self.name!r}, {cert}"
            f"discretization={self.discretization!r}, one_body={self.one_body!r}, "
            f"clamp_to_box={self.clamp_box is not None})"
        )

    @property
    def settings(self) -> dict[str, Any]:
        """Everything but the model and the gain, as the core takes it (`observer_core`)."""
        return {
            "range_threshold": self.range_threshold,
            "clamp_box": self.clamp_box,
            "discretization": self.discretization,
            "one_body": self.one_body,
            "saturation": self.saturation,
            "range_policy": self.range_policy,
            "range_tolerance": self.range_tolerance,
        }

    def _build_core(self) -> Any:
        # Built once: run() and step() use the same core observer (and `trade` passes it on).
        # A scheduled design (L(θ), L(t), the arcs' gains) wraps it to pick its gain per sample.
        wrap = getattr(self.design, "wrap_core", None)
        return observer_core(self.design.model, self.L, self.settings, self.dmc, wrap)

    def __getstate__(self) -> dict[str, Any]:
        # The core object is not picklable; it is rebuilt from the settings.
        return {k: v for k, v in self.__dict__.items() if k != "_core"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # A state pickled before per-sample gains were told apart has no sample_dt: derive it,
        # and refuse a per-sample gain saved with a continuous step (it ran as L_d per TU).
        state.setdefault("sample_dt", per_sample_dt(state["design"]))
        _check_discretization(state["discretization"], state["sample_dt"])
        self.__dict__.update(state)
        self._core = self._build_core()

    def step(
        self,
        x_hat: ArrayLike,
        y_m: ArrayLike,
        dt: float,
        *,
        visible: tuple[bool, bool] = (True, True),
        rho: tuple[float, float] | None = None,
    ) -> np.ndarray:
        """x̂ after one sample interval `dt` using measurement `y_m` (6,).

        Parameters
        ----------
        x_hat : array_like (6,), or (9,) with the accelerations of a compensated design
            Estimate at the start of the interval.
        y_m : array_like (6,)
            The measurement (ê₁, ê₂) at the start of the interval. A body whose three
            components are not all finite is treated as hidden (missing measurement), the
            policy of every estimator (`nonfinite_measurements`).
        dt : float
            Sample interval (TU).
        visible : (bool, bool)
            Earth and Moon measured.
        rho : (float, float), optional
            Ranges to use instead of the range solver's.

        Returns
        -------
        ndarray (6,), or (9,) with the accelerations
            The estimate at the end of the interval.
        """
        check_sample_interval(self.sample_dt, as_number(dt, "dt"), self.name)
        x = np.ascontiguousarray(as_real(x_hat, "x_hat"))
        y = np.ascontiguousarray(as_real(y_m, "y_m"))
        n = 6 if self.dmc is None else 9
        for name, a, m in (("x_hat", x, n), ("y_m", y, 6)):
            if a.shape != (m,):
                raise InputError(f"{name} must have shape ({m},), got {a.shape}")
        visible = _pair(visible, "visible", "(earth, moon) flags")
        if rho is not None:
            rho = as_real(rho, "rho")
            if rho.shape != (2,):
                raise InputError(f"rho must be a pair (r1, r2), got shape {rho.shape}")
        out = self._core.step(
            x,
            y,
            as_number(dt, "dt"),
            visible=(as_flag(visible[0], "visible[0]"), as_flag(visible[1], "visible[1]")),
            rho=None if rho is None else (float(rho[0]), float(rho[1])),
        )
        return out["x"]

    def run(
        self,
        truth: Truth,
        *,
        x0: ArrayLike | None = None,
        rho: str = "measured",
        los: str = "measured",
    ) -> Estimate:
        """Run over a whole truth.

        Parameters
        ----------
        truth : Truth
        x0 : array_like, optional
            Initial estimate; default the scenario's x̂(0).
        rho : {"measured", "truth"}
            ρ from the noisy bearings (the paper's setting) or from the true states.
        los : {"measured", "truth"}
            The lines of sight a scheduled gain (`scheduled.ScheduledDesign`) is evaluated
            at: the measured bearings, or the true states'.

        Returns
        -------
        Estimate
            x̂ at every sample (no covariance); ``info`` holds the ρ used, the range status,
            whether ρ was clamped or rejected (``range_policy="reject"``), ``nonfinite``
            (n, 2): the visible bodies whose measurement was not finite and was treated as
            missing (`nonfinite_measurements`), and for a compensated design ``accel`` (n, 3),
            the acceleration estimates (DU/TU²).
        """
        check_truth(truth)
        check_sample_interval(self.sample_dt, float(truth.scenario.dt), self.name)
        if rho not in ("measured", "truth"):
            raise InputError(f'rho must be "measured" or "truth", got {rho!r}')
        if los not in ("measured", "truth"):
            raise InputError(f'los must be "measured" or "truth", got {los!r}')
        x0a = truth.scenario.x0_hat if x0 is None else as_real(x0, "x0")
        if x0a.shape != (6,):
            raise InputError(f"x0 must have shape (6,), got {x0a.shape}")
        arrays = (
            np.ascontiguousarray(truth.t, dtype=float),
            np.ascontiguousarray(truth.measurements, dtype=float),
            np.ascontiguousarray(truth.visible, dtype=bool),
            np.ascontiguousarray(x0a, dtype=float),
        )
        if los == "truth":
            if rho == "truth":
                raise InputError('rho="truth" with los="truth" is not available')
            out = _core._run_with_los(self._core, *arrays, _true_los(truth))
        else:
            out = self._core.run(
                *arrays, rho=np.ascontiguousarray(truth.true_ranges) if rho == "truth" else None
            )
        info = {k: out[k] for k in ("rho", "status", "clamped", "rejected", "structured")}
        if "accel" in out:
            info["accel"] = out["accel"]
        info["nonfinite"] = nonfinite_measurements(truth)
        return Estimate(self.name, truth.t.copy(), out["x"], None, info)


def _check_discretization(discretization: Any, sample_dt: float | None) -> None:
    """A per-sample gain runs "sampled" only, a continuous gain anything but."""
    if discretization not in ("predictor", "zoh", "sampled"):
        raise InputError(
            f'discretization must be "predictor", "zoh" or "sampled", got {discretization!r}'
        )
    if (discretization == "sampled") != (sample_dt is not None):
        kind = "continuous" if sample_dt is None else f"per-sample (Δt = {sample_dt})"
        want = '"predictor" or "zoh"' if sample_dt is None else '"sampled"'
        raise InputError(f"discretization must be {want} for a {kind} gain, got {discretization!r}")


def per_sample_dt(design: Any) -> float | None:
    """The sample interval (TU) a per-sample gain is for (a design marked ``per_sample``,
    `discrete_synthesis.SampledH2Design`), None for a continuous gain (whose design may carry
    a ``dt`` of its noise model, as `sensing_precision`'s does)."""
    if not getattr(design, "per_sample", False):
        return None
    dt = float(design.dt)
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"a per-sample design needs a positive dt, got {design.dt!r}")
    return dt


def check_sample_interval(sample_dt: float | None, dt: float, name: str) -> None:
    """A per-sample gain runs only at the Δt it was designed for: L_d = f(e^(AΔt), Δt) is not a
    gain at another interval (a continuous gain, `sample_dt` None, runs at any)."""
    if sample_dt is not None and abs(dt - sample_dt) > 1e-12 * sample_dt:
        raise InputError(
            f"{name}: its per-sample gain is for dt = {sample_dt!r} TU, got dt = {dt!r} TU "
            "(synthesize it at the scenario's dt)"
        )


def _true_los(truth: Truth) -> np.ndarray:
    from ..scheduled import line_of_sight

    return np.ascontiguousarray(line_of_sight(truth.states, truth.scenario.mu)[0])
