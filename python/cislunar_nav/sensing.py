"""Bearing-only sensing: line-of-sight measurements, noise, the range solver, visibility gaps.

The spacecraft measures two line-of-sight unit vectors, to the Earth and to the Moon. This module
computes them (paper eq. ``unit_vectors``), writes them in the paper's linear-in-state form
y = C_y(ρ) x + d(ρ) (eq. ``sensor``), adds range-weighted noise (eqs. ``noise_model``,
``sensor-noises``), recovers the ranges ρ = (r₁, r₂) in closed form (eq. ``range-formula``) and
says when a body cannot be seen (occultation, Sun exclusion, outages). The numerics run in Rust
(`cislunar_nav._core`), in parallel over samples, with the interpreter lock released.

Decisions (the reasons are in the Rust module docs, ``src/sensing/``, ``src/random.rs``):

- **Meaning of η and of every noise weight W_k**: the 1-σ noise *per axis*, in radians. Added
  to the components of ê_k (the paper, ``mode="additive"``) it is, to first order, W_k radians
  of angular error per tangent axis; the total angular error has RMS √2·W_k. The tangent mode
  (``mode="tangent"``) rotates ê_k by exactly such an error (2-D isotropic, W_k per axis) and
  returns a unit vector.
- **Random numbers**: xoshiro256++ seeded by SplitMix64, normals by Marsaglia's polar method,
  written out in Rust so the same ``seed`` gives the same noise on every machine and thread
  count. ``stream`` selects an independent stream of the same seed (one per Monte Carlo run).
  Every sample draws six normals (Earth x, y, z, Moon x, y, z), whatever the mode or visibility.
- **Band-limited noise**: optional first-order Gauss–Markov correlation, discretized exactly:
  g_{k+1} = e^{−Δt/τ} g_k + √(1 − e^{−2Δt/τ}) ξ_k with unit stationary variance (the noise is
  W_k g_k, so its variance stays W_k²), τ = 1/(2π f_c); `correlation_time_from_cutoff` converts
  the paper's f_c = 0.1 Hz into normalized time.
- **Range solver**: the closed form is exactly the least-squares triangulation of the closure
  r₂ê₂ − r₁ê₁ = x̂ (the paper prints this closure with the sign flipped; its final formula is
  right). 1 − c² is evaluated as |ê₁ × ê₂|². Below ``threshold`` a sample is flagged, and takes
  its ranges from the fallback when one is given (`RangeStatus`).
- **Constants**: Earth radius 6378.1366 km, Moon radius 1737.4 km, L* = 384 400 km,
  GM = 403 503.2418 km³/s², synodic month 29.530589 d. The Sun direction lies in the Earth–Moon
  plane at infinity and turns at −ω_s in the rotating frame, ω_s = 2π T*/P_syn ≈ 0.92394 rad/TU;
  its angle from +x at t = 0 is ``sun_phase`` (0: Sun beyond the Moon, new moon; π: full moon).
"""

from __future__ import annotations

import enum
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from . import _core, paper
from ._core import Cr3bp, InputError
from .units import Units

__all__ = [
    "ARCSEC",
    "DEFAULT_THRESHOLD",
    "EARTH_RADIUS_KM",
    "MOON_RADIUS_KM",
    "SUN_RATE",
    "SYNODIC_MONTH_DAYS",
    "ConstantNoise",
    "RangeLinearNoise",
    "RangeSolution",
    "RangeStatus",
    "SqrtAlphaNoise",
    "Visibility",
    "add_noise",
    "correlation_time_from_cutoff",
    "line_of_sight",
    "linear_form",
    "measurement",
    "paper_nrho_visibility",
    "ranges",
    "solve_ranges",
    "visibility",
]

