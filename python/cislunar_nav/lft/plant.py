"""The LFT plant: the upper LFT F_u(M, Δ) (paper eq. ``lft_general``) and `LftModel`, the
paper's LPV plant as M and Δ over a box (the construction of M is in ``realization``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._arrays import as_real
from .._core import InputError
from ..model import LpvMatrices, LpvModel
from ..parameter_box import ParameterBox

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
