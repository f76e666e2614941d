//! `coldforge bench knn`: exact nearest-neighbour queries, kiddo's k-d tree against a brute-force scan, at
//! the paper's map size (556) and at a million random descriptors; the two are checked to agree.

use crate::localize::knn::MapIndex;
use crate::{Error, Result};
use serde::Serialize;
use std::time::Instant;

/// What to time.
#[derive(Debug, Clone)]
pub struct Options {
    /// Descriptor size.
    pub dim: usize,
    /// Queries per measurement (the scan of a million descriptors gets a hundredth of them).
    pub queries: usize,
}

/// One map size and k.
#[derive(Debug, Clone, Serialize)]
pub struct Item {
    /// Map descriptors.
    pub map: usize,
    /// Descriptor size.
    pub dim: usize,
    /// Neighbours per query.
    pub k: usize,
    /// Whether the index uses the tree (2–16 values) or scans.
    pub uses_tree: bool,
    /// Seconds to build the tree.
    pub build_s: f64,
    /// Queries per second through the index.
    pub kiddo_queries_per_s: f64,
    /// Queries per second by brute force.
    pub brute_force_queries_per_s: f64,
    /// kiddo / brute force.
    pub speedup: f64,
}

/// The measured settings.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    /// Descriptor size.
    pub dim: usize,
    /// Queries per measurement.
    pub queries: usize,
    /// Threads (always 1).
    pub threads: usize,
}

/// `bench knn`'s report.
pub type Report = super::Report<Settings, Item>;

/// Runs the benchmark.
///
/// # Errors
/// A descriptor size of 0; the tree and the scan disagreeing (a bug).
pub fn run(o: &Options) -> Result<Report> {
    use rand::Rng as _;
    let mut rng = crate::seed::rng(crate::seed::derive(1, "bench-knn", 0));
    let mut random = |n: usize| -> Vec<Vec<f32>> {
        (0..n)
            .map(|_| (0..o.dim).map(|_| rng.random::<f32>()).collect())
            .collect()
    };
    let queries = random(o.queries.max(100));
    let mut items = Vec::new();
    for size in [556usize, 1_000_000] {
        let map = random(size);
        let t = Instant::now();
        let tree = MapIndex::new(&map)?;
        let build_s = t.elapsed().as_secs_f64();
        let scan = MapIndex::brute_force(&map)?;
        let per_s = |index: &MapIndex, n: usize, k: usize| -> Result<(f64, usize)> {
            let t = Instant::now();
            let mut check = 0usize;
            for q in &queries[..n] {
                check = check.wrapping_add(index.nearest_n(q, k)?[0].index);
            }
            Ok((n as f64 / t.elapsed().as_secs_f64(), check))
        };
        let scan_n = if size > 10_000 {
            (queries.len() / 100).max(10)
        } else {
            queries.len()
        };
        // k = 1 (localization) and 6 = round(1 % of the paper's 556-image map) (Recall@1 %).
        for k in [1usize, 6] {
            let (tree_qps, a) = per_s(&tree, scan_n, k)?;
            let (scan_qps, c) = per_s(&scan, scan_n, k)?;
            if a != c {
                return Err(Error::invalid(format!(
                    "the tree and the scan disagree (map {size}, k {k})"
                )));
            }
            let tree_qps = if scan_n < queries.len() {
                per_s(&tree, queries.len(), k)?.0
            } else {
                tree_qps
            };
            items.push(Item {
                map: size,
                dim: o.dim,
                k,
                uses_tree: tree.uses_tree(),
                build_s,
                kiddo_queries_per_s: tree_qps,
                brute_force_queries_per_s: scan_qps,
                speedup: tree_qps / scan_qps,
            });
        }
    }
    Ok(Report {
        bench: "knn",
        settings: Settings {
            dim: o.dim,
            queries: o.queries,
            threads: 1,
        },
        items,
    })
}
