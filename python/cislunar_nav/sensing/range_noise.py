"""The noise the range solver adds to the observer's innovation (first-order propagation).

The observer of paper eq. ``obs`` forms C_y(ρ_m) x̂ + d(ρ_m) with ρ_m the ranges the closed-form
solver (eq. ``range-formula``) gets from the *noisy* bearings. With the true state,
C_y(ρ_m) x + d(ρ_m) = ê_k r_k / r_k,m, so the measurement equation the loop runs on is
y_m = C_y(ρ_m) x + d(ρ_m) + v with, to first order in the bearing noise n,

    v_k = n_k + ê_k δr_k / r_k,    δρ = J n,    v = (I + G) n,    G = [ê₁ J₁ / r₁; ê₂ J₂ / r₂],

J the Jacobian of the closed form with respect to the six measured components (through the
normalization of each line of sight). Its covariance S(ρ) = (I + G) diag(W₁² I₃, W₂² I₃)
(I + G)ᵀ couples the channels and is dominated by the radial terms (the Moon channel's range
error is the Earth bearing error over the Earth–Moon angle seen from the Earth).

Given (r₁, r₂) the triangle Earth–Moon–spacecraft is fixed up to a rotation about the
Earth–Moon axis, which turns S by diag(R, R); a per-channel isotropic bound blkdiag(a I₃, b I₃)
≽ S is invariant under it, so the bound depends on (r₁, r₂) alone. `effective_noise` returns
the smallest such (a, b) (in a relative sense, see there) valid at every realizable point of a
grid of the box: the noise model a certified H2 bound needs to be a bound of the loop as it runs.

The isotropic bound must cover each S's largest direction (the along-range error) in every
direction. `orbit_covariances` gives S at the true lines of sight of states (the full 3-D
geometry, no longer rotation-invariant) and `full_bound` the least relative-trace 6 × 6
S̄ ≽ S over them (a small SDP in the core, ``src/guaranteed_cost/noise_bound.rs``): it keeps
the good directions, and covers those geometries (and their convex hull) only.
All functions here are batched NumPy (one call over all points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core, paper
from .._core import InputError
from ..parameter_box import as_box
from .noise import ConstantNoise, NoiseModel

__all__ = [
    "EffectiveNoise",
    "effective_noise",
    "full_bound",
    "innovation_covariance",
    "isotropic_bound",
    "los_innovation_covariance",
    "orbit_covariances",
    "range_jacobian",
]


def _geometry(
    r1: np.ndarray, r2: np.ndarray, mu: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit vectors ê₁, ê₂ (N, 3) (spacecraft to Earth, to Moon) of the triangles with
    sides r₁, r₂ and the unit baseline, in the x–z plane, and which (N,) are triangles (the
    others' rows are NaN)."""
    r1, r2 = np.asarray(r1, float), np.asarray(r2, float)
    a = (r1 * r1 - r2 * r2 + 1.0) / 2.0
    h2 = r1 * r1 - a * a
    ok = h2 > 0
    pos = np.stack([-mu + a, np.zeros_like(a), np.sqrt(np.where(ok, h2, np.nan))], axis=-1)
    e1 = (np.array([-mu, 0.0, 0.0]) - pos) / r1[..., None]
    e2 = (np.array([1.0 - mu, 0.0, 0.0]) - pos) / r2[..., None]
    return e1, e2, ok


