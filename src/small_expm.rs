//! e^A for a matrix of small norm by its truncated Taylor series: the EKF's Magnus Φ = e^Ω
//! over one sample (‖Ω‖₁ ~ 1e-3 at the paper's 10-s rate).
//!
//! The Taylor polynomial T_m of degree m ∈ {4, 6, 8} is taken when ‖A‖₁ ≤ θ_m, the largest
//! norm at which the remainder bound ‖e^A − T_m(A)‖₁ ≤ ‖A‖^{m+1}/(m+1)! · 1/(1 − ‖A‖/(m+2))
//! is at most u = 2⁻⁵³; since ‖e^A‖ ≥ e^{−‖A‖} ≈ 1 there, that is an error of u relative to
//! e^A, the accuracy the Padé approximants of `crate::expm` are chosen for (Higham 2005). The
//! polynomials are evaluated by Paterson & Stockmeyer's scheme: two, three and four 6 × 6
//! products, against the Padé [3/3] approximant's two products and a linear solve (θ₃ =
//! 0.015) that it replaces. Above θ₈ the scaled Padé method of `crate::expm` is used.

use nalgebra::SMatrix;

use crate::expm::norm1;

/// θ₄, θ₆, θ₈: the remainder bound of the module notes equals u = 2⁻⁵³ there (bisection on
/// the bound, to 16 digits, rounded down).
const THETA_4: f64 = 1.678_394_294_524_319e-3;
const THETA_6: f64 = 1.776_452_568_877_372e-2;
const THETA_8: f64 = 6.993_274_988_239_931e-2;

/// 1/k! for k = 0 … 8.
const INV_FACT: [f64; 9] = [
    1.0,
    1.0,
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
];

/// c₀ I + c₁ A + c₂ A² (A² given).
fn quadratic<const D: usize>(
    a: &SMatrix<f64, D, D>,
    a2: &SMatrix<f64, D, D>,
    c: [f64; 3],
) -> SMatrix<f64, D, D> {
    let mut out = a * c[1] + a2 * c[2];
    for i in 0..D {
        out[(i, i)] += c[0];
    }
    out
}

/// e^A: the Taylor polynomial of the lowest degree whose θ bounds ‖A‖₁ (module notes), else
/// `crate::expm::expm`. `None` when A is not finite (or the Padé fallback fails).
pub fn expm_small<const D: usize>(a: &SMatrix<f64, D, D>) -> Option<SMatrix<f64, D, D>> {
    // Over the slice: nalgebra's matrix iterator (strides, column jumps) cost a quarter of
    // the Magnus Φ's own time in a profile of the EKF.
    if !a.as_slice().iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = norm1(a);
    let f = &INV_FACT;
    let a2 = a * a;
    if n <= THETA_4 {
        // I + A + A² (I/2 + A/6 + A²/24).
        let mut t = a + a2 * quadratic(a, &a2, [f[2], f[3], f[4]]);
        for i in 0..D {
            t[(i, i)] += 1.0;
        }
        return Some(t);
    }
    if n > THETA_8 {
        return crate::expm::expm(a);
    }
    // B₀ + A³ (B₁ + A³ B₂) with Bⱼ the quadratics in A of the coefficients 3j … 3j + 2
    // (B₂ = I/720 for degree 6).
    let a3 = a2 * a;
    let inner = if n <= THETA_6 {
        quadratic(a, &a2, [f[3], f[4], f[5]]) + a3 * f[6]
    } else {
        quadratic(a, &a2, [f[3], f[4], f[5]]) + a3 * quadratic(a, &a2, [f[6], f[7], f[8]])
    };
    Some(quadratic(a, &a2, [f[0], f[1], f[2]]) + a3 * inner)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;

    /// e^A evaluated independently: its Taylor series to 30 terms term by term (no scaling:
    /// squaring a near-identity matrix doubles its rounding error each time; at the norms
    /// ≤ 0.1 used here the omitted terms are below 1e-60 and the sum is accurate to ~u).
    fn reference(a: &Matrix6<f64>) -> Matrix6<f64> {
        let mut term = Matrix6::identity();
        let mut e = term;
        for k in 1..30 {
            term = term * a / k as f64;
            e += term;
        }
        e
    }

    /// A CR3BP-like Ω: a Jacobian [[0, I], [G, 2Ω]] near the Moon scaled to norm `n`, plus a
    /// non-symmetric perturbation so that no structure helps.
    fn omega(n: f64) -> Matrix6<f64> {
        let m = Matrix6::from_fn(|i, j| {
            let base = if j == i + 3 { 1.0 } else { 0.0 };
            base + 0.37 * ((i * 7 + j * 3) as f64).sin() + if (i, j) == (3, 4) { 2.0 } else { 0.0 }
        });
        m * (n / norm1(&m))
    }

    /// Each branch (degree 4, 6, 8 and the Padé fallback) within 4u of e^A normwise, at norms
    /// on both sides of each θ; the θ's are where the remainder bound crosses u.
    #[test]
    fn matches_the_exponential_on_each_branch() {
        let u = f64::EPSILON / 2.0;
        for n in [
            1e-6, 1e-3, THETA_4, 1.7e-3, 1e-2, THETA_6, 1.8e-2, 5e-2, THETA_8, 7e-2, 0.1,
        ] {
            let a = omega(n);
            let e = expm_small(&a).unwrap();
            let r = reference(&a);
            let err = norm1(&(e - r)) / norm1(&r);
            assert!(err <= 4.0 * u, "‖A‖₁ = {n:e}: error {err:e}");
            let pade = crate::expm::expm(&a).unwrap();
            assert!(norm1(&(e - pade)) / norm1(&r) <= 4.0 * u, "{n:e} vs Padé");
        }
        // The θ's: the bound is u there (to rounding) and above u just beyond.
        for (m, theta) in [(4usize, THETA_4), (6, THETA_6), (8, THETA_8)] {
            let bound = |n: f64| {
                let mf = m as f64;
                n.powi(m as i32 + 1) * INV_FACT[m] / (mf + 1.0) / (1.0 - n / (mf + 2.0))
            };
            assert!(bound(theta) <= u * (1.0 + 1e-12), "θ_{m}");
            assert!(bound(theta * (1.0 + 1e-9)) > u, "θ_{m}");
        }
    }

    #[test]
    fn refuses_non_finite() {
        let mut a = omega(1e-3);
        a[(2, 1)] = f64::NAN;
        assert!(expm_small(&a).is_none());
    }
}
