//! The Cholesky factor A = L Lᵀ of a small symmetric positive definite matrix, fixed size and
//! on the stack, for the estimators' hot loops: the innovation covariance S of every update
//! (its gain and NIS), the covariance of the Merwe sigma points, and the NEES eᵀ P⁻¹ e of the
//! study metrics. The Cholesky–Banachiewicz recurrence and forward and back substitution,
//! fully unrolled by the compiler at these sizes; nalgebra's generic factor and solves (and
//! the LU the NEES used) cost several times as much per sample at 3 × 3 to 9 × 9.
//!
//! Only the lower triangle of A is read. The factor is nalgebra's `Cholesky::new` to the bit
//! (the same subtractions in the same order), and a pivot that is not positive (NaN included)
//! refuses it as nalgebra does; the solves round in their own order. They multiply by the
//! reciprocals of L's diagonal, formed once with the factor, instead of dividing by it in
//! every substitution step: a gain K = P Hᵀ S⁻¹ took 6 × 12 divisions, each on the
//! substitution's critical path; the extra rounding of 1/L_ii is one ulp of each step.

use nalgebra::{SMatrix, SVector};

/// L of A = L Lᵀ (module notes).
#[derive(Debug, Clone, Copy)]
pub struct Cholesky<const M: usize> {
    l: SMatrix<f64, M, M>,
    /// 1 / L_ii.
    inv_diag: SVector<f64, M>,
}

