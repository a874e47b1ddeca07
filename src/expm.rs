//! The matrix exponential, for the exact zero-order-hold discretization of the observer.
//!
//! N. J. Higham, "The scaling and squaring method for the matrix exponential revisited", SIAM
//! J. Matrix Anal. Appl. 26, 2005 (Algorithm 2.3, the one scipy's `expm` is built on): the
//! [m/m] Padé approximant of the lowest degree m ∈ {3, 5, 7, 9} whose θ_m bounds ‖A‖₁, each
//! accurate to double precision there; above θ₉, A is divided by 2^s so that ‖A‖₁ ≤ θ₁₃ = 5.37,
//! the [13/13] approximant taken and the result squared s times. (A Magnus Ω over one 10-s
//! sample, ‖·‖₁ ~ 1e-3, would take degree 3; the EKF uses the Taylor polynomials of
//! `crate::small_expm` there, which need no solve.) The paper's H∞ observer
//! does not: its ‖FΔt‖₁ is 1.8 … 22 across Table I's box (the gain's non-normal injection),
//! though its spectral radius is only 0.05 … 0.56, so it takes degree 13 and at perilune two
//! squarings. For it, [`expm_affine`] computes exp([A g; 0 0]) from N-square products (the
//! zero last row left out, the same bits as the assembled matrix) and [`expm_affine_phi`]
//! its last column alone; the observer's predictor sums that column as the Taylor series on
//! the vector instead ([`phi1_taylor`], no squaring), the Padé method where that series
//! declines. The accuracy is normwise (ε relative to the whole matrix): a block many orders
//! below the rest, such as the position block of a Van Loan noise integral over a
//! short Δt, can carry a larger relative error (2e-10 measured at ‖A‖₁ = 1.5e-3); the
//! observer's, the EKF's and the synthesis' uses need the normwise accuracy only. Fixed sizes,
//! no heap: the observer and the EKF call it once per sample.

use std::ops::{Add, AddAssign, Mul, Sub};

use nalgebra::{SMatrix, SVector};

/// Padé [13/13] coefficients b₀ … b₁₃.
const B: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];
const THETA_13: f64 = 5.371_920_351_148_152;

/// The lower degrees m with their θ_m and coefficients b₀ … b_m (Higham 2005, Table 2.3).
const THETA_3: f64 = 1.495_585_217_958_292e-2;
const THETA_5: f64 = 2.539_398_330_063_23e-1;
const THETA_7: f64 = 9.504_178_996_162_932e-1;
const THETA_9: f64 = 2.097_847_961_257_068;
const B3: [f64; 4] = [120.0, 60.0, 12.0, 1.0];
const B5: [f64; 6] = [30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0];
const B7: [f64; 8] = [
    17_297_280.0,
    8_648_640.0,
    1_995_840.0,
    277_200.0,
    25_200.0,
    1512.0,
    56.0,
    1.0,
];
const B9: [f64; 10] = [
    17_643_225_600.0,
    8_821_612_800.0,
    2_075_673_600.0,
    302_702_400.0,
    30_270_240.0,
    2_162_160.0,
    110_880.0,
    3960.0,
    90.0,
    1.0,
];

