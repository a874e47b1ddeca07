"""The exact LFT of the LPV model (cislunar_nav.lft) against the Rust-evaluated LpvModel.

Tolerance: the closed LFT computes each entry as nominal + correction through a triangular
solve, the core evaluates 1/r and 1/r³ directly. Both are exact formulas of the same rational
functions, so they agree to a few roundings times the cancellation between nominal and
correction (≤ ~10 on the paper's box, where 1/r2³ spans a factor 10⁴ around its midpoint
value): observed ≤ 1e-14 elementwise. 1e-12 (elementwise, relative, zeros exactly zero) leaves
a factor 100 for other platforms and is still far below any approximate model: a first-order
Taylor LFT of 1/r2³ would be off by O(r̃2²) ≈ 80 %; `test_check_detects_a_1e9_error` shows a
relative error of 1e-9 in one block of M fails it.
"""

import dataclasses

import control
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import cislunar_nav as cn
from cislunar_nav import lft
from cislunar_nav.model import LpvModel
from cislunar_nav.orbits import PAPER_TABLE_I, ParameterBox
from cislunar_nav.sensing import ARCSEC, ConstantNoise, RangeLinearNoise, SqrtAlphaNoise

RTOL = 1e-12
FIELDS = ("A", "b", "C_y", "d", "B_w", "D_w", "C_z", "theta")


def deltas(seed: int, n: int = 200) -> np.ndarray:
    """n uniform draws in [−1, 1]² plus the four corners and the centre."""
    rng = np.random.default_rng(seed)
    corners = np.array([[-1, -1], [-1, 1], [1, -1], [1, 1], [0, 0]], dtype=float)
    return np.vstack([rng.uniform(-1.0, 1.0, (n, 2)), corners])


def assert_same(got, ref) -> None:
    """Every field equal to RTOL relative, elementwise; reference zeros exactly zero."""
    for f in FIELDS:
        g, r = np.asarray(getattr(got, f)), np.asarray(getattr(ref, f))
        assert g.shape == r.shape, f
        zero = r == 0.0
        assert np.all(g[zero] == 0.0), f"{f}: nonzero where the model is zero"
        err = np.abs(g[~zero] - r[~zero]) / np.abs(r[~zero])
        assert err.max(initial=0.0) <= RTOL, f"{f}: relative error {err.max():.3g}"


def check_against_model(lm: lft.LftModel, seed: int) -> None:
    ds = deltas(seed)
    rho = np.array([lm.rho(*d) for d in ds])
    ref = lm.model.matrices(rho)  # the Rust core, batched
    for i, d in enumerate(ds):
        one = {
            f: (getattr(ref, f)[i] if f not in ("B_w", "C_z") else getattr(ref, f)) for f in FIELDS
        }
        assert_same(lm.evaluate(*d), type(ref)(**one))


@pytest.fixture(scope="module")
def paper() -> lft.LftModel:
    return lft.lft_model(LpvModel.paper(PAPER_TABLE_I), PAPER_TABLE_I)


def test_exported() -> None:
    assert "lft" in cn.__all__


def test_parametrization(paper: lft.LftModel) -> None:
    lo = np.array([0.9495, 0.0111])
    hi = np.array([1.1112, 0.2010])
    np.testing.assert_allclose(paper.rbar, (lo + hi) / 2, rtol=1e-15)
    np.testing.assert_allclose(paper.rtilde, (hi - lo) / (hi + lo), rtol=1e-15)
    np.testing.assert_allclose(paper.rho(-1, -1), lo, rtol=1e-15)
    np.testing.assert_allclose(paper.rho(1, 1), hi, rtol=1e-15)
    np.testing.assert_allclose(paper.delta(paper.rho(0.3, -0.7)), [0.3, -0.7], rtol=1e-13)
    assert paper.box.as_tuple() == PAPER_TABLE_I.as_tuple()


def test_paper_model_exact(paper: lft.LftModel) -> None:
    check_against_model(paper, seed=1)


def test_close_is_upper_lft_of_M(paper: lft.LftModel) -> None:
    """close() is eq. `lft_general` on M; check it against a direct inverse formula."""
    M, n = paper.M, paper.n1 + paper.n2
    D = paper.Delta(0.4, -0.9)
    M11, M12, M21, M22 = M[:n, :n], M[:n, n:], M[n:, :n], M[n:, n:]
    direct = M22 + M21 @ D @ np.linalg.inv(np.eye(n) - M11 @ D) @ M12
    np.testing.assert_allclose(paper.close(0.4, -0.9), direct, rtol=1e-12, atol=1e-12)
    assert M.shape == (n + 15, n + 16)
    # δ = 0 is the plant at the midpoint: M22.
    np.testing.assert_array_equal(paper.close(0.0, 0.0), M22)


