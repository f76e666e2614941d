//! Writing a shard folder: `materialize` (workers, resume by sidecars, `sources.csv`), `write_index` (the
//! merge), `regenerate` (one sample alone, as stored).

use super::{Config, Index, SOURCE_COLUMNS, SOURCES_FILE, Sidecar, Source, sample_key};
use crate::progress::Progress;
use crate::shard::{self, SampleMeta, ShardInfo};
use crate::{Error, Result};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Shards written now.
    pub written: usize,
    /// Shards found complete and kept.
    pub kept: usize,
    /// Samples written now.
    pub samples_written: usize,
    /// Whether index.json was written.
    pub indexed: bool,
    /// Whether the run stopped early on request (`stop`): the shards written are complete, and the
    /// same command resumes.
    pub interrupted: bool,
}

/// Writes [`SOURCES_FILE`] (atomically; the same bytes on every run, and every worker, over the same
/// sources).
fn write_sources(out: &Path, sources: &[Source]) -> Result<()> {
    let path = out.join(SOURCES_FILE);
    let mut w = csv::Writer::from_writer(Vec::new());
    let failed = |e: csv::Error| Error::format(&path, None, format!("cannot write: {e}"));
    w.write_record(SOURCE_COLUMNS).map_err(failed)?;
    for s in sources {
        let f = &s.frame;
        w.write_record([
            f.key.as_str(),
            &s.set,
            &f.seq,
            f.condition.as_str(),
            &f.room,
            &f.x.to_string(),
            &f.y.to_string(),
            &f.yaw.to_string(),
        ])
        .map_err(failed)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::format(&path, None, e.to_string()))?;
    crate::files::write_atomic(&path, &bytes)
}

fn sidecar_path(out: &Path, config: &Config, s: usize) -> PathBuf {
    out.join(format!("{}-{s:06}.idx.json", config.name))
}

/// Checks or writes `materialize.json`: a folder holds one dataset.
fn claim(out: &Path, config: &Config) -> Result<()> {
    let path = out.join("materialize.json");
    if path.exists() {
        let old: Config = crate::files::read_json(&path)?;
        if &old != config {
            return Err(Error::invalid(format!(
                "{} holds another dataset (its materialize.json differs: plan, seed, codec, encoder, shard size or sources); use another --out or remove it",
                out.display()
            )));
        }
        return Ok(());
    }
    crate::files::write_atomic(
        &path,
        &serde_json::to_vec_pretty(config).expect("a config serializes"),
    )
}

/// The encoded image of variant `v` of `source`, computed alone, as it is stored.
///
/// # Errors
/// A plan or encoder failure.
pub fn regenerate(config: &Config, source: &Source, v: usize) -> Result<Vec<u8>> {
    let (w, h) = source.image.dimensions();
    let recipe = config
        .plan
        .recipe(config.seed, &source.frame.key, v, w, h)
        .map_err(Error::invalid)?;
    config
        .codec
        .encode(&recipe.apply(&source.image), config.quality)
}

/// One sample's frame.
fn make_sample(config: &Config, sources: &[Source], i: u32) -> Result<(String, Vec<u8>)> {
    let variants = config.plan.variants();
    let (src, v) = (&sources[i as usize / variants], i as usize % variants);
    let (w, h) = src.image.dimensions();
    let recipe = config
        .plan
        .recipe(config.seed, &src.frame.key, v, w, h)
        .map_err(Error::invalid)?;
    let img = recipe.apply(&src.image);
    let key = sample_key(&src.frame.key, v);
    let meta = SampleMeta {
        key: key.clone(),
        source: src.frame.key.clone(),
        room: src.frame.room.clone(),
        x: src.frame.x,
        y: src.frame.y,
        yaw: src.frame.yaw,
        set: src.set.clone(),
        recipe_text: recipe.to_string(),
        recipe,
        plan: config.plan.name.clone(),
        seed: config.seed,
        variant: v,
    };
    let json = serde_json::to_vec(&meta).expect("metadata serializes");
    let data = config.codec.encode(&img, config.quality)?;
    let frame = shard::sample_frame(
        config.container,
        &key,
        config.codec.ext(),
        &data,
        &json,
        config.class_of(&src.frame.room),
        config.zstd_level,
    )?;
    Ok((key, frame))
}

