//! `coldforge bench pairs`: a million pairs (room and pose task) over a pool of the paper's training size,
//! alone and with their CSV rows formatted (written to nowhere).

use super::{Timing, time};
use crate::Result;
use crate::pairs::{PairConfig, PairSampler, Pool, Task};
use serde::Serialize;
use std::path::PathBuf;

/// What to time.
#[derive(Debug, Clone)]
pub struct Options {
    /// Pairs per timed run.
    pub count: usize,
    /// A set manifest or shard folder to draw from (None: the built-in pool).
    pub from: Option<PathBuf>,
    /// Timed runs per item.
    pub runs: usize,
}

/// One timing with its rate.
#[derive(Debug, Clone, Serialize)]
pub struct Item {
    /// What was timed.
    pub item: String,
    /// Median µs per run.
    pub median_us: f64,
    /// Fastest run, µs.
    pub min_us: f64,
    /// Runs timed.
    pub runs: usize,
    /// Pairs per second at the median.
    pub pairs_per_s: f64,
}

/// The measured settings.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// The pool's name.
    pub source: String,
    /// Its images.
    pub images: usize,
    /// Pairs per run.
    pub count: usize,
    /// Same-room share.
    pub same: f64,
    /// Threads (always 1).
    pub threads: usize,
    /// Timed runs per item.
    pub runs: usize,
}

/// `bench pairs`'s report.
pub type Report = super::Report<Settings, Item>;

/// Runs the benchmark.
///
/// # Errors
/// A pool that cannot be read.
pub fn run(o: &Options) -> Result<Report> {
    let pool = match &o.from {
        Some(path) => Pool::open(path)?,
        None => super::inputs::builtin_pool()?,
    };
    let source = o
        .from
        .as_ref()
        .map_or("built-in pool (8486 images, 9 rooms)".to_string(), |p| {
            p.display().to_string()
        });
    let images = pool.len();
    let mut timings: Vec<Timing> = Vec::new();
    for task in [Task::Room, Task::Pose] {
        let config = PairConfig {
            task,
            same: 0.5,
            k_b: 2.0 * pool.max_distance().max(1.0),
            count: o.count,
            seed: 1,
            allow_self: false,
        };
        let sampler = PairSampler::new(pool.clone(), None, config)?;
        let mut epoch = 0;
        timings.push(time(
            &format!("{} task: sample {} pairs", task.as_str(), o.count),
            o.runs,
            || {
                epoch += 1;
                sampler.epoch(epoch).map(|p| p.label).sum::<f64>()
            },
        ));
        timings.push(time(
            &format!(
                "{} task: sample {} pairs and format their CSV rows",
                task.as_str(),
                o.count
            ),
            o.runs,
            || {
                epoch += 1;
                let mut w = csv::Writer::from_writer(std::io::sink());
                for p in sampler.epoch(epoch) {
                    w.write_record(sampler.row(epoch, &p))
                        .expect("a sink takes anything");
                }
            },
        ));
    }
    let items = timings
        .into_iter()
        .map(|t| Item {
            pairs_per_s: o.count as f64 / (t.median_us * 1e-6),
            item: t.item,
            median_us: t.median_us,
            min_us: t.min_us,
            runs: t.runs,
        })
        .collect();
    Ok(Report {
        bench: "pairs",
        settings: Settings {
            source,
            images,
            count: o.count,
            same: 0.5,
            threads: 1,
            runs: o.runs,
        },
        items,
    })
}