_C = _core._sensing_constants()
#: One arcsecond in radians (π / 648 000).
ARCSEC: float = _C["ARCSEC"]
#: Earth equatorial radius, km.
EARTH_RADIUS_KM: float = _C["EARTH_RADIUS_KM"]
#: Moon mean radius, km.
MOON_RADIUS_KM: float = _C["MOON_RADIUS_KM"]
#: Synodic month, days.
SYNODIC_MONTH_DAYS: float = _C["SYNODIC_MONTH_DAYS"]
#: ω_s, rate (rad/TU) at which the Sun direction turns clockwise in the Earth–Moon frame.
SUN_RATE: float = _C["SUN_RATE"]
#: Default conditioning threshold on 1 − c² (an Earth–spacecraft–Moon angle of 1.8°).
DEFAULT_THRESHOLD: float = _C["DEFAULT_THRESHOLD"]

_BITS = {
    "earth_occulted": _C["EARTH_OCCULTED"],
    "moon_occulted": _C["MOON_OCCULTED"],
    "earth_sun": _C["EARTH_SUN"],
    "moon_sun": _C["MOON_SUN"],
    "outage": _C["OUTAGE"],
    "earth_outage": _C["EARTH_OUTAGE"],
    "dropped": _C["DROPPED"],
}


# --------------------------------------------------------------------------------------------
# Argument helpers


def _check_system(system: object) -> Cr3bp:
    if not isinstance(system, Cr3bp):
        raise TypeError(f"system must be a cislunar_nav.Cr3bp, got {type(system).__name__}")
    return system


def _rows(a: ArrayLike, width: int, what: str) -> tuple[np.ndarray, bool]:
    """A C-contiguous float (N, width) array, and whether the input was a single row."""
    arr = np.asarray(a, dtype=float)
    if arr.shape == (width,):
        return np.ascontiguousarray(arr.reshape(1, width)), True
    if arr.ndim != 2 or arr.shape[1] != width:
        raise InputError(f"{what} must have shape ({width},) or (N, {width}), got {arr.shape}")
    return np.ascontiguousarray(arr), False


