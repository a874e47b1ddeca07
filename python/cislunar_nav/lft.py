"""The exact linear fractional transformation (LFT) of the paper's LPV model.

The LPV generalized plant of eq. ``lft_system`` (A, b, C_y, d, D_w depend on ρ = (r1, r2); B_w
and C_z are constant) is rational in the ranges. With the paper's multiplicative
parametrization r_k = r̄_k (1 + δ_k r̃_k), δ_k ∈ [−1, 1], r̄_k the midpoint of the box and r̃_k
its relative half-width, it is *exactly* an upper LFT (eq. ``lft_general``)::

    [A(δ)   B_w    b(δ)]
    [C_y(δ) D_w(δ) d(δ)] = F_u(M, Δ) = M22 + M21 Δ (I − M11 Δ)⁻¹ M12
    [C_z    0      0   ]

with Δ = blkdiag(δ1 I_n1, δ2 I_n2) and M a constant matrix: no Taylor or other approximation.
The last column is an extra constant unit input that carries the affine terms b(ρ), d(ρ). In the
paper's state-space notation M is::

    ẋ = A x + B1 w + B2 p + B0,   q = C1 x + D11 w + D12 p + D10,
    [y_m; z] = C2 x + D21 w + D22 p + D20,   p = Δ q,

(M11 = D12, M12 = [C1 D11 D10], M21 = [B2; D22], M22 = [A B1 B0; C2 D21 D20]); ``B0``, ``D10``,
``D20`` are the unit-input columns. A, B1, C2, D21, B0, D20 are the plant at the midpoint r̄.

Construction and repetition counts
----------------------------------
With r⃗_k the position relative to primary k (r⃗_1 = (x + μ, y, z), r⃗_2 = (x − 1 + μ, y, z),
affine in x and the unit input) the δ_k-dependent part of the plant is

- y_m,k = −r⃗_k / r_k (C_y and d together): 1/r_k on three position channels;
- accelerations −c_k r⃗_k / r_k³ (A21 and b4 together, c_1 = 1 − μ, c_2 = μ): 1/r_k³ on the
  same three channels;
- W_k(r_k) I₃ on the three noise channels n of sensor k (D_w).

Because b and d combine with A and C_y into functions of r⃗_k, the unit input costs no
repetition. 1/r_k = (1/r̄_k) u_k with u_k = 1/(1 + r̃_k δ_k), an LFT with one δ_k per channel
(q = v_in − r̃_k p, v_out = q). The chain u_k r⃗_k → u_k² r⃗_k → u_k³ r⃗_k gives 1/r_k³ in three
stages of three channels, and its first stage is the 1/r_k of C_y: 9 repetitions. The noise
weight is affine, W_k = W̄_k + W̃_k δ_k (RangeLinearNoise: W̃_k = (η_max − η_min)/2 when its box
is the LFT box; SqrtAlphaNoise: W̄_k = √α_k r̄_k, W̃_k = √α_k r̄_k r̃_k), 3 more repetitions,
none when W̃_k = 0 (ConstantNoise, α_k = 0 or η_min = η_max). Hence

    n_k = 12 if W_k varies with r_k, 9 otherwise;  the paper: n1 = n2 = 12 (Δ is 24 × 24).

Minimality (proved, and checked in ``tests/test_lft.py``): with s = 1/δ_k, F_u(M, δ_k I) =
M22 + M21 (sI − M11)⁻¹ M12 is a transfer matrix in s, so the fewest repetitions of δ_k in any
exact LFT is the McMillan degree of the plant as a function of 1/δ_k (the other δ fixed: its
loop can be closed first, which changes only the constant part). The δ_k-part has a pole at
δ_k = −1/r̃_k of order 3 whose Laurent coefficients are K_j = G_j E_k, E_k the rank-3 map to
r⃗_k, with G_3 = (c_k r̃_k³ / r̄_k³) times the full-column-rank selector of the accelerations;
the block-Hankel matrix [[K1, K2, K3], [K2, K3, 0], [K3, 0, 0]] then has rank 9. The noise term
adds a simple pole at δ_k = ∞ (s = 0) with rank-3 residue W̃_k I₃. Degree 9 + 3 = 12: no exact
LFT of this plant has fewer repetitions. The realization is block lower triangular with
det(I − M11 Δ) = Π_k (1 + r̃_k δ_k)⁹ > 0 for |δ_k| ≤ 1 (r̃_k < 1): well posed on the whole box.
The paper's Fig. ``lft_estim`` writes the block as blkdiag(ρ1 I_n1, ρ2 I_n2); here the
normalized δ_k take the place of ρ_k, as in its parametrization.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_real
from ._core import InputError
from .model import LpvMatrices, LpvModel
from .orbits import PAPER_TABLE_I
from .parameter_box import ParameterBox, as_box
from .sensing import ARCSEC, ConstantNoise, RangeLinearNoise, SqrtAlphaNoise

__all__ = ["LftModel", "lft_model", "upper_lft"]

# Positions in the generalized plant.
_NX, _NW, _NY, _NZ = 6, 9, 6, 3
_A22 = np.array([[0.0, 2.0, 0.0], [-2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
_STATE_NAMES = ["x", "y", "z", "xdot", "ydot", "zdot"]
_INPUT_NAMES = ["d_x", "d_y", "d_z"] + [f"n_{i}" for i in range(1, 7)]
_OUTPUT_NAMES = [f"y_m[{i}]" for i in range(6)] + [f"z[{i}]" for i in range(3)]


def upper_lft(M: ArrayLike, Delta: ArrayLike) -> np.ndarray:
    """The upper LFT F_u(M, Δ) = M22 + M21 Δ (I − M11 Δ)⁻¹ M12 (paper eq. ``lft_general``).

    Parameters
    ----------
    M : array_like, shape (n_q + m, n_p + k)
        Partitioned with M11 of shape (n_q, n_p) in the top-left corner.
    Delta : array_like, shape (n_p, n_q)

    Returns
    -------
    ndarray, shape (m, k)

    Raises
    ------
    InputError
        Shapes that do not partition, or I − M11 Δ singular (the LFT is not well posed).
    """
    M = as_real(M, "M")
    Delta = as_real(Delta, "Delta")
    if M.ndim != 2 or Delta.ndim != 2:
        raise InputError(f"M and Delta must be matrices, got shapes {M.shape}, {Delta.shape}")
    if not (np.isfinite(M).all() and np.isfinite(Delta).all()):
        raise InputError("M and Delta must be finite")
    n_p, n_q = Delta.shape
    if n_q > M.shape[0] or n_p > M.shape[1]:
        raise InputError(f"Delta of shape {Delta.shape} does not fit M of shape {M.shape}")
    M11, M12 = M[:n_q, :n_p], M[:n_q, n_p:]
    M21, M22 = M[n_q:, :n_p], M[n_q:, n_p:]
    # Solve (I − M11 Δ) X = M12 rather than forming the inverse: fewer roundings, and a
    # singular loop is reported instead of returning garbage.
    with np.errstate(all="ignore"):  # overflow is reported below, not warned about
        try:
            X = np.linalg.solve(np.eye(n_q) - M11 @ Delta, M12)
        except np.linalg.LinAlgError:
            raise InputError("I - M11 Delta is singular: the LFT is not well posed") from None
        out = M22 + M21 @ (Delta @ X)
    if not np.isfinite(out).all():
        raise InputError("the LFT overflows (I - M11 Delta is nearly singular or M is too large)")
    return out


def _check_delta(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{name} must be a real number in [-1, 1], got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and -1.0 <= v <= 1.0):
        raise InputError(f"{name} must lie in [-1, 1], got {v!r}")
    return v


def _parameter_box(box: object, mu: float) -> ParameterBox:
    # The one box check (`parameter_box.as_box`, by the core); None is the paper's Table I.
    return ParameterBox(*as_box(PAPER_TABLE_I if box is None else box), mu=mu)


def _noise_affine(noise: object, box: ParameterBox) -> tuple[np.ndarray, np.ndarray]:
    """(W̄, W̃) with W_k(r_k) = W̄_k + W̃_k δ_k exactly on the box, radians."""
    lo = np.array([box.r1_min, box.r2_min])
    hi = np.array([box.r1_max, box.r2_max])
    rbar, h = (lo + hi) / 2.0, (hi - lo) / 2.0
    if isinstance(noise, RangeLinearNoise):
        e_min, e_max = noise.eta_min_arcsec * ARCSEC, noise.eta_max_arcsec * ARCSEC
        n_lo, n_hi = np.array(noise.box[0::2]), np.array(noise.box[1::2])
        slope = (e_max - e_min) / (n_hi - n_lo)
        if noise.clamp and e_max != e_min and (np.any(lo < n_lo) or np.any(hi > n_hi)):
            raise InputError(
                "RangeLinearNoise is clamped outside its own box "
                f"{noise.box}, so W_k is not affine over the LFT box {box.as_tuple()}: "
                "use the same box (LpvModel.paper(box)) or clamp=False"
            )
        wbar, wtilde = e_min + (rbar - n_lo) * slope, slope * h
    elif isinstance(noise, SqrtAlphaNoise):
        root = np.sqrt([noise.alpha1, noise.alpha2])
        wbar, wtilde = root * rbar, root * h
    elif isinstance(noise, ConstantNoise):
        wbar, wtilde = np.array([noise.sigma, noise.sigma2], dtype=float), np.zeros(2)
    else:
        raise TypeError(f"unknown noise model {type(noise).__name__}")
    if np.any(wbar - np.abs(wtilde) < 0.0):
        raise InputError(f"the noise weights become negative on the box (W̄ = {wbar}, W̃ = {wtilde})")
    return wbar, wtilde


@dataclass(frozen=True, eq=False)
class LftModel:
    """The LPV plant of eq. ``lft_system`` as an exact upper LFT over a parameter box.

    Build it with `lft_model`. Blocks follow the paper's state-space notation for M::

        ẋ = A x + B1 w + B2 p + B0,
        q = C1 x + D11 w + D12 p + D10,
        [y_m; z] = C2 x + D21 w + D22 p + D20,      p = Δ q,

    with Δ = blkdiag(δ1 I_n1, δ2 I_n2); ``B0``, ``D10``, ``D20`` are the columns of the constant
    unit input that carries b(ρ) and d(ρ). The arrays are read-only.

    Attributes
    ----------
    model : LpvModel
        The LPV model represented (μ, process weight, noise weights).
    box : ParameterBox
        The box of ρ = (r1, r2) over which δ ∈ [−1, 1]².
    rbar, rtilde : ndarray, shape (2,)
        r̄_k (midpoints) and r̃_k (relative half-widths): r_k = r̄_k (1 + δ_k r̃_k).
    n1, n2 : int
        Repetitions of δ1 and δ2 in Δ: 12 when W_k varies with r_k, else 9 (minimal; see the
        module docstring).
    A : ndarray, shape (6, 6)
    B1 : ndarray, shape (6, 9)
    B2 : ndarray, shape (6, n1 + n2)
    B0 : ndarray, shape (6,)
    C1 : ndarray, shape (n1 + n2, 6)
    D11 : ndarray, shape (n1 + n2, 9)
    D12 : ndarray, shape (n1 + n2, n1 + n2)
    D10 : ndarray, shape (n1 + n2,)
    C2 : ndarray, shape (9, 6)
        Outputs are (y_m, z): the six LOS components, then the three positions.
    D21 : ndarray, shape (9, 9)
    D22 : ndarray, shape (9, n1 + n2)
    D20 : ndarray, shape (9,)
    """

    model: LpvModel
    box: ParameterBox
    rbar: np.ndarray
    rtilde: np.ndarray
    n1: int
    n2: int
    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    B0: np.ndarray
    C1: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D10: np.ndarray
    C2: np.ndarray
    D21: np.ndarray
    D22: np.ndarray
    D20: np.ndarray

    @property
    def M(self) -> np.ndarray:
        """The constant matrix M = [[M11, M12], [M21, M22]], shape (n + 9 + 6, n + 6 + 9 + 1),
        n = n1 + n2: rows (q, ẋ, y_m, z), columns (p, x, w, unit input)."""
        top = np.hstack([self.D12, self.C1, self.D11, self.D10[:, None]])
        mid = np.hstack([self.B2, self.A, self.B1, self.B0[:, None]])
        bot = np.hstack([self.D22, self.C2, self.D21, self.D20[:, None]])
        return np.vstack([top, mid, bot])

    def Delta(self, delta1: float, delta2: float) -> np.ndarray:
        """Δ = blkdiag(δ1 I_n1, δ2 I_n2).

        Raises
        ------
        InputError
            δ_k not a finite number in [−1, 1].

        Parameters
        ----------
        delta1, delta2 : float
            The normalized uncertainties δ_1, δ_2 in [−1, 1].

        Returns
        -------
        ndarray
            Δ, square of size n1 + n2.
        """
        d1 = _check_delta(delta1, "delta1")
        d2 = _check_delta(delta2, "delta2")
        return np.diag(np.r_[np.full(self.n1, d1), np.full(self.n2, d2)])

    def rho(self, delta1: float, delta2: float) -> np.ndarray:
        """The ranges at δ.

        Parameters
        ----------
        delta1, delta2 : float
            In [−1, 1].

        Returns
        -------
        ndarray, shape (2,)
            ρ = (r̄_1 (1 + δ1 r̃_1), r̄_2 (1 + δ2 r̃_2)), the input of `LpvModel.matrices`.
        """
        d = np.array([_check_delta(delta1, "delta1"), _check_delta(delta2, "delta2")])
        return self.rbar * (1.0 + d * self.rtilde)

    def delta(self, rho: ArrayLike) -> np.ndarray:
        """The inverse of `rho`: δ_k = (r_k / r̄_k − 1) / r̃_k, shape (2,); ρ must lie in the box.

        Raises
        ------
        InputError
            ρ not of shape (2,) or outside the box.

        Parameters
        ----------
        rho : array_like (2,)
            Ranges (r1, r2) inside the box.

        Returns
        -------
        ndarray (2,)
            (δ_1, δ_2) in [−1, 1].
        """
        r = np.asarray(rho, dtype=float)
        if r.shape != (2,):
            raise InputError(f"rho must have shape (2,), got {r.shape}")
        d = (r / self.rbar - 1.0) / self.rtilde
        for k in range(2):
            _check_delta(d[k], f"delta{k + 1} (from rho[{k}] = {r[k]!r})")
        return d

    def close(self, delta1: float, delta2: float) -> np.ndarray:
        """F_u(M, Δ): the plant data [[A, B_w, b], [C_y, D_w, d], [C_z, 0, 0]] at δ, (15, 16).

        Parameters
        ----------
        delta1, delta2 : float
            δ_1, δ_2 in [−1, 1].

        Returns
        -------
        ndarray (15, 16)
            The closed plant data.
        """
        return upper_lft(self.M, self.Delta(delta1, delta2))

    def evaluate(self, delta1: float, delta2: float) -> LpvMatrices:
        """The LPV matrices at δ = (δ1, δ2), by closing the LFT.

        Parameters
        ----------
        delta1, delta2 : float
            In [−1, 1].

        Returns
        -------
        LpvMatrices
            A, b, C_y, d, B_w, D_w, C_z as `LpvModel.matrices` at ``rho(delta1, delta2)``
            gives them; ``theta`` = (s, 1/r1, 1/r2, W1, W2) read from the closed matrices.
        """
        G = self.close(delta1, delta2)
        nx, nw = _NX, _NW
        A, B_w, b = G[:nx, :nx], G[:nx, nx : nx + nw], G[:nx, -1]
        C_y, D_w, d = G[nx : nx + _NY, :nx], G[nx : nx + _NY, nx : nx + nw], G[nx : nx + _NY, -1]
        C_z = G[nx + _NY :, :nx]
        theta = np.array([-A[5, 2], -C_y[0, 0], -C_y[3, 0], D_w[0, 3], D_w[3, 6]])
        return LpvMatrices(theta=theta, A=A, b=b, C_y=C_y, d=d, B_w=B_w, D_w=D_w, C_z=C_z)

    def statespace(self, delta1: float, delta2: float):  # type: ignore[no-untyped-def]
        """The frozen plant at δ as a python-control StateSpace: inputs w, outputs (y_m, z).

        ẋ = A(δ) x + B_w w, [y_m; z] = [C_y(δ); C_z] x + [D_w(δ); 0] w. The affine terms b, d
        are not part of a StateSpace; they are in `evaluate` (and the unit-input column of M).

        Parameters
        ----------
        delta1, delta2 : float
            δ_1, δ_2 in [−1, 1].

        Returns
        -------
        control.StateSpace
            6 states, 9 inputs w, 9 outputs (y_m, z).
        """
        import control

        m = self.evaluate(delta1, delta2)
        C = np.vstack([m.C_y, m.C_z])
        D = np.vstack([m.D_w, np.zeros((_NZ, _NW))])
        return control.ss(
            m.A, m.B_w, C, D, states=_STATE_NAMES, inputs=_INPUT_NAMES, outputs=_OUTPUT_NAMES
        )

    def error_statespace(self, L: ArrayLike, delta1: float, delta2: float):  # type: ignore[no-untyped-def]
        """The estimation-error system of eq. ``estim-error`` at frozen δ, python-control.

        ė = (A(δ) + L C_y(δ)) e + (B_w + L D_w(δ)) w,  z̃ = C_z e.

        Parameters
        ----------
        L : array_like, shape (6, 6)
            Observer gain (eq. ``obs``).
        delta1, delta2 : float
            In [−1, 1].

        Returns
        -------
        control.StateSpace
            6 states, 9 inputs w, 3 outputs z̃.
        """
        import control

        gain = np.asarray(L, dtype=float)
        if gain.shape != (_NX, _NY):
            raise InputError(f"L must have shape (6, 6), got {gain.shape}")
        if not np.all(np.isfinite(gain)):
            raise InputError("L must be finite")
        m = self.evaluate(delta1, delta2)
        return control.ss(
            m.A + gain @ m.C_y,
            m.B_w + gain @ m.D_w,
            m.C_z,
            np.zeros((_NZ, _NW)),
            states=[f"e_{s}" for s in _STATE_NAMES],
            inputs=_INPUT_NAMES,
            outputs=[f"ztilde[{i}]" for i in range(3)],
        )


def lft_model(model: LpvModel, box: object = None) -> LftModel:
    """The exact LFT of an LPV model over a parameter box.

    Parameters
    ----------
    model : LpvModel
        μ, the process weight and the noise weights (any of the three noise models).
    box : ParameterBox or (r1_min, r1_max, r2_min, r2_max), optional
        The box of ρ; default the paper's Table I (stored as a ParameterBox with the model's
        μ). A RangeLinearNoise with ``clamp=True`` must have this box inside its own (its
        weight is clamped, not affine, outside it).

    Returns
    -------
    LftModel

    Raises
    ------
    InputError
        A bad box (min ≥ max, non-positive, non-finite, not 4 values), a noise weight that is
        not affine or turns negative on the box.
    """
    if not isinstance(model, LpvModel):
        raise TypeError(f"model must be a cislunar_nav.model.LpvModel, got {type(model).__name__}")
    mu, q_w = model.mu, model.process_weight
    pbox = _parameter_box(box, mu)
    lo = np.array([pbox.r1_min, pbox.r2_min])
    hi = np.array([pbox.r1_max, pbox.r2_max])
    rbar = (lo + hi) / 2.0
    rtilde = (hi - lo) / (hi + lo)
    wbar, wtilde = _noise_affine(model.noise, pbox)
    c = np.array([1.0 - mu, mu])  # gravity coefficients
    xi = np.array([[-mu, 0.0, 0.0], [1.0 - mu, 0.0, 0.0]])  # primary positions
    P = np.hstack([np.eye(3), np.zeros((3, 3))])  # position selector
    I3 = np.eye(3)

    # Nominal plant (δ = 0, ρ = r̄), written from eqs. `lft_dynamics`, `sensor`.
    A = np.zeros((_NX, _NX))
    A[:3, 3:] = I3
    A[3:, 3:] = _A22
    A[3:, :3] = np.diag([1.0, 1.0, 0.0]) - np.sum(c / rbar**3) * I3
    B1 = np.zeros((_NX, _NW))
    B1[3:, :3] = q_w * I3
    B0 = np.zeros(_NX)
    B0[3:] = (c / rbar**3) @ xi
    C2 = np.zeros((_NY + _NZ, _NX))
    D21 = np.zeros((_NY + _NZ, _NW))
    D20 = np.zeros(_NY + _NZ)
    for k in range(2):
        C2[3 * k : 3 * k + 3, :] = -P / rbar[k]
        D20[3 * k : 3 * k + 3] = xi[k] / rbar[k]
        D21[3 * k : 3 * k + 3, 3 + 3 * k : 6 + 3 * k] = wbar[k] * I3
    C2[_NY:, :] = P

    # Uncertainty channels: per sensor k, three stages of the chain u r⃗_k → u² r⃗_k → u³ r⃗_k
    # (u = 1/(1 + r̃_k δ_k)): q⁽ʲ⁾ = r⃗_k − r̃_k Σ_{i≤j} p⁽ⁱ⁾ = u^j r⃗_k, then, if W_k varies,
    # q⁽⁴⁾ = n_k. Outputs: y_m,k = −q⁽¹⁾/r̄_k + W̄_k n_k + W̃_k p⁽⁴⁾,
    # accelerations −c_k q⁽³⁾/r̄_k³.
    counts = [9 + (3 if wtilde[k] != 0.0 else 0) for k in range(2)]
    n = sum(counts)
    B2 = np.zeros((_NX, n))
    C1 = np.zeros((n, _NX))
    D11 = np.zeros((n, _NW))
    D12 = np.zeros((n, n))
    D10 = np.zeros(n)
    D22 = np.zeros((_NY + _NZ, n))
    off = 0
    for k in range(2):
        a = rtilde[k]
        rows_y = slice(3 * k, 3 * k + 3)
        for j in range(3):
            qj = slice(off + 3 * j, off + 3 * j + 3)
            C1[qj, :] = P
            D10[qj] = -xi[k]
            for i in range(j + 1):
                D12[qj, off + 3 * i : off + 3 * i + 3] = -a * I3
            B2[3:, qj] = (c[k] * a / rbar[k] ** 3) * I3
        D22[rows_y, off : off + 3] = (a / rbar[k]) * I3
        if counts[k] == 12:
            q4 = slice(off + 9, off + 12)
            D11[q4, 3 + 3 * k : 6 + 3 * k] = I3
            D22[rows_y, q4] = wtilde[k] * I3
        off += counts[k]

    arrays = dict(
        rbar=rbar, rtilde=rtilde, A=A, B1=B1, B2=B2, B0=B0, C1=C1, D11=D11, D12=D12, D10=D10
    )
    arrays.update(C2=C2, D21=D21, D22=D22, D20=D20)
    for v in arrays.values():
        v.setflags(write=False)
    return LftModel(model=model, box=pbox, n1=counts[0], n2=counts[1], **arrays)