/// Writes the shards of `worker` (k, n) — all of them for (0, 1) — skipping complete ones, and, when every
/// shard is there, `index.json`. Once `stop` is set (a signal), the shard in hand is finished and the run
/// returns early ([`Report::interrupted`]).
///
/// # Errors
/// Another dataset in `out`, a source or encoder failure, a write failure (naming the file).
pub fn materialize(
    out: &Path,
    config: &Config,
    sources: &[Source],
    worker: (usize, usize),
    progress: &dyn Progress,
    stop: &AtomicBool,
) -> Result<Report> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    claim(out, config)?;
    write_sources(out, sources)?;
    let order = config.order();
    let (k, n) = worker;
    let mine: Vec<usize> = (0..config.shards()).filter(|s| s % n == k).collect();
    progress.start(
        "materialize",
        (mine.len() * config.shard_size).min(config.total()) as u64,
    );
    let mut report = Report {
        written: 0,
        kept: 0,
        samples_written: 0,
        indexed: false,
        interrupted: false,
    };
    // Writing a shard (hashing, writing, syncing) runs on its own thread while the next shard's samples
    // are made, so both cores stay busy; at most one shard waits to be written.
    std::thread::scope(|scope| -> Result<()> {
        let mut pending: Option<std::thread::ScopedJoinHandle<'_, Result<()>>> = None;
        for s in mine {
            if stop.load(Ordering::SeqCst) {
                report.interrupted = true;
                break;
            }
            let range = s * config.shard_size..((s + 1) * config.shard_size).min(config.total());
            let (shard_path, side) = (out.join(config.shard_name(s)), sidecar_path(out, config, s));
            if shard_path.exists() && side.exists() {
                report.kept += 1;
                progress.advance(range.len() as u64);
                continue;
            }
            let samples: Vec<(String, Vec<u8>)> = order[range.clone()]
                .par_iter()
                .map(|&i| {
                    let r = make_sample(config, sources, i);
                    progress.advance(1);
                    r
                })
                .collect::<Result<_>>()?;
            if let Some(previous) = pending.take() {
                previous.join().expect("the shard writer does not panic")?;
            }
            report.written += 1;
            report.samples_written += samples.len();
            let name = config.shard_name(s);
            let container = config.container;
            pending =
                Some(scope.spawn(move || {
                    write_with_sidecar(&shard_path, container, &side, name, &samples)
                }));
        }
        if let Some(last) = pending.take() {
            last.join().expect("the shard writer does not panic")?;
        }
        Ok(())
    })?;
    progress.finish();
    if report.interrupted {
        return Ok(report);
    }
    if (0..config.shards())
        .all(|s| out.join(config.shard_name(s)).exists() && sidecar_path(out, config, s).exists())
    {
        write_index(out, config)?;
        report.indexed = true;
    }
    Ok(report)
}

/// Writes a shard and then its sidecar. The shard goes into place (from a temporary name) complete; a
/// shard counts as done only with its sidecar, so a run killed between the two rewrites it, identically.
fn write_with_sidecar(
    shard_path: &Path,
    container: shard::Container,
    side: &Path,
    name: String,
    samples: &[(String, Vec<u8>)],
) -> Result<()> {
    let (bytes, sha256, spans) = shard::write_shard(
        shard_path,
        container,
        samples.iter().map(|(_, f)| f.as_slice()),
    )?;
    let sidecar = Sidecar {
        shard: ShardInfo {
            name,
            samples: samples.len(),
            bytes,
            sha256,
        },
        samples: samples
            .iter()
            .zip(&spans)
            .map(|((key, _), &(o, l))| (key.clone(), o, l))
            .collect(),
    };
    crate::files::write_atomic(
        side,
        &serde_json::to_vec(&sidecar).expect("a sidecar serializes"),
    )
}

/// Assembles `index.json` from the sidecars (the `--merge` of a distributed run).
///
/// # Errors
/// A missing or unreadable sidecar (naming the shard), duplicate keys, a write failure.
pub fn write_index(out: &Path, config: &Config) -> Result<Index> {
    let mut shards = Vec::with_capacity(config.shards());
    let mut samples = BTreeMap::new();
    for s in 0..config.shards() {
        let side = sidecar_path(out, config, s);
        let text = std::fs::read_to_string(&side).map_err(|e| {
            Error::invalid(format!(
                "shard {} is not complete ({}: {e}); run the missing workers first",
                config.shard_name(s),
                side.display()
            ))
        })?;
        let sc: Sidecar = serde_json::from_str(&text)
            .map_err(|e| Error::format(&side, Some(e.line() as u64), e.to_string()))?;
        for (key, offset, length) in sc.samples {
            if samples.insert(key.clone(), (s, offset, length)).is_some() {
                return Err(Error::format(
                    &side,
                    None,
                    format!("key {key} appears twice"),
                ));
            }
        }
        shards.push(sc.shard);
    }
    let index = Index {
        config: config.clone(),
        total: samples.len(),
        shards,
        samples,
    };
    if index.config.container == shard::Container::Tar {
        crate::files::write_atomic(
            &out.join(WIDS_INDEX),
            &serde_json::to_vec_pretty(&wids_index(&index)).expect("a wids index serializes"),
        )?;
    }
    crate::files::write_atomic(
        &out.join("index.json"),
        &serde_json::to_vec(&index).expect("an index serializes"),
    )?;
    Ok(index)
}

/// The file beside `index.json` that wids (webdataset's indexed reader) opens in a folder of plain-tar
/// shards (`schemas/wids-index.schema.json`).
pub const WIDS_INDEX: &str = "shardindex.json";

/// A wids shard index (`wids-shard-index-v1`): the shards by relative path, each with its sample count
/// and size, so `wids.ShardListDataset("DIR/shardindex.json")` opens them in order.
fn wids_index(index: &Index) -> serde_json::Value {
    serde_json::json!({
        "__kind__": "wids-shard-index-v1",
        "wids_version": 1,
        "name": index.config.name,
        "shardlist": index.shards.iter().map(|s| serde_json::json!({
            "url": s.name,
            "nsamples": s.samples,
            "filesize": s.bytes,
        })).collect::<Vec<_>>(),
    })
}
