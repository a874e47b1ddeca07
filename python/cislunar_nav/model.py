"""The paper's LPV model of the CR3BP with bearing measurements.

Eqs. ``lft_dynamics``, ``sensor`` and ``lft_system`` with the simulation section's B_w, D_w and
C_z::

    x' = A(ρ) x + B_w w + b(ρ),   y = C_y(ρ) x + D_w(ρ) w + d(ρ),   z = C_z x

with ρ = (r1, r2), w = (d_x, d_y, d_z, n_1, …, n_6), B_w = [0; q I3 0], D_w = [0
blkdiag(W1(r1) I3, W2(r2) I3)], C_z = [I3 0]. The matrices are evaluated in the Rust core (the
one place they are written); A, C_y and D_w are affine in θ = (s, 1/r1, 1/r2, W1, W2),
s = (1−μ)/r1³ + μ/r2³, which the synthesis uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from . import _core, paper
from ._core import InputError
from .parameter_box import as_box
from .sensing import ConstantNoise, NoiseModel, RangeLinearNoise, SqrtAlphaNoise

__all__ = ["LpvMatrices", "LpvModel"]


@dataclass(frozen=True)
class LpvMatrices:
    """The LPV matrices at N parameter values (leading axis N, or none for one ρ).

    Attributes
    ----------
    theta : ndarray (N, 5)
        θ = (s, 1/r1, 1/r2, W1, W2) at each ρ.
    A, b : ndarray (N, 6, 6), (N, 6)
        Dynamics x' = A x + B_w w + b (eq. ``lft_dynamics``).
    C_y, d : ndarray (N, 6, 6), (N, 6)
        Measurement y = C_y x + D_w w + d (eq. ``sensor``).
    B_w, D_w : ndarray (6, 9), (N, 6, 9)
        Disturbance inputs.
    C_z : ndarray (3, 6)
        Performance output z = C_z x (the position).
    """

    theta: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C_y: np.ndarray
    d: np.ndarray
    B_w: np.ndarray
    D_w: np.ndarray
    C_z: np.ndarray


@dataclass(frozen=True)
class LpvModel:
    """The LPV model with its channel weights.

    Parameters
    ----------
    mu : float
        CR3BP mass ratio.
    noise : RangeLinearNoise, SqrtAlphaNoise or ConstantNoise
        The measurement weights W1(r1), W2(r2) in radians (D_w).
    process_weight : float
        The weight q of the process disturbance on the accelerations (B_w); the paper: 1.
    """

    mu: float = paper.MU
    noise: NoiseModel = field(default_factory=RangeLinearNoise)
    process_weight: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.noise, (RangeLinearNoise, SqrtAlphaNoise, ConstantNoise)):
            raise TypeError(
                f"noise must be a cislunar_nav.sensing noise model, got {type(self.noise).__name__}"
            )
        object.__setattr__(self, "mu", float(self.mu))
        object.__setattr__(self, "process_weight", float(self.process_weight))
        # Validates mu and the weight in the core (ValueError naming the field).
        self.matrices([[1.0, 0.1]])

    @classmethod
    def paper(cls, box: object = None, *, mu: float = paper.MU) -> LpvModel:
        """The paper's weights: a unit process channel and W_k rising from 50″ to 500″ across
        the box (eq. ``sensor-noises``; default Table I)."""
        kw = {} if box is None else {"box": as_box(box)}
        return cls(mu=mu, noise=RangeLinearNoise(50.0, 500.0, **kw), process_weight=1.0)

    def _spec(self) -> tuple[float, float, tuple[str, list[float]]]:
        # The core's ModelSpec (src/python/synthesis.rs): μ, process weight, noise model.
        return self.mu, self.process_weight, self.noise._model

    def matrices(self, rho: ArrayLike) -> LpvMatrices:
        """The LPV matrices at ρ = (r1, r2), shape (2,) or (N, 2).

        Parameters
        ----------
        rho : array_like (2,) or (N, 2)
            Ranges (r1, r2), DU.

        Returns
        -------
        LpvMatrices
            A, B_w, b, C_y, D_w, d, C_z at each ρ (a leading axis of N for (N, 2) input).
        """
        r = np.asarray(rho, dtype=float)
        single = r.ndim == 1
        r2d = np.ascontiguousarray(np.atleast_2d(r))
        if r2d.ndim != 2 or r2d.shape[1] != 2:
            raise InputError(f"rho must have shape (2,) or (N, 2), got {r.shape}")
        out = _core._lpv_matrices(self._spec(), r2d)
        if single:
            out = {k: (v[0] if k not in ("B_w", "C_z") else v) for k, v in out.items()}
        return LpvMatrices(**out)

    def error_system(self, L: ArrayLike, r1: float, r2: float):  # type: ignore[no-untyped-def]
        """The frozen estimation-error system of eq. ``estim-error`` at (r1, r2) as a
        python-control StateSpace: e' = (A + L C_y) e + (B_w + L D_w) w, z̃ = C_z e.

        Parameters
        ----------
        L : array_like (6, 6)
            Observer gain (eq. ``obs``).
        r1, r2 : float
            The frozen ranges (DU).

        Returns
        -------
        control.StateSpace
            6 states, 9 inputs w, 3 outputs z̃.
        """
        import control

        m = self.matrices([r1, r2])
        gain = np.asarray(L, dtype=float)
        return control.ss(m.A + gain @ m.C_y, m.B_w + gain @ m.D_w, m.C_z, np.zeros((3, 9)))
