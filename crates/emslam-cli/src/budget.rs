//! The memory budget of a mapping run, as the command line sets and reports it:
//! `--max-memory` (default: half of the physical memory, or of the container's
//! limit if smaller), less what the process already holds and a tenth for the rest
//! of the run, is what the maps may use
//! ([`emslam_core::grid::budget::MemoryBudget`]). The run is refused before it starts
//! when [`emslam_slam::memory::estimate_memory`] says it cannot fit, and stopped
//! when the maps pass the budget; both messages give the figures and what to change.

use std::sync::Arc;

use anyhow::bail;
use emslam_core::grid::budget::{BudgetExceeded, MemoryBudget};
use emslam_slam::RbpfConfig;
use emslam_slam::memory::MemoryEstimate;

const MIB: f64 = 1024.0 * 1024.0;

/// Parses a size such as `512M`, `8G`, `1.5GiB`, `2T` or a plain number of bytes
/// (K, M, G, T are powers of 1024).
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("{text:?} is not a size such as 512M, 8G or 1.5GiB"))?;
    let scale = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => MIB,
        "g" | "gb" | "gib" => MIB * 1024.0,
        "t" | "tb" | "tib" => MIB * MIB,
        other => {
            return Err(format!(
                "unknown unit {other:?} in {text:?} (use K, M, G or T)"
            ));
        }
    };
    let bytes = value * scale;
    if !(1.0..1e19).contains(&bytes) {
        return Err(format!("{text:?} is not a usable amount of memory"));
    }
    Ok(bytes as u64)
}

/// Physical memory, or the cgroup (container) limit if smaller, bytes.
pub fn physical_memory() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kib: u64 = meminfo
        .lines()
        .find(|l| l.starts_with("MemTotal:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    let total = kib * 1024;
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok());
    Some(cgroup.map_or(total, |c| c.min(total)))
}

fn resident_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))?
                .split_whitespace()
                .nth(1)?
                .parse::<u64>()
                .ok()
        })
        .map_or(0, |kib| kib * 1024)
}

/// What a run may use, and where the figure came from.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The whole process's limit, bytes.
    pub limit: u64,
    /// Whether the limit came from `--max-memory`.
    pub from_flag: bool,
    /// Held by the process when the run starts (the log, mostly), bytes.
    pub in_use: u64,
    /// The maps' share, bytes.
    pub budget: Arc<MemoryBudget>,
}

impl Plan {
    /// The plan for a run with `--max-memory` `flag`, taken now.
    pub fn new(flag: Option<u64>) -> anyhow::Result<Plan> {
        let (limit, from_flag) = match flag {
            Some(b) => (b, true),
            None => (physical_memory().map_or(u64::MAX, |m| m / 2), false),
        };
        let in_use = resident_bytes();
        let maps = limit.saturating_sub(in_use).saturating_sub(limit / 10);
        if maps == 0 {
            bail!(
                "--max-memory {:.0} MiB leaves nothing for the maps: the process already holds {:.0} MiB",
                limit as f64 / MIB,
                in_use as f64 / MIB
            );
        }
        let maps = usize::try_from(maps).unwrap_or(usize::MAX);
        Ok(Plan {
            limit,
            from_flag,
            in_use,
            budget: Arc::new(MemoryBudget::new(maps)),
        })
    }

    fn describe(&self) -> String {
        format!(
            "the maps' budget is {:.0} MiB ({:.0} MiB {}, less {:.0} MiB in use at the start and a tenth for the rest)",
            self.budget.limit_bytes() as f64 / MIB,
            self.limit as f64 / MIB,
            if self.from_flag {
                "from --max-memory"
            } else {
                "by default, half the physical memory"
            },
            self.in_use as f64 / MIB
        )
    }

    fn advice(&self, estimate: &MemoryEstimate, config: &RbpfConfig) -> String {
        let budget = self.budget.limit_bytes() as f64;
        let mut ways = Vec::new();
        if let Some(r) = estimate.resolution_within(budget)
            && r > config.grid.resolution
        {
            ways.push(format!("--resolution {r} or coarser"));
        }
        let m = estimate.particles_within(budget, config.grid.resolution);
        if m >= 1 && m < config.particles {
            ways.push(format!("--particles {m} or fewer"));
        }
        let needed = estimate.bytes + self.in_use as f64 + self.limit as f64 / 10.0;
        ways.push(format!(
            "--max-memory {:.0}M or more if the machine has it",
            (needed / MIB).ceil()
        ));
        format!("use {}", ways.join(", or "))
    }

    /// Refuses a run whose estimate does not fit.
    pub fn check_estimate(
        &self,
        estimate: &MemoryEstimate,
        config: &RbpfConfig,
    ) -> anyhow::Result<()> {
        if estimate.bytes <= self.budget.limit_bytes() as f64 {
            return Ok(());
        }
        bail!(
            "not started: mapping this log with {} particles at {} m would need about {:.0} MiB for the maps \
             (estimate: {:.0} m² observed × {:.0} cells/m², and {:.0} m² that each particle copies between resamplings), \
             but {}. Nothing was written; {}",
            config.particles,
            config.grid.resolution,
            estimate.bytes / MIB,
            estimate.observed_area_m2,
            estimate.cells_per_m2,
            estimate.window_area_m2,
            self.describe(),
            self.advice(estimate, config)
        )
    }

    /// The error of a run stopped at scan `scan` of `scans` because the maps passed
    /// the budget.
    pub fn exceeded(
        &self,
        e: BudgetExceeded,
        estimate: &MemoryEstimate,
        config: &RbpfConfig,
        scan: usize,
        scans: usize,
    ) -> anyhow::Error {
        // The estimate was low; scale it so that it matches what was measured at
        // the point of failure, for the advice.
        let done = (scan as f64 / scans.max(1) as f64).max(1e-3);
        let mut measured = *estimate;
        measured.bytes = estimate.bytes.max(e.limit_bytes as f64 / done);
        let factor = measured.bytes / estimate.bytes.max(1.0);
        measured.observed_area_m2 *= factor;
        measured.window_area_m2 *= factor;
        measured.bounding_box_m2 *= factor;
        anyhow::anyhow!(
            "stopped at scan {scan} of {scans}: {e}; {}. Nothing was written; {}",
            self.describe(),
            self.advice(&measured, config)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes() {
        assert_eq!(parse_size("512M").unwrap(), 512 << 20);
        assert_eq!(parse_size("8G").unwrap(), 8 << 30);
        assert_eq!(parse_size("1.5GiB").unwrap(), 3 << 29);
        assert_eq!(parse_size("4096").unwrap(), 4096);
        assert_eq!(parse_size(" 2 kb ").unwrap(), 2048);
        for bad in ["", "G", "-1G", "1Q", "nan", "1e400", "0"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }
}
