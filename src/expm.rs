//! The matrix exponential, for the exact zero-order-hold discretization of the observer.
//!
//! Scaling and squaring with the [13/13] Padé approximant (N. J. Higham, "The scaling and
//! squaring method for the matrix exponential revisited", SIAM J. Matrix Anal. Appl. 26, 2005,
//! the algorithm scipy's `expm` is built on): A is divided by 2^s so that ‖A‖₁ ≤ θ₁₃ = 5.37,
//! where the approximant is accurate to double precision, and the result squared s times.
//! Fixed sizes, no heap: the observer calls it once per sample.

use nalgebra::SMatrix;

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

fn norm1<const D: usize>(a: &SMatrix<f64, D, D>) -> f64 {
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

/// e^A for a small square matrix. Returns `None` if A is not finite or the Padé denominator
/// is singular (neither happens for finite A after scaling).
pub fn expm<const D: usize>(a: &SMatrix<f64, D, D>) -> Option<SMatrix<f64, D, D>> {
    if !a.iter().all(|v| v.is_finite()) {
        return None;
    }
    let nrm = norm1(a);
    let s = if nrm > THETA_13 {
        (nrm / THETA_13).log2().ceil() as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-s);
    let id = SMatrix::<f64, D, D>::identity();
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
    let mut r = solve(v - u, v + u)?;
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
}
