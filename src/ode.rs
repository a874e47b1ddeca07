//! The vector-field trait: what every model implements (`dynamics`, `truth`, the PCRLB's
//! variational systems) and every integrator takes (`integration`). It sits below both, so
//! the models do not depend on the integrators.

use nalgebra::SVector;

/// A first-order ODE y' = f(t, y) of fixed dimension N.
pub trait OdeSystem<const N: usize>: Sync {
    /// The derivative f(t, y).
    fn rhs(&self, t: f64, y: &SVector<f64, N>) -> SVector<f64, N>;
}
