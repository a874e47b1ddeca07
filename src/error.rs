//! Errors returned by the core. The core never panics on user data: every check of an input
//! returns one of these, and the binding layer maps each variant to a Python exception.

use thiserror::Error;

/// Everything that can go wrong in the core, on bad input or in a numerical method.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// An argument is outside its domain (a shape, a sign, a finite value, a range).
    #[error("{0}")]
    InvalidInput(String),
    /// The state sits at (or numerically on) the centre of a primary, where gravity is singular.
    #[error("state is at the centre of the {body} (distance {distance:e}); the CR3BP vector field is singular there")]
    Singularity {
        /// "Earth" or "Moon".
        body: &'static str,
        /// Distance from the primary's centre.
        distance: f64,
    },
    /// The adaptive integrator could not keep the local error within tolerance.
    #[error("integration failed at t = {t}: {reason}")]
    IntegrationFailed {
        /// Time reached when the integrator gave up.
        t: f64,
        /// What went wrong (step size underflow, non-finite state, too many steps).
        reason: String,
    },
    /// A conic solve ended without a solution.
    #[error("solver finished with status {0}")]
    Solver(String),
    /// An observer synthesis is infeasible or its solve failed.
    #[error("synthesis failed: {0}")]
    Synthesis(String),
    /// An iterative method (differential correction, continuation, a 1-D search) stopped
    /// without meeting its tolerance.
    #[error("no convergence after {iterations} iterations (last residual {residual:e}): {reason}")]
    Convergence {
        /// Newton (or search) updates applied before giving up.
        iterations: usize,
        /// The residual at the last evaluation (infinite if nothing could be evaluated).
        residual: f64,
        /// Why it stopped: the iteration limit, an integration failure, a missing crossing.
        reason: String,
    },
    /// The H∞ filter's existence condition P⁻⁻¹ + Hᵀ R⁻¹ H − γ⁻² S > 0 failed.
    #[error("the H-infinity filter's existence condition fails at step {step} (t = {t}) for gamma = {gamma:e}; use a larger gamma or on_infeasible='ekf'")]
    HinfInfeasible {
        /// Index of the sample where it failed.
        step: usize,
        /// Its time.
        t: f64,
        /// The γ of the run.
        gamma: f64,
    },
    /// The call was cancelled (Ctrl-C) through [`crate::cancel`]; nothing was returned.
    #[error("interrupted")]
    Interrupted,
}

/// Shorthand for results of the core.
pub type Result<T> = std::result::Result<T, CoreError>;

/// Returns an [`CoreError::InvalidInput`] error unless `cond` holds.
pub(crate) fn ensure(cond: bool, msg: impl FnOnce() -> String) -> Result<()> {
    if cond {
        Ok(())
    } else {
        Err(CoreError::InvalidInput(msg()))
    }
}
