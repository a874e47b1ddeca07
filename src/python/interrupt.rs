//! Long calls that Ctrl-C can stop. Python only runs signal handlers (`check_signals`) on the
//! main thread, so the thread that made the call must ask it:
//!
//! - [`interruptible`] (parallel work, whose calling thread would only wait for rayon): the
//!   work runs on a worker thread without the interpreter lock while the calling thread waits
//!   for it in slices of [`POLL`], checking signals between slices;
//! - [`interruptible_here`] (sequential work): the work runs on the calling thread without the
//!   lock, and its own cancel polls take the lock to check signals every
//!   [`cancel::WATCH_PERIOD`] (no thread to start: short calls cost what they did).
//!
//! When a signal is pending the core's cancel flag is raised; the work stops at its next poll
//! and its result is dropped, and the handler's exception (KeyboardInterrupt) is raised.

use std::cell::RefCell;

use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::Duration;

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

use crate::cancel::{self, Session, Watch};
use crate::error::{CoreError, Result};

/// How often the waiting thread checks for signals.
const POLL: Duration = Duration::from_millis(50);

/// Stack of the worker thread: the size of a main thread's, which the work had before.
const WORKER_STACK: usize = 8 << 20;

/// Runs `work` so that a pending signal stops it (see the module notes). Without a signal the
/// result is exactly `work()`'s.
pub fn interruptible<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    F: FnOnce() -> Result<T> + Send,
    T: Send,
{
    let _session = Session::open();
    let mut signal: Option<PyErr> = None;
    let out = std::thread::scope(|s| -> PyResult<Option<Result<T>>> {
        let (tx, mut rx) = mpsc::channel();
        std::thread::Builder::new()
            .stack_size(WORKER_STACK)
            .spawn_scoped(s, move || {
                let _ = tx.send(work());
            })
            .map_err(|e| {
                pyo3::exceptions::PyRuntimeError::new_err(format!(
                    "cannot start a worker thread: {e}"
                ))
            })?;
        loop {
            let (back, got) = py.detach(move || {
                let got = rx.recv_timeout(POLL);
                (rx, got)
            });
            rx = back;
            match got {
                Ok(r) => return Ok(Some(r)),
                // The worker ended without sending: it panicked, and the scope re-raises it.
                Err(RecvTimeoutError::Disconnected) => return Ok(None),
                Err(RecvTimeoutError::Timeout) => {
                    if signal.is_none() {
                        if let Err(e) = py.check_signals() {
                            cancel::request();
                            signal = Some(e);
                        }
                    }
                }
            }
        }
    })?;
    if let Some(e) = signal {
        return Err(e);
    }
    match out {
        Some(Ok(v)) => Ok(v),
        // Cancelled by a signal seen by another call running at the same time.
        Some(Err(CoreError::Interrupted)) => Err(PyKeyboardInterrupt::new_err("interrupted")),
        Some(Err(e)) => Err(e.into()),
        None => Err(pyo3::exceptions::PyRuntimeError::new_err(
            "the worker thread ended without a result",
        )),
    }
}

thread_local! {
    /// The exception of a signal handler seen by [`signal_hook`] on this thread.
    static PENDING: RefCell<Option<PyErr>> = const { RefCell::new(None) };
}

/// Checks signals from inside detached work on the calling thread.
fn signal_hook() -> bool {
    Python::attach(|py| match py.check_signals() {
        Ok(()) => false,
        Err(e) => {
            PENDING.with(|p| *p.borrow_mut() = Some(e));
            true
        }
    })
}

/// Runs sequential `work` on this thread so that a pending signal stops it (module notes).
pub fn interruptible_here<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    F: FnOnce() -> Result<T> + Send,
    T: Send,
{
    let _session = Session::open();
    let out = {
        let _watch = Watch::install(signal_hook);
        py.detach(work)
    };
    if let Some(e) = PENDING.with(|p| p.borrow_mut().take()) {
        return Err(e);
    }
    match out {
        Ok(v) => Ok(v),
        Err(CoreError::Interrupted) => Err(PyKeyboardInterrupt::new_err("interrupted")),
        Err(e) => Err(e.into()),
    }
}
