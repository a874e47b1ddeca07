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

from .plant import LftModel, upper_lft
from .realization import lft_model

__all__ = ["LftModel", "lft_model", "upper_lft"]
