"""Filters on the same data: the H∞ observer (Rust) and, as references, an EKF and a UKF
built with filterpy.

All return an `Estimate` (t, x̂ and P where the filter has one).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from .simulation import Truth

__all__ = ["Estimate", "HinfObserver"]


@dataclass(frozen=True)
class Estimate:
    """A filter's output on a truth run.

    Attributes
    ----------
    name : str
    t : (n,) times
    x : (n, 6) estimates at t
    P : (n, 6, 6) covariances, or None (the H∞ observer has none)
    info : dict
        Filter-specific diagnostics (for the observer: the ρ used, the range status, clamping).
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    P: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)


class HinfObserver:
    """The H∞ observer of paper eq. ``obs`` with a synthesized gain, run in Rust.

    Each sample: ρ from the closed-form range solver on the noisy bearings (the estimate's
    ranges when the sample is flagged or a body hidden), clamped to the design's box unless
    told otherwise; then the exact zero-order-hold step over the sample interval (stable for
    any pole speed). A hidden body's channel is not used.

    Parameters
    ----------
    design : ObserverDesign
        From `cislunar_nav.synthesis.synthesize`.
    range_threshold : float
        Conditioning threshold on 1 − c².
    clamp_to_box : bool
        Clamp ρ to ``design.box``.
    name : str
    """

    def __init__(
        self,
        design: Any,
        *,
        range_threshold: float = 1e-3,
        clamp_to_box: bool = True,
        name: str = "H∞",
    ) -> None:
        self.design = design
        self.L = np.ascontiguousarray(design.L, dtype=float)
        self.mu = float(design.model.mu)
        self.range_threshold = float(range_threshold)
        self.clamp_box = tuple(design.box) if clamp_to_box else None
        self.name = name

    def step(
        self,
        x_hat: ArrayLike,
        y_m: ArrayLike,
        dt: float,
        *,
        visible: tuple[bool, bool] = (True, True),
        rho: tuple[float, float] | None = None,
    ) -> np.ndarray:
        """x̂ after one sample interval `dt` using measurement `y_m` (6,)."""
        x = np.ascontiguousarray(x_hat, dtype=float)
        y = np.ascontiguousarray(y_m, dtype=float)
        if y.shape != (6,):
            raise ValueError(f"y_m must have shape (6,), got {y.shape}")
        out = _core._observer_step(
            self.mu,
            self.L,
            x,
            y,
            float(dt),
            visible=(bool(visible[0]), bool(visible[1])),
            rho=None if rho is None else (float(rho[0]), float(rho[1])),
            range_threshold=self.range_threshold,
            clamp_box=self.clamp_box,
        )
        return out["x"]

    def run(self, truth: Truth, *, x0: ArrayLike | None = None, rho: str = "measured") -> Estimate:
        """Run over a whole truth.

        Parameters
        ----------
        truth : Truth
        x0 : array_like, optional
            Initial estimate; default the scenario's x̂(0).
        rho : {"measured", "truth"}
            ρ from the noisy bearings (the paper's setting) or from the true states.
        """
        if rho not in ("measured", "truth"):
            raise ValueError(f'rho must be "measured" or "truth", got {rho!r}')
        x0a = truth.scenario.x0_hat if x0 is None else np.asarray(x0, dtype=float)
        out = _core._observer_run(
            self.mu,
            self.L,
            np.ascontiguousarray(truth.t),
            np.ascontiguousarray(truth.measurements),
            np.ascontiguousarray(truth.visible),
            np.ascontiguousarray(x0a, dtype=float),
            rho=np.ascontiguousarray(truth.true_ranges) if rho == "truth" else None,
            range_threshold=self.range_threshold,
            clamp_box=self.clamp_box,
        )
        info = {k: out[k] for k in ("rho", "status", "clamped", "structured")}
        return Estimate(self.name, truth.t.copy(), out["x"], None, info)
