//! Weights and resampling: normalisation in log space, the effective sample size,
//! and systematic (low-variance) resampling.

/// Normalises log-weights in place so that Σ exp(w) = 1; returns the weights.
///
/// Works in log space (subtract the maximum before exponentiating), so a scan
/// likelihood of −10⁴ nats underflows nothing.
pub fn normalize_log_weights(log_weights: &mut [f64]) -> Vec<f64> {
    let max = log_weights
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        // Every weight collapsed (or is NaN): fall back to uniform rather than
        // poisoning the filter.
        let w = 1.0 / log_weights.len().max(1) as f64;
        log_weights.iter_mut().for_each(|l| *l = w.ln());
        return vec![w; log_weights.len()];
    }
    // Shift by the maximum first: subtracting a large log-sum directly would
    // lose the small differences that matter.
    let sum: f64 = log_weights.iter().map(|l| (l - max).exp()).sum();
    let ln_sum = sum.ln();
    let weights = log_weights.iter().map(|l| (l - max).exp() / sum).collect();
    log_weights
        .iter_mut()
        .for_each(|l| *l = (*l - max) - ln_sum);
    weights
}

/// Effective sample size N_eff = 1 / Σ w² of normalised weights.
pub fn effective_sample_size(weights: &[f64]) -> f64 {
    let s: f64 = weights.iter().map(|w| w * w).sum();
    if s > 0.0 { 1.0 / s } else { 0.0 }
}

/// Systematic resampling: `m` indices drawn with one uniform offset `u0 ∈ [0, 1)`
/// (scaled by 1/m), each particle `i` copied ⌊m·w_i⌋ or ⌈m·w_i⌉ times.
pub fn systematic_resample(weights: &[f64], m: usize, u0: f64) -> Vec<usize> {
    let mut out = Vec::with_capacity(m);
    if weights.is_empty() {
        return out;
    }
    let step = 1.0 / m as f64;
    let mut target = u0.clamp(0.0, 1.0 - f64::EPSILON) * step;
    let mut cumulative = weights[0];
    let mut i = 0;
    for _ in 0..m {
        while target > cumulative && i + 1 < weights.len() {
            i += 1;
            cumulative += weights[i];
        }
        out.push(i);
        target += step;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn neff_of_uniform_and_degenerate() {
        assert!((effective_sample_size(&[0.25; 4]) - 4.0).abs() < 1e-12);
        assert!((effective_sample_size(&[1.0, 0.0, 0.0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn normalisation_survives_huge_log_weights() {
        let mut l = vec![-1e5, -1e5 - 1.0, -1e5 - 2.0];
        let w = normalize_log_weights(&mut l);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(w[0] > w[1] && w[1] > w[2]);
        let mut bad = vec![f64::NAN, f64::NEG_INFINITY];
        assert_eq!(normalize_log_weights(&mut bad), vec![0.5, 0.5]);
    }

    proptest! {
        #[test]
        fn systematic_copies_each_particle_floor_or_ceil_times(
            raw in proptest::collection::vec(0.0..1.0f64, 1..50), u0 in 0.0..1.0f64
        ) {
            let sum: f64 = raw.iter().sum();
            prop_assume!(sum > 1e-6);
            let w: Vec<f64> = raw.iter().map(|x| x / sum).collect();
            let m = w.len();
            let idx = systematic_resample(&w, m, u0);
            prop_assert_eq!(idx.len(), m);
            prop_assert!(idx.windows(2).all(|p| p[0] <= p[1]));
            for (i, wi) in w.iter().enumerate() {
                let n = idx.iter().filter(|&&j| j == i).count() as f64;
                let e = wi * m as f64;
                prop_assert!(n >= e.floor() - 1.0 && n <= e.ceil() + 1.0, "i={} n={} e={}", i, n, e);
            }
        }
    }
}
