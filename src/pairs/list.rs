//! A pair list on disk (`coldforge pairs`): every epoch's pairs streamed into one CSV, with each epoch's
//! same-room count, and where the pose task's K_b comes from.

use super::{PAIR_COLUMNS, PairSampler, Pool};
use crate::progress::Progress;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::cell::Cell;
use std::path::Path;

/// What one epoch drew.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochSummary {
    /// The epoch.
    pub epoch: u64,
    /// Its pairs.
    pub pairs: usize,
    /// Of them, same-room pairs.
    pub same_room: usize,
    /// same_room / pairs.
    pub same_room_share: f64,
}

/// Streams every epoch's pairs into `out` (atomically), counting each epoch's same-room pairs.
///
/// # Errors
/// A write failure.
pub fn write_pair_list(
    sampler: &PairSampler,
    epochs: u64,
    out: &Path,
    progress: &dyn Progress,
) -> Result<Vec<EpochSummary>> {
    let count = sampler.config().count;
    progress.start("pairs", count as u64 * epochs);
    let same: Vec<Cell<usize>> = (0..epochs).map(|_| Cell::new(0)).collect();
    let rows = (0..epochs).flat_map(|e| {
        let same = &same[e as usize];
        sampler.epoch(e).enumerate().map(move |(i, pair)| {
            if i % 4096 == 0 {
                progress.advance(4096.min((count - i) as u64));
            }
            same.set(same.get() + usize::from(pair.same_room));
            sampler.row(e, &pair)
        })
    });
    crate::manifest::write_csv(out, &PAIR_COLUMNS, rows)
        .map_err(|e| e.context(format!("cannot write the pair list {}", out.display())))?;
    progress.finish();
    Ok(same
        .iter()
        .enumerate()
        .map(|(e, s)| EpochSummary {
            epoch: e as u64,
            pairs: count,
            same_room: s.get(),
            same_room_share: s.get() as f64 / count as f64,
        })
        .collect())
}

/// K_b and where it came from: `given`, else the `k_b` of a sets.json beside the set manifest `from`,
/// else the largest distance between two images of the pools.
///
/// # Errors
/// A sets.json beside `from` that cannot be read or has no number `k_b`.
pub fn resolve_k_b(
    given: Option<f64>,
    from: &Path,
    first: &Pool,
    second: Option<&Pool>,
) -> Result<(f64, String)> {
    if let Some(k) = given {
        return Ok((k, "--kb".into()));
    }
    let sets_json = from.parent().map(|d| d.join("sets.json"));
    if let Some(path) = sets_json.filter(|p| from.is_file() && p.is_file()) {
        let v: serde_json::Value = crate::files::read_json(&path)
            .map_err(|e| e.context("expected the sets summary of `coldforge sets`".to_string()))?;
        let k = v["k_b"].as_f64().ok_or_else(|| {
            Error::format(
                &path,
                None,
                "no number `k_b` (expected the sets summary of `coldforge sets`); give --kb",
            )
        })?;
        return Ok((k, format!("from {}", path.display())));
    }
    let mut all = first.items.iter().map(|i| [i.x, i.y]).collect::<Vec<_>>();
    if let Some(b) = second {
        all.extend(b.items.iter().map(|i| [i.x, i.y]));
    }
    Ok((
        crate::geom::max_distance(&all),
        "the largest distance between two images of the pools; give --kb for the building's".into(),
    ))
}
