//! Writing a shard folder: `materialize` (workers, resume by sidecars, `sources.csv`), `write_index` (the
//! merge), `regenerate` (one sample alone, as stored).

use super::{Config, Index, SOURCE_COLUMNS, SOURCES_FILE, Sidecar, Source, keys, sample_key};
use crate::progress::Progress;
use crate::shard::{self, SampleMeta, ShardInfo};
use crate::{Error, Result};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What a run did.
#[derive(Debug, Clone, Serialize)]
pub struct MaterializeReport {
    /// Shards written now.
    pub written: usize,
    /// Shards found complete and kept (their sidecar's config, size and SHA-256 checked).
    pub kept: usize,
    /// Shards found in place but not whole (another size or checksum than their sidecar records, or
    /// written with another config), written again.
    pub repaired: Vec<String>,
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
    out.join(config.sidecar_name(s))
}

/// Checks or writes `materialize.json`: a folder holds one dataset.
fn claim(out: &Path, config: &Config) -> Result<Config> {
    let path = out.join("materialize.json");
    if path.exists() {
        let old: Config = crate::files::read_json(&path)?;
        // A folder begun by an older coldforge keeps the whole-list shuffle and the zstd literal
        // handling (zstd's choice, or raw literals) it was begun with, so its finished shards stay
        // valid and the rest are written the same way.
        let same_but_older_settings = Config {
            order: old.order,
            zstd_literals: old.zstd_literals,
            ..config.clone()
        };
        let older_or_same = (old.order == config.order || old.order.is_legacy())
            && old.zstd_literals.finishes_as_begun(config.zstd_literals);
        if older_or_same && old == same_but_older_settings {
            return Ok(old);
        }
        if &old != config {
            return Err(Error::invalid(format!(
                "{} holds another dataset: its materialize.json differs from this run's in {}; use another ⟨out⟩, finish it with the build and arguments that began it, or remove it",
                out.display(),
                old.differences(config).join("; ")
            )));
        }
        return Ok(old);
    }
    crate::files::write_atomic(
        &path,
        &serde_json::to_vec_pretty(config).expect("a config serializes"),
    )?;
    Ok(config.clone())
}

/// The encoded image of variant `v` of `source`, computed alone, as it is stored.
///
/// # Errors
/// A plan or encoder failure.
pub fn regenerate(config: &Config, source: &Source, v: usize) -> Result<Vec<u8>> {
    let image = source.load()?;
    let (w, h) = image.dimensions();
    let recipe = config
        .plan
        .recipe(config.seed, &source.frame.key, v, w, h)?;
    encode_variant(config, &recipe, &image)
}

/// A variant's image bytes: `recipe` on `image`, encoded by the dataset's codec (a final rotation made
/// by the encoder, [`Recipe::apply_deferring_roll`]).
fn encode_variant(
    config: &Config,
    recipe: &crate::augment::Recipe,
    image: &image::RgbImage,
) -> Result<Vec<u8>> {
    let (img, roll) = recipe.apply_deferring_roll(image);
    config.codec.encode_rolled(&img, roll, config.quality)
}

/// Decoded sources are kept from shard to shard when all of them fit in this many bytes (the paper's
/// 2778 panoramas of 128 × 512 take 546 MB); a larger set is read block by block instead (see
/// [`SOURCE_BLOCK`]), so memory does not grow with the set.
pub const KEEP_SOURCES_BYTES: u64 = 1 << 30;

/// A shard's samples are made this many at a time, each block handed to the shard's writer as it is
/// made. When the sources are not kept, each block reads only the sources its samples come from and
/// drops them after: a shard of 4096 samples over 300,000 sources would otherwise hold ≈ 4,000 decoded
/// panoramas (800 MB at 128 × 512) at once. A sample's bytes depend only on its index and its source,
/// so the block size changes no output.
pub const SOURCE_BLOCK: usize = 256;

