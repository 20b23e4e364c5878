//! Stopping a long run from outside: a flag that library loops check between
//! steps (scans, realizations, decisions), set by whoever owns the process's
//! signals (the command line sets it on SIGINT/SIGTERM). Checking costs one relaxed
//! atomic load, so loops can do it every step.
//!
//! The flag holds a non-zero reason (the command line stores the signal number),
//! so a caller can tell an interrupt from a termination request.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A cheap, clonable cancellation flag; clones share it.
///
/// # Example
/// ```
/// use emslam_core::cancel::Cancel;
/// let cancel = Cancel::new();
/// let worker = cancel.clone();
/// assert!(worker.check().is_ok());
/// cancel.cancel(2);
/// assert_eq!(worker.check().unwrap_err().reason, 2);
/// ```
#[derive(Clone, Debug, Default)]
pub struct Cancel {
    reason: Arc<AtomicUsize>,
}

/// A run stopped by a [`Cancel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cancelled {
    /// The reason given to [`Cancel::cancel`] (the command line: the signal number).
    pub reason: usize,
}

impl std::fmt::Display for Cancelled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cancelled (reason {})", self.reason)
    }
}

impl std::error::Error for Cancelled {}

impl Cancel {
    /// A flag that is not set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the flag with a non-zero `reason` (0 is taken as 1); the first reason
    /// set is kept.
    pub fn cancel(&self, reason: usize) {
        let _ =
            self.reason
                .compare_exchange(0, reason.max(1), Ordering::Relaxed, Ordering::Relaxed);
    }

    /// Whether the flag is set.
    #[inline]
    pub fn is_cancelled(&self) -> bool {
        self.reason.load(Ordering::Relaxed) != 0
    }

    /// `Err` once the flag is set.
    #[inline]
    pub fn check(&self) -> Result<(), Cancelled> {
        match self.reason.load(Ordering::Relaxed) {
            0 => Ok(()),
            reason => Err(Cancelled { reason }),
        }
    }

    /// The shared word itself, for code that sets it from a signal handler
    /// (e.g. `signal_hook::flag::register_usize`): 0 means running.
    pub fn word(&self) -> Arc<AtomicUsize> {
        Arc::clone(&self.reason)
    }
}