/// The matrix 1-norm (largest column sum), the norm Higham's θ_m bound.
pub(crate) fn norm1<const D: usize>(a: &SMatrix<f64, D, D>) -> f64 {
    (0..D)
        .map(|j| a.column(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// X with M X = R by Gaussian elimination with partial pivoting (`None` if M is singular).
fn solve<const D: usize>(
    mut m: SMatrix<f64, D, D>,
    mut r: SMatrix<f64, D, D>,
) -> Option<SMatrix<f64, D, D>> {
    for k in 0..D {
        let p = (k..D).max_by(|&i, &j| m[(i, k)].abs().total_cmp(&m[(j, k)].abs()))?;
        if m[(p, k)] == 0.0 || !m[(p, k)].is_finite() {
            return None;
        }
        m.swap_rows(k, p);
        r.swap_rows(k, p);
        for i in (k + 1)..D {
            let f = m[(i, k)] / m[(k, k)];
            if f != 0.0 {
                for j in k..D {
                    m[(i, j)] -= f * m[(k, j)];
                }
                for j in 0..D {
                    r[(i, j)] -= f * r[(k, j)];
                }
            }
        }
    }
    for k in (0..D).rev() {
        for j in 0..D {
            let mut acc = r[(k, j)];
            for i in (k + 1)..D {
                acc -= m[(k, i)] * r[(i, j)];
            }
            r[(k, j)] = acc / m[(k, k)];
        }
    }
    Some(r)
}

/// What the Padé evaluation needs of a square matrix: a plain one, or the affine
/// [`Affine`] form of an augmented one.
trait Square:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Mul<f64, Output = Self>
    + AddAssign
{
    fn identity() -> Self;
    fn zeros() -> Self;
    fn norm1(&self) -> f64;
    fn is_finite(&self) -> bool;
    /// X with M X = R (`None` if M is singular). Without `whole`, only what
    /// [`Square::last_column`] reads is solved for.
    fn solve(m: Self, r: Self, whole: bool) -> Option<Self>;
}

impl<const D: usize> Square for SMatrix<f64, D, D> {
    fn identity() -> Self {
        SMatrix::identity()
    }
    fn zeros() -> Self {
        SMatrix::zeros()
    }
    fn norm1(&self) -> f64 {
        norm1(self)
    }
    fn is_finite(&self) -> bool {
        self.iter().all(|v| v.is_finite())
    }
    fn solve(m: Self, r: Self, _whole: bool) -> Option<Self> {
        solve(m, r)
    }
}

/// The (N+1)-square matrix [m v; 0 c], stored without its last row of zeros. Every
/// operation is the one on the assembled matrix with the terms of the zero row left out, in
/// the same order: exact zeros added or multiplied change no bit, so the results are those of
/// the assembled matrix (up to the sign of a zero), at the cost of N-square products.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Affine<const N: usize> {
    m: SMatrix<f64, N, N>,
    v: SVector<f64, N>,
    c: f64,
}

impl<const N: usize> Add for Affine<N> {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        Self {
            m: self.m + o.m,
            v: self.v + o.v,
            c: self.c + o.c,
        }
    }
}

impl<const N: usize> Sub for Affine<N> {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        Self {
            m: self.m - o.m,
            v: self.v - o.v,
            c: self.c - o.c,
        }
    }
}

impl<const N: usize> AddAssign for Affine<N> {
    #[inline]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<const N: usize> Mul<f64> for Affine<N> {
    type Output = Self;
    #[inline]
    fn mul(self, s: f64) -> Self {
        Self {
            m: self.m * s,
            v: self.v * s,
            c: self.c * s,
        }
    }
}

impl<const N: usize> Mul for Affine<N> {
    type Output = Self;
    /// [m₁ v₁; 0 c₁][m₂ v₂; 0 c₂] = [m₁m₂, m₁v₂ + v₁c₂; 0, c₁c₂]: the last column's sum over
    /// k ends with the k = N term, as in the assembled product.
    #[inline]
    fn mul(self, o: Self) -> Self {
        Self {
            m: self.m * o.m,
            v: self.m * o.v + self.v * o.c,
            c: self.c * o.c,
        }
    }
}

