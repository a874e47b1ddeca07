//! The one cap on how much output the core stores for a caller, and its check.
//!
//! Outputs whose size the caller chooses (every step of an integration, the values of a
//! generator helper) are estimated before they are allocated: above
//! [`MAX_STORED_OUTPUT_BYTES`] the call is refused with an [`CoreError::InvalidInput`] that says
//! how much it would take and which argument to change, instead of aborting on a failed
//! allocation or swapping for minutes.

use crate::error::{CoreError, Result};

/// Largest stored output of one call: 2 GiB. The estimates count what the output holds while
/// it is handed over (see each caller), so the peak of a call stays near this.
pub const MAX_STORED_OUTPUT_BYTES: usize = 2 << 30;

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
