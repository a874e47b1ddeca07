"""The closed-form range solver (eq. ``range-formula``) with its conditioning status."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .. import _core
from .._core import Cr3bp, InputError
from ._common import DEFAULT_THRESHOLD, _check_system, _positive, _rows
from .visibility_gaps import Visibility

# --------------------------------------------------------------------------------------------
# Range solver


class RangeStatus(enum.IntEnum):
    """What the range solver did with a sample (codes shared with the Rust core)."""

    #: Well conditioned, positive, consistent: the closed-form ranges.
    OK = 0
    #: 1 − c² below the threshold and no fallback: closed-form ranges, unreliable.
    ILL_CONDITIONED = 1
    #: Ranges from the fallback (hidden, ill-conditioned, non-positive or inconsistent sample).
    FALLBACK = 2
    #: A closed-form range ≤ 0 and no fallback.
    NONPOSITIVE = 3
    #: A body hidden (no measurement) and no fallback: ranges NaN.
    HIDDEN = 4
    #: Closure residual above ``max_residual`` and no fallback.
    INCONSISTENT = 5


@dataclass(frozen=True, eq=False)
class RangeSolution:
    """Ranges recovered from line-of-sight measurements, with diagnostics per sample.

    Attributes
    ----------
    r1, r2 : ndarray (N,) or float
        Ranges to the Earth and the Moon (from the fallback where ``status == FALLBACK``).
    one_minus_c2 : ndarray (N,) or float
        1 − c² = sin²∠(Earth, spacecraft, Moon) of the measurement; NaN if a body is hidden.
    residual : ndarray (N,) or float
        Closure residual ‖x̂ − (r₂ê₂ − r₁ê₁)‖ of the closed form: 0 for exact bearings.
    positive : ndarray of bool (N,) or bool
        Both closed-form ranges are positive.
    status : ndarray of uint8 (N,) or RangeStatus
        `RangeStatus` codes.
    threshold : float
        The conditioning threshold used.
    """

    r1: np.ndarray
    r2: np.ndarray
    one_minus_c2: np.ndarray
    residual: np.ndarray
    positive: np.ndarray
    status: np.ndarray
    threshold: float

    @property
    def rho(self) -> np.ndarray:
        """ρ = (r₁, r₂) as (N, 2) (or (2,))."""
        return np.stack([self.r1, self.r2], axis=-1)

    @property
    def ok(self) -> np.ndarray:
        """Samples whose ranges are the well-conditioned closed form."""
        return np.asarray(self.status) == RangeStatus.OK

    def counts(self) -> dict[str, int]:
        """Number of samples with each status.

        Returns
        -------
        dict of str to int
            Status name → number of samples.
        """
        st = np.atleast_1d(np.asarray(self.status))
        return {s.name: int(np.count_nonzero(st == s)) for s in RangeStatus}


def solve_ranges(
    y_m: ArrayLike,
    *,
    threshold: float = DEFAULT_THRESHOLD,
    max_residual: float | None = None,
    visible: Visibility | ArrayLike | None = None,
    fallback_states: ArrayLike | None = None,
    fallback_rho: ArrayLike | None = None,
    system: Cr3bp | None = None,
) -> RangeSolution:
    """Ranges r₁, r₂ from the two lines of sight, in closed form (paper eq. ``range-formula``).

    With c = ê₁·ê₂, α = ê₁·x̂, β = ê₂·x̂: r₁ = (cβ − α)/(1 − c²), r₂ = (β − cα)/(1 − c²). The
    lines of sight are normalized first (additive noise leaves them off unit length).

    Parameters
    ----------
    y_m : array_like, shape (6,) or (N, 6)
        Measurements (ê₁, ê₂), finite, each half non-zero.
    threshold : float
        Samples with 1 − c² below this, in [0, 1), are flagged ``ILL_CONDITIONED`` (or take the
        fallback). Default 1e-3 (an Earth–spacecraft–Moon angle of 1.8°).
    max_residual : float, optional
        Samples whose closure residual exceeds this are ``INCONSISTENT`` (or take the fallback).
    visible : Visibility or array_like of bool, shape (N, 2), optional
        Which bodies were seen per sample; a sample missing either is ``HIDDEN`` (or takes the
        fallback). Default: all seen.
    fallback_states : array_like, shape (6,) or (N, 6), optional
        State estimates x̂ whose ranges replace those of flagged samples (the paper's fallback);
        such samples get status ``FALLBACK``.
    fallback_rho : array_like, shape (2,) or (N, 2), optional
        The fallback as ranges directly (instead of `fallback_states`).
    system : Cr3bp, optional
        For the ranges of `fallback_states`; default ``Cr3bp()`` (the paper's μ).

    Returns
    -------
    RangeSolution
    """
    ys, single = _rows(y_m, 6, "y_m")
    n = ys.shape[0]
    thr = float(threshold)
    fb = None
    if fallback_states is not None and fallback_rho is not None:
        raise InputError("give fallback_states or fallback_rho, not both")
    if fallback_states is not None:
        sys_ = Cr3bp() if system is None else _check_system(system)
        xs, _ = _rows(fallback_states, 6, "fallback_states")
        fb = _core._ranges(sys_, xs)
    elif fallback_rho is not None:
        fb, _ = _rows(fallback_rho, 2, "fallback_rho")
    if fb is not None and fb.shape[0] != n:
        raise InputError(f"the fallback has {fb.shape[0]} rows for {n} samples")
    vis = None
    if visible is not None:
        v = visible.mask if isinstance(visible, Visibility) else np.asarray(visible)
        if v.shape == (2,):
            v = v.reshape(1, 2)
        if v.shape != (n, 2):
            raise InputError(f"visible must have shape ({n}, 2), got {v.shape}")
        vis = np.ascontiguousarray(v.astype(bool).astype(np.uint8))
    res_bound = _positive(max_residual, "max_residual")
    d = _core._solve_ranges(ys, threshold=thr, max_residual=res_bound, visible=vis, fallback=fb)
    if single:
        return RangeSolution(
            r1=float(d["r1"][0]),  # type: ignore[arg-type]
            r2=float(d["r2"][0]),  # type: ignore[arg-type]
            one_minus_c2=float(d["one_minus_c2"][0]),  # type: ignore[arg-type]
            residual=float(d["residual"][0]),  # type: ignore[arg-type]
            positive=bool(d["positive"][0]),  # type: ignore[arg-type]
            status=RangeStatus(int(d["status"][0])),  # type: ignore[arg-type]
            threshold=thr,
        )
    return RangeSolution(threshold=thr, **d)
