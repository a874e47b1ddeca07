"""The certificate of the H∞ observer with a saturated output injection.

`HinfObserver(design, saturation=δ)` scales each body's columns of L by
c_b = min(1, δ W_b / ‖ν_b‖). With c_b ∈ [α, 1] the error system is affine in (θ, c₁, c₂), so
one Lyapunov matrix satisfying the bounded real lemma of the synthesis (L fixed) at every vertex
of the design's θ polytope times {α, 1}² certifies ‖z̃‖₂ ≤ γ_α ‖w‖₂ for every parameter
trajectory and every time-varying c_b in [α, 1]: a sector condition on each body's injection,
handled exactly by the polytope (``src/injection_certificate.rs``). Saturation at δ keeps
c_b ≥ α while ‖ν_b‖ ≤ δ W_b / α, so the certificate covers every run whose innovations stay
below δ / α_min noise weights; at α = 1 it is the design's own certificate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _core
from .._arrays import as_number
from .._core import InputError
from ..synthesis import ObserverDesign

__all__ = ["SectorCertificate", "sector_certificate", "smallest_certified_alpha"]


@dataclass(frozen=True)
class SectorCertificate:
    """A certified sector of the saturated injection.

    Attributes
    ----------
    alpha : float
        Each body's injection may be scaled by any c_b ∈ [alpha, 1].
    gamma : float
        The certified L2 gain from w to the position error (the design's γ at alpha = 1).
    P : ndarray (6, 6)
        The common Lyapunov matrix (original coordinates).
    """

    alpha: float
    gamma: float
    P: np.ndarray

    def innovation_bound(self, saturation: float) -> float:
        """The innovation, in noise weights W_b, up to which a saturation at level δ keeps
        every c_b ≥ alpha: δ / alpha.

        Parameters
        ----------
        saturation : float
            δ of `HinfObserver`.

        Returns
        -------
        float
        """
        return as_number(saturation, "saturation") / self.alpha


def _design(design: Any) -> ObserverDesign:
    if not isinstance(design, ObserverDesign):
        raise InputError(f"design must be an ObserverDesign, got {type(design).__name__}")
    return design


def _out(d: dict[str, Any]) -> SectorCertificate:
    return SectorCertificate(float(d["alpha"]), float(d["gamma"]), np.asarray(d["P"]))


def sector_certificate(design: ObserverDesign, alpha: float) -> SectorCertificate:
    """The smallest γ certified for the design's gain with each body's injection scaled by any
    time-varying c_b ∈ [alpha, 1], over the design's own polytope (module notes).

    Parameters
    ----------
    design : ObserverDesign
        From `cislunar_nav.synthesis.synthesize`.
    alpha : float
        The sector's lower end, in (0, 1].

    Returns
    -------
    SectorCertificate

    Raises
    ------
    SynthesisError
        No common Lyapunov matrix exists for this sector (or the solve failed its re-check).
    """
    d = _design(design)
    L = np.ascontiguousarray(d.L, dtype=float)
    a = as_number(alpha, "alpha")
    return _out(_core._sector_certificate(d.model._spec(), d.box, d.options, L, a))


def smallest_certified_alpha(
    design: ObserverDesign, *, lo: float = 1e-4, rtol: float = 0.02
) -> SectorCertificate | None:
    """The smallest α in [lo, 1] whose sector is certified, by bisection on log α to a ratio
    1 + rtol, with its certificate (None when the design itself fails).

    Parameters
    ----------
    design : ObserverDesign
    lo : float
        Lower end of the search, in (0, 1).
    rtol : float
        Relative resolution of α, at least 1e-12 (a finer one would never end: the bracket
        stops shrinking at two neighbouring floats).

    Returns
    -------
    SectorCertificate or None
    """
    d = _design(design)
    L = np.ascontiguousarray(d.L, dtype=float)
    search = (as_number(lo, "lo"), as_number(rtol, "rtol"))
    out = _core._smallest_certified_alpha(d.model._spec(), d.box, d.options, L, search)
    return None if out is None else _out(out)