def _seed(seed: object, what: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{what} must be an int, got {type(seed).__name__}")
    s = int(seed)
    if not 0 <= s < 2**64:
        raise InputError(f"{what} must lie in [0, 2**64), got {s}")
    return s


def _positive(value: float | None, what: str) -> float | None:
    if value is None:
        return None
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{what} must be positive and finite, got {value!r}")
    return v


# --------------------------------------------------------------------------------------------
# Measurements


def line_of_sight(system: Cr3bp, states: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Line-of-sight unit vectors from the spacecraft to the Earth and to the Moon.

    Paper eq. ``unit_vectors``: ê₁ = −(x + μ, y, z)/r₁, ê₂ = −(x − 1 + μ, y, z)/r₂.

    Parameters
    ----------
    system : Cr3bp
        Gives μ, hence the positions of the primaries.
    states : array_like, shape (6,) or (N, 6)
        Spacecraft states (x, y, z, ẋ, ẏ, ż); only the positions are used.

    Returns
    -------
    e1, e2 : ndarray, shape (3,) or (N, 3)
        Unit vectors to the Earth and to the Moon.

    Raises
    ------
    InputError
        Wrong shape, non-finite states, a state at a primary's centre.
    """
    y = measurement(system, states)
    return y[..., :3], y[..., 3:]


def measurement(system: Cr3bp, states: ArrayLike) -> np.ndarray:
    """The noise-free measurement y_m = (ê₁, ê₂) (paper eq. ``sensor`` with v = 0).

    Parameters
    ----------
    system : Cr3bp
    states : array_like, shape (6,) or (N, 6)

    Returns
    -------
    y_m : ndarray, shape (6,) or (N, 6)
        Earth unit vector in columns 0–2, Moon unit vector in columns 3–5.
    """
    sys_ = _check_system(system)
    xs, single = _rows(states, 6, "states")
    y = _core._measurement(sys_, xs)
    return y[0] if single else y


def ranges(system: Cr3bp, states: ArrayLike) -> np.ndarray:
    """The ranges ρ = (r₁, r₂) to the Earth and the Moon (paper eq. ``r1r2``).

    Returns
    -------
    rho : ndarray, shape (2,) or (N, 2)
    """
    sys_ = _check_system(system)
    xs, single = _rows(states, 6, "states")
    rho = _core._ranges(sys_, xs)
    return rho[0] if single else rho


def linear_form(system: Cr3bp, rho: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The measurement in the paper's linear-in-state form y = C_y(ρ) x + d(ρ) (eq. ``sensor``).

    C_y(ρ) = −[[I₃/r₁, 0], [I₃/r₂, 0]] and d(ρ) = (−μ/r₁, 0, 0, (1 − μ)/r₂, 0, 0). At the true
    ρ of a state x, ``C_y @ x + d`` equals `measurement` of x.

    Parameters
    ----------
    system : Cr3bp
    rho : array_like, shape (2,) or (N, 2)
        Ranges (r₁, r₂), positive.

    Returns
    -------
    C_y : ndarray, shape (6, 6) or (N, 6, 6)
    d : ndarray, shape (6,) or (N, 6)
    """
    sys_ = _check_system(system)
    rs, single = _rows(rho, 2, "rho")
    c, d = _core._linear_form(sys_, rs)
    return (c[0], d[0]) if single else (c, d)


# --------------------------------------------------------------------------------------------
# Noise models


def _box(box: object) -> tuple[float, float, float, float]:
    """(r1_min, r1_max, r2_min, r2_max) from a 4-sequence or an object with those attributes."""
    names = ("r1_min", "r1_max", "r2_min", "r2_max")
    if all(hasattr(box, n) for n in names):
        vals = tuple(getattr(box, n) for n in names)
    else:
        try:
            vals = tuple(box)  # type: ignore[arg-type]
        except TypeError:
            raise InputError(
                "box must be (r1_min, r1_max, r2_min, r2_max) or have those attributes, "
                f"got {box!r}"
            ) from None
        if len(vals) != 4:
            raise InputError(
                f"box must have 4 values (r1_min, r1_max, r2_min, r2_max), got {box!r}"
            )
    out = tuple(float(v) for v in vals)
    return out  # type: ignore[return-value]


class _NoiseModel:
    """Shared behaviour: the Rust spec and the weights at given ranges."""

    def _spec(self) -> tuple[str, list[float]]:  # pragma: no cover - overridden
        raise NotImplementedError

    def weights(self, rho: ArrayLike) -> np.ndarray:
        """The weights (W₁(r₁), W₂(r₂)) in radians: the 1-σ noise per axis.

        Parameters
        ----------
        rho : array_like, shape (2,) or (N, 2)

        Returns
        -------
        ndarray, shape (2,) or (N, 2)
        """
        rs, single = _rows(rho, 2, "rho")
        kind, params = self._spec()
        s = _core._noise_sigmas(kind, params, rs)
        return s[0] if single else s


@dataclass(frozen=True)
class RangeLinearNoise(_NoiseModel):
    """The paper's range-linear noise weight (eq. ``sensor-noises``).

    W_k(r_k) = η_min + (r_k − r_k,min)/(r_k,max − r_k,min) · (η_max − η_min) for k = 1 (Earth),
    2 (Moon), the 1-σ noise per axis.

    Parameters
    ----------
    eta_min_arcsec, eta_max_arcsec : float
        Weights at the lower and upper bound of each range, in arcseconds (paper: 50″, 500″).
    box : (r1_min, r1_max, r2_min, r2_max) or object with those attributes
        The parameter box; default the paper's Table I.
    clamp : bool
        Outside the box, clamp the weight to [η_min, η_max] (default) or extrapolate linearly
        (a negative extrapolated weight is then an error).
    """

    eta_min_arcsec: float = 50.0
    eta_max_arcsec: float = 500.0
    box: tuple[float, float, float, float] = paper.TABLE_I
    clamp: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "box", _box(self.box))
        object.__setattr__(self, "eta_min_arcsec", float(self.eta_min_arcsec))
        object.__setattr__(self, "eta_max_arcsec", float(self.eta_max_arcsec))
        object.__setattr__(self, "clamp", bool(self.clamp))
        _core._check_noise_model(*self._spec())

    def _spec(self) -> tuple[str, list[float]]:
        return (
            "range_linear",
            [
                self.eta_min_arcsec * ARCSEC,
                self.eta_max_arcsec * ARCSEC,
                *self.box,
                float(self.clamp),
            ],
        )


@dataclass(frozen=True)
class SqrtAlphaNoise(_NoiseModel):
    """Weights W_k(r_k) = √α_k · r_k (paper eq. ``noise_model``): noise energy α_k r_k².

    Parameters
    ----------
    alpha1, alpha2 : float
        α for the Earth and the Moon sensor, rad² per DU², non-negative.
    """

    alpha1: float
    alpha2: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha1", float(self.alpha1))
        object.__setattr__(self, "alpha2", float(self.alpha2))
        _core._check_noise_model(*self._spec())

    def _spec(self) -> tuple[str, list[float]]:
        return ("sqrt_alpha", [self.alpha1, self.alpha2])


@dataclass(frozen=True)
class ConstantNoise(_NoiseModel):
    """Weights independent of range.

    Parameters
    ----------
    sigma : float
        1-σ noise per axis for the Earth sensor, radians (``50 * ARCSEC`` for 50″).
    sigma2 : float, optional
        The same for the Moon sensor; default `sigma`.
    """

    sigma: float
    sigma2: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", float(self.sigma))
        s2 = self.sigma if self.sigma2 is None else float(self.sigma2)
        object.__setattr__(self, "sigma2", s2)
        _core._check_noise_model(*self._spec())

    def _spec(self) -> tuple[str, list[float]]:
        return ("constant", [self.sigma, float(self.sigma2)])  # type: ignore[arg-type]


NoiseModel = RangeLinearNoise | SqrtAlphaNoise | ConstantNoise


def correlation_time_from_cutoff(cutoff_hz: float, units: Units | None = None) -> float:
    """Gauss–Markov correlation time τ = 1/(2π f_c) in normalized time units.

    Parameters
    ----------
    cutoff_hz : float
        Cutoff frequency f_c in Hz (the paper: 0.1 Hz).
    units : Units, optional
        Default: Earth–Moon.

    Returns
    -------
    float
        τ in TU (0.1 Hz gives 1.59 s ≈ 4.24e-6 TU).
    """
    fc = _positive(cutoff_hz, "cutoff_hz")
    u = units or Units()
    return 1.0 / (2.0 * math.pi * fc) / u.time_s  # type: ignore[operator]


def add_noise(
    system: Cr3bp,
    data: ArrayLike,
    model: NoiseModel,
    *,
    seed: int,
    stream: int = 0,
    data_kind: Literal["states", "y_m"] = "states",
    rho: ArrayLike | None = None,
    mode: Literal["additive", "tangent"] = "additive",
    correlation_time: float | None = None,
    dt: float | None = None,
) -> np.ndarray:
    """Noisy line-of-sight measurements.

    Parameters
    ----------
    system : Cr3bp
    data : array_like, shape (6,) or (N, 6)
        True states (``data_kind="states"``, the default) or noise-free measurements y_m
        (``data_kind="y_m"``).
    model : RangeLinearNoise, SqrtAlphaNoise or ConstantNoise
        Gives the weights W_k(r_k), the 1-σ noise per axis.
    seed : int
        Seed of the generator, in [0, 2**64). The same seed gives the same noise everywhere.
    stream : int
        Independent stream of the same seed (e.g. the Monte Carlo run index).
    data_kind : {"states", "y_m"}
        What `data` holds.
    rho : array_like, shape (2,) or (N, 2), optional
        Ranges at which to evaluate the weights when ``data_kind="y_m"``; default: the closed
        form on `data` (exact for noise-free measurements).
    mode : {"additive", "tangent"}
        ``"additive"``: ê_k + W_k g_k with g_k standard normal in ℝ³ (the paper, eq.
        ``noise_model``; not a unit vector). ``"tangent"``: ê_k rotated by a 2-D Gaussian angle
        of W_k per axis in its tangent plane (a unit vector).
    correlation_time : float, optional
        τ in TU for first-order Gauss–Markov noise (see `correlation_time_from_cutoff`);
        default white noise. The samples must then be equally spaced by `dt`.
    dt : float, optional
        Sample interval in TU; required with `correlation_time`.

    Returns
    -------
    ndarray, shape (6,) or (N, 6)
        Noisy y_m.
    """
    sys_ = _check_system(system)
    if not isinstance(model, (RangeLinearNoise, SqrtAlphaNoise, ConstantNoise)):
        raise TypeError(f"model must be a sensing noise model, got {type(model).__name__}")
    if mode not in ("additive", "tangent"):
        raise InputError(f"mode must be 'additive' or 'tangent', got {mode!r}")
    tau = _positive(correlation_time, "correlation_time")
    step = _positive(dt, "dt")
    if tau is not None and step is None:
        raise InputError("correlation_time needs the sample interval dt")
    rows, single = _rows(data, 6, "data")
    if data_kind == "states":
        if rho is not None:
            raise InputError("rho is for data_kind='y_m'; with states the ranges are exact")
        y = _core._measurement(sys_, rows)
        rs = _core._ranges(sys_, rows)
    elif data_kind == "y_m":
        y = rows
        if rho is None:
            sol = _core._solve_ranges(
                y, threshold=0.0, max_residual=None, visible=None, fallback=None
            )
            rs = np.column_stack([sol["r1"], sol["r2"]])
        else:
            rs, _ = _rows(rho, 2, "rho")
            if rs.shape[0] != y.shape[0]:
                raise InputError(f"rho has {rs.shape[0]} rows for {y.shape[0]} samples")
    else:
        raise InputError(f"data_kind must be 'states' or 'y_m', got {data_kind!r}")
    sig = model.weights(rs)
    out = _core._add_noise(
        y,
        np.ascontiguousarray(sig),
        mode=mode,
        seed=_seed(seed, "seed"),
        stream=_seed(stream, "stream"),
        correlation_time=tau,
        dt=step,
    )
    return out[0] if single else out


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
        """Number of samples with each status."""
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


# --------------------------------------------------------------------------------------------
# Visibility


def _gaps(t: np.ndarray, hidden: np.ndarray) -> list[tuple[float, float]]:
    """Maximal runs of hidden samples as (start, end) times. A gap starts halfway between the
    last visible and the first hidden sample and ends halfway between the last hidden and the
    next visible one (at the first/last sample at the ends of the record), so a sample stands
    for the half-intervals around it."""
    if hidden.size == 0 or not hidden.any():
        return []
    h = hidden.astype(np.int8)
    edges = np.diff(np.concatenate([[0], h, [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    out = []
    for i, j in zip(starts, ends, strict=True):
        a = t[0] if i == 0 else 0.5 * (t[i - 1] + t[i])
        b = t[-1] if j == t.size - 1 else 0.5 * (t[j] + t[j + 1])
        out.append((float(a), float(b)))
    return out


@dataclass(frozen=True, eq=False)
class Visibility:
    """Which body can be measured at each sample, and why not.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times, TU.
    code : ndarray of uint8 (N,)
        Bit set per sample: 1 Earth behind the Moon, 2 Moon behind the Earth, 4 Earth in the
        Sun-exclusion cone, 8 Moon in the cone, 16 inside an outage window; in a truth run's
        codes also 32 inside an Earth-outage window and 64 a dropped sample.
    units : Units
        For the durations in hours.
    """

    t: np.ndarray
    code: np.ndarray
    units: Units

    def _bit(self, name: str) -> np.ndarray:
        return (self.code & _BITS[name]) != 0

    @property
    def earth_occulted(self) -> np.ndarray:
        """The Earth is behind the Moon."""
        return self._bit("earth_occulted")

    @property
    def moon_occulted(self) -> np.ndarray:
        """The Moon is behind the Earth."""
        return self._bit("moon_occulted")

    @property
    def earth_sun(self) -> np.ndarray:
        """The Earth's line of sight is inside the Sun-exclusion cone."""
        return self._bit("earth_sun")

    @property
    def moon_sun(self) -> np.ndarray:
        """The Moon's line of sight is inside the Sun-exclusion cone."""
        return self._bit("moon_sun")

    @property
    def outage(self) -> np.ndarray:
        """The sample is inside an outage window."""
        return self._bit("outage")

    @property
    def earth_outage(self) -> np.ndarray:
        """The sample is inside an Earth-outage window (truth codes only)."""
        return self._bit("earth_outage")

    @property
    def dropped(self) -> np.ndarray:
        """The sample was dropped (truth codes only)."""
        return self._bit("dropped")

    @property
    def earth(self) -> np.ndarray:
        """The Earth is measured."""
        return ~(
            self.earth_occulted | self.earth_sun | self.outage | self.earth_outage | self.dropped
        )

    @property
    def moon(self) -> np.ndarray:
        """The Moon is measured."""
        return ~(self.moon_occulted | self.moon_sun | self.outage | self.dropped)

    @property
    def both(self) -> np.ndarray:
        """Both bodies are measured (the range solver needs both)."""
        return self.earth & self.moon

    @property
    def mask(self) -> np.ndarray:
        """(N, 2) bool: columns Earth, Moon visible (the ``visible`` of `solve_ranges`)."""
        return np.column_stack([self.earth, self.moon])

    def gaps(self, body: Literal["earth", "moon", "both"] = "both") -> list[tuple[float, float]]:
        """Gaps (start, end) in TU for `body` (``"both"``: either body missing)."""
        vis = {"earth": self.earth, "moon": self.moon, "both": self.both}.get(body)
        if vis is None:
            raise InputError(f"body must be 'earth', 'moon' or 'both', got {body!r}")
        return _gaps(self.t, ~vis)

    def summary(self) -> pd.DataFrame:
        """Fraction visible, number of gaps and gap durations per body.

        Fractions are time-weighted with the half-interval rule of `gaps` (for uniform
        sampling, the fraction of samples).

        Returns
        -------
        pandas.DataFrame
            Index earth, moon, both; columns ``fraction_visible``, ``n_gaps``,
            ``longest_gap_tu``, ``longest_gap_hours``, ``total_gap_hours``.
        """
        span = float(self.t[-1] - self.t[0]) if self.t.size > 1 else 0.0
        hours = self.units.time_s / 3600.0
        rows = {}
        for body in ("earth", "moon", "both"):
            g = self.gaps(body)  # type: ignore[arg-type]
            lengths = np.array([b - a for a, b in g]) if g else np.zeros(0)
            total = float(lengths.sum())
            if self.t.size == 0:
                frac = math.nan
            elif span > 0:
                frac = 1.0 - total / span
            else:
                frac = float(
                    np.mean({"earth": self.earth, "moon": self.moon, "both": self.both}[body])
                )
            longest = float(lengths.max()) if lengths.size else 0.0
            rows[body] = {
                "fraction_visible": frac,
                "n_gaps": len(g),
                "longest_gap_tu": longest,
                "longest_gap_hours": longest * hours,
                "total_gap_hours": total * hours,
            }
        return pd.DataFrame.from_dict(rows, orient="index")


def visibility(
    system: Cr3bp,
    t: ArrayLike,
    states: ArrayLike,
    *,
    sun_exclusion_deg: float | None = None,
    sun_phase: float = 0.0,
    outages: Sequence[tuple[float, float]] = (),
    earth_radius_km: float = EARTH_RADIUS_KM,
    moon_radius_km: float = MOON_RADIUS_KM,
    units: Units | None = None,
) -> Visibility:
    """Visibility of the Earth and the Moon along a trajectory.

    A body is hidden when the line of sight to its centre passes within the other body's
    radius with the other body in front (occultation), when its line of sight is within
    `sun_exclusion_deg` of the Sun, or inside an outage window. A hidden body gives no
    measurement at that sample.

    Parameters
    ----------
    system : Cr3bp
    t : array_like, shape (N,)
        Sample times in TU, strictly increasing.
    states : array_like, shape (N, 6)
        States at those times.
    sun_exclusion_deg : float, optional
        Sun-exclusion half-angle in degrees, in (0, 180); default none.
    sun_phase : float
        Angle (rad) of the Sun direction from +x at t = 0; it then turns clockwise at
        ω_s = 2π T*/(synodic month). 0: new moon (Sun beyond the Moon).
    outages : sequence of (t_start, t_end)
        Windows [t_start, t_end) in TU with no measurement.
    earth_radius_km, moon_radius_km : float
        Radii of the occulting bodies.
    units : Units, optional
        Length and time scales (default Earth–Moon); radii are divided by L*, ω_s uses T*.

    Returns
    -------
    Visibility
    """
    sys_ = _check_system(system)
    u = units or Units()
    ts = np.ascontiguousarray(np.asarray(t, dtype=float).reshape(-1))
    xs, _ = _rows(states, 6, "states")
    if ts.shape[0] != xs.shape[0]:
        raise InputError(f"t has {ts.shape[0]} samples and states {xs.shape[0]}")
    if ts.size > 1 and not np.all(np.diff(ts) > 0):
        raise InputError("t must be strictly increasing")
    psi = None
    if sun_exclusion_deg is not None:
        psi = math.radians(float(sun_exclusion_deg))
    win = np.asarray(outages, dtype=float).reshape(-1, 2) if len(outages) else np.zeros((0, 2))
    sun_rate = 2.0 * math.pi * u.time_s / (SYNODIC_MONTH_DAYS * 86_400.0)
    code = _core._visibility(
        sys_,
        ts,
        xs,
        earth_radius=float(earth_radius_km) / u.length_km,
        moon_radius=float(moon_radius_km) / u.length_km,
        sun_exclusion=psi,
        sun_phase=float(sun_phase),
        sun_rate=sun_rate,
        outages=np.ascontiguousarray(win),
    )
    return Visibility(t=ts, code=code, units=u)


def paper_nrho_visibility(
    *,
    n_periods: float = 4.0,
    dt_minutes: float = 10.0,
    sun_exclusion_deg: float | None = 30.0,
    sun_phase: float = 0.0,
    outages: Sequence[tuple[float, float]] = (),
) -> Visibility:
    """Visibility along the paper's NRHO (`paper.X0`, revolutions of `paper.REVOLUTION` TU).

    Propagates the orbit with `cislunar_nav.propagate` (DOP853, 1e-12) and samples it every
    `dt_minutes`; ``.summary()`` gives the gap table quoted in the README.

    Parameters
    ----------
    n_periods : float
        Length of the record in orbital periods (4 periods ≈ 28 days ≈ one synodic month).
    dt_minutes : float
        Sample interval in minutes.
    sun_exclusion_deg, sun_phase, outages
        As in `visibility`.

    Returns
    -------
    Visibility
    """
    from .integration import propagate

    for name, v in (("n_periods", n_periods), ("dt_minutes", dt_minutes)):
        if not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be positive and finite, got {v!r}")
    u = Units()
    dt = float(dt_minutes) * 60.0 / u.time_s
    tf = float(n_periods) * paper.REVOLUTION
    t = np.arange(0.0, tf + 0.5 * dt, dt)
    t = t[t <= tf]
    system = Cr3bp()
    sol = propagate(system, np.array(paper.X0), (0.0, tf), t_eval=t)
    return visibility(
        system,
        sol.t,
        sol.y.T,
        sun_exclusion_deg=sun_exclusion_deg,
        sun_phase=sun_phase,
        outages=outages,
        units=u,
    )