/// One sample's frame; `image` is its source's panorama.
fn make_sample(
    config: &Config,
    sources: &[Source],
    image: &image::RgbImage,
    i: u32,
) -> Result<(String, Vec<u8>)> {
    let variants = config.plan.variants();
    let (src, v) = (&sources[i as usize / variants], i as usize % variants);
    let (w, h) = image.dimensions();
    let recipe = config.plan.recipe(config.seed, &src.frame.key, v, w, h)?;
    let data = encode_variant(config, &recipe, image)?;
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
    let frame = shard::sample_frame(
        config.container,
        &key,
        config.codec.ext(),
        &data,
        &json,
        config.class_of(&src.frame.room),
        config.zstd(),
    )?;
    Ok((key, frame))
}

/// A shard folder to write, as `coldforge materialize` is asked for one: the plan (a preset name or a
/// file), the source manifest (panoramas, or frames with `calib`) and the format settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The plan: `paper`, `small` or a plan file.
    pub plan: String,
    /// The source manifest.
    pub set: PathBuf,
    /// The calibration that unwraps a frames manifest's images on the fly.
    pub calib: Option<PathBuf>,
    /// The shard folder.
    pub out: PathBuf,
    /// Shard name prefix.
    pub name: String,
    /// Plan seed.
    pub seed: u64,
    /// Image codec.
    pub codec: shard::Codec,
    /// JPEG quality.
    pub quality: u8,
    /// Samples per shard.
    pub shard_size: usize,
    /// zstd level of the sample frames.
    pub zstd_level: i32,
    /// Shard container.
    pub container: shard::Container,
    /// This worker's shards: (K, N), worker K of N.
    pub worker: (usize, usize),
}

impl Request {
    /// `plan` over `set` into `out` with `materialize`'s defaults: shards `train-NNNNNN`, plan seed 1,
    /// JPEG quality 95 in `tar.zst`, 4,096 samples a shard, zstd level 3, one worker.
    pub fn new(plan: &str, set: PathBuf, out: PathBuf) -> Request {
        Request {
            plan: plan.to_string(),
            set,
            calib: None,
            out,
            name: "train".into(),
            seed: 1,
            codec: shard::Codec::Jpg,
            quality: 95,
            shard_size: 4096,
            zstd_level: 3,
            container: shard::Container::TarZst,
            worker: (0, 1),
        }
    }
}

/// What [`materialize_request`] did.
#[derive(Debug)]
pub struct Materialized {
    /// The run's report.
    pub report: MaterializeReport,
    /// The folder's config.
    pub config: Config,
    /// Source images.
    pub sources: usize,
    /// Warnings to show: a calibration of low confidence, each kept shard that was written again.
    pub warnings: Vec<String>,
}

/// Writes the shard folder `request` asks for: the plan resolved, the building's K_b and the
/// unwrapping recorded, the settings checked, the sources listed, then [`materialize`].
///
/// # Errors
/// An unknown plan, bad settings, unreadable sources or calibration, and the errors of [`materialize`].
pub fn materialize_request(
    request: &Request,
    progress: &dyn Progress,
    stop: &AtomicBool,
) -> Result<Materialized> {
    let plan = crate::plan::Plan::resolve(&request.plan)?;
    let set = &request.set;
    let settings = super::Settings {
        name: request.name.clone(),
        seed: request.seed,
        codec: request.codec,
        quality: request.quality,
        shard_size: request.shard_size,
        zstd_level: request.zstd_level,
        container: request.container,
        k_b: crate::sets::kb::recorded(set)?.map(|kb| kb.metres),
        unwrap: super::sources::unwrapping(set, request.calib.as_deref())?,
    };
    settings.check()?;
    let mut warnings = Vec::new();
    if let Some(path) = &request.calib {
        let calib = crate::omni::Calibration::load(path)?;
        warnings.extend(calib.low_confidence_warning(path));
    }
    let sources = super::load_sources(set, request.calib.as_deref(), progress)?;
    let config = Config::new(plan, &sources, &settings)?;
    let report = materialize(
        &request.out,
        &config,
        &sources,
        request.worker,
        progress,
        stop,
    )?;
    warnings.extend(
        report
            .repaired
            .iter()
            .map(|s| format!("{s}: written again")),
    );
    Ok(Materialized {
        report,
        config,
        sources: sources.len(),
        warnings,
    })
}

