//! The process disturbance as the estimators model it: the truth holds each acceleration
//! component constant over a sample interval (`simulation::ProcessNoise`), which the EKF, the
//! UKF (`filters`) and the PCRLB (`pcrlb`) all see through the same Q.

use nalgebra::{Matrix6, SMatrix};

use crate::error::{ensure, Result};

/// Q = σ² Γ Γᵀ for a disturbance held over `dt` (the Python `process_noise_matrix`).
pub fn process_noise_matrix(a: &Matrix6<f64>, dt: f64, sigma: f64) -> Matrix6<f64> {
    let mut term = SMatrix::<f64, 6, 3>::zeros();
    for i in 0..3 {
        term[(3 + i, i)] = dt;
    }
    let mut g = term;
    for k in 1..4 {
        term = a * term * (dt / (k as f64 + 1.0));
        g += term;
    }
    (g * g.transpose()) * (sigma * sigma)
}

/// Checks a per-component disturbance σ (of Q and of the PCRLB's Q).
pub fn check_process_sigma(sigma: f64) -> Result<()> {
    ensure(sigma.is_finite() && sigma >= 0.0, || {
        format!("process sigma must be non-negative and finite, got {sigma}")
    })
}