impl<const N: usize> Square for Affine<N> {
    fn identity() -> Self {
        Self {
            m: SMatrix::identity(),
            v: SVector::zeros(),
            c: 1.0,
        }
    }
    fn zeros() -> Self {
        Self {
            m: SMatrix::zeros(),
            v: SVector::zeros(),
            c: 0.0,
        }
    }
    fn norm1(&self) -> f64 {
        // The zero row adds nothing to a column's sum.
        norm1(&self.m).max(self.v.iter().map(|x| x.abs()).sum::<f64>() + self.c.abs())
    }
    fn is_finite(&self) -> bool {
        self.m.iter().chain(self.v.iter()).all(|x| x.is_finite()) && self.c.is_finite()
    }
    /// [`solve`] on the assembled matrices: the zero row is never a pivot before the last
    /// column (a tie at zero fails both ways) and is never eliminated (its factor is zero),
    /// and in the back substitution it contributes zeros to all but the last column.
    fn solve(mut m: Self, mut r: Self, whole: bool) -> Option<Self> {
        for k in 0..N {
            // `solve`'s pivot: the last of the largest |m_ik| (a NaN or an infinity there
            // fails as it does in `solve`).
            let mut p = k;
            for i in k..N {
                let v = m.m[(i, k)].abs();
                if !v.is_finite() {
                    return None;
                }
                if v >= m.m[(p, k)].abs() {
                    p = i;
                }
            }
            if m.m[(p, k)] == 0.0 {
                return None;
            }
            m.m.swap_rows(k, p);
            m.v.swap_rows(k, p);
            r.m.swap_rows(k, p);
            r.v.swap_rows(k, p);
            for i in (k + 1)..N {
                let f = m.m[(i, k)] / m.m[(k, k)];
                if f != 0.0 {
                    for j in k..N {
                        m.m[(i, j)] -= f * m.m[(k, j)];
                    }
                    m.v[i] -= f * m.v[k];
                    if whole {
                        for j in 0..N {
                            r.m[(i, j)] -= f * r.m[(k, j)];
                        }
                    }
                    r.v[i] -= f * r.v[k];
                }
            }
        }
        if m.c == 0.0 || !m.c.is_finite() {
            return None;
        }
        let c = r.c / m.c;
        for k in (0..N).rev() {
            if whole {
                for j in 0..N {
                    let mut acc = r.m[(k, j)];
                    for i in (k + 1)..N {
                        acc -= m.m[(k, i)] * r.m[(i, j)];
                    }
                    r.m[(k, j)] = acc / m.m[(k, k)];
                }
            }
            let mut acc = r.v[k];
            for i in (k + 1)..N {
                acc -= m.m[(k, i)] * r.v[i];
            }
            acc -= m.v[k] * c;
            r.v[k] = acc / m.m[(k, k)];
        }
        r.c = c;
        Some(r)
    }
}

/// e^A for a small square matrix. Returns `None` if A is not finite or the Padé denominator
/// is singular (neither happens for finite A after scaling).
pub fn expm<const D: usize>(a: &SMatrix<f64, D, D>) -> Option<SMatrix<f64, D, D>> {
    pade(*a, true)
}

/// exp([A g; 0 0]) = [E φ; 0 1] of the augmented matrix of an affine ODE x' = A x + g over
/// a unit step (E = e^A, φ = φ₁(A) g): the same numbers as [`expm`] of the assembled
/// (N+1)-square matrix, from N-square products ([`Affine`]).
pub fn expm_affine<const N: usize>(
    a: &SMatrix<f64, N, N>,
    g: &SVector<f64, N>,
) -> Option<(SMatrix<f64, N, N>, SVector<f64, N>)> {
    let e = pade(
        Affine {
            m: *a,
            v: *g,
            c: 0.0,
        },
        true,
    )?;
    Some((e.m, e.v))
}

/// φ alone of [`expm_affine`] (the step of x' = A x + g from x = 0), the same bits: the
/// solve skips E's columns when no squaring needs them.
pub fn expm_affine_phi<const N: usize>(
    a: &SMatrix<f64, N, N>,
    g: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    let e = pade(
        Affine {
            m: *a,
            v: *g,
            c: 0.0,
        },
        false,
    )?;
    Some(e.v)
}

/// Largest ‖A²‖₁^{1/2} at which [`phi1_taylor`] tries the series: the paper design's observer
/// blocks reach 6.2 at the box's smallest r₂ (‖A‖₁ = 39 there); far above, the terms'
/// transient growth costs more products (and digits) than the Padé method.
const PHI1_TAYLOR_MAX_ROOT: f64 = 16.0;

/// Most terms [`phi1_taylor`] sums before it declines.
const PHI1_TAYLOR_MAX_TERMS: usize = 64;

/// Largest Σₖ‖vₖ‖₁ / ‖φ‖₁ (the terms' mass against the sum) [`phi1_taylor`] accepts: the
/// rounding of the sum is a few u times that mass, so at most ~2⁶ u relative is lost (the
/// paper design's blocks: at most 2.1).
const PHI1_TAYLOR_MAX_MASS: f64 = 64.0;

