//! The ephemeris model's equations of motion: the spacecraft attracted by point-mass Earth,
//! Moon and Sun at their ephemeris positions, in the inertial frame with ICRF axes centred on
//! the Earth–Moon barycentre B (DU, TU from the model's epoch):
//!
//! ```text
//! r̈ = −Σ_k GM_k (r − r_k)/|r − r_k|³ − a_B,
//! a_B = −GM_S [GM_E (r_E − r_S)/|r_E − r_S|³ + GM_M (r_M − r_S)/|r_M − r_S|³] / (GM_E + GM_M),
//! ```
//!
//! k ∈ {Earth, Moon, Sun}; a_B is the barycentre's acceleration by the Sun (the Earth's and
//! the Moon's pull on each other cancel in it), the indirect term of a frame centred on B
//! (Gómez, Masdemont & Mondelo 2002, "Libration point orbits: a survey from the dynamical
//! point of view", §2; Davis et al. 2017 use the same model for the NRHO). The variational
//! equations are Φ' = [[0, I], [G, 0]] Φ with the gravity gradient
//! G = Σ_k GM_k (3 d_k d_kᵀ/|d_k|⁵ − I/|d_k|³), d_k = r − r_k (a_B does not depend on r).

use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector6};

use super::{seconds_per_tu, BodyPositions, EphemerisSource, Gm};
use crate::dynamics::STM_DIM;
use crate::error::Result;
use crate::ode::OdeSystem;

/// The ephemeris model: a source of body positions, the masses, and the epoch of t = 0.
#[derive(Debug, Clone, Copy)]
pub struct EphemerisModel<'a> {
    /// Where the bodies are.
    pub source: &'a dyn EphemerisSource,
    /// Gravitational parameters (DU³/TU²).
    pub gm: Gm,
    /// Epoch of t = 0 (TDB seconds past J2000).
    pub epoch: f64,
}

impl<'a> EphemerisModel<'a> {
    /// The model with DE421's masses; checks nothing about the span (see
    /// [`EphemerisModel::check_span`]).
    pub fn new(source: &'a dyn EphemerisSource, gm: Gm, epoch: f64) -> Result<Self> {
        gm.validate()?;
        source.check_span(epoch, epoch)?;
        Ok(Self { source, gm, epoch })
    }

    /// The TDB epoch of model time t (TU).
    #[inline]
    pub fn et(&self, t: f64) -> f64 {
        self.epoch + t * seconds_per_tu()
    }

    /// Checks that model times [t0, t1] (TU) lie inside the ephemeris.
    pub fn check_span(&self, t0: f64, t1: f64) -> Result<()> {
        self.source.check_span(self.et(t0), self.et(t1))
    }

    /// Body positions at model time t; NaN everywhere if the source fails there (the
    /// integrators then stop with a non-finite state; spans are checked beforehand).
    #[inline]
    pub fn bodies(&self, t: f64) -> BodyPositions {
        self.source.positions(self.et(t)).unwrap_or(BodyPositions {
            earth: Vector3::repeat(f64::NAN),
            moon: Vector3::repeat(f64::NAN),
            sun: Vector3::repeat(f64::NAN),
        })
    }

    /// The barycentre's acceleration a_B (module notes).
    #[inline]
    pub fn barycentre_acceleration(&self, b: &BodyPositions) -> Vector3<f64> {
        if self.gm.sun == 0.0 {
            return Vector3::zeros();
        }
        let pull = |p: &Vector3<f64>| {
            let d = p - b.sun;
            d * (-self.gm.sun / (d.norm_squared() * d.norm()))
        };
        (pull(&b.earth) * self.gm.earth + pull(&b.moon) * self.gm.moon)
            / (self.gm.earth + self.gm.moon)
    }

    /// The spacecraft's acceleration at position r with the bodies at `b`.
    #[inline]
    pub fn acceleration(&self, r: &Vector3<f64>, b: &BodyPositions) -> Vector3<f64> {
        let term = |p: &Vector3<f64>, gm: f64| {
            let d = r - p;
            d * (-gm / (d.norm_squared() * d.norm()))
        };
        let mut a = term(&b.earth, self.gm.earth) + term(&b.moon, self.gm.moon);
        if self.gm.sun != 0.0 {
            a += term(&b.sun, self.gm.sun) - self.barycentre_acceleration(b);
        }
        a
    }

    /// The gravity gradient ∂r̈/∂r (module notes).
    pub fn gravity_gradient(&self, r: &Vector3<f64>, b: &BodyPositions) -> Matrix3<f64> {
        let mut g = Matrix3::zeros();
        let mut add = |p: &Vector3<f64>, gm: f64| {
            if gm == 0.0 {
                return;
            }
            let d = r - p;
            let d2 = d.norm_squared();
            let d3 = d2 * d2.sqrt();
            g += d * d.transpose() * (3.0 * gm / (d3 * d2)) - Matrix3::identity() * (gm / d3);
        };
        add(&b.earth, self.gm.earth);
        add(&b.moon, self.gm.moon);
        add(&b.sun, self.gm.sun);
        g
    }

