//! Measurement updates that are robust to outliers, in the linearized (Kalman) form shared by
//! the EKF and the UKF: each rule turns the innovation ν = z − ẑ, its predicted covariance
//! P_zz (H P Hᵀ, or the sigma points' spread) and the nominal R into an *effective* R, with
//! which the filter then makes its ordinary update. A rule whose threshold is infinite returns
//! R itself, so it is exactly the linear update.
//!
//! - [`UpdateRule::Huber`]: M-estimation with Huber's ψ (Huber 1964; the Huber–Kalman filter
//!   of Karlgaard & Schaub 2007, reweighting the measurement rows). Iteratively reweighted
//!   least squares: the residual at the current posterior is r = R_j S_j⁻¹ ν (S_j = P_zz + R_j,
//!   since z − h(x̂⁺) = ν − P_zz S_j⁻¹ ν to first order), whitened e = L⁻¹ r (R = L Lᵀ); the
//!   weights w_i = min(1, k/|e_i|) give R_{j+1} = L W⁻¹ Lᵀ; until the weights move by less
//!   than 1e-10 (at most [`MAX_ITERATIONS`]).
//! - [`UpdateRule::StudentT`]: the variational-Bayes Student-t update of Piché, Särkkä &
//!   Hartikainen 2012 ("Recursive outlier-robust filtering and smoothing for nonlinear systems
//!   using the multivariate Student-t distribution"), with one scale λ_b per body (the bearings
//!   of one line of sight share their scale, as in the stress suite's truth): noise
//!   N(0, Σ_b/λ_b), λ_b ~ Gamma(ν/2, ν/2), Σ_b = R_b (ν − 2)/ν so that the noise variance is
//!   R_b; iterate λ_b = (ν + m_b)/(ν + tr(Σ_b⁻¹ (r_b r_bᵀ + (P_zz − P_zz S⁻¹ P_zz)_bb))) and
//!   R_eff,b = Σ_b/λ_b to the same tolerance.
//! - Gating ([`gate_passes`]): a body whose marginal NIS ν_bᵀ (P_zz + R)_bb⁻¹ ν_b exceeds a
//!   χ²₃ threshold is left out of the update (Bar-Shalom, Li & Kirubarajan 2001, §5.7).

use nalgebra::{Matrix3, SMatrix, SVector};

use crate::cholesky::Cholesky;
use crate::error::{ensure, CoreError, Result};

/// Most reweighting iterations of a Huber or Student-t update.
pub const MAX_ITERATIONS: usize = 25;
/// Largest change of a weight (or scale) at which the iteration stops.
pub const WEIGHT_TOLERANCE: f64 = 1e-10;

/// How a measurement update weighs the innovation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum UpdateRule {
    /// The Kalman update.
    #[default]
    Linear,
    /// Huber's M-estimation with the threshold k (in standard deviations; 1.345 gives 95 %
    /// efficiency for Gaussian noise).
    Huber {
        /// k > 0; infinite is the linear update.
        threshold: f64,
    },
    /// The variational-Bayes Student-t update with ν degrees of freedom.
    StudentT {
        /// ν > 2; infinite is the linear update.
        dof: f64,
    },
}

/// A rule's kind by name ([`UpdateRule`] without its parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateKind {
    /// [`UpdateRule::Linear`].
    Linear,
    /// [`UpdateRule::Huber`].
    Huber,
    /// [`UpdateRule::StudentT`].
    StudentT,
}

impl crate::options::Choice for UpdateKind {
    const CHOICES: &'static [(&'static str, Self)] = &[
        ("linear", UpdateKind::Linear),
        ("huber", UpdateKind::Huber),
        ("student_t", UpdateKind::StudentT),
    ];
}