/// φ = φ₁(A) g = Σₖ Aᵏ g / (k+1)! (the last column of [`expm_affine`], the step of
/// x' = A x + g from x = 0 over a unit step) by its Taylor series acting on g: matrix-vector
/// products vₖ = A vₖ₋₁ / (k+1) instead of the Padé method's matrix products and solve
/// (the approach of Al-Mohy & Higham 2011, "Computing the action of the matrix exponential",
/// without their scaling: the observer's blocks have ‖A‖₁ of 2 … 39 across Table I's box but
/// ‖A²‖₁^{1/2} of only 0.35 … 6.2, the 1-norm being inflated by the gain's non-normal
/// injection, so the terms decay after a short transient).
///
/// The sum stops after term m once its tail is provably below u/2 of the sum: with
/// t = ‖A‖₁/(m+2) and q = ‖A²‖₁/(m+2)² < 1, ‖v_{m+2j}‖ ≤ qʲ ‖vₘ‖ and
/// ‖v_{m+2j+1}‖ ≤ t qʲ ‖vₘ‖ (since (m+1)!/(m+i+1)! ≤ (m+2)⁻ⁱ), so the tail is at most
/// ‖vₘ‖ (q + t)/(1 − q) (in exact arithmetic). `None` (the caller takes the Padé method) when
/// ‖A²‖₁^{1/2} > 16, when no such m ≤ 64 exists, when the terms' mass exceeds 64 ‖φ‖₁
/// (cancellation) or when anything is not finite.
pub fn phi1_taylor<const N: usize>(
    a: &SMatrix<f64, N, N>,
    g: &SVector<f64, N>,
) -> Option<SVector<f64, N>> {
    let n1 = norm1(a);
    let n2 = norm1(&(a * a));
    // The negated test also declines a NaN norm.
    let finite = n1.is_finite() && g.iter().all(|v| v.is_finite());
    if !(n2 <= PHI1_TAYLOR_MAX_ROOT * PHI1_TAYLOR_MAX_ROOT && finite) {
        return None;
    }
    let l1 = |v: &SVector<f64, N>| v.iter().map(|x| x.abs()).sum::<f64>();
    let mut v = *g;
    let mut sum = *g;
    let mut mass = l1(g);
    for (k, &reciprocal) in RECIPROCALS[..=PHI1_TAYLOR_MAX_TERMS]
        .iter()
        .enumerate()
        .skip(1)
    {
        v = a * v * reciprocal;
        sum += v;
        let size = l1(&v);
        mass += size;
        // vₖ = 0 ends the series exactly; else the tail bound against u/2 = ε/4 of the sum.
        if size == 0.0 || tail_is_below(size, n1, n2, k, || l1(&sum)) {
            let total = l1(&sum);
            return (total.is_finite() && mass <= PHI1_TAYLOR_MAX_MASS * total).then_some(sum);
        }
    }
    None
}

/// 1/(i + 1) for the series' divisors: a division by a small integer is rounded once,
/// at compile time as at run time, so the terms are the numbers the loop's own divisions gave
/// (three divisions per term were a large part of the series' time).
const RECIPROCALS: [f64; PHI1_TAYLOR_MAX_TERMS + 2] = {
    let mut r = [0.0; PHI1_TAYLOR_MAX_TERMS + 2];
    let mut i = 0;
    while i < r.len() {
        r[i] = 1.0 / (i + 1) as f64;
        i += 1;
    }
    r
};