def range_jacobian(e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
    """d(r₁, r₂)/d(y) of the closed form at unit lines of sight (ê₁, ê₂), y = (ê₁, ê₂) ∈ ℝ⁶.

    With c = û₁·û₂, s = 1 − c², α = û₁ₓ, β = û₂ₓ (û = y/|y|, dû = (I − ûûᵀ) dy at |y| = 1):
    dr₁ = (β dc + c dβ − dα + 2c r₁ dc)/s, dr₂ = (dβ − α dc − c dα + 2c r₂ dc)/s.

    Parameters
    ----------
    e1, e2 : ndarray (3,) or (N, 3)
        Unit lines of sight to the Earth and the Moon.

    Returns
    -------
    ndarray (2, 6) or (N, 2, 6)
        Rows r₁ and r₂, columns the six measured components.
    """
    e1, e2 = np.asarray(e1, float), np.asarray(e2, float)
    one = e1.ndim == 1
    e1, e2 = e1.reshape(-1, 3), e2.reshape(-1, 3)
    c = np.einsum("ij,ij->i", e1, e2)[:, None]
    s = 1.0 - c * c
    alpha, beta = e1[:, :1], e2[:, :1]
    r1 = (c * beta - alpha) / s
    r2 = (beta - c * alpha) / s
    # v (I − êêᵀ) for the rows v of each sample.
    e2p1 = e2 - c * e1
    e1p2 = e1 - c * e2
    xp1 = np.array([1.0, 0.0, 0.0]) - alpha * e1
    xp2 = np.array([1.0, 0.0, 0.0]) - beta * e2
    zero = np.zeros_like(e1)
    dc = np.hstack([e2p1, e1p2])
    da = np.hstack([xp1, zero])
    db = np.hstack([zero, xp2])
    j1 = (beta * dc + c * db - da + 2 * c * r1 * dc) / s
    j2 = (db - alpha * dc - c * da + 2 * c * r2 * dc) / s
    out = np.stack([j1, j2], axis=1)
    return out[0] if one else out


def innovation_covariance(
    r1: float, r2: float, sigma1: float, sigma2: float, *, mu: float = paper.MU
) -> np.ndarray | None:
    """First-order covariance S of v = y_m − C_y(ρ_m) x − d(ρ_m) at ranges (r₁, r₂) (module notes),
    for a spacecraft in the x–z plane.

    Parameters
    ----------
    r1, r2 : float
        True ranges (DU).
    sigma1, sigma2 : float
        Per-axis 1-σ bearing noise of the Earth and Moon channels (rad).
    mu : float
        CR3BP mass ratio.

    Returns
    -------
    ndarray (6, 6) or None
        S, or None when (r₁, r₂) is no triangle with the Earth–Moon baseline.
    """
    st, ok = _covariances(np.array([[r1, r2]]), np.array([[sigma1, sigma2]]), mu)
    return st[0] if ok[0] else None


def _covariances(rho: np.ndarray, w: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """S (N, 6, 6) at ranges (N, 2) with weights (N, 2) in the x–z plane, and which are
    triangles (the others' S are NaN)."""
    e1, e2, ok = _geometry(rho[:, 0], rho[:, 1], mu)
    return los_innovation_covariance(e1, e2, rho, w), ok


def orbit_covariances(states: np.ndarray, noise: NoiseModel, mu: float = paper.MU) -> np.ndarray:
    """S at the true lines of sight of states (N, 6) (module notes): the full geometry, with
    the noise model's weights at their ranges.

    Parameters
    ----------
    states : ndarray (N, 6)
        True states (rotating frame).
    noise : noise model
        The bearing noise W₁(r₁), W₂(r₂) (rad).
    mu : float
        CR3BP mass ratio.

    Returns
    -------
    ndarray (N, 6, 6)
    """
    x = np.asarray(states, dtype=float).reshape(-1, 6)[:, :3]
    d1 = np.array([-mu, 0.0, 0.0]) - x
    d2 = np.array([1.0 - mu, 0.0, 0.0]) - x
    rho = np.stack([np.linalg.norm(d1, axis=1), np.linalg.norm(d2, axis=1)], axis=1)
    return los_innovation_covariance(d1 / rho[:, :1], d2 / rho[:, 1:], rho, noise.weights(rho))


def los_innovation_covariance(
    e1: np.ndarray, e2: np.ndarray, rho: object, sigma: object
) -> np.ndarray:
    """S = (I + G) diag(σ₁² I₃, σ₂² I₃) (I + G)ᵀ at given unit lines of sight (module notes),
    for any geometry (`innovation_covariance` places it in the x–z plane).

    Parameters
    ----------
    e1, e2 : ndarray (3,) or (N, 3)
        Unit lines of sight to the Earth and the Moon.
    rho : (float, float) or ndarray (N, 2)
        True ranges (DU).
    sigma : (float, float) or ndarray (N, 2)
        Per-axis 1-σ bearing noise of each channel (rad).

    Returns
    -------
    ndarray (6, 6) or (N, 6, 6)
    """
    e1 = np.asarray(e1, float)
    one = e1.ndim == 1
    e1, e2 = e1.reshape(-1, 3), np.asarray(e2, float).reshape(-1, 3)
    rho = np.broadcast_to(np.asarray(rho, float), (e1.shape[0], 2))
    sigma = np.broadcast_to(np.asarray(sigma, float), (e1.shape[0], 2))
    j = range_jacobian(e1, e2)
    g = np.concatenate(
        [
            e1[:, :, None] * j[:, None, 0, :] / rho[:, 0, None, None],
            e2[:, :, None] * j[:, None, 1, :] / rho[:, 1, None, None],
        ],
        axis=1,
    )
    m = np.eye(6) + g
    w = np.repeat(sigma**2, 3, axis=1)
    out = (m * w[:, None, :]) @ np.transpose(m, (0, 2, 1))
    return out[0] if one else out


@dataclass(frozen=True)
class EffectiveNoise:
    """A per-channel isotropic bound on the innovation noise over a box.

    Attributes
    ----------
    sigma1, sigma2 : float
        Per-axis 1-σ of the bound, Earth and Moon channels (rad): blkdiag(σ₁² I, σ₂² I) ≽ S(ρ)
        at every realizable grid point.
    nominal1, nominal2 : float
        The largest bearing σ of each channel over the box (the model's own weights).
    grid_points : int
        Realizable (r₁, r₂) grid points the bound was taken over.
    """

    sigma1: float
    sigma2: float
    nominal1: float
    nominal2: float
    grid_points: int

    def noise_model(self) -> ConstantNoise:
        """The bound as a constant noise model (for `synthesis.NoiseSpec`).

        Returns
        -------
        ConstantNoise
            σ₁, σ₂ in radians.
        """
        return ConstantNoise(self.sigma1, self.sigma2)


def effective_noise(
    noise: NoiseModel,
    box: object,
    *,
    mu: float = paper.MU,
    n: int = 41,
    rho: np.ndarray | None = None,
) -> EffectiveNoise:
    """The per-channel isotropic bound on the innovation noise over an n × n grid of the box
    (`isotropic_bound` of the grid's covariances).

    Parameters
    ----------
    noise : noise model
        The bearing noise W₁(r₁), W₂(r₂) (per-sample 1-σ per axis, rad).
    box : ParameterBox or (r1_min, r1_max, r2_min, r2_max)
    mu : float
        CR3BP mass ratio.
    n : int
        Grid points per range (at least 2).
    rho : ndarray (N, 2), optional
        The ranges to bound over instead of the box's grid (for example those along the
        reference orbit, the orbit's own envelope: the box's collinear corners, which no NRHO
        visits, make range errors without bound).

    Returns
    -------
    EffectiveNoise
    """
    if int(n) < 2:
        raise InputError(f"n must be at least 2, got {n!r}")
    bx = as_box(box)
    if rho is None:
        grid = [np.linspace(bx[0], bx[1], int(n)), np.linspace(bx[2], bx[3], int(n))]
        rho = np.array([(a, b) for a in grid[0] for b in grid[1]])
    rho = np.asarray(rho, dtype=float).reshape(-1, 2)
    w = noise.weights(rho)
    nominal = w.max(axis=0)
    st, ok = _covariances(rho, w, mu)
    blocks = st[ok]
    if not blocks.shape[0]:
        raise InputError(f"no point of the box {tuple(bx)} is a triangle with the Earth–Moon line")
    a, b = isotropic_bound(blocks)
    return EffectiveNoise(
        float(np.sqrt(a)), float(np.sqrt(b)), float(nominal[0]), float(nominal[1]), len(blocks)
    )


def isotropic_bound(st: np.ndarray) -> tuple[float, float]:
    """The per-channel isotropic bound blkdiag(a I₃, b I₃) ≽ S for every S of a stack.

    For a first-channel level a the least second-channel level is the largest eigenvalue of
    the Schur complement S₂₂ + S₂₁ (aI − S₁₁)⁻¹ S₁₂, maximized over the stack; a is chosen on a
    geometric grid above max λ_max(S₁₁) to minimize a/a₀ + b/b₀ (a₀, b₀ the channels' own
    maxima), the smallest relative inflation of both.

    Parameters
    ----------
    st : ndarray (N, 6, 6)
        Covariances (`innovation_covariance`).

    Returns
    -------
    (a, b) : (float, float)
        The two channels' variances.
    """
    s11, s12, s22 = st[:, :3, :3], st[:, :3, 3:], st[:, 3:, 3:]
    lam, u = np.linalg.eigh(s11)
    a0 = float(lam.max())
    b0 = float(np.linalg.eigvalsh(s22).max())
    # S₂₁(aI − S₁₁)⁻¹S₁₂ = Σᵢ vᵢvᵢᵀ/(a − λᵢ), vᵢ = S₂₁uᵢ; λ_max of the Schur complement is at
    # most λ_max(S₂₂) + Σᵢ |vᵢ|²/(a − λᵢ), so only the samples whose bound exceeds the largest
    # value found on the top few can hold the maximum (the others are skipped, exactly).
    v = np.transpose(s12, (0, 2, 1)) @ u
    vv = np.einsum("nij,nij->nj", v, v)
    top22 = np.linalg.eigvalsh(s22)[:, -1]
    best = (np.inf, a0, b0)
    for a in a0 * np.geomspace(1.0 + 1e-6, 1e3, 400):
        w = 1.0 / (a - lam)
        upper = top22 + np.sum(vv * w, axis=1)
        order = np.argsort(upper)[::-1]
        b = _schur_top(s22, v, w, order[:64])
        rest = order[64:][upper[order[64:]] > b]
        if rest.size:
            b = max(b, _schur_top(s22, v, w, rest))
        cost = a / a0 + b / b0
        if cost < best[0]:
            best = (cost, a, b)
    return best[1], best[2]


def _schur_top(s22: np.ndarray, v: np.ndarray, w: np.ndarray, idx: np.ndarray) -> float:
    """max over `idx` of λ_max(S₂₂ + V diag(w) Vᵀ) (`isotropic_bound`)."""
    vi = v[idx]
    schur = s22[idx] + (vi * w[idx, None, :]) @ np.transpose(vi, (0, 2, 1))
    return float(np.linalg.eigvalsh((schur + np.transpose(schur, (0, 2, 1))) / 2)[:, -1].max())


def full_bound(st: np.ndarray, *, samples: int = 200, tol: float = 1e-8) -> np.ndarray:
    """The least relative-trace bound S̄ ≽ S for every S of a stack (module notes; solved in
    the core on at most `samples` evenly spaced members, then scaled so that it covers every
    member exactly).

    S̄ minimizes tr(M⁻¹ S̄), M the stack's mean: every direction's inflation counts relative
    to its own size, so the small (cross-range) directions are kept small.

    Parameters
    ----------
    st : ndarray (N, 6, 6)
        Covariances (`orbit_covariances`), with a positive definite mean.
    samples : int
        Most members the SDP is posed on (every ⌈N / samples⌉-th).
    tol : float
        Clarabel's tolerance, in [1e-12, 1e-3].

    Returns
    -------
    ndarray (6, 6)
        S̄, symmetric, S̄ − S ≽ 0 for every S of the stack.
    """
    st = np.ascontiguousarray(np.asarray(st, dtype=float).reshape(-1, 6, 6))
    if not (isinstance(samples, int | np.integer) and samples >= 1):
        raise InputError(f"samples must be a positive integer, got {samples!r}")
    every = -(-st.shape[0] // int(samples))
    bar, _, _, _, _ = _core._noise_bound(st, max(every, 1), 1e-9, float(tol))
    return np.asarray(bar)
