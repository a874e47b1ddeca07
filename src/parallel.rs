//! Where batch work runs: rayon's global pool, or a dedicated pool of a given size. Work is
//! split by item and collected in item order, so results do not depend on the thread count.

use crate::error::{CoreError, Result};

/// Runs `work` on rayon's global pool (`None`) or on a new pool of `n` threads.
pub fn with_threads<T: Send>(
    n_threads: Option<usize>,
    work: impl FnOnce() -> Result<T> + Send,
) -> Result<T> {
    match n_threads {
        None => work(),
        Some(n) => {
            crate::limits::ensure_threads(n)?;
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| CoreError::InvalidInput(format!("cannot build a thread pool: {e}")))?;
            pool.install(work)
        }
    }
}
