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

# Shared with the rest of the package (simulation reads the visibility bits, model the box).
from ._common import (  # noqa: F401
    _BITS,
    _C,
    ARCSEC,
    DEFAULT_THRESHOLD,
    EARTH_RADIUS_KM,
    MOON_RADIUS_KM,
    SUN_RATE,
    SYNODIC_MONTH_DAYS,
)
from .measurements import line_of_sight, linear_form, measurement, ranges
from .noise import (
    ConstantNoise,
    NoiseModel,
    RangeLinearNoise,
    SqrtAlphaNoise,
    add_noise,
    correlation_time_from_cutoff,
)
from .range_solver import RangeSolution, RangeStatus, solve_ranges
from .visibility_gaps import Visibility, paper_nrho_visibility, visibility

__all__ = [
    "ARCSEC",
    "DEFAULT_THRESHOLD",
    "EARTH_RADIUS_KM",
    "MOON_RADIUS_KM",
    "SUN_RATE",
    "SYNODIC_MONTH_DAYS",
    "ConstantNoise",
    "NoiseModel",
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