/// [`phi1_taylor`]'s stopping test after term k, ‖vₖ‖ (q + t)/(1 − q) ≤ ε/4 · ‖sum‖ with
/// t = ‖A‖/(k + 2) and q = ‖A²‖/(k + 2)², q < 1: decided exactly as the division form decides
/// it. The form with reciprocals and no division differs from it by a few units of rounding
/// (q < ½ keeps 1 − q from cancelling; the threshold and q + t are kept far from the
/// subnormals, whose rounding is not relative, and from overflow), so where it clears the
/// threshold by a relative 1e-12 its answer is the division form's, and only the undecided
/// rest takes the divisions.
fn tail_is_below(size: f64, n1: f64, n2: f64, k: usize, total: impl Fn() -> f64) -> bool {
    let r = RECIPROCALS[k + 1];
    let (t, q) = (n1 * r, n2 * r * r);
    if q < 0.5 {
        let cut = 0.25 * f64::EPSILON * total() * (1.0 - q);
        let normal = |v: f64| v > 1e-280 && v < 1e280;
        if normal(cut) && (q + t == 0.0 || normal(q + t)) {
            let lhs = size * (q + t);
            if lhs < cut * (1.0 - 1e-12) {
                return true;
            }
            if lhs > cut * (1.0 + 1e-12) {
                return false;
            }
        }
    } else if q > 1.0 + 1e-12 {
        return false;
    }
    let (t, q) = (n1 / (k + 2) as f64, n2 / ((k + 2) * (k + 2)) as f64);
    q < 1.0 && size * (q + t) / (1.0 - q) <= 0.25 * f64::EPSILON * total()
}