    /// The state derivative at model time t.
    #[inline]
    pub fn eom(&self, t: f64, y: &Vector6<f64>) -> Vector6<f64> {
        let b = self.bodies(t);
        let a = self.acceleration(&Vector3::new(y[0], y[1], y[2]), &b);
        Vector6::new(y[3], y[4], y[5], a[0], a[1], a[2])
    }

    /// The Jacobian ∂f/∂x = [[0, I], [G, 0]] at model time t.
    pub fn jacobian(&self, t: f64, y: &Vector6<f64>) -> Matrix6<f64> {
        let b = self.bodies(t);
        let g = self.gravity_gradient(&Vector3::new(y[0], y[1], y[2]), &b);
        let mut j = Matrix6::zeros();
        for i in 0..3 {
            j[(i, i + 3)] = 1.0;
            for k in 0..3 {
                j[(i + 3, k)] = g[(i, k)];
            }
        }
        j
    }
}

impl OdeSystem<6> for EphemerisModel<'_> {
    #[inline]
    fn rhs(&self, t: f64, y: &Vector6<f64>) -> Vector6<f64> {
        self.eom(t, y)
    }
}

/// The ephemeris model with its variational equations: the state (6) followed by Φ (36,
/// column-major), Φ' = J Φ, one ephemeris look-up per evaluation.
#[derive(Debug, Clone, Copy)]
pub struct EphemerisVariational<'a>(pub EphemerisModel<'a>);

impl OdeSystem<STM_DIM> for EphemerisVariational<'_> {
    #[inline]
    fn rhs(&self, t: f64, y: &SVector<f64, STM_DIM>) -> SVector<f64, STM_DIM> {
        let m = &self.0;
        let b = m.bodies(t);
        let r = Vector3::new(y[0], y[1], y[2]);
        let a = m.acceleration(&r, &b);
        let g = m.gravity_gradient(&r, &b);
        let phi = SMatrix::<f64, 6, 6>::from_column_slice(&y.as_slice()[6..]);
        // Φ' = [[0, I], [G, 0]] Φ: the top rows are Φ's bottom rows, the bottom G times the top.
        let top = phi.fixed_rows::<3>(0);
        let bottom = phi.fixed_rows::<3>(3);
        let gtop = g * top;
        let mut out = SVector::<f64, STM_DIM>::zeros();
        out[0] = y[3];
        out[1] = y[4];
        out[2] = y[5];
        out[3] = a[0];
        out[4] = a[1];
        out[5] = a[2];
        let mut dphi = SMatrix::<f64, 6, 6>::zeros();
        dphi.fixed_rows_mut::<3>(0).copy_from(&bottom);
        dphi.fixed_rows_mut::<3>(3).copy_from(&gtop);
        out.as_mut_slice()[6..].copy_from_slice(dphi.as_slice());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ephemeris::CircularMoon;

    #[test]
    fn gradient_and_jacobian_match_finite_differences() {
        let src = CircularMoon {
            mu: 0.01215,
            et_ref: 0.0,
        };
        // A Sun of real mass at 389 DU exercises its terms (the circular source puts it at the
        // origin, so shift it through a custom source below).
        #[derive(Debug)]
        struct WithSun(CircularMoon);
        impl EphemerisSource for WithSun {
            fn states(&self, et: f64) -> Result<crate::ephemeris::BodyStates> {
                let mut s = self.0.states(et)?;
                s.sun = Vector6::new(300.0, -240.0, 20.0, 0.0, 0.0, 0.0);
                Ok(s)
            }
            fn coverage(&self) -> (f64, f64) {
                self.0.coverage()
            }
        }
        let src = WithSun(src);
        let m = EphemerisModel::new(&src, Gm::de421(), 0.0).unwrap();
        let y = Vector6::new(1.02, 0.1, -0.18, 0.01, -0.11, 0.02);
        let t = 0.3;
        let j = m.jacobian(t, &y);
        let h = 1e-6;
        for c in 0..6 {
            let mut yp = y;
            let mut ym = y;
            yp[c] += h;
            ym[c] -= h;
            let fd = (m.eom(t, &yp) - m.eom(t, &ym)) / (2.0 * h);
            // Central differences: truncation ~ h² · (third derivative ≲ 3·GM_M/r2⁴ ≈ 1e3 here)
            // ≈ 1e-9; roundoff ~ 1e-16 · |f| / h ≈ 1e-10.
            for r in 0..6 {
                assert!(
                    (fd[r] - j[(r, c)]).abs() < 1e-7,
                    "{r},{c}: {} vs {}",
                    fd[r],
                    j[(r, c)]
                );
            }
        }
    }
}
