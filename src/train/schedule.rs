//! The learning rate along a run: constant (the paper's), or a cosine decay from `--lr` to zero over the
//! run's steps, which settles the weights at the end of a run instead of leaving them where the last
//! noisy steps put them.

use serde::{Deserialize, Serialize};

/// How the learning rate moves over a run's steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// `--lr` at every step.
    #[default]
    Constant,
    /// `--lr · ½ · (1 + cos(π · t / T))` at step t (0-based) of the run's T steps.
    Cosine,
}

impl LrSchedule {
    /// The name used on the command line and in config.json.
    pub fn name(self) -> &'static str {
        match self {
            LrSchedule::Constant => "constant",
            LrSchedule::Cosine => "cosine",
        }
    }

    /// The rate of step `step` (0-based, counted over the whole run) of a run of `total` steps.
    pub fn rate(self, base: f64, step: usize, total: usize) -> f64 {
        match self {
            LrSchedule::Constant => base,
            LrSchedule::Cosine => {
                let t = step.min(total) as f64 / total.max(1) as f64;
                base * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_starts_at_the_rate_halves_midway_and_ends_near_zero() {
        let c = LrSchedule::Cosine;
        assert_eq!(c.rate(0.01, 0, 100), 0.01);
        assert!((c.rate(0.01, 50, 100) - 0.005).abs() < 1e-15);
        let last = c.rate(0.01, 99, 100);
        assert!(last > 0.0 && last < 0.01 * 0.001, "{last}");
        // Never rises along the run.
        let rates: Vec<f64> = (0..100).map(|s| c.rate(0.01, s, 100)).collect();
        assert!(rates.windows(2).all(|w| w[1] <= w[0]));
        assert_eq!(LrSchedule::Constant.rate(0.01, 99, 100), 0.01);
    }
}
