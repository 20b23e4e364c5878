//! The cell type: log-odds occupancy quantised to `i8`, and the lookup tables
//! that turn it into a probability or an entropy without a transcendental call.
//!
//! A cell stores `round(ln(p / (1 − p)) / LOG_ODDS_QUANTUM)`. Zero is the prior
//! p = 0.5 ("never observed"), which lets a tile that was never written stay
//! unallocated. The quantum of 0.05 nats with the `i8` range clamps a cell at
//! p ∈ [0.0017, 0.9983]; updates clamp further to a configurable bound (eq. (3) of
//! Blanco et al. 2008 done in log-odds, with the usual clamping so that a cell can
//! still change its mind).

use std::sync::LazyLock;

/// Size of one log-odds step, nats.
pub const LOG_ODDS_QUANTUM: f64 = 0.05;

/// Quantised log-odds of one cell (0 = unknown, positive = occupied).
pub type LogOdds = i8;

/// Quantises a log-odds value in nats (saturating at the `i8` range).
#[inline]
pub fn quantize_log_odds(nats: f64) -> LogOdds {
    (nats / LOG_ODDS_QUANTUM).round().clamp(-127.0, 127.0) as LogOdds
}

/// The log-odds of probability `p`, quantised.
#[inline]
pub fn log_odds_from_probability(p: f64) -> LogOdds {
    let p = p.clamp(1e-9, 1.0 - 1e-9);
    quantize_log_odds((p / (1.0 - p)).ln())
}

/// Table of `p_occupied` for every cell value (index = value as u8).
static P_OCCUPIED: LazyLock<[f32; 256]> = LazyLock::new(|| {
    let mut t = [0.0f32; 256];
    for (i, slot) in t.iter_mut().enumerate() {
        let l = (i as u8 as i8) as f64 * LOG_ODDS_QUANTUM;
        *slot = (1.0 / (1.0 + (-l).exp())) as f32;
    }
    t
});

/// Occupancy probability of a cell value.
#[inline]
pub fn p_occupied(value: LogOdds) -> f32 {
    P_OCCUPIED[value as u8 as usize]
}

/// The whole probability table, for loops that want it in a register.
pub fn p_occupied_table() -> &'static [f32; 256] {
    &P_OCCUPIED
}

/// Adds `delta` to a cell and clamps the result to `[-clamp, clamp]`.
#[inline]
pub fn add_clamped(value: LogOdds, delta: i16, clamp: i16) -> LogOdds {
    (value as i16 + delta).clamp(-clamp, clamp) as LogOdds
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_is_the_prior() {
        assert_eq!(p_occupied(0), 0.5);
        assert_eq!(log_odds_from_probability(0.5), 0);
    }

    #[test]
    fn table_is_monotonic_and_symmetric() {
        for v in -127i8..127 {
            assert!(p_occupied(v) < p_occupied(v + 1));
            assert!((p_occupied(v) + p_occupied(-v) - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn round_trip_through_probability() {
        for v in [-100i8, -17, -8, 0, 8, 17, 100] {
            assert_eq!(log_odds_from_probability(p_occupied(v) as f64), v);
        }
    }

    #[test]
    fn clamping_holds() {
        assert_eq!(add_clamped(100, 50, 120), 120);
        assert_eq!(add_clamped(-100, -50, 120), -120);
        assert_eq!(add_clamped(3, -5, 120), -2);
    }
}
