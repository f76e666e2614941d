//! A pair list on disk (`coldforge pairs`): every epoch's pairs streamed into one CSV, with each epoch's
//! same-room count, and where the pose task's K_b comes from.

use super::{PAIR_COLUMNS, PairSampler, Pool};
use crate::Result;
use crate::progress::Progress;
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

/// What a pair list asks for, with the defaults `coldforge pairs`, the pipeline and the Python
/// `PairSampler` share: K_b the building's unless given ([`resolve_k_b`]), one pair per image of the
/// first pool unless a count is given.
#[derive(Debug, Clone, PartialEq)]
pub struct PairRequest {
    /// Room or pose labels.
    pub task: super::Task,
    /// Share of pairs whose second image is from the first image's room.
    pub same: f64,
    /// K_b (m), or None for the building's recorded one.
    pub kb: Option<f64>,
    /// Pairs per epoch, or None for the first pool's images.
    pub count: Option<usize>,
    /// The seed.
    pub seed: u64,
    /// Whether an image may be paired with itself.
    pub allow_self: bool,
}

/// A sampler and where its K_b came from.
pub struct Drawn {
    /// The sampler.
    pub sampler: PairSampler,
    /// Where K_b came from ("given", "from …/sets.json", "the largest distance …").
    pub k_b_from: String,
}

impl PairRequest {
    /// The sampler of this request over `first` (opened from `from`, whose recorded K_b it reads) and,
    /// for second images drawn elsewhere, `second`.
    ///
    /// # Errors
    /// A recorded K_b that cannot be read; a setting [`PairSampler::new`] refuses.
    pub fn sampler(&self, from: &Path, first: Pool, second: Option<Pool>) -> Result<Drawn> {
        let (k_b, k_b_from) = resolve_k_b(self.kb, from, &first, second.as_ref())?;
        let config = super::PairConfig {
            task: self.task,
            same: self.same,
            k_b,
            count: self.count.unwrap_or(first.len()),
            seed: self.seed,
            allow_self: self.allow_self,
        };
        Ok(Drawn {
            sampler: PairSampler::new(first, second, config)?,
            k_b_from,
        })
    }
}

/// K_b and where it came from: `given`, else the building's recorded for `from` (a sets.json or
/// unwrap.json beside it, a shard folder's materialize.json: [`crate::sets::kb`]), else the largest distance
/// between two images of the pools.
///
/// # Errors
/// A recorded K_b that cannot be read.
pub fn resolve_k_b(
    given: Option<f64>,
    from: &Path,
    first: &Pool,
    second: Option<&Pool>,
) -> Result<(f64, String)> {
    let kb = crate::sets::kb::resolve(given, recorded_k_b(from)?, || {
        let mut all = first.items().iter().map(|i| [i.x, i.y]).collect::<Vec<_>>();
        if let Some(b) = second {
            all.extend(b.items().iter().map(|i| [i.x, i.y]));
        }
        crate::geom::max_distance(&all)
    });
    Ok((kb.metres, kb.origin))
}

/// The building's K_b recorded for `data`: a shard folder's, in its `materialize.json`, or the one
/// beside a manifest file ([`crate::sets::kb::recorded`]); None when none is recorded.
///
/// # Errors
/// A record that cannot be read.
pub fn recorded_k_b(data: &Path) -> Result<Option<crate::sets::kb::KB>> {
    if data.is_dir() {
        let config = crate::dataset::read_config(data)?;
        return Ok(config.k_b.map(|metres| crate::sets::kb::KB {
            metres,
            origin: format!("from {}", data.join("materialize.json").display()),
        }));
    }
    crate::sets::kb::recorded(data)
}