impl UpdateRule {
    /// The rule of `kind` with its parameter (ignored for the linear update), checked.
    pub fn new(kind: UpdateKind, parameter: f64) -> Result<Self> {
        match kind {
            UpdateKind::Linear => Ok(UpdateRule::Linear),
            UpdateKind::Huber => {
                ensure(parameter > 0.0 && !parameter.is_nan(), || {
                    format!("update_parameter (Huber threshold) must be > 0, got {parameter}")
                })?;
                Ok(UpdateRule::Huber {
                    threshold: parameter,
                })
            }
            UpdateKind::StudentT => {
                ensure(parameter > 2.0 && !parameter.is_nan(), || {
                    format!(
                        "update_parameter (Student-t degrees of freedom) must be > 2, got \
                         {parameter}"
                    )
                })?;
                Ok(UpdateRule::StudentT { dof: parameter })
            }
        }
    }
}

fn chol<const M: usize>(m: &SMatrix<f64, M, M>) -> Result<Cholesky<M>> {
    Cholesky::new(m).ok_or_else(|| {
        CoreError::InvalidInput("the innovation covariance S is not positive definite".into())
    })
}

/// The effective R of `rule` for innovation `nu` with predicted covariance `pzz` and nominal
/// `r` (module notes). `blocks` are the offsets of the bodies' three channels within the M
/// channels (one or two bodies).
pub fn effective_r<const M: usize>(
    rule: UpdateRule,
    nu: &SVector<f64, M>,
    pzz: &SMatrix<f64, M, M>,
    r: &SMatrix<f64, M, M>,
    blocks: &[usize],
) -> Result<SMatrix<f64, M, M>> {
    match rule {
        UpdateRule::Linear => Ok(*r),
        UpdateRule::Huber { threshold } if threshold.is_infinite() => Ok(*r),
        UpdateRule::StudentT { dof } if dof.is_infinite() => Ok(*r),
        UpdateRule::Huber { threshold } => {
            let l = *chol(r)?.l();
            let mut w = SVector::<f64, M>::repeat(1.0);
            let mut rj = *r;
            for _ in 0..MAX_ITERATIONS {
                let resid = rj * chol(&(pzz + rj))?.solve(nu);
                let e = l
                    .solve_lower_triangular(&resid)
                    .ok_or_else(|| CoreError::InvalidInput("R is singular".into()))?;
                let wn = e.map(|v| {
                    if v.abs() <= threshold {
                        1.0
                    } else {
                        threshold / v.abs()
                    }
                });
                let change = (wn - w).amax();
                w = wn;
                if w.iter().all(|&v| v == 1.0) {
                    return Ok(*r);
                }
                let winv = SMatrix::<f64, M, M>::from_diagonal(&w.map(|v| 1.0 / v));
                rj = l * winv * l.transpose();
                rj = (rj + rj.transpose()) * 0.5;
                if change < WEIGHT_TOLERANCE {
                    break;
                }
            }
            Ok(rj)
        }
        UpdateRule::StudentT { dof } => {
            let sigma = r * ((dof - 2.0) / dof);
            let mut lam = [1.0; 2];
            let mut rj = *r;
            for _ in 0..MAX_ITERATIONS {
                let s = chol(&(pzz + rj))?;
                let resid = rj * s.solve(nu);
                let post = pzz - pzz * s.solve_columns(pzz);
                let mut change = 0.0f64;
                for (b, &o) in blocks.iter().enumerate() {
                    // tr(Σ_b⁻¹ (r rᵀ + P⁺)_bb) by a Cholesky solve of the 3 × 3 block.
                    let sb = Matrix3::from_fn(|i, j| sigma[(o + i, o + j)]);
                    let mb =
                        Matrix3::from_fn(|i, j| resid[o + i] * resid[o + j] + post[(o + i, o + j)]);
                    let q = chol(&sb)?.solve_columns(&mb).trace();
                    let new = (dof + 3.0) / (dof + q);
                    change = change.max((new - lam[b]).abs());
                    lam[b] = new;
                }
                // Body b's noise scaled by 1/√λ_b: R_eff = D Σ D.
                let mut d = SVector::<f64, M>::repeat(1.0);
                for (b, &o) in blocks.iter().enumerate() {
                    for i in o..o + 3 {
                        d[i] = 1.0 / lam[b].sqrt();
                    }
                }
                rj = SMatrix::<f64, M, M>::from_fn(|i, j| sigma[(i, j)] * d[i] * d[j]);
                if change < WEIGHT_TOLERANCE {
                    break;
                }
            }
            Ok(rj)
        }
    }
}

