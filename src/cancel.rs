//! Cancellation of long work (Ctrl-C from Python).
//!
//! One process-wide flag, polled by the loops that can run for more than a fraction of a
//! second: integration steps, observer and filter runs, the runs of a Monte Carlo study, the
//! range solves and the per-state sensing loops. A poll is one relaxed atomic load, and a loop
//! that polls and is not cancelled computes exactly what it computed before.
//!
//! The binding layer opens a [`Session`] around each long call and calls [`request`] when
//! Python reports a pending signal; the work then returns [`CoreError::Interrupted`] at its
//! next poll. Python looks for signals either from a waiting thread while the work runs on a
//! worker (parallel work), or from the work's own thread: a [`Watch`] installed there makes
//! [`check`] call a hook about every [`WATCH_PERIOD`] (sequential work, no thread to start). The flag is cleared when the last open session
//! ends, so a Ctrl-C interrupts every long call running at that moment (from any Python
//! thread), and none after. Rust callers that never open a session are never interrupted.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use crate::error::{CoreError, Result};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static OPEN_SESSIONS: AtomicUsize = AtomicUsize::new(0);

/// How often a [`Watch`]'s hook runs (at most; polls are microseconds apart in the loops).
pub const WATCH_PERIOD: Duration = Duration::from_millis(50);

/// Polls between two reads of the clock on a watched thread.
const POLLS_PER_CLOCK_READ: u32 = 64;

struct Watcher {
    hook: fn() -> bool,
    last: Instant,
    countdown: u32,
}

thread_local! {
    static WATCHER: Cell<Option<Watcher>> = const { Cell::new(None) };
}

/// While alive, [`check`] on this thread calls `hook` every [`WATCH_PERIOD`]; a `true` from
/// the hook requests cancellation.
#[must_use = "the watch ends when dropped"]
pub struct Watch(Option<Watcher>);

impl Watch {
    /// Installs `hook` on the current thread (the previous watch comes back on drop).
    pub fn install(hook: fn() -> bool) -> Self {
        let w = Watcher {
            hook,
            last: Instant::now(),
            countdown: POLLS_PER_CLOCK_READ,
        };
        Watch(WATCHER.with(|c| c.replace(Some(w))))
    }
}

impl Drop for Watch {
    fn drop(&mut self) {
        let prev = self.0.take();
        WATCHER.with(|c| c.set(prev));
    }
}

#[inline]
fn watch() {
    WATCHER.with(|c| {
        if let Some(mut w) = c.take() {
            w.countdown -= 1;
            if w.countdown == 0 {
                w.countdown = POLLS_PER_CLOCK_READ;
                let now = Instant::now();
                if now.duration_since(w.last) >= WATCH_PERIOD {
                    w.last = now;
                    if (w.hook)() {
                        request();
                    }
                }
            }
            c.set(Some(w));
        }
    });
}

/// `Err(Interrupted)` once cancellation was requested, else `Ok(())`.
#[inline]
pub fn check() -> Result<()> {
    watch();
    if REQUESTED.load(Ordering::Relaxed) {
        Err(CoreError::Interrupted)
    } else {
        Ok(())
    }
}

/// Whether cancellation was requested (for loops that report failure through a status).
#[inline]
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// Asks every running long call to stop at its next poll.
pub fn request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

/// An open long call; the flag is cleared when the last one is dropped.
#[must_use = "the session ends when dropped"]
pub struct Session(());

impl Session {
    /// Opens a session.
    pub fn open() -> Self {
        OPEN_SESSIONS.fetch_add(1, Ordering::SeqCst);
        Session(())
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        if OPEN_SESSIONS.fetch_sub(1, Ordering::SeqCst) == 1 {
            REQUESTED.store(false, Ordering::SeqCst);
        }
    }
}