/// Algorithm 2.3 of Higham 2005 (module notes) on any [`Square`]. Without `whole`, only the
/// last column of an [`Affine`] result is meant (the other columns are then not solved for
/// unless the squarings need them).
fn pade<T: Square>(a: T, whole: bool) -> Option<T> {
    if !a.is_finite() {
        return None;
    }
    let nrm = a.norm1();
    let id = T::identity();
    if nrm <= THETA_9 {
        // U = A Σ b_{2i+1} A^{2i}, V = Σ b_{2i} A^{2i} with the powers A², A⁴, … formed once.
        let b: &[f64] = if nrm <= THETA_3 {
            &B3
        } else if nrm <= THETA_5 {
            &B5
        } else if nrm <= THETA_7 {
            &B7
        } else {
            &B9
        };
        let a2 = a * a;
        let mut power = id;
        let mut u = T::zeros();
        let mut v = T::zeros();
        for (i, pair) in b.chunks_exact(2).enumerate() {
            if i > 0 {
                power = if i == 1 { a2 } else { power * a2 };
            }
            v += power * pair[0];
            u += power * pair[1];
        }
        let u = a * u;
        return T::solve(v - u, v + u, whole);
    }
    let s = if nrm > THETA_13 {
        (nrm / THETA_13).log2().ceil() as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-s);
    let a2 = a * a;
    let a4 = a2 * a2;
    let a6 = a4 * a2;
    let u = a
        * (a6 * (a6 * B[13] + a4 * B[11] + a2 * B[9])
            + a6 * B[7]
            + a4 * B[5]
            + a2 * B[3]
            + id * B[1]);
    let v =
        a6 * (a6 * B[12] + a4 * B[10] + a2 * B[8]) + a6 * B[6] + a4 * B[4] + a2 * B[2] + id * B[0];
    let mut r = T::solve(v - u, v + u, whole || s > 0)?;
    for _ in 0..s {
        r = r * r;
    }
    Some(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix3};

    #[test]
    fn rotation_generator() {
        // exp([[0, −θ], [θ, 0]]) is the rotation by θ.
        for th in [0.1, 1.0, 7.5, 100.0] {
            let e = expm(&Matrix2::new(0.0, -th, th, 0.0)).unwrap();
            let r = Matrix2::new(th.cos(), -th.sin(), th.sin(), th.cos());
            assert!((e - r).amax() < 1e-13 * th.max(1.0), "θ = {th}");
        }
    }

    #[test]
    fn triangular_closed_form() {
        // exp([[a, 1], [0, b]]) = [[eᵃ, (eᵃ − eᵇ)/(a − b)], [0, eᵇ]].
        let (a, b) = (-3.0, -40.0);
        let e = expm(&Matrix2::new(a, 1.0, 0.0, b)).unwrap();
        assert!((e[(0, 0)] - f64::exp(a)).abs() < 1e-15);
        assert!((e[(1, 1)] - f64::exp(b)).abs() < 1e-15);
        let off = (f64::exp(a) - f64::exp(b)) / (a - b);
        assert!((e[(0, 1)] - off).abs() < 1e-15 * off.abs().max(1e-300) + 1e-18);
    }

    #[test]
    fn nilpotent_and_inverse() {
        let n = Matrix3::new(0.0, 1.0, 2.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0);
        let e = expm(&n).unwrap();
        let exact = Matrix3::identity() + n + n * n * 0.5;
        assert!((e - exact).amax() < 1e-15);
        let m = Matrix3::new(-1.0, 2.0, 0.5, 0.3, -4.0, 1.0, 0.0, 0.7, -0.2);
        let prod = expm(&m).unwrap() * expm(&(-m)).unwrap();
        assert!((prod - Matrix3::identity()).amax() < 1e-13);
        assert!(expm(&Matrix2::new(f64::NAN, 0.0, 0.0, 0.0)).is_none());
    }

    /// Each degree (3, 5, 7, 9 and the scaled 13) just below its θ, on a non-normal 6 × 6
    /// matrix, against the Taylor series summed to convergence (60 terms; its rounding is
    /// about ε · e^‖A‖), and the rotation closed form at the same norms.
    #[test]
    fn every_degree_is_accurate_to_rounding() {
        use nalgebra::Matrix6;
        let m = Matrix6::from_fn(|i, j| {
            ((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.4 + (i == j) as u8 as f64 * 0.3
        });
        let m = m / norm1(&m);
        for theta in [THETA_3, THETA_5, THETA_7, THETA_9, THETA_13] {
            let a = m * (theta * 0.999);
            let mut term = Matrix6::identity();
            let mut sum = term;
            for k in 1..60 {
                term = term * a / k as f64;
                sum += term;
            }
            let e = expm(&a).unwrap();
            let err = (e - sum).amax() / sum.amax();
            assert!(err < 2e-15 * (theta.max(1.0)), "θ = {theta}: {err:e}");
            let th = theta * 0.999;
            let r = expm(&Matrix2::new(0.0, -th, th, 0.0)).unwrap();
            let exact = Matrix2::new(th.cos(), -th.sin(), th.sin(), th.cos());
            assert!((r - exact).amax() < 4.0 * f64::EPSILON, "θ = {theta}");
        }
    }

    /// The stopping test with reciprocals decides as the division form does: on random
    /// norms and terms; on terms placed within a few ulps of the threshold (where the fast
    /// form must hand over to the divisions), with q near 1, with subnormal norms (whose
    /// rounding is not relative) and with a threshold among the subnormals; and on 0, ∞ and
    /// NaN terms.
    #[test]
    fn phi1_tail_test_decides_as_the_division_form() {
        let exact = |size: f64, n1: f64, n2: f64, k: usize, total: f64| {
            let (t, q) = (n1 / (k + 2) as f64, n2 / ((k + 2) * (k + 2)) as f64);
            q < 1.0 && size * (q + t) / (1.0 - q) <= 0.25 * f64::EPSILON * total
        };
        let mut rng = crate::random::Rng::new(7);
        let mut near = 0;
        for i in 0..400_000 {
            let k =
                1 + (rng.uniform() * PHI1_TAYLOR_MAX_TERMS as f64) as usize % PHI1_TAYLOR_MAX_TERMS;
            let kk = ((k + 2) * (k + 2)) as f64;
            let (mut n1, mut n2) = (rng.uniform() * 40.0, rng.uniform() * 2.0 * kk);
            let mut total = 10f64.powf(rng.uniform() * 20.0 - 10.0);
            match i % 5 {
                // q within a relative 1e-15 … 1 below or above 1.
                1 => n2 = kk * (1.0 + (rng.uniform() - 0.5) * 10f64.powf(-15.0 * rng.uniform())),
                // Subnormal norms.
                2 => {
                    n1 = rng.uniform() * 1e-310;
                    n2 = if rng.uniform() < 0.5 {
                        0.0
                    } else {
                        rng.uniform() * 1e-312
                    };
                }
                // A threshold among the subnormals.
                3 => total = 10f64.powf(-300.0 - 20.0 * rng.uniform()),
                _ => {}
            }
            let (t, q) = (n1 / (k + 2) as f64, n2 / kk);
            let at = 0.25 * f64::EPSILON * total * (1.0 - q) / (q + t);
            // Most terms sit on the threshold, moved by up to 8 ulps either way.
            let size = if i % 7 != 6 && q < 1.0 && at.is_finite() && at > 0.0 {
                near += 1;
                at * (1.0 + (rng.uniform() - 0.5) * 16.0 * f64::EPSILON)
            } else {
                total * 10f64.powf(rng.uniform() * 8.0 - 22.0)
            };
            for size in [size, 0.0, f64::INFINITY, f64::NAN] {
                assert_eq!(
                    tail_is_below(size, n1, n2, k, || total),
                    exact(size, n1, n2, k, total),
                    "size {size:e}, n1 {n1:e}, n2 {n2:e}, k {k}, total {total:e}"
                );
            }
        }
        // A subnormal t that n1 · (1/10) and n1 / 10 round to different numbers.
        let (n1, k) = (5.690967e-317, 8);
        let size = 0.25 * f64::EPSILON / (n1 / 10.0);
        for s in [size * (1.0 - 1e-9), size, size * (1.0 + 1e-9)] {
            assert_eq!(
                tail_is_below(s, n1, 0.0, k, || 1.0),
                exact(s, n1, 0.0, k, 1.0)
            );
        }
        assert!(near > 150_000, "{near} cases on the threshold");
        for (i, r) in RECIPROCALS.iter().enumerate() {
            assert_eq!(*r, 1.0 / (i + 1) as f64);
        }
    }

    /// The affine form gives the assembled exponential's numbers bit for bit, in every
    /// branch (degrees 3 … 9, 13 unscaled and scaled by up to 2^40), for 4 + 1 and 2 + 1
    /// (the observer's blocks) and a singular denominator fails both ways.
    /// The series action against closed forms (a rotation generator: φ₁ has sin θ/θ and
    /// 2 sin²(θ/2)/θ; a triangular matrix with a large off-diagonal, non-normal as the
    /// observer's blocks are) and against the Padé φ on non-normal 4 × 4 matrices of norm
    /// 1e-4 … 77; and where it declines.
    #[test]
    fn phi1_taylor_matches_closed_forms_and_the_pade_phi() {
        use nalgebra::{Matrix4, Vector2, Vector4};
        let eps = f64::EPSILON;
        for th in [1e-3f64, 0.1, 1.0, 3.0] {
            let a = Matrix2::new(0.0, -th, th, 0.0);
            let g = Vector2::new(0.7, -0.2);
            let (s, c) = (th.sin() / th, 2.0 * (th / 2.0).sin().powi(2) / th);
            let exact = Matrix2::new(s, -c, c, s) * g;
            let got = phi1_taylor(&a, &g).unwrap();
            // The terms' rounding (mass ≤ e^θ/θ ‖g‖ against a sum of ~‖g‖/θ).
            assert!((got - exact).amax() < 8.0 * eps * th.exp(), "θ = {th}");
        }
        // At θ = 7.5 the terms reach e^θ/θ ~ 240 for a sum of ~0.3: declined (cancellation).
        let rot = |th: f64| Matrix2::new(0.0, -th, th, 0.0);
        assert!(phi1_taylor(&rot(7.5), &Vector2::new(0.7, -0.2)).is_none());
        // [[a, c], [0, b]]: φ₁ = [[φ₁(a), c (φ₁(a) − φ₁(b))/(a − b)], [0, φ₁(b)]] with
        // φ₁(z) = (eᶻ − 1)/z, on g = e₂.
        let (a, b, c) = (-0.5, -2.0, 20.0);
        let p1 = |z: f64| f64::exp_m1(z) / z;
        let got = phi1_taylor(&Matrix2::new(a, c, 0.0, b), &Vector2::new(0.0, 1.0)).unwrap();
        let exact = Vector2::new(c * (p1(a) - p1(b)) / (a - b), p1(b));
        assert!((got - exact).amax() < 32.0 * eps * c, "{got} {exact}");
        let base = Matrix4::from_fn(|i, j| {
            ((i * 5 + j * 7 + 3) % 13) as f64 / 13.0 - 0.45 - (i == j) as u8 as f64 * 0.7
        });
        let g = Vector4::new(0.3, -1.1, 0.25, 2.0);
        let mut shear = Matrix4::identity();
        shear[(0, 2)] = 12.0;
        shear[(1, 3)] = -9.0;
        let shear_inv = shear.try_inverse().unwrap();
        for scale in [1e-4, 0.01, 0.3, 1.0] {
            // Similar to a matrix of modest spectrum (radius ≤ 1.4) with ‖A‖₁ up to 77
            // (‖A²‖₁^{1/2} up to 13), as the observer's blocks are.
            let a = shear * base * shear_inv * scale;
            let pade = expm_affine_phi(&a, &g).unwrap();
            let got = phi1_taylor(&a, &g).unwrap();
            let tol = 64.0 * eps * norm1(&a).max(1.0) * g.amax();
            assert!((got - pade).amax() < tol, "scale {scale}: {got} {pade}");
        }
        // Declined: ‖A²‖^{1/2} above 16, cancellation (eigenvalue −30: terms of 1e11 for a sum
        // of 1/30), non-finite input; a zero forcing is exactly zero.
        assert!(phi1_taylor(&(shear * base * shear_inv * 2.5), &g).is_none());
        assert!(phi1_taylor(&(base * 40.0), &g).is_none());
        assert!(phi1_taylor(&rot(17.0), &Vector2::new(1.0, 0.0)).is_none());
        assert!(phi1_taylor(&(Matrix2::identity() * -30.0), &Vector2::new(1.0, 0.0)).is_none());
        assert!(phi1_taylor(&Matrix2::new(f64::NAN, 0.0, 0.0, 0.0), &Vector2::zeros()).is_none());
        assert!(phi1_taylor(&Matrix2::zeros(), &Vector2::new(f64::INFINITY, 0.0)).is_none());
        assert_eq!(
            phi1_taylor(&(base * 2.0), &Vector4::zeros()),
            Some(Vector4::zeros())
        );
    }

    #[test]
    fn affine_form_is_the_assembled_exponential_to_the_bit() {
        use nalgebra::{Matrix4, Matrix5, Vector2, Vector4};
        let base = Matrix4::from_fn(|i, j| {
            ((i * 5 + j * 7 + 3) % 13) as f64 / 13.0 - 0.45 - (i == j) as u8 as f64 * 0.7
        });
        let g = Vector4::new(0.3, -1.1, 0.25, 2.0);
        let mut checked = 0;
        for scale in [1e-4, 0.01, 0.1, 0.5, 1.0, 1.5, 3.0, 20.0, 1e3, 1e6, 1e12] {
            let a = base * scale;
            let v = g * scale;
            let mut full = Matrix5::zeros();
            full.fixed_view_mut::<4, 4>(0, 0).copy_from(&a);
            full.fixed_view_mut::<4, 1>(0, 4).copy_from(&v);
            let e = expm(&full).unwrap();
            let (m, phi) = expm_affine(&a, &v).unwrap();
            assert_eq!(m, e.fixed_view::<4, 4>(0, 0).into_owned(), "scale {scale}");
            assert_eq!(
                phi,
                e.fixed_view::<4, 1>(0, 4).into_owned(),
                "scale {scale}"
            );
            assert_eq!(expm_affine_phi(&a, &v).unwrap(), phi);
            assert_eq!(e.fixed_view::<1, 5>(4, 0), Matrix5::identity().row(4));
            let a2 = a.fixed_view::<2, 2>(1, 1).into_owned();
            let v2 = Vector2::new(v[1], v[2]);
            let full2 = Matrix3::new(
                a2[(0, 0)],
                a2[(0, 1)],
                v2[0],
                a2[(1, 0)],
                a2[(1, 1)],
                v2[1],
                0.0,
                0.0,
                0.0,
            );
            let e2 = expm(&full2).unwrap();
            let (m2, phi2) = expm_affine(&a2, &v2).unwrap();
            assert_eq!(m2, e2.fixed_view::<2, 2>(0, 0).into_owned());
            assert_eq!(phi2, e2.fixed_view::<2, 1>(0, 2).into_owned());
            checked += 1;
        }
        assert_eq!(checked, 11);
        assert!(expm_affine(&Matrix2::new(f64::NAN, 0.0, 0.0, 0.0), &Vector2::zeros()).is_none());
        assert!(expm_affine(&Matrix2::zeros(), &Vector2::new(f64::INFINITY, 0.0)).is_none());
    }
}