/// Whether a body's innovation `nu` (3 channels) with covariance `s` passes a χ² gate of
/// `threshold`; an infinite threshold always passes.
pub fn gate_passes(nu: &SVector<f64, 3>, s: &SMatrix<f64, 3, 3>, threshold: f64) -> Result<bool> {
    if threshold.is_infinite() {
        return Ok(true);
    }
    let d2 = nu.dot(&chol(s)?.solve(nu));
    Ok(d2 <= threshold)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// Huber's update of a scalar location problem against the closed form: with a prior
    /// N(0, p) and one measurement z of variance r, IRLS converges to the minimizer of
    /// x²/(2p) + ρ_k((z − x)/√r); for a large residual that is x = p k/√r (the ψ saturates),
    /// where R_eff = r |e|/k with e = (z − x)/√r.
    #[test]
    fn huber_matches_the_scalar_closed_form_and_infinite_thresholds_are_linear() {
        let (p, r, k, z) = (1.0, 1.0, 1.345, 10.0);
        let pzz = SMatrix::<f64, 1, 1>::new(p);
        let rr = SMatrix::<f64, 1, 1>::new(r);
        let nu = SVector::<f64, 1>::new(z);
        let reff =
            effective_r(UpdateRule::Huber { threshold: k }, &nu, &pzz, &rr, &[]).unwrap()[(0, 0)];
        let x = p / (p + reff) * z;
        let x_ref = p * k / r.sqrt();
        assert!((x - x_ref).abs() < 1e-9, "{x} vs {x_ref}");
        // A small residual keeps R.
        let small = SVector::<f64, 1>::new(0.5);
        let same = effective_r(UpdateRule::Huber { threshold: k }, &small, &pzz, &rr, &[]);
        assert_eq!(same.unwrap(), rr);
        for rule in [
            UpdateRule::Huber {
                threshold: f64::INFINITY,
            },
            UpdateRule::StudentT { dof: f64::INFINITY },
        ] {
            assert_eq!(
                effective_r(rule, &nu, &pzz, &rr, &[]).unwrap(),
                rr,
                "{rule:?}"
            );
        }
        assert!(UpdateRule::new(UpdateKind::Huber, 0.0).is_err());
        assert!(UpdateRule::new(UpdateKind::StudentT, 2.0).is_err());
    }

    /// The Student-t scale of one 3-channel body at its fixed point:
    /// λ = (ν + 3)/(ν + tr(Σ⁻¹(r rᵀ + P⁺))) with the returned R_eff = Σ/λ (checked by
    /// recomputing the right-hand side from the result), and an outlier gets λ ≪ 1.
    #[test]
    fn student_t_scale_is_its_own_fixed_point() {
        let pzz = Matrix3::from_diagonal(&Vector3::new(0.3, 0.2, 0.1));
        let r = Matrix3::identity() * 0.5;
        let nu = Vector3::new(8.0, -3.0, 1.0);
        let dof = 3.0;
        let reff = effective_r(UpdateRule::StudentT { dof }, &nu, &pzz, &r, &[0]).unwrap();
        let sigma = r * ((dof - 2.0) / dof);
        let lam = sigma[(0, 0)] / reff[(0, 0)];
        let s = pzz + reff;
        let si = s.try_inverse().unwrap();
        let resid = reff * si * nu;
        let post = pzz - pzz * si * pzz;
        let q = (sigma.try_inverse().unwrap() * (resid * resid.transpose() + post)).trace();
        assert!((lam - (dof + 3.0) / (dof + q)).abs() < 1e-9);
        assert!(lam < 0.2, "{lam}");
        assert!((reff - sigma / lam).amax() < 1e-15);
        // Gating: d² = νᵀ S⁻¹ ν against the threshold.
        let d2 = nu.dot(&(si * nu));
        assert!(gate_passes(&nu, &s, d2 * 1.0001).unwrap());
        assert!(!gate_passes(&nu, &s, d2 * 0.9999).unwrap());
        assert!(gate_passes(&nu, &s, f64::INFINITY).unwrap());
    }
}
