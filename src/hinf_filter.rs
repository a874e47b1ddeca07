//! The time-varying (extended) H∞ filter in its game-theoretic form (Simon 2006, *Optimal
//! State Estimation*, §11.3, eq. 11.89; Hassibi, Sayed & Kailath 1996 for the Krein-space
//! view): a Kalman filter whose information update subtracts γ⁻² S,
//!
//!   P⁺ = (P⁻⁻¹ + Hᵀ R⁻¹ H − γ⁻² S)⁻¹,   x⁺ = x⁻ + P⁺ Hᵀ R⁻¹ ν,   P⁻_{k+1} = F P⁺ Fᵀ + Q,
//!
//! which bounds the ratio of the S-weighted estimation error energy to the disturbance energy
//! by γ² — provided P⁻⁻¹ + Hᵀ R⁻¹ H − γ⁻² S > 0 at every step (the existence condition).
//!
//! It is computed from the Kalman update (P_kf, Δx_kf = K ν; any form, here the filters' own
//! Joseph or sigma-point update) by P_kf⁻¹ = P⁻⁻¹ + Hᵀ R⁻¹ H and K = P_kf Hᵀ R⁻¹:
//! with M = I − γ⁻² P_kf S, P⁺ = M⁻¹ P_kf and x⁺ − x⁻ = M⁻¹ Δx_kf. The condition holds exactly
//! when P⁺ is positive definite (it is the inverse of the matrix that must be), which is
//! checked by a Cholesky factorization. γ = ∞ is the Kalman filter itself.

use nalgebra::{Cholesky, Matrix6, SMatrix, SVector, Vector6};

use crate::error::{ensure, CoreError, Result};

/// What a run does at a step where the existence condition fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnInfeasible {
    /// Stop with [`CoreError::HinfInfeasible`] naming the step.
    #[default]
    Error,
    /// Keep that step's Kalman update (and record the step).
    Ekf,
}

impl crate::options::Choice for OnInfeasible {
    const CHOICES: &'static [(&'static str, Self)] =
        &[("error", OnInfeasible::Error), ("ekf", OnInfeasible::Ekf)];
}

/// The H∞ settings of a filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HinfSettings {
    /// The bound γ > 0 (infinite: the Kalman filter).
    pub gamma: f64,
    /// The weighting S of the estimation error (symmetric, positive semidefinite) on the
    /// position–velocity state; compensation states are not weighted.
    pub weight: Matrix6<f64>,
    /// What to do where the condition fails.
    pub on_infeasible: OnInfeasible,
}

impl HinfSettings {
    /// Checked settings.
    pub fn new(gamma: f64, weight: Matrix6<f64>, on_infeasible: OnInfeasible) -> Result<Self> {
        ensure(gamma > 0.0 && !gamma.is_nan(), || {
            format!("gamma must be > 0, got {gamma}")
        })?;
        ensure(weight.iter().all(|v| v.is_finite()), || {
            "hinf_weight must be finite".to_string()
        })?;
        ensure(
            (weight - weight.transpose()).amax() <= 1e-12 * weight.amax(),
            || "hinf_weight must be symmetric".to_string(),
        )?;
        let e = nalgebra::SymmetricEigen::new(weight).eigenvalues;
        ensure(e.min() >= -1e-12 * weight.amax(), || {
            format!(
                "hinf_weight must be positive semidefinite, its smallest eigenvalue is {}",
                e.min()
            )
        })?;
        Ok(Self {
            gamma,
            weight,
            on_infeasible,
        })
    }

    /// S = diag(1, 1, 1, 0, 0, 0): the position error, in DU.
    pub fn position_weight() -> Matrix6<f64> {
        Matrix6::from_diagonal(&Vector6::new(1.0, 1.0, 1.0, 0.0, 0.0, 0.0))
    }
}

/// The H∞ correction of a Kalman update (module notes): (Δx, P⁺), or `None` where the
/// existence condition fails. `weight` is S on the first six of the N states.
pub fn correct<const N: usize>(
    p_kf: &SMatrix<f64, N, N>,
    dx_kf: &SVector<f64, N>,
    weight: &Matrix6<f64>,
    gamma: f64,
) -> Option<(SVector<f64, N>, SMatrix<f64, N, N>)> {
    if gamma.is_infinite() {
        return Some((*dx_kf, *p_kf));
    }
    let theta = 1.0 / (gamma * gamma);
    let s = SMatrix::<f64, N, N>::from_fn(|i, j| if i < 6 && j < 6 { weight[(i, j)] } else { 0.0 });
    let m = SMatrix::<f64, N, N>::identity() - p_kf * s * theta;
    let mi = m.try_inverse()?;
    let p = mi * p_kf;
    let p = (p + p.transpose()) * 0.5;
    Cholesky::new(p)?;
    let dx = mi * dx_kf;
    Some((dx, p))
}

/// The a posteriori states and covariances of a run.
pub type Posteriors = (Vec<Vector6<f64>>, Vec<Matrix6<f64>>);

