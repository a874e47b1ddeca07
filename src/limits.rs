//! The caps on how much the core stores and computes for one call, in one place: stored
//! output ([`MAX_STORED_OUTPUT_BYTES`]), thread pools ([`MAX_THREADS`]), the work of a Monte
//! Carlo study ([`MAX_STUDY_STEPS`]), the H∞ predictor ([`MAX_OBSERVER_SUBSTEPS`]) and the
//! size of a filter's covariances ([`MAX_COVARIANCE`]).
//!
//! Outputs whose size the caller chooses (every step of an integration, the values of a
//! generator helper) are estimated before they are allocated: above
//! [`MAX_STORED_OUTPUT_BYTES`] the call is refused with an [`CoreError::InvalidInput`] that says
//! how much it would take and which argument to change, instead of aborting on a failed
//! allocation or swapping for minutes.

use crate::error::{CoreError, Result};

/// The smallest relative tolerance of a bisection on a positive parameter (the H∞ filter's γ,
/// the injection certificate's α): the two ends must stay more than one float apart (a ratio
/// of 1 + 2.2e-16), and each decision is an LMI solve good to ~1e-9 anyway.
pub const MIN_BISECTION_RTOL: f64 = 1e-12;

/// Largest stored output of one call: 2 GiB. The estimates count what the output holds while
/// it is handed over (see each caller), so the peak of a call stays near this.
pub const MAX_STORED_OUTPUT_BYTES: usize = 2 << 30;

/// Largest number of RK4 substeps of the H∞ observer's predictor in one step or one run:
/// 10⁸ substeps of 10⁻⁴ TU (about 20 s of work, interruptible), i.e. a Δt or a run span of
/// at most 10⁴ TU (120 years). A `dt` of 10³⁰⁰ would otherwise loop ~10³⁰⁴ times.
pub const MAX_OBSERVER_SUBSTEPS: usize = 100_000_000;

/// Largest thread pool a caller may ask for (`n_threads`): 256. A fixed number, not a multiple
/// of the machine's cores, so that a call accepted on one machine is accepted on every one;
/// beyond it threads only cost start-up time (5 000 threads took 34 s to start).
pub const MAX_THREADS: usize = 256;

/// Largest work of one Monte Carlo call, counted as filter steps n_runs × n_samples ×
/// n_filters: 10¹⁰, about a day on two cores at a few µs per step (the paper's 1 000-run
/// study of three filters is 3.4 × 10⁸). Larger studies are split into run ranges
/// (`first_run`), which give the same runs.
pub const MAX_STUDY_STEPS: f64 = 1e10;

/// Largest entry of a filter's process-noise matrix Q or initial covariance P0: 10⁴ (DU² and
/// (DU/TU)²), a 1-σ of 100 DU (3.8 × 10⁷ km, a hundred Earth–Moon distances) or 100 DU/TU
/// (100 km/s). Beyond it a covariance is no navigation prior, and the Kalman update
/// P − K S Kᵀ cancels the prior's size down to the posterior's (~10⁻⁸ DU² at the paper's
/// noise): at 10⁴ about 4 of 16 digits are left, at 10³⁰⁰ none, and Q = 10³⁰⁰ I gave
/// estimates 10¹⁵⁰ DU off without an error.
pub const MAX_COVARIANCE: f64 = 1e4;

/// Refuses a covariance-like matrix with an entry above [`MAX_COVARIANCE`] in magnitude;
/// `what` names the argument.
pub fn ensure_covariance(m: &nalgebra::Matrix6<f64>, what: &str) -> Result<()> {
    let big = m.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    if big <= MAX_COVARIANCE {
        return Ok(());
    }
    Err(CoreError::InvalidInput(format!(
        "{what} has an entry of magnitude {big:e}, above the limit of {MAX_COVARIANCE:e} \
         (a 1-sigma of 100 DU or 100 DU/TU); the Kalman update loses every digit at such \
         sizes: use a smaller {what}"
    )))
}

/// Refuses `n` threads above [`MAX_THREADS`] (and zero).
pub fn ensure_threads(n: usize) -> Result<()> {
    if n > 0 && n <= MAX_THREADS {
        return Ok(());
    }
    Err(CoreError::InvalidInput(format!(
        "n_threads must be between 1 and {MAX_THREADS}, got {n}"
    )))
}

/// The cap in GiB, for messages.
const CAP_GIB: usize = MAX_STORED_OUTPUT_BYTES >> 30;

/// The largest number of items of `bytes_each` bytes that fit under the cap.
pub fn max_stored_items(bytes_each: usize) -> usize {
    MAX_STORED_OUTPUT_BYTES / bytes_each.max(1)
}

/// Refuses to store `count` items of `bytes_each` bytes each when that exceeds the cap.
///
/// `count` is a float so that callers can pass estimates such as span / step without
/// overflow (a NaN count is refused). `what` names the output and the argument values that
/// set its size; `change` says which argument to change.
pub fn ensure_output_fits(count: f64, bytes_each: usize, what: &str, change: &str) -> Result<()> {
    let bytes = count * bytes_each as f64;
    if bytes <= MAX_STORED_OUTPUT_BYTES as f64 {
        return Ok(());
    }
    Err(CoreError::InvalidInput(format!(
        "{what} would store {count:.3e} × {bytes_each} bytes = {:.3} GB of output, above the \
         {CAP_GIB} GiB cap on stored output; {change}",
        bytes / 1e9
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cap_is_inclusive_and_nan_is_refused() {
        let n = max_stored_items(56) as f64;
        assert!(ensure_output_fits(n, 56, "x", "y").is_ok());
        let e = ensure_output_fits(n + 1.0, 56, "`n` = 7", "ask for fewer").unwrap_err();
        assert!(e.to_string().contains("`n` = 7 would store"), "{e}");
        assert!(e.to_string().contains("2 GiB cap"), "{e}");
        assert!(ensure_output_fits(f64::NAN, 8, "x", "y").is_err());
        assert!(ensure_output_fits(f64::INFINITY, 8, "x", "y").is_err());
    }
}
