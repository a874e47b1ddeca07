//! The process disturbance as the estimators model it: the truth holds each acceleration
//! component constant over a sample interval (`simulation::ProcessNoise`), which the EKF, the
//! UKF (`filters`) and the PCRLB (`pcrlb`) all see through the same Q.

use nalgebra::{Matrix6, SMatrix};

use crate::error::{ensure, Result};

/// Q = σ² Γ Γᵀ for a disturbance held over `dt` (the Python `process_noise_matrix`).
pub fn process_noise_matrix(a: &Matrix6<f64>, dt: f64, sigma: f64) -> Matrix6<f64> {
    // The Jacobian of a second-order system has the rows [0 I] on top: there A T is T's lower
    // half, exactly (the full product adds only exact zeros to it), so only the lower half is
    // multiplied; the same bits as the full product.
    let second_order =
        (0..3).all(|i| (0..6).all(|j| a[(i, j)] == if j == i + 3 { 1.0 } else { 0.0 }));
    let mut term = SMatrix::<f64, 6, 3>::zeros();
    for i in 0..3 {
        term[(3 + i, i)] = dt;
    }
    let mut g = term;
    for k in 1..4 {
        let c = dt / (k as f64 + 1.0);
        term = if second_order {
            let lower = a.fixed_rows::<3>(3) * term;
            SMatrix::<f64, 6, 3>::from_fn(|i, j| {
                if i < 3 {
                    term[(i + 3, j)]
                } else {
                    lower[(i - 3, j)]
                }
            }) * c
        } else {
            a * term * c
        };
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Cr3bp;
    use nalgebra::Vector6;

    /// Q with the second-order shortcut equals the full products to the bit, on CR3BP
    /// Jacobians from the Earth to the Moon's vicinity; a general A takes the full products.
    #[test]
    fn second_order_shortcut_is_the_full_products_to_the_bit() {
        let full = |a: &Matrix6<f64>, dt: f64, sigma: f64| {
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
        };
        let sys = Cr3bp::new(0.01215).unwrap();
        for x in [
            Vector6::new(1.0295, 0.0, -0.1868, 0.0, -0.119, 0.0),
            Vector6::new(0.9893, 0.0021, 0.0046, 0.01, 1.2, -0.3),
            Vector6::new(-0.31, 0.77, 0.12, 0.0, 0.0, 0.0),
        ] {
            let a = sys.jacobian(&x);
            for dt in [2.665e-5, 9.6e-3] {
                assert_eq!(process_noise_matrix(&a, dt, 0.3), full(&a, dt, 0.3));
                let general = a + Matrix6::identity() * 0.25;
                assert_eq!(
                    process_noise_matrix(&general, dt, 0.3),
                    full(&general, dt, 0.3)
                );
            }
        }
    }
}
