"""The realization of M (paper eq. ``lft_general``) for the LPV plant of eq. ``lft_system``:
the nine repetitions of each δ_k for 1/r_k and 1/r_k³, three more for an affine noise weight.
The construction and the proof of minimality are in the package docstring."""

from __future__ import annotations

import numpy as np

from .. import paper
from .._core import InputError
from ..model import LpvModel
from ..parameter_box import ParameterBox, as_box
from ..sensing import ARCSEC, ConstantNoise, RangeLinearNoise, SqrtAlphaNoise
from .plant import _A22, _NW, _NX, _NY, _NZ, LftModel


def _parameter_box(box: object, mu: float) -> ParameterBox:
    # The one box check (`parameter_box.as_box`, by the core); None is the paper's Table I.
    return ParameterBox(*as_box(paper.TABLE_I if box is None else box), mu=mu)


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