def test_check_detects_a_1e9_error(paper: lft.LftModel) -> None:
    """The comparison can fail: scale B2 by 1 + 1e-9 and A is off by ~1e-9 relative."""
    bad = dataclasses.replace(paper, B2=paper.B2 * (1.0 + 1e-9))
    with pytest.raises(AssertionError, match="A: relative error"):
        check_against_model(bad, seed=2)


def test_statespace_matches(paper: lft.LftModel) -> None:
    for d1, d2 in deltas(3, 20):
        sys = paper.statespace(d1, d2)
        ref = paper.model.matrices(paper.rho(d1, d2))
        assert isinstance(sys, control.StateSpace)
        assert (sys.nstates, sys.ninputs, sys.noutputs) == (6, 9, 9)
        np.testing.assert_allclose(sys.A, ref.A, rtol=RTOL, atol=0)
        np.testing.assert_allclose(sys.B, ref.B_w, rtol=RTOL, atol=0)
        np.testing.assert_allclose(sys.C, np.vstack([ref.C_y, ref.C_z]), rtol=RTOL, atol=0)
        np.testing.assert_allclose(sys.D, np.vstack([ref.D_w, np.zeros((3, 9))]), rtol=RTOL, atol=0)


def test_error_statespace_poles(paper: lft.LftModel) -> None:
    rng = np.random.default_rng(4)
    L = rng.normal(size=(6, 6))
    for d1, d2 in deltas(5, 20):
        sys = paper.error_statespace(L, d1, d2)
        ref = paper.model.matrices(paper.rho(d1, d2))
        want = np.linalg.eigvals(ref.A + L @ ref.C_y)
        got = sys.poles()
        cost = np.abs(got[:, None] - want[None, :])
        i, j = linear_sum_assignment(cost)
        assert cost[i, j].max() <= 1e-9 * np.abs(want).max()
        np.testing.assert_allclose(sys.B, ref.B_w + L @ ref.D_w, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(sys.C, ref.C_z)
    with pytest.raises(ValueError, match="L must have shape"):
        paper.error_statespace(np.eye(5), 0.0, 0.0)


@pytest.mark.parametrize(
    ("d1", "d2", "name"),
    [
        (1.0000001, 0.0, "delta1"),
        (0.0, -2.0, "delta2"),
        (np.nan, 0.0, "delta1"),
        (0.0, np.inf, "delta2"),
    ],
)
def test_delta_outside_raises(paper: lft.LftModel, d1: float, d2: float, name: str) -> None:
    for call in (paper.evaluate, paper.rho, paper.statespace, paper.Delta):
        with pytest.raises(ValueError, match=name):
            call(d1, d2)
    with pytest.raises(ValueError, match=name):
        paper.error_statespace(np.zeros((6, 6)), d1, d2)


def test_delta_of_rho_outside_raises(paper: lft.LftModel) -> None:
    with pytest.raises(ValueError, match="delta2"):
        paper.delta([1.0, 0.25])


@pytest.mark.parametrize(
    "box",
    [
        (1.1112, 0.9495, 0.0111, 0.2010),  # r1 reversed
        (0.9495, 1.1112, 0.2, 0.2),  # r2 empty
        (0.9495, 1.1112, -0.01, 0.2010),  # non-positive
        (0.9495, 1.1112, 0.0111),  # three values
        (0.9495, 1.1112, 0.0111, np.inf),
    ],
)
def test_bad_box_raises(box) -> None:
    with pytest.raises(ValueError, match="r1|r2|4 values"):
        lft.lft_model(LpvModel(noise=ConstantNoise(50 * ARCSEC)), box)


def test_bad_box_error_is_input_error() -> None:
    with pytest.raises(cn.InputError, match="r1_min must be below r1_max"):
        lft.lft_model(LpvModel(), (1.0, 1.0, 0.01, 0.2))


# ---------------------------------------------------------------------------------------------
# Noise models and repetition counts


BOX2 = ParameterBox(0.98, 1.07, 0.02, 0.15)
NOISE_CASES = [
    # (noise, box, n1, n2)
    (RangeLinearNoise(), PAPER_TABLE_I, 12, 12),
    (RangeLinearNoise(50.0, 500.0, box=BOX2.as_tuple()), BOX2, 12, 12),
    # LFT box inside the noise box: still affine, different W̄, W̃.
    (RangeLinearNoise(), BOX2, 12, 12),
    # Extrapolated (not clamped) beyond the noise box.
    (
        RangeLinearNoise(50.0, 500.0, box=BOX2.as_tuple(), clamp=False),
        (0.975, 1.08, 0.019, 0.16),
        12,
        12,
    ),
    (RangeLinearNoise(200.0, 200.0), PAPER_TABLE_I, 9, 9),
    (SqrtAlphaNoise(1e-6, 4e-6), PAPER_TABLE_I, 12, 12),
    (SqrtAlphaNoise(1e-6, 0.0), PAPER_TABLE_I, 12, 9),
    (ConstantNoise(50 * ARCSEC, 80 * ARCSEC), PAPER_TABLE_I, 9, 9),
]


@pytest.mark.parametrize(("noise", "box", "n1", "n2"), NOISE_CASES)
def test_noise_models_exact(noise, box, n1: int, n2: int) -> None:
    lm = lft.lft_model(LpvModel(noise=noise, process_weight=0.7), box)
    assert (lm.n1, lm.n2) == (n1, n2)
    n = n1 + n2
    assert lm.B2.shape == (6, n) and lm.D12.shape == (n, n) and lm.D22.shape == (9, n)
    check_against_model(lm, seed=6)
    # W_k(r_k) read from the closed LFT equals the noise model's own weights (Rust).
    for d in deltas(7, 20):
        got = lm.evaluate(*d).theta[3:]
        np.testing.assert_allclose(got, noise.weights(lm.rho(*d)), rtol=RTOL, atol=0)


def test_mu_and_process_weight() -> None:
    lm = lft.lft_model(LpvModel(mu=0.2, noise=SqrtAlphaNoise(1e-6, 1e-6), process_weight=3.0))
    check_against_model(lm, seed=8)


def test_clamped_noise_beyond_its_box_raises() -> None:
    """A clamped RangeLinearNoise is not affine past its own box: no exact LFT."""
    with pytest.raises(ValueError, match="clamped"):
        lft.lft_model(LpvModel(noise=RangeLinearNoise(box=BOX2.as_tuple())), PAPER_TABLE_I)


def test_negative_extrapolated_weight_raises() -> None:
    noise = RangeLinearNoise(50.0, 500.0, box=(0.9495, 1.1112, 0.15, 0.2010), clamp=False)
    with pytest.raises(ValueError, match="negative"):
        lft.lft_model(LpvModel(noise=noise), PAPER_TABLE_I)


def test_paper_counts_documented(paper: lft.LftModel) -> None:
    assert (paper.n1, paper.n2) == (12, 12)
    assert paper.Delta(0.5, -0.5).shape == (24, 24)
    assert "n1 = n2 = 12" in lft.__doc__


# ---------------------------------------------------------------------------------------------
# Minimality: for each δ_k (the other at 0, so its loop is open) the channels form a realization
# M22 + M21 (sI − M11)⁻¹ M12 in s = 1/δ_k; it has the fewest states iff it is controllable and
# observable (PBH test at the eigenvalues of M11: −r̃_k and, with a noise channel, 0).


def is_minimal(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> bool:
    n = A.shape[0]
    for lam in np.unique(np.round(np.linalg.eigvals(A).real, 9)):
        for test in (np.vstack([A - lam * np.eye(n), C]), np.hstack([A - lam * np.eye(n), B])):
            s = np.linalg.svd(test, compute_uv=False)
            if s[-1] <= 1e-10 * s[0]:
                return False
    return True


def blocks(lm: lft.LftModel, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    M, n = lm.M, lm.n1 + lm.n2
    sl = slice(0, lm.n1) if k == 0 else slice(lm.n1, n)
    return M[:n, :n][sl, sl], M[:n, n:][sl], M[n:, :n][:, sl]


@pytest.mark.parametrize(("noise", "box", "n1", "n2"), NOISE_CASES)
def test_counts_are_minimal(noise, box, n1: int, n2: int) -> None:
    lm = lft.lft_model(LpvModel(noise=noise), box)
    for k in range(2):
        A, B, C = blocks(lm, k)
        assert is_minimal(A, B, C)
        # Independent reference: python-control (slycot) finds nothing to remove.
        sys = control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])))
        assert control.minreal(sys, verbose=False).nstates == A.shape[0]


