//! The paper's linear parameter-varying model of the CR3BP with bearing measurements.
//!
//! Eqs. `lft_dynamics`, `sensor` and `lft_system` with the simulation section's B_w, D_w and
//! C_z: x' = A(ρ) x + B_w w + b(ρ), y = C_y(ρ) x + D_w(ρ) w + d(ρ), z = C_z x, with
//! ρ = (r₁, r₂) and w = (d_x, d_y, d_z, n₁, …, n₆). A, C_y and D_w are affine in
//! θ = (s, 1/r₁, 1/r₂, W₁(r₁), W₂(r₂)), s = (1−μ)/r₁³ + μ/r₂³, which is what the synthesis
//! uses; b and d cancel in the estimation error (eq. `estim-error`).

use nalgebra::{Matrix3x6, Matrix6, SMatrix, Vector6};

use crate::error::{ensure, Result};
pub use crate::range_box::RangeBox;
use crate::sensing::noise::NoiseModel;

/// 6×9 input matrices (B_w, D_w).
pub type Matrix6x9 = SMatrix<f64, 6, 9>;

/// The parameter vector θ in which the LPV matrices are affine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Theta {
    /// s = (1−μ)/r₁³ + μ/r₂³.
    pub s: f64,
    /// 1/r₁.
    pub u1: f64,
    /// 1/r₂.
    pub u2: f64,
    /// W₁(r₁).
    pub w1: f64,
    /// W₂(r₂).
    pub w2: f64,
}

impl Theta {
    /// As an array (s, 1/r₁, 1/r₂, W₁, W₂).
    pub fn to_array(&self) -> [f64; 5] {
        [self.s, self.u1, self.u2, self.w1, self.w2]
    }
}

/// The LPV model: the CR3BP mass ratio, the process-noise weight on the acceleration channel
/// and the measurement channels' weights W₁(r₁), W₂(r₂) (a `sensing` noise model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LpvModel {
    /// Mass ratio μ.
    pub mu: f64,
    /// Weight of the process disturbance d on the accelerations (the paper: 1).
    pub process_weight: f64,
    /// The measurement weights.
    pub noise: NoiseModel,
}

impl LpvModel {
    /// A checked model.
    pub fn new(mu: f64, process_weight: f64, noise: NoiseModel) -> Result<Self> {
        // The one check of μ (its domain is documented at `dynamics::MIN_MU`).
        crate::dynamics::Cr3bp::new(mu)?;
        ensure(process_weight.is_finite() && process_weight >= 0.0, || {
            format!("process_weight must be finite and >= 0, got {process_weight}")
        })?;
        Ok(Self {
            mu,
            process_weight,
            noise,
        })
    }

    /// The paper's model: μ = 0.01215, a unit process channel and the range-linear weights of
    /// eq. `sensor-noises` from 50″ to 500″ across Table I.
    pub fn paper() -> Self {
        let arc = crate::sensing::noise::ARCSEC;
        Self {
            mu: crate::dynamics::MU_EARTH_MOON,
            process_weight: 1.0,
            noise: NoiseModel::RangeLinear {
                eta_min: 50.0 * arc,
                eta_max: 500.0 * arc,
                bounds: RangeBox::PAPER,
                clamp: true,
            },
        }
    }

    /// The parameter vector at ranges (r₁, r₂).
    #[inline]
    pub fn theta(&self, r1: f64, r2: f64) -> Theta {
        let mu = self.mu;
        Theta {
            s: (1.0 - mu) / (r1 * r1 * r1) + mu / (r2 * r2 * r2),
            u1: 1.0 / r1,
            u2: 1.0 / r2,
            w1: self.noise.weight(true, r1),
            w2: self.noise.weight(false, r2),
        }
    }

    /// A(θ) of eq. `lft_dynamics`: a₄₁ = a₅₂ = 1 − s, a₆₃ = −s, the Coriolis block A₂₂.
    #[inline]
    pub fn a(&self, th: &Theta) -> Matrix6<f64> {
        let mut a = Matrix6::zeros();
        a[(0, 3)] = 1.0;
        a[(1, 4)] = 1.0;
        a[(2, 5)] = 1.0;
        a[(3, 0)] = 1.0 - th.s;
        a[(4, 1)] = 1.0 - th.s;
        a[(5, 2)] = -th.s;
        a[(3, 4)] = 2.0;
        a[(4, 3)] = -2.0;
        a
    }

    /// b(ρ) of eq. `lft_dynamics`: b₄ = μ(1−μ)(1/r₂³ − 1/r₁³).
    #[inline]
    pub fn b(&self, r1: f64, r2: f64) -> Vector6<f64> {
        let mu = self.mu;
        let mut b = Vector6::zeros();
        b[3] = mu * (1.0 - mu) * (1.0 / (r2 * r2 * r2) - 1.0 / (r1 * r1 * r1));
        b
    }

    /// C_y(θ) of eq. `sensor`: −[I/r₁ 0; I/r₂ 0].
    #[inline]
    pub fn c_y(&self, th: &Theta) -> Matrix6<f64> {
        let mut c = Matrix6::zeros();
        for i in 0..3 {
            c[(i, i)] = -th.u1;
            c[(i + 3, i)] = -th.u2;
        }
        c
    }