impl<const M: usize> Cholesky<M> {
    /// The factor of `a`, or None when a pivot is not positive.
    #[inline]
    pub fn new(a: &SMatrix<f64, M, M>) -> Option<Self> {
        let mut l = SMatrix::<f64, M, M>::zeros();
        for j in 0..M {
            let mut d = a[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if d.is_nan() || d <= 0.0 {
                return None;
            }
            let ljj = d.sqrt();
            l[(j, j)] = ljj;
            for i in j + 1..M {
                let mut s = a[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = s / ljj;
            }
        }
        let inv_diag = SVector::<f64, M>::from_fn(|i, _| 1.0 / l[(i, i)]);
        Some(Self { l, inv_diag })
    }

    /// L (zero above the diagonal).
    #[inline]
    pub fn l(&self) -> &SMatrix<f64, M, M> {
        &self.l
    }

    /// L⁻¹ b (forward substitution).
    #[inline]
    pub fn forward(&self, b: &SVector<f64, M>) -> SVector<f64, M> {
        let l = &self.l;
        let mut y = *b;
        for i in 0..M {
            let mut s = y[i];
            for k in 0..i {
                s -= l[(i, k)] * y[k];
            }
            y[i] = s * self.inv_diag[i];
        }
        y
    }

    /// A⁻¹ b (forward, then back substitution with Lᵀ).
    #[inline]
    pub fn solve(&self, b: &SVector<f64, M>) -> SVector<f64, M> {
        let l = &self.l;
        let mut x = self.forward(b);
        for i in (0..M).rev() {
            let mut s = x[i];
            for k in i + 1..M {
                s -= l[(k, i)] * x[k];
            }
            x[i] = s * self.inv_diag[i];
        }
        x
    }

    /// bᵀ A⁻¹ b = |L⁻¹ b|².
    #[inline]
    pub fn quadratic_form(&self, b: &SVector<f64, M>) -> f64 {
        self.forward(b).norm_squared()
    }

    /// X Aᵀ⁻¹ = X A⁻¹ for the rows of X (A symmetric): each row solved.
    #[inline]
    pub fn solve_rows<const N: usize>(&self, x: &SMatrix<f64, N, M>) -> SMatrix<f64, N, M> {
        let mut out = SMatrix::<f64, N, M>::zeros();
        for r in 0..N {
            let row = self.solve(&x.row(r).transpose());
            for c in 0..M {
                out[(r, c)] = row[c];
            }
        }
        out
    }

    /// A⁻¹ X for the columns of X.
    #[inline]
    pub fn solve_columns<const C: usize>(&self, x: &SMatrix<f64, M, C>) -> SMatrix<f64, M, C> {
        let mut out = SMatrix::<f64, M, C>::zeros();
        for c in 0..C {
            out.set_column(c, &self.solve(&x.column(c).into_owned()));
        }
        out
    }

    /// ln det A = 2 Σ ln L_ii.
    #[inline]
    pub fn log_det(&self) -> f64 {
        2.0 * self.l.diagonal().map(f64::ln).sum()
    }
}

/// bᵀ A⁻¹ b for a symmetric positive definite A by its square-root-free factor A = L D Lᵀ (L
/// unit lower triangular; Golub & Van Loan 2013, Alg. 4.1.2), with the forward substitution
/// L y = b made row by row alongside: bᵀ A⁻¹ b = Σ y_i² / d_i. It is the study's NEES per
/// sample, where [`Cholesky::new`] and its forward substitution take six square roots and 21
/// divisions on the factor's critical path: here six reciprocals 1/d_i. `None` when a pivot
/// d_i is not positive (NaN included), where [`Cholesky::new`] refuses (d_i = L_ii² in exact
/// arithmetic). Only the lower triangle of A is read.
#[inline]
pub fn inverse_quadratic_form<const M: usize>(
    a: &SMatrix<f64, M, M>,
    b: &SVector<f64, M>,
) -> Option<f64> {
    let mut l = SMatrix::<f64, M, M>::zeros();
    let mut inv_d = SVector::<f64, M>::zeros();
    let mut y = SVector::<f64, M>::zeros();
    let mut q = 0.0;
    for i in 0..M {
        // Row i of L by Crout's recurrence on w_j = L_ij d_j, then d_i and y_i.
        let mut w = SVector::<f64, M>::zeros();
        let mut d = a[(i, i)];
        let mut yi = b[i];
        for j in 0..i {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= w[k] * l[(j, k)];
            }
            w[j] = s;
            let lij = s * inv_d[j];
            l[(i, j)] = lij;
            d -= s * lij;
            yi -= lij * y[j];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        inv_d[i] = 1.0 / d;
        y[i] = yi;
        q += yi * yi * inv_d[i];
    }
    Some(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against nalgebra's Cholesky and LU on a matrix graded over 7 orders of magnitude
    /// (condition number ~1e8): the factor equal to nalgebra's, solves with residuals at
    /// rounding (backward stability: 1e-14 ‖A‖ ‖x‖) and within 1e-15 κ of LU's, the
    /// quadratic form and ln det to 1e-12 relative; an indefinite or NaN matrix is refused.
    #[test]
    fn matches_nalgebra_and_refuses_what_it_refuses() {
        let v = |i: usize, j: usize| ((i * 13 + j * 7) as f64 * 0.61).sin();
        let b = SMatrix::<f64, 6, 6>::from_fn(v);
        let d = SMatrix::<f64, 6, 6>::from_diagonal(&SVector::<f64, 6>::from_fn(|i, _| {
            10f64.powi(-(i as i32) * 3 / 2)
        }));
        let a = d * (b * b.transpose() + SMatrix::identity() * 0.1) * d;
        let ours = Cholesky::new(&a).unwrap();
        let theirs = nalgebra::Cholesky::new(a).unwrap();
        // The same recurrence in the same order (nalgebra's column updates are the same
        // subtractions): the same factor to the bit.
        assert_eq!(ours.l(), &theirs.l());
        let rhs = SVector::<f64, 6>::from_fn(|i, _| v(i, 3) + 0.5);
        let x = ours.solve(&rhs);
        let reference = a.lu().solve(&rhs).unwrap();
        let kappa = 1e8;
        assert!((x - reference).amax() <= 1e-15 * kappa * reference.amax());
        assert!((a * x - rhs).amax() <= 1e-14 * a.amax() * x.amax());
        let q = rhs.dot(&reference);
        assert!((ours.quadratic_form(&rhs) - q).abs() <= 1e-12 * q.abs());
        let det = a.determinant();
        assert!((ours.log_det() - det.ln()).abs() <= 1e-12 * det.ln().abs());
        let rows = SMatrix::<f64, 2, 6>::from_fn(|i, j| v(i + 2, j));
        let k = ours.solve_rows(&rows);
        assert!((k * a - rows).amax() <= 1e-14 * a.amax() * k.amax());
        let cols = ours.solve_columns(&rows.transpose());
        assert_eq!(cols, k.transpose());
        let mut indefinite = a;
        indefinite[(4, 4)] = -1e-3;
        assert!(Cholesky::new(&indefinite).is_none());
        assert!(nalgebra::Cholesky::new(indefinite).is_none());
        let mut nan = a;
        nan[(2, 2)] = f64::NAN;
        assert!(Cholesky::new(&nan).is_none());
    }

    /// The square-root-free bᵀ A⁻¹ b against LU's solve (an independent factorization) on the
    /// graded matrix above (κ ~ 1e8) and on EKF-like covariances (position variances 1e-12,
    /// velocity 1e-8, correlations up to 0.99), within the 1e-12 relative of the Cholesky
    /// test above (the forward error of a quadratic form is about κ u); it refuses what
    /// the Cholesky factor refuses.
    #[test]
    fn inverse_quadratic_form_matches_lu_and_refuses_what_cholesky_refuses() {
        let v = |i: usize, j: usize| ((i * 13 + j * 7) as f64 * 0.61).sin();
        let b = SMatrix::<f64, 6, 6>::from_fn(v);
        let grade = |e: [i32; 6]| {
            SMatrix::<f64, 6, 6>::from_diagonal(&SVector::<f64, 6>::from_fn(|i, _| {
                10f64.powi(e[i])
            }))
        };
        let mut n = 0;
        for (scale, ridge) in [
            ([0, -1, -3, -4, -6, -7], 0.1),
            ([-6, -6, -6, -4, -4, -4], 0.01),
            ([-6, -6, -6, -4, -4, -4], 1e-4),
        ] {
            let d = grade(scale);
            let a = d * (b * b.transpose() + SMatrix::identity() * ridge) * d;
            for c in 0..6 {
                let rhs = SVector::<f64, 6>::from_fn(|i, _| v(i, c) * 10f64.powi(scale[i]));
                let reference = rhs.dot(&a.lu().solve(&rhs).unwrap());
                let q = inverse_quadratic_form(&a, &rhs).unwrap();
                assert!(
                    (q - reference).abs() <= 1e-12 * reference,
                    "{q:e} {reference:e}"
                );
                let chol = Cholesky::new(&a).unwrap().quadratic_form(&rhs);
                assert!((q - chol).abs() <= 1e-12 * reference);
                n += 1;
            }
        }
        assert_eq!(n, 18);
        let a = b * b.transpose() + SMatrix::identity() * 0.1;
        let rhs = SVector::<f64, 6>::repeat(1.0);
        let mut indefinite = a;
        indefinite[(4, 4)] = -1e-3;
        assert!(Cholesky::new(&indefinite).is_none());
        assert!(inverse_quadratic_form(&indefinite, &rhs).is_none());
        let mut nan = a;
        nan[(2, 2)] = f64::NAN;
        assert!(inverse_quadratic_form(&nan, &rhs).is_none());
    }
}