def test_minimality_check_can_fail(paper: lft.LftModel) -> None:
    """A separate 1/r2 stage for C_y (not shared with the 1/r2³ chain) represents the same
    plant with 15 repetitions: the test must call it non-minimal."""
    A, B, C = blocks(paper, 1)
    a = paper.rtilde[1]
    y2 = slice(9, 12)  # rows of y_m,2 among the outputs (ẋ, y_m, z) of M21
    A3 = np.zeros((15, 15))
    A3[:12, :12] = A
    A3[12:, 12:] = -a * np.eye(3)  # the extra stage: q = r⃗_2 − r̃_2 p
    B3 = np.vstack([B, B[:3]])
    C3 = np.hstack([C, np.zeros((C.shape[0], 3))])
    C3[y2, 12:] = C[y2, :3]  # y_m,2 now reads the extra stage ...
    C3[y2, :3] = 0.0  # ... and no longer the first stage of the chain
    for delta in (-0.8, 0.3, 1.0):
        s = 1.0 / delta
        h = C @ np.linalg.solve(s * np.eye(12) - A, B)
        h3 = C3 @ np.linalg.solve(s * np.eye(15) - A3, B3)
        np.testing.assert_allclose(h3, h, rtol=1e-12, atol=1e-12 * np.abs(h).max())
    assert not is_minimal(A3, B3, C3)
    assert is_minimal(A, B, C)
