//! Timing a repeated call: the median and the fastest of several runs after one warm-up, on the calling
//! thread. The benchmarks and the experiment's budget (one timed training step) use it.

use serde::Serialize;
use std::time::Instant;

/// One measured item.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// What was timed.
    pub item: String,
    /// Median time of one run (µs).
    pub median_us: f64,
    /// Fastest run (µs).
    pub min_us: f64,
    /// Runs timed (after one untimed warm-up run).
    pub runs: usize,
}

/// Times `f` `runs` times after one warm-up call and returns the median and minimum.
pub fn time<T>(item: &str, runs: usize, mut f: impl FnMut() -> T) -> Timing {
    std::hint::black_box(f());
    let mut us: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    us.sort_by(f64::total_cmp);
    Timing {
        item: item.to_string(),
        median_us: us[us.len() / 2],
        min_us: us[0],
        runs: us.len(),
    }
}
