//! Hints that ask the processor for data ahead of its use, for walks whose order the
//! hardware prefetchers do not follow.
//!
//! The expected-map pass ([`crate::expected`]) reads every distinct tile of an index
//! row by row alongside the others, too many short streams for the hardware; the path
//! entropy's plan (`emslam_slam::uncertainty`) stores its levels oldest first and is
//! run newest first: each level is read forwards, the levels backwards, and on intel
//! the loads of each level's poses were 40 % of that walk's samples. Both ask for what
//! they read next through these.
//!
//! On x86-64 the hints are SSE's `prefetcht0` and `prefetcht1`, which read nothing and
//! cannot fault, so they are safe for any reference; elsewhere they do nothing.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::{_MM_HINT_T0 as FIRST_LEVEL, _MM_HINT_T1 as SECOND_LEVEL};
#[cfg(not(target_arch = "x86_64"))]
const FIRST_LEVEL: i32 = 0;
#[cfg(not(target_arch = "x86_64"))]
const SECOND_LEVEL: i32 = 0;

/// Asks for the cache line holding the start of `value` to be brought into the
/// first-level cache. Changes nothing but timing.
///
/// # Example
/// ```
/// let poses = vec![[0.0f64; 3]; 100];
/// for p in poses.iter().step_by(8) {
///     emslam_core::prefetch::prefetch(p);
/// }
/// ```
#[inline(always)]
pub fn prefetch<T>(value: &T) {
    hint::<FIRST_LEVEL, T>(value);
}

/// [`prefetch`] into the second-level cache only, for data wanted later than the
/// next few hundred cycles.
#[inline(always)]
pub fn prefetch_l2<T>(value: &T) {
    hint::<SECOND_LEVEL, T>(value);
}

/// The hint `LEVEL` (an `_MM_HINT_*` strategy on x86-64) for `value`'s line.
#[inline(always)]
fn hint<const LEVEL: i32, T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of x86-64; a prefetch reads nothing and cannot fault.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<LEVEL>(std::ptr::from_ref(value).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}