/// A linear time-invariant H∞ filter over measurements `ys` (6 channels): x_{k+1} = F x_k + w,
/// y_k = H x_k + v, with the correction at every sample and the prediction between them (the
/// same recursion as the extended filter, for checking it on a linear-Gaussian toy). Returns
/// the a posteriori states and covariances, or [`CoreError::HinfInfeasible`] at the first
/// step where the condition fails.
#[allow(clippy::too_many_arguments)]
pub fn linear_run(
    f: &Matrix6<f64>,
    h: &Matrix6<f64>,
    q: &Matrix6<f64>,
    r: &Matrix6<f64>,
    settings: &HinfSettings,
    x0: &Vector6<f64>,
    p0: &Matrix6<f64>,
    ys: &[Vector6<f64>],
) -> Result<Posteriors> {
    let (mut x, mut p) = (*x0, *p0);
    let mut xs = Vec::with_capacity(ys.len());
    let mut ps = Vec::with_capacity(ys.len());
    for (k, y) in ys.iter().enumerate() {
        crate::cancel::check()?;
        if k > 0 {
            x = f * x;
            p = f * p * f.transpose() + q;
            p = (p + p.transpose()) * 0.5;
        }
        let s = h * p * h.transpose() + r;
        let si = s.try_inverse().ok_or_else(|| {
            CoreError::InvalidInput("the innovation covariance S is singular; check R".into())
        })?;
        let kg = p * h.transpose() * si;
        let ikh = Matrix6::identity() - kg * h;
        let p_kf = ikh * p * ikh.transpose() + kg * r * kg.transpose();
        let dx = kg * (y - h * x);
        match correct(&p_kf, &dx, &settings.weight, settings.gamma) {
            Some((d, pp)) => {
                x += d;
                p = pp;
            }
            None if settings.on_infeasible == OnInfeasible::Ekf => {
                x += dx;
                p = (p_kf + p_kf.transpose()) * 0.5;
            }
            None => {
                return Err(CoreError::HinfInfeasible {
                    step: k,
                    t: k as f64,
                    gamma: settings.gamma,
                })
            }
        }
        xs.push(x);
        ps.push(p);
    }
    Ok((xs, ps))
}

/// The smallest γ in [lo, hi] for which `feasible(γ)` holds, by bisection on log γ to the
/// relative width `rel_tol`, assuming feasibility is monotone in γ (it is for the exact
/// recursion: a larger γ subtracts less). Errors if `hi` itself is infeasible.
pub fn smallest_feasible_gamma(
    lo: f64,
    hi: f64,
    rel_tol: f64,
    mut feasible: impl FnMut(f64) -> Result<bool>,
) -> Result<f64> {
    ensure(lo > 0.0 && hi > lo && hi.is_finite(), || {
        format!("need 0 < gamma_min < gamma_max < inf, got {lo} and {hi}")
    })?;
    // Below ~1e-16 the bisection would stop at two neighbouring floats and never end.
    ensure(
        (crate::limits::MIN_BISECTION_RTOL..1.0).contains(&rel_tol),
        || {
            format!(
                "rel_tol must be in [{:e}, 1), got {rel_tol:e}",
                crate::limits::MIN_BISECTION_RTOL
            )
        },
    )?;
    ensure(feasible(hi)?, || {
        format!("the H-infinity filter is infeasible already at gamma_max = {hi}")
    })?;
    if feasible(lo)? {
        return Ok(lo);
    }
    let (mut a, mut b) = (lo, hi);
    while b / a > 1.0 + rel_tol {
        crate::cancel::check()?;
        let mid = (a * b).sqrt();
        if feasible(mid)? {
            b = mid;
        } else {
            a = mid;
        }
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// γ = ∞ and a huge γ give the Kalman update; a small γ inflates P; bisection finds the
    /// threshold of a scalar-like problem: P_kf = p I, S = I ⇒ feasible iff γ² > p.
    #[test]
    fn correction_limits_and_bisection() {
        let p = Matrix6::identity() * 4.0;
        let dx = Vector6::repeat(1.0);
        let w = Matrix6::identity();
        assert_eq!(correct(&p, &dx, &w, f64::INFINITY), Some((dx, p)));
        let (d, pp) = correct(&p, &dx, &w, 1e8).unwrap();
        assert!((d - dx).amax() < 1e-14 && (pp - p).amax() < 1e-13);
        // M = (1 − 4/γ²) I.
        let (d, pp) = correct(&p, &dx, &w, 4.0).unwrap();
        assert!((d - dx / 0.75).amax() < 1e-14 && (pp - p / 0.75).amax() < 1e-13);
        assert!(correct(&p, &dx, &w, 1.9).is_none());
        let g = smallest_feasible_gamma(1e-3, 1e3, 1e-9, |g| Ok(correct(&p, &dx, &w, g).is_some()))
            .unwrap();
        assert!((g - 2.0).abs() < 1e-8, "{g}");
        assert!(smallest_feasible_gamma(1e-3, 1.0, 1e-6, |_| Ok(false)).is_err());
        assert!(HinfSettings::new(0.0, w, OnInfeasible::Error).is_err());
        assert!(HinfSettings::new(1.0, -w, OnInfeasible::Error).is_err());
    }
}
