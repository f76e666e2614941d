//! The built-in benchmarks of `coldforge bench`: each module measures one stage and returns a typed
//! report (its settings and its items) that the command prints as a table or as JSON. Here: the timing
//! helper (medians of repeated runs, on the calling thread) and the process's peak memory; `inputs` holds
//! the built-in inputs (a synthetic frame, a panorama, a pool of the paper's size).

pub mod decode;
pub mod effects;
pub mod index;
pub mod inputs;
pub mod knn;
pub mod materialize;
pub mod pairs;
pub mod train;
pub mod unwrap;

use serde::Serialize;

pub use crate::timing::{Timing, time};

/// A benchmark's report: which benchmark, what it measured on, and its measurements.
#[derive(Debug, Clone, Serialize)]
pub struct Report<S, I> {
    /// The benchmark's name (`unwrap`, `effects`, `pairs`, `train`, `knn`).
    pub bench: &'static str,
    /// What was measured on, and how.
    pub settings: S,
    /// The measurements.
    pub items: Vec<I>,
}

/// Peak resident memory of this process (Linux: VmHWM), in MiB.
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

#[cfg(test)]
mod tests {
    #[test]
    fn times_something() {
        let t = super::time("sum", 5, || (0..1000u64).sum::<u64>());
        assert_eq!(t.runs, 5);
        assert!(t.median_us >= t.min_us);
    }
}