/// Writes the shards of `worker` (k, n) — all of them for (0, 1) — skipping complete ones, and, when every
/// shard is there, `index.json`. Once `stop` is set (a signal), the shard in hand is finished and the run
/// returns early ([`MaterializeReport::interrupted`]).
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
) -> Result<MaterializeReport> {
    materialize_keeping(
        out,
        config,
        sources,
        worker,
        progress,
        stop,
        KEEP_SOURCES_BYTES,
    )
}

/// [`materialize`], keeping the decoded sources across shards when they fit in `keep_bytes`.
fn materialize_keeping(
    out: &Path,
    config: &Config,
    sources: &[Source],
    worker: (usize, usize),
    progress: &dyn Progress,
    stop: &AtomicBool,
    keep_bytes: u64,
) -> Result<MaterializeReport> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    // The folder's own config: this one, or an older folder's with its order.
    let config = &claim(out, config)?;
    write_sources(out, sources)?;
    let order = config.order();
    // What each sidecar records of the config its shard was written with (checked by the merge).
    let fingerprint = config.fingerprint();
    let fingerprint = fingerprint.as_str();
    let (k, n) = worker;
    let mine: Vec<usize> = (0..config.shards()).filter(|s| s % n == k).collect();
    let variants = config.plan.variants();
    // Sources read so far, kept only when the whole set fits (sized by the first one).
    let mut kept: HashMap<usize, Arc<image::RgbImage>> = HashMap::new();
    let mut keep_all = None;
    progress.start(
        "materialize",
        (mine.len() * config.shard_size).min(config.total()) as u64,
    );
    let mut report = MaterializeReport {
        written: 0,
        kept: 0,
        repaired: Vec::new(),
        samples_written: 0,
        indexed: false,
        interrupted: false,
    };
    // Each shard is written (hashed, written, synced) on a thread of its own while its samples are made,
    // batch by batch, and is finished while the next shard's are made: both cores stay busy, and little
    // is left to write once the last sample is made.
    std::thread::scope(|scope| -> Result<()> {
        let mut pending: Option<ShardThread<'_>> = None;
        for s in mine {
            if stop.load(Ordering::SeqCst) {
                report.interrupted = true;
                break;
            }
            let range = config.shard_range(s);
            let name = config.shard_name(s);
            let (shard_path, side) = (out.join(&name), sidecar_path(out, config, s));
            if shard_path.exists() && side.exists() {
                match damage(&shard_path, &side, fingerprint)? {
                    None => {
                        report.kept += 1;
                        progress.advance(range.len() as u64);
                        continue;
                    }
                    // Not what this run would write: written again (the sidecar first, so a run
                    // killed now finds the shard not done).
                    Some(why) => {
                        remove(&side)?;
                        remove(&shard_path)?;
                        report.repaired.push(format!("{name}: {why}"));
                    }
                }
            }
            let keep = match keep_all {
                Some(keep) => keep,
                None => {
                    // Sized by the shard's first source (kept, when all are, so it is read once).
                    let first = order.at(range.start) as usize / variants;
                    let image = sources[first].load()?;
                    let keep = sources.len() as u64 * image.as_raw().len() as u64 <= keep_bytes;
                    if keep {
                        kept.insert(first, image);
                    }
                    *keep_all.insert(keep)
                }
            };
            let (batches, batches_in) = std::sync::mpsc::sync_channel(QUEUED_BATCHES);
            let job = ShardJob {
                path: shard_path,
                container: config.container,
                sidecar: side,
                name: name.clone(),
                samples: range.len(),
                fingerprint,
            };
            let writer = scope.spawn(move || job.write(batches_in));
            for part in order.slice(range.clone()).chunks(SOURCE_BLOCK) {
                let mut needed: Vec<usize> = part.iter().map(|&i| i as usize / variants).collect();
                needed.sort_unstable();
                needed.dedup();
                let images: HashMap<usize, Arc<image::RgbImage>> = needed
                    .par_iter()
                    .map(|&src| match kept.get(&src) {
                        Some(img) => Ok((src, img.clone())),
                        None => Ok((src, sources[src].load()?)),
                    })
                    .collect::<Result<_>>()?;
                if keep {
                    kept.extend(images.iter().map(|(&s, img)| (s, img.clone())));
                }
                let made: Vec<(String, Vec<u8>)> = part
                    .par_iter()
                    .map(|&i| {
                        let image = &images[&(i as usize / variants)];
                        let r = make_sample(config, sources, image, i);
                        progress.advance(1);
                        r
                    })
                    .collect::<Result<_>>()?;
                if batches.send(made).is_err() {
                    // The writer stopped at a failure: it says which.
                    return finished(writer).and(Err(Error::invalid(format!(
                        "the writer of {name} stopped early"
                    ))));
                }
            }
            drop(batches);
            if let Some(previous) = pending.take() {
                finished(previous)?;
            }
            report.written += 1;
            report.samples_written += range.len();
            pending = Some(writer);
        }
        if let Some(last) = pending.take() {
            finished(last)?;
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

/// Why the shard in place is not the one its sidecar describes (another config's fingerprint, another
/// size, another SHA-256), or None when it is whole.
///
/// # Errors
/// A shard or sidecar that cannot be read.
fn damage(shard: &Path, sidecar: &Path, fingerprint: &str) -> Result<Option<String>> {
    let Ok(side) = crate::files::read_json::<Sidecar>(sidecar) else {
        return Ok(Some(format!(
            "its sidecar {} is unreadable",
            sidecar.display()
        )));
    };
    if side.config != fingerprint {
        return Ok(Some(
            "it was written with another materialize.json than this folder's".into(),
        ));
    }
    let bytes = std::fs::metadata(shard)
        .map_err(|e| Error::io(shard, e))?
        .len();
    if bytes != side.shard.bytes {
        return Ok(Some(format!(
            "{bytes} bytes, but its sidecar records {}",
            side.shard.bytes
        )));
    }
    let sha256 = crate::files::sha256_of(shard)?;
    if sha256 != side.shard.sha256 {
        return Ok(Some(
            "its SHA-256 is not the one its sidecar records".into(),
        ));
    }
    Ok(None)
}

fn remove(path: &Path) -> Result<()> {
    std::fs::remove_file(path).map_err(|e| Error::io(path, e))
}

/// Batches of made samples queued for a shard's writer at most (each [`SOURCE_BLOCK`] samples: 5.6 MB
/// of JPEG frames at 128 × 512), so that a disk slower than the making holds it back instead of
/// filling memory; as many as a shard of 4,096 holds, so that a write that stalls for a moment (a
/// sync) does not.
const QUEUED_BATCHES: usize = 16;

/// A shard's writer thread.
type ShardThread<'scope> = std::thread::ScopedJoinHandle<'scope, Result<()>>;

/// The result of a shard's writer.
fn finished(writer: ShardThread<'_>) -> Result<()> {
    writer.join().unwrap_or_else(|panic| {
        let message = crate::error::panic_message(panic.as_ref()).unwrap_or("no message");
        Err(Error::invalid(format!(
            "a shard writer thread failed ({message}); the shard in hand was not put in place: rerun to resume"
        )))
    })
}

/// A shard to write from batches of samples as they are made, then its sidecar.
struct ShardJob<'f> {
    path: PathBuf,
    container: shard::Container,
    sidecar: PathBuf,
    name: String,
    /// Samples the shard holds: fewer received (the making stopped at a failure) leave no shard.
    samples: usize,
    fingerprint: &'f str,
}

impl ShardJob<'_> {
    /// Writes the shard and then its sidecar. The shard goes into place (from a temporary name)
    /// complete; a shard counts as done only with its sidecar, so a run killed between the two rewrites
    /// it, identically.
    fn write(self, batches: std::sync::mpsc::Receiver<Vec<(String, Vec<u8>)>>) -> Result<()> {
        let mut shard = shard::ShardWriter::create(&self.path, self.container)?;
        let mut keys = Vec::with_capacity(self.samples);
        for batch in batches {
            for (key, frame) in batch {
                shard.push(&frame)?;
                keys.push(key);
            }
        }
        if keys.len() != self.samples {
            // The making failed and returns its own error; the temporary is removed.
            return Ok(());
        }
        let (bytes, sha256, spans) = shard.finish()?;
        let sidecar = Sidecar {
            shard: ShardInfo {
                name: self.name,
                samples: keys.len(),
                bytes,
                sha256,
            },
            samples: keys
                .into_iter()
                .zip(&spans)
                .map(|(key, &(o, l))| (key, o, l))
                .collect(),
            config: self.fingerprint.to_string(),
        };
        crate::files::write_atomic(
            &self.sidecar,
            &serde_json::to_vec(&sidecar).expect("a sidecar serializes"),
        )
    }
}

/// Assembles the index from the sidecars (also the `--merge` of a distributed run): the key table
/// (`index.keys`), then, last, `index.json` (and `shardindex.json` for plain-tar shards). Each sidecar
/// must list exactly the keys the dataset puts in its shard, in order. Holds the shard order (4 bytes per
/// sample) and at most [`keys::SORT_CHUNK`] of the table's records (192 MiB; a larger table is sorted in
/// runs spilled beside it and merged).
///
/// # Errors
/// A missing or unreadable sidecar (naming the shard), one that lists other keys than its shard's, a
/// write failure.
pub fn write_index(out: &Path, config: &Config) -> Result<Index> {
    let order = config.order();
    let fingerprint = config.fingerprint();
    let mut shards = Vec::with_capacity(config.shards());
    // The table's records, sorted in memory up to keys::SORT_CHUNK and in spilled runs beyond.
    let mut records = keys::Sorter::new(out, keys::SORT_CHUNK);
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
        if !sc.config.is_empty() && sc.config != fingerprint {
            let shard = config.shard_name(s);
            return Err(Error::format(
                &side,
                None,
                format!(
                    "shard {shard} was written with another materialize.json than this folder's (another build, library version or argument): folders joined for ⟨merge⟩ must come from one build and one command; remove {shard} and its sidecar, and rerun its worker here"
                ),
            ));
        }
        let expected = order.slice(config.shard_range(s));
        let foreign = |m: String| {
            Error::damaged(
                &side,
                format!(
                    "{m}: the sidecar belongs to another dataset or is damaged; remove {} and it, and rerun `coldforge materialize`",
                    config.shard_name(s)
                ),
            )
        };
        if sc.samples.len() != expected.len() || sc.shard.samples != expected.len() {
            return Err(foreign(format!(
                "it lists {} samples, but shard {s} holds {}",
                sc.samples.len(),
                expected.len()
            )));
        }
        for ((key, offset, length), &i) in sc.samples.iter().zip(expected.iter()) {
            let want = config.key_of(i);
            if *key != want {
                return Err(foreign(format!(
                    "it lists {key} where the dataset puts {want}"
                )));
            }
            let length = u32::try_from(*length)
                .ok()
                .filter(|&l| l > 0 && u64::from(l) <= shard::MAX_SAMPLE_BYTES)
                .ok_or_else(|| foreign(format!("sample {key} has length {length}")))?;
            records.push(keys::Record {
                hash: keys::key_hash(key),
                shard: u32::try_from(s).expect("fewer shards than samples, which fit u32"),
                offset: *offset,
                length,
            })?;
        }
        shards.push(sc.shard);
    }
    drop(order);
    let index = Index {
        config: config.clone(),
        total: records.len() as usize,
        shards,
    };
    let header = keys::Header {
        records: records.len(),
        shards: index.shards.len() as u32,
        container: config.container,
        codec: config.codec,
        format: config.format.clone(),
        name: config.name.clone(),
    };
    records.finish(&header)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cold::Condition;
    use crate::dataset::{Settings, SourceImage};
    use crate::manifest::FrameRecord;
    use crate::plan::Plan;

    /// Three tiny panoramas of one room.
    fn tiny_sources() -> Vec<Source> {
        (0..3)
            .map(|k| Source {
                frame: FrameRecord {
                    key: format!("s{k}"),
                    lab: String::new(),
                    part: String::new(),
                    seq: "seq2_cloudy3".into(),
                    condition: Condition::Cloudy,
                    repeat: 3,
                    file: String::new(),
                    time_us: k,
                    x: k as f64,
                    y: 0.0,
                    yaw: 0.0,
                    room: "CR-A".into(),
                    width: 64,
                    height: 16,
                },
                set: "t".into(),
                image: SourceImage::Decoded(Arc::new(image::RgbImage::from_fn(64, 16, |x, y| {
                    image::Rgb([(x * 4) as u8, (y * 16) as u8, (k * 80) as u8])
                }))),
            })
            .collect()
    }

    /// [`materialize`] as the only worker, silently, never stopped.
    fn materialize_alone(
        out: &Path,
        config: &Config,
        sources: &[Source],
    ) -> Result<MaterializeReport> {
        materialize(
            out,
            config,
            sources,
            (0, 1),
            &crate::progress::Silent,
            &AtomicBool::new(false),
        )
    }

    /// PNG in plain tar, `shard_size` samples a shard.
    fn tiny_settings(shard_size: usize) -> Settings {
        Settings {
            name: "t".into(),
            seed: 1,
            codec: shard::Codec::Png,
            quality: 95,
            shard_size,
            zstd_level: 1,
            container: shard::Container::Tar,
            k_b: None,
            unwrap: None,
        }
    }

    /// A folder begun by an older coldforge (its materialize.json has no `order`: the whole-list
    /// shuffle) is finished with that order, so its shards stay valid; a new folder takes the
    /// permutation; any other difference is still refused.
    #[test]
    fn a_folder_begun_with_the_whole_list_shuffle_is_finished_with_it() {
        let sources = tiny_sources();
        let config = Config::new(Plan::paper(), &sources, &tiny_settings(300)).unwrap();
        assert_eq!(config.order, crate::dataset::OrderKind::Feistel);
        let legacy = Config {
            order: crate::dataset::OrderKind::FisherYates,
            ..config.clone()
        };
        let dirs = tempfile::tempdir().unwrap();
        let run = |out: &Path, config: &Config| materialize_alone(out, config, &sources);
        let first_keys = |out: &Path| -> Vec<String> {
            let sc: Sidecar = crate::files::read_json(&out.join(config.sidecar_name(0))).unwrap();
            sc.samples.into_iter().map(|(k, ..)| k).collect()
        };
        let (old, new) = (dirs.path().join("old"), dirs.path().join("new"));
        std::fs::create_dir_all(&old).unwrap();
        let written = serde_json::to_string(&legacy).unwrap();
        assert!(
            !written.contains("\"order\""),
            "an older config has no order field"
        );
        std::fs::write(old.join("materialize.json"), written).unwrap();
        assert!(run(&old, &config).unwrap().indexed);
        let index = super::super::read_index(&old).unwrap();
        assert!(index.config.order.is_legacy());
        let shuffled = legacy.order();
        let want: Vec<String> = shuffled
            .slice(0..300)
            .iter()
            .map(|&i| legacy.key_of(i))
            .collect();
        assert_eq!(first_keys(&old), want);
        let problems = super::super::verify::verify(&old, &index, &crate::progress::Silent);
        assert!(problems.is_empty(), "{problems:?}");
        assert!(run(&new, &config).unwrap().indexed);
        let index = super::super::read_index(&new).unwrap();
        assert_eq!(index.config.order, crate::dataset::OrderKind::Feistel);
        assert_ne!(first_keys(&new), want);
        let problems = super::super::verify::verify(&new, &index, &crate::progress::Silent);
        assert!(problems.is_empty(), "{problems:?}");
        let other = Config {
            seed: 2,
            ..config.clone()
        };
        let e = run(&old, &other).unwrap_err().to_string();
        assert!(e.contains("holds another dataset"), "{e}");
    }

    /// A folder begun by an older build — before `zstd_literals` existed (absent: zstd's own choice),
    /// or with raw literals before JPEG payloads were stored — is finished with its setting, the same
    /// bytes a run with it gives; a new folder of JPEG payloads stores them.
    #[test]
    fn a_folder_begun_with_an_older_literal_setting_is_finished_with_it() {
        let sources = tiny_sources();
        let settings = Settings {
            container: shard::Container::TarZst,
            codec: shard::Codec::Jpg,
            ..tiny_settings(300)
        };
        let config = Config::new(Plan::paper(), &sources, &settings).unwrap();
        assert_eq!(config.zstd_literals, shard::Literals::Stored);
        let dirs = tempfile::tempdir().unwrap();
        let run = |out: &Path, config: &Config| materialize_alone(out, config, &sources).unwrap();
        let shard = |dir: &Path| std::fs::read(dir.join(config.shard_name(0))).unwrap();
        let verified = |dir: &Path, literals| {
            let index = super::super::read_index(dir).unwrap();
            assert_eq!(index.config.zstd_literals, literals);
            let problems = super::super::verify::verify(dir, &index, &crate::progress::Silent);
            assert!(problems.is_empty(), "{problems:?}");
        };
        for (name, literals) in [
            ("auto", shard::Literals::Auto),
            ("raw", shard::Literals::Raw),
        ] {
            let older = Config {
                zstd_literals: literals,
                ..config.clone()
            };
            let written = serde_json::to_string(&older).unwrap();
            assert_eq!(
                written.contains("zstd_literals"),
                !literals.is_default(),
                "{written}"
            );
            let (old, direct) = (
                dirs.path().join(format!("old-{name}")),
                dirs.path().join(format!("direct-{name}")),
            );
            std::fs::create_dir_all(&old).unwrap();
            std::fs::write(old.join("materialize.json"), written).unwrap();
            assert!(run(&old, &config).indexed);
            verified(&old, literals);
            assert!(run(&direct, &older).indexed);
            assert_eq!(shard(&old), shard(&direct), "{name}");
        }
        let new = dirs.path().join("new");
        assert!(run(&new, &config).indexed);
        verified(&new, shard::Literals::Stored);
        // Other frames, the same samples: the plain tar each decompresses to is the raw-literal one's.
        let tar = |dir: &Path| zstd::stream::decode_all(&shard(dir)[..]).unwrap();
        assert_ne!(shard(&new), shard(&dirs.path().join("direct-raw")));
        assert_eq!(tar(&new), tar(&dirs.path().join("direct-raw")));
    }

    /// Sources read block by block (none kept) give the same folder as sources kept across shards.
    #[test]
    fn reading_sources_in_blocks_changes_no_byte() {
        let sources = tiny_sources();
        let config = Config::new(Plan::paper(), &sources, &tiny_settings(600)).unwrap();
        assert!(
            config.shard_size > 2 * SOURCE_BLOCK,
            "the test must split shards into blocks"
        );
        let dirs = tempfile::tempdir().unwrap();
        let run = |name: &str, keep_bytes: u64| {
            let out = dirs.path().join(name);
            let stop = AtomicBool::new(false);
            let r = materialize_keeping(
                &out,
                &config,
                &sources,
                (0, 1),
                &crate::progress::Silent,
                &stop,
                keep_bytes,
            )
            .unwrap();
            assert!(r.indexed);
            let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&out)
                .unwrap()
                .map(|e| {
                    let e = e.unwrap();
                    let name = e.file_name().to_string_lossy().into_owned();
                    (name, std::fs::read(e.path()).unwrap())
                })
                .collect();
            files.sort();
            files
        };
        let kept = run("kept", KEEP_SOURCES_BYTES);
        let blocks = run("blocks", 0);
        assert_eq!(kept.len(), blocks.len());
        for ((a, x), (b, y)) in kept.iter().zip(&blocks) {
            assert_eq!(a, b);
            assert!(x == y, "{a} differs between the two runs");
        }
    }

    /// A source that fails to read fails the run naming the file and leaves no part of the shard (nor a
    /// temporary) behind; the rerun, with the source readable, writes the clean run's bytes.
    #[test]
    fn a_source_that_fails_to_read_leaves_no_shard_and_the_rerun_completes() {
        let good = tiny_sources();
        let config = Config::new(Plan::paper(), &good, &tiny_settings(1056)).unwrap();
        assert_eq!(config.shards(), 1, "one shard of several batches");
        let dirs = tempfile::tempdir().unwrap();
        let missing = dirs.path().join("missing.png");
        let mut bad = good.clone();
        bad[2].image = SourceImage::Panorama(missing.clone());
        let out = dirs.path().join("out");
        // Sized by the first sample's source: one that reads, so the failure comes while making.
        let first = config.order().at(0) as usize / config.plan.variants();
        assert_ne!(first, 2);
        let err = materialize_keeping(
            &out,
            &config,
            &bad,
            (0, 1),
            &crate::progress::Silent,
            &AtomicBool::new(false),
            0,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("missing.png"), "{err}");
        let left: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| {
                n.contains(".tar") || n.contains(".idx.") || n.contains(crate::files::TEMP_SUFFIX)
            })
            .collect();
        assert!(left.is_empty(), "{left:?}");
        materialize_alone(&out, &config, &good).unwrap();
        let clean = dirs.path().join("clean");
        materialize_alone(&clean, &config, &good).unwrap();
        let shard = config.shard_name(0);
        assert!(
            std::fs::read(out.join(&shard)).unwrap() == std::fs::read(clean.join(&shard)).unwrap()
        );
    }

    /// A shard's writer given fewer samples than its shard holds (the making stopped after some batches
    /// had been written) puts nothing in place: no shard, no sidecar, no temporary.
    #[test]
    fn a_shard_writer_stopped_after_some_batches_leaves_nothing() {
        let dirs = tempfile::tempdir().unwrap();
        let job = |samples: usize| ShardJob {
            path: dirs.path().join("s-000000.tar"),
            container: shard::Container::Tar,
            sidecar: dirs.path().join("s-000000.idx.json"),
            name: "s-000000.tar".into(),
            samples,
            fingerprint: "f",
        };
        let batch = || -> Vec<(String, Vec<u8>)> {
            (0..3)
                .map(|k| (format!("k{k}"), vec![k as u8; 700]))
                .collect()
        };
        let (send, receive) = std::sync::mpsc::sync_channel(QUEUED_BATCHES);
        send.send(batch()).unwrap();
        send.send(batch()).unwrap();
        drop(send);
        job(9).write(receive).unwrap();
        assert_eq!(std::fs::read_dir(dirs.path()).unwrap().count(), 0);
        // Given all of them, it writes both.
        let (send, receive) = std::sync::mpsc::sync_channel(QUEUED_BATCHES);
        for _ in 0..3 {
            send.send(batch()).unwrap();
        }
        drop(send);
        job(9).write(receive).unwrap();
        let sidecar: Sidecar =
            crate::files::read_json(&dirs.path().join("s-000000.idx.json")).unwrap();
        assert_eq!(sidecar.shard.samples, 9);
        assert_eq!(
            sidecar.shard.bytes,
            std::fs::metadata(dirs.path().join("s-000000.tar"))
                .unwrap()
                .len()
        );
    }
}