    /// C_y(θ) x from C_y's six non-zeros: the dense product's other terms are exact zeros,
    /// so this is `c_y(th) * x` to the bit (up to the sign of a zero) for the observer's
    /// per-sample loop.
    #[inline]
    pub fn c_y_times(&self, th: &Theta, x: &Vector6<f64>) -> Vector6<f64> {
        let (c1, c2) = (-th.u1, -th.u2);
        Vector6::new(
            c1 * x[0],
            c1 * x[1],
            c1 * x[2],
            c2 * x[0],
            c2 * x[1],
            c2 * x[2],
        )
    }

    /// L C_y(θ) from C_y's non-zeros, as [`Self::c_y_times`]: column j < 3 is
    /// L₍:,j₎(−1/r₁) + L₍:,j+3₎(−1/r₂) (the dense sum's order), the velocity columns are zero.
    #[inline]
    pub fn times_c_y(&self, l: &Matrix6<f64>, th: &Theta) -> Matrix6<f64> {
        let (c1, c2) = (-th.u1, -th.u2);
        let mut out = Matrix6::zeros();
        for j in 0..3 {
            for i in 0..6 {
                out[(i, j)] = l[(i, j)] * c1 + l[(i, j + 3)] * c2;
            }
        }
        out
    }

    /// d(ρ) of eq. `sensor`: (−μ/r₁, 0, 0, (1−μ)/r₂, 0, 0).
    #[inline]
    pub fn d(&self, r1: f64, r2: f64) -> Vector6<f64> {
        Vector6::new(-self.mu / r1, 0.0, 0.0, (1.0 - self.mu) / r2, 0.0, 0.0)
    }

    /// B_w: the process disturbance enters the accelerations, scaled by the process weight.
    pub fn b_w(&self) -> Matrix6x9 {
        let mut b = Matrix6x9::zeros();
        for i in 0..3 {
            b[(3 + i, i)] = self.process_weight;
        }
        b
    }

    /// D_w(θ) = [0 blkdiag(W₁ I₃, W₂ I₃)].
    #[inline]
    pub fn d_w(&self, th: &Theta) -> Matrix6x9 {
        let mut d = Matrix6x9::zeros();
        for i in 0..3 {
            d[(i, 3 + i)] = th.w1;
            d[(3 + i, 6 + i)] = th.w2;
        }
        d
    }

    /// C_z = [I₃ 0]: the position is the quantity estimated.
    pub fn c_z(&self) -> Matrix3x6<f64> {
        let mut c = Matrix3x6::zeros();
        for i in 0..3 {
            c[(i, i)] = 1.0;
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Cr3bp;

    fn paper_model() -> LpvModel {
        LpvModel::paper()
    }

    /// The structured products are the dense ones to the bit.
    #[test]
    fn structured_c_y_products_are_the_dense_ones() {
        let m = paper_model();
        let th = m.theta(1.013, 0.137);
        let l =
            Matrix6::from_fn(|i, j| ((i * 7 + j * 5) % 11) as f64 * 0.37 - 1.9 + i as f64 * 1e3);
        let x = Vector6::new(1.02, -0.03, -0.18, 0.01, -0.12, 0.004);
        assert_eq!(m.times_c_y(&l, &th), l * m.c_y(&th));
        assert_eq!(m.c_y_times(&th, &x), m.c_y(&th) * x);
    }

    /// A(ρ)x + b(ρ) is the CR3BP vector field and C_y(ρ)x + d(ρ) the LOS vectors when ρ is the
    /// true range.
    #[test]
    fn lpv_matches_cr3bp_and_los() {
        let m = paper_model();
        let sys = Cr3bp::new(m.mu).unwrap();
        let x = Vector6::new(1.0295, 0.01, -0.1868, 0.002, -0.119, 0.003);
        let (r1, r2) = sys.ranges(&x);
        let th = m.theta(r1, r2);
        let f = m.a(&th) * x + m.b(r1, r2);
        assert!((f - sys.eom(&x)).amax() < 1e-14);
        let y = m.c_y(&th) * x + m.d(r1, r2);
        let e1 = -(x.fixed_rows::<3>(0) - sys.primary(crate::dynamics::Body::Earth)) / r1;
        let e2 = -(x.fixed_rows::<3>(0) - sys.primary(crate::dynamics::Body::Moon)) / r2;
        for i in 0..3 {
            assert!((y[i] - e1[i]).abs() < 1e-15);
            assert!((y[3 + i] - e2[i]).abs() < 1e-15);
        }
    }

    #[test]
    fn box_is_checked() {
        assert!(RangeBox::new(1.0, 0.9, 0.1, 0.2).is_err());
        assert!(RangeBox::new(0.9, 1.0, -0.1, 0.2).is_err());
        assert!(RangeBox::new(0.9, 1.0, 0.0, 0.2).is_err());
        assert!(RangeBox::PAPER.contains(1.0, 0.1));
    }
}
