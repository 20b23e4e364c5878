//! Fig. 7: why the joint entropy misses inconsistent particles and the expected map
//! does not. For two equally weighted particles whose maps give one cell the
//! occupancy `p1` and `p2`, the joint entropy (eq. 11) charges that cell
//! `½H(p1) + ½H(p2)`, the expected map `H((p1 + p2)/2)` (bits). Contradictory
//! particles (`p1 = 0`, `p2 = 1`) cost the joint entropy nothing and the EM one bit.

use emslam_core::information::binary_entropy_bits;

use super::Output;
use emslam_io::plot::{HeatMap, heat_maps};

/// Samples per axis of `p1` and `p2` (a step of 0.01).
pub const SAMPLES: usize = 101;

/// One sample of the two entropy terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConsistencyTerms {
    /// Occupancy of the cell in particle 1.
    pub p1: f64,
    /// Occupancy of the cell in particle 2.
    pub p2: f64,
    /// The cell's term in the joint entropy, `½H(p1) + ½H(p2)`, bits.
    pub joint_bits: f64,
    /// The cell's term in the entropy of the expected map, `H((p1 + p2)/2)`, bits.
    pub expected_map_bits: f64,
}

/// Both terms for two equally weighted particles.
pub fn terms(p1: f64, p2: f64) -> ConsistencyTerms {
    ConsistencyTerms {
        p1,
        p2,
        joint_bits: 0.5 * binary_entropy_bits(p1) + 0.5 * binary_entropy_bits(p2),
        expected_map_bits: binary_entropy_bits(0.5 * (p1 + p2)),
    }
}

/// Both terms over an `n × n` lattice of `[0, 1]²`, `p1` varying fastest.
pub fn compute(n: usize) -> Vec<ConsistencyTerms> {
    let step = 1.0 / (n - 1) as f64;
    (0..n * n)
        .map(|k| terms((k % n) as f64 * step, (k / n) as f64 * step))
        .collect()
}

/// Computes the figure and writes consistency.csv and consistency.png; returns the
/// summary text.
pub fn run(out: &Output) -> anyhow::Result<String> {
    let data = compute(SAMPLES);
    let rows: Vec<String> = data
        .iter()
        .map(|t| {
            format!(
                "{:.2},{:.2},{:.9},{:.9}",
                t.p1, t.p2, t.joint_bits, t.expected_map_bits
            )
        })
        .collect();
    out.csv("p1,p2,joint_entropy_bits,expected_map_entropy_bits", &rows)?;
    let image = heat_maps(
        &[
            HeatMap {
                title: "Joint entropy term ½H(p1)+½H(p2)".into(),
                n: SAMPLES,
                values: data.iter().map(|t| t.joint_bits).collect(),
            },
            HeatMap {
                title: "EM entropy term H((p1+p2)/2)".into(),
                n: SAMPLES,
                values: data.iter().map(|t| t.expected_map_bits).collect(),
            },
        ],
        (
            "p1: occupancy of the cell in particle 1",
            "p2: occupancy in particle 2",
            "the cell's entropy term (bits)",
        ),
        1.0,
        (520, 500),
    )?;
    out.png(&image)?;
    let c = terms(0.0, 1.0);
    let d = terms(0.1, 0.9);
    Ok(format!(
        "consistency: p1=0,p2=1: joint {:.3} bits, EM {:.3} bits; p1=0.1,p2=0.9: joint {:.3}, EM {:.3}; p1=p2: equal",
        c.joint_bits, c.expected_map_bits, d.joint_bits, d.expected_map_bits
    ))
}
